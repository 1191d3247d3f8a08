//! Light meters: one number per frame that the illumination loop drives to its target.
//!
//! All readings are in amplitude LSB: a weighted mean `Σwᵢ Aᵢ / Σwᵢ` (the paper's eq. 3
//! divides by the pixel count `ab` although `Σw = 1`, which shrinks the scale with the
//! sensor size; we keep the weighted mean, whose unit is the amplitude's).
//!
//! | meter | weights | pixels |
//! |---|---|---|
//! | [`Meter::PaperDwam`] | `w ∝ d` (eq. 4 as printed: far pixels weigh more) | valid and saturated |
//! | [`Meter::NearDwam`] | `w ∝ 1/d²` (the text's intent: near pixels weigh more) | valid and saturated |
//! | [`Meter::Average`] | 1 | every pixel that returned light |
//! | [`Meter::CenterWeighted`] | Gaussian on the image position, σ = ¼ width | every pixel that returned light |
//! | [`Meter::SaturationAware`] | `w ∝ 1/d²` | valid only; plus a guard on the near scene (below) |
//!
//! Saturation-aware (ours): the aim is the best depth precision on the near scene without
//! saturating it, whatever the rest of the frame does. Saturated and invalid pixels carry no
//! trustworthy amplitude (a 4-phase pixel whose samples clip even reads a *low* amplitude), so
//! they never enter the reading. The near scene is the valid pixels within 30 % of the closest
//! (1st-percentile, 1 cm histogram) depth; the reading is its 95th-percentile amplitude
//! (1 LSB histogram) scaled so that it
//! equals the loop's target when that percentile sits at 80 % of the amplitude that saturates
//! a sample, `A_sat = (full scale − offset)/2`: the loop then uses the sensor's whole range on
//! what matters. Saturated pixels touching the near scene count as near; if more than 1 % of
//! the near scene is saturated the reading is `2·target` (power down). Far saturation (a
//! mirror in the background) is left alone and reported.
use crate::sensor::{Frame, PixelStatus};

/// The light meters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Meter {
    /// Eq. (4) as printed.
    #[serde(rename = "paper")]
    PaperDwam,
    /// Near-priority distance weighting.
    #[serde(rename = "near")]
    NearDwam,
    /// Plain average.
    #[serde(rename = "average")]
    Average,
    /// Centre-weighted average.
    #[serde(rename = "center")]
    CenterWeighted,
    /// Ours: saturation-aware near-priority metering.
    #[serde(rename = "saturation-aware")]
    SaturationAware,
}

impl std::str::FromStr for Meter {
    type Err = crate::Error;
    fn from_str(s: &str) -> Result<Self, crate::Error> {
        Meter::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| crate::Error::UnknownMeter(s.to_string()))
    }
}

/// What a meter needs besides the frame: the loop's target and the amplitude at which a
/// sample clips. Only [`MeterContext::new`] makes one, so both are finite and positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeterContext {
    target: f64,
    saturation_amplitude: f64,
}

impl MeterContext {
    /// The loop's target reading (LSB) and the amplitude at which a correlation sample
    /// saturates (LSB); each must be finite and > 0.
    pub fn new(target: f64, saturation_amplitude: f64) -> Result<Self, crate::Error> {
        for (name, value) in [
            ("target", target),
            ("saturation_amplitude", saturation_amplitude),
        ] {
            core_math::validate::positive(value).map_err(|reason| {
                crate::Error::InvalidParameter {
                    name,
                    value,
                    reason,
                }
            })?;
        }
        Ok(Self {
            target,
            saturation_amplitude,
        })
    }

    /// The loop's target reading, LSB.
    pub fn target(&self) -> f64 {
        self.target
    }

    /// Amplitude at which a correlation sample saturates, LSB.
    pub fn saturation_amplitude(&self) -> f64 {
        self.saturation_amplitude
    }
}

