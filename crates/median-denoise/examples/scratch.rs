use median_denoise::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let names = ["camera", "coins", "astronaut", "brick"];
    let mut imgs: Vec<(String, image::GrayImage)> = names
        .iter()
        .map(|n| {
            (
                n.to_string(),
                image::open(format!("testdata/images/{n}.png"))
                    .unwrap()
                    .to_luma8(),
            )
        })
        .collect();
    imgs.push((
        "stripes".into(),
        synth::stripes(&synth::StripeParams::default())
            .unwrap()
            .image,
    ));
    imgs.push(("fringes".into(), synth::fringes(512, 512, 3).unwrap()));
    let mut methods = if args.len() > 1 {
        vec![]
    } else {
        Method::all()
    };
    for a in &args[1..] {
        let p: ImprovedParams = serde_json::from_str(a).unwrap();
        methods.push(Method::Improved(p));
    }
    for (name, img) in &imgs {
        for d in [0.1, 0.3, 0.5, 0.7, 0.9] {
            let (noisy, truth) = noise::salt_and_pepper(img, d, 42).unwrap();
            let mut line = format!("{name:9} {:3.0}%", d * 100.0);
            for m in &methods {
                let (out, ms) = eval::timed(&noisy, m).unwrap();
                let s = eval::score(img, &out, &truth, ms).unwrap();
                line += &format!(
                    " | {} {:.2}/{:.3}",
                    &m.name()[..3.min(m.name().len())],
                    s.psnr,
                    s.ssim
                );
            }
            println!("{line}");
        }
    }
}
#[allow(dead_code)]
fn stats() {}
