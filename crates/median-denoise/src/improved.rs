//! Our default filter ([`crate::Method::Improved`]): an impulse detector that keeps real
//! saturated regions, an adaptive-window estimate from the noise-free neighbours, and a few
//! refinement sweeps over the flagged pixels only.
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::plane::{BAND, LANES, Plane, any_set, flag, row_and_ahead, segments, set_positions};
use crate::sample::{Sample, floor_div_f32, is_extreme};
use crate::simd::Plain;
use crate::sort::{block_sort8, lanes_sort8_blocks, median_small};

/// How flagged pixels are estimated: a first estimate from the noise-free samples of the
/// smallest window holding `min_clean` of them, then `sweeps` refinement sweeps in which each
/// flagged pixel takes a statistic of its 8 neighbours' current values (Jacobi: all flagged
/// pixels at once).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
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
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default))]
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

/// Number of flagged bytes in a 0/255 mask ([`flag`]): its set bits over 8, eight bytes per
/// popcount.
#[inline(always)]
fn count_flagged(m: &[u8]) -> usize {
    let mut it = m.chunks_exact(8);
    let n: usize = it
        .by_ref()
        .map(|b| {
            u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]).count_ones()
                as usize
        })
        .sum();
    n / 8 + it.remainder().iter().filter(|&&b| b != 0).count()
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
            *c = (*c + 1) * (e != 0) as u16;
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

/// Binary opening (erosion then dilation) of a plane (set = nonzero; the result 0/1) by an
/// `sx × sy` rectangle (odd sides), separable, O(1) per pixel. Outside the plane counts as
/// 0, so the result is the union of the rectangles lying wholly inside the plane and the
/// set. `None` when empty.
fn open_rect(e: &[u8], w: usize, h: usize, sx: usize, sy: usize) -> Option<Vec<u8>> {
    let a = erode_y(&run_x(e, w, sx, true), w, sy);
    if !a.contains(&1) {
        return None;
    }
    Some(run_x(&dilate_y(&a, w, h, sy), w, sx, false))
}

