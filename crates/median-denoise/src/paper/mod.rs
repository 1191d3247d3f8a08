//! The paper's improved adaptive median filter, with every open decision made (see
//! [`PaperParams`] and `docs/median-denoise.md`).
use core_math::window::{max_filter_rows, min_filter_rows};

use crate::error::{Error, Result};
use crate::plane::{
    ColumnSums, LANES, Plane, any_set, flag, par_bands, row_and_ahead, segments, set_positions,
    window_sums,
};
use crate::sample::{Sample, floor_div_f32};
#[cfg(target_arch = "x86_64")]
use crate::simd::{bytes, bytes_mut};
#[cfg(target_arch = "x86_64")]
use avx512::{LinesRow, StageRow};

#[cfg(target_arch = "x86_64")]
mod avx512;
mod directions;
use crate::sort::{med3, med5, med7, sort_lower, sort3, sort5, sort8};

/// Parameters of [`crate::Method::Paper`].
///
/// Defaults: `r1 = 0.5`, `r2 = 0.8`, `exclude_flagged = true` (the best of the sweep over both
/// readings that `cargo xtask reproduce median-denoise` reruns: mean PSNR over camera, coins
/// and brick at 5-90 % noise), `density_window = 5`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default))]
pub struct PaperParams {
    /// Eq. (8): local noise density up to which the 3 × 3 window is used.
    pub r1: f64,
    /// Eq. (8): local noise density from which the 7 × 7 window is used (5 × 5 between).
    pub r2: f64,
    /// Eq. (7): side of the (odd, ≥ 3) window over which the local density R is counted.
    pub density_window: usize,
    /// Whether the directional medians skip pixels the detector flagged (the paper does not
    /// say; `false` is the literal reading, every pixel on the line; `true`, the default,
    /// measured 8 dB better on average). A line whose samples are all flagged is left out;
    /// when all four are, the literal medians are used.
    pub exclude_flagged: bool,
}

impl Default for PaperParams {
    fn default() -> Self {
        PaperParams {
            r1: 0.5,
            r2: 0.8,
            density_window: 5,
            exclude_flagged: true,
        }
    }
}

impl PaperParams {
    pub(crate) fn validate(&self) -> Result<()> {
        if !(self.r1.is_finite() && (0.0..=1.0).contains(&self.r1)) {
            return Err(Error::InvalidParameter {
                name: "r1",
                value: self.r1,
                reason: "must lie in [0, 1]",
            });
        }
        if !(self.r2.is_finite() && self.r1 <= self.r2 && self.r2 <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "r2",
                value: self.r2,
                reason: "must lie in [r1, 1]",
            });
        }
        if self.density_window < 3
            || self.density_window.is_multiple_of(2)
            || self.density_window > 15
        {
            return Err(Error::InvalidParameter {
                name: "density_window",
                value: self.density_window as f64,
                reason: "must be odd, 3 to 15",
            });
        }
        Ok(())
    }
}

/// The paper's two-stage detector (eqs. 1-6), 255 = noise ([`flag`]):
/// 1. candidate if the pixel equals the minimum or the maximum of its 5 × 5 window (clipped
///    at the border);
/// 2. with D the window's samples other than that minimum and maximum, M and T their mean and
///    (population) standard deviation: noise if `|y − M| > T`.
///
/// Decisions: a flat window (min = max) is not noise; an empty D (the window holds only its
/// two extreme values) is noise. The comparison is done in integers, exactly:
/// `(k·y − Σ)² > k·Σy² − Σ²`.
///
/// The mask goes into `mask` (resized to the image; every element is written).
pub(crate) fn detect<T: Sample>(p: Plane<T>, mask: &mut Vec<u8>) -> Result<()> {
    let (w, h) = (p.w, p.h);
    crate::plane::fit(mask, w * h, 0);
    // 8-bit images at least 5 wide go through the row kernel (its integer sums fit 32 bits
    // there), which finds the windows' extremes itself (the four side pixels of each row
    // from the column statistics it leaves); the rest by core-math's O(1) minimum and
    // maximum filters
    let fast = T::MAX.raw() <= 255 && w >= 5;
    par_bands(mask, w, |y0, chunk| {
        let rows = chunk.len() / w;
        if !fast {
            let (mut mn, mut mx) = (vec![T::ZERO; rows * w], vec![T::ZERO; rows * w]);
            min_filter_rows(p.d, w, h, 2, y0, &mut mn)?;
            max_filter_rows(p.d, w, h, 2, y0, &mut mx)?;
            for (i, o) in chunk.iter_mut().enumerate() {
                let (x, y) = (i % w, y0 + i / w);
                *o = flag(detect_at(&p, x, y, mn[i], mx[i]));
            }
            return Ok(());
        }
        // one instance of the row kernel (and one CPU token) for the whole band
        crate::simd::run(SecondStageBand { p: &p, y0, chunk });
        Ok(())
    })
}

/// Both stages at `(x, y)`, given its window's minimum `lo` and maximum `hi`.
#[inline]
fn detect_at<T: Sample>(p: &Plane<T>, x: usize, y: usize, lo: T, hi: T) -> bool {
    let v = p.d[y * p.w + x];
    (v == lo || v == hi) && lo != hi && second_stage(p, x, y, v, lo, hi)
}

/// Row buffers of the second stage's row kernel (8-bit samples).
struct RowSums<T> {
    /// Σ and Σ² of the 5 rows around the current one, per column.
    col: ColumnSums<u16>,
    col2: ColumnSums<u32>,
    /// Per column over those rows: the minimum and maximum, and how many samples equal each.
    col_lo: Vec<T>,
    col_hi: Vec<T>,
    col_n_lo: Vec<u8>,
    col_n_hi: Vec<u8>,
    /// The window's minimum and maximum, and how many samples equal each, per interior
    /// pixel.
    lo: Vec<T>,
    hi: Vec<T>,
    n_lo: Vec<u8>,
    n_hi: Vec<u8>,
}

