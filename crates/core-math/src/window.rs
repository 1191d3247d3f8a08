//! Window kernels over square `(2r+1)²` neighbourhoods in O(1) per pixel, on row-major planes
//! (`&[T]`, `width × height`, no padding between rows) or `image` gray buffers.
//!
//! - [`min_filter`] / [`max_filter`]: separable and streaming (row buffers only; the output
//!   is the one full-size allocation; [`min_filter_rows`] / [`max_filter_rows`] write a band
//!   of output rows into the caller's buffer). Along x, by doubling: `⌈log₂(2r+1)⌉ + 1` element-wise
//!   passes per row (vectorised). Along y, up to r = 3 the direct fold of the 2r+1 rows;
//!   beyond, van Herk / Gil-Werman over blocks of 2r+1 rows: three element-wise operations
//!   per pixel whatever `r`.
//! - [`box_sum`], [`box_mean`], [`box_mean_var`]: running column sums (vertical, O(1) per
//!   pixel), then the window sums along each row by binary decomposition of the window
//!   (element-wise passes), accumulated in `f64`: exact for 8- and 16-bit data at any image
//!   size used in practice.
//!
//! **Borders**: the window is clipped to the image. For min/max this equals replicating the
//! edge pixels (OpenCV's `BORDER_REPLICATE`); for the box kernels the mean and variance are
//! taken over the pixels inside the image (the count shrinks at the borders, as in He et al.'s
//! guided-filter code), and [`box_sum`] sums those pixels only. This differs from OpenCV's
//! `boxFilter` default (`BORDER_REFLECT_101`) within `r` pixels of the border.
//!
//! Floating-point min/max use `f32::min`/`f64::min`, which ignore NaN.
//!
//! ```
//! use core_math::window::{min_filter, box_mean};
//! let img = [5u8, 1, 7, 3, 9, 2];   // 3 × 2
//! assert_eq!(min_filter(&img, 3, 2, 1).unwrap(), vec![1, 1, 1, 1, 1, 1]);
//! let m = box_mean(&[1.0f64, 2.0, 3.0, 4.0], 4, 1, 1).unwrap();
//! assert_eq!(m, vec![1.5, 2.0, 3.0, 3.5]);
//! ```
use image::{ImageBuffer, Luma, Primitive};

use crate::{Error, Result};

/// A pixel type the min/max kernels work on.
pub trait MinMax: Copy + Send + Sync {
    /// The smaller of two values.
    fn min2(self, other: Self) -> Self;
    /// The larger of two values.
    fn max2(self, other: Self) -> Self;
}

macro_rules! minmax_ord {
    ($($t:ty),*) => {$(
        impl MinMax for $t {
            #[inline(always)]
            fn min2(self, o: Self) -> Self { Ord::min(self, o) }
            #[inline(always)]
            fn max2(self, o: Self) -> Self { Ord::max(self, o) }
        }
    )*};
}
minmax_ord!(u8, u16, u32, i16, i32);

macro_rules! minmax_float {
    ($($t:ty),*) => {$(
        impl MinMax for $t {
            #[inline(always)]
            fn min2(self, o: Self) -> Self { <$t>::min(self, o) }
            #[inline(always)]
            fn max2(self, o: Self) -> Self { <$t>::max(self, o) }
        }
    )*};
}
minmax_float!(f32, f64);

/// A sample the box kernels can read.
pub trait Sample: Copy + Send + Sync {
    /// The value as `f64`.
    fn to_f64(self) -> f64;
}

macro_rules! sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            #[inline(always)]
            fn to_f64(self) -> f64 { self as f64 }
        }
    )*};
}
sample!(u8, u16, u32, i16, i32, f32, f64);

fn check_plane<T>(src: &[T], width: usize, height: usize) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::TooFew {
            what: "image pixels",
            min: 1,
            got: width * height,
        });
    }
    if src.len() != width * height {
        return Err(Error::SizeMismatch {
            what: "plane length vs width·height",
            expected: width * height,
            got: src.len(),
        });
    }
    Ok(())
}

/// The binary operation of a sliding filter, as a type so the kernels monomorphise (and
/// vectorise) per operation.
trait Op<T>: Copy {
    fn apply(a: T, b: T) -> T;
}

#[derive(Clone, Copy)]
struct MinOp;
#[derive(Clone, Copy)]
struct MaxOp;

impl<T: MinMax> Op<T> for MinOp {
    #[inline(always)]
    fn apply(a: T, b: T) -> T {
        a.min2(b)
    }
}

