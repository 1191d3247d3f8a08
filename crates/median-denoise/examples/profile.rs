//! A profiling harness: ten runs (or `FRAMES`) of one method on the benchmark image (camera
//! tiled to 2048 × 2048, or `SIZE` × `SIZE` from the environment) at one noise density, mean
//! and fastest wall time printed (with `EACH` set, every frame's time on stderr). For
//! `perf record`:
//!
//! ```text
//! cargo build --release -p median-denoise --example profile
//! RAYON_NUM_THREADS=1 perf record target/release/examples/profile improved 0.1
//! RAYON_NUM_THREADS=1 perf record target/release/examples/profile paper 0.1 stream
//! ```
use median_denoise::{Denoiser, Method, denoise, noise};

fn main() {
    let mut args = std::env::args().skip(1);
    let method: Method = args
        .next()
        .unwrap_or_else(|| "improved".into())
        .parse()
        .expect("a method name");
    let density: f64 = args
        .next()
        .unwrap_or_else(|| "0.1".into())
        .parse()
        .expect("a density");
    let cam = image::open(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../testdata/images/camera.png"
    ))
    .expect("testdata/images/camera.png")
    .to_luma8();
    let n: u32 = match std::env::var("SIZE") {
        Ok(v) => v.parse().expect("SIZE: a side in pixels"),
        Err(_) => 2048,
    };
    let clean = image::GrayImage::from_fn(n, n, |x, y| *cam.get_pixel(x % 512, y % 512));
    let (noisy, _) = noise::salt_and_pepper(&clean, density, 1).expect("noise");
    // a third argument `stream`: the frames go through one `Denoiser` (buffers kept)
    let mut stream = (args.next().as_deref() == Some("stream"))
        .then(|| Denoiser::new(method.clone()).expect("a valid method"));
    let t = std::time::Instant::now();
    let mut best = f64::INFINITY;
    let frames: u32 = match std::env::var("FRAMES") {
        Ok(v) => v.parse().expect("FRAMES: a count"),
        Err(_) => 10,
    };
    for _ in 0..frames {
        let f = std::time::Instant::now();
        match stream.as_mut() {
            Some(d) => {
                std::hint::black_box(d.denoise(&noisy).expect("denoise"));
            }
            None => {
                std::hint::black_box(denoise(&noisy, &method).expect("denoise"));
            }
        }
        let ms = f.elapsed().as_secs_f64() * 1e3;
        if std::env::var_os("EACH").is_some() {
            eprintln!("{ms:.2}");
        }
        best = best.min(ms);
    }
    // mean first: the A/B scripts read the first number
    println!(
        "{:.1} ms mean, {best:.2} ms fastest frame",
        t.elapsed().as_secs_f64() * 1e3 / frames as f64
    );
}
