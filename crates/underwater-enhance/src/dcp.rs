//! Dark-channel stages and the two dark-channel baselines.
//!
//! - [`dark_channel`]: `min_{y∈Ω(x)} min_{c∈C} I_c(y)` over a `(2r+1)²` patch (the O(1)-per-pixel
//!   min filter of `core_math::window`), `C` all channels (DCP, He et al. 2009) or green and
//!   blue (UDCP, Drews et al. 2013: red is absorbed within metres, so its dark channel says
//!   little about haze).
//! - [`estimate_background`]: He's rule: among the brightest 0.1 % of the dark channel, the
//!   pixel of the largest `R + G + B`; its colour is `B`.
//! - [`transmission`]: `t = 1 − ω·dark(I_c / B_c)`.
//! - [`recover`]: `J_c = (I_c − B_c)/max(t_c, t0) + B_c`, per channel (one map or three).
//!
//! [`dcp`] and [`udcp`] chain them with guided-filter refinement; [`DcpParams`] holds the
//! defaults (He et al. 2013's guided-filter dehazing: 15 × 15 patch, ω = 0.95, t0 = 0.1,
//! r = 60, ε = 1e-4, here with the fast filter at s = 4).
use core_math::window::min_filter_rows;
use rayon::prelude::*;

use core_math::validate::ParamGuard;

use crate::error::{Error, in_range, positive};
use crate::guided::fast_guided_filter_into;
use crate::planes::Rgb;

/// Parameters of the dark-channel methods (defaults in [`DcpParams::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct DcpParams {
    /// Patch radius (7: a 15 × 15 patch).
    pub patch_radius: usize,
    /// ω, the haze kept for depth perception (0.95).
    pub omega: f32,
    /// Lower bound of the transmission in the recovery (0.1).
    pub t0: f32,
    /// Guided-filter radius (60).
    pub guided_radius: usize,
    /// Guided-filter ε (1e-4).
    pub guided_eps: f32,
    /// Fast guided filter subsampling (4; 1 = exact).
    pub guided_scale: usize,
}

impl Default for DcpParams {
    fn default() -> Self {
        Self {
            patch_radius: 7,
            omega: 0.95,
            t0: 0.1,
            guided_radius: 60,
            guided_eps: 1e-4,
            guided_scale: 4,
        }
    }
}

impl DcpParams {
    /// Checks every parameter, then the image against the patch.
    pub fn validate(&self, img: &Rgb) -> Result<(), Error> {
        self.check_values()?;
        self.fits(img)
    }

    /// The parameters' own ranges: ω in [0, 1], `t0` in [0.001, 1], ε > 0.
    fn check_values(&self) -> Result<(), Error> {
        in_range("omega", f64::from(self.omega), 0.0, 1.0)?;
        in_range("t0", f64::from(self.t0), 1e-3, 1.0)?;
        positive("guided_eps", f64::from(self.guided_eps))
    }

    /// Whether `img` is at least one patch wide and high.
    pub(crate) fn fits(&self, img: &Rgb) -> Result<(), Error> {
        let patch = 2 * self.patch_radius + 1;
        if img.width < patch || img.height < patch {
            return Err(Error::TooSmall {
                width: img.width as u32,
                height: img.height as u32,
                patch,
            });
        }
        Ok(())
    }
}

impl ParamGuard for DcpParams {
    type Checked = Dcp;
    type Error = Error;
    /// The parameters' ranges (the image's size is checked against the patch per image).
    fn check(self) -> Result<Dcp, Error> {
        self.check_values()?;
        Ok(Dcp(self))
    }
}

/// Validated [`DcpParams`]: only [`ParamGuard::check`] makes one; [`dcp`] and [`udcp`] run
/// through it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dcp(DcpParams);

impl Dcp {
    /// The parameters.
    pub fn params(&self) -> &DcpParams {
        &self.0
    }
}

/// The dark channel over `channels` with patch radius `r`.
pub fn dark_channel(img: &Rgb, channels: &[usize], r: usize) -> Vec<f32> {
    let (mut per_pixel, mut out) = (Vec::new(), Vec::new());
    dark_channel_into(img, channels, r, &mut per_pixel, &mut out);
    out
}