impl<T: MinMax> Op<T> for MaxOp {
    #[inline(always)]
    fn apply(a: T, b: T) -> T {
        a.max2(b)
    }
}

/// Up to this radius the direct form (2r+1 element-wise passes, which vectorise) beats van
/// Herk / Gil-Werman (three operations per element, but sequential along a row).
const DIRECT_MAX_RADIUS: usize = 3;

#[inline(always)]
fn fold_into<T: MinMax, O: Op<T>>(acc: &mut [T], other: &[T]) {
    for (a, &b) in acc.iter_mut().zip(other) {
        *a = O::apply(*a, b);
    }
}

/// `out[i] = op(a[i], b[i])`.
#[inline(always)]
fn combine<T: MinMax, O: Op<T>>(out: &mut [T], a: &[T], b: &[T]) {
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = O::apply(x, y);
    }
}

/// Horizontal pass on one row: `out[x] = op(row[x−r ..= x+r])`, window clipped to the row.
/// `scratch` holds two buffers reused across rows by the doubling form.
fn row_pass<T: MinMax, O: Op<T>>(row: &[T], out: &mut [T], r: usize, scratch: &mut [Vec<T>; 3]) {
    let w = row.len();
    let k = 2 * r + 1;
    if r <= DIRECT_MAX_RADIUS {
        // interior by shifted element-wise passes (vectorised), borders by the clipped window
        if w > 2 * r {
            let n = w - 2 * r;
            let inner = &mut out[r..r + n];
            combine::<T, O>(inner, &row[..n], &row[1..n + 1]);
            for d in 2..k {
                fold_into::<T, O>(inner, &row[d..d + n]);
            }
        }
        for x in (0..r.min(w)).chain(w.saturating_sub(r).max(r.min(w))..w) {
            let (lo, hi) = (x.saturating_sub(r), (x + r).min(w - 1));
            out[x] = row[lo + 1..=hi]
                .iter()
                .fold(row[lo], |a, &b| O::apply(a, b));
        }
        return;
    }
    // Larger windows: doubling. After the pass with shift s, a[i] = op(row[i .. i + 2s)); with
    // 2^m ≤ k < 2^(m+1), the window of k is op(a[x], a[x + k − 2^m]). ⌈log₂ k⌉ + 1 vectorised
    // passes over a row padded with r replicated edge values on each side.
    let [a, b, _] = scratch;
    a.clear();
    a.extend(std::iter::repeat_n(row[0], r));
    a.extend_from_slice(row);
    a.extend(std::iter::repeat_n(row[w - 1], r));
    b.clear();
    b.extend_from_slice(a);
    let mut n = a.len();
    let mut span = 1;
    while 2 * span <= k {
        combine::<T, O>(&mut b[..n - span], &a[..n - span], &a[span..n]);
        n -= span;
        std::mem::swap(a, b);
        span *= 2;
    }
    let shift = k - span;
    combine::<T, O>(out, &a[..w], &a[shift..shift + w]);
}

