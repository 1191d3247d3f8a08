use median_denoise::*;
fn main() {
    let m: Method = std::env::args().nth(1).unwrap().parse().unwrap();
    let d: f64 = std::env::args().nth(2).unwrap().parse().unwrap();
    let cam = image::open("testdata/images/camera.png")
        .unwrap()
        .to_luma8();
    let clean = image::GrayImage::from_fn(2048, 2048, |x, y| *cam.get_pixel(x % 512, y % 512));
    let (noisy, _) = noise::salt_and_pepper(&clean, d, 1).unwrap();
    let t = std::time::Instant::now();
    for _ in 0..10 {
        std::hint::black_box(denoise(&noisy, &m).unwrap());
    }
    println!("{:.1} ms", t.elapsed().as_secs_f64() * 100.0);
}