/// Depths below this (m) are clamped when weighting: closer than any ToF camera focuses, and a
/// range that aliased past the unambiguous distance can read near zero.
pub const MIN_WEIGHT_DEPTH: f32 = 0.1;

/// Depth used for weighting: the measured depth (at least [`MIN_WEIGHT_DEPTH`]), or for a
/// saturated pixel (no depth) the median valid depth of the frame.
fn weight_depth(frame: &Frame, i: usize, fallback: f32) -> f32 {
    let d = frame.depth[i];
    if d.is_finite() && d > 0.0 {
        d.max(MIN_WEIGHT_DEPTH)
    } else {
        fallback
    }
}

impl Meter {
    /// Every meter, the paper's first and ours last.
    pub const ALL: [Meter; 5] = [
        Meter::PaperDwam,
        Meter::NearDwam,
        Meter::Average,
        Meter::CenterWeighted,
        Meter::SaturationAware,
    ];

    /// The meter's name on the command line and in scene files (its serde name).
    pub fn name(self) -> &'static str {
        match self {
            Meter::PaperDwam => "paper",
            Meter::NearDwam => "near",
            Meter::Average => "average",
            Meter::CenterWeighted => "center",
            Meter::SaturationAware => "saturation-aware",
        }
    }

    /// The reading of a frame, LSB (0 when no pixel qualifies).
    pub fn read(&self, frame: &Frame, ctx: &MeterContext) -> f64 {
        let n = frame.depth.len();
        // the fallback depth of saturated pixels, needed only when one is lit
        let weighted = matches!(self, Meter::PaperDwam | Meter::NearDwam);
        let median = if weighted && frame.status.contains(&PixelStatus::Saturated) {
            median_valid_depth(frame)
        } else {
            1.0
        };
        let lit = |i: usize| frame.status[i] != PixelStatus::Invalid;
        let (mut sw, mut swa) = (0.0f64, 0.0f64);
        let mut add = |w: f64, a: f32| {
            sw += w;
            swa += w * f64::from(a);
        };
        match self {
            Meter::PaperDwam => {
                for i in (0..n).filter(|&i| lit(i)) {
                    add(
                        f64::from(weight_depth(frame, i, median)),
                        frame.amplitude[i],
                    );
                }
            }
            Meter::NearDwam => {
                for i in (0..n).filter(|&i| lit(i)) {
                    let d = f64::from(weight_depth(frame, i, median));
                    add(1.0 / (d * d), frame.amplitude[i]);
                }
            }
            Meter::Average => {
                for i in (0..n).filter(|&i| lit(i)) {
                    add(1.0, frame.amplitude[i]);
                }
            }
            Meter::CenterWeighted => {
                let (w, h) = (frame.width as f64, frame.height as f64);
                let s2 = 2.0 * (0.25 * w).powi(2);
                for i in (0..n).filter(|&i| lit(i)) {
                    let (x, y) = (
                        (i % frame.width) as f64 + 0.5 - w / 2.0,
                        (i / frame.width) as f64 + 0.5 - h / 2.0,
                    );
                    add((-(x * x + y * y) / s2).exp(), frame.amplitude[i]);
                }
            }
            Meter::SaturationAware => return saturation_aware(frame, ctx),
        }
        if sw > 0.0 { swa / sw } else { 0.0 }
    }
}

/// The median of the frame's valid depths (1 m when there is none).
fn median_valid_depth(frame: &Frame) -> f32 {
    let mut valid: Vec<f32> = frame
        .depth
        .iter()
        .copied()
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if valid.is_empty() {
        return 1.0;
    }
    let k = valid.len() / 2;
    *valid.select_nth_unstable_by(k, f32::total_cmp).1
}