/// Connected components (4-connected) of the pixels `ones` of a `w`-wide plane, given as
/// ascending pixel indices (no plane is built: the plateaus are a small part of the image):
/// union-find over row runs, the labels of the previous and the current row kept in two
/// `w`-wide rows that are reset only where they were set. Returns `(pixel index, label)` of
/// every one, in the order given, and the number of labels.
fn components(ones: &[u32], w: usize) -> (Vec<(u32, u32)>, usize) {
    fn find(p: &mut [u32], mut i: u32) -> u32 {
        while p[i as usize] != i {
            p[i as usize] = p[p[i as usize] as usize];
            i = p[i as usize];
        }
        i
    }
    let mut parent: Vec<u32> = Vec::new();
    let mut out: Vec<(u32, u32)> = Vec::with_capacity(ones.len());
    // labels of the previous and the current row, and the columns set in each
    let (mut prev, mut cur) = (vec![u32::MAX; w], vec![u32::MAX; w]);
    let (mut prev_set, mut cur_set) = (Vec::new(), Vec::new());
    let mut last_y = usize::MAX;
    for &i in ones {
        let (y, x) = (i as usize / w, i as usize % w);
        if y != last_y {
            for &c in &prev_set {
                prev[c] = u32::MAX;
            }
            prev_set.clear();
            if last_y != usize::MAX && y == last_y + 1 {
                std::mem::swap(&mut prev, &mut cur);
                std::mem::swap(&mut prev_set, &mut cur_set);
            } else {
                for &c in &cur_set {
                    cur[c] = u32::MAX;
                }
                cur_set.clear();
            }
            last_y = y;
        }
        let left = if x > 0 { cur[x - 1] } else { u32::MAX };
        let up = prev[x];
        let label = match (left != u32::MAX, up != u32::MAX) {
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
        cur[x] = label;
        cur_set.push(x);
        out.push((i, label));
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

/// The detector, 255 = noise ([`flag`]): every 0/MAX sample, except (with `keep_saturated`)
/// those of a solid saturated or black region. Such a region is a connected component of the
/// union of the openings of the 0/MAX map by three structuring elements of area ≈ `k²` (`k`
/// from [`plateau_side`] with the image's impulse fraction): a `k × k` square, a `3 × k²/3`
/// horizontal and a `k²/3 × 3` vertical bar (thin lines and fringes). The region's value is
/// the majority of its samples (MAX if more are MAX than 0); its samples of that value are
/// kept, the others flagged. Returns the mask and its number of ones.
/// The mask goes into `mask` (resized to the image; every element is written).
pub(crate) fn detect<T: Sample>(
    p: Plane<T>,
    keep_saturated: bool,
    mask: &mut Vec<u8>,
) -> Result<usize> {
    let (w, h) = (p.w, p.h);
    crate::plane::fit(mask, w * h, 0);
    let n_ext: usize = mask
        .par_chunks_mut(1 << 16)
        .zip(p.d.par_chunks(1 << 16))
        .map(|(m, d)| {
            crate::simd::run(Plain(
                #[inline(always)]
                || {
                    for (a, &v) in m.iter_mut().zip(d) {
                        *a = flag(is_extreme(v));
                    }
                    count_flagged(m)
                },
            ))
        })
        .sum();
    if !keep_saturated || n_ext == 0 {
        return Ok(n_ext);
    }
    let k = plateau_side(n_ext as f64 / (w * h) as f64, w * h);
    let bar = ((k * k).div_ceil(3)) | 1;
    let mut shapes = vec![(k, k), (bar, 3), (3, bar)];
    shapes.dedup();
    let halo = shapes.iter().map(|s| 2 * (s.1 / 2)).max().unwrap_or(0);
    // Per band, the plateau pixels of its own rows (usually none: the plane is only built
    // when some exist).
    let e = &*mask;
    let found: Vec<Vec<u32>> = (0..h.div_ceil(BAND))
        .into_par_iter()
        .map(|b| {
            let (y0, y1) = (b * BAND, ((b + 1) * BAND).min(h));
            let ya = y0.saturating_sub(halo);
            let yb = (y1 + halo).min(h);
            let sub = &e[ya * w..yb * w];
            let hits = crate::simd::run(RectRows {
                e: sub,
                w,
                shapes: &shapes,
            });
            let mut acc: Option<Vec<u8>> = None;
            for (sx, sy, (first, last)) in hits {
                // the opening of those rows alone: it holds every rectangle
                let (r0, r1) = (first + 1 - sy, last + 1);
                if let Some(o) = open_rect(&sub[r0 * w..r1 * w], w, r1 - r0, sx, sy) {
                    let a = acc.get_or_insert_with(|| vec![0; sub.len()]);
                    a[r0 * w..r1 * w]
                        .iter_mut()
                        .zip(&o)
                        .for_each(|(c, &v)| *c |= v);
                }
            }
            let Some(a) = acc else { return Vec::new() };
            let rows = &a[(y0 - ya) * w..(y1 - ya) * w];
            let mut xs = Vec::new();
            let mut out = Vec::new();
            for (ly, row) in rows.chunks_exact(w).enumerate() {
                let xs = set_positions(row, &mut xs);
                out.extend(xs.iter().map(|&x| ((y0 + ly) * w + x) as u32));
            }
            out
        })
        .collect();
    if found.iter().all(Vec::is_empty) {
        return Ok(n_ext);
    }
    // the bands' pixels in band order: ascending indices
    let ones: Vec<u32> = found.into_iter().flatten().collect();
    let (lab, n) = components(&ones, w);
    let mut votes = vec![0i64; n];
    for &(i, l) in &lab {
        votes[l as usize] += if p.d[i as usize] == T::MAX { 1 } else { -1 };
    }
    let mut kept = 0;
    for &(i, l) in &lab {
        let value = if votes[l as usize] > 0 {
            T::MAX
        } else {
            T::ZERO
        };
        // a plateau pixel is a 0/MAX sample, so it was counted in `n_ext`
        if p.d[i as usize] == value {
            mask[i as usize] = 0;
            kept += 1;
        }
    }
    Ok(n_ext - kept)
}

/// [`rect_rows`] for each of `shapes` (those with a rectangle: `(sx, sy, rows)`), as a kernel
/// for [`crate::simd::run`]. (As a `Plain` closure it stayed an out-of-line baseline call,
/// seen in the profile.)
struct RectRows<'a> {
    e: &'a [u8],
    w: usize,
    shapes: &'a [(usize, usize)],
}

impl crate::simd::Kernel for RectRows<'_> {
    type Out = Vec<(usize, usize, (usize, usize))>;
    #[inline(always)]
    fn run<const B: usize>(self) -> Self::Out {
        let mut hits = Vec::new();
        for &(sx, sy) in self.shapes {
            if let Some(r) = rect_rows(self.e, self.w, sx, sy) {
                hits.push((sx, sy, r));
            }
        }
        hits
    }
}

/// The first and last row on which an all-set `sx × sy` rectangle of a plane `w` wide (set =
/// nonzero) ends (its bottom row), `None` if there is none: the test that spares [`open_rect`] on
/// bands without one (all of them in pure noise) and confines it to those rows on the others
/// (every such rectangle lies in rows `first + 1 − sy ..= last`). Column run lengths
/// (saturating) row by row, vectorised; a row where some run reaches `sy` (in noise a few
/// columns of most rows do) is tested for `sx` adjacent such columns by ANDs of the row
/// with itself shifted, doubling the covered width each pass (vectorised too).
#[inline(always)]
fn rect_rows(e: &[u8], w: usize, sx: usize, sy: usize) -> Option<(usize, usize)> {
    if sx > w {
        return None;
    }
    let mut found: Option<(usize, usize)> = None;
    let mut run = vec![0u8; w];
    let (mut tall, mut wide) = (vec![0u8; w], vec![0u8; w]);
    let sy = sy.min(255) as u8;
    for (y, row) in e.chunks_exact(w).enumerate() {
        let mut top = 0u8;
        for (c, &v) in run.iter_mut().zip(row) {
            *c = c.saturating_add(1) & flag(v != 0);
            top = top.max(*c);
        }
        if top < sy {
            continue;
        }
        // tall[c] = 1 where the columns c ..< c + covered all reach sy
        for (t, &c) in tall.iter_mut().zip(&run) {
            *t = (c >= sy) as u8;
        }
        let mut covered = 1;
        while covered < sx {
            let s = covered.min(sx - covered);
            // valid from here on for c + covered + s ≤ w (the rest is never read again); into
            // a second row, so that the pass vectorises
            let n = w + 1 - (covered + s);
            for (o, (&a, &b)) in wide[..n]
                .iter_mut()
                .zip(tall[..n].iter().zip(&tall[s..s + n]))
            {
                *o = a & b;
            }
            std::mem::swap(&mut tall, &mut wide);
            covered += s;
        }
        // a fold, not `any` (whose early exit is a branch per byte)
        if tall[..w - sx + 1].iter().fold(0, |a, &t| a | t) != 0 {
            found = Some((found.map_or(y, |f| f.0), y));
        }
    }
    found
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

/// The first estimates of one band (rows `y0 ..` of the output, `chunk`), as a kernel for
/// [`crate::simd::run`]: the input's rows copied, then every flagged pixel replaced by its
/// estimate. Returns the (image) indices of the flagged pixels with no clean sample within
/// `max_radius`.
struct FirstEstimates<'a, T>(Band<'a, T>);

/// The work of one band of rows: rows `y0 ..` of the output (`chunk`).
struct Band<'a, T> {
    s: Shared<'a, T>,
    y0: usize,
    chunk: &'a mut [T],
}