/// The dark channel of `I_c · scale_c` without forming the scaled image: the per-pixel
/// minimum runs over the planes in slices (it vectorises), in parallel chunks, into
/// `per_pixel`; the patch minimum then goes into `out` (both reused: resized to the image),
/// and `then` runs on each band of `out` while it is in cache.
fn scaled_dark_channel_into(
    img: &Rgb,
    channels: &[usize],
    scale: [f32; 3],
    r: usize,
    per_pixel: &mut Vec<f32>,
    out: &mut Vec<f32>,
    then: impl Fn(&mut [f32]) + Sync,
) {
    const CHUNK: usize = 1 << 14;
    per_pixel.resize(img.len(), 0.0);
    per_pixel
        .par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(k, dst)| {
            let at = k * CHUNK;
            dst.fill(f32::INFINITY);
            for &c in channels {
                let src = &img.c[c][at..at + dst.len()];
                let sc = scale[c];
                for (d, &v) in dst.iter_mut().zip(src) {
                    *d = d.min(v * sc);
                }
            }
        });
    banded_min_filter_into(per_pixel, img.width, img.height, r, out, then);
}

/// [`dark_channel`] into `out`, with `per_pixel` as scratch (both resized and reused).
pub(crate) fn dark_channel_into(
    img: &Rgb,
    channels: &[usize],
    r: usize,
    per_pixel: &mut Vec<f32>,
    out: &mut Vec<f32>,
) {
    scaled_dark_channel_into(img, channels, [1.0; 3], r, per_pixel, out, |_| {});
}

/// core-math's min filter on horizontal bands of output rows in parallel (one per rayon
/// thread) into `out` (resized to the image), then `then` on each band while it is in cache:
/// the same result as one call.
fn banded_min_filter_into(
    src: &[f32],
    w: usize,
    h: usize,
    r: usize,
    out: &mut Vec<f32>,
    then: impl Fn(&mut [f32]) + Sync,
) {
    let bands = rayon::current_num_threads().clamp(1, h.max(1));
    let rows = h.div_ceil(bands).max(1);
    out.resize(w * h, 0.0);
    out.par_chunks_mut(rows * w.max(1))
        .enumerate()
        .for_each(|(k, dst)| {
            // sizes come from a valid image: the kernel cannot fail
            if min_filter_rows(src, w, h, r, k * rows, dst).is_err() {
                dst.fill(0.0);
            }
            then(dst);
        });
}

/// He's background light: the brightest `R+G+B` among the top 0.1 % of `dark` (every pixel
/// whose value ties the threshold, the `⌈n/1000⌉`-th largest, competes; among equal sums the
/// first pixel in row-major order wins). The threshold by exact order statistics in parallel
/// (a 65,536-bin histogram of the values, then a selection in one bin): no index vector, no
/// sort.
pub fn estimate_background(img: &Rgb, dark: &[f32]) -> [f32; 3] {
    let n = img.len().min(dark.len());
    let k = (n / 1000).max(1);
    let Some(threshold) = crate::planes::Ranks::new(&dark[..n], None).nth(n.saturating_sub(k))
    else {
        return [1.0; 3];
    };
    let sum = |i: usize| img.c[0][i] + img.c[1][i] + img.c[2][i];
    let best = dark[..n]
        .par_iter()
        .enumerate()
        .filter(|&(_, &d)| d.total_cmp(&threshold).is_ge())
        .map(|(i, _)| i)
        .reduce_with(|a, b| match sum(a).total_cmp(&sum(b)) {
            std::cmp::Ordering::Less => b,
            std::cmp::Ordering::Greater => a,
            std::cmp::Ordering::Equal => a.min(b),
        })
        .unwrap_or(0);
    [img.c[0][best], img.c[1][best], img.c[2][best]]
}

/// `t = 1 − ω·dark(I_c / B_c)` over `channels`.
pub fn transmission(
    img: &Rgb,
    background: [f32; 3],
    channels: &[usize],
    r: usize,
    omega: f32,
) -> Vec<f32> {
    let mut t = Vec::new();
    transmission_into(img, background, channels, r, omega, &mut Vec::new(), &mut t);
    t
}

