//! The paper's pipeline, stage by stage (each public), with the decisions it leaves open made
//! and stated (ERRATA: the paper gives no formulas or numbers).
//!
//! 1. [`crate::slic::slic`] superpixels on CIELAB (K = 200, m = 10).
//! 2. [`partition`]: bright and dark area by Otsu's threshold on the superpixels' mean L*
//!    (pixel-weighted histogram of 256 bins): the paper's two-block split of Fig. 2(b).
//! 3. [`background_light`]: the brightest superpixel (highest mean L*, the paper's "red
//!    block") among those of at least half the median superpixel size (a glint on metal is a
//!    small bright segment, not the water); `B` is the per-channel median of its pixels.
//! 4. Transmission by DCP with that background light, `t = 1 − ω dark(I/B)`.
//! 5. [`stepwise`]: in the bright area DCP's `t` collapses towards 0 (the water looks like
//!    haze), which over-enhances it; we raise it to at least `t_step`, the 10th percentile of
//!    `t` over the dark area (the farthest objects' transmission: the open water behind them
//!    cannot be better recovered than they are).
//! 6. Guided-filter refinement (fast variant), recovery with the lower bound `t0`.
//! 7. White balance (the paper's colour correction; its method is unstated): shades of gray
//!    (p = 6), the best mean PSNR of the three balances over the reproduction's first 20
//!    renders.
//!
//! [`PaperParams::default`] follows the paper (`--method paper`). [`PaperParams::tuned`], the
//! tool's default and the setting we recommend, is the same pipeline with four choices made
//! by measurement instead: no white balance, ω = 0.92, the background light by He's rule
//! ([`Background::DarkChannel`]) and the stepwise floor only where the bright area covers at
//! most 80 % of the image ([`PaperParams::floor_gate`]) (`docs/underwater-enhance.md`,
//! Reproduction).
use rayon::prelude::*;

use crate::dcp::{
    DcpParams, dark_channel_into, estimate_background, refine_and_recover_into, transmission_into,
};
use core_math::validate::ParamGuard;

use crate::error::{Error, in_range};
use crate::planes::Rgb;
use crate::slic::{Segments, SlicParams, lab_planes, slic_lab};
use crate::wb::{WhiteBalance, white_balance_in_place};

/// Parameters (defaults in [`PaperParams::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct PaperParams {
    /// Superpixels.
    pub slic: SlicParams,
    /// Dark channel, guided filter, `t0`.
    pub dcp: DcpParams,
    /// Quantile of the dark area's transmission that floors the bright area (0.1).
    pub step_quantile: f32,
    /// White balance (`None`: none).
    pub white_balance: Option<WhiteBalance>,
    /// Superpixels are computed on the image box-averaged by this factor and their labels
    /// scaled back (0, the default: automatic, the largest factor that keeps the SLIC grid step
    /// at least 10 pixels; 1: full resolution). The superpixels only serve region decisions
    /// (bright/dark area, background light), which do not need pixel-exact boundaries.
    pub superpixel_scale: usize,
    /// How the background light is found ([`Background::BrightestSegment`], the paper's;
    /// [`PaperParams::tuned`]: [`Background::DarkChannel`]).
    pub background: Background,
    /// The stepwise floor applies only when the bright area covers at most this fraction of
    /// the image, in [0, 1] (1: always, the paper; [`PaperParams::tuned`]: 0.8).
    pub floor_gate: f32,
}

/// How the pipeline finds the background light.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Background {
    /// The brightest superpixel of at least half the median size, per-channel median of its
    /// pixels (the paper's "red block").
    BrightestSegment,
    /// He's rule on the image's dark channel (the patch of [`DcpParams::patch_radius`]):
    /// the brightest `R + G + B` among the top 0.1 % of the dark channel
    /// ([`crate::dcp::estimate_background`]). It looks for the haziest pixels, not the
    /// brightest region: a white object near the camera is bright but not hazy.
    DarkChannel,
    /// A known water light (a calibration, a previous frame), R, G, B in [0, 1].
    Given([f32; 3]),
}