/// What every band of [`filter`] reads: the input `p`, the detector's `mask`, the
/// parameters and the rule (`smooth`).
#[derive(Clone, Copy)]
struct Shared<'a, T> {
    p: &'a Plane<'a, T>,
    mask: &'a [u8],
    params: &'a ImprovedParams,
    smooth: bool,
}

impl<T: Sample> crate::simd::Kernel for FirstEstimates<'_, T> {
    type Out = Vec<usize>;
    #[inline(always)]
    fn run<const B: usize>(self) -> Vec<usize> {
        first_estimates_band_with::<T, B>(self)
    }
}

/// [`FirstEstimates`] with sorting blocks of `B` columns.
#[inline(always)]
fn first_estimates_band_with<T: Sample, const B: usize>(k: FirstEstimates<'_, T>) -> Vec<usize> {
    let Band { s, y0, chunk } = k.0;
    let (p, mask, params, smooth) = (s.p, s.mask, s.params, s.smooth);
    let w = p.w;
    chunk.copy_from_slice(&p.d[y0 * w..y0 * w + chunk.len()]);
    let mut scratch = RowScratch::new();
    for (ly, row) in chunk.chunks_exact_mut(w).enumerate() {
        first_estimates_row::<T, B>(p, mask, y0 + ly, row, params, smooth, &mut scratch);
    }
    scratch.none
}

/// Per-row working storage of [`first_estimates_row`], and the pixels it could not resolve.
struct RowScratch<T> {
    /// Image indices of the flagged pixels with no clean sample within `max_radius`.
    none: Vec<usize>,
    buf: Vec<T>,
    short: [u8; LANES],
}

impl<T> RowScratch<T> {
    fn new() -> Self {
        RowScratch {
            none: Vec::new(),
            buf: Vec::new(),
            short: [0; LANES],
        }
    }
}

/// The first estimates of row `y` into `row`, which holds the input's row `y`: every flagged
/// pixel replaced by its estimate, or listed in `scratch.none` when it has none.
///
/// Interior pixels whose 3 × 3 window holds at least `min_clean` clean samples go through
/// [`first_estimates_segment`]; every other flagged pixel (image border, too few clean
/// neighbours) takes [`estimate`].
#[inline(always)]
fn first_estimates_row<T: Sample, const B: usize>(
    p: &Plane<'_, T>,
    mask: &[u8],
    y: usize,
    row: &mut [T],
    params: &ImprovedParams,
    smooth: bool,
    scratch: &mut RowScratch<T>,
) {
    let (w, h) = (p.w, p.h);
    let RowScratch { none, buf, short } = scratch;
    let mut slow = |row: &mut [T], x: usize| match estimate(p, mask, (x, y), params, smooth, buf) {
        Some(v) => row[x] = v,
        None => none.push(y * w + x),
    };
    let mrow = &mask[y * w..y * w + w];
    if y == 0 || y + 1 == h || w < 3 {
        for x in (0..w).filter(|&x| mrow[x] != 0) {
            slow(row, x);
        }
        return;
    }
    for x in [0, w - 1] {
        if mrow[x] != 0 {
            slow(row, x);
        }
    }
    let min_clean = params.min_clean.min(9) as u8;
    for (xs, len, from) in segments(1, w - 1) {
        if !any_set(&mrow[xs + from..xs + len]) {
            continue;
        }
        let out = &mut row[xs..xs + len];
        let seg = Segment { p, mask, y, xs };
        let few = if len == LANES {
            first_estimates_segment::<T, LANES, B>(seg, out, min_clean, smooth, short)
        } else {
            first_estimates_segment::<T, 0, B>(seg, out, min_clean, smooth, short)
        };
        if few {
            for j in (from..len).filter(|&j| short[j] != 0) {
                slow(row, xs + j);
            }
        }
    }
}

/// The 8 neighbours as (row, column) offsets in the 3 × 3 window from its top-left corner,
/// in the order of the smooth rule's weights.
const NEIGHBOURS: [(usize, usize); 8] = [
    (0, 0),
    (0, 1),
    (0, 2),
    (1, 0),
    (1, 2),
    (2, 0),
    (2, 1),
    (2, 2),
];

/// Where a row kernel works: `LANES` (or fewer) pixels of row `y` from column `xs`.
#[derive(Clone, Copy)]
struct Segment<'a, T> {
    p: &'a Plane<'a, T>,
    mask: &'a [u8],
    y: usize,
    xs: usize,
}

