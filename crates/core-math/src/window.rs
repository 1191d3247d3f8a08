//! Window kernels over square `(2r+1)²` neighbourhoods in O(1) per pixel, on row-major planes
//! (`&[T]`, `width × height`, no padding between rows) or `image` gray buffers.
//!
//! - [`min_filter`] / [`max_filter`]: sliding min/max by van Herk / Gil-Werman, separable: a
//!   horizontal pass on each row, then a vertical pass that combines whole rows (so it
//!   vectorises). About three comparisons per pixel and pass, whatever `r`.
//! - [`box_sum`], [`box_mean`], [`box_mean_var`]: running sums, separable, O(1) per pixel,
//!   accumulated in `f64` (exact for 8- and 16-bit data at any image size used in practice).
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

/// Sliding `op` over a line: `out[x] = op(line[x−r ..= x+r])` with the window clipped to the
/// line. `g`, `h` are scratch of at least `n + 2r` elements.
#[inline]
fn van_herk_line<T: MinMax>(
    line: &[T],
    out: &mut [T],
    r: usize,
    g: &mut Vec<T>,
    h: &mut Vec<T>,
    op: fn(T, T) -> T,
) {
    let n = line.len();
    let k = 2 * r + 1;
    let len = n + 2 * r;
    g.clear();
    h.clear();
    let at = |p: usize| line[p.saturating_sub(r).min(n - 1)];
    // forward (prefix within blocks of k)
    for p in 0..len {
        let v = at(p);
        g.push(if p % k == 0 { v } else { op(g[p - 1], v) });
    }
    // backward (suffix within blocks of k)
    h.resize(len, at(0));
    for p in (0..len).rev() {
        let v = at(p);
        h[p] = if p == len - 1 || (p + 1) % k == 0 {
            v
        } else {
            op(h[p + 1], v)
        };
    }
    for (x, o) in out.iter_mut().enumerate() {
        *o = op(h[x], g[x + k - 1]);
    }
}

fn sliding<T: MinMax>(
    src: &[T],
    width: usize,
    height: usize,
    r: usize,
    op: fn(T, T) -> T,
) -> Result<Vec<T>> {
    check_plane(src, width, height)?;
    if r == 0 {
        return Ok(src.to_vec());
    }
    // Horizontal pass.
    let mut tmp = src.to_vec();
    let (mut g, mut h) = (Vec::new(), Vec::new());
    for (row_in, row_out) in src.chunks_exact(width).zip(tmp.chunks_exact_mut(width)) {
        van_herk_line(row_in, row_out, r, &mut g, &mut h, op);
    }
    // Vertical pass on whole rows: padded row p is source row clamp(p − r).
    let k = 2 * r + 1;
    let len = height + 2 * r;
    let row = |p: usize| {
        let y = p.saturating_sub(r).min(height - 1);
        &tmp[y * width..(y + 1) * width]
    };
    let mut gr = vec![src[0]; len * width];
    let mut hr = vec![src[0]; len * width];
    for p in 0..len {
        let (done, cur) = gr.split_at_mut(p * width);
        let cur = &mut cur[..width];
        cur.copy_from_slice(row(p));
        if p % k != 0 {
            let prev = &done[(p - 1) * width..];
            for (c, &q) in cur.iter_mut().zip(prev) {
                *c = op(q, *c);
            }
        }
    }
    for p in (0..len).rev() {
        let (cur, after) = hr.split_at_mut((p + 1) * width);
        let cur = &mut cur[p * width..];
        cur.copy_from_slice(row(p));
        if !(p == len - 1 || (p + 1) % k == 0) {
            for (c, &q) in cur.iter_mut().zip(&after[..width]) {
                *c = op(q, *c);
            }
        }
    }
    let mut out = tmp;
    for (y, o) in out.chunks_exact_mut(width).enumerate() {
        let a = &hr[y * width..(y + 1) * width];
        let b = &gr[(y + k - 1) * width..(y + k) * width];
        for ((o, &a), &b) in o.iter_mut().zip(a).zip(b) {
            *o = op(a, b);
        }
    }
    Ok(out)
}

/// Minimum over the `(2r+1)²` window around each pixel (window clipped to the image).
///
/// Errors: empty image, `src.len() != width·height`.
pub fn min_filter<T: MinMax>(src: &[T], width: usize, height: usize, r: usize) -> Result<Vec<T>> {
    sliding(src, width, height, r, T::min2)
}

/// Maximum over the `(2r+1)²` window around each pixel (window clipped to the image).
///
/// Errors: empty image, `src.len() != width·height`.
pub fn max_filter<T: MinMax>(src: &[T], width: usize, height: usize, r: usize) -> Result<Vec<T>> {
    sliding(src, width, height, r, T::max2)
}