impl PaperParams {
    /// Our default: the paper's stages with four choices made by measurement
    /// (`docs/underwater-enhance.md`, Reproduction): no white balance (the recovery already
    /// removes the water's cast; a balance then shifts the scene's own colours: set
    /// `white_balance` for footage under a coloured light), ω = 0.92, the background light by
    /// He's rule ([`Background::DarkChannel`]: the brightest superpixel is often a bright
    /// object, not the water) and the stepwise floor only when the bright area covers at most
    /// 80 % of the image (`floor_gate`: a bright area that large is the scene, not open
    /// water). Chosen on 70 renders of seven scenes (above DCP and UDCP on all 70, against 62
    /// with the settings before), checked on 20 held-out renders of two more (all 20).
    pub fn tuned() -> Self {
        Self {
            dcp: DcpParams {
                omega: 0.92,
                ..DcpParams::default()
            },
            white_balance: None,
            background: Background::DarkChannel,
            floor_gate: 0.8,
            ..Self::default()
        }
    }

    /// Checks every parameter against `img` (its size against the patch).
    pub fn validate(&self, img: &Rgb) -> Result<(), Error> {
        self.check_values()?;
        self.dcp.fits(img)
    }

    /// The parameters' own ranges.
    fn check_values(&self) -> Result<(), Error> {
        self.dcp.check()?;
        in_range("step_quantile", f64::from(self.step_quantile), 0.0, 1.0)?;
        in_range("floor_gate", f64::from(self.floor_gate), 0.0, 1.0)?;
        if let Background::Given(b) = self.background {
            for v in b {
                in_range("background", f64::from(v), 1e-3, 1.0)?;
            }
        }
        Ok(())
    }

    /// The superpixel factor for an image of `pixels` pixels.
    pub fn superpixel_factor(&self, pixels: usize) -> usize {
        match self.superpixel_scale {
            0 => {
                let step = (pixels as f64 / self.slic.segments.max(1) as f64).sqrt();
                ((step / 10.0).floor() as usize).max(1)
            }
            s => s,
        }
    }
}

impl Default for PaperParams {
    fn default() -> Self {
        Self {
            slic: SlicParams::default(),
            dcp: DcpParams::default(),
            step_quantile: 0.1,
            white_balance: Some(WhiteBalance::ShadesOfGray(6.0)),
            superpixel_scale: 0,
            background: Background::BrightestSegment,
            floor_gate: 1.0,
        }
    }
}

/// The maps of Fig. 2 and the result.
#[derive(Debug, Clone)]
pub struct PaperResult {
    /// The enhanced image.
    pub image: Rgb,
    /// Superpixels.
    pub segments: Segments,
    /// Per pixel: in the bright area.
    pub bright: Vec<bool>,
    /// The brightest superpixel (its label; the background light's source with
    /// [`Background::BrightestSegment`]).
    pub background_segment: u32,
    /// Background light.
    pub background: [f32; 3],
    /// DCP transmission before the stepwise correction.
    pub dcp_transmission: Vec<f32>,
    /// The stepwise floor applied to the bright area (`None`: no dark area, or the bright
    /// area was larger than [`PaperParams::floor_gate`]).
    pub floor: Option<f32>,
    /// After the stepwise correction.
    pub raw_transmission: Vec<f32>,
    /// After guided-filter refinement.
    pub transmission: Vec<f32>,
}

/// Mean L* per segment, from the L* plane of [`lab_planes`].
pub fn segment_lightness(lightness: &[f32], seg: &Segments) -> Vec<f64> {
    let mut sum = vec![(0.0f64, 0usize); seg.count];
    for (i, &l) in seg.labels.iter().enumerate() {
        let s = &mut sum[l as usize];
        s.0 += f64::from(lightness[i]);
        s.1 += 1;
    }
    sum.iter().map(|(a, n)| a / (*n).max(1) as f64).collect()
}

