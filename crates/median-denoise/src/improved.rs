//! Our default filter ([`crate::Method::Improved`]): an impulse detector that keeps real
//! saturated regions, an adaptive-window estimate from the noise-free neighbours, and a few
//! refinement sweeps over the flagged pixels only.
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::plane::{BAND, Plane};
use crate::sample::{Sample, is_extreme};
use crate::sort::median_small;

/// How flagged pixels are estimated: a first estimate from the noise-free samples of the
/// smallest window holding `min_clean` of them, then `sweeps` refinement sweeps in which each
/// flagged pixel takes a statistic of its 8 neighbours' current values (Jacobi: all flagged
/// pixels at once).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// [`Rule::Median`] when the image's impulse fraction (outside solid saturated regions) is
    /// at most `switch_density`, else [`Rule::Smooth`] (the measured best of the two on each
    /// side of 30 %, see `docs/median-denoise.md`).
    Auto,
    /// Median of the noise-free samples, then median of the 8 neighbours: keeps texture and
    /// edges; best at low density.
    Median,
    /// Inverse-squared-distance mean of the noise-free samples, then the mean of the middle
    /// four of the 8 neighbours (α-trimmed): best at high density and on smooth patterns.
    Smooth,
}

/// Parameters of [`crate::Method::Improved`].
///
/// Defaults: `keep_saturated = true`, `max_radius = 6`, `min_clean = 1`, `rule = Auto`,
/// `switch_density = 0.3`, `sweeps = 2`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ImprovedParams {
    /// Keep 0/MAX pixels that belong to a solid saturated (or black) region.
    pub keep_saturated: bool,
    /// Largest window half-size searched for noise-free neighbours (1 to 15).
    pub max_radius: usize,
    /// Noise-free neighbours a window must hold to be used (≥ 1).
    pub min_clean: usize,
    /// Estimation rule.
    pub rule: Rule,
    /// Impulse fraction above which [`Rule::Auto`] smooths, in [0, 1].
    pub switch_density: f64,
    /// Refinement sweeps (0 to 50).
    pub sweeps: usize,
}

impl Default for ImprovedParams {
    fn default() -> Self {
        ImprovedParams {
            keep_saturated: true,
            max_radius: 6,
            min_clean: 1,
            rule: Rule::Auto,
            switch_density: 0.3,
            sweeps: 2,
        }
    }
}

impl ImprovedParams {
    pub(crate) fn validate(&self) -> Result<()> {
        let bad = |name, value: usize, reason| {
            Err(Error::InvalidParameter {
                name,
                value: value as f64,
                reason,
            })
        };
        if !(1..=15).contains(&self.max_radius) {
            return bad("max_radius", self.max_radius, "must lie in 1..=15");
        }
        if self.min_clean == 0 || self.min_clean > 2 * self.max_radius * (self.max_radius + 1) {
            return bad(
                "min_clean",
                self.min_clean,
                "must be ≥ 1 and fit in the largest window",
            );
        }
        if !(0.0..=1.0).contains(&self.switch_density) {
            return Err(Error::InvalidParameter {
                name: "switch_density",
                value: self.switch_density,
                reason: "must lie in [0, 1]",
            });
        }
        if self.sweeps > 50 {
            return bad("sweeps", self.sweeps, "must be at most 50");
        }
        Ok(())
    }
}

/// Area `k²` of the structuring elements that a solid 0/MAX region must contain to be kept:
/// the smallest odd `k ≥ 3` such that pure noise of density `d` over `n` pixels forms, in
/// expectation, fewer than 0.5 all-impulse `k × k` blocks (`n·d^(k²) < 0.5`); at most 15.
pub fn plateau_side(d: f64, n: usize) -> usize {
    (3..=15)
        .step_by(2)
        .find(|&k| (n as f64) * d.powi((k * k) as i32) < 0.5)
        .unwrap_or(15)
}