impl<T: Sample> RowSums<T> {
    fn new(w: usize) -> Self {
        let n = w.saturating_sub(4);
        RowSums {
            col: ColumnSums::new(w, 2, 0),
            col2: ColumnSums::new(w, 2, 0),
            col_lo: vec![T::ZERO; w],
            col_hi: vec![T::ZERO; w],
            col_n_lo: vec![0; w],
            col_n_hi: vec![0; w],
            lo: vec![T::ZERO; n],
            hi: vec![T::ZERO; n],
            n_lo: vec![0; n],
            n_hi: vec![0; n],
        }
    }

    /// Each column's extremes and their counts over the rows `y0 ..= y1` of its windows that
    /// lie inside the image (the rows near the top and bottom; [`RowSums::interior_columns`]
    /// does the others).
    fn columns(&mut self, p: &Plane<T>, y0: usize, y1: usize) {
        let w = p.w;
        let row = |yy: usize| &p.d[yy * w..yy * w + w];
        // whole-row passes (they vectorise): the extremes, then the counts
        let (c_lo, c_hi) = (&mut self.col_lo[..w], &mut self.col_hi[..w]);
        let (c_nl, c_nh) = (&mut self.col_n_lo[..w], &mut self.col_n_hi[..w]);
        c_lo.copy_from_slice(row(y0));
        c_hi.copy_from_slice(row(y0));
        for yy in y0 + 1..=y1 {
            for ((l, h), &v) in c_lo.iter_mut().zip(c_hi.iter_mut()).zip(row(yy)) {
                (*l, *h) = ((*l).min(v), (*h).max(v));
            }
        }
        c_nl.fill(0);
        c_nh.fill(0);
        for yy in y0..=y1 {
            for (x, &v) in row(yy).iter().enumerate() {
                c_nl[x] += (v == c_lo[x]) as u8;
                c_nh[x] += (v == c_hi[x]) as u8;
            }
        }
    }

    /// Both stages at `(x, y)` from the per-column statistics of row `y` (left by the row
    /// kernel or [`RowSums::columns`]), for a window clipped at the border: the columns'
    /// extremes give the window's, the columns whose extreme is the window's give its counts,
    /// and the test is [`exact_test`].
    fn clipped(&self, p: &Plane<T>, x: usize, y: usize) -> bool {
        let (x0, x1, y0, y1) = p.window(x, y, 2);
        let cols = x0..=x1;
        let lo = cols
            .clone()
            .map(|c| self.col_lo[c])
            .min()
            .unwrap_or(T::ZERO);
        let hi = cols
            .clone()
            .map(|c| self.col_hi[c])
            .max()
            .unwrap_or(T::ZERO);
        let v = p.d[y * p.w + x];
        if !((v == lo || v == hi) && lo != hi) {
            return false;
        }
        let (col, col2) = (self.col.sums(), self.col2.sums());
        let (mut nl, mut nh, mut s_all, mut s2_all) = (0i64, 0i64, 0i64, 0i64);
        for c in cols.clone() {
            nl += (self.col_lo[c] == lo) as i64 * self.col_n_lo[c] as i64;
            nh += (self.col_hi[c] == hi) as i64 * self.col_n_hi[c] as i64;
            s_all += col[c] as i64;
            s2_all += col2[c] as i64;
        }
        let n = ((x1 - x0 + 1) * (y1 - y0 + 1)) as i64;
        exact_test(v, [lo, hi], [nl, nh], n, s_all, s2_all)
    }

    /// [`RowSums::columns`] for an interior row (2 ≤ y < h − 2): one pass over its window's
    /// five rows (whole-row passes per row, as `columns` makes, were measured slower here).
    #[inline(always)]
    fn interior_columns(&mut self, p: &Plane<T>, y: usize) {
        let w = p.w;
        let row = |yy: usize| &p.d[yy * w..yy * w + w];
        let r = [row(y - 2), row(y - 1), row(y), row(y + 1), row(y + 2)];
        // distinct slices, so the compiler knows the buffers do not alias and vectorises
        let (c_lo, c_hi) = (&mut self.col_lo[..w], &mut self.col_hi[..w]);
        let (c_nl, c_nh) = (&mut self.col_n_lo[..w], &mut self.col_n_hi[..w]);
        for x in 0..w {
            let v = [r[0][x], r[1][x], r[2][x], r[3][x], r[4][x]];
            let l = v[0].min(v[1]).min(v[2]).min(v[3]).min(v[4]);
            let h = v[0].max(v[1]).max(v[2]).max(v[3]).max(v[4]);
            let (mut nl, mut nh) = (0u8, 0u8);
            for q in v {
                nl += (q == l) as u8;
                nh += (q == h) as u8;
            }
            (c_lo[x], c_hi[x], c_nl[x], c_nh[x]) = (l, h, nl, nh);
        }
    }

