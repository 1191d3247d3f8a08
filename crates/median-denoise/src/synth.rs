//! Synthetic structured-light images with known geometry, and the stripe-centre measure.
//!
//! [`stripes`]: horizontal laser lines `y_c(x) = y0 + a·sin(2πx/P + φ)` with a Gaussian
//! cross-section, bright enough that their cores saturate at 255, over a textured background
//! that clips to 0 in its dark patches (camera black level): both kinds of *true* 0/255
//! regions that an impulse filter must not erode. [`fringes`]: an over-exposed sinusoidal
//! fringe pattern (clipped at 0 and 255). [`centre_error`]: grey-centroid per column.
use core_math::rng::SplitMix64;
use image::{GrayImage, Luma};

use crate::error::{Error, Result};

/// Parameters of [`stripes`]. Defaults: 512 × 512, 6 lines, σ = 2.2 px, peak 600 (cores
/// saturated over about ±2.6 px), background 35 ± 30 with 3 LSB grain, seed 1.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default))]
pub struct StripeParams {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Number of lines.
    pub lines: usize,
    /// Gaussian σ of the cross-section, pixels.
    pub sigma: f64,
    /// Peak intensity above the background before clipping (> 255 saturates the core).
    pub peak: f64,
    /// Mean background level.
    pub background: f64,
    /// Amplitude of the smooth background texture (it clips at 0 where it dips below).
    pub texture: f64,
    /// Uniform grain amplitude (± LSB).
    pub grain: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for StripeParams {
    fn default() -> Self {
        StripeParams {
            width: 512,
            height: 512,
            lines: 6,
            sigma: 2.2,
            peak: 600.0,
            background: 35.0,
            texture: 30.0,
            grain: 3.0,
            seed: 1,
        }
    }
}

/// A stripe image and the true centre `y_c(x)` of each line at each column.
#[derive(Clone, Debug)]
pub struct Stripes {
    /// The image.
    pub image: GrayImage,
    /// `centres[line][x]`: true centre row (sub-pixel) of each line at each column.
    pub centres: Vec<Vec<f64>>,
    /// Half-height of the band around each centre searched by [`centre_error`].
    pub band: f64,
}

fn texture(rng: &mut SplitMix64) -> impl Fn(f64, f64) -> f64 + use<> {
    let waves: Vec<(f64, f64, f64, f64)> = (0..6)
        .map(|_| {
            let a = rng.uniform() * std::f64::consts::TAU;
            let f = 0.006 + 0.03 * rng.uniform();
            (
                f * a.cos(),
                f * a.sin(),
                rng.uniform() * std::f64::consts::TAU,
                1.0,
            )
        })
        .collect();
    move |x, y| {
        waves
            .iter()
            .map(|&(kx, ky, ph, a)| a * (std::f64::consts::TAU * (kx * x + ky * y) + ph).sin())
            .sum::<f64>()
            / (waves.len() as f64).sqrt()
    }
}

/// Renders laser stripes.
///
/// Errors: a zero size, no lines, non-positive σ.
pub fn stripes(p: &StripeParams) -> Result<Stripes> {
    crate::error::non_empty(p.width, p.height)?;
    if p.lines == 0 || p.sigma.is_nan() || p.sigma <= 0.0 || !p.peak.is_finite() {
        return Err(Error::InvalidParameter {
            name: "lines / sigma / peak",
            value: p.sigma,
            reason: "need ≥ 1 line, σ > 0 and a finite peak",
        });
    }
    let mut rng = SplitMix64::new(p.seed);
    let tex = texture(&mut rng);
    let (w, h) = (p.width as f64, p.height as f64);
    let pitch = h / p.lines as f64;
    let lines: Vec<(f64, f64, f64, f64)> = (0..p.lines)
        .map(|k| {
            let y0 = pitch * (k as f64 + 0.5);
            let amp = 0.25 * pitch * rng.uniform();
            let period = w * (0.4 + 0.8 * rng.uniform());
            (y0, amp, period, rng.uniform() * std::f64::consts::TAU)
        })
        .collect();
    let centre = |l: &(f64, f64, f64, f64), x: f64| {
        l.0 + l.1 * (std::f64::consts::TAU * x / l.2 + l.3).sin()
    };
    let mut grain = SplitMix64::new(p.seed ^ 0xA5A5);
    let image = GrayImage::from_fn(p.width, p.height, |x, y| {
        let (xf, yf) = (x as f64, y as f64);
        let mut v = p.background + p.texture * tex(xf, yf);
        for l in &lines {
            let d = yf - centre(l, xf);
            v += p.peak * (-0.5 * d * d / (p.sigma * p.sigma)).exp();
        }
        v += p.grain * (2.0 * grain.uniform() - 1.0);
        Luma([v.round().clamp(0.0, 255.0) as u8])
    });
    let centres = lines
        .iter()
        .map(|l| (0..p.width).map(|x| centre(l, x as f64)).collect())
        .collect();
    Ok(Stripes {
        image,
        centres,
        band: (4.0 * p.sigma).min(0.45 * pitch),
    })
}

/// An over-exposed vertical fringe pattern `128 + 180·cos(2πx/P + φ(y))`, `P = 24` px, with a
/// slow phase bend `φ(y)` and ±3 LSB grain, clipped to [0, 255].
///
/// Errors: a zero size.
pub fn fringes(width: u32, height: u32, seed: u64) -> Result<GrayImage> {
    crate::error::non_empty(width, height)?;
    let mut g = SplitMix64::new(seed);
    Ok(GrayImage::from_fn(width, height, |x, y| {
        let (xf, yf) = (x as f64, y as f64);
        let phi = 2.5 * (yf / height as f64 * std::f64::consts::PI).sin();
        let v = 128.0
            + 180.0 * (std::f64::consts::TAU * xf / 24.0 + phi).cos()
            + 3.0 * (2.0 * g.uniform() - 1.0);
        Luma([v.round().clamp(0.0, 255.0) as u8])
    }))
}

/// Grey-centroid of one line at one column: over the rows within `band` of the true centre,
/// `Σ y·(I − t) / Σ (I − t)` for the samples above the threshold `t`; `None` if none is above.
pub fn centroid(img: &GrayImage, x: u32, centre: f64, band: f64, threshold: f64) -> Option<f64> {
    let y0 = (centre - band).floor().max(0.0) as u32;
    let y1 = ((centre + band).ceil() as u32).min(img.height() - 1);
    let (mut s, mut sy) = (0.0, 0.0);
    for y in y0..=y1 {
        let v = img.get_pixel(x, y)[0] as f64 - threshold;
        if v > 0.0 {
            s += v;
            sy += v * y as f64;
        }
    }
    (s > 0.0).then(|| sy / s)
}

/// Mean and maximum absolute stripe-centre error (pixels) of `img` over every line and
/// column, by [`centroid`] with threshold 128; columns where no sample exceeds it count as
/// missed (their number is returned third).
pub fn centre_error(img: &GrayImage, s: &Stripes) -> (f64, f64, usize) {
    let (mut sum, mut max, mut n, mut missed) = (0.0, 0.0f64, 0usize, 0usize);
    for line in &s.centres {
        for (x, &c) in line.iter().enumerate() {
            match centroid(img, x as u32, c, s.band, 128.0) {
                Some(m) => {
                    let e = (m - c).abs();
                    sum += e;
                    max = max.max(e);
                    n += 1;
                }
                None => missed += 1,
            }
        }
    }
    (if n > 0 { sum / n as f64 } else { f64::NAN }, max, missed)
}
