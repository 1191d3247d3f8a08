//! `median-denoise`: remove salt-and-pepper noise, add it, or score filters.
//!
//! ```text
//! median-denoise denoise IN OUT [--method M] [--mask MASK.png]
//! median-denoise noise IN OUT --density D [--seed S] [--salt-ratio R] [--mask MASK.png]
//! median-denoise eval --clean CLEAN (--noisy NOISY | --density D [--seed S]) [--method M] [--json]
//! ```
//! Methods: improved (default), paper, median3, median5, median7, amf, dba, mdbutmf. Images:
//! 8/16-bit gray or colour PNG, TIFF, JPEG; the output keeps the input's depth and layout.
//! Bad input: one line on stderr, exit 1 (2 for usage).
use std::process::ExitCode;

use core_math::cli::{self, Args};
use image::{DynamicImage, GrayImage, ImageBuffer, Pixel};
use median_denoise::eval::{Scores, score, score_input, timed};
use median_denoise::noise::{SaltPepper, apply_dynamic};
use median_denoise::{Method, Sample, denoise_dynamic};
use serde_json::json;

const USAGE: &str = "usage: median-denoise denoise IN OUT [--method M] [--mask MASK.png]
       median-denoise noise IN OUT --density D [--seed S] [--salt-ratio R] [--mask MASK.png]
       median-denoise eval --clean CLEAN (--noisy NOISY | --density D [--seed S]) [--method M] [--json]
methods: improved (default), paper, median3, median5, median7, amf, dba, mdbutmf";

fn open(path: &str) -> Result<DynamicImage, String> {
    let img = image::open(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(format!("{path}: the image is empty"));
    }
    Ok(img)
}

fn save(img: &DynamicImage, path: &str) -> Result<(), String> {
    img.save(path)
        .map_err(|e| format!("cannot write {path}: {e}"))
}

fn save_mask(mask: &GrayImage, path: Option<String>) -> Result<(), String> {
    match path {
        Some(p) => mask.save(&p).map_err(|e| format!("cannot write {p}: {e}")),
        None => Ok(()),
    }
}

fn two_paths(a: &mut Args) -> Result<(String, String), String> {
    let i = a.remove_first().ok_or("missing IN")?;
    let o = a.remove_first().ok_or("missing OUT")?;
    if i.starts_with('-') || o.starts_with('-') {
        return Err("IN and OUT come before the flags".into());
    }
    Ok((i, o))
}

fn method(a: &mut Args) -> Result<Option<Method>, String> {
    a.take("--method")?
        .map(|m| m.parse::<Method>().map_err(|e| e.to_string()))
        .transpose()
}

fn denoise_cmd(mut a: Args) -> Result<String, String> {
    let m = method(&mut a)?.unwrap_or_default();
    let mask = a.take("--mask")?;
    let (i, o) = two_paths(&mut a)?;
    a.done()?;
    let img = open(&i)?;
    let t = std::time::Instant::now();
    let d = denoise_dynamic(&img, &m).map_err(|e| e.to_string())?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    save(&d.image, &o)?;
    save_mask(&d.mask, mask)?;
    let flagged = d.mask.as_raw().iter().filter(|&&b| b != 0).count();
    Ok(format!(
        "{o}: {} × {}, method {}, {flagged} pixels treated as noise ({:.2} %), {ms:.1} ms",
        img.width(),
        img.height(),
        m.name(),
        100.0 * flagged as f64 / (img.width() as f64 * img.height() as f64)
    ))
}

fn noise_params(a: &mut Args) -> Result<Option<SaltPepper>, String> {
    let Some(d) = a.num("--density")? else {
        return Ok(None);
    };
    let seed = a.num("--seed")?.unwrap_or(1.0);
    let ratio = a.num("--salt-ratio")?.unwrap_or(0.5);
    for (name, v) in [("--density", d), ("--salt-ratio", ratio)] {
        if !(0.0..=1.0).contains(&v) {
            return Err(format!("{name} {v} must lie in [0, 1]"));
        }
    }
    if !(seed >= 0.0 && seed.fract() == 0.0 && seed < 2f64.powi(53)) {
        return Err(format!("--seed {seed} must be a non-negative integer"));
    }
    Ok(Some(SaltPepper {
        density: d,
        salt_ratio: ratio,
        seed: seed as u64,
    }))
}

fn noise_cmd(mut a: Args) -> Result<String, String> {
    let p = noise_params(&mut a)?.ok_or("--density D is required")?;
    let mask = a.take("--mask")?;
    let (i, o) = two_paths(&mut a)?;
    a.done()?;
    let img = open(&i)?;
    let (noisy, m) = apply_dynamic(&img, &p).map_err(|e| e.to_string())?;
    save(&noisy, &o)?;
    save_mask(&m, mask)?;
    let hit = m.as_raw().iter().filter(|&&b| b != 0).count();
    let lossy = std::path::Path::new(&o)
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "jpg" | "jpeg"));
    Ok(format!(
        "{o}: density {}, seed {}, {hit} pixels hit{}",
        p.density,
        p.seed,
        if lossy {
            " (warning: JPEG is lossy, the impulses will not stay exactly 0 and MAX; use PNG or TIFF)"
        } else {
            ""
        }
    ))
}