/// Otsu's threshold on a 256-bin histogram of `values` in [0, 100], each counted with its
/// weight; returns the bin edge.
fn otsu_weighted(values: impl Iterator<Item = (f64, f64)>) -> f64 {
    let mut hist = [0.0f64; 256];
    for (v, w) in values {
        hist[((v / 100.0 * 255.0).round().clamp(0.0, 255.0)) as usize] += w;
    }
    let total: f64 = hist.iter().sum();
    let sum_all: f64 = hist.iter().enumerate().map(|(i, c)| i as f64 * c).sum();
    let (mut w0, mut s0, mut best, mut thr) = (0.0, 0.0, -1.0, 0usize);
    for (i, &c) in hist.iter().enumerate() {
        w0 += c;
        s0 += i as f64 * c;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (s0 / w0, (sum_all - s0) / w1);
        let between = w0 * w1 * (m0 - m1).powi(2);
        if between > best {
            best = between;
            thr = i;
        }
    }
    (thr as f64 + 0.5) / 255.0 * 100.0
}

/// The bright area: pixels of superpixels whose mean L* (`light`, [`segment_lightness`]) is
/// above Otsu's threshold over the pixel-weighted superpixel lightness.
pub fn partition(seg: &Segments, light: &[f64]) -> Vec<bool> {
    let mut out = Vec::new();
    partition_into(seg, light, &mut out);
    out
}

/// [`partition`] into `out` (resized, its allocation reused).
pub fn partition_into(seg: &Segments, light: &[f64], out: &mut Vec<bool>) {
    partition_sized(seg, light, &seg.sizes(), out);
}

/// [`partition_into`] with the segment sizes given; returns the bright area's fraction of the
/// image (from the sizes of the bright segments).
fn partition_sized(seg: &Segments, light: &[f64], size: &[usize], out: &mut Vec<bool>) -> f32 {
    // pixel-weighted: each segment's lightness counted once per pixel, from the segment sizes
    let t = otsu_weighted(light.iter().zip(size).map(|(&l, &n)| (l, n as f64)));
    let bright: Vec<bool> = light.iter().map(|&v| v > t).collect();
    out.resize(seg.labels.len(), false);
    out.par_iter_mut()
        .zip(seg.labels.par_iter())
        .for_each(|(o, &l)| *o = bright[l as usize]);
    let n: usize = size
        .iter()
        .zip(&bright)
        .filter(|(_, b)| **b)
        .map(|(n, _)| n)
        .sum();
    n as f32 / seg.labels.len().max(1) as f32
}

/// The brightest superpixel (by `light`, [`segment_lightness`]) and the per-channel median of
/// its pixels.
pub fn background_light(img: &Rgb, seg: &Segments, light: &[f64]) -> (u32, [f32; 3]) {
    let best = brightest_segment(light, &seg.sizes());
    (best, segment_median(img, seg, best))
}

/// The brightest segment by `light` among those of at least half the median size (small
/// segments, glints on metal and specks, are not the water).
fn brightest_segment(light: &[f64], size: &[usize]) -> u32 {
    let mut sorted = size.to_vec();
    sorted.sort_unstable();
    let min_size = sorted.get(sorted.len() / 2).copied().unwrap_or(0) / 2;
    (0..light.len().min(size.len()))
        .filter(|&k| size[k] >= min_size)
        .max_by(|&a, &b| light[a].total_cmp(&light[b]))
        .unwrap_or(0) as u32
}

