//! The no-reference underwater quality measures UIQM (Panetta, Gao & Agaian 2016) and UCIQE
//! (Yang & Sowmya 2015), pinned to the reference implementations most papers report with.
//!
//! Implementations of both differ widely (colour spaces, trimming, block sizes, even
//! coefficients), so numbers are only comparable under one definition. We follow, quirks
//! included:
//!
//! - **UIQM**: `uqim_utils.py` of FUnIE-GAN (Islam et al. 2020; the copy in
//!   `Owen718/Image-quality-measure-method`, commit `48c61f9`), on 8-bit RGB values:
//!   `UIQM = 0.0282·UICM + 0.2953·UISM + 3.5753·UIConM`.
//!   UICM: α-trimmed (10 % each side) mean of `RG = R − G` and `YB = (R+G)/2 − B` (the sum runs
//!   from index `⌈0.1K⌉ + 1`, as the reference's does), variances about it over all pixels,
//!   `−0.0268·√(μ²_RG + μ²_YB) + 0.1586·√(σ²_RG + σ²_YB)`. UISM: per channel the Sobel
//!   magnitude (scipy's `ndimage.sobel`, mirror borders) scaled to a maximum of 255, times the
//!   channel, then EME over 10 × 10 blocks (`2/(k₁k₂) Σ ln(max/min)`, blocks with a zero skipped),
//!   weighted 0.299 / 0.587 / 0.144 (the reference's 0.144 for blue, not 0.114). UIConM:
//!   `−1/(k₁k₂) Σ (max−min)/(max+min) · ln((max−min)/(max+min))` over 10 × 10 × 3 blocks.
//!   Arithmetic in `f32` where the reference's NumPy arrays are `float32`.
//! - **UCIQE**: `UCIQE.py` of JOU-UIP (commit `02a3cf3`), the Python port of the authors'
//!   MATLAB code: OpenCV's 8-bit CIELAB (`L·255/100`, `a + 128`, `b + 128`) divided by 255;
//!   chroma `√(a² + b²)` (on the offset values, as the reference), saturation
//!   `chroma/√(chroma² + L²)`, `σ_c = √(mean |1 − (mean chroma / chroma)²|)`, luminance contrast
//!   from a 65,536-bin histogram (first bin with CDF > 1 % and ≥ 99 %, each minus one, over
//!   65,535), `UCIQE = 0.4680·σ_c + 0.2745·con_l + 0.2576·μ_s`.
//!
//! Both are tested against values the two reference scripts computed on four images
//! (`tests/it`: the clean motorcycle, astronaut, and the motorcycle rendered in 3C and 7C).
//! Our CIELAB is computed in floating point and rounded to OpenCV's 8-bit encoding; OpenCV's
//! own 8-bit path uses lookup tables, so a few pixels differ by one level. Measured on the
//! four images: UIQM and its terms agree to the last digit; UCIQE within 2.9e-3 (its
//! luminance contrast within 1.1e-2, its chroma spread and saturation within 6e-4).

use crate::color::srgb_to_lab;
use crate::planes::Rgb;

/// UIQM and its three terms.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Uiqm {
    /// The colourfulness term.
    pub uicm: f64,
    /// The sharpness term.
    pub uism: f64,
    /// The contrast term.
    pub uiconm: f64,
    /// `0.0282·UICM + 0.2953·UISM + 3.5753·UIConM`.
    pub uiqm: f64,
}

/// UCIQE and its three terms.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Uciqe {
    /// Chroma spread σ_c.
    pub var_chr: f64,
    /// Luminance contrast con_l.
    pub con_lum: f64,
    /// Mean saturation μ_s.
    pub aver_sat: f64,
    /// `0.4680·σ_c + 0.2745·con_l + 0.2576·μ_s`.
    pub uciqe: f64,
}

fn bytes(img: &Rgb) -> [Vec<f32>; 3] {
    img.c.clone().map(|p| {
        p.iter()
            .map(|v| (v.clamp(0.0, 1.0) * 255.0).round())
            .collect()
    })
}