type Img<P> = ImageBuffer<P, Vec<<P as Pixel>::Subpixel>>;

/// Scores every method on one typed image; the true mask is the noise generator's, or the
/// pixels where NOISY differs from CLEAN.
fn eval_typed<P>(
    clean: &Img<P>,
    noisy: Option<Img<P>>,
    noise: Option<SaltPepper>,
    methods: &[Method],
) -> Result<Vec<(String, Scores)>, String>
where
    P: Pixel,
    P::Subpixel: Sample,
{
    let e = |x: median_denoise::Error| x.to_string();
    let (noisy, truth) = match (noisy, noise) {
        (Some(n), _) => {
            if n.dimensions() != clean.dimensions() {
                return Err(format!(
                    "NOISY is {:?}, CLEAN is {:?}",
                    n.dimensions(),
                    clean.dimensions()
                ));
            }
            let c = P::CHANNEL_COUNT as usize;
            let diff: Vec<u8> = n
                .as_raw()
                .chunks(c)
                .zip(clean.as_raw().chunks(c))
                .map(|(a, b)| if a != b { 255 } else { 0 })
                .collect();
            let t = GrayImage::from_raw(n.width(), n.height(), diff).ok_or("mask size")?;
            (n, t)
        }
        (None, Some(p)) => p.apply(clean).map_err(e)?,
        (None, None) => return Err("give --noisy NOISY or --density D".into()),
    };
    let mut rows = vec![(
        "noisy input".to_string(),
        score_input(clean, &noisy, &truth).map_err(e)?,
    )];
    for m in methods {
        let (d, ms) = timed(&noisy, m).map_err(e)?;
        rows.push((m.name(), score(clean, &d, &truth, ms).map_err(e)?));
    }
    Ok(rows)
}

fn eval_cmd(mut a: Args) -> Result<String, String> {
    let clean_path = a.take("--clean")?.ok_or("--clean CLEAN is required")?;
    let noisy_path = a.take("--noisy")?;
    let noise = noise_params(&mut a)?;
    let methods = match method(&mut a)? {
        Some(m) => vec![m],
        None => Method::all(),
    };
    let as_json = a.flag("--json");
    a.done()?;
    if noisy_path.is_some() && noise.is_some() {
        return Err("give either --noisy or --density, not both".into());
    }
    let clean = open(&clean_path)?;
    let noisy = noisy_path.as_deref().map(open).transpose()?;
    let rows = match &clean {
        DynamicImage::ImageLuma8(c) => eval_typed(c, noisy.map(|n| n.to_luma8()), noise, &methods)?,
        DynamicImage::ImageLuma16(c) => {
            eval_typed(c, noisy.map(|n| n.to_luma16()), noise, &methods)?
        }
        DynamicImage::ImageRgb16(_) | DynamicImage::ImageRgba16(_) => eval_typed(
            &clean.to_rgb16(),
            noisy.map(|n| n.to_rgb16()),
            noise,
            &methods,
        )?,
        _ => eval_typed(
            &clean.to_rgb8(),
            noisy.map(|n| n.to_rgb8()),
            noise,
            &methods,
        )?,
    };
    if as_json {
        let v: Vec<_> = rows
            .iter()
            .map(|(n, s)| {
                json!({"method": n, "psnr": s.psnr, "psnr_paper": s.psnr_paper, "nmse": s.nmse,
                       "ssim": s.ssim, "precision": s.precision, "recall": s.recall,
                       "milliseconds": s.millis})
            })
            .collect();
        return serde_json::to_string_pretty(&v).map_err(|e| e.to_string());
    }
    let mut out = format!(
        "{:<12} {:>9} {:>10} {:>10} {:>7} {:>9} {:>7} {:>9}\n",
        "method", "PSNR dB", "eq.14 dB", "NMSE", "SSIM", "precision", "recall", "ms"
    );
    for (n, s) in &rows {
        out.push_str(&format!(
            "{n:<12} {:>9.2} {:>10.2} {:>10.3e} {:>7.4} {:>9.4} {:>7.4} {:>9.1}\n",
            s.psnr, s.psnr_paper, s.nmse, s.ssim, s.precision, s.recall, s.millis
        ));
    }
    Ok(out.trim_end().to_string())
}

fn main() -> ExitCode {
    cli::run(
        "median-denoise",
        USAGE,
        &[
            ("denoise", denoise_cmd),
            ("noise", noise_cmd),
            ("eval", eval_cmd),
        ],
    )
}