    /// The second stage on row `y`'s columns 2 ..< w − 2, every pixel at once, branch-free:
    /// the per-column statistics over the window's rows (for the interior rows, 2 ≤ y < h −
    /// 2, one pass over the five rows, with Σ and Σ² carried from row to row; else
    /// [`RowSums::columns`]); the window's minimum and maximum and their counts separably
    /// (per window: the extremes of its five columns', and the counts of the columns whose
    /// extreme is the window's); the exact integer test of [`second_stage`] in `i32` (for
    /// 8-bit samples `|k·y − Σ|² ≤ 6375²` and `k·Σy² ≤ 25 · 25 · 255²`), or with the
    /// intrinsic kernels in 16-bit lanes ([`avx512::second_stage`]);
    /// noncandidates stay 0. The input row it reads first two rows from now, and `out_ahead`
    /// (the mask row it writes then), are prefetched.
    #[inline(always)]
    fn second_stage_row(
        &mut self,
        p: &Plane<T>,
        y: usize,
        out: &mut [u8],
        out_ahead: &[u8],
        token: Token,
    ) {
        let w = p.w;
        let row = |yy: usize| &p.d[yy * w..yy * w + w];
        let ahead = if y + 4 < p.h { row(y + 4) } else { &[] };
        if token.is_none() {
            crate::simd::prefetch(ahead);
            crate::simd::prefetch(out_ahead);
        }
        // the sums carried from the row before; the extremes and counts over the window's
        // rows inside the image, whose number gives the samples of a window of five columns
        self.col.at(p.d, p.h, y, |v: T| v.raw() as u16);
        self.col2.at(p.d, p.h, y, |v: T| v.raw() * v.raw());
        let (_, _, y0, y1) = p.window(0, y, 2);
        let samples = 5 * (y1 - y0 + 1) as i32;
        if samples < 25 {
            self.columns(p, y0, y1);
        } else {
            self.interior_columns(p, y);
        }
        let (col, col2) = (self.col.sums(), self.col2.sums());
        let n = w - 4;
        // distinct slices, so the compiler knows the buffers do not alias and vectorises
        let (lo, hi) = (&mut self.lo[..n], &mut self.hi[..n]);
        let (n_lo, n_hi) = (&mut self.n_lo[..n], &mut self.n_hi[..n]);
        let (c_lo, c_hi) = (&self.col_lo[..w], &self.col_hi[..w]);
        let (c_nl, c_nh) = (&self.col_n_lo[..w], &self.col_n_hi[..w]);
        #[cfg(target_arch = "x86_64")]
        if let Some(t) = token
            && let (Some(centre), Some(col_lo), Some(col_hi), Some(ahead)) = (
                bytes(&row(y)[2..w - 2]),
                bytes(c_lo),
                bytes(c_hi),
                bytes(ahead),
            )
        {
            let r = StageRow {
                centre,
                col_lo,
                col_hi,
                col_n_lo: c_nl,
                col_n_hi: c_nh,
                col,
                col2,
                samples: samples as i16,
                ahead: [ahead, out_ahead],
            };
            return avx512::second_stage(t, &r, &mut out[2..w - 2]);
        }
        // the window's extremes: the extremes of its five columns'; its counts: those of the
        // columns whose extreme is the window's (one pass, the five columns as shifted rows)
        let cl: [&[T]; 5] = std::array::from_fn(|j| &c_lo[j..j + n]);
        let ch: [&[T]; 5] = std::array::from_fn(|j| &c_hi[j..j + n]);
        let cnl: [&[u8]; 5] = std::array::from_fn(|j| &c_nl[j..j + n]);
        let cnh: [&[u8]; 5] = std::array::from_fn(|j| &c_nh[j..j + n]);
        for i in 0..n {
            let l = cl[0][i]
                .min(cl[1][i])
                .min(cl[2][i])
                .min(cl[3][i])
                .min(cl[4][i]);
            let h = ch[0][i]
                .max(ch[1][i])
                .max(ch[2][i])
                .max(ch[3][i])
                .max(ch[4][i]);
            let (mut nl, mut nh) = (0u8, 0u8);
            for j in 0..5 {
                nl += cnl[j][i] & ((cl[j][i] == l) as u8).wrapping_neg();
                nh += cnh[j][i] & ((ch[j][i] == h) as u8).wrapping_neg();
            }
            (lo[i], hi[i], n_lo[i], n_hi[i]) = (l, h, nl, nh);
        }
        let centre = &row(y)[2..w - 2];
        let out = &mut out[2..w - 2];
        for i in 0..n {
            let s_all = (col[i] + col[i + 1] + col[i + 2] + col[i + 3] + col[i + 4]) as i32;
            let s2_all = (col2[i] + col2[i + 1] + col2[i + 2] + col2[i + 3] + col2[i + 4]) as i32;
            let (v, l, h) = (
                centre[i].raw() as i32,
                lo[i].raw() as i32,
                hi[i].raw() as i32,
            );
            let (nl, nh) = (n_lo[i] as i32, n_hi[i] as i32);
            let k = samples - nl - nh;
            let s = s_all - nl * l - nh * h;
            let s2 = s2_all - nl * l * l - nh * h * h;
            let a = k * v - s;
            let noise = (k == 0) | (a * a > k * s2 - s * s);
            let cand = ((v == l) | (v == h)) & (l != h);
            out[i] = flag(cand & noise);
        }
    }
}

/// [`RowSums::second_stage_row`] as a kernel for [`crate::simd::run`] (its 32-bit products
/// and byte counts vectorise twice as wide with AVX2, four times with AVX-512). One call per
/// row, not per band: with the band's row loop inside the kernel the frame ran about 10 %
/// slower (1 thread, 10 %, alternating builds, both orders).
struct SecondStageBand<'a, T> {
    p: &'a Plane<'a, T>,
    /// The band's first row.
    y0: usize,
    /// Its mask rows.
    chunk: &'a mut [u8],
}

/// The intrinsic kernels' token (the CPU checked once per band), or none.
#[cfg(target_arch = "x86_64")]
type Token = Option<crate::simd::Avx512>;
#[cfg(not(target_arch = "x86_64"))]
type Token = Option<()>;

impl<T: Sample> crate::simd::Kernel for SecondStageBand<'_, T> {
    type Out = ();
    #[inline(always)]
    fn run<const B: usize>(self) {
        let Self { p, y0, chunk } = self;
        let w = p.w;
        // the intrinsic kernel spreads its prefetches over the row
        #[cfg(target_arch = "x86_64")]
        let token = crate::simd::avx512();
        #[cfg(not(target_arch = "x86_64"))]
        let token: Token = None;
        let mut sums = RowSums::new(w);
        for ly in 0..chunk.len() / w {
            let y = y0 + ly;
            let (out, out_ahead) = row_and_ahead(chunk, w, ly, 2);
            sums.second_stage_row(p, y, out, out_ahead, token);
            // the pixels whose window is clipped at the sides, from the per-column
            // statistics the row kernel leaves
            for x in [0, 1, w - 2, w - 1] {
                out[x] = flag(sums.clipped(p, x, y));
            }
        }
    }
}