/// The first-estimate row kernel over `out.len()` interior pixels (`C` = that length when
/// it is [`LANES`], so the compiler sees constant trip counts; 0 for a short tail): every
/// pixel is computed branch-free, the flagged ones with at least `min_clean` clean
/// neighbours are written. The flagged ones with fewer are marked in `short` (1, else 0);
/// returns whether there is one.
///
/// Median rule: the eight neighbours go through the sorting network lane by lane and each
/// pixel reads its clean median at its rank (the flagged neighbours are exact 0s and MAXes,
/// so the clean lower median of `n` sits at rank `z + (n − 1) / 2`, `z` the flagged zeros).
/// Smooth rule: the inverse-squared-distance mean in integers (weights 2 for the
/// 4-neighbours, 1 for the diagonals), rounded half up. Both equal [`estimate`] at radius 1.
#[inline(always)]
fn first_estimates_segment<T: Sample, const C: usize, const B: usize>(
    s: Segment<'_, T>,
    out: &mut [T],
    min_clean: u8,
    smooth: bool,
    short: &mut [u8; LANES],
) -> bool {
    const WT: [u32; 8] = [1, 2, 1, 2, 2, 1, 2, 1];
    let len = if C == 0 { out.len() } else { C };
    let w = s.p.w;
    if !smooth && C == LANES && LANES.is_multiple_of(B) {
        return first_median_blocks::<T, B>(s, out, min_clean, short);
    }
    let mut v = [[T::ZERO; LANES]; 8];
    let mut clean = [[0u8; LANES]; 8];
    for (k, (dy, dx)) in NEIGHBOURS.into_iter().enumerate() {
        let at = (s.y + dy - 1) * w + s.xs + dx - 1;
        v[k][..len].copy_from_slice(&s.p.d[at..at + len]);
        for (c, &m) in clean[k][..len].iter_mut().zip(&s.mask[at..at + len]) {
            *c = (m == 0) as u8;
        }
    }
    let mut n = [0u8; LANES];
    for c in &clean {
        for j in 0..LANES {
            n[j] += c[j];
        }
    }
    let mut est = [T::ZERO; LANES];
    if smooth {
        let mut num = [0u32; LANES];
        let mut den = [0u32; LANES];
        for k in 0..8 {
            for j in 0..LANES {
                let c = clean[k][j] as u32 * WT[k];
                num[j] += c * v[k][j].raw();
                den[j] += c;
            }
        }
        // (num + den/2) / den, exact in f32: num < 2²⁴, and for den ≥ 2 the quotient is below
        // 2¹⁹, where an f32 ulp (≤ 2⁻⁵) is finer than the gap 1/den ≥ 1/12 to the next
        // integer, so rounding never carries the quotient across one.
        for j in 0..LANES {
            let q = floor_div_f32(num[j] + den[j] / 2, den[j].max(1));
            est[j] = T::from_raw(q);
        }
    } else {
        let mut rank = [0u8; LANES];
        for k in 0..8 {
            for j in 0..LANES {
                rank[j] += (1 - clean[k][j]) & (v[k][j] == T::ZERO) as u8;
            }
        }
        for j in 0..LANES {
            rank[j] += n[j].saturating_sub(1) / 2;
        }
        lanes_sort8_blocks::<T, LANES, B>(&mut v);
        for (k, vk) in v.iter().enumerate() {
            for j in 0..LANES {
                est[j] = T::select(rank[j] == k as u8, vk[j], est[j]);
            }
        }
    }
    let m = &s.mask[s.y * w + s.xs..s.y * w + s.xs + len];
    let (out, short) = (&mut out[..len], &mut short[..len]);
    write_estimates(m, &n[..len], &est[..len], min_clean, out, short) != 0
}

/// Writes `est` where the pixel is flagged (`m`) and has at least `min_clean` clean
/// neighbours (`n`); marks the flagged ones with fewer in `short`. Returns nonzero if it
/// marked one. All slices have `out`'s length.
#[inline(always)]
fn write_estimates<T: Sample>(
    m: &[u8],
    n: &[u8],
    est: &[T],
    min_clean: u8,
    out: &mut [T],
    short: &mut [u8],
) -> u8 {
    let mut few = 0u8;
    for j in 0..out.len() {
        let flagged = m[j] != 0;
        let ok = n[j] >= min_clean;
        out[j] = T::select(flagged & ok, est[j], out[j]);
        short[j] = (flagged & !ok) as u8;
        few |= short[j];
    }
    few
}

/// [`first_estimates_segment`]'s median rule on a full segment, block by block: each block's
/// eight neighbour rows loaded into registers, their clean count and rank taken on the way
/// in, sorted there, and the estimate picked from the sorted rows (no staging copies).
#[inline(always)]
fn first_median_blocks<T: Sample, const B: usize>(
    s: Segment<'_, T>,
    out: &mut [T],
    min_clean: u8,
    short: &mut [u8; LANES],
) -> bool {
    let w = s.p.w;
    let mut few = 0u8;
    for b0 in (0..LANES).step_by(B) {
        let mut r = [[T::ZERO; B]; 8];
        let (mut n, mut rank) = ([0u8; B], [0u8; B]);
        for (k, (dy, dx)) in NEIGHBOURS.into_iter().enumerate() {
            let at = (s.y + dy - 1) * w + s.xs + dx - 1 + b0;
            r[k].copy_from_slice(&s.p.d[at..at + B]);
            let m = &s.mask[at..at + B];
            for j in 0..B {
                let clean = (m[j] == 0) as u8;
                n[j] += clean;
                rank[j] += (1 - clean) & (r[k][j] == T::ZERO) as u8;
            }
        }
        for j in 0..B {
            rank[j] += n[j].saturating_sub(1) / 2;
        }
        block_sort8(&mut r);
        let mut est = [T::ZERO; B];
        for (k, rk) in r.iter().enumerate() {
            for j in 0..B {
                est[j] = T::select(rank[j] == k as u8, rk[j], est[j]);
            }
        }
        let at = s.y * w + s.xs + b0;
        let m = &s.mask[at..at + B];
        let (o, sh) = (&mut out[b0..b0 + B], &mut short[b0..b0 + B]);
        few |= write_estimates(m, &n, &est, min_clean, o, sh);
    }
    few != 0
}

/// `row` with its end samples repeated once on each side (`w + 2` samples into `out`).
fn pad_row<T: Copy>(row: &[T], out: &mut [T]) {
    out[1..=row.len()].copy_from_slice(row);
    repad(out);
}

/// A padded row's end samples set again from its interior (`row[1 ..= w]`, `w + 2` long).
#[inline(always)]
fn repad<T: Copy>(row: &mut [T]) {
    let n = row.len();
    (row[0], row[n - 1]) = (row[1], row[n - 2]);
}