/// [`transmission`] into `out`, with `per_pixel` as scratch (both resized to the image and
/// reused: nothing of image size is allocated once they have the size).
pub fn transmission_into(
    img: &Rgb,
    background: [f32; 3],
    channels: &[usize],
    r: usize,
    omega: f32,
    per_pixel: &mut Vec<f32>,
    out: &mut Vec<f32>,
) {
    let inv = background.map(|b| 1.0 / b.max(1e-3));
    scaled_dark_channel_into(img, channels, inv, r, per_pixel, out, |band| {
        band.iter_mut().for_each(|d| *d = 1.0 - omega * *d)
    });
}

/// `J_c = (I_c − B_c)/max(t_c, t0) + B_c` with one transmission per channel.
pub fn recover(img: &Rgb, t: &[&[f32]; 3], background: [f32; 3], t0: f32) -> Rgb {
    recover_with(img, *t, background, |_, t| t.max(t0), false)
}

/// The recovery every method shares: `J_c = (I_c − B_c)/τ + B_c` with `τ = tc(c, t_c)` from
/// the channel's transmission plane (the lower bound, or haze-lines' per-channel exponent,
/// live in `tc`); clamped to [0, 1] if `clamp`.
pub(crate) fn recover_with(
    img: &Rgb,
    t: [&[f32]; 3],
    background: [f32; 3],
    tc: impl Fn(usize, f32) -> f32 + Sync,
    clamp: bool,
) -> Rgb {
    let mut out = Rgb::default();
    recover_with_into(img, t, background, tc, clamp, &mut out);
    out
}

/// [`recover_with`] into `out` (reshaped to `img`, its planes reused), each plane in
/// parallel chunks.
pub(crate) fn recover_with_into(
    img: &Rgb,
    t: [&[f32]; 3],
    background: [f32; 3],
    tc: impl Fn(usize, f32) -> f32 + Sync,
    clamp: bool,
    out: &mut Rgb,
) {
    const CHUNK: usize = 1 << 14;
    out.reshape(img.width, img.height);
    for (c, plane) in out.c.iter_mut().enumerate() {
        let (b, src, tp) = (background[c], &img.c[c], t[c]);
        plane
            .par_chunks_mut(CHUNK)
            .zip(src.par_chunks(CHUNK).zip(tp.par_chunks(CHUNK)))
            .for_each(|(o, (i, tk))| {
                for ((o, &i), &tk) in o.iter_mut().zip(i).zip(tk) {
                    let j = (i - b) / tc(c, tk) + b;
                    *o = if clamp { j.clamp(0.0, 1.0) } else { j };
                }
            });
    }
}

/// An enhanced image and the maps behind it.
#[derive(Debug, Clone)]
pub struct Enhanced {
    /// The result (clamped to [0, 1]).
    pub image: Rgb,
    /// Background light.
    pub background: [f32; 3],
    /// Transmission before refinement.
    pub raw_transmission: Vec<f32>,
    /// After guided-filter refinement.
    pub transmission: Vec<f32>,
}

fn dark_channel_method(img: &Rgb, p: &DcpParams, channels: &[usize]) -> Result<Enhanced, Error> {
    let checked = p.check()?;
    let p = checked.params();
    p.fits(img)?;
    let dark = dark_channel(img, channels, p.patch_radius);
    let background = estimate_background(img, &dark);
    let raw = transmission(img, background, channels, p.patch_radius, p.omega);
    let (image, t) = refine_and_recover(img, &raw, background, p)?;
    Ok(Enhanced {
        image,
        background,
        raw_transmission: raw,
        transmission: t,
    })
}

/// `raw` refined by the fast guided filter of `p` (guide: the mean of R, G, B).
pub fn refine(img: &Rgb, raw: &[f32], p: &DcpParams) -> Result<Vec<f32>, Error> {
    let mut t = Vec::new();
    refine_into(img, raw, p, &mut Vec::new(), &mut t)?;
    Ok(t)
}

/// [`refine`] into `out`, the guide built in `gray` (both reused).
pub fn refine_into(
    img: &Rgb,
    raw: &[f32],
    p: &DcpParams,
    gray: &mut Vec<f32>,
    out: &mut Vec<f32>,
) -> Result<(), Error> {
    img.gray_into(gray);
    fast_guided_filter_into(
        gray,
        raw,
        img.width,
        img.height,
        p.guided_radius,
        p.guided_eps,
        p.guided_scale,
        out,
    )
}

