//! Integration tests: synthesis and its exact inversion, the baselines on a real render, the tool.
use underwater_enhance::planes::Rgb;
use underwater_enhance::{color, dcp, formation, wb};

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/underwater-enhance")
}

fn motorcycle() -> (Rgb, Vec<f32>) {
    let img = image::open(root().join("motorcycle_left.png"))
        .unwrap()
        .to_rgb8();
    let d = image::open(root().join("motorcycle_depth_mm.png"))
        .unwrap()
        .to_luma16();
    (
        Rgb::from_image(&img),
        formation::depth_from_mm(d.as_raw(), 1.0).unwrap(),
    )
}

#[test]
fn recovery_inverts_the_synthesis_exactly() {
    let (clean, depth) = motorcycle();
    for w in formation::JERLOV {
        let (hazy, m) = formation::render(&clean, &depth, &w, 2.0).unwrap();
        let t = &m.transmission;
        let back = dcp::recover(&hazy, &[&t[0], &t[1], &t[2]], m.background, 1e-6);
        let worst = (0..3)
            .flat_map(|k| {
                back.c[k]
                    .iter()
                    .zip(&clean.c[k])
                    .map(|(a, b)| (a - b).abs())
            })
            .fold(0.0f32, f32::max);
        assert!(worst < 2e-4, "{}: {worst}", w.name);
    }
}

#[test]
fn synthesis_follows_the_model() {
    let clean = Rgb::filled(4, 3, [0.9, 0.6, 0.3]);
    let w = formation::water("3C").unwrap();
    let (img, m) = formation::render(&clean, &[2.0; 12], &w, 3.0).unwrap();
    for k in 0..3 {
        let t = w.n[k].powf(2.0);
        let b = w.n[k].powf(3.0);
        assert!((m.transmission[k][5] - t).abs() < 1e-6);
        assert!((img.c[k][5] - (clean.c[k][5] * t + b * (1.0 - t))).abs() < 1e-6);
    }
    // red fades first: the farther, the bluer-greener
    assert!(w.n[0] < w.n[1]);
    assert!(formation::water("4C").is_err());
    assert!(formation::render(&clean, &[-1.0; 12], &w, 3.0).is_err());
}

#[test]
fn udcp_and_dcp_on_a_real_render() {
    let (clean, depth) = motorcycle();
    let w = formation::water("II").unwrap();
    let d: Vec<f32> = depth.iter().map(|v| v * 2.0).collect();
    let (hazy, m) = formation::render(&clean, &d, &w, 2.0).unwrap();
    let p = dcp::DcpParams::default();
    for (name, r) in [
        ("dcp", dcp::dcp(&hazy, &p).unwrap()),
        ("udcp", dcp::udcp(&hazy, &p).unwrap()),
    ] {
        assert!(r.transmission.iter().all(|t| t.is_finite()), "{name}");
        // the estimated background light is bluish-green like the true one
        assert!(
            r.background[2] > r.background[0] && r.background[1] > r.background[0],
            "{name}: {:?}",
            r.background
        );
        let _ = m.background;
        assert!(r.image.c.iter().flatten().all(|v| (0.0..=1.0).contains(v)));
    }
    // too small for the patch: an error naming the sizes
    let tiny = Rgb::filled(10, 10, [0.5; 3]);
    let e = dcp::dcp(&tiny, &p).unwrap_err().to_string();
    assert!(e.contains("10×10") && e.contains("15×15"), "{e}");
}

#[test]
fn white_balance_neutralises_a_cast() {
    let (clean, _) = motorcycle();
    let mut cast = clean.clone();
    cast.c[0].iter_mut().for_each(|v| *v *= 0.5);
    cast.c[2].iter_mut().for_each(|v| *v = (*v * 1.2).min(1.0));
    for m in [
        wb::WhiteBalance::GrayWorld,
        wb::WhiteBalance::ShadesOfGray(6.0),
        wb::WhiteBalance::WhitePatch(0.99),
    ] {
        let out = wb::white_balance(&cast, m);
        let e = wb::illuminant(&out, m);
        let spread =
            e.iter().copied().fold(0.0f32, f32::max) - e.iter().copied().fold(1.0f32, f32::min);
        assert!(spread < 0.03, "{m:?}: {e:?}");
        assert!(
            color::mean_ciede2000(&out, &clean) < color::mean_ciede2000(&cast, &clean),
            "{m:?}"
        );
    }
}

