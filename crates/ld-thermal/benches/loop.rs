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
    let mut fw = SimConfig::new(30.0, gains())
        .check()
        .unwrap()
        .firmware()
        .unwrap();
    // the protection channels as a healthy board at 30 °C reads them (no fault trips)
    let ch = *fw.protection.channels();
    let r = 10e3 * (3950.0f32 * (1.0 / 303.15 - 1.0 / 298.15)).exp();
    let monitor = ld_thermal::protect::Inputs {
        thermistor_code: 5.0 * r / (r + 4900.0) / ch.node_v_per_code,
        current_code: ch.current_mid_code - 0.5 / ch.amps_per_code,
        supply_code: 5.0 / ch.supply_v_per_code,
    };
    // codes around mid-scale with a zero mean over each 50 steps: a held setpoint, the drive
    // unsaturated (under saturated drive the runaway watch also computes the thermistor's
    // temperature)
    let (mut k, mid) = (0u32, fw.calibration.mid_code);
    g.bench_function("control_step", |b| {
        b.iter(|| {
            k = (k + 1) % 50;
            let code = mid + (k as f32 - 24.5) * 0.5;
            black_box(fw.step(black_box(code), black_box(&monitor)))
        })
    });
    assert_eq!(
        fw.protection.fault(),
        None,
        "the benchmark ran without a fault"
    );
    g.finish();
}

criterion_group!(benches, loops);
criterion_main!(benches);