/// A histogram of bin indices (each `< bins`) and their count. Four interleaved banks, summed
/// at the end: consecutive pixels of a flat scene hit the same bin, and one bank would
/// serialise on that counter.
fn histogram(bins: usize, idx: impl Iterator<Item = usize>) -> (Vec<u32>, u32) {
    let mut banks = vec![0u32; 4 * bins];
    let mut count = 0u32;
    for i in idx {
        banks[(count as usize & 3) * bins + i] += 1;
        count += 1;
    }
    let (h, rest) = banks.split_at_mut(bins);
    for bank in rest.chunks_exact(bins) {
        for (a, b) in h.iter_mut().zip(bank) {
            *a += b;
        }
    }
    banks.truncate(bins);
    (banks, count)
}

/// The `p`-quantile (0-1) of a histogram with unit-width bins, as the bin's lower edge.
fn histogram_quantile(h: &[u32], total: u32, p: f64) -> usize {
    let want = ((f64::from(total) * p).floor() as u32).min(total.saturating_sub(1));
    let mut acc = 0u32;
    for (i, c) in h.iter().enumerate() {
        acc += c;
        if acc > want {
            return i;
        }
    }
    h.len() - 1
}

fn saturation_aware(frame: &Frame, ctx: &MeterContext) -> f64 {
    // one pass: a 1 cm histogram of valid depths (to 20 m)
    const DEPTH_BINS: usize = 2000;
    let any_sat = frame.status.contains(&PixelStatus::Saturated);
    let valid_bins = frame
        .depth
        .iter()
        .zip(&frame.status)
        .filter(|(_, st)| **st == PixelStatus::Valid)
        .map(|(d, _)| ((d * 100.0) as usize).min(DEPTH_BINS - 1));
    let (dh, valid) = histogram(DEPTH_BINS, valid_bins);
    if valid == 0 {
        // nothing valid: saturated somewhere → power down; dark everywhere → power up
        return if any_sat { 2.0 * ctx.target } else { 0.0 };
    }
    // the near scene: valid pixels within 30 % of the closest (1st-percentile) depth
    let near_limit = 1.3 * (histogram_quantile(&dh, valid, 0.01) + 1) as f32 / 100.0;
    let n = frame.depth.len();
    let is_near = |i: usize| frame.status[i] == PixelStatus::Valid && frame.depth[i] <= near_limit;
    // a 1 LSB histogram of the near scene's amplitudes
    const AMP_BINS: usize = 1 << 13;
    let near_bins = frame
        .depth
        .iter()
        .zip(&frame.status)
        .zip(&frame.amplitude)
        .filter(|((d, st), _)| **st == PixelStatus::Valid && **d <= near_limit)
        .map(|(_, a)| (*a as usize).min(AMP_BINS - 1));
    let (ah, near) = histogram(AMP_BINS, near_bins);
    // saturated pixels touching the near scene belong to it (they have no depth of their own)
    let w = frame.width;
    let near_sat = (0..if any_sat { n } else { 0 })
        .filter(|&i| frame.status[i] == PixelStatus::Saturated)
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            (x > 0 && is_near(i - 1))
                || (x + 1 < w && is_near(i + 1))
                || (y > 0 && is_near(i - w))
                || (i + w < n && is_near(i + w))
        })
        .count() as u32;
    if near_sat * 100 > near + near_sat {
        return 2.0 * ctx.target;
    }
    let q = if near == 0 {
        0.0
    } else {
        histogram_quantile(&ah, near, 0.95) as f64
    };
    // reading = target when the near scene's 95th percentile sits at 80 % of saturation
    q * ctx.target / (0.8 * ctx.saturation_amplitude)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 × 2 frame by hand.
    fn frame(depth: [f32; 4], amp: [f32; 4], status: [PixelStatus; 4]) -> Frame {
        Frame {
            width: 2,
            height: 2,
            depth: depth.to_vec(),
            amplitude: amp.to_vec(),
            status: status.to_vec(),
        }
    }

    const CTX: MeterContext = MeterContext {
        target: 500.0,
        saturation_amplitude: 2000.0,
    };

    #[test]
    fn a_context_needs_a_positive_target_and_clip_level() {
        assert_eq!(MeterContext::new(500.0, 2000.0).unwrap(), CTX);
        for (t, a, name) in [
            (0.0, 1.0, "target"),
            (1.0, f64::NAN, "saturation_amplitude"),
        ] {
            match MeterContext::new(t, a) {
                Err(crate::Error::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn meters_on_a_hand_computed_frame() {
        use PixelStatus::*;
        // depths 1, 1, 2, 4 m; amplitudes 400, 600, 100, 25
        let f = frame(
            [1.0, 1.0, 2.0, 4.0],
            [400.0, 600.0, 100.0, 25.0],
            [Valid; 4],
        );
        // average: (400 + 600 + 100 + 25)/4 = 281.25
        assert!((Meter::Average.read(&f, &CTX) - 281.25).abs() < 1e-9);
        // paper (w ∝ d): (400 + 600 + 200 + 100)/8 = 162.5
        assert!((Meter::PaperDwam.read(&f, &CTX) - 162.5).abs() < 1e-9);
        // near (w ∝ 1/d²): (400 + 600 + 25 + 25/16)/(1 + 1 + 1/4 + 1/16) = 1026.5625/2.3125
        assert!((Meter::NearDwam.read(&f, &CTX) - 1026.5625 / 2.3125).abs() < 1e-9);
        // centre-weighted: all four pixels are equidistant from the centre: the average
        assert!((Meter::CenterWeighted.read(&f, &CTX) - 281.25).abs() < 1e-9);
        // saturation-aware: near scene = depth ≤ 1.3 m (pixels 0, 1); q95 = 600;
        // reading = 600 · 500 / (0.8 · 2000)
        assert!((Meter::SaturationAware.read(&f, &CTX) - 600.0 * 500.0 / 1600.0).abs() < 1e-9);
    }

    #[test]
    fn saturation_aware_ignores_far_saturation_and_guards_the_near_scene() {
        use PixelStatus::*;
        // 2 × 2: near pixels (1 m) in the left column; the saturated pixel 3 sits right of near
        // pixel 2, so it counts as near: 1 of 3 near pixels saturated > 1 % → power down
        let f = frame(
            [1.0, 2.0, 1.0, f32::NAN],
            [300.0, 100.0, 300.0, 2.0],
            [Valid, Valid, Valid, Saturated],
        );
        assert_eq!(Meter::SaturationAware.read(&f, &CTX), 1000.0);
        let f = frame(
            [1.0, 2.0, 1.0, 2.0],
            [300.0, 100.0, 300.0, 100.0],
            [Valid; 4],
        );
        assert!((Meter::SaturationAware.read(&f, &CTX) - 300.0 * 500.0 / 1600.0).abs() < 1e-9);
        // a wider frame: the saturated pixel is far from the near ones and is ignored
        let g = Frame {
            width: 4,
            height: 1,
            depth: vec![1.0, 1.0, 2.0, f32::NAN],
            amplitude: vec![800.0, 800.0, 100.0, 3.0],
            status: vec![Valid, Valid, Valid, Saturated],
        };
        assert!((Meter::SaturationAware.read(&g, &CTX) - 800.0 * 500.0 / 1600.0).abs() < 1e-9);
        // everything saturated: power down
        let f = frame([f32::NAN; 4], [2047.0; 4], [Saturated; 4]);
        assert_eq!(Meter::SaturationAware.read(&f, &CTX), 1000.0);
        // the average counts the (low) amplitude of saturated pixels
        let f = frame(
            [1.0, 1.0, f32::NAN, 1.0],
            [300.0, 300.0, 20.0, 300.0],
            [Valid, Valid, Saturated, Valid],
        );
        assert!((Meter::Average.read(&f, &CTX) - 230.0).abs() < 1e-9);
    }
}
