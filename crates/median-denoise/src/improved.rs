//! Our default filter ([`crate::Method::Improved`]): an impulse detector that keeps real
//! saturated regions, an adaptive-window estimate from the noise-free neighbours, and a few
//! refinement sweeps over the flagged pixels only.
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::plane::{BAND, Plane, set_positions};
use crate::sample::{Sample, is_extreme};
use crate::sort::{lanes_sort8, median_small};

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
        if self.min_clean == 0 || self.min_clean > 4 * self.max_radius * (self.max_radius + 1) {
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

/// Number of ones in a 0/1 plane, eight bytes per popcount.
fn count_ones(m: &[u8]) -> usize {
    m.par_chunks(1 << 16)
        .map(|c| {
            let mut it = c.chunks_exact(8);
            let mut n: usize = it
                .by_ref()
                .map(|b| {
                    u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
                        .count_ones() as usize
                })
                .sum();
            n += it.remainder().iter().filter(|&&b| b != 0).count();
            n
        })
        .sum()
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

/// Along x on every row: `out[c] = op(src[c − r ..= c + r])` with outside = 0 (`s = 2r + 1`;
/// AND when `and`, else OR), by doubling over a zero-padded row: `⌈log₂ s⌉` element-wise
/// passes over shifted slices (vectorised).
fn run_x(src: &[u8], w: usize, s: usize, and: bool) -> Vec<u8> {
    let r = s / 2;
    let mut out = vec![0u8; src.len()];
    let n = w + 2 * r;
    let (mut a, mut b) = (vec![0u8; n], vec![0u8; n]);
    for (row, o) in src.chunks_exact(w).zip(out.chunks_exact_mut(w)) {
        a.fill(0);
        a[r..r + w].copy_from_slice(row);
        // a[x] = op(pad[x .. x + len))
        let mut len = 1;
        while 2 * len <= s {
            let m = n - len;
            if and {
                for ((q, &x), &y) in b[..m].iter_mut().zip(&a[..m]).zip(&a[len..]) {
                    *q = x & y;
                }
            } else {
                for ((q, &x), &y) in b[..m].iter_mut().zip(&a[..m]).zip(&a[len..]) {
                    *q = x | y;
                }
            }
            std::mem::swap(&mut a, &mut b);
            len *= 2;
        }
        let sh = s - len;
        if and {
            for ((q, &x), &y) in o.iter_mut().zip(&a[..w]).zip(&a[sh..sh + w]) {
                *q = x & y;
            }
        } else {
            for ((q, &x), &y) in o.iter_mut().zip(&a[..w]).zip(&a[sh..sh + w]) {
                *q = x | y;
            }
        }
    }
    out
}

/// Erosion along y (row-wise counters: element-wise over each row, vectorised).
fn erode_y(src: &[u8], w: usize, s: usize) -> Vec<u8> {
    let r = s / 2;
    let mut out = vec![0u8; src.len()];
    let mut run = vec![0u16; w];
    for (y, row) in src.chunks_exact(w).enumerate() {
        for (c, &e) in run.iter_mut().zip(row) {
            *c = (*c + 1) * e as u16;
        }
        if y >= 2 * r {
            let o = &mut out[(y - r) * w..(y - r + 1) * w];
            for (o, &c) in o.iter_mut().zip(&run) {
                *o = (c as usize >= s) as u8;
            }
        }
    }
    out
}

/// Dilation along y (clipped).
fn dilate_y(src: &[u8], w: usize, h: usize, s: usize) -> Vec<u8> {
    let r = s / 2;
    let mut out = vec![0u8; src.len()];
    let mut dist = vec![u16::MAX / 2; w];
    for y in 0..h + r {
        if y < h {
            for (d, &e) in dist.iter_mut().zip(&src[y * w..y * w + w]) {
                *d = if e != 0 {
                    0
                } else {
                    (*d + 1).min(u16::MAX / 2)
                };
            }
        } else {
            for d in dist.iter_mut() {
                *d = (*d + 1).min(u16::MAX / 2);
            }
        }
        if y >= r {
            let o = &mut out[(y - r) * w..(y - r + 1) * w];
            for (o, &d) in o.iter_mut().zip(&dist) {
                *o = (d as usize <= 2 * r) as u8;
            }
        }
    }
    out
}

/// Binary opening (erosion then dilation) of a 0/1 plane by an `sx × sy` rectangle (odd
/// sides), separable, O(1) per pixel. Outside the plane counts as 0, so the result is the
/// union of the rectangles lying wholly inside the plane and the set. `None` when empty.
fn open_rect(e: &[u8], w: usize, h: usize, sx: usize, sy: usize) -> Option<Vec<u8>> {
    let a = erode_y(&run_x(e, w, sx, true), w, sy);
    if !a.contains(&1) {
        return None;
    }
    Some(run_x(&dilate_y(&a, w, h, sy), w, sx, false))
}

/// Labels the 4-connected components of a 0/1 plane (union-find over the rows that hold
/// ones); returns `(pixel index, label)` of every one, and the number of labels.
fn components(m: &[u8], w: usize, h: usize) -> (Vec<(u32, u32)>, usize) {
    fn find(p: &mut [u32], mut i: u32) -> u32 {
        while p[i as usize] != i {
            p[i as usize] = p[p[i as usize] as usize];
            i = p[i as usize];
        }
        i
    }
    let mut parent: Vec<u32> = Vec::new();
    let mut out: Vec<(u32, u32)> = Vec::new();
    let mut prev = vec![u32::MAX; w]; // labels of the previous row
    let mut cur = vec![u32::MAX; w];
    for y in 0..h {
        let row = &m[y * w..y * w + w];
        if !row.contains(&1) {
            prev.fill(u32::MAX);
            continue;
        }
        for x in 0..w {
            if row[x] == 0 {
                cur[x] = u32::MAX;
                continue;
            }
            let left = if x > 0 { cur[x - 1] } else { u32::MAX };
            let up = prev[x];
            cur[x] = match (left != u32::MAX, up != u32::MAX) {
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
            out.push(((y * w + x) as u32, cur[x]));
        }
        std::mem::swap(&mut prev, &mut cur);
    }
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
    for e in out.iter_mut() {
        e.1 = id[e.1 as usize];
    }
    (out, n as usize)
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
    let mut mask = vec![0u8; w * h];
    mask.par_chunks_mut(1 << 16)
        .zip(p.d.par_chunks(1 << 16))
        .for_each(|(m, d)| {
            for (a, &v) in m.iter_mut().zip(d) {
                *a = is_extreme(v) as u8;
            }
        });
    if !keep_saturated {
        return Ok(mask);
    }
    let n_ext = count_ones(&mask);
    if n_ext == 0 {
        return Ok(mask);
    }
    let k = plateau_side(n_ext as f64 / (w * h) as f64, w * h);
    let bar = ((k * k).div_ceil(3)) | 1;
    let mut shapes = vec![(k, k), (bar, 3), (3, bar)];
    shapes.dedup();
    let halo = shapes.iter().map(|s| 2 * (s.1 / 2)).max().unwrap_or(0);
    // Per band, the plateau pixels of its own rows (usually none: the plane is only built
    // when some exist).
    let e = &mask;
    let found: Vec<Vec<u32>> = (0..h.div_ceil(BAND))
        .into_par_iter()
        .map(|b| {
            let (y0, y1) = (b * BAND, ((b + 1) * BAND).min(h));
            let ya = y0.saturating_sub(halo);
            let yb = (y1 + halo).min(h);
            let sub = &e[ya * w..yb * w];
            let mut acc: Option<Vec<u8>> = None;
            for &(sx, sy) in &shapes {
                if let Some(o) = open_rect(sub, w, yb - ya, sx, sy) {
                    match acc.as_mut() {
                        Some(a) => a.iter_mut().zip(&o).for_each(|(c, &v)| *c |= v),
                        None => acc = Some(o),
                    }
                }
            }
            let Some(a) = acc else { return Vec::new() };
            let rows = &a[(y0 - ya) * w..(y1 - ya) * w];
            let mut xs = Vec::new();
            let mut out = Vec::new();
            for (ly, row) in rows.chunks_exact(w).enumerate() {
                set_positions(row, &mut xs);
                out.extend(xs.iter().map(|&x| ((y0 + ly) * w + x) as u32));
            }
            out
        })
        .collect();
    if found.iter().all(Vec::is_empty) {
        return Ok(mask);
    }
    let mut plateau = vec![0u8; w * h];
    for &i in found.iter().flatten() {
        plateau[i as usize] = 1;
    }
    let (lab, n) = components(&plateau, w, h);
    let mut votes = vec![0i64; n];
    for &(i, l) in &lab {
        votes[l as usize] += if p.d[i as usize] == T::MAX { 1 } else { -1 };
    }
    for &(i, l) in &lab {
        let value = if votes[l as usize] > 0 {
            T::MAX
        } else {
            T::ZERO
        };
        if p.d[i as usize] == value {
            mask[i as usize] = 0;
        }
    }
    Ok(mask)
}

/// First estimate of a flagged pixel: from the smallest window (half-size 1, 2, …,
/// `max_radius`) holding at least `min_clean` unflagged samples; `None` if none does.
#[inline]
fn estimate<T: Sample>(
    p: &Plane<T>,
    mask: &[u8],
    (x, y): (usize, usize),
    params: &ImprovedParams,
    smooth: bool,
    buf: &mut Vec<T>,
) -> Option<T> {
    let w = p.w;
    for r in 1..=params.max_radius {
        let (x0, x1, y0, y1) = p.window(x, y, r);
        buf.clear();
        let (mut sw, mut swv) = (0.0f64, 0.0f64);
        for yy in y0..=y1 {
            let mrow = &mask[yy * w + x0..=yy * w + x1];
            let vrow = &p.d[yy * w + x0..=yy * w + x1];
            for (j, (&m, &v)) in mrow.iter().zip(vrow).enumerate() {
                if m == 0 {
                    buf.push(v);
                    if smooth {
                        let (dx, dy) = ((x0 + j) as f64 - x as f64, yy as f64 - y as f64);
                        let wt = 1.0 / (dx * dx + dy * dy);
                        sw += wt;
                        swv += wt * v.raw() as f64;
                    }
                }
            }
        }
        if buf.len() >= params.min_clean {
            return if smooth {
                Some(T::from_f64(swv / sw))
            } else {
                median_small(buf)
            };
        }
    }
    None
}

/// First estimates of the flagged pixels of the band of rows starting at `y0`, written into
/// `chunk` (those rows of the output, a copy of the input); returns the positions of the
/// band's flagged pixels in `chunk` (scan order, [`EDGE`] on the image border), and the
/// pixels with no clean sample within `max_radius`.
///
/// Fast path (interior pixels whose 3 × 3 window holds at least `min_clean` clean samples,
/// gathered branch-free): the median rule sorts the eight neighbours through the sorting
/// network lane-wise over batches of [`LANES`] pixels and reads each pixel's clean median at
/// its rank (the flagged neighbours are 0s and MAXes at the ends); the smooth rule is the
/// inverse-squared-distance mean in integers (weights 2 for the 4-neighbours, 1 for the
/// diagonals), rounded to nearest. Every other pixel takes [`estimate`].
fn first_estimates<T: Sample>(
    p: &Plane<T>,
    mask: &[u8],
    y0: usize,
    chunk: &mut [T],
    params: &ImprovedParams,
    smooth: bool,
) -> (Vec<u32>, Vec<u32>) {
    let (w, h) = (p.w, p.h);
    let mut none = Vec::new();
    let mut flagged = Vec::new();
    let mut buf = Vec::new();
    let wi = w as isize;
    let offs = [-wi - 1, -wi, -wi + 1, -1, 1, wi - 1, wi, wi + 1];
    const WT: [u32; 8] = [1, 2, 1, 2, 2, 1, 2, 1];
    let mut lanes = [[T::ZERO; LANES]; 8];
    // per batched pixel: its position in `chunk` and the rank of its clean median among the 8
    let mut batch: Vec<(usize, usize)> = Vec::with_capacity(LANES);
    let mut xs = Vec::with_capacity(w);
    let flush = |batch: &mut Vec<(usize, usize)>, lanes: &mut [[T; LANES]; 8], chunk: &mut [T]| {
        lanes_sort8(lanes);
        for (j, &(li, rank)) in batch.iter().enumerate() {
            chunk[li] = lanes[rank][j];
        }
        batch.clear();
    };
    for ly in 0..chunk.len() / w {
        let y = y0 + ly;
        set_positions(&mask[y * w..y * w + w], &mut xs);
        let edge_row = y == 0 || y + 1 == h;
        flagged.extend(xs.iter().map(|&x| {
            let edge = edge_row || x == 0 || x + 1 == w;
            (ly * w + x) as u32 | if edge { EDGE } else { 0 }
        }));
        let inner_row = y > 0 && y + 1 < h;
        for &x in &xs {
            let i = y * w + x;
            let li = ly * w + x;
            if inner_row && x > 0 && x + 1 < w {
                let mut v = [T::ZERO; 8];
                let mut c = [0u32; 8];
                for k in 0..8 {
                    let q = (i as isize + offs[k]) as usize;
                    v[k] = p.d[q];
                    c[k] = (mask[q] == 0) as u32;
                }
                let n = c.iter().sum::<u32>() as usize;
                if n >= params.min_clean {
                    if smooth {
                        let (mut num, mut den) = (0u32, 0u32);
                        for k in 0..8 {
                            num += WT[k] * c[k] * v[k].raw();
                            den += WT[k] * c[k];
                        }
                        chunk[li] = T::from_raw((num + den / 2) / den);
                    } else {
                        // The flagged neighbours are impulses (exactly 0 or MAX), so among the
                        // eight sorted values the clean samples' lower median sits at rank
                        // z + (n − 1) / 2, z = the flagged zeros.
                        let j = batch.len();
                        let mut z = 0usize;
                        for k in 0..8 {
                            lanes[k][j] = v[k];
                            z += ((1 - c[k]) as usize) & ((v[k] == T::ZERO) as usize);
                        }
                        batch.push((li, z + (n - 1) / 2));
                        if batch.len() == LANES {
                            flush(&mut batch, &mut lanes, chunk);
                        }
                    }
                    continue;
                }
            }
            match estimate(p, mask, (x, y), params, smooth, &mut buf) {
                Some(v) => chunk[li] = v,
                None => none.push(i as u32),
            }
        }
    }
    if !batch.is_empty() {
        flush(&mut batch, &mut lanes, chunk);
    }
    (flagged, none)
}

/// Pixels per vectorised batch.
const LANES: usize = 64;

/// Marks a flagged pixel on the image border in its band position (positions are < 2³¹: the
/// filter refuses wider images).
const EDGE: u32 = 1 << 31;

/// One refinement sweep's new values for the flagged pixels of the band starting at row
/// `y0` (`pos`: their positions within the band, scan order, [`EDGE`] on the image border):
/// the statistic of each pixel's 8
/// neighbours in `cur` (offsets inside the image, clamped on its border), through the sorting
/// network lane-wise.
fn sweep_band<T: Sample>(
    cur: &[T],
    (w, h): (usize, usize),
    y0: usize,
    pos: &[u32],
    smooth: bool,
) -> Vec<T> {
    let wi = w as isize;
    let offs = [-wi - 1, -wi, -wi + 1, -1, 1, wi - 1, wi, wi + 1];
    let base = y0 * w;
    let mut vals = Vec::with_capacity(pos.len());
    let mut lanes = [[T::ZERO; LANES]; 8];
    for group in pos.chunks(LANES) {
        for (j, &li) in group.iter().enumerate() {
            let i = base + (li & !EDGE) as usize;
            if li & EDGE == 0 {
                for (k, o) in offs.iter().enumerate() {
                    lanes[k][j] = cur[(i as isize + o) as usize];
                }
            } else {
                for (k, v) in Plane::new(cur, w, h)
                    .neighbours8(i % w, i / w)
                    .into_iter()
                    .enumerate()
                {
                    lanes[k][j] = v;
                }
            }
        }
        lanes_sort8(&mut lanes);
        vals.extend((0..group.len()).map(|j| {
            let r = |k: usize| lanes[k][j].raw();
            if smooth {
                T::from_raw((r(2) + r(3) + r(4) + r(5) + 2) / 4)
            } else {
                T::from_raw((r(3) + r(4)).div_ceil(2))
            }
        }));
    }
    vals
}

/// Improved filter on a plane: returns the image and the detector's mask.
///
/// `params` are validated by the caller ([`crate::Method`]'s check in `denoise_image`).
pub(crate) fn filter<T: Sample>(p: Plane<T>, params: &ImprovedParams) -> Result<(Vec<T>, Vec<u8>)> {
    let (w, h) = (p.w, p.h);
    if (BAND * w) as u64 >= EDGE as u64 {
        return Err(Error::Unsupported(format!(
            "an image {w} pixels wide (the improved filter takes up to {})",
            EDGE as usize / BAND - 1
        )));
    }
    let mask = detect(p, params.keep_saturated)?;
    let n_flagged = count_ones(&mask);
    let smooth = match params.rule {
        Rule::Median => false,
        Rule::Smooth => true,
        Rule::Auto => n_flagged as f64 / (w * h) as f64 > params.switch_density,
    };
    let mut out = p.d.to_vec();
    // First estimates, written band by band into the output (they read the input only).
    let bands: Vec<(Vec<u32>, Vec<u32>)> = out
        .par_chunks_mut(BAND * w)
        .enumerate()
        .map(|(b, chunk)| first_estimates(&p, &mask, b * BAND, chunk, params, smooth))
        .collect();
    let unresolved: Vec<u32> = bands.iter().flat_map(|b| b.1.iter().copied()).collect();
    if !unresolved.is_empty() {
        grow(&mut out, w, h, &unresolved);
    }
    // Jacobi sweeps: every band's new values from the current image, then written back.
    for _ in 0..params.sweeps {
        let cur = &out;
        let vals: Vec<Vec<T>> = bands
            .par_iter()
            .enumerate()
            .map(|(b, (pos, _))| sweep_band(cur, (w, h), b * BAND, pos, smooth))
            .collect();
        out.par_chunks_mut(BAND * w)
            .zip(vals)
            .zip(&bands)
            .for_each(|((chunk, vals), (pos, _))| {
                for (&li, v) in pos.iter().zip(vals) {
                    chunk[(li & !EDGE) as usize] = v;
                }
            });
    }
    Ok((out, mask))
}

/// Fills pixels that have no noise-free sample within `max_radius` from the outside in: each
/// round, every pending pixel with an already known 8-neighbour takes the mean of the known
/// ones. If nothing is known at all (every pixel flagged), the pixels keep their values.
fn grow<T: Sample>(out: &mut [T], w: usize, h: usize, pending: &[u32]) {
    let mut known = vec![1u8; w * h];
    for &i in pending {
        known[i as usize] = 0;
    }
    let mut left: Vec<u32> = pending.to_vec();
    while !left.is_empty() {
        let upd: Vec<(u32, T)> = left
            .iter()
            .filter_map(|&i| {
                let i = i as usize;
                let (x, y) = ((i % w) as isize, (i / w) as isize);
                let (mut s, mut n) = (0u32, 0u32);
                for dy in -1..=1isize {
                    for dx in -1..=1isize {
                        let (xx, yy) = (x + dx, y + dy);
                        if (dx, dy) == (0, 0)
                            || xx < 0
                            || yy < 0
                            || xx >= w as isize
                            || yy >= h as isize
                        {
                            continue;
                        }
                        let j = yy as usize * w + xx as usize;
                        if known[j] != 0 {
                            s += out[j].raw();
                            n += 1;
                        }
                    }
                }
                (n > 0).then(|| (i as u32, T::from_raw((s + n / 2) / n)))
            })
            .collect();
        if upd.is_empty() {
            return;
        }
        for &(i, v) in &upd {
            out[i as usize] = v;
            known[i as usize] = 1;
        }
        left.retain(|&i| known[i as usize] == 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core_math::rng::SplitMix64;

    /// Opening by definition: the union of every `sx × sy` rectangle lying wholly inside the
    /// image and inside the set.
    fn naive_open(e: &[u8], w: usize, h: usize, sx: usize, sy: usize) -> Vec<u8> {
        let mut out = vec![0u8; w * h];
        if sx > w || sy > h {
            return out;
        }
        for y0 in 0..=h - sy {
            for x0 in 0..=w - sx {
                let full = (y0..y0 + sy).all(|y| (x0..x0 + sx).all(|x| e[y * w + x] != 0));
                if full {
                    for y in y0..y0 + sy {
                        for x in x0..x0 + sx {
                            out[y * w + x] = 1;
                        }
                    }
                }
            }
        }
        out
    }

    fn naive_components(m: &[u8], w: usize, h: usize) -> Vec<u32> {
        let mut lab = vec![u32::MAX; w * h];
        let mut n = 0;
        for s in 0..w * h {
            if m[s] == 0 || lab[s] != u32::MAX {
                continue;
            }
            let mut stack = vec![s];
            lab[s] = n;
            while let Some(i) = stack.pop() {
                let (x, y) = (i % w, i / w);
                let mut nb = Vec::new();
                if x > 0 {
                    nb.push(i - 1);
                }
                if x + 1 < w {
                    nb.push(i + 1);
                }
                if y > 0 {
                    nb.push(i - w);
                }
                if y + 1 < h {
                    nb.push(i + w);
                }
                for j in nb {
                    if m[j] != 0 && lab[j] == u32::MAX {
                        lab[j] = n;
                        stack.push(j);
                    }
                }
            }
            n += 1;
        }
        lab
    }

    #[test]
    fn opening_matches_its_definition() {
        let mut rng = SplitMix64::new(3);
        for _ in 0..200 {
            let w = 1 + rng.below(30) as usize;
            let h = 1 + rng.below(30) as usize;
            let p = 0.5 + 0.45 * rng.uniform();
            let e: Vec<u8> = (0..w * h).map(|_| (rng.uniform() < p) as u8).collect();
            for (sx, sy) in [(1, 1), (3, 3), (5, 3), (3, 7), (5, 5)] {
                assert_eq!(
                    open_rect(&e, w, h, sx, sy).unwrap_or_else(|| vec![0; w * h]),
                    naive_open(&e, w, h, sx, sy),
                    "{w}x{h} {sx}x{sy}"
                );
            }
        }
    }

    #[test]
    fn components_match_flood_fill() {
        let mut rng = SplitMix64::new(4);
        for _ in 0..200 {
            let w = 1 + rng.below(25) as usize;
            let h = 1 + rng.below(25) as usize;
            let m: Vec<u8> = (0..w * h).map(|_| (rng.uniform() < 0.55) as u8).collect();
            let (list, n) = components(&m, w, h);
            let mut a = vec![u32::MAX; w * h];
            for (i, l) in list {
                a[i as usize] = l;
            }
            let b = naive_components(&m, w, h);
            // same partition: labels correspond one to one
            let mut map = std::collections::HashMap::new();
            for (x, y) in a.iter().zip(&b) {
                assert_eq!(*x == u32::MAX, *y == u32::MAX);
                if *x != u32::MAX {
                    assert_eq!(*map.entry(*x).or_insert(*y), *y);
                }
            }
            assert_eq!(map.len(), n);
        }
    }

    #[test]
    fn plateau_side_bounds_false_blocks() {
        let n = 512 * 512;
        for d in [0.05, 0.1, 0.3, 0.5, 0.7, 0.9] {
            let k = plateau_side(d, n);
            assert!(n as f64 * d.powi((k * k) as i32) < 0.5 || k == 15);
            if k > 3 {
                let s = k - 2;
                assert!(n as f64 * d.powi((s * s) as i32) >= 0.5);
            }
        }
    }
}
