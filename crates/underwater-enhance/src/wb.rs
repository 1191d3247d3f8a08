//! White balance by a diagonal (von Kries) gain per channel.
//!
//! Each method estimates the illuminant `e_c`; the gains `g_c = ē / e_c` (`ē` the mean of the
//! three) keep the image's overall level. Gray world: `e_c` = mean of channel `c`;
//! shades of gray (Finlayson & Trezzi 2004): the Minkowski `p`-mean (p = 6 by default);
//! white patch: the channel's 99th percentile (a robust maximum).
use rayon::prelude::*;

use crate::planes::Rgb;

/// A white-balance method.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum WhiteBalance {
    /// Channel means.
    GrayWorld,
    /// Minkowski `p`-means.
    ShadesOfGray(f32),
    /// Channel percentiles (0-1).
    WhitePatch(f32),
}

/// `Σ f(v)` over a plane: parallel chunks of 4,096 values, each summed in eight `f32` lanes
/// (vectorised; ≤ 512 terms of at most 1 per lane), the chunks in `f64`.
fn plane_sum(c: &[f32], f: impl Fn(f32) -> f32 + Sync) -> f64 {
    c.par_chunks(1 << 12)
        .map(|ch| {
            let mut acc = [0f32; 8];
            let mut it = ch.chunks_exact(8);
            for x in &mut it {
                for k in 0..8 {
                    acc[k] += f(x[k]);
                }
            }
            let tail: f32 = it.remainder().iter().map(|&v| f(v)).sum();
            f64::from(acc.iter().sum::<f32>() + tail)
        })
        .sum()
}

/// The illuminant estimate `e_c`.
pub fn illuminant(img: &Rgb, m: WhiteBalance) -> [f32; 3] {
    let n = img.len().max(1) as f64;
    let one = |c: &Vec<f32>| -> f32 {
        match m {
            WhiteBalance::GrayWorld => (plane_sum(c, |v| v) / n) as f32,
            WhiteBalance::ShadesOfGray(p) => {
                let p = p.max(1.0);
                // whole exponents (the default 6) by multiplication: powf per pixel dominated
                let whole = (p.fract() == 0.0 && p <= 32.0).then_some(p as i32);
                // the default exponent unrolled (a runtime `powi` is a call per pixel)
                let sum = match whole {
                    Some(6) => plane_sum(c, |v| {
                        let v2 = v.max(0.0) * v.max(0.0);
                        v2 * v2 * v2
                    }),
                    Some(k) => plane_sum(c, |v| v.max(0.0).powi(k)),
                    None => plane_sum(c, |v| v.max(0.0).powf(p)),
                };
                ((sum / n).powf(1.0 / f64::from(p))) as f32
            }
            WhiteBalance::WhitePatch(q) => {
                let mut v = c.clone();
                let i = ((v.len() as f32 - 1.0) * q.clamp(0.0, 1.0)).round() as usize;
                *v.select_nth_unstable_by(i, f32::total_cmp).1
            }
        }
    };
    [one(&img.c[0]), one(&img.c[1]), one(&img.c[2])]
}

/// Applies the gains of `m` in place (channels whose estimate is 0 are left alone).
pub fn white_balance_in_place(img: &mut Rgb, m: WhiteBalance) {
    let e = illuminant(img, m);
    let mean = (e[0] + e[1] + e[2]) / 3.0;
    for (plane, ek) in img.c.iter_mut().zip(e) {
        if ek > 1e-6 {
            let g = mean / ek;
            plane
                .par_chunks_mut(1 << 14)
                .for_each(|ch| ch.iter_mut().for_each(|v| *v = (*v * g).clamp(0.0, 1.0)));
        }
    }
}

/// Applies the gains of `m` (channels whose estimate is 0 are left alone).
pub fn white_balance(img: &Rgb, m: WhiteBalance) -> Rgb {
    let mut out = img.clone();
    white_balance_in_place(&mut out, m);
    out
}