/// Binary erosion then dilation (opening) of a 0/1 plane by an `sx × sy` rectangle (odd
/// sides), by run lengths: O(1) per pixel whatever the size. Borders: the plane is padded with
/// zeros (a region touching the border is not completed beyond it).
fn open_rect(e: &[u8], w: usize, h: usize, sx: usize, sy: usize) -> Vec<u8> {
    // erosion along x: pixel stays if the run of ones through it covers [x - rx, x + rx]
    let (rx, ry) = (sx / 2, sy / 2);
    let mut a = vec![0u8; w * h];
    for y in 0..h {
        let row = &e[y * w..y * w + w];
        let out = &mut a[y * w..y * w + w];
        let mut run = 0usize; // ones ending at x
        for x in 0..w {
            run = if row[x] != 0 { run + 1 } else { 0 };
            if run >= sx {
                out[x - rx] = 1;
            }
        }
    }
    // erosion along y
    let mut b = vec![0u8; w * h];
    let mut run = vec![0usize; w];
    for y in 0..h {
        for x in 0..w {
            run[x] = if a[y * w + x] != 0 { run[x] + 1 } else { 0 };
            if run[x] >= sy {
                b[(y - ry) * w + x] = 1;
            }
        }
    }
    // dilation along y then x: spread each eroded pixel over its rectangle
    let mut c = vec![0u8; w * h];
    let mut last = vec![usize::MAX; w]; // most recent eroded row per column
    for y in 0..h + ry {
        for x in 0..w {
            if y < h && b[y * w + x] != 0 {
                last[x] = y;
            }
            if y >= ry && last[x] != usize::MAX && last[x] + 2 * ry >= y {
                c[(y - ry) * w + x] = 1;
            }
        }
    }
    let mut d = vec![0u8; w * h];
    for y in 0..h {
        let row = &c[y * w..y * w + w];
        let out = &mut d[y * w..y * w + w];
        let mut lastx = usize::MAX;
        for x in 0..w + rx {
            if x < w && row[x] != 0 {
                lastx = x;
            }
            if x >= rx && lastx != usize::MAX && lastx + 2 * rx >= x {
                out[x - rx] = 1;
            }
        }
    }
    d
}

/// Labels the 4-connected components of a 0/1 plane (union-find); returns the label of each
/// pixel (`u32::MAX` outside) and the number of labels.
fn components(m: &[u8], w: usize, h: usize) -> (Vec<u32>, usize) {
    fn find(p: &mut [u32], mut i: u32) -> u32 {
        while p[i as usize] != i {
            p[i as usize] = p[p[i as usize] as usize];
            i = p[i as usize];
        }
        i
    }
    let mut lab = vec![u32::MAX; w * h];
    let mut parent: Vec<u32> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if m[i] == 0 {
                continue;
            }
            let left = if x > 0 { lab[i - 1] } else { u32::MAX };
            let up = if y > 0 { lab[i - w] } else { u32::MAX };
            lab[i] = match (left != u32::MAX, up != u32::MAX) {
                (false, false) => {
                    parent.push(parent.len() as u32);
                    parent.len() as u32 - 1
                }
                (true, false) => left,
                (false, true) => up,
                (true, true) => {
                    let (a, b) = (find(&mut parent, left), find(&mut parent, up));
                    let (lo, hi) = (a.min(b), a.max(b));
                    parent[hi as usize] = lo;
                    lo
                }
            };
        }
    }
    // compact the roots
    let mut id = vec![u32::MAX; parent.len()];
    let mut n = 0u32;
    for i in 0..parent.len() as u32 {
        let r = find(&mut parent, i);
        if id[r as usize] == u32::MAX {
            id[r as usize] = n;
            n += 1;
        }
        id[i as usize] = id[r as usize];
    }
    for l in lab.iter_mut().filter(|l| **l != u32::MAX) {
        *l = id[*l as usize];
    }
    (lab, n as usize)
}