/// The separable filter, streaming: horizontal results live in a few row buffers, never in a
/// whole intermediate image. Writes the output rows `first..first + out.len() / width` into
/// `out`, reading only the source rows their windows cover.
fn sliding<T: MinMax, O: Op<T>>(
    src: &[T],
    width: usize,
    height: usize,
    r: usize,
    first: usize,
    out: &mut [T],
) -> Result<()> {
    check_plane(src, width, height)?;
    let w = width;
    if !out.len().is_multiple_of(w) || first + out.len() / w > height {
        return Err(Error::SizeMismatch {
            what: "output rows (a whole number of rows inside the image)",
            expected: (height.saturating_sub(first)) * w,
            got: out.len(),
        });
    }
    let last = first + out.len() / w; // one past the last output row
    if r == 0 {
        out.copy_from_slice(&src[first * w..last * w]);
        return Ok(());
    }
    let k = 2 * r + 1;
    let z = src[0];
    let mut scratch = [Vec::new(), Vec::new(), Vec::new()];
    let src_row = |y: usize| &src[y * w..(y + 1) * w];
    if r <= DIRECT_MAX_RADIUS {
        // Ring of k horizontally filtered rows; output row y folds source rows
        // max(0, y−r) ..= min(H−1, y+r) (clamping repeats rows, which min/max ignore).
        let mut ring = vec![z; k * w];
        let mut done = first.saturating_sub(r);
        for y in first..last {
            let (lo, hi) = (y.saturating_sub(r), (y + r).min(height - 1));
            while done <= hi {
                let slot = done % k;
                row_pass::<T, O>(
                    src_row(done),
                    &mut ring[slot * w..(slot + 1) * w],
                    r,
                    &mut scratch,
                );
                done += 1;
            }
            let o = &mut out[(y - first) * w..(y - first + 1) * w];
            let slot = |j: usize| &ring[(j % k) * w..(j % k + 1) * w];
            if lo == hi {
                o.copy_from_slice(slot(lo));
            } else {
                combine::<T, O>(o, slot(lo), slot(lo + 1));
                for j in lo + 2..=hi {
                    fold_into::<T, O>(o, slot(j));
                }
            }
        }
        return Ok(());
    }
    // van Herk / Gil-Werman along y, block by block over the padded rows p = 0..H+2r (padded
    // row p is source row clamp(p − r)). Output row y = op(h[y], g[y + k − 1]) with g/h the
    // prefix/suffix within blocks of k rows: block s's suffixes and block s+1's prefixes.
    let len = height + 2 * r;
    let mut cur = vec![z; k * w]; // block s, becomes its suffixes h
    let mut next = vec![z; k * w]; // block s+1, raw (it becomes `cur` next round)
    let mut g = vec![z; k * w]; // block s+1's prefixes
    let fill = |blk: &mut [T], s: usize, scratch: &mut [Vec<T>; 3]| {
        for i in 0..k {
            let p = s * k + i;
            if p >= len {
                break;
            }
            let y = p.saturating_sub(r).min(height - 1);
            row_pass::<T, O>(src_row(y), &mut blk[i * w..(i + 1) * w], r, scratch);
        }
    };
    // start at the block of the first output row
    let mut s = first / k;
    fill(&mut cur, s, &mut scratch);
    while s * k < last {
        let rows_s = (len - s * k).min(k);
        for i in (0..rows_s - 1).rev() {
            let (a, b) = cur.split_at_mut((i + 1) * w);
            fold_into::<T, O>(&mut a[i * w..], &b[..w]);
        }
        let has_next = (s + 1) * k < len;
        if has_next {
            fill(&mut next, s + 1, &mut scratch);
            let rows_n = (len - (s + 1) * k).min(k);
            g[..rows_n * w].copy_from_slice(&next[..rows_n * w]);
            for i in 1..rows_n {
                let (a, b) = g.split_at_mut(i * w);
                fold_into::<T, O>(&mut b[..w], &a[(i - 1) * w..]);
            }
        }
        for y in (s * k).max(first)..((s + 1) * k).min(last) {
            let i = y - s * k;
            let o = &mut out[(y - first) * w..(y - first + 1) * w];
            if i == 0 {
                o.copy_from_slice(&cur[..w]);
            } else {
                let j = i - 1; // y + k − 1 − (s+1)k
                combine::<T, O>(o, &cur[i * w..(i + 1) * w], &g[j * w..(j + 1) * w]);
            }
        }
        std::mem::swap(&mut cur, &mut next);
        s += 1;
    }
    Ok(())
}

/// The whole output of [`sliding`] in one new plane.
fn sliding_plane<T: MinMax, O: Op<T>>(
    src: &[T],
    width: usize,
    height: usize,
    r: usize,
) -> Result<Vec<T>> {
    // `sliding` checks the plane
    let mut out = src.to_vec();
    sliding::<T, O>(src, width, height, r, 0, &mut out)?;
    Ok(out)
}

/// Minimum over the `(2r+1)²` window around each pixel (window clipped to the image).
///
/// Errors: empty image, `src.len() != width·height`.
pub fn min_filter<T: MinMax>(src: &[T], width: usize, height: usize, r: usize) -> Result<Vec<T>> {
    sliding_plane::<T, MinOp>(src, width, height, r)
}

/// Maximum over the `(2r+1)²` window around each pixel (window clipped to the image).
///
/// Errors: empty image, `src.len() != width·height`.
pub fn max_filter<T: MinMax>(src: &[T], width: usize, height: usize, r: usize) -> Result<Vec<T>> {
    sliding_plane::<T, MaxOp>(src, width, height, r)
}

/// Rows `first_row .. first_row + out.len() / width` of [`min_filter`]`(src, width, height,
/// r)`, written into `out` (no allocation beyond a few row buffers). Parallel callers give
/// each band of rows its own `out` slice; the result equals the one-call filter.
///
/// Errors: as [`min_filter`], and `out` not a whole number of rows inside the image.
pub fn min_filter_rows<T: MinMax>(
    src: &[T],
    width: usize,
    height: usize,
    r: usize,
    first_row: usize,
    out: &mut [T],
) -> Result<()> {
    sliding::<T, MinOp>(src, width, height, r, first_row, out)
}

