//! 2048 × 2048 u8 (the camera image tiled 4 × 4) at 10 % and 50 % salt-and-pepper noise, every
//! method, 1 and 2 threads (`cargo xtask bench median-denoise`; peers: OpenCV `medianBlur`,
//! and imageproc `median_filter` with `--features peer-imageproc`).
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use image::GrayImage;
use median_denoise::noise::salt_and_pepper;
use median_denoise::{Method, denoise};

/// The camera image tiled to 2048 × 2048 (the peer script builds the same image).
pub fn tiled_camera() -> GrayImage {
    let cam = image::open(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../testdata/images/camera.png"
    ))
    .expect("testdata/images/camera.png")
    .to_luma8();
    GrayImage::from_fn(2048, 2048, |x, y| *cam.get_pixel(x % 512, y % 512))
}

fn methods(c: &mut Criterion) {
    let clean = tiled_camera();
    let n = (clean.width() * clean.height()) as u64;
    let only = std::env::var("MD_BENCH_ONLY").ok();
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        for d in [10u32, 50] {
            let (noisy, _) = salt_and_pepper(&clean, d as f64 / 100.0, 1).expect("noise");
            let mut g = c.benchmark_group(format!("denoise_2048_{d}pct_{threads}t"));
            g.throughput(Throughput::Elements(n));
            g.sample_size(10);
            for m in Method::all() {
                let name = m.name();
                if only.as_deref().is_some_and(|o| !name.contains(o)) {
                    continue;
                }
                // DBA is sequential by construction: once, at one thread
                if name == "dba" && threads > 1 {
                    continue;
                }
                g.bench_function(&name, |b| {
                    b.iter(|| pool.install(|| black_box(denoise(&noisy, &m).expect("denoise"))))
                });
            }
            #[cfg(feature = "peer-imageproc")]
            if threads == 1 && only.is_none() {
                for r in [1u32, 2] {
                    g.bench_function(
                        format!("imageproc_median_filter_{}x{}", 2 * r + 1, 2 * r + 1),
                        |b| b.iter(|| black_box(imageproc::filter::median_filter(&noisy, r, r))),
                    );
                }
            }
            g.finish();
        }
    }
}

criterion_group!(benches, methods);
criterion_main!(benches);
