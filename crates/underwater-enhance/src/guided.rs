//! The guided filter (He, Sun & Tang 2013), O(N) by box means, and its subsampled fast
//! variant (He & Sun 2015).
//!
//! With guide `I`, input `p`, box means `m(·)` over the clipped `(2r+1)²` window:
//! `a = (m(Ip) − m(I)m(p)) / (m(I²) − m(I)² + ε)`, `b = m(p) − a·m(I)`,
//! `q = m(a)·I + m(b)`. The fast variant computes `a` and `b` on images box-averaged by `s`
//! with radius `r/s` and upsamples `m(a)`, `m(b)` bilinearly before `q = m(a)·I + m(b)`.
use core_math::window::box_mean;
use rayon::prelude::*;

use crate::error::{Error, positive};
use crate::planes::box_downsample;

fn check(guide: &[f32], p: &[f32], w: usize, h: usize, eps: f32) -> Result<(), Error> {
    for (what, got) in [("guide", guide.len()), ("input", p.len())] {
        if got != w * h || w == 0 || h == 0 {
            return Err(Error::Length {
                what,
                width: w,
                height: h,
                expected: w * h,
                got,
            });
        }
    }
    positive("eps", f64::from(eps))?;
    Ok(())
}

fn mean(x: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    // the sizes are checked by the callers, so the kernel cannot fail
    box_mean(x, w, h, r)
        .unwrap_or_else(|_| vec![0.0; x.len()])
        .into_iter()
        .map(|v| v as f32)
        .collect()
}

/// The coefficients `(m(a), m(b))` of the filter.
fn coefficients(
    guide: &[f32],
    p: &[f32],
    w: usize,
    h: usize,
    r: usize,
    eps: f32,
) -> (Vec<f32>, Vec<f32>) {
    let mi = mean(guide, w, h, r);
    let mp = mean(p, w, h, r);
    let ii: Vec<f32> = guide.iter().map(|v| v * v).collect();
    let ip: Vec<f32> = guide.iter().zip(p).map(|(a, b)| a * b).collect();
    let mii = mean(&ii, w, h, r);
    let mip = mean(&ip, w, h, r);
    let mut a = vec![0.0f32; w * h];
    let mut b = vec![0.0f32; w * h];
    for i in 0..w * h {
        let var = (mii[i] - mi[i] * mi[i]).max(0.0);
        let cov = mip[i] - mi[i] * mp[i];
        a[i] = cov / (var + eps);
        b[i] = mp[i] - a[i] * mi[i];
    }
    (mean(&a, w, h, r), mean(&b, w, h, r))
}

/// The output `q = m(a)·I + m(b)` from the (averaged) coefficients.
fn apply(guide: &[f32], a: &[f32], b: &[f32]) -> Vec<f32> {
    guide
        .par_iter()
        .zip(a.par_iter().zip(b))
        .map(|(i, (a, b))| a * i + b)
        .collect()
}

/// Filters `p` guided by `guide` (both `w × h`), radius `r`, regulariser `eps` (> 0).
pub fn guided_filter(
    guide: &[f32],
    p: &[f32],
    w: usize,
    h: usize,
    r: usize,
    eps: f32,
) -> Result<Vec<f32>, Error> {
    check(guide, p, w, h, eps)?;
    let (ma, mb) = coefficients(guide, p, w, h, r, eps);
    Ok(apply(guide, &ma, &mb))
}

/// `q = m(a)·I + m(b)` with `m(a)`, `m(b)` given as `ws × hs` images of block means (block
/// centres at `(k + ½)·s − ½`) and upsampled bilinearly to `w × h` (clamped at the borders) on
/// the fly: no full-resolution coefficient planes.
#[allow(clippy::too_many_arguments)]
fn upsample_apply(
    guide: &[f32],
    a: &[f32],
    b: &[f32],
    ws: usize,
    hs: usize,
    w: usize,
    h: usize,
    s: usize,
    out: &mut Vec<f32>,
) {
    let coord = |i: usize, n: usize| {
        let u = ((i as f32 + 0.5) / s as f32 - 0.5).clamp(0.0, (n - 1) as f32);
        let i0 = u.floor() as usize;
        (i0, (i0 + 1).min(n - 1), u - i0 as f32)
    };
    let xs: Vec<_> = (0..w).map(|i| coord(i, ws)).collect();
    out.resize(w * h, 0.0);
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let (y0, y1, fy) = coord(y, hs);
        let lerp_rows = |x: &[f32]| {
            let (r0, r1) = (&x[y0 * ws..(y0 + 1) * ws], &x[y1 * ws..(y1 + 1) * ws]);
            // the row of the coarse image at this y, then along x per pixel
            r0.iter()
                .zip(r1)
                .map(|(t, u)| t + (u - t) * fy)
                .collect::<Vec<f32>>()
        };
        let (ra, rb) = (lerp_rows(a), lerp_rows(b));
        let g = &guide[y * w..(y + 1) * w];
        for ((o, &(x0, x1, fx)), &i) in row.iter_mut().zip(&xs).zip(g) {
            let ma = ra[x0] + (ra[x1] - ra[x0]) * fx;
            let mb = rb[x0] + (rb[x1] - rb[x0]) * fx;
            *o = ma * i + mb;
        }
    });
}

/// The fast guided filter: coefficients at `1/s` resolution (radius `max(1, r/s)`), then
/// upsampled. `s = 1` is [`guided_filter`].
pub fn fast_guided_filter(
    guide: &[f32],
    p: &[f32],
    w: usize,
    h: usize,
    r: usize,
    eps: f32,
    s: usize,
) -> Result<Vec<f32>, Error> {
    let mut out = Vec::new();
    fast_guided_filter_into(guide, p, w, h, r, eps, s, &mut out)?;
    Ok(out)
}