/// Rows of [`max_filter`] into `out`, as [`min_filter_rows`].
///
/// Errors: as [`min_filter_rows`].
pub fn max_filter_rows<T: MinMax>(
    src: &[T],
    width: usize,
    height: usize,
    r: usize,
    first_row: usize,
    out: &mut [T],
) -> Result<()> {
    sliding::<T, MaxOp>(src, width, height, r, first_row, out)
}

type Gray<T> = ImageBuffer<Luma<T>, Vec<T>>;

/// Runs a plane kernel on an `image` gray buffer.
fn on_image<T: Primitive>(
    img: &Gray<T>,
    kernel: impl FnOnce(&[T], usize, usize) -> Result<Vec<T>>,
) -> Result<Gray<T>> {
    let (w, h) = img.dimensions();
    let v = kernel(img.as_raw(), w as usize, h as usize)?;
    let got = v.len();
    ImageBuffer::from_raw(w, h, v).ok_or(Error::SizeMismatch {
        what: "image buffer",
        expected: (w * h) as usize,
        got,
    })
}

/// [`min_filter`] on an `image` gray buffer.
pub fn min_filter_image<T: Primitive + MinMax>(img: &Gray<T>, r: usize) -> Result<Gray<T>> {
    on_image(img, |p, w, h| min_filter(p, w, h, r))
}

/// [`max_filter`] on an `image` gray buffer.
pub fn max_filter_image<T: Primitive + MinMax>(img: &Gray<T>, r: usize) -> Result<Gray<T>> {
    on_image(img, |p, w, h| max_filter(p, w, h, r))
}

/// Horizontal clipped-window sums of `v` into `out`, by binary decomposition of the window:
/// with `p[i]` = sum of `v_pad[i .. i + 2^j)` built by doubling, the window of `k = Σ 2^j`
/// is a sum of shifted `p`'s. Every pass is element-wise (vectorises); `v_pad` is `v` with
/// `r` zeros on each side, so clipping comes for free. `scratch` holds two buffers.
fn row_window_sums(v: &[f64], r: usize, out: &mut [f64], scratch: &mut [Vec<f64>; 2]) {
    let w = v.len();
    let k = 2 * r + 1;
    let [p, q] = scratch;
    p.clear();
    p.resize(r, 0.0);
    p.extend_from_slice(v);
    p.resize(w + 2 * r, 0.0);
    out.fill(0.0);
    // offset = how much of the window is already summed into `out`
    let mut offset = 0usize;
    let mut span = 1usize;
    let mut n = p.len();
    loop {
        if k & span != 0 {
            for (o, x) in out.iter_mut().zip(&p[offset..offset + w]) {
                *o += x;
            }
            offset += span;
        }
        if 2 * span > k {
            break;
        }
        q.clear();
        q.extend(p[..n - span].iter().zip(&p[span..n]).map(|(a, b)| a + b));
        n -= span;
        std::mem::swap(p, q);
        span *= 2;
    }
}

/// Separable clipped-window sums, vertical first: running column sums over the rows of the
/// window (updated by the entering and leaving row, element-wise), then the horizontal sums of
/// that row of column sums. `emit(y, Σx, Σx²)` receives output row `y` (`Σx²` is empty unless
/// `SQ`). Memory: a few rows.
fn box_sums<T: Sample, const SQ: bool>(
    src: &[T],
    width: usize,
    height: usize,
    r: usize,
    mut emit: impl FnMut(usize, &[f64], &[f64]),
) {
    let w = width;
    let row = |y: usize| &src[y * w..(y + 1) * w];
    let mut col = vec![0.0f64; w];
    let mut col2 = vec![0.0f64; if SQ { w } else { 0 }];
    let add = |col: &mut [f64], col2: &mut [f64], y: usize, sign: f64| {
        for (c, v) in col.iter_mut().zip(row(y)) {
            *c += sign * v.to_f64();
        }
        if SQ {
            for (c, v) in col2.iter_mut().zip(row(y)) {
                let x = v.to_f64();
                *c += sign * x * x;
            }
        }
    };
    for y in 0..=r.min(height - 1) {
        add(&mut col, &mut col2, y, 1.0);
    }
    let mut s1 = vec![0.0; w];
    let mut s2 = vec![0.0; if SQ { w } else { 0 }];
    let mut scratch = [Vec::new(), Vec::new()];
    for y in 0..height {
        row_window_sums(&col, r, &mut s1, &mut scratch);
        if SQ {
            row_window_sums(&col2, r, &mut s2, &mut scratch);
        }
        emit(y, &s1, &s2);
        if y + r + 1 < height {
            add(&mut col, &mut col2, y + r + 1, 1.0);
        }
        if y >= r {
            add(&mut col, &mut col2, y - r, -1.0);
        }
    }
}

