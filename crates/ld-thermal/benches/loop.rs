//! One hour of simulated time at a 1 kHz control rate, and the firmware's control step alone
//! (`cargo xtask bench ld-thermal`).
use std::hint::black_box;

use core_math::validate::ParamGuard;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ld_thermal::sim::{Gains, SimConfig, simulate};

fn gains() -> Gains {
    Gains {
        kp: 0.8256,
        ti: Some(3.13),
        td: 0.6537,
    }
}

fn loops(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    let mut cfg = SimConfig::new(30.0, gains());
    cfg.duration_s = 3600.0;
    cfg.control_period_s = 0.001;
    cfg.trace_interval_s = 1.0;
    let sim = cfg.check().unwrap();
    g.throughput(Throughput::Elements(3_600_000));
    g.bench_function("one_hour_at_1khz", |b| {
        b.iter(|| simulate(black_box(&sim)).unwrap())
    });
    g.finish();

    let mut g = c.benchmark_group("firmware");
    g.throughput(Throughput::Elements(1));
    let (mut fw, _) = SimConfig::new(30.0, gains())
        .check()
        .unwrap()
        .firmware()
        .unwrap();
    let mut code = 2040.0f32;
    g.bench_function("control_step", |b| {
        b.iter(|| {
            code = if code > 2060.0 { 2035.0 } else { code + 0.37 };
            black_box(fw.step(black_box(code)))
        })
    });
    g.finish();
}

criterion_group!(benches, loops);
criterion_main!(benches);