/// [`min_filter`] on an `image` gray buffer.
pub fn min_filter_image<T: Primitive + MinMax>(
    img: &ImageBuffer<Luma<T>, Vec<T>>,
    r: usize,
) -> Result<ImageBuffer<Luma<T>, Vec<T>>> {
    let (w, h) = img.dimensions();
    let v = min_filter(img.as_raw(), w as usize, h as usize, r)?;
    ImageBuffer::from_raw(w, h, v).ok_or(Error::SizeMismatch {
        what: "image buffer",
        expected: (w * h) as usize,
        got: 0,
    })
}

/// [`max_filter`] on an `image` gray buffer.
pub fn max_filter_image<T: Primitive + MinMax>(
    img: &ImageBuffer<Luma<T>, Vec<T>>,
    r: usize,
) -> Result<ImageBuffer<Luma<T>, Vec<T>>> {
    let (w, h) = img.dimensions();
    let v = max_filter(img.as_raw(), w as usize, h as usize, r)?;
    ImageBuffer::from_raw(w, h, v).ok_or(Error::SizeMismatch {
        what: "image buffer",
        expected: (w * h) as usize,
        got: 0,
    })
}

/// Separable running sums over the clipped window, with a per-pixel map applied first.
fn box_sums_mapped<T: Sample>(
    src: &[T],
    width: usize,
    height: usize,
    r: usize,
    f: impl Fn(f64) -> f64,
) -> Vec<f64> {
    // Horizontal: prefix sums per row.
    let mut hsum = vec![0.0f64; width * height];
    let mut prefix = vec![0.0f64; width + 1];
    for (row_in, row_out) in src.chunks_exact(width).zip(hsum.chunks_exact_mut(width)) {
        for (i, v) in row_in.iter().enumerate() {
            prefix[i + 1] = prefix[i] + f(v.to_f64());
        }
        for (x, o) in row_out.iter_mut().enumerate() {
            let lo = x.saturating_sub(r);
            let hi = (x + r).min(width - 1);
            *o = prefix[hi + 1] - prefix[lo];
        }
    }
    // Vertical: a running column sum, rows added and removed as the window slides.
    let mut out = vec![0.0f64; width * height];
    let mut acc = vec![0.0f64; width];
    for y in 0..=r.min(height - 1) {
        for (a, v) in acc.iter_mut().zip(&hsum[y * width..(y + 1) * width]) {
            *a += v;
        }
    }
    for y in 0..height {
        out[y * width..(y + 1) * width].copy_from_slice(&acc);
        let add = y + r + 1;
        if add < height {
            for (a, v) in acc.iter_mut().zip(&hsum[add * width..(add + 1) * width]) {
                *a += v;
            }
        }
        if y >= r {
            let sub = y - r;
            for (a, v) in acc.iter_mut().zip(&hsum[sub * width..(sub + 1) * width]) {
                *a -= v;
            }
        }
    }
    out
}

fn counts(width: usize, height: usize, r: usize) -> (Vec<f64>, Vec<f64>) {
    let c = |n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| ((i + r).min(n - 1) - i.saturating_sub(r) + 1) as f64)
            .collect()
    };
    (c(width), c(height))
}

/// Sum over the clipped `(2r+1)²` window.
///
/// Errors: empty image, `src.len() != width·height`.
pub fn box_sum<T: Sample>(src: &[T], width: usize, height: usize, r: usize) -> Result<Vec<f64>> {
    check_plane(src, width, height)?;
    Ok(box_sums_mapped(src, width, height, r, |v| v))
}

/// Mean over the pixels of the `(2r+1)²` window that lie inside the image.
///
/// Errors: empty image, `src.len() != width·height`.
pub fn box_mean<T: Sample>(src: &[T], width: usize, height: usize, r: usize) -> Result<Vec<f64>> {
    let mut s = box_sum(src, width, height, r)?;
    let (cx, cy) = counts(width, height, r);
    for (y, row) in s.chunks_exact_mut(width).enumerate() {
        for (v, c) in row.iter_mut().zip(&cx) {
            *v /= c * cy[y];
        }
    }
    Ok(s)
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
    let mut mean = box_sums_mapped(src, width, height, r, |v| v);
    let mut variance = box_sums_mapped(src, width, height, r, |v| v * v);
    let (cx, cy) = counts(width, height, r);
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let n = cx[x] * cy[y];
            let m = mean[i] / n;
            mean[i] = m;
            variance[i] = (variance[i] / n - m * m).max(0.0);
        }
    }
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
        (1usize..20, 1usize..20, 0usize..6).prop_flat_map(|(w, h, r)| {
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
    }

    #[test]
    fn image_wrappers() {
        let img = image::GrayImage::from_raw(3, 1, vec![9, 0, 9]).unwrap();
        assert_eq!(min_filter_image(&img, 1).unwrap().into_raw(), vec![0, 0, 0]);
        assert_eq!(max_filter_image(&img, 1).unwrap().into_raw(), vec![9, 9, 9]);
    }
}
