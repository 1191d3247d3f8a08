//! Planar RGB images in `f32`, values in [0, 1] (the sRGB-encoded pixel values divided by 255,
//! as the dehazing literature works on them).
use image::RgbImage;
use rayon::prelude::*;

use crate::error::Error;

/// A planar RGB image (the default: empty, 0 × 0).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Rgb {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// R, G, B planes, row-major, values nominally in [0, 1].
    pub c: [Vec<f32>; 3],
}

impl Rgb {
    /// A constant image.
    pub fn filled(width: usize, height: usize, v: [f32; 3]) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            c: [vec![v[0]; n], vec![v[1]; n], vec![v[2]; n]],
        }
    }
    /// Sets the size to `width × height`, keeping the planes' allocations (their values are
    /// left unspecified for the caller to overwrite).
    pub fn reshape(&mut self, width: usize, height: usize) {
        self.width = width;
        self.height = height;
        for p in &mut self.c {
            p.resize(width * height, 0.0);
        }
    }
    /// Pixels.
    pub fn len(&self) -> usize {
        self.width * self.height
    }
    /// No pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// From an 8-bit image.
    pub fn from_image(img: &RgbImage) -> Self {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let mut c = [vec![0.0; w * h], vec![0.0; w * h], vec![0.0; w * h]];
        for (i, p) in img.pixels().enumerate() {
            for k in 0..3 {
                c[k][i] = f32::from(p[k]) / 255.0;
            }
        }
        Self {
            width: w,
            height: h,
            c,
        }
    }
    /// From any decoded image that has colour (8- or 16-bit, with or without alpha; converted
    /// to 8-bit RGB). `name` labels the error for a grayscale image.
    pub fn from_dynamic(img: &image::DynamicImage, name: &str) -> Result<Self, Error> {
        if !img.color().has_color() {
            return Err(Error::NotColour {
                image: name.to_string(),
                color: format!("{:?}", img.color()),
            });
        }
        Ok(Self::from_image(&img.to_rgb8()))
    }
    /// To an 8-bit image (clamped to [0, 1], rounded).
    pub fn to_image(&self) -> RgbImage {
        let mut out = RgbImage::new(self.width as u32, self.height as u32);
        for (i, p) in out.pixels_mut().enumerate() {
            for k in 0..3 {
                p[k] = (self.c[k][i].clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
        out
    }
    /// Box-averaged by `s` in both directions (edge boxes average what they cover); `s = 1`
    /// copies.
    pub fn downsample(&self, s: usize) -> Rgb {
        let s = s.max(1);
        let (w, h) = (self.width.div_ceil(s), self.height.div_ceil(s));
        let mut out = Rgb::filled(w, h, [0.0; 3]);
        for (dst, src) in out.c.iter_mut().zip(&self.c) {
            *dst = box_downsample(src, self.width, self.height, s).0;
        }
        out
    }

    /// The mean of the three channels, per pixel (the guide image of the filters).
    pub fn gray(&self) -> Vec<f32> {
        let mut out = Vec::new();
        self.gray_into(&mut out);
        out
    }

    /// [`Rgb::gray`] into `out` (resized, its allocation reused).
    pub fn gray_into(&self, out: &mut Vec<f32>) {
        let [r, g, b] = &self.c;
        out.resize(self.len(), 0.0);
        out.par_iter_mut()
            .zip(r.par_iter().zip(g.par_iter()).zip(b.par_iter()))
            .for_each(|(o, ((r, g), b))| *o = (r + g + b) / 3.0);
    }
}

/// Counts per bin over the indices `0..n`, in a few large parallel parts: `count(range,
/// counters)` adds the part's indices to its own `bins` counters (a tight loop of the
/// caller's), and the parts' counters are added at the end. Counters are `u32` per part (a
/// part is far below 2³² indices).
pub(crate) fn par_counts(
    n: usize,
    bins: usize,
    count: impl Fn(std::ops::Range<usize>, &mut [u32]) + Sync,
) -> Vec<usize> {
    let part = n / (2 * rayon::current_num_threads()) + 1;
    (0..n.div_ceil(part))
        .into_par_iter()
        .map(|k| {
            let mut c = vec![0u32; bins];
            count(k * part..((k + 1) * part).min(n), &mut c);
            c
        })
        .reduce(
            || vec![0; bins],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        )
        .into_iter()
        .map(|v| v as usize)
        .collect()
}

/// An order-preserving `u32` of an `f32` (the order of [`f32::total_cmp`]).
fn order_key(v: f32) -> u32 {
    let b = v.to_bits();
    if b >> 31 == 1 { !b } else { b | 0x8000_0000 }
}

/// Exact order statistics of a plane's values, optionally of those where `skip` is false,
/// without sorting or copying the plane: a parallel 65,536-bin histogram of the values' order
/// keys (the top 16 bits) finds the bin of a rank, then only that bin's values are selected.
pub(crate) struct Ranks<'a> {
    values: &'a [f32],
    skip: Option<&'a [bool]>,
    hist: Vec<usize>,
    len: usize,
}

impl<'a> Ranks<'a> {
    /// The histogram of `values` (those where `skip` is false, if given; same length).
    pub(crate) fn new(values: &'a [f32], skip: Option<&'a [bool]>) -> Self {
        let hist = par_counts(values.len(), 1 << 16, |part, c| match skip {
            Some(s) => {
                for (&v, &b) in values[part.clone()].iter().zip(&s[part]) {
                    if !b {
                        c[(order_key(v) >> 16) as usize] += 1;
                    }
                }
            }
            None => {
                for &v in &values[part] {
                    c[(order_key(v) >> 16) as usize] += 1;
                }
            }
        });
        let len = hist.iter().sum();
        Self {
            values,
            skip,
            hist,
            len,
        }
    }

    /// How many values are ranked.
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// The `k`-th smallest (0-based, in [`f32::total_cmp`] order); `None` if `k ≥ len`.
    pub(crate) fn nth(&self, k: usize) -> Option<f32> {
        if k >= self.len {
            return None;
        }
        let (mut below, mut bin) = (0usize, 0usize);
        for (i, &c) in self.hist.iter().enumerate() {
            if below + c > k {
                bin = i;
                break;
            }
            below += c;
        }
        let in_bin = |v: f32| (order_key(v) >> 16) as usize == bin;
        let mut inside: Vec<f32> = match self.skip {
            Some(s) => self
                .values
                .par_iter()
                .zip(s.par_iter())
                .filter(|&(&v, &b)| !b && in_bin(v))
                .map(|(&v, _)| v)
                .collect(),
            None => self
                .values
                .par_iter()
                .copied()
                .filter(|&v| in_bin(v))
                .collect(),
        };
        Some(*inside.select_nth_unstable_by(k - below, f32::total_cmp).1)
    }
}

/// Box-averages the `w × h` plane `x` by `s` (the last boxes may be partial); the result and
/// its size.
pub fn box_downsample(x: &[f32], w: usize, h: usize, s: usize) -> (Vec<f32>, usize, usize) {
    let s = s.max(1);
    let (ws, hs) = (w.div_ceil(s), h.div_ceil(s));
    let mut out = vec![0.0f32; ws * hs];
    // one output row per task: the block's rows summed by column, then each box's columns
    out.par_chunks_mut(ws.max(1))
        .enumerate()
        .for_each(|(ys, orow)| {
            let (y0, y1) = (ys * s, ((ys + 1) * s).min(h));
            let mut col = vec![0.0f32; w];
            for row in x[y0 * w..y1 * w].chunks_exact(w) {
                col.iter_mut().zip(row).for_each(|(a, v)| *a += v);
            }
            for (xs, o) in orow.iter_mut().enumerate() {
                let (x0, x1) = (xs * s, ((xs + 1) * s).min(w));
                *o = col[x0..x1].iter().sum::<f32>() / ((x1 - x0) * (y1 - y0)) as f32;
            }
        });
    (out, ws, hs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_are_the_sorted_values() {
        let mut u = core_math::rng::SplitMix64::new(9);
        for n in [0usize, 1, 2, 33, 5000] {
            // ties, negatives and both zeros
            let v: Vec<f32> = (0..n)
                .map(|i| match i % 7 {
                    0 => -0.0,
                    1 => 0.0,
                    _ => ((u.uniform() * 3.0 - 1.0) as f32 * 32.0).round() / 32.0,
                })
                .collect();
            let mut sorted = v.clone();
            sorted.sort_by(f32::total_cmp);
            let r = Ranks::new(&v, None);
            assert_eq!(r.len(), n);
            for k in (0..n).step_by(n / 50 + 1).chain(n.checked_sub(1)) {
                assert_eq!(
                    r.nth(k).map(f32::to_bits),
                    Some(sorted[k].to_bits()),
                    "n {n} k {k}"
                );
            }
            assert_eq!(r.nth(n), None);
        }
    }

    #[test]
    fn box_downsampling_is_the_mean_of_each_clipped_box() {
        let mut u = core_math::rng::SplitMix64::new(5);
        for (w, h, s) in [(1, 1, 1), (7, 5, 2), (10, 3, 3), (4, 9, 4), (5, 5, 8)] {
            let x: Vec<f32> = (0..w * h).map(|_| u.uniform() as f32).collect();
            let (got, ws, hs) = box_downsample(&x, w, h, s);
            assert_eq!((ws, hs), (w.div_ceil(s), h.div_ceil(s)));
            for ys in 0..hs {
                for xs in 0..ws {
                    let vals: Vec<f64> = (ys * s..((ys + 1) * s).min(h))
                        .flat_map(|y| (xs * s..((xs + 1) * s).min(w)).map(move |i| (i, y)))
                        .map(|(i, j)| f64::from(x[j * w + i]))
                        .collect();
                    let want = vals.iter().sum::<f64>() / vals.len() as f64;
                    assert!((f64::from(got[ys * ws + xs]) - want).abs() < 1e-6);
                }
            }
        }
    }
}