/// One refinement sweep (Jacobi) over the whole image, in place: every flagged pixel takes
/// the statistic of its 8 neighbours' current values (border replicated): the median rule
/// the mean of the middle two, rounded up; the smooth rule the mean of the middle four,
/// rounded half up. Bands run in parallel, each row by row with the previous rows' old values
/// kept in padded row buffers; the rows a band reads from its neighbours are copied first.
fn sweep<T: Sample>(out: &mut [T], mask: &[u8], (w, h): (usize, usize), smooth: bool) {
    let bands = h.div_ceil(BAND);
    // the old first and last rows of every band, padded
    let edges: Vec<(Vec<T>, Vec<T>)> = (0..bands)
        .into_par_iter()
        .map(|b| {
            let (y0, y1) = (b * BAND, ((b + 1) * BAND).min(h));
            let mut first = vec![T::ZERO; w + 2];
            let mut last = vec![T::ZERO; w + 2];
            pad_row(&out[y0 * w..y0 * w + w], &mut first);
            pad_row(&out[(y1 - 1) * w..y1 * w], &mut last);
            (first, last)
        })
        .collect();
    let edges = &edges;
    out.par_chunks_mut(BAND * w)
        .enumerate()
        .for_each(|(b, chunk)| {
            crate::simd::run(SweepBand {
                chunk,
                b,
                w,
                edges,
                mask,
                smooth,
            })
        });
}

/// One band of [`sweep`] (band `b`, its rows `chunk`), as a kernel for [`crate::simd::run`].
struct SweepBand<'a, T> {
    chunk: &'a mut [T],
    b: usize,
    w: usize,
    /// Every band's old first and last rows, padded.
    edges: &'a [(Vec<T>, Vec<T>)],
    mask: &'a [u8],
    smooth: bool,
}

impl<T: Sample> crate::simd::Kernel for SweepBand<'_, T> {
    type Out = ();
    #[inline(always)]
    fn run<const B: usize>(self) {
        let SweepBand {
            chunk,
            b,
            w,
            edges,
            mask,
            smooth,
        } = self;
        let (rows, bands) = (chunk.len() / w, edges.len());
        let y0 = b * BAND;
        let mut cur = edges[b].0.clone();
        let mut prev = if b == 0 {
            cur.clone()
        } else {
            edges[b - 1].1.clone()
        };
        let mut next = vec![T::ZERO; w + 2];
        for ly in 0..rows {
            if ly + 1 < rows {
                pad_row(&chunk[(ly + 1) * w..(ly + 2) * w], &mut next);
            } else if b + 1 < bands {
                next.copy_from_slice(&edges[b + 1].0);
            } else {
                next.copy_from_slice(&cur);
            }
            let mrow = &mask[(y0 + ly) * w..(y0 + ly + 1) * w];
            let orow = &mut chunk[ly * w..(ly + 1) * w];
            sweep_row::<T, B>([&prev[..], &cur[..], &next[..]], mrow, orow, smooth);
            std::mem::swap(&mut prev, &mut cur);
            std::mem::swap(&mut cur, &mut next);
        }
    }
}

/// One sweep of a row: `orow` (the row's current values) gets every flagged pixel's (`mrow`)
/// statistic of its 8 neighbours, read from the padded rows above, at and below it (`rows3`,
/// old values; border replicated). Segments without a flagged pixel are skipped.
#[inline(always)]
fn sweep_row<T: Sample, const B: usize>(
    rows3: [&[T]; 3],
    mrow: &[u8],
    orow: &mut [T],
    smooth: bool,
) {
    for (xs, len, from) in segments(0, orow.len()) {
        let m = &mrow[xs..xs + len];
        if any_set(&m[from..]) {
            let o = &mut orow[xs..xs + len];
            // the rule as a constant in each instance: the sorting network's exchanges that
            // only feed ranks the rule does not read are dropped
            if len == LANES && smooth {
                sweep_segment::<T, LANES, B>(rows3, xs, m, o, true);
            } else if len == LANES {
                sweep_segment::<T, LANES, B>(rows3, xs, m, o, false);
            } else {
                sweep_segment::<T, 0, B>(rows3, xs, m, o, smooth);
            }
        }
    }
}

/// Most sweeps that [`filter`] runs fused with the first estimates ([`Fused`]); more run
/// image-wide one after the other.
const FUSE_MAX: usize = 4;

/// The three most recent rows of one stage of [`Fused`], padded. A stage makes its rows in
/// order, so row `y` lives in slot `y % 3` and replaces row `y − 3`.
struct Ring<T> {
    rows: [Vec<T>; 3],
    /// The row each slot holds.
    ids: [Option<usize>; 3],
}

impl<T: Sample> Ring<T> {
    fn new(w: usize) -> Self {
        Ring {
            rows: std::array::from_fn(|_| vec![T::ZERO; w + 2]),
            ids: [None; 3],
        }
    }

    /// Row `y` (the pipeline's order guarantees that it is held).
    fn get(&self, y: usize) -> Option<&[T]> {
        (self.ids[y % 3] == Some(y)).then(|| &self.rows[y % 3][..])
    }

    /// The slot for row `y` (the next row of the stage).
    fn push(&mut self, y: usize) -> &mut [T] {
        self.ids[y % 3] = Some(y);
        &mut self.rows[y % 3]
    }
}

/// The first estimates and `g = params.sweeps` sweeps of one band (rows `y0 ..` of the
/// output, `chunk`) in one pass down its rows, as a kernel for [`crate::simd::run`]. Stage 0
/// (first estimates) runs on the band's rows and `g` rows on each side, stage `l` on `g − l`
/// rows on each side (the rows the next stage reads), each stage holding its last three rows
/// ([`Ring`]); the last stage writes the band. The band's rows thus pass through the cache
/// once instead of once per stage, for `2(g − l)` extra rows per stage. Returns `false`
/// (and leaves `chunk` unspecified) if some flagged pixel had no estimate: those need
/// [`grow`], which works on the whole image.
struct Fused<'a, T>(Band<'a, T>);