/// The detector, 1 = noise: every 0/MAX sample, except (with `keep_saturated`) those of a
/// solid saturated or black region. Such a region is a connected component of the union of
/// the openings of the 0/MAX map by three structuring elements of area ≈ `k²` (`k` from
/// [`plateau_side`] with the image's impulse fraction): a `k × k` square, a `3 × k²/3`
/// horizontal and a `k²/3 × 3` vertical bar (thin lines and fringes). The region's value is
/// the majority of its samples (MAX if more are MAX than 0); its samples of that value are
/// kept, the others flagged.
pub(crate) fn detect<T: Sample>(p: Plane<T>, keep_saturated: bool) -> Result<Vec<u8>> {
    let (w, h) = (p.w, p.h);
    let mut mask: Vec<u8> = p.d.par_iter().map(|&v| is_extreme(v) as u8).collect();
    if !keep_saturated {
        return Ok(mask);
    }
    let n_ext: usize = mask.par_iter().map(|&b| b as usize).sum();
    if n_ext == 0 {
        return Ok(mask);
    }
    let k = plateau_side(n_ext as f64 / (w * h) as f64, w * h);
    let bar = ((k * k).div_ceil(3)) | 1;
    let shapes = [(k, k), (bar, 3), (3, bar)];
    let opened: Vec<Vec<u8>> = shapes
        .par_iter()
        .map(|&(sx, sy)| open_rect(&mask, w, h, sx, sy))
        .collect();
    let plateau: Vec<u8> = (0..w * h)
        .map(|i| opened.iter().any(|o| o[i] != 0) as u8)
        .collect();
    if !plateau.contains(&1) {
        return Ok(mask);
    }
    let (lab, n) = components(&plateau, w, h);
    let mut votes = vec![0i64; n];
    for (l, &v) in lab.iter().zip(p.d) {
        if *l != u32::MAX {
            votes[*l as usize] += if v == T::MAX { 1 } else { -1 };
        }
    }
    for ((m, l), &v) in mask.iter_mut().zip(&lab).zip(p.d) {
        if *l != u32::MAX {
            let value = if votes[*l as usize] > 0 {
                T::MAX
            } else {
                T::ZERO
            };
            if v == value {
                *m = 0;
            }
        }
    }
    Ok(mask)
}

/// First estimate of a flagged pixel: the smallest window (half-size 1, 2, …, `max_radius`)
/// holding at least `min_clean` unflagged samples; `None` if none does.
#[inline]
fn estimate<T: Sample>(
    p: &Plane<T>,
    mask: &[u8],
    x: usize,
    y: usize,
    params: &ImprovedParams,
    smooth: bool,
    buf: &mut Vec<T>,
) -> Option<f64> {
    let w = p.w;
    for r in 1..=params.max_radius {
        let (x0, x1, y0, y1) = p.window(x, y, r);
        buf.clear();
        let (mut sw, mut swv) = (0.0f64, 0.0f64);
        for yy in y0..=y1 {
            for xx in x0..=x1 {
                let j = yy * w + xx;
                if mask[j] == 0 {
                    let v = p.d[j];
                    buf.push(v);
                    if smooth {
                        let (dx, dy) = (xx as f64 - x as f64, yy as f64 - y as f64);
                        let wt = 1.0 / (dx * dx + dy * dy);
                        sw += wt;
                        swv += wt * v.raw() as f64;
                    }
                }
            }
        }
        if buf.len() >= params.min_clean {
            return Some(if smooth {
                swv / sw
            } else {
                median_small(buf).map_or(0.0, |m| m.raw() as f64)
            });
        }
    }
    None
}

