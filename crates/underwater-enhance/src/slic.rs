//! SLIC superpixels (Achanta et al. 2012, TPAMI 34(11)) on CIELAB.
//!
//! `K` seeds on a regular grid of step `S = √(N/K)`, each moved to the lowest gradient of its
//! 3 × 3 neighbourhood; then `iterations` rounds of: every pixel takes the label of the seed,
//! among those whose `2S × 2S` window holds it, that minimises
//! `D = √(d_lab² + (d_xy/S)² m²)` (`m` the compactness), and every seed moves to the mean of
//! its pixels. Finally connectivity is enforced: each label's connected components are split,
//! and components smaller than `S²/4` pixels join an adjacent segment (Achanta's
//! post-processing), so every returned segment is 4-connected.
use rayon::prelude::*;

use crate::color::srgb_to_lab;
use crate::error::{Error, positive};
use crate::planes::Rgb;

/// SLIC parameters (defaults in [`SlicParams::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct SlicParams {
    /// Desired number of segments `K` (default 200).
    pub segments: usize,
    /// Compactness `m` (default 10, Achanta's value for CIELAB).
    pub compactness: f32,
    /// Assignment/update rounds (default 10).
    pub iterations: usize,
}

impl Default for SlicParams {
    fn default() -> Self {
        Self {
            segments: 200,
            compactness: 10.0,
            iterations: 10,
        }
    }
}

/// A segmentation: a label per pixel (0..count) and the number of segments. The default
/// is the empty segmentation of an empty image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Segments {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Label per pixel.
    pub labels: Vec<u32>,
    /// Number of segments.
    pub count: usize,
}

impl Segments {
    /// Pixels per segment.
    pub fn sizes(&self) -> Vec<usize> {
        let l = &self.labels;
        crate::planes::par_counts(l.len(), self.count, |part, n| {
            for &v in &l[part] {
                if let Some(c) = n.get_mut(v as usize) {
                    *c += 1;
                }
            }
        })
    }

    /// The labels of an image `f` times larger (`width × height`), each pixel taking the label
    /// of the pixel it was averaged into by [`Rgb::downsample`](crate::planes::Rgb::downsample).
    pub fn upsample(&self, f: usize, width: usize, height: usize) -> Segments {
        let mut out = Segments::default();
        self.upsample_into(f, width, height, &mut out);
        out
    }

    /// [`Segments::upsample`] into `out` (its label plane reused).
    pub fn upsample_into(&self, f: usize, width: usize, height: usize, out: &mut Segments) {
        let f = f.max(1);
        let cols: Vec<usize> = (0..width).map(|x| (x / f).min(self.width - 1)).collect();
        let labels = &mut out.labels;
        labels.resize(width * height, 0);
        labels
            .par_chunks_mut(width.max(1))
            .enumerate()
            .for_each(|(y, out)| {
                let row = &self.labels[(y / f).min(self.height - 1) * self.width..];
                for (o, &c) in out.iter_mut().zip(&cols) {
                    *o = row[c];
                }
            });
        (out.width, out.height, out.count) = (width, height, self.count);
    }
}

/// A seed: `[L, a, b, x, y]`.
pub type Seed = [f32; 5];

/// The image in CIELAB, planar.
pub fn lab_planes(img: &Rgb) -> [Vec<f32>; 3] {
    let lab: Vec<[f32; 3]> = (0..img.len())
        .into_par_iter()
        .map(|i| {
            srgb_to_lab([0, 1, 2].map(|k| f64::from(img.c[k][i].clamp(0.0, 1.0)))).map(|v| v as f32)
        })
        .collect();
    std::array::from_fn(|k| lab.iter().map(|p| p[k]).collect())
}

/// Grid seeds of step `s`, moved to the lowest gradient in their 3 × 3 neighbourhood.
pub fn initial_seeds(lab: &[Vec<f32>; 3], w: usize, h: usize, s: f32) -> Vec<Seed> {
    let at = |x: usize, y: usize| [lab[0][y * w + x], lab[1][y * w + x], lab[2][y * w + x]];
    let grad = |x: usize, y: usize| {
        let d = |p: [f32; 3], q: [f32; 3]| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f32>();
        let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
        let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
        d(at(xr, y), at(xl, y)) + d(at(x, yd), at(x, yu))
    };
    let mut seeds = Vec::new();
    let mut y = s / 2.0;
    while y < h as f32 {
        let mut x = s / 2.0;
        while x < w as f32 {
            let (cx, cy) = (x as usize, y as usize);
            let mut best = (grad(cx, cy), cx, cy);
            for yy in cy.saturating_sub(1)..=(cy + 1).min(h - 1) {
                for xx in cx.saturating_sub(1)..=(cx + 1).min(w - 1) {
                    let g = grad(xx, yy);
                    if g < best.0 {
                        best = (g, xx, yy);
                    }
                }
            }
            let l = at(best.1, best.2);
            seeds.push([l[0], l[1], l[2], best.1 as f32, best.2 as f32]);
            x += s;
        }
        y += s;
    }
    seeds
}