impl<T: Sample> crate::simd::Kernel for Fused<'_, T> {
    type Out = bool;
    #[inline(always)]
    fn run<const B: usize>(self) -> bool {
        let Band { s, y0, chunk } = self.0;
        let (p, mask, params, smooth) = (s.p, s.mask, s.params, s.smooth);
        let (w, h, g) = (p.w, p.h, params.sweeps);
        let y1 = y0 + chunk.len() / w;
        // rows [lo(l), hi(l)) of stage l
        let lo = |l: usize| y0.saturating_sub(g - l);
        let hi = |l: usize| (y1 + g - l).min(h);
        let mut rings: Vec<Ring<T>> = (0..g).map(|_| Ring::new(w)).collect();
        // the next row of each stage
        let mut next: Vec<usize> = (0..=g).map(lo).collect();
        let mut scratch = RowScratch::new();
        for t in lo(0)..hi(0) {
            // stage 0 reads rows t − 1 ..= t + 1 of the input and the mask; the mask was
            // written image-wide by the detector and is out of cache by now (the first loads
            // of each new row were the stage's hot spot; 1 thread, 10 %: fastest of 30 frames
            // 7.9 → 7.1-7.3 ms)
            if t + 2 < h {
                crate::simd::prefetch(&mask[(t + 2) * w..(t + 3) * w]);
                crate::simd::prefetch(&p.d[(t + 2) * w..(t + 3) * w]);
            }
            let row = rings[0].push(t);
            row[1..=w].copy_from_slice(&p.d[t * w..t * w + w]);
            first_estimates_row::<T, B>(p, mask, t, &mut row[1..=w], params, smooth, &mut scratch);
            if !scratch.none.is_empty() {
                return false;
            }
            repad(row);
            next[0] = t + 1;
            // run the latest stage that can: a stage's rows are read before they leave
            // its ring
            while let Some(l) = (1..=g)
                .rev()
                .find(|&l| next[l] < hi(l) && next[l - 1] > (next[l] + 1).min(h - 1))
            {
                let r = next[l];
                let (done, rest) = rings.split_at_mut(l);
                let src = &done[l - 1];
                let (Some(up), Some(at), Some(down)) = (
                    src.get(r.saturating_sub(1)),
                    src.get(r),
                    src.get((r + 1).min(h - 1)),
                ) else {
                    // cannot happen; were it to, the image-wide stages give the result
                    debug_assert!(false, "stage {l} row {r}: a row left its ring early");
                    return false;
                };
                let rows3 = [up, at, down];
                let mrow = &mask[r * w..r * w + w];
                if l < g {
                    let dst = rest[0].push(r);
                    dst.copy_from_slice(at);
                    sweep_row::<T, B>(rows3, mrow, &mut dst[1..=w], smooth);
                    repad(dst);
                } else {
                    // the output row written two rows from now (see `row_and_ahead`)
                    let (o, ahead) = row_and_ahead(chunk, w, r - y0, 2);
                    crate::simd::prefetch(ahead);
                    o.copy_from_slice(&at[1..=w]);
                    sweep_row::<T, B>(rows3, mrow, o, smooth);
                }
                next[l] = r + 1;
            }
        }
        debug_assert_eq!(next[g], y1);
        true
    }
}

/// The sweep's row kernel over `o.len()` pixels from column `xs` (`C` as in
/// [`first_estimates_segment`]): the 8 neighbours from the three padded rows through the
/// sorting network lane by lane; the flagged pixels (`m`) take the statistic.
#[inline(always)]
fn sweep_segment<T: Sample, const C: usize, const B: usize>(
    rows: [&[T]; 3],
    xs: usize,
    m: &[u8],
    o: &mut [T],
    smooth: bool,
) {
    let len = if C == 0 { o.len() } else { C };
    let two = T::one() + T::one();
    if C == LANES && LANES.is_multiple_of(B) {
        // blocks of B columns loaded from the rows into registers, sorted there, and only
        // the statistic stored
        for b0 in (0..LANES).step_by(B) {
            let mut r = [[T::ZERO; B]; 8];
            for (k, (ri, dx)) in NEIGHBOURS.into_iter().enumerate() {
                let at = xs + dx + b0;
                r[k].copy_from_slice(&rows[ri][at..at + B]);
            }
            block_sort8(&mut r);
            let (m, o) = (&m[b0..b0 + B], &mut o[b0..b0 + B]);
            if smooth {
                for j in 0..B {
                    let sum = r[2][j].raw() + r[3][j].raw() + r[4][j].raw() + r[5][j].raw();
                    o[j] = T::select(m[j] != 0, T::from_raw((sum + 2) >> 2), o[j]);
                }
            } else {
                for j in 0..B {
                    let val = r[4][j] - (r[4][j] - r[3][j]) / two;
                    o[j] = T::select(m[j] != 0, val, o[j]);
                }
            }
        }
        return;
    }
    let mut v = [[T::ZERO; LANES]; 8];
    for (k, (r, dx)) in NEIGHBOURS.into_iter().enumerate() {
        v[k][..len].copy_from_slice(&rows[r][xs + dx..xs + dx + len]);
    }
    lanes_sort8_blocks::<T, LANES, B>(&mut v);
    if smooth {
        for j in 0..len {
            let sum = v[2][j].raw() + v[3][j].raw() + v[4][j].raw() + v[5][j].raw();
            o[j] = T::select(m[j] != 0, T::from_raw((sum + 2) >> 2), o[j]);
        }
    } else {
        // ⌈(v₃ + v₄) / 2⌉ = v₄ − ⌊(v₄ − v₃) / 2⌋ (v₄ ≥ v₃), in the sample type
        for j in 0..len {
            let val = v[4][j] - (v[4][j] - v[3][j]) / two;
            o[j] = T::select(m[j] != 0, val, o[j]);
        }
    }
}