#[inline]
fn second_stage<T: Sample>(p: &Plane<T>, x: usize, y: usize, v: T, lo: T, hi: T) -> bool {
    let (x0, x1, y0, y1) = p.window(x, y, 2);
    // All sums without conditions, then the minimum's and maximum's share taken out: no
    // data-dependent branch (impulses make them unpredictable).
    let (mut n, mut n_lo, mut n_hi, mut s_all, mut s2_all) = (0i64, 0i64, 0i64, 0i64, 0i64);
    for yy in y0..=y1 {
        for &q in &p.d[yy * p.w + x0..=yy * p.w + x1] {
            let v = q.raw() as i64;
            n += 1;
            n_lo += (q == lo) as i64;
            n_hi += (q == hi) as i64;
            s_all += v;
            s2_all += v * v;
        }
    }
    exact_test(v, [lo, hi], [n_lo, n_hi], n, s_all, s2_all)
}

/// The second stage's test for the value `v` of a window of `n` samples whose sums are
/// `s_all` and `s2_all` (values, squares), with minimum and maximum `ext` counted `counts`
/// times: D is the rest; noise when D is empty or `(k·v − Σ)² > k·Σy² − Σ²` over D, in
/// `i64`, exactly.
#[inline]
fn exact_test<T: Sample>(
    v: T,
    ext: [T; 2],
    counts: [i64; 2],
    n: i64,
    s_all: i64,
    s2_all: i64,
) -> bool {
    let ([nl, nh], [l, h]) = (counts, ext.map(|e| e.raw() as i64));
    let k = n - nl - nh;
    if k == 0 {
        return true;
    }
    let s = s_all - nl * l - nh * h;
    let s2 = s2_all - nl * l * l - nh * h * h;
    let a = k * v.raw() as i64 - s;
    a * a > k * s2 - s * s
}

pub(crate) use directions::DIRECTIONS;

/// The directional median of one line (eq. 10). With `mask`, flagged samples are skipped
/// (`None` when all are flagged).
#[inline]
fn line_median<T: Sample>(
    p: &Plane<T>,
    mask: Option<&[u8]>,
    x: usize,
    y: usize,
    (dx, dy): (isize, isize),
    l: usize,
) -> Option<T> {
    let (x, y, l) = (x as isize, y as isize, l as isize);
    let (w, h) = (p.w as isize, p.h as isize);
    let inside = x >= l && y >= l && x + l < w && y + l < h;
    let (c, stride) = (x + y * w, dx + dy * w);
    let at = |i: isize| {
        if inside {
            (c + i * stride) as usize
        } else {
            let xx = (x + i * dx).clamp(0, w - 1);
            let yy = (y + i * dy).clamp(0, h - 1);
            (xx + yy * w) as usize
        }
    };
    match mask {
        None => Some(match l {
            1 => med3(p.d[at(-1)], p.d[at(0)], p.d[at(1)]),
            2 => med5([p.d[at(-2)], p.d[at(-1)], p.d[at(0)], p.d[at(1)], p.d[at(2)]]),
            _ => med7([
                p.d[at(-3)],
                p.d[at(-2)],
                p.d[at(-1)],
                p.d[at(0)],
                p.d[at(1)],
                p.d[at(2)],
                p.d[at(3)],
            ]),
        }),
        Some(m) => {
            // Flagged samples enter as 0 and are skipped by rank: sorted, the z of them come
            // first (ties with clean zeros are equal values), so the clean samples' lower
            // median is at rank z + (n − 1) / 2. A fixed network per length, no branch on n.
            let mut buf = [T::MAX; 8];
            let mut z = 0;
            for (k, i) in (-l..=l).enumerate() {
                let j = at(i);
                let f = m[j] != 0;
                buf[k] = T::select(f, T::ZERO, p.d[j]);
                z += f as usize;
            }
            let len = 2 * l as usize + 1;
            if z == len {
                return None;
            }
            let rank = z + (len - z - 1) / 2;
            Some(match l {
                1 => sort3([buf[0], buf[1], buf[2]])[rank],
                2 => sort5([buf[0], buf[1], buf[2], buf[3], buf[4]])[rank],
                // seven samples and one MAX, which sorts last
                _ => sort8(buf)[rank],
            })
        }
    }
}

/// Eqs. (11)-(12): `g = Σ c_k·M_k` with `c_k = M_k / Σ M_j`, i.e. `Σ M_k² / Σ M_k`, rounded to
/// nearest. Decision for 0/0 (every median is 0): g = 0, the limit of the expression (it lies
/// between the smallest and largest median).
#[inline]
pub(crate) fn weighted_median<T: Sample>(m: &[T]) -> T {
    let s: u64 = m.iter().map(|v| v.raw() as u64).sum();
    let s2: u64 = m.iter().map(|v| (v.raw() as u64).pow(2)).sum();
    weighted_from_sums(s, s2)
}

/// [`weighted_median`] from `s = Σ M_k` and `s2 = Σ M_k²`.
#[inline(always)]
fn weighted_from_sums<T: Sample>(s: u64, s2: u64) -> T {
    if s == 0 {
        return T::ZERO;
    }
    let a = s2 + s / 2;
    if T::MAX.raw() <= 255 {
        // 8 bits: s ≤ 4 · 255 and a ≤ 255.5 · s < 2¹⁹, and ⌊a · ⌈2³²/s⌉ / 2³²⌋ = ⌊a/s⌋ for
        // every a < 2³²/s (the multiplier's excess e = ⌈2³²/s⌉·s − 2³² < s adds a·e/(s·2³²) <
        // 1/s, less than the distance from a/s up to the next integer). A multiplication, not
        // `floor_div_f32`: this runs one flagged pixel at a time, where the division's latency
        // showed in the profile.
        return T::from_raw(((a * RECIPROCALS[s as usize]) >> 32) as u32);
    }
    // ⌊a / s⌋ by an f64 division, exact: both operands are integers below 2⁵³
    // (s2 ≤ 4 · 65535²), and a quotient that is not an integer lies at least 1/s ≥ 2⁻¹⁸ below
    // the next one, far more than its rounding error (≤ 2⁻³⁷ at quotients < 2¹⁶).
    T::from_raw(((a as f64) / s as f64) as u32)
}