/// 1 / (number of window pixels inside the image) along one axis.
fn inv_counts(n: usize, r: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 1.0 / ((i + r).min(n - 1) - i.saturating_sub(r) + 1) as f64)
        .collect()
}

/// Sum over the clipped `(2r+1)²` window.
///
/// Errors: empty image, `src.len() != width·height`.
pub fn box_sum<T: Sample>(src: &[T], width: usize, height: usize, r: usize) -> Result<Vec<f64>> {
    check_plane(src, width, height)?;
    let mut out = vec![0.0; width * height];
    box_sums::<T, false>(src, width, height, r, |y, s, _| {
        out[y * width..(y + 1) * width].copy_from_slice(s);
    });
    Ok(out)
}

/// Mean over the pixels of the `(2r+1)²` window that lie inside the image.
///
/// Errors: empty image, `src.len() != width·height`.
pub fn box_mean<T: Sample>(src: &[T], width: usize, height: usize, r: usize) -> Result<Vec<f64>> {
    check_plane(src, width, height)?;
    let (ix, iy) = (inv_counts(width, r), inv_counts(height, r));
    let mut out = vec![0.0; width * height];
    box_sums::<T, false>(src, width, height, r, |y, s, _| {
        let cy = iy[y];
        for ((o, v), cx) in out[y * width..(y + 1) * width].iter_mut().zip(s).zip(&ix) {
            *o = v * cx * cy;
        }
    });
    Ok(out)
}

/// Windowed mean and population variance.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    /// Mean per pixel.
    pub mean: Vec<f64>,
    /// Population variance per pixel (clamped at 0 against rounding).
    pub variance: Vec<f64>,
}