/// One assignment round: for each pixel, the seed minimising `D` among the seeds whose
/// `2S × 2S` window (`|x − x_k| ≤ S`, `|y − y_k| ≤ S`) holds it; `u32::MAX` if none does.
pub fn assign(lab: &[Vec<f32>; 3], w: usize, h: usize, seeds: &[Seed], s: f32, m: f32) -> Vec<u32> {
    let mut label = vec![u32::MAX; w * h];
    let mut dist = vec![f32::INFINITY; w * h];
    let wxy = (m / s).powi(2);
    for (k, c) in seeds.iter().enumerate() {
        let x0 = (c[3] - s).ceil().max(0.0) as usize;
        let x1 = ((c[3] + s).floor() as usize).min(w - 1);
        let y0 = (c[4] - s).ceil().max(0.0) as usize;
        let y1 = ((c[4] + s).floor() as usize).min(h - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let i = y * w + x;
                let dl = lab[0][i] - c[0];
                let da = lab[1][i] - c[1];
                let db = lab[2][i] - c[2];
                let dx = x as f32 - c[3];
                let dy = y as f32 - c[4];
                let d = dl * dl + da * da + db * db + wxy * (dx * dx + dy * dy);
                if d < dist[i] {
                    dist[i] = d;
                    label[i] = k as u32;
                }
            }
        }
    }
    label
}

/// Segments `img` (errors: `segments` 0 or more than the pixels, compactness ≤ 0).
pub fn slic(img: &Rgb, p: &SlicParams) -> Result<Segments, Error> {
    slic_lab(&lab_planes(img), img.width, img.height, p)
}

/// [`slic`] on an image already in CIELAB ([`lab_planes`]), `w × h`.
pub fn slic_lab(
    lab: &[Vec<f32>; 3],
    w: usize,
    h: usize,
    p: &SlicParams,
) -> Result<Segments, Error> {
    if p.segments == 0 || p.segments > w * h {
        return Err(Error::InvalidParameter {
            name: "segments",
            value: p.segments as f64,
            reason: "must be in 1..=pixels",
        });
    }
    positive("compactness", f64::from(p.compactness))?;
    let s = ((w * h) as f32 / p.segments as f32).sqrt().max(1.0);
    let mut seeds = initial_seeds(lab, w, h, s);
    let mut label = assign(lab, w, h, &seeds, s, p.compactness);
    for _ in 1..p.iterations.max(1) {
        let mut acc = vec![[0.0f64; 6]; seeds.len()];
        for (i, &l) in label.iter().enumerate() {
            if l != u32::MAX {
                let a = &mut acc[l as usize];
                a[0] += f64::from(lab[0][i]);
                a[1] += f64::from(lab[1][i]);
                a[2] += f64::from(lab[2][i]);
                a[3] += (i % w) as f64;
                a[4] += (i / w) as f64;
                a[5] += 1.0;
            }
        }
        for (c, a) in seeds.iter_mut().zip(&acc) {
            if a[5] > 0.0 {
                *c = std::array::from_fn(|k| (a[k] / a[5]) as f32);
            }
        }
        label = assign(lab, w, h, &seeds, s, p.compactness);
    }
    Ok(connect(&label, w, h, ((s * s) / 4.0) as usize))
}