/// Improved filter on a plane: the image into `out`, the detector's mask into `mask` (both
/// resized to the image; every element is written, so buffers of an earlier frame are
/// reused as they are).
///
/// `params` are validated by the caller ([`crate::Method`]'s check in `denoise_image`).
pub(crate) fn filter<T: Sample>(
    p: Plane<T>,
    params: &ImprovedParams,
    out: &mut Vec<T>,
    mask: &mut Vec<u8>,
) -> Result<()> {
    let (w, h) = (p.w, p.h);
    let n_flagged = detect(p, params.keep_saturated, mask)?;
    let mask = &*mask;
    let smooth = match params.rule {
        Rule::Median => false,
        Rule::Smooth => true,
        Rule::Auto => n_flagged as f64 / (w * h) as f64 > params.switch_density,
    };
    crate::plane::fit(out, w * h, T::ZERO);
    let s = Shared {
        p: &p,
        mask,
        params,
        smooth,
    };
    if n_flagged > 0 && (1..=FUSE_MAX).contains(&params.sweeps) {
        let resolved = out.par_chunks_mut(BAND * w).enumerate().all(|(b, chunk)| {
            crate::simd::run(Fused(Band {
                s,
                y0: b * BAND,
                chunk,
            }))
        });
        if resolved {
            return Ok(());
        }
    }
    // First estimates, band by band into the output (they read the input only; each band
    // starts as a copy of the input's rows).
    let unresolved: Vec<usize> = out
        .par_chunks_mut(BAND * w)
        .enumerate()
        .flat_map_iter(|(b, chunk)| {
            crate::simd::run(FirstEstimates(Band {
                s,
                y0: b * BAND,
                chunk,
            }))
        })
        .collect();
    if !unresolved.is_empty() {
        grow(out, w, h, &unresolved);
    }
    if n_flagged > 0 {
        for _ in 0..params.sweeps {
            sweep(out, mask, (w, h), smooth);
        }
    }
    Ok(())
}

