//! White balance by a diagonal (von Kries) gain per channel.
//!
//! Each method estimates the illuminant `e_c`; the gains `g_c = ē / e_c` (`ē` the mean of the
//! three) keep the image's overall level. Gray world: `e_c` = mean of channel `c`;
//! shades of gray (Finlayson & Trezzi 2004): the Minkowski `p`-mean (p = 6 by default);
//! white patch: the channel's 99th percentile (a robust maximum).
use rayon::prelude::*;
use serde::Serialize;

use crate::planes::Rgb;

/// A white-balance method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum WhiteBalance {
    /// Channel means.
    GrayWorld,
    /// Minkowski `p`-means.
    ShadesOfGray(f32),
    /// Channel percentiles (0-1).
    WhitePatch(f32),
}

/// The illuminant estimate `e_c`.
pub fn illuminant(img: &Rgb, m: WhiteBalance) -> [f32; 3] {
    let n = img.len().max(1) as f64;
    let e: Vec<f32> = img
        .c
        .par_iter()
        .map(|c| {
            match m {
                WhiteBalance::GrayWorld => {
                    (c.iter().map(|&v| f64::from(v)).sum::<f64>() / n) as f32
                }
                WhiteBalance::ShadesOfGray(p) => {
                    let p = f64::from(p.max(1.0));
                    // whole exponents (the default 6) by multiplication: powf per pixel dominated
                    let whole = (p.fract() == 0.0 && p <= 32.0).then_some(p as i32);
                    let sum: f64 = match whole {
                        Some(k) => c.iter().map(|&v| f64::from(v.max(0.0)).powi(k)).sum(),
                        None => c.iter().map(|&v| f64::from(v.max(0.0)).powf(p)).sum(),
                    };
                    ((sum / n).powf(1.0 / p)) as f32
                }
                WhiteBalance::WhitePatch(q) => {
                    let mut v = c.clone();
                    let i = ((v.len() as f32 - 1.0) * q.clamp(0.0, 1.0)).round() as usize;
                    *v.select_nth_unstable_by(i, f32::total_cmp).1
                }
            }
        })
        .collect();
    [e[0], e[1], e[2]]
}

/// Applies the gains of `m` (channels whose estimate is 0 are left alone).
pub fn white_balance(img: &Rgb, m: WhiteBalance) -> Rgb {
    let e = illuminant(img, m);
    let mean = (e[0] + e[1] + e[2]) / 3.0;
    let mut out = img.clone();
    out.c.par_iter_mut().zip(e).for_each(|(plane, ek)| {
        if ek > 1e-6 {
            let g = mean / ek;
            plane.iter_mut().for_each(|v| *v = (*v * g).clamp(0.0, 1.0));
        }
    });
    out
}