/// The per-channel median of segment `k`'s pixels (1 where it has none).
fn segment_median(img: &Rgb, seg: &Segments, k: u32) -> [f32; 3] {
    const CHUNK: usize = 1 << 15;
    // the segment's pixels, chunk by chunk in parallel (in order)
    let idx: Vec<usize> = seg
        .labels
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let at = c * CHUNK;
            chunk
                .iter()
                .enumerate()
                .filter(|&(_, &l)| l == k)
                .map(|(i, _)| at + i)
                .collect::<Vec<usize>>()
        })
        .collect::<Vec<_>>()
        .concat();
    std::array::from_fn(|c| {
        let mut v: Vec<f32> = idx.iter().map(|&i| img.c[c][i]).collect();
        if v.is_empty() {
            return 1.0;
        }
        let m = v.len() / 2;
        *v.select_nth_unstable_by(m, f32::total_cmp).1
    })
}

/// The `q`-quantile (nearest rank) of `t` where `bright` is false, exactly
/// ([`crate::planes::Ranks`]). `None` without such values.
fn dark_quantile(t: &[f32], bright: &[bool], q: f32) -> Option<f32> {
    let r = crate::planes::Ranks::new(t, Some(bright));
    let n = r.len().checked_sub(1)?;
    r.nth((n as f32 * q.clamp(0.0, 1.0)).round() as usize)
}

/// The stepwise correction: in the bright area, `t ≥` the `q`-quantile of `t` over the dark
/// area (unchanged where there is no dark area).
pub fn stepwise(t: &[f32], bright: &[bool], q: f32) -> Vec<f32> {
    let mut out = Vec::new();
    stepwise_into(t, bright, q, &mut out);
    out
}

/// [`stepwise`] into `out` (resized, its allocation reused); returns the floor (`None`
/// without a dark area: `out` is then `t`).
pub fn stepwise_into(t: &[f32], bright: &[bool], q: f32, out: &mut Vec<f32>) -> Option<f32> {
    out.resize(t.len(), 0.0);
    let Some(floor) = dark_quantile(t, bright, q) else {
        out.copy_from_slice(t);
        return None;
    };
    out.par_iter_mut()
        .zip(t.par_iter().zip(bright.par_iter()))
        .for_each(|(o, (&v, &b))| *o = if b { v.max(floor) } else { v });
    Some(floor)
}

/// Superpixels of `img` (at [`PaperParams::superpixel_factor`], labels at full size) and
/// their mean L*. CIELAB is computed once, on the reduced image.
pub fn superpixels(img: &Rgb, p: &PaperParams) -> Result<(Segments, Vec<f64>), Error> {
    let mut seg = Segments::default();
    let light = superpixels_into(img, p, &mut seg)?;
    Ok((seg, light))
}

/// [`superpixels`] into `out` (its full-size label plane reused); returns the mean L*.
pub fn superpixels_into(img: &Rgb, p: &PaperParams, out: &mut Segments) -> Result<Vec<f64>, Error> {
    let f = p.superpixel_factor(img.len());
    let small = if f > 1 {
        std::borrow::Cow::Owned(img.downsample(f))
    } else {
        std::borrow::Cow::Borrowed(img)
    };
    let lab = lab_planes(&small);
    let seg = slic_lab(&lab, small.width, small.height, &p.slic)?;
    let light = segment_lightness(&lab[0], &seg);
    seg.upsample_into(f, img.width, img.height, out);
    Ok(light)
}

impl ParamGuard for PaperParams {
    type Checked = Paper;
    type Error = Error;
    /// The parameters' ranges (the image's size is checked against the patch per frame).
    fn check(self) -> Result<Paper, Error> {
        self.check_values()?;
        Ok(Paper(self))
    }
}

/// Validated [`PaperParams`]: only [`ParamGuard::check`] makes one; [`enhance`] and
/// [`Enhancer`] run through it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paper(PaperParams);

impl Paper {
    /// The parameters.
    pub fn params(&self) -> &PaperParams {
        &self.0
    }
}

/// The whole pipeline (one frame; [`Enhancer`] for a stream of frames).
pub fn enhance(img: &Rgb, p: &PaperParams) -> Result<PaperResult, Error> {
    let mut r = PaperResult::empty();
    run(img, &p.check()?, &mut r, &mut Scratch::default())?;
    Ok(r)
}