/// Mean and population variance over the pixels of each clipped window
/// (`E[x²] − E[x]²`, accumulated in `f64`).
///
/// Errors: empty image, `src.len() != width·height`.
pub fn box_mean_var<T: Sample>(
    src: &[T],
    width: usize,
    height: usize,
    r: usize,
) -> Result<BoxStats> {
    check_plane(src, width, height)?;
    let (ix, iy) = (inv_counts(width, r), inv_counts(height, r));
    let mut mean = vec![0.0; width * height];
    let mut variance = vec![0.0; width * height];
    box_sums::<T, true>(src, width, height, r, |y, sum, sum2| {
        let cy = iy[y];
        let row = y * width..(y + 1) * width;
        for (((m, var), (s1, s2)), cx) in mean[row.clone()]
            .iter_mut()
            .zip(&mut variance[row])
            .zip(sum.iter().zip(sum2))
            .zip(&ix)
        {
            let inv = cx * cy;
            let mu = s1 * inv;
            *m = mu;
            *var = (s2 * inv - mu * mu).max(0.0);
        }
    });
    Ok(BoxStats { mean, variance })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Naïve reference: visit every pixel of the clipped window.
    fn reference<T: Copy>(
        src: &[T],
        w: usize,
        h: usize,
        r: usize,
        mut fold: impl FnMut(&[T]) -> T,
    ) -> Vec<T> {
        let mut out = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let mut win = Vec::new();
                for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
                    for xx in x.saturating_sub(r)..=(x + r).min(w - 1) {
                        win.push(src[yy * w + xx]);
                    }
                }
                out.push(fold(&win));
            }
        }
        out
    }

    fn plane() -> impl Strategy<Value = (usize, usize, Vec<u8>, usize)> {
        (1usize..20, 1usize..20, 0usize..14).prop_flat_map(|(w, h, r)| {
            (
                Just(w),
                Just(h),
                prop::collection::vec(any::<u8>(), w * h),
                Just(r),
            )
        })
    }

    proptest! {
        #[test]
        fn min_max_match_brute_force((w, h, src, r) in plane()) {
            let mn = min_filter(&src, w, h, r).unwrap();
            let mx = max_filter(&src, w, h, r).unwrap();
            prop_assert_eq!(mn, reference(&src, w, h, r, |v| *v.iter().min().unwrap()));
            prop_assert_eq!(mx, reference(&src, w, h, r, |v| *v.iter().max().unwrap()));
        }

        #[test]
        fn row_ranges_equal_the_whole_filter(
            (w, h, src, r) in plane(),
            a in 0usize..20,
            b in 0usize..20,
        ) {
            // any band of rows, including empty ones and bands inside a van Herk block
            let (lo, hi) = (a.min(b).min(h), a.max(b).min(h));
            let whole_min = reference(&src, w, h, r, |v| *v.iter().min().unwrap());
            let whole_max = reference(&src, w, h, r, |v| *v.iter().max().unwrap());
            let mut out = vec![0u8; (hi - lo) * w];
            min_filter_rows(&src, w, h, r, lo, &mut out).unwrap();
            prop_assert_eq!(&out[..], &whole_min[lo * w..hi * w]);
            max_filter_rows(&src, w, h, r, lo, &mut out).unwrap();
            prop_assert_eq!(&out[..], &whole_max[lo * w..hi * w]);
        }

        #[test]
        fn min_u16_and_f32_match((w, h, src, r) in plane()) {
            let s16: Vec<u16> = src.iter().map(|&v| u16::from(v) * 257).collect();
            prop_assert_eq!(
                min_filter(&s16, w, h, r).unwrap(),
                reference(&s16, w, h, r, |v| *v.iter().min().unwrap())
            );
            let sf: Vec<f32> = src.iter().map(|&v| f32::from(v) / 3.0).collect();
            prop_assert_eq!(
                max_filter(&sf, w, h, r).unwrap(),
                reference(&sf, w, h, r, |v| v.iter().copied().fold(f32::MIN, f32::max))
            );
        }

        #[test]
        fn box_kernels_match_brute_force((w, h, src, r) in plane()) {
            let sf: Vec<f64> = src.iter().map(|&v| f64::from(v)).collect();
            let sum_ref = reference(&sf, w, h, r, |v| v.iter().sum());
            let mean_ref = reference(&sf, w, h, r, |v| v.iter().sum::<f64>() / v.len() as f64);
            let var_ref = reference(&sf, w, h, r, |v| {
                let m = v.iter().sum::<f64>() / v.len() as f64;
                v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64
            });
            let s = box_sum(&src, w, h, r).unwrap();
            let st = box_mean_var(&src, w, h, r).unwrap();
            let m = box_mean(&src, w, h, r).unwrap();
            for i in 0..w * h {
                prop_assert!((s[i] - sum_ref[i]).abs() < 1e-9);
                prop_assert!((m[i] - mean_ref[i]).abs() < 1e-9);
                prop_assert!((st.mean[i] - mean_ref[i]).abs() < 1e-9);
                prop_assert!((st.variance[i] - var_ref[i]).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn one_by_one_and_one_by_n() {
        assert_eq!(min_filter(&[7u8], 1, 1, 3).unwrap(), vec![7]);
        let row = [3u8, 1, 4, 1, 5, 9, 2, 6];
        assert_eq!(
            max_filter(&row, 8, 1, 1).unwrap(),
            vec![3, 4, 4, 5, 9, 9, 9, 6]
        );
        assert_eq!(
            min_filter(&row, 1, 8, 1).unwrap(),
            vec![1, 1, 1, 1, 1, 2, 2, 2]
        );
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(matches!(
            min_filter::<u8>(&[], 0, 0, 1),
            Err(Error::TooFew { .. })
        ));
        assert!(matches!(
            box_mean(&[1u8, 2, 3], 2, 2, 1),
            Err(Error::SizeMismatch {
                expected: 4,
                got: 3,
                ..
            })
        ));
        // rows past the image, or not a whole number of rows
        let src = [1u8; 12]; // 4 × 3
        assert!(min_filter_rows(&src, 4, 3, 1, 2, &mut [0u8; 8]).is_err());
        assert!(max_filter_rows(&src, 4, 3, 1, 0, &mut [0u8; 5]).is_err());
    }

    #[test]
    fn image_wrappers() {
        let img = image::GrayImage::from_raw(3, 1, vec![9, 0, 9]).unwrap();
        assert_eq!(min_filter_image(&img, 1).unwrap().into_raw(), vec![0, 0, 0]);
        assert_eq!(max_filter_image(&img, 1).unwrap().into_raw(), vec![9, 9, 9]);
    }
}