/// α-trimmed mean as the reference computes it (sorted, `f32` accumulation).
fn trimmed_mean(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    let k = v.len();
    let tl = (0.1 * k as f64).ceil() as usize;
    let tr = (0.1 * k as f64).floor() as usize;
    let weight = (1.0 / (k - tl - tr) as f64) as f32;
    let (s, e) = (tl + 1, k - tr);
    let sum = v[s.min(e)..e].iter().fold(0f32, |a, &b| a + b);
    weight * sum
}

fn uicm(c: &[Vec<f32>; 3]) -> f64 {
    let rg: Vec<f32> = c[0].iter().zip(&c[1]).map(|(r, g)| r - g).collect();
    let yb: Vec<f32> = (0..c[0].len())
        .map(|i| (c[0][i] + c[1][i]) / 2.0 - c[2][i])
        .collect();
    let var = |v: &[f32], mu: f32| {
        v.iter().map(|&x| f64::from(x - mu).powi(2)).sum::<f64>() / v.len() as f64
    };
    let mrg = trimmed_mean(rg.clone());
    let myb = trimmed_mean(yb.clone());
    let l = (f64::from(mrg).powi(2) + f64::from(myb).powi(2)).sqrt();
    let r = (var(&rg, mrg) + var(&yb, myb)).sqrt();
    -0.0268 * l + 0.1586 * r
}

/// scipy's `correlate1d` with mode `reflect` (`d c b a | a b c d`), `f64` inside, `f32` out.
fn correlate(x: &[f32], w: usize, h: usize, k: [f64; 3], along_rows: bool) -> Vec<f32> {
    let mut out = vec![0f32; w * h];
    let refl = |i: isize, n: usize| -> usize {
        if i < 0 {
            (-i - 1) as usize
        } else if i as usize >= n {
            2 * n - 1 - i as usize
        } else {
            i as usize
        }
    };
    for y in 0..h {
        for xx in 0..w {
            let mut s = 0f64;
            for (j, kj) in k.iter().enumerate() {
                let d = j as isize - 1;
                let (yy, xq) = if along_rows {
                    (refl(y as isize + d, h), xx)
                } else {
                    (y, refl(xx as isize + d, w))
                };
                s += kj * f64::from(x[yy * w + xq]);
            }
            out[y * w + xx] = s as f32;
        }
    }
    out
}

/// scipy's `ndimage.sobel(x, axis)`: derivative along `axis`, smoothing along the other.
fn sobel(x: &[f32], w: usize, h: usize, axis_rows: bool) -> Vec<f32> {
    let d = correlate(x, w, h, [-1.0, 0.0, 1.0], axis_rows);
    correlate(&d, w, h, [1.0, 2.0, 1.0], !axis_rows)
}

/// Full 10 × 10 blocks: (count across, count down, weight denominators k₁k₂ as floats).
fn blocks(w: usize, h: usize) -> (usize, usize, f64) {
    let (k1, k2) = (w as f64 / 10.0, h as f64 / 10.0);
    (k1 as usize, k2 as usize, k1 * k2)
}

fn eme(x: &[f32], w: usize, h: usize) -> f64 {
    let (n1, n2, kk) = blocks(w, h);
    let mut val = 0f64;
    for l in 0..n1 {
        for k in 0..n2 {
            let (mut mx, mut mn) = (f32::MIN, f32::MAX);
            for y in k * 10..(k + 1) * 10 {
                for v in &x[y * w + l * 10..y * w + (l + 1) * 10] {
                    mx = mx.max(*v);
                    mn = mn.min(*v);
                }
            }
            if mn != 0.0 && mx != 0.0 {
                val += f64::from(mx / mn).ln();
            }
        }
    }
    2.0 / kk * val
}

fn uism(c: &[Vec<f32>; 3], w: usize, h: usize) -> f64 {
    let lambda = [0.299, 0.587, 0.144];
    (0..3)
        .map(|i| {
            let dx = sobel(&c[i], w, h, true);
            let dy = sobel(&c[i], w, h, false);
            let mut mag: Vec<f32> = dx.iter().zip(&dy).map(|(a, b)| a.hypot(*b)).collect();
            let max = mag.iter().copied().fold(0f32, f32::max);
            let scale = (255.0 / f64::from(max)) as f32;
            mag.iter_mut().for_each(|m| *m *= scale);
            let edge: Vec<f32> = mag.iter().zip(&c[i]).map(|(m, v)| m * v).collect();
            lambda[i] * eme(&edge, w, h)
        })
        .sum()
}