/// `⌈2³² / s⌉` for the sums `s` of up to four 8-bit medians (index 0 unused).
static RECIPROCALS: [u64; 4 * 255 + 1] = {
    let mut t = [0u64; 4 * 255 + 1];
    let mut s = 1;
    while s < t.len() {
        t[s] = (1u64 << 32).div_ceil(s as u64);
        s += 1;
    }
    t
};

/// Eq. (11) over the four 3-sample lines through a flagged interior pixel `(x, y)` (`1 ≤ x <
/// w − 1`, `1 ≤ y < h − 1`) with flagged samples skipped: the same value as the general path
/// ([`line_median`] with the mask, then [`weighted_median`]), computed without its clamping and
/// sorting. The centre is flagged, so each line keeps its two ends: both clean, the lower
/// median is their minimum; one clean, that one (a flagged end enters as MAX, so the minimum
/// is still right); none, the line is left out. `None` when every line is left out (the
/// caller falls back to the literal medians).
#[inline(always)]
fn clean_lines3<T: Sample>(p: &Plane<T>, m: &[u8], x: usize, y: usize) -> Option<T> {
    // the 3 × 3 neighbourhood's rows, samples and flags (one bounds check per row)
    let at = |yy: usize| yy * p.w + x - 1..yy * p.w + x + 2;
    let (d, f) = (
        [&p.d[at(y - 1)], &p.d[at(y)], &p.d[at(y + 1)]],
        [&m[at(y - 1)], &m[at(y)], &m[at(y + 1)]],
    );
    let (mut s, mut s2, mut lines) = (0u64, 0u64, 0u32);
    for (dx, dy) in DIRECTIONS {
        // the line's ends in the window: row 1 ∓ dy, column 1 ∓ dx
        let (ya, xa) = ((1 - dy) as usize, (1 - dx) as usize);
        let (yb, xb) = ((1 + dy) as usize, (1 + dx) as usize);
        let (fa, fb) = (f[ya][xa] != 0, f[yb][xb] != 0);
        let va = T::select(fa, T::MAX, d[ya][xa]);
        let vb = T::select(fb, T::MAX, d[yb][xb]);
        let keep = !(fa & fb) as u64;
        let med = va.min(vb).raw() as u64 * keep;
        s += med;
        s2 += med * med;
        lines += keep as u32;
    }
    (lines > 0).then(|| weighted_from_sums(s, s2))
}

/// Eq. (11) over the four lines of half-length `L` through each of the [`LANES`] pixels of
/// row `y` from column `xs`, flagged samples skipped, for flagged pixels (the centre is not
/// read: it is flagged), every pixel at once and branch-free: the estimate into `g`, whether
/// any line is left into `ok` (1, else 0). The same value as the general path ([`line_median`]
/// with the mask, then [`weighted_median`]): a line's `2L` other samples with the flagged
/// ones as MAX are sorted, so the `n` clean ones come first and their lower median is the
/// one of rank `(n − 1) / 2`; a line with none is left out (its median enters the sums as 0).
/// The window must lie inside the image (`L ≤ xs`, `xs + LANES + L ≤ w`, `L ≤ y < h − L`).
///
/// For 8-bit samples only, where the rounded quotient `⌊(Σ M² + ⌊Σ M / 2⌋) / Σ M⌋` is exact in
/// f32 ([`floor_div_f32`]: dividend below 2¹⁹, divisor at most 1020, quotient at most 255.5,
/// so `q · 2⁻²⁴ < 1/1020`).
#[inline(always)]
fn clean_lines_segment<T: Sample, const L: usize>(
    p: &Plane<T>,
    m: &[u8],
    xs: usize,
    y: usize,
    g: &mut [T; LANES],
    ok: &mut [u8; LANES],
) {
    let w = p.w;
    // byte lanes first (a loop with u32 results would run them at eight lanes)
    let mut meds = [[T::ZERO; LANES]; 4];
    let mut lines = [0u8; LANES];
    for ((dx, dy), med) in DIRECTIONS.into_iter().zip(&mut meds) {
        // the line's samples at offsets −L ..= −1, 1 ..= L, as rows of LANES pixels
        let at = |k: usize| {
            let i = if k < L {
                k as isize - L as isize
            } else {
                k as isize - L as isize + 1
            };
            let c = ((y as isize + i * dy) * w as isize + xs as isize + i * dx) as usize;
            let d: &[T; LANES] = p.d[c..c + LANES].try_into().expect("LANES samples");
            let f: &[u8; LANES] = m[c..c + LANES].try_into().expect("LANES flags");
            (d, f)
        };
        let rows: [_; 6] = std::array::from_fn(|k| at(k.min(2 * L - 1)));
        for j in 0..LANES {
            let mut v = [T::MAX; 6];
            let mut n = 0u8;
            for k in 0..2 * L {
                let f = rows[k].1[j] != 0;
                v[k] = T::select(f, T::MAX, rows[k].0[j]);
                n += !f as u8;
            }
            let v = sort_lower::<T, L>(v);
            let mut lm = v[0];
            for (r, &vr) in v.iter().enumerate().take(L).skip(1) {
                lm = T::select(n > 2 * r as u8, vr, lm);
            }
            med[j] = T::select(n > 0, lm, T::ZERO);
            lines[j] += (n > 0) as u8;
        }
    }
    for j in 0..LANES {
        let m = [0, 1, 2, 3].map(|k| meds[k][j].raw());
        let s = m[0] + m[1] + m[2] + m[3];
        let s2 = m[0] * m[0] + m[1] * m[1] + m[2] * m[2] + m[3] * m[3];
        g[j] = T::from_raw(floor_div_f32(s2 + s / 2, s.max(1)));
    }
    for j in 0..LANES {
        ok[j] = (lines[j] > 0) as u8;
    }
}