/// [`fast_guided_filter`] into `out` (resized, its allocation reused; for `s > 1` the only
/// full-resolution plane written).
#[allow(clippy::too_many_arguments)]
pub fn fast_guided_filter_into(
    guide: &[f32],
    p: &[f32],
    w: usize,
    h: usize,
    r: usize,
    eps: f32,
    s: usize,
    out: &mut Vec<f32>,
) -> Result<(), Error> {
    check(guide, p, w, h, eps)?;
    if s <= 1 {
        *out = guided_filter(guide, p, w, h, r, eps)?;
        return Ok(());
    }
    let (gs, ws, hs) = box_downsample(guide, w, h, s);
    let (ps, _, _) = box_downsample(p, w, h, s);
    let (ma, mb) = coefficients(&gs, &ps, ws, hs, (r / s).max(1), eps);
    upsample_apply(guide, &ma, &mb, ws, hs, w, h, s, out);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, window by window (clipped), in f64.
    fn naive(guide: &[f32], p: &[f32], w: usize, h: usize, r: usize, eps: f64) -> Vec<f64> {
        let win = |x: usize, y: usize| {
            let (x0, x1) = (x.saturating_sub(r), (x + r).min(w - 1));
            let (y0, y1) = (y.saturating_sub(r), (y + r).min(h - 1));
            (x0..=x1).flat_map(move |xx| (y0..=y1).map(move |yy| yy * w + xx))
        };
        let mut a = vec![0.0; w * h];
        let mut b = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let idx: Vec<usize> = win(x, y).collect();
                let n = idx.len() as f64;
                let mi = idx.iter().map(|&k| f64::from(guide[k])).sum::<f64>() / n;
                let mp = idx.iter().map(|&k| f64::from(p[k])).sum::<f64>() / n;
                let var = idx
                    .iter()
                    .map(|&k| (f64::from(guide[k]) - mi).powi(2))
                    .sum::<f64>()
                    / n;
                let cov = idx
                    .iter()
                    .map(|&k| (f64::from(guide[k]) - mi) * (f64::from(p[k]) - mp))
                    .sum::<f64>()
                    / n;
                a[y * w + x] = cov / (var + eps);
                b[y * w + x] = mp - a[y * w + x] * mi;
            }
        }
        (0..w * h)
            .map(|k| {
                let (x, y) = (k % w, k / w);
                let idx: Vec<usize> = win(x, y).collect();
                let n = idx.len() as f64;
                let ma = idx.iter().map(|&j| a[j]).sum::<f64>() / n;
                let mb = idx.iter().map(|&j| b[j]).sum::<f64>() / n;
                ma * f64::from(guide[k]) + mb
            })
            .collect()
    }

    fn noise(n: usize, seed: u64) -> Vec<f32> {
        let mut u = core_math::rng::SplitMix64::new(seed);
        (0..n).map(|_| u.uniform() as f32).collect()
    }

    #[test]
    fn guided_filter_equals_the_definition() {
        for (w, h, r) in [(17, 11, 2), (9, 23, 4), (5, 5, 7)] {
            let g = noise(w * h, 1);
            let p = noise(w * h, 2);
            let want = naive(&g, &p, w, h, r, 1e-2);
            let got = guided_filter(&g, &p, w, h, r, 1e-2).unwrap();
            for (a, b) in got.iter().zip(&want) {
                assert!(
                    (f64::from(*a) - b).abs() < 2e-4,
                    "{a} vs {b} ({w}×{h}, r {r})"
                );
            }
        }
    }

    #[test]
    fn properties_edges_kept_and_constants_fixed() {
        // filtering a constant gives the constant; filtering the guide with tiny ε keeps it
        let (w, h) = (32, 24);
        let g: Vec<f32> = (0..w * h)
            .map(|k| if k % w < 16 { 0.1 } else { 0.9 })
            .collect();
        let c = vec![0.4f32; w * h];
        let q = guided_filter(&g, &c, w, h, 4, 1e-3).unwrap();
        assert!(q.iter().all(|v| (v - 0.4).abs() < 1e-5));
        let q = guided_filter(&g, &g, w, h, 4, 1e-6).unwrap();
        assert!(
            q.iter().zip(&g).all(|(a, b)| (a - b).abs() < 1e-3),
            "the step edge survives"
        );
    }

    #[test]
    fn fast_variant_approximates_the_exact_filter() {
        let (w, h) = (96, 64);
        // smooth guide and input: the subsampled coefficients are close
        let g: Vec<f32> = (0..w * h)
            .map(|k| ((k % w) as f32 / 40.0).sin() * 0.4 + 0.5)
            .collect();
        let p: Vec<f32> = (0..w * h)
            .map(|k| ((k / w) as f32 / 30.0).cos() * 0.3 + 0.5)
            .collect();
        let exact = guided_filter(&g, &p, w, h, 8, 1e-3).unwrap();
        let fast = fast_guided_filter(&g, &p, w, h, 8, 1e-3, 4).unwrap();
        let rms = (exact
            .iter()
            .zip(&fast)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f32>()
            / (w * h) as f32)
            .sqrt();
        assert!(rms < 0.01, "{rms}");
        assert_eq!(fast_guided_filter(&g, &p, w, h, 8, 1e-3, 1).unwrap(), exact);
        assert!(guided_filter(&g, &p, w, h, 8, 0.0).is_err());
    }
}
