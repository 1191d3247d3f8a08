//! Window kernels on a 2048×2048 8-bit image (the same image the OpenCV peer script builds:
//! a seeded xorshift pattern), one thread. Run with `cargo xtask bench core-math`.
use std::hint::black_box;

use core_math::window::{box_mean, max_filter, min_filter};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

const N: usize = 2048;

fn image() -> Vec<u8> {
    let mut s: u32 = 0x9E37_79B9;
    (0..N * N)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 24) as u8
        })
        .collect()
}

fn window(c: &mut Criterion) {
    let img = image();
    let mut g = c.benchmark_group("window");
    g.throughput(Throughput::Elements((N * N) as u64));
    g.sample_size(20);
    for r in [1usize, 2, 7] {
        let k = format!("{0}x{0}", 2 * r + 1);
        g.bench_with_input(BenchmarkId::new("min_u8", &k), &r, |b, &r| {
            b.iter(|| min_filter(black_box(&img), N, N, r).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("max_u8", &k), &r, |b, &r| {
            b.iter(|| max_filter(black_box(&img), N, N, r).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("box_mean_u8_to_f64", &k), &r, |b, &r| {
            b.iter(|| box_mean(black_box(&img), N, N, r).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, window);
criterion_main!(benches);