/// Eq. (8): the window half-length for a local density `r`: 3 × 3 when `r ≤ r1`, 5 × 5 when
/// `r1 < r ≤ r2`, 7 × 7 above (the printed cases overlap at `r1` and `r2`; the first one
/// that holds wins).
#[inline]
pub(crate) fn half_length(r: f64, params: &PaperParams) -> usize {
    if r <= params.r1 {
        1
    } else if r <= params.r2 {
        2
    } else {
        3
    }
}

/// The paper's filter on a plane: detect, count the local density R over `density_window`
/// (clipped window; R = flagged / pixels in it), pick 3/5/7 by eq. (8), replace each flagged
/// pixel by eq. (11) over the four lines of the noisy input (non-recursive). The image goes
/// into `out`, the detector's mask into `mask` (both resized to the image; every element is
/// written, so buffers of an earlier frame are reused as they are).
///
/// `params` are validated by the caller ([`crate::Method`]'s check in `denoise_image`).
pub(crate) fn filter<T: Sample>(
    p: Plane<T>,
    params: &PaperParams,
    out: &mut Vec<T>,
    mask: &mut Vec<u8>,
) -> Result<()> {
    detect(p, mask)?;
    let dr = params.density_window / 2;
    let (w, h) = (p.w, p.h);
    let m = &*mask;
    crate::plane::fit(out, w * h, T::ZERO);
    // eq. (8) by the count, for density windows inside the image (same expression): the
    // half-length grows with the count, so it is 1 below `n[0]`, 2 below `n[1]`, else 3
    let area = (2 * dr + 1) * (2 * dr + 1);
    let below = |l: usize| {
        (0..=area)
            .take_while(|&c| half_length(c as f64 / area as f64, params) <= l)
            .count() as u8
    };
    let n = [below(1), below(2)];
    // 8-bit images with flagged samples skipped go through the row kernels on the pixels
    // whose density window and longest lines lie inside the image
    let margin = dr.max(3);
    let kernel = params.exclude_flagged && T::MAX.raw() <= 255 && w >= 2 * margin + LANES;
    let s = Shared {
        p,
        m,
        params,
        dr,
        n,
        margin: kernel.then_some(margin),
    };
    par_bands(out, w, |y0, chunk| {
        crate::simd::run(FilterBand { s: &s, y0, chunk });
        Ok(())
    })
}

/// [`Shared::band`] as a kernel for [`crate::simd::run`]. (A `Plain` closure, even marked
/// `#[inline(always)]`, stayed an out-of-line baseline call here: a third slower, measured.)
struct FilterBand<'a, T> {
    s: &'a Shared<'a, T>,
    y0: usize,
    chunk: &'a mut [T],
}

impl<T: Sample> crate::simd::Kernel for FilterBand<'_, T> {
    type Out = ();
    #[inline(always)]
    fn run<const B: usize>(self) {
        self.s.band(self.y0, self.chunk);
    }
}

/// What every band of [`filter`] reads.
struct Shared<'a, T> {
    p: Plane<'a, T>,
    m: &'a [u8],
    params: &'a PaperParams,
    /// The density window's half-side.
    dr: usize,
    /// Eq. (8) for density windows inside the image: the counts below `n[0]` choose the
    /// 3 × 3 window, those below `n[1]` the 5 × 5 (at most 15² + 1).
    n: [u8; 2],
    /// Where the row kernels run ([`filter`]): the rows and columns at least this far from
    /// the border.
    margin: Option<usize>,
}