/// Improved filter on a plane: returns the image and the detector's mask.
pub(crate) fn filter<T: Sample>(p: Plane<T>, params: &ImprovedParams) -> Result<(Vec<T>, Vec<u8>)> {
    params.validate()?;
    let (w, h) = (p.w, p.h);
    let mask = detect(p, params.keep_saturated)?;
    let flagged_share = mask.par_iter().map(|&b| b as usize).sum::<usize>() as f64 / (w * h) as f64;
    let smooth = match params.rule {
        Rule::Median => false,
        Rule::Smooth => true,
        Rule::Auto => flagged_share > params.switch_density,
    };
    // First estimates, per band: (index, value or NaN when no window had a clean sample).
    let bands: Vec<Vec<(u32, f32)>> = (0..h.div_ceil(BAND))
        .into_par_iter()
        .map(|b| {
            let mut buf = Vec::new();
            let mut v = Vec::new();
            for y in b * BAND..((b + 1) * BAND).min(h) {
                for x in 0..w {
                    if mask[y * w + x] != 0 {
                        let e = estimate(&p, &mask, x, y, params, smooth, &mut buf);
                        v.push(((y * w + x) as u32, e.map_or(f32::NAN, |e| e as f32)));
                    }
                }
            }
            v
        })
        .collect();
    let mut flagged: Vec<(u32, f32)> = bands.concat();
    let mut cur: Vec<f32> = p.d.par_iter().map(|v| v.raw() as f32).collect();
    for &(i, v) in &flagged {
        cur[i as usize] = v;
    }
    // Pixels with no clean sample within max_radius: grow inwards from estimated neighbours.
    let mut unresolved: Vec<usize> = flagged
        .iter()
        .filter(|f| f.1.is_nan())
        .map(|f| f.0 as usize)
        .collect();
    while !unresolved.is_empty() {
        let before = unresolved.len();
        let upd: Vec<(usize, f32)> = unresolved
            .iter()
            .filter_map(|&i| neighbour_mean(&cur, w, h, i).map(|m| (i, m)))
            .collect();
        for &(i, m) in &upd {
            cur[i] = m;
        }
        unresolved.retain(|&i| cur[i].is_nan());
        if unresolved.len() == before {
            // the whole image is flagged: nothing to grow from
            for &i in &unresolved {
                cur[i] = p.d[i].raw() as f32;
            }
            break;
        }
    }
    for _ in 0..params.sweeps {
        let cur_ref = &cur;
        flagged.par_iter_mut().for_each(|f| {
            let i = f.0 as usize;
            f.1 = if smooth {
                neighbour_sorted(cur_ref, w, h, i, 2, 5)
            } else {
                neighbour_sorted(cur_ref, w, h, i, 3, 4)
            };
        });
        for &(i, v) in &flagged {
            cur[i as usize] = v;
        }
    }
    let mut out = p.d.to_vec();
    for &(i, _) in &flagged {
        out[i as usize] = T::from_f64(cur[i as usize] as f64);
    }
    Ok((out, mask))
}

/// Mean of the 8 neighbours (clamped border) that are not NaN (`None` if all are).
#[inline]
fn neighbour_mean(cur: &[f32], w: usize, h: usize, i: usize) -> Option<f32> {
    let (x, y) = ((i % w) as isize, (i / w) as isize);
    let (mut s, mut n) = (0.0f32, 0u32);
    for dy in -1..=1isize {
        for dx in -1..=1isize {
            if dx == 0 && dy == 0 {
                continue;
            }
            let xx = (x + dx).clamp(0, w as isize - 1) as usize;
            let yy = (y + dy).clamp(0, h as isize - 1) as usize;
            let v = cur[yy * w + xx];
            if !v.is_nan() {
                s += v;
                n += 1;
            }
        }
    }
    (n > 0).then(|| s / n as f32)
}

/// Mean of the sorted 8 neighbours' values of rank `lo..=hi` (clamped border).
#[inline]
fn neighbour_sorted(cur: &[f32], w: usize, h: usize, i: usize, lo: usize, hi: usize) -> f32 {
    let (x, y) = ((i % w) as isize, (i / w) as isize);
    let mut a = [0.0f32; 8];
    let mut n = 0;
    for dy in -1..=1isize {
        for dx in -1..=1isize {
            if dx == 0 && dy == 0 {
                continue;
            }
            let xx = (x + dx).clamp(0, w as isize - 1) as usize;
            let yy = (y + dy).clamp(0, h as isize - 1) as usize;
            a[n] = cur[yy * w + xx];
            n += 1;
        }
    }
    a.sort_unstable_by(f32::total_cmp);
    a[lo..=hi].iter().sum::<f32>() / (hi - lo + 1) as f32
}
