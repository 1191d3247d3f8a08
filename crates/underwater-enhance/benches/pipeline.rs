//! Per-stage and total time of the paper pipeline (one call per frame, and a
//! [`paper::Enhancer`] that keeps its planes between frames) and DCP at 640×480, 1920×1080 and 3840×2160,
//! on 1 and 2 threads (rayon pools), on the motorcycle rendered in water 3C and resized.
//!
//! The same hazy images are written to `target/underwater-enhance-peer/<w>x<h>.png` for the
//! OpenCV peer (`xtask/peers/underwater-enhance.py`: DCP with `cv2.ximgproc.guidedFilter`).
#![allow(missing_docs)]
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use image::imageops::FilterType;
use underwater_enhance::dcp::{self, DcpParams};
use underwater_enhance::paper::{self, PaperParams};
use underwater_enhance::planes::Rgb;
use underwater_enhance::{formation, guided, wb};

fn hazy(w: u32, h: u32) -> Rgb {
    let root =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/underwater-enhance");
    let clean = image::open(root.join("motorcycle_left.png"))
        .unwrap()
        .to_rgb8();
    let depth = image::open(root.join("motorcycle_depth_mm.png"))
        .unwrap()
        .to_luma16();
    let clean = image::imageops::resize(&clean, w, h, FilterType::Triangle);
    let depth = image::imageops::resize(&depth, w, h, FilterType::Nearest);
    let d = formation::depth_from_mm(depth.as_raw(), 2.0).unwrap();
    let (img, _) = formation::render(
        &Rgb::from_image(&clean),
        &d,
        &formation::water("3C").unwrap(),
        2.0,
    )
    .unwrap();
    let img = Rgb::from_image(&img.to_image());
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../target/underwater-enhance-peer");
    std::fs::create_dir_all(&dir).unwrap();
    img.to_image()
        .save(dir.join(format!("{w}x{h}.png")))
        .unwrap();
    img
}

fn bench(c: &mut Criterion) {
    for (w, h) in [(640u32, 480u32), (1920, 1080), (3840, 2160)] {
        let img = hazy(w, h);
        let size = format!("{w}x{h}");
        let mut g = c.benchmark_group(format!("underwater/{size}"));
        g.throughput(Throughput::Elements(u64::from(w * h)));
        g.sample_size(10);
        let pp = PaperParams::default();
        let tuned = PaperParams::tuned();
        let dp = DcpParams::default();
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let t = format!("{threads}-thread");
            g.bench_function(format!("paper/total/{t}"), |b| {
                b.iter(|| pool.install(|| paper::enhance(&img, &pp).unwrap()))
            });
            g.bench_function(format!("tuned/total/{t}"), |b| {
                b.iter(|| pool.install(|| paper::enhance(&img, &tuned).unwrap()))
            });
            // a stream of frames: the enhancer keeps its planes between calls
            let mut stream = paper::Enhancer::new(tuned).unwrap();
            g.bench_function(format!("tuned/stream/{t}"), |b| {
                b.iter(|| pool.install(|| stream.enhance(&img).unwrap().background))
            });
            g.bench_function(format!("dcp/total/{t}"), |b| {
                b.iter(|| pool.install(|| dcp::dcp(&img, &dp).unwrap()))
            });
        }
        // stages (2 threads)
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        g.bench_function("stage/superpixels", |b| {
            b.iter(|| pool.install(|| paper::superpixels(&img, &pp).unwrap()))
        });
        let (seg, light) = paper::superpixels(&img, &pp).unwrap();
        g.bench_function("stage/partition+background", |b| {
            b.iter(|| {
                pool.install(|| {
                    (
                        paper::partition(&seg, &light),
                        paper::background_light(&img, &seg, &light),
                    )
                })
            })
        });
        g.bench_function("stage/background-dark-channel", |b| {
            b.iter(|| {
                pool.install(|| {
                    let dark = dcp::dark_channel(&img, &[0, 1, 2], dp.patch_radius);
                    dcp::estimate_background(&img, &dark)
                })
            })
        });
        let bright = paper::partition(&seg, &light);
        let back = [0.5, 0.67, 0.64];
        g.bench_function("stage/transmission", |b| {
            b.iter(|| {
                pool.install(|| {
                    dcp::transmission(&img, back, &[0, 1, 2], dp.patch_radius, dp.omega)
                })
            })
        });
        let raw = dcp::transmission(&img, back, &[0, 1, 2], dp.patch_radius, dp.omega);
        g.bench_function("stage/stepwise", |b| {
            b.iter(|| pool.install(|| paper::stepwise(&raw, &bright, pp.step_quantile)))
        });
        let gray = img.gray();
        g.bench_function("stage/fast-guided-filter", |b| {
            b.iter(|| {
                pool.install(|| {
                    guided::fast_guided_filter(
                        &gray,
                        &raw,
                        img.width,
                        img.height,
                        dp.guided_radius,
                        dp.guided_eps,
                        dp.guided_scale,
                    )
                    .unwrap()
                })
            })
        });
        g.bench_function("stage/recover", |b| {
            b.iter(|| pool.install(|| dcp::recover(&img, &[&raw, &raw, &raw], back, dp.t0)))
        });
        g.bench_function("stage/white-balance", |b| {
            b.iter(|| pool.install(|| wb::white_balance(&img, wb::WhiteBalance::ShadesOfGray(6.0))))
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