/// The full-size plane the pipeline needs but does not return: the per-pixel minimum of the
/// dark channel, later the guide of the guided filter.
#[derive(Debug, Default)]
struct Scratch {
    plane: Vec<f32>,
}

impl PaperResult {
    fn empty() -> Self {
        Self {
            image: Rgb::default(),
            segments: Segments::default(),
            bright: Vec::new(),
            background_segment: 0,
            background: [0.0; 3],
            dcp_transmission: Vec::new(),
            floor: None,
            raw_transmission: Vec::new(),
            transmission: Vec::new(),
        }
    }
}

/// What the region stages decide: [`regions_into`].
pub(crate) struct Regions {
    /// The brightest superpixel (its label).
    pub(crate) brightest: u32,
    /// The background light (by [`PaperParams::background`]).
    pub(crate) background: [f32; 3],
    /// The bright area's fraction of the image.
    pub(crate) bright_fraction: f32,
}

/// The region stages every superpixel pipeline starts with: [`superpixels_into`], the bright
/// area ([`partition_into`]) and the background light (by [`PaperParams::background`]), the
/// segment sizes counted once for both. `per_pixel` and `dark` are scratch planes (the dark
/// channel of [`Background::DarkChannel`]).
pub(crate) fn regions_into(
    img: &Rgb,
    p: &PaperParams,
    segments: &mut Segments,
    bright: &mut Vec<bool>,
    per_pixel: &mut Vec<f32>,
    dark: &mut Vec<f32>,
) -> Result<Regions, Error> {
    let light = superpixels_into(img, p, segments)?;
    let size = segments.sizes();
    let bright_fraction = partition_sized(segments, &light, &size, bright);
    let brightest = brightest_segment(&light, &size);
    // the segment's pixels are gathered only when its light is the one used
    let background = match p.background {
        Background::BrightestSegment => segment_median(img, segments, brightest),
        Background::DarkChannel => {
            dark_channel_into(img, &[0, 1, 2], p.dcp.patch_radius, per_pixel, dark);
            estimate_background(img, dark)
        }
        Background::Given(g) => g,
    };
    Ok(Regions {
        brightest,
        background,
        bright_fraction,
    })
}

/// The pipeline into `r`, every full-size plane (maps, output, scratch) reused.
fn run(img: &Rgb, p: &Paper, r: &mut PaperResult, s: &mut Scratch) -> Result<(), Error> {
    let p = p.params();
    p.dcp.fits(img)?;
    // the DCP map's plane serves as the dark channel's until the transmission overwrites it
    let regions = regions_into(
        img,
        p,
        &mut r.segments,
        &mut r.bright,
        &mut s.plane,
        &mut r.dcp_transmission,
    )?;
    (r.background_segment, r.background) = (regions.brightest, regions.background);
    let d = &p.dcp;
    transmission_into(
        img,
        r.background,
        &[0, 1, 2],
        d.patch_radius,
        d.omega,
        &mut s.plane,
        &mut r.dcp_transmission,
    );
    r.floor = if regions.bright_fraction <= p.floor_gate {
        stepwise_into(
            &r.dcp_transmission,
            &r.bright,
            p.step_quantile,
            &mut r.raw_transmission,
        )
    } else {
        r.raw_transmission.clone_from(&r.dcp_transmission);
        None
    };
    refine_and_recover_into(
        img,
        &r.raw_transmission,
        r.background,
        d,
        &mut s.plane,
        &mut r.transmission,
        &mut r.image,
    )?;
    if let Some(m) = p.white_balance {
        white_balance_in_place(&mut r.image, m);
    }
    Ok(())
}