/// Fills pixels that have no noise-free sample within `max_radius` from the outside in: each
/// round, every pending pixel with an already known 8-neighbour takes the mean of the known
/// ones. If nothing is known at all (every pixel flagged), the pixels keep their values.
fn grow<T: Sample>(out: &mut [T], w: usize, h: usize, pending: &[usize]) {
    let mut known = vec![1u8; w * h];
    for &i in pending {
        known[i] = 0;
    }
    let mut left: Vec<usize> = pending.to_vec();
    while !left.is_empty() {
        let upd: Vec<(usize, T)> = left
            .iter()
            .filter_map(|&i| {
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
                (n > 0).then(|| (i, T::from_raw((s + n / 2) / n)))
            })
            .collect();
        if upd.is_empty() {
            return;
        }
        for &(i, v) in &upd {
            out[i] = v;
            known[i] = 1;
        }
        left.retain(|&i| known[i] == 0);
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

    /// The opening and the rectangle test that guards it, against the definition.
    #[test]
    fn opening_matches_its_definition() {
        let mut rng = SplitMix64::new(3);
        for _ in 0..300 {
            let w = 1 + rng.below(30) as usize;
            let h = 1 + rng.below(30) as usize;
            let p = 0.5 + 0.5 * rng.uniform();
            let e: Vec<u8> = (0..w * h).map(|_| (rng.uniform() < p) as u8).collect();
            for (sx, sy) in [(1, 1), (3, 3), (5, 3), (3, 7), (5, 5), (9, 3)] {
                let want = naive_open(&e, w, h, sx, sy);
                // the rows on which the opening's rectangles end
                let bottoms = (0..h).filter(|&y| {
                    y + 1 >= sy
                        && sx <= w
                        && (0..=w - sx).any(|x0| {
                            (y + 1 - sy..=y).all(|yy| (x0..x0 + sx).all(|x| e[yy * w + x] != 0))
                        })
                });
                let want_rows = bottoms.clone().min().zip(bottoms.max());
                assert_eq!(rect_rows(&e, w, sx, sy), want_rows, "{w}x{h} {sx}x{sy}");
                assert_eq!(
                    open_rect(&e, w, h, sx, sy).unwrap_or_else(|| vec![0; w * h]),
                    want,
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
            let ones: Vec<u32> = (0..w * h)
                .filter(|&i| m[i] != 0)
                .map(|i| i as u32)
                .collect();
            let (list, n) = components(&ones, w);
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

    /// The detector by its definition: openings of the whole 0/MAX map by the three
    /// rectangles, components by flood fill, majority value kept.
    fn naive_detect<T: Sample>(p: Plane<T>, keep_saturated: bool) -> Vec<u8> {
        let (w, h) = (p.w, p.h);
        let mut mask: Vec<u8> = p.d.iter().map(|&v| is_extreme(v) as u8).collect();
        let n_ext = mask.iter().filter(|&&m| m != 0).count();
        if !keep_saturated || n_ext == 0 {
            return mask;
        }
        let k = plateau_side(n_ext as f64 / (w * h) as f64, w * h);
        let bar = ((k * k).div_ceil(3)) | 1;
        let mut plateau = vec![0u8; w * h];
        for (sx, sy) in [(k, k), (bar, 3), (3, bar)] {
            for (a, o) in plateau.iter_mut().zip(naive_open(&mask, w, h, sx, sy)) {
                *a |= o;
            }
        }
        let lab = naive_components(&plateau, w, h);
        let n = lab
            .iter()
            .filter(|&&l| l != u32::MAX)
            .max()
            .map_or(0, |&l| l as usize + 1);
        let mut votes = vec![0i64; n];
        for (i, &l) in lab.iter().enumerate().filter(|(_, l)| **l != u32::MAX) {
            votes[l as usize] += if p.d[i] == T::MAX { 1 } else { -1 };
        }
        for (i, &l) in lab.iter().enumerate().filter(|(_, l)| **l != u32::MAX) {
            let value = if votes[l as usize] > 0 {
                T::MAX
            } else {
                T::ZERO
            };
            if p.d[i] == value {
                mask[i] = 0;
            }
        }
        mask
    }

    /// The filter by its definition, pixel by pixel: every flagged pixel's first estimate
    /// from [`estimate`] (radius 1 upwards), the unresolved grown, then Jacobi sweeps of the
    /// 8 neighbours' statistic (border replicated) on plain sorted arrays.
    fn naive_filter<T: Sample>(p: Plane<T>, params: &ImprovedParams) -> (Vec<T>, Vec<u8>) {
        let (w, h) = (p.w, p.h);
        let mask = naive_detect(p, params.keep_saturated);
        let n_flagged = mask.iter().filter(|&&m| m != 0).count();
        let smooth = match params.rule {
            Rule::Median => false,
            Rule::Smooth => true,
            Rule::Auto => n_flagged as f64 / (w * h) as f64 > params.switch_density,
        };
        let mut out = p.d.to_vec();
        let mut pending = Vec::new();
        let mut buf = Vec::new();
        for i in (0..w * h).filter(|&i| mask[i] != 0) {
            match estimate(&p, &mask, (i % w, i / w), params, smooth, &mut buf) {
                Some(v) => out[i] = v,
                None => pending.push(i),
            }
        }
        if !pending.is_empty() {
            grow(&mut out, w, h, &pending);
        }
        for _ in 0..params.sweeps {
            let cur = out.clone();
            for i in (0..w * h).filter(|&i| mask[i] != 0) {
                let mut nb = Plane::new(&cur, w, h).neighbours8(i % w, i / w);
                nb.sort_unstable();
                let r = |k: usize| nb[k].raw();
                out[i] = if smooth {
                    T::from_raw((r(2) + r(3) + r(4) + r(5) + 2) / 4)
                } else {
                    T::from_raw((r(3) + r(4)).div_ceil(2))
                };
            }
        }
        (out, mask)
    }

    /// A random image: texture, impulses at a random density and salt share, and sometimes
    /// a solid saturated block and a black bar.
    fn random_image<T: Sample>(rng: &mut SplitMix64, w: usize, h: usize) -> Vec<T> {
        let m = T::MAX.raw();
        let d = rng.uniform();
        let mut v: Vec<T> = (0..w * h)
            .map(|_| {
                if rng.uniform() < d {
                    if rng.uniform() < 0.5 { T::MAX } else { T::ZERO }
                } else {
                    T::from_raw(1 + rng.below((m - 1) as u64) as u32)
                }
            })
            .collect();
        if rng.uniform() < 0.5 && w > 4 && h > 4 {
            let (bw, bh) = (
                2 + rng.below(w as u64 / 2) as usize,
                2 + rng.below(h as u64 / 2) as usize,
            );
            let (x0, y0) = (
                rng.below((w - bw) as u64) as usize,
                rng.below((h - bh) as u64) as usize,
            );
            for y in y0..y0 + bh {
                v[y * w + x0..y * w + x0 + bw].fill(T::MAX);
            }
            let y = rng.below(h as u64) as usize;
            v[y * w..y * w + w.min(20)].fill(T::ZERO);
        }
        v
    }

    fn check_against_naive<T: Sample>(seed: u64) {
        let mut rng = SplitMix64::new(seed);
        let sizes = [
            (1, 1),
            (1, 9),
            (9, 1),
            (2, 2),
            (3, 3),
            (5, 4),
            (66, 3),
            (70, 37),
            (130, 70),
            // a last band of one row, and of two
            (9, 33),
            (67, 66),
        ];
        for (case, &(w, h)) in sizes.iter().cycle().take(120).enumerate() {
            let img = random_image::<T>(&mut rng, w, h);
            let p = Plane::new(&img, w, h);
            let params = ImprovedParams {
                keep_saturated: rng.uniform() < 0.7,
                max_radius: 1 + rng.below(4) as usize,
                min_clean: 1 + rng.below(4) as usize,
                rule: [Rule::Auto, Rule::Median, Rule::Smooth][rng.below(3) as usize],
                switch_density: rng.uniform(),
                sweeps: rng.below(4) as usize,
            };
            let (want, want_mask) = naive_filter(p, &params);
            let (mut got, mut got_mask) = (Vec::new(), Vec::new());
            filter(p, &params, &mut got, &mut got_mask).unwrap();
            let want_mask: Vec<u8> = want_mask.iter().map(|&b| flag(b != 0)).collect();
            assert_eq!(got_mask, want_mask, "case {case}: {w}x{h} {params:?}");
            assert_eq!(got, want, "case {case}: {w}x{h} {params:?}");
        }
    }

    #[test]
    fn filter_matches_its_definition() {
        check_against_naive::<u8>(11);
        check_against_naive::<u16>(12);
        // one and two threads cut the bands the same way; the result cannot depend on it
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        pool.install(|| check_against_naive::<u8>(13));
    }

    /// The test above ran the widest instance of the row kernels the CPU has; this one runs
    /// each narrower one (AVX2's 32-column blocks, the baseline's 16) against the same
    /// reference.
    #[test]
    fn every_instance_of_the_kernels_matches_the_definition() {
        crate::simd::for_each_level(|_| {
            check_against_naive::<u8>(21);
            check_against_naive::<u16>(22);
        });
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