/// The stages every transmission-based pipeline ends with: [`refine`], the recovery with
/// `t0`, the result clamped to [0, 1]. Returns the image and the refined transmission.
pub fn refine_and_recover(
    img: &Rgb,
    raw: &[f32],
    background: [f32; 3],
    p: &DcpParams,
) -> Result<(Rgb, Vec<f32>), Error> {
    let (mut image, mut t) = (Rgb::default(), Vec::new());
    refine_and_recover_into(img, raw, background, p, &mut Vec::new(), &mut t, &mut image)?;
    Ok((image, t))
}

/// [`refine_and_recover`] into `t` and `image`, with `gray` as scratch (all reused).
pub fn refine_and_recover_into(
    img: &Rgb,
    raw: &[f32],
    background: [f32; 3],
    p: &DcpParams,
    gray: &mut Vec<f32>,
    t: &mut Vec<f32>,
    image: &mut Rgb,
) -> Result<(), Error> {
    refine_into(img, raw, p, gray, t)?;
    // recovery and clamp in one pass over each plane
    recover_with_into(
        img,
        [t, t, t],
        background,
        |_, tk| tk.max(p.t0),
        true,
        image,
    );
    Ok(())
}

/// Dark channel prior dehazing (He et al. 2009) with guided-filter refinement.
pub fn dcp(img: &Rgb, p: &DcpParams) -> Result<Enhanced, Error> {
    dark_channel_method(img, p, &[0, 1, 2])
}

/// The underwater dark channel prior (Drews et al. 2013): green and blue only.
pub fn udcp(img: &Rgb, p: &DcpParams) -> Result<Enhanced, Error> {
    dark_channel_method(img, p, &[1, 2])
}

#[cfg(test)]
mod band_tests {
    use super::*;

    #[test]
    fn he_background_is_the_brightest_of_the_haziest_pixels() {
        let mut u = core_math::rng::SplitMix64::new(21);
        for (w, h) in [(1usize, 1usize), (40, 30), (99, 37), (64, 64)] {
            // coarse values: many ties in the dark channel and in the sums
            let mut img = Rgb::filled(w, h, [0.0; 3]);
            for p in &mut img.c {
                p.iter_mut()
                    .for_each(|v| *v = (u.uniform() * 8.0).floor() as f32 / 8.0);
            }
            let dark: Vec<f32> = (0..w * h)
                .map(|_| (u.uniform() * 4.0).floor() as f32)
                .collect();
            // brute force: the threshold is the ⌈n/1000⌉-th largest value; every pixel at or
            // above it competes; the largest sum, then the first index
            let n = w * h;
            let mut sorted = dark.clone();
            sorted.sort_by(|a, b| b.total_cmp(a));
            let thr = sorted[(n / 1000).max(1) - 1];
            let sum = |i: usize| img.c[0][i] + img.c[1][i] + img.c[2][i];
            let mut best = None::<usize>;
            for (i, &d) in dark.iter().enumerate() {
                if d >= thr && best.is_none_or(|b| sum(i) > sum(b)) {
                    best = Some(i);
                }
            }
            let b = best.unwrap();
            let want = [img.c[0][b], img.c[1][b], img.c[2][b]];
            assert_eq!(estimate_background(&img, &dark), want, "{w}×{h}");
        }
    }

    #[test]
    fn banded_min_filter_equals_one_pass() {
        let mut rng = core_math::rng::SplitMix64::new(9);
        for (w, h, r) in [
            (7usize, 5usize, 1usize),
            (31, 40, 7),
            (16, 3, 4),
            (50, 51, 20),
        ] {
            let src: Vec<f32> = (0..w * h).map(|_| rng.uniform() as f32).collect();
            let want = core_math::window::min_filter(&src, w, h, r).unwrap();
            for threads in [1, 2, 3, 8] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut got = vec![9.0; 3]; // the wrong size: resized
                pool.install(|| banded_min_filter_into(&src, w, h, r, &mut got, |_| {}));
                assert_eq!(got, want, "{w}×{h} r {r} on {threads} threads");
            }
        }
    }
}