/// The pipeline for a stream of frames (video): the same result as [`enhance`], but every
/// full-size plane (the maps, the output, the scratch) is kept between calls, so a frame of
/// the previous frame's size allocates nothing of image size. Where fresh memory costs a page
/// fault per 4 KiB (this 2-core VM), a 1080p frame takes 48 ms instead of 67 ms on 2 threads
/// (docs/underwater-enhance.md, Speed).
///
/// ```
/// use underwater_enhance::paper::{Enhancer, PaperParams, enhance};
/// use underwater_enhance::planes::Rgb;
/// let mut e = Enhancer::new(PaperParams::tuned())?;
/// for k in 0..3 {
///     let frame = Rgb::filled(64, 48, [0.2, 0.5 + 0.1 * k as f32, 0.6]);
///     let out = e.enhance(&frame)?;
///     assert_eq!(out.image, enhance(&frame, &PaperParams::tuned())?.image);
/// }
/// # Ok::<(), underwater_enhance::Error>(())
/// ```
#[derive(Debug)]
pub struct Enhancer {
    params: Paper,
    result: PaperResult,
    scratch: Scratch,
}

impl Enhancer {
    /// An enhancer with `params`, validated now (each frame's size against the patch when it
    /// comes).
    ///
    /// Errors: a parameter out of range.
    pub fn new(params: PaperParams) -> Result<Self, Error> {
        Ok(Self {
            params: params.check()?,
            result: PaperResult::empty(),
            scratch: Scratch::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PaperParams {
        self.params.params()
    }

    /// Enhances `img`; the result and its maps live in the enhancer until the next call.
    ///
    /// Errors: as [`enhance`] (a frame smaller than the patch, invalid parameters).
    pub fn enhance(&mut self, img: &Rgb) -> Result<&PaperResult, Error> {
        run(img, &self.params, &mut self.result, &mut self.scratch)?;
        Ok(&self.result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_histogram_quantile_is_the_exact_one() {
        let mut u = core_math::rng::SplitMix64::new(7);
        for n in [1usize, 2, 17, 1000, 70_000] {
            // negative values and ties included
            let t: Vec<f32> = (0..n)
                .map(|_| ((u.uniform() * 2.4 - 0.4) as f32 * 64.0).round() / 64.0)
                .collect();
            let bright: Vec<bool> = (0..n).map(|_| u.uniform() < 0.3).collect();
            for q in [0.0f32, 0.1, 0.5, 0.93, 1.0] {
                let mut dark: Vec<f32> = t
                    .iter()
                    .zip(&bright)
                    .filter(|(_, b)| !**b)
                    .map(|(v, _)| *v)
                    .collect();
                let want = if dark.is_empty() {
                    None
                } else {
                    let k = ((dark.len() - 1) as f32 * q).round() as usize;
                    Some(*dark.select_nth_unstable_by(k, f32::total_cmp).1)
                };
                assert_eq!(dark_quantile(&t, &bright, q), want, "n {n} q {q}");
            }
        }
    }

    #[test]
    fn the_enhancer_equals_one_call_per_frame_whatever_the_sizes() {
        let mut u = core_math::rng::SplitMix64::new(11);
        let mut e = Enhancer::new(PaperParams::default()).unwrap();
        // larger, smaller, same: the kept planes shrink and grow without stale values
        for (w, h) in [(64usize, 48usize), (40, 31), (40, 31), (70, 52)] {
            let mut img = Rgb::filled(w, h, [0.0; 3]);
            for p in &mut img.c {
                p.iter_mut().for_each(|v| *v = u.uniform() as f32);
            }
            let want = enhance(&img, e.params()).unwrap();
            let got = e.enhance(&img).unwrap();
            assert_eq!(got.image, want.image, "{w}×{h}");
            assert_eq!(got.segments, want.segments);
            assert_eq!(got.bright, want.bright);
            assert_eq!(got.background, want.background);
            assert_eq!(got.dcp_transmission, want.dcp_transmission);
            assert_eq!(got.raw_transmission, want.raw_transmission);
            assert_eq!(got.transmission, want.transmission);
        }
        assert!(e.enhance(&Rgb::filled(8, 8, [0.5; 3])).is_err());
    }

    /// A render-like image: a dark textured floor below, bright flat water above
    /// (`water_rows` of 48).
    fn floor_and_water(water_rows: usize) -> Rgb {
        let (w, h) = (64usize, 48usize);
        let mut u = core_math::rng::SplitMix64::new(5);
        let mut img = Rgb::filled(w, h, [0.0; 3]);
        for i in 0..w * h {
            let v = if i / w < water_rows {
                [0.35, 0.75, 0.8]
            } else {
                let g = u.uniform() as f32 * 0.3;
                [g, g + 0.1, g + 0.15]
            };
            for (plane, &x) in img.c.iter_mut().zip(&v) {
                plane[i] = x;
            }
        }
        img
    }

    #[test]
    fn the_floor_applies_only_to_a_bright_area_within_the_gate() {
        let p = PaperParams::tuned();
        // water in the top quarter: bright area ≈ 25 % ≤ 80 %, floored
        let r = enhance(&floor_and_water(12), &p).unwrap();
        let f = r.floor.expect("floor applied");
        for i in 0..r.bright.len() {
            if r.bright[i] {
                assert!(
                    r.raw_transmission[i] >= f && r.raw_transmission[i] >= r.dcp_transmission[i]
                );
            } else {
                assert_eq!(r.raw_transmission[i], r.dcp_transmission[i]);
            }
        }
        // a gate below the bright area's fraction: no floor, the DCP map unchanged
        let q = PaperParams {
            floor_gate: 0.2,
            ..p
        };
        let r = enhance(&floor_and_water(12), &q).unwrap();
        assert_eq!(r.floor, None);
        assert_eq!(r.raw_transmission, r.dcp_transmission);
    }

    #[test]
    fn each_background_rule_gives_its_light() {
        let img = floor_and_water(12);
        let p = PaperParams::tuned();
        let given = [0.3, 0.6, 0.7];
        let r = enhance(
            &img,
            &PaperParams {
                background: Background::Given(given),
                ..p
            },
        )
        .unwrap();
        assert_eq!(r.background, given);
        let r = enhance(&img, &p).unwrap();
        let dark = crate::dcp::dark_channel(&img, &[0, 1, 2], p.dcp.patch_radius);
        assert_eq!(r.background, estimate_background(&img, &dark));
        // the flat water is both the haziest and the brightest region here
        let s = enhance(
            &img,
            &PaperParams {
                background: Background::BrightestSegment,
                ..p
            },
        )
        .unwrap();
        for k in 0..3 {
            assert!(
                (s.background[k] - r.background[k]).abs() < 1e-6,
                "{s:?} {r:?}",
                s = s.background,
                r = r.background
            );
        }
        // out of domain: errors naming the parameter
        for bad in [
            PaperParams {
                floor_gate: 1.5,
                ..p
            },
            PaperParams {
                step_quantile: -0.1,
                ..p
            },
            PaperParams {
                background: Background::Given([0.0, 0.5, 0.5]),
                ..p
            },
            PaperParams {
                background: Background::Given([0.5, f32::NAN, 0.5]),
                ..p
            },
        ] {
            assert!(
                matches!(enhance(&img, &bad), Err(Error::InvalidParameter { .. })),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn otsu_splits_two_modes() {
        let mut v = vec![20.0; 300];
        v.extend(vec![80.0; 100]);
        let t = otsu_weighted(v.iter().map(|&x| (x, 1.0)));
        assert!(t > 20.0 && t < 80.0, "{t}");
    }

    #[test]
    fn stepwise_floors_only_the_bright_area() {
        let t = [0.9, 0.5, 0.3, 0.05, 0.02];
        let bright = [false, false, false, true, true];
        // dark area {0.9, 0.5, 0.3}: 10 % quantile (rounded index 0) = 0.3
        assert_eq!(stepwise(&t, &bright, 0.1), vec![0.9, 0.5, 0.3, 0.3, 0.3]);
        assert_eq!(stepwise(&t, &[true; 5], 0.1), t.to_vec());
    }
}