/// Splits labels into 4-connected components and merges those smaller than `min_size` into
/// the previously visited adjacent segment (pixels no seed reached count as their own label).
pub fn connect(label: &[u32], w: usize, h: usize, min_size: usize) -> Segments {
    let mut out = vec![u32::MAX; w * h];
    let mut count = 0u32;
    let mut stack = Vec::new();
    let mut comp = Vec::new();
    for start in 0..w * h {
        if out[start] != u32::MAX {
            continue;
        }
        // an adjacent, already labelled segment to merge a small component into
        let (sx, sy) = (start % w, start / w);
        let adjacent = [(sx > 0).then(|| start - 1), (sy > 0).then(|| start - w)]
            .into_iter()
            .flatten()
            .map(|j| out[j])
            .find(|&l| l != u32::MAX);
        comp.clear();
        stack.push(start);
        out[start] = count;
        while let Some(i) = stack.pop() {
            comp.push(i);
            let (x, y) = (i % w, i / w);
            let nb = [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (y + 1 < h).then(|| i + w),
            ];
            for j in nb.into_iter().flatten() {
                if out[j] == u32::MAX && label[j] == label[start] {
                    out[j] = count;
                    stack.push(j);
                }
            }
        }
        match adjacent {
            Some(a) if comp.len() < min_size => comp.iter().for_each(|&i| out[i] = a),
            _ => count += 1,
        }
    }
    Segments {
        width: w,
        height: h,
        labels: out,
        count: count as usize,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noisy_blocks(w: usize, h: usize) -> Rgb {
        let mut u = core_math::rng::SplitMix64::new(4);
        let mut img = Rgb::filled(w, h, [0.0; 3]);
        for y in 0..h {
            for x in 0..w {
                let base = match (x * 3 / w, y * 2 / h) {
                    (0, 0) => [0.9, 0.2, 0.2],
                    (1, 0) => [0.2, 0.8, 0.3],
                    (2, 0) => [0.1, 0.2, 0.9],
                    (0, _) => [0.8, 0.8, 0.2],
                    (1, _) => [0.3, 0.3, 0.3],
                    _ => [0.9, 0.9, 0.9],
                };
                for (plane, b) in img.c.iter_mut().zip(base) {
                    plane[y * w + x] = (b + 0.03 * (u.uniform() as f32 - 0.5)).clamp(0.0, 1.0);
                }
            }
        }
        img
    }

    #[test]
    fn assignment_equals_brute_force_over_windows() {
        let img = noisy_blocks(30, 20);
        let lab = lab_planes(&img);
        let s = 6.0;
        let seeds = initial_seeds(&lab, 30, 20, s);
        let got = assign(&lab, 30, 20, &seeds, s, 10.0);
        for i in 0..600 {
            let (x, y) = ((i % 30) as f32, (i / 30) as f32);
            let mut best = (f32::INFINITY, u32::MAX);
            for (k, c) in seeds.iter().enumerate() {
                if (x - c[3]).abs() <= s && (y - c[4]).abs() <= s {
                    let d = (lab[0][i] - c[0]).powi(2)
                        + (lab[1][i] - c[1]).powi(2)
                        + (lab[2][i] - c[2]).powi(2)
                        + (10.0 / s).powi(2) * ((x - c[3]).powi(2) + (y - c[4]).powi(2));
                    if d < best.0 {
                        best = (d, k as u32);
                    }
                }
            }
            assert_eq!(got[i], best.1, "pixel {i}");
        }
    }

    #[test]
    fn segments_are_connected_cover_the_image_and_follow_edges() {
        let img = noisy_blocks(90, 60);
        let seg = slic(
            &img,
            &SlicParams {
                segments: 24,
                ..SlicParams::default()
            },
        )
        .unwrap();
        assert!(seg.labels.iter().all(|&l| (l as usize) < seg.count));
        assert!((12..=48).contains(&seg.count), "{}", seg.count);
        // every segment is one 4-connected component
        let again = connect(&seg.labels, 90, 60, 0);
        assert_eq!(again.count, seg.count);
        // sizes: a direct count, whatever the number of threads
        let mut want = vec![0usize; seg.count];
        seg.labels.iter().for_each(|&l| want[l as usize] += 1);
        for threads in [1, 2, 5] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            assert_eq!(pool.install(|| seg.sizes()), want);
        }
        // no segment straddles the colour blocks much: ≥ 95 % of each segment's pixels in one block
        let block = |i: usize| ((i % 90) * 3 / 90, (i / 90) * 2 / 60);
        for l in 0..seg.count as u32 {
            let px: Vec<usize> = (0..5400).filter(|&i| seg.labels[i] == l).collect();
            let mut counts = std::collections::HashMap::new();
            for &i in &px {
                *counts.entry(block(i)).or_insert(0usize) += 1;
            }
            let top = counts.values().copied().max().unwrap_or(0);
            assert!(
                top as f64 >= 0.95 * px.len() as f64,
                "segment {l}: {counts:?}"
            );
        }
        assert!(
            slic(
                &img,
                &SlicParams {
                    segments: 0,
                    ..SlicParams::default()
                }
            )
            .is_err()
        );
    }
}