fn uiconm(c: &[Vec<f32>; 3], w: usize, h: usize) -> f64 {
    let (n1, n2, kk) = blocks(w, h);
    let mut val = 0f64;
    for l in 0..n1 {
        for k in 0..n2 {
            let (mut mx, mut mn) = (f32::MIN, f32::MAX);
            for plane in c {
                for y in k * 10..(k + 1) * 10 {
                    for v in &plane[y * w + l * 10..y * w + (l + 1) * 10] {
                        mx = mx.max(*v);
                        mn = mn.min(*v);
                    }
                }
            }
            let (top, bot) = (mx - mn, mx + mn);
            if top != 0.0 && bot != 0.0 {
                let q = f64::from(top / bot);
                val += q * q.ln();
            }
        }
    }
    -1.0 / kk * val
}

/// UIQM of an image (values in [0, 1], taken as 8-bit).
pub fn uiqm(img: &Rgb) -> Uiqm {
    let c = bytes(img);
    let (w, h) = (img.width, img.height);
    let (a, b, d) = (uicm(&c), uism(&c, w, h), uiconm(&c, w, h));
    Uiqm {
        uicm: a,
        uism: b,
        uiconm: d,
        uiqm: 0.0282 * a + 0.2953 * b + 3.5753 * d,
    }
}

/// UCIQE of an image (values in [0, 1], taken as 8-bit sRGB).
pub fn uciqe(img: &Rgb) -> Uciqe {
    let c = bytes(img);
    let n = img.len();
    let mut lum = Vec::with_capacity(n);
    let mut chr = Vec::with_capacity(n);
    let mut sat_sum = 0f64;
    for ((&r, &g), &bl) in c[0].iter().zip(&c[1]).zip(&c[2]) {
        let [l, a, b] = srgb_to_lab([r, g, bl].map(|v| f64::from(v) / 255.0));
        // OpenCV's 8-bit encoding, then the reference's division by 255
        let l8 = (l * 255.0 / 100.0).round().clamp(0.0, 255.0) / 255.0;
        let a8 = (a + 128.0).round().clamp(0.0, 255.0) / 255.0;
        let b8 = (b + 128.0).round().clamp(0.0, 255.0) / 255.0;
        let ch = (a8 * a8 + b8 * b8).sqrt();
        sat_sum += ch / (ch * ch + l8 * l8).sqrt();
        lum.push(l8);
        chr.push(ch);
    }
    let nf = n as f64;
    let aver_sat = sat_sum / nf;
    let aver_chr = chr.iter().sum::<f64>() / nf;
    let var_chr = (chr
        .iter()
        .map(|c| (1.0 - (aver_chr / c).powi(2)).abs())
        .sum::<f64>()
        / nf)
        .sqrt();
    // numpy.histogram(lum, 65536) over [min, max]
    const BINS: usize = 65_536;
    let (lo, hi) = lum
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let con_lum = if hi > lo {
        let mut hist = vec![0u64; BINS];
        let norm = BINS as f64 / (hi - lo);
        let edge = |i: usize| lo + (hi - lo) * i as f64 / BINS as f64;
        for &v in &lum {
            let mut k = (((v - lo) * norm) as usize).min(BINS - 1);
            if v < edge(k) {
                k -= 1;
            } else if k + 1 < BINS && v >= edge(k + 1) {
                k += 1;
            }
            hist[k] += 1;
        }
        let mut cum = 0u64;
        let (mut ilow, mut ihigh) = (None, None);
        for (i, h) in hist.iter().enumerate() {
            cum += h;
            let cdf = cum as f64 / nf;
            if ilow.is_none() && cdf > 0.01 {
                ilow = Some(i);
            }
            if ihigh.is_none() && cdf >= 0.99 {
                ihigh = Some(i);
            }
        }
        let f = |i: Option<usize>| (i.unwrap_or(0) as f64 - 1.0) / (BINS - 1) as f64;
        f(ihigh) - f(ilow)
    } else {
        0.0
    };
    Uciqe {
        var_chr,
        con_lum,
        aver_sat,
        uciqe: 0.4680 * var_chr + 0.2745 * con_lum + 0.2576 * aver_sat,
    }
}