impl<T: Sample> Shared<'_, T> {
    /// Eq. (8)'s half-length for `count` flagged pixels in a density window inside the image.
    #[inline(always)]
    fn inner_half(&self, count: u8) -> u8 {
        1 + (count >= self.n[0]) as u8 + (count >= self.n[1]) as u8
    }

    /// Rows `y0 ..` of the output into `chunk`.
    #[inline(always)]
    fn band(&self, y0: usize, chunk: &mut [T]) {
        let (p, m, dr) = (&self.p, self.m, self.dr);
        let (w, h) = (p.w, p.h);
        let mut xs = Vec::new();
        // Flagged pixels per column over the rows of the density window (clipped), padded
        // with `dr` zeros on each side, carried from row to row; then per row the window
        // counts as (2·dr + 1) shifted whole-row sums (at most 15 · 15 < 256).
        let mut col = ColumnSums::<u8>::new(w, dr, dr);
        let mut count = vec![0u8; w];
        let mut rest = vec![0u8; w];
        let (mut g, mut ok, mut half) = ([T::ZERO; LANES], [0u8; LANES], [0u8; LANES]);
        for ly in 0..chunk.len() / w {
            let y = y0 + ly;
            let (orow, out_ahead) = row_and_ahead(chunk, w, ly, 2);
            // the rows the next rows read first (the frame's detection in between has moved
            // them out of the near caches) and the output row written two rows from now:
            // prefetched here, or by the intrinsic line kernel as it goes
            let prefetch = || {
                if y + 4 < h {
                    crate::simd::prefetch(&p.d[(y + 4) * w..(y + 5) * w]);
                    crate::simd::prefetch(&m[(y + 4) * w..(y + 5) * w]);
                }
                crate::simd::prefetch(out_ahead);
            };
            // a flag is 0 or 255: its low bit counts it
            let cols = col.at(m, h, y, |b| b & 1);
            let mrow = &m[y * w..y * w + w];
            // the row starts as the input's (the unflagged pixels keep their values): copied
            // here, or by the intrinsic line kernel as it goes
            let input = &p.d[y * w..y * w + w];
            if !any_set(mrow) {
                prefetch();
                orow.copy_from_slice(input);
                continue;
            }
            window_sums(cols, 2 * dr + 1, &mut count);
            // the flagged pixels the row kernel leaves to the general path, and the columns
            // where it may have left some
            let (rest, scan) = if let Some(mg) = self.margin
                && y >= mg
                && y + mg < h
            {
                // with the intrinsic kernels, the 3 × 3 and 5 × 5 cases of the whole row
                // first; the segments then only for the 7 × 7 windows, if the row has any
                let (first, left) = match self.lines_row(y, mg, &count, orow, &mut rest, out_ahead)
                {
                    Some((longer, left)) => (if longer { 3 } else { 4 }, left),
                    None => {
                        prefetch();
                        orow.copy_from_slice(input);
                        rest.copy_from_slice(mrow);
                        (1, true)
                    }
                };
                for (x0, _, _) in segments(mg, w - mg).filter(|_| first <= 3) {
                    let (f, c) = (&mrow[x0..x0 + LANES], &count[x0..x0 + LANES]);
                    // each pixel's half-length, 0 where not flagged; which ones occur
                    let mut occurs = [0u8; 3];
                    for j in 0..LANES {
                        half[j] = self.inner_half(c[j]) & flag(f[j] != 0);
                        for (k, o) in occurs.iter_mut().enumerate() {
                            *o |= (half[j] == k as u8 + 1) as u8;
                        }
                    }
                    let r = &mut rest[x0..x0 + LANES];
                    for l in first..=3u8 {
                        if occurs[l as usize - 1] == 0 {
                            continue;
                        }
                        match l {
                            1 => clean_lines_segment::<T, 1>(p, m, x0, y, &mut g, &mut ok),
                            2 => clean_lines_segment::<T, 2>(p, m, x0, y, &mut g, &mut ok),
                            _ => clean_lines_segment::<T, 3>(p, m, x0, y, &mut g, &mut ok),
                        }
                        let o = &mut orow[x0..x0 + LANES];
                        for j in 0..LANES {
                            let done = (half[j] == l) & (ok[j] != 0);
                            o[j] = T::select(done, g[j], o[j]);
                            r[j] &= flag(!done);
                        }
                    }
                }
                // nothing left between the margins: only the two sides to scan
                let scan = if left {
                    [0..w, 0..0]
                } else {
                    [0..mg, w - mg..w]
                };
                (&rest[..], scan)
            } else {
                prefetch();
                orow.copy_from_slice(input);
                (mrow, [0..w, 0..0])
            };
            for cols in scan {
                for &i in set_positions(&rest[cols.clone()], &mut xs) {
                    let x = cols.start + i;
                    orow[x] = self.pixel(x, y, count[x]);
                }
            }
        }
    }

    /// With the intrinsic kernels ([`crate::simd::avx512`], 8-bit samples): the 3 × 3 and
    /// 5 × 5 cases of the row kernels on the columns `mg .. w − mg` of row `y` (density
    /// counts `count`) by [`avx512::lines_row`]: `orow` is written whole (the
    /// input row with the estimates), and `rest` (the row's flags without the pixels done);
    /// then whether a flagged pixel there needs the 7 × 7 window, and whether any flag is
    /// left there. `None` without them (both untouched; the segments do every case).
    #[inline(always)]
    fn lines_row(
        &self,
        y: usize,
        mg: usize,
        count: &[u8],
        orow: &mut [T],
        rest: &mut [u8],
        out_ahead: &[T],
    ) -> Option<(bool, bool)> {
        #[cfg(target_arch = "x86_64")]
        if let Some(t) = crate::simd::avx512()
            && let (Some(d), Some(orow), Some(out_ahead)) =
                (bytes(self.p.d), bytes_mut(orow), bytes(out_ahead))
        {
            let w = self.p.w;
            fn rows(s: &[u8], y: usize, w: usize) -> [&[u8]; 5] {
                [y - 2, y - 1, y, y + 1, y + 2].map(|yy| &s[yy * w..yy * w + w])
            }
            fn ahead(s: &[u8], y: usize, w: usize) -> &[u8] {
                s.get((y + 4) * w..(y + 5) * w).unwrap_or(&[])
            }
            let r = LinesRow {
                d: rows(d, y, w),
                m: rows(self.m, y, w),
                count,
                below: self.n,
                ahead: [ahead(d, y, w), ahead(self.m, y, w), out_ahead],
            };
            return Some(avx512::lines_row(t, &r, mg..w - mg, orow, rest));
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (y, mg, count, orow, rest, out_ahead);
        None
    }

    /// The estimate of the flagged pixel `(x, y)` whose density window holds `count` flagged
    /// pixels: eq. (8)'s window, then eq. (11) over its four lines.
    #[inline(always)]
    fn pixel(&self, x: usize, y: usize, count: u8) -> T {
        let (p, m, params, dr) = (&self.p, self.m, self.params, self.dr);
        let (w, h) = (p.w, p.h);
        let l = if y >= dr && y + dr < h && x >= dr && x + dr < w {
            self.inner_half(count) as usize
        } else {
            let (x0, x1, wy0, wy1) = p.window(x, y, dr);
            let r = count as f64 / ((x1 - x0 + 1) * (wy1 - wy0 + 1)) as f64;
            half_length(r, params)
        };
        if l == 1
            && params.exclude_flagged
            && (1..h - 1).contains(&y)
            && (1..w - 1).contains(&x)
            && let Some(g) = clean_lines3(p, m, x, y)
        {
            return g;
        }
        let skip = params.exclude_flagged.then_some(m);
        let mut meds = [T::ZERO; 4];
        let mut n = 0;
        for d in DIRECTIONS {
            if let Some(v) = line_median(p, skip, x, y, d, l) {
                meds[n] = v;
                n += 1;
            }
        }
        if n == 0 {
            // every sample on every line is flagged: fall back to the literal reading
            for (k, d) in DIRECTIONS.into_iter().enumerate() {
                meds[k] = line_median(p, None, x, y, d, l).unwrap_or(p.d[y * w + x]);
            }
            n = 4;
        }
        weighted_median(&meds[..n])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The detector's 8-bit row kernel (separable counts, column sums) equals the per-pixel
    /// second stage on every pixel, in every instance the CPU has (AVX-512, AVX2,
    /// baseline), and the filter's output does not depend on the instance.
    #[test]
    fn row_kernel_equals_the_per_pixel_stage_in_every_instance() {
        let check = |d: &[u8], w: usize, h: usize| {
            let p = Plane::new(d, w, h);
            let want: Vec<u8> = (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, i / w);
                    let (x0, x1, y0, y1) = p.window(x, y, 2);
                    let win = (y0..=y1).flat_map(|yy| (x0..=x1).map(move |xx| d[yy * w + xx]));
                    let (lo, hi) = (win.clone().min().unwrap(), win.max().unwrap());
                    let v = d[i];
                    flag((v == lo || v == hi) && lo != hi && second_stage(&p, x, y, v, lo, hi))
                })
                .collect();
            let mut outs = Vec::new();
            crate::simd::for_each_level(|level| {
                let mut mask = Vec::new();
                detect(p, &mut mask).unwrap();
                assert_eq!(mask, want, "{w}x{h}, {level:?}");
                let mut out = Vec::new();
                filter(p, &PaperParams::default(), &mut out, &mut mask).unwrap();
                outs.push(out);
            });
            assert!(outs.windows(2).all(|o| o[0] == o[1]), "{w}x{h}");
            want
        };
        let mut rng = core_math::rng::SplitMix64::new(5);
        for (w, h) in [(5, 5), (6, 9), (40, 37), (70, 12), (3, 40), (131, 21)] {
            for _ in 0..20 {
                let d: Vec<u8> = (0..w * h)
                    .map(|_| match rng.below(4) {
                        0 => 0,
                        1 => 255,
                        2 => 100 + rng.below(3) as u8,
                        _ => rng.below(256) as u8,
                    })
                    .collect();
                check(&d, w, h);
            }
        }
        // a tie, |y − M| = T exactly, is not noise: the window of (20, 4) holds 255 (the
        // centre), 213 four times, 3 once and 0 elsewhere, so D = {3, 213 × 4} (M = 171,
        // T = 84) and 255 − M = T
        let (w, h) = (40, 9);
        let mut d = vec![0u8; w * h];
        d[4 * w + 20] = 255;
        for (x, y) in [(18, 2), (19, 3), (21, 5), (22, 6)] {
            d[y * w + x] = 213;
        }
        d[2 * w + 22] = 3;
        let want = check(&d, w, h);
        assert_eq!(want[4 * w + 20], 0);
        // a pepper pixel whose four 5-sample lines are salt: 17 flagged pixels in its density
        // window choose the 5 × 5 window, every line is left out, and the literal medians
        // (255 on each line) give 255
        let (w, h, (px, py)) = (80, 12, (40, 6));
        let mut d: Vec<u8> = (0..w * h).map(|i| 100 + (i % 7) as u8).collect();
        d[py * w + px] = 0;
        for (dx, dy) in DIRECTIONS {
            for i in [-2, -1, 1, 2] {
                d[(py as isize + i * dy) as usize * w + (px as isize + i * dx) as usize] = 255;
            }
        }
        let mask = check(&d, w, h);
        let count = (py - 2..=py + 2)
            .flat_map(|yy| (px - 2..=px + 2).map(move |xx| yy * w + xx))
            .filter(|&i| mask[i] != 0)
            .count();
        assert_eq!(count, 17);
        let (mut out, mut m) = (Vec::new(), Vec::new());
        filter(
            Plane::new(&d, w, h),
            &PaperParams::default(),
            &mut out,
            &mut m,
        )
        .unwrap();
        assert_eq!(out[py * w + px], 255);
    }

    /// The 8-bit reciprocal multiplication equals the integer division at every sum of four
    /// medians and on both sides of every quotient step up to 256 (the product is monotone
    /// in the dividend, so the steps are where it could go wrong).
    #[test]
    fn reciprocals_divide_exactly() {
        for s in 1..RECIPROCALS.len() as u64 {
            for q in 0..=256u64 {
                for a in [q * s, q * s + s - 1, (q * s).saturating_sub(1)] {
                    assert_eq!((a * RECIPROCALS[s as usize]) >> 32, a / s, "{a} / {s}");
                }
            }
        }
    }

    /// The f64 division (16 bits) and the reciprocal (8 bits) equal the integer division on
    /// extreme and random medians.
    #[test]
    fn weighted_median_equals_integer_division() {
        let exact = |m: &[u16]| {
            let s: u64 = m.iter().map(|&v| v as u64).sum();
            let s2: u64 = m.iter().map(|&v| (v as u64).pow(2)).sum();
            (s2 + s / 2).checked_div(s).unwrap_or(0) as u16
        };
        let mut rng = core_math::rng::SplitMix64::new(21);
        let picks = [0u16, 1, 2, 254, 255, 256, 32767, 65534, 65535];
        for n in 1..=4 {
            for _ in 0..20_000 {
                let m: Vec<u16> = (0..n)
                    .map(|_| {
                        if rng.uniform() < 0.5 {
                            picks[rng.below(picks.len() as u64) as usize]
                        } else {
                            rng.below(65536) as u16
                        }
                    })
                    .collect();
                assert_eq!(weighted_median(&m), exact(&m), "{m:?}");
                // the same medians scaled to 8 bits take the reciprocal path
                let m8: Vec<u8> = m.iter().map(|&v| (v >> 8) as u8).collect();
                let m16: Vec<u16> = m8.iter().map(|&v| v as u16).collect();
                assert_eq!(weighted_median(&m8) as u16, exact(&m16), "{m8:?}");
            }
        }
    }
}