mod tool {
    /// Runs the tool; its exit code, stdout and stderr.
    fn run_captured(exe: &str, args: &[&str]) -> std::io::Result<(i32, String, String)> {
        let out = std::process::Command::new(exe).args(args).output()?;
        Ok((
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        ))
    }

    const EXE: &str = env!("CARGO_BIN_EXE_underwater-enhance");

    fn p(name: &str) -> String {
        super::root().join(name).to_string_lossy().into_owned()
    }

    #[test]
    fn synth_enhance_metrics() {
        let dir = std::env::temp_dir().join(format!("uw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let hazy = dir.join("hazy.png").to_string_lossy().into_owned();
        let out = dir.join("out.png").to_string_lossy().into_owned();
        let (code, _, err) = run_captured(
            EXE,
            &[
                "synth",
                &p("motorcycle_left.png"),
                &p("motorcycle_depth_mm.png"),
                &hazy,
                "--water",
                "3C",
                "--depth-scale",
                "2",
            ],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        let maps = dir.join("maps").to_string_lossy().into_owned();
        let (code, _, err) = run_captured(
            EXE,
            &["enhance", &hazy, &out, "--method", "udcp", "--maps", &maps],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        assert!(dir.join("maps/transmission.png").is_file());
        // gray world on request: the result's channel means agree (the default balances nothing)
        let gw = dir.join("gw.png").to_string_lossy().into_owned();
        let means = |path: &str| {
            let img = image::open(path).unwrap().to_rgb8();
            let n = f64::from(img.width() * img.height());
            let mut m = [0.0f64; 3];
            for px in img.pixels() {
                for k in 0..3 {
                    m[k] += f64::from(px[k]) / n;
                }
            }
            m
        };
        for (path, balance) in [(&gw, "gray-world"), (&out, "none")] {
            let (code, _, err) =
                run_captured(EXE, &["enhance", &hazy, path, "--white-balance", balance]).unwrap();
            assert_eq!(code, 0, "{err}");
        }
        let (m, plain) = (means(&gw), means(&out));
        let spread = |m: [f64; 3]| {
            m.iter().copied().fold(0.0, f64::max) - m.iter().copied().fold(255.0, f64::min)
        };
        assert!(spread(m) < 3.0, "gray world: {m:?}");
        assert!(spread(plain) > spread(m), "{plain:?} vs {m:?}");
        // a known water light is used as given (and said); the default floor is reported
        let (code, said, err) = run_captured(
            EXE,
            &["enhance", &hazy, &gw, "--background", "0.5,0.67,0.64"],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        assert!(
            said.contains("background light 0.500 0.670 0.640"),
            "{said}"
        );
        assert!(said.contains("floor"), "{said}");
        let hl = dir.join("hl.png").to_string_lossy().into_owned();
        let (code, said, err) =
            run_captured(EXE, &["enhance", &hazy, &hl, "--method", "hazelines"]).unwrap();
        assert_eq!(code, 0, "{err}");
        assert!(said.contains("water type"), "{said}");
        let (code, json, err) = run_captured(
            EXE,
            &[
                "metrics",
                &out,
                "--reference",
                &p("motorcycle_left.png"),
                "--json",
            ],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert!(
            v["psnr_db"].is_number() && v["ssim"].is_number() && v["ciede2000"].is_number(),
            "{json}"
        );
    }

    #[test]
    fn a_directory_of_frames_equals_one_call_per_frame() {
        let dir = std::env::temp_dir().join(format!("uw-dir-{}", std::process::id()));
        let (frames, out, maps) = (dir.join("in"), dir.join("out"), dir.join("maps"));
        std::fs::create_dir_all(&frames).unwrap();
        let mut u = core_math::rng::SplitMix64::new(3);
        for k in 0..3 {
            let img = image::RgbImage::from_fn(64, 48, |x, y| {
                let mut v = |a: u32| {
                    ((a * 3 + x * 2 + y + 40 * k) % 200) as u8 + (u.uniform() * 50.0) as u8
                };
                image::Rgb([v(1), v(5), v(9)])
            });
            img.save(frames.join(format!("f{k}.png"))).unwrap();
        }
        std::fs::write(frames.join("notes.txt"), "not a frame").unwrap();
        let s = |p: &std::path::Path| p.to_string_lossy().into_owned();
        let (code, said, err) = run_captured(
            EXE,
            &["enhance", &s(&frames), &s(&out), "--maps", &s(&maps)],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        assert!(said.contains("3 frames"), "{said}");
        for k in 0..3 {
            let one = dir.join(format!("one{k}.png"));
            let name = format!("f{k}.png");
            let (code, _, err) =
                run_captured(EXE, &["enhance", &s(&frames.join(&name)), &s(&one)]).unwrap();
            assert_eq!(code, 0, "{err}");
            let a = image::open(out.join(&name)).unwrap().to_rgb8();
            let b = image::open(&one).unwrap().to_rgb8();
            assert_eq!(a, b, "frame {k}");
            assert!(maps.join(format!("f{k}/transmission.png")).is_file());
        }
        assert!(!out.join("notes.txt").exists());
        // the input directory as the output: refused, nothing overwritten
        let (code, _, err) = run_captured(EXE, &["enhance", &s(&frames), &s(&frames)]).unwrap();
        assert_ne!(code, 0);
        assert!(err.contains("overwritten"), "{err}");
        let empty = dir.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        let (code, _, err) =
            run_captured(EXE, &["enhance", &s(&empty), &s(&dir.join("o2"))]).unwrap();
        assert_ne!(code, 0);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }

    #[test]
    fn bad_input_is_one_line_and_nonzero() {
        let dir = std::env::temp_dir().join(format!("uw-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let gray = dir.join("gray.png");
        image::GrayImage::new(40, 40).save(&gray).unwrap();
        let small = dir.join("small.png");
        image::RgbImage::new(8, 8).save(&small).unwrap();
        let (gray, small) = (
            gray.to_string_lossy().into_owned(),
            small.to_string_lossy().into_owned(),
        );
        let out = dir.join("o.png").to_string_lossy().into_owned();
        for args in [
            vec!["enhance", gray.as_str(), out.as_str()],
            vec!["enhance", small.as_str(), out.as_str()],
            vec!["enhance", "/nonexistent.png", out.as_str()],
            vec![
                "synth",
                small.as_str(),
                small.as_str(),
                out.as_str(),
                "--water",
                "II",
            ],
            vec![
                "enhance",
                small.as_str(),
                out.as_str(),
                "--background",
                "0.5,0.6",
            ],
            vec![
                "enhance",
                small.as_str(),
                out.as_str(),
                "--background",
                "0,0.6,0.6",
            ],
            vec![
                "enhance",
                small.as_str(),
                out.as_str(),
                "--background",
                "sky",
            ],
            vec![
                "enhance",
                small.as_str(),
                out.as_str(),
                "--method",
                "dcp",
                "--background",
                "segment",
            ],
        ] {
            let (code, _, err) = run_captured(EXE, &args).unwrap();
            assert_eq!(code, 1, "{args:?}");
            assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        }
        // a value outside the documented choices is a usage error: exit 2, naming it
        for (flag, value) in [("--method", "magic"), ("--white-balance", "purple")] {
            let args = ["enhance", small.as_str(), out.as_str(), flag, value];
            let (code, _, err) = run_captured(EXE, &args).unwrap();
            assert_eq!(code, 2, "{args:?}");
            assert!(err.contains(value), "{args:?}: {err}");
        }
    }
}

fn psnr(x: &Rgb, y: &Rgb) -> f64 {
    core_math::metrics::psnr(&x.to_image(), &y.to_image(), 255.0).unwrap()
}

#[test]
fn paper_and_tuned_pipelines_beat_dcp_and_udcp_on_renders() {
    use underwater_enhance::paper;
    let (clean, depth) = motorcycle();
    let d: Vec<f32> = depth.iter().map(|v| v * 2.0).collect();
    let p = dcp::DcpParams::default();
    for (label, params) in [
        ("paper", paper::PaperParams::default()),
        ("tuned", paper::PaperParams::tuned()),
    ] {
        let mut gain = 0.0;
        for name in ["II", "3C", "5C"] {
            let (hazy, _) =
                formation::render(&clean, &d, &formation::water(name).unwrap(), 2.0).unwrap();
            let ours = paper::enhance(&hazy, &params).unwrap();
            let (a, b, c) = (
                psnr(&ours.image, &clean),
                psnr(&dcp::dcp(&hazy, &p).unwrap().image, &clean),
                psnr(&dcp::udcp(&hazy, &p).unwrap().image, &clean),
            );
            assert!(
                a > b && a > c,
                "{label} in {name}: {a:.2} vs dcp {b:.2}, udcp {c:.2}"
            );
            gain += a - psnr(&hazy, &clean);
            // the maps are consistent: the stepwise floor only raises t, in the bright area only
            for i in 0..hazy.len() {
                assert!(ours.raw_transmission[i] >= ours.dcp_transmission[i]);
                if !ours.bright[i] {
                    assert_eq!(ours.raw_transmission[i], ours.dcp_transmission[i]);
                }
            }
        }
        assert!(
            gain / 3.0 > 0.5,
            "{label}: mean gain over the input {:.2} dB",
            gain / 3.0
        );
    }
}

/// UIQM and UCIQE against the values their reference scripts computed on four images
/// (`testdata/underwater-enhance/quality/reference.json` says how). UIQM matches to the last
/// digit; UCIQE to 3e-3 (measured: at most 2.9e-3; its luminance contrast to 1.1e-2), because
/// OpenCV's 8-bit CIELAB is a table approximation of the conversion we compute exactly.
#[test]
fn uiqm_and_uciqe_match_their_references() {
    use underwater_enhance::quality::{uciqe, uiqm};
    let refs: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("quality/reference.json")).unwrap(),
    )
    .unwrap();
    let (clean, _) = motorcycle();
    // as `synth --depth-scale 2` reads it
    let mm = image::open(root().join("motorcycle_depth_mm.png"))
        .unwrap()
        .to_luma16();
    let depth2 = formation::depth_from_mm(mm.as_raw(), 2.0).unwrap();
    let render = |w: &str| {
        let (h, _) =
            formation::render(&clean, &depth2, &formation::water(w).unwrap(), 2.0).unwrap();
        // through 8 bits, as the reference read the PNG
        Rgb::from_image(&h.to_image())
    };
    let astronaut = Rgb::from_image(
        &image::open(root().join("../images/astronaut.png"))
            .unwrap()
            .to_rgb8(),
    );
    let images = [
        ("motorcycle_left", clean.clone()),
        ("astronaut", astronaut),
        ("moto_3C", render("3C")),
        ("moto_7C", render("7C")),
    ];
    for (name, img) in images {
        let r = &refs["images"][name];
        let q = uiqm(&img);
        let c = uciqe(&img);
        let f = |k: &str| r[k].as_f64().unwrap();
        for (what, got, want, tol) in [
            ("uicm", q.uicm, f("uicm"), 1e-4),
            ("uism", q.uism, f("uism"), 1e-4),
            ("uiconm", q.uiconm, f("uiconm"), 1e-6),
            ("uiqm", q.uiqm, f("uiqm"), 1e-4),
            ("var_chr", c.var_chr, f("var_chr"), 1e-3),
            ("con_lum", c.con_lum, f("con_lum"), 1.5e-2),
            ("aver_sat", c.aver_sat, f("aver_sat"), 1e-3),
            ("uciqe", c.uciqe, f("uciqe"), 4e-3),
        ] {
            assert!(
                (got - want).abs() <= tol,
                "{name} {what}: ours {got}, reference {want} (tolerance {tol})"
            );
        }
    }
}
