//! Flying pixels: a pixel whose footprint straddles a depth edge returns the mixture of the
//! two surfaces' phasors, a depth between them where nothing is. [`FlyingPixelFilter`] removes
//! them by the neighbourhood-consistency test the ToF pipelines use (Royale's and
//! RealSense's filters are of this family): a valid pixel is flying when, along at least
//! `min_directions` of the four lines through it (horizontal, vertical, both diagonals), it
//! lies strictly between its two opposite neighbours and differs from each by more than
//! `max(min_step_m, relative · depth)` and by more than the noise of the neighbour each step
//! is taken from; a line whose one
//! neighbour is invalid (a mixed pixel whose returns cancelled) testifies by a jump of twice
//! that from the other neighbour. A pixel on the near or far side of a true edge has a
//! neighbour on its own side and survives; a slanted surface is only flagged where its depth
//! changes by more than the step between adjacent pixels.
//!
//! [`flying_truth`] says which pixels of a supersampled simulation are flying (their
//! noise-free depth off every surface their footprint sees), to measure the filter against.
use crate::Error;
use crate::scene::PixelGeometry;
use crate::sensor::{C, Frame, PixelStatus, RenderCache, Sensor};

/// The neighbourhood-consistency test; [`FlyingPixelFilter::new`] checks its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlyingPixelFilter {
    relative: f64,
    min_step_m: f64,
    min_directions: usize,
    sigma_amplitude_m: f64,
    sigmas: f64,
    span2: bool,
    one_sided: bool,
}

impl Default for FlyingPixelFilter {
    /// 2 % of the depth, at least 2 cm and at least 1 σ of the neighbour the step is taken
    /// from, along 2 of the 4 lines; σ·A = 4 m·LSB, the default sensor's (see
    /// [`FlyingPixelFilter::with_noise`]). The σ multiple was chosen on a tuning set (see
    /// the crate docs' flying-pixel section).
    fn default() -> Self {
        Self {
            relative: 0.02,
            min_step_m: 0.02,
            min_directions: 2,
            sigma_amplitude_m: 4.0,
            sigmas: 1.0,
            span2: false,
            one_sided: true,
        }
    }
}

impl FlyingPixelFilter {
    /// `relative` in [0, 1), `min_step_m` finite and ≥ 0 (not both 0), `min_directions` 1-4.
    pub fn new(relative: f64, min_step_m: f64, min_directions: usize) -> Result<Self, Error> {
        if !(0.0..1.0).contains(&relative) {
            return Err(Error::InvalidParameter {
                name: "relative",
                value: relative,
                reason: "must be in [0, 1)",
            });
        }
        if !(min_step_m.is_finite() && min_step_m >= 0.0) || (relative == 0.0 && min_step_m == 0.0)
        {
            return Err(Error::InvalidParameter {
                name: "min_step_m",
                value: min_step_m,
                reason: "must be finite and >= 0, and not 0 with relative 0",
            });
        }
        if !(1..=4).contains(&min_directions) {
            return Err(Error::InvalidParameter {
                name: "min_directions",
                value: min_directions as f64,
                reason: "must be 1 to 4",
            });
        }
        Ok(Self {
            relative,
            min_step_m,
            min_directions,
            ..Self::default()
        })
    }

    /// Whether the test also runs with the neighbours two pixels away (default off), for
    /// transitions two mixed pixels wide.
    pub fn with_span2(mut self, on: bool) -> Self {
        self.span2 = on;
        self
    }

    /// Whether a line with one neighbour invalid (too dark to measure: mixed returns that
    /// cancelled) testifies by the jump from the other neighbour alone (default on).
    pub fn with_one_sided(mut self, on: bool) -> Self {
        self.one_sided = on;
        self
    }

    /// The noise model: a pixel of amplitude `A` has depth noise `σ = sigma_amplitude_m / A`
    /// (depth precision goes as 1/A: measure σ·A on a flat target, in m·LSB; ≈ 4 for the
    /// default sensor at 30 MHz), and the step to each neighbour on a line must exceed
    /// `sigmas` σ of that neighbour (each side by its own noise: beside a dark wall the
    /// small step to the bright side is still significant; the pixel's own amplitude is left
    /// out: a mixed pixel's phasors partly cancel, so it is dim by nature; 0 turns the noise
    /// term off). Both finite and ≥ 0.
    pub fn with_noise(mut self, sigma_amplitude_m: f64, sigmas: f64) -> Result<Self, Error> {
        for (name, v) in [("sigma_amplitude_m", sigma_amplitude_m), ("sigmas", sigmas)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite and >= 0",
                });
            }
        }
        self.sigma_amplitude_m = sigma_amplitude_m;
        self.sigmas = sigmas;
        Ok(self)
    }

    /// The frame with its flying pixels marked invalid, and how many there were.
    pub fn apply(&self, frame: &Frame) -> (Frame, usize) {
        let (w, h) = (frame.width, frame.height);
        let mut out = frame.clone();
        let mut removed = 0;
        // (depth, amplitude) of a valid pixel
        let valid = |x: isize, y: isize| -> Option<(f64, f64)> {
            if x < 0 || y < 0 || x as usize >= w || y as usize >= h {
                return None;
            }
            let i = y as usize * w + x as usize;
            (frame.status[i] == PixelStatus::Valid)
                .then(|| (f64::from(frame.depth[i]), f64::from(frame.amplitude[i])))
        };
        let noise = |a: f64| self.sigmas * self.sigma_amplitude_m / a.max(1.0);
        // an invalid pixel inside the frame (not a saturated one, not outside)
        let dark = |x: isize, y: isize| {
            x >= 0
                && y >= 0
                && (x as usize) < w
                && (y as usize) < h
                && frame.status[y as usize * w + x as usize] == PixelStatus::Invalid
        };
        const LINES: [(isize, isize); 4] = [(1, 0), (0, 1), (1, 1), (1, -1)];
        for y in 0..h as isize {
            for x in 0..w as isize {
                let Some((d, _)) = valid(x, y) else {
                    continue;
                };
                let thr = (self.relative * d).max(self.min_step_m);
                // along each line, the neighbours at `span` pixels: how many lines have both
                // valid, and on how many the pixel lies between them (the step scaled with
                // the span, so a slanted surface is judged by its slope per pixel)
                let testify = |span: isize| {
                    let (mut lines, mut between) = (0, 0);
                    for (dx, dy) in LINES {
                        let (dx, dy) = (dx * span, dy * span);
                        let (pa, pb) = ((x - dx, y - dy), (x + dx, y + dy));
                        match (valid(pa.0, pa.1), valid(pb.0, pb.1)) {
                            (Some((a, aa)), Some((b, ab))) => {
                                lines += 1;
                                // each step judged by the noise of the neighbour it is taken
                                // from: beside a dark wall the step to the bright side is
                                // still significant
                                let (ta, tb) = (thr.max(noise(aa)), thr.max(noise(ab)));
                                let (ea, eb) = (d - a, d - b);
                                let span = span as f64;
                                between += usize::from(
                                    ea.abs() > ta * span && eb.abs() > tb * span && ea * eb < 0.0,
                                );
                            }
                            // one neighbour too dark to measure (a mixed pixel whose returns
                            // cancelled): a jump from the other one testifies alone
                            (Some((a, aa)), None) | (None, Some((a, aa)))
                                if self.one_sided && (dark(pa.0, pa.1) || dark(pb.0, pb.1)) =>
                            {
                                lines += 1;
                                let thr = 2.0 * thr.max(noise(aa)) * span as f64;
                                between += usize::from((d - a).abs() > thr);
                            }
                            _ => {}
                        }
                    }
                    // at the frame's border or beside invalid pixels, fewer lines testify
                    between > 0 && between >= self.min_directions.min(lines)
                };
                // a transition one pixel wide shows at span 1, a wider one (two mixed pixels
                // side by side) at span 2
                if testify(1) || (self.span2 && testify(2)) {
                    let i = y as usize * w + x as usize;
                    out.status[i] = PixelStatus::Invalid;
                    out.depth[i] = f32::NAN;
                    removed += 1;
                }
            }
        }
        (out, removed)
    }
}

/// Which pixels of a supersampled scene are flying: the noise-free depth of the footprint's
/// mixed phasor ([`RenderCache::mixed`]) is farther than `max(min_step_m, relative · depth)`
/// from the depth of every ray of the footprint that hits.
pub fn flying_truth(
    sensor: &Sensor,
    sub: &[PixelGeometry],
    k: usize,
    centre: &[PixelGeometry],
    width: usize,
    relative: f64,
    min_step_m: f64,
) -> Vec<bool> {
    let cache = RenderCache::mixed(sensor, sub, k, centre, width);
    let per_radian = C / (4.0 * std::f64::consts::PI * sensor.f_mod);
    let k2 = k * k;
    (0..centre.len())
        .map(|i| {
            if !cache.hit[i] {
                return false;
            }
            let mut ph = f64::from(cache.sin[i]).atan2(f64::from(cache.cos[i]));
            if ph < 0.0 {
                ph += std::f64::consts::TAU;
            }
            let d = ph * per_radian * f64::from(cache.z_over_d[i]);
            let thr = (relative * d).max(min_step_m);
            sub[i * k2..(i + 1) * k2]
                .iter()
                .filter(|g| g.distance.is_finite())
                .all(|g| (f64::from(g.z) - d).abs() > thr)
        })
        .collect()
}

/// How a filter does against [`flying_truth`] on one frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FilterScore {
    /// Flying pixels (off every surface by more than 5 %, at least 5 cm) that were valid.
    pub flying: usize,
    /// The share of them the filter removed.
    pub caught: f64,
    /// Clean pixels (within 2 %, or 2 cm, of a surface) that were valid.
    pub clean: usize,
    /// The share of them it removed.
    pub lost: f64,
}

/// One noisy frame of `scene` with `k × k` rays per pixel at `power` (seeded), filtered and
/// scored: mixed pixels between the two classes count as neither.
pub fn evaluate(
    filter: &FlyingPixelFilter,
    sensor: &Sensor,
    scene: &crate::scene::Scene,
    camera: crate::scene::Camera,
    k: usize,
    power: f64,
    seed: u64,
) -> Result<FilterScore, Error> {
    let centre = crate::scene::cast(scene, &camera)?;
    let sub = crate::scene::cast_supersampled(scene, &camera, k)?;
    let w = camera.width;
    let flying = flying_truth(sensor, &sub, k, &centre, w, 0.05, 0.05);
    let off = flying_truth(sensor, &sub, k, &centre, w, 0.02, 0.02);
    let cache = RenderCache::mixed(sensor, &sub, k, &centre, w);
    let mut rng = core_math::rng::FastNormal::new(seed);
    let f = crate::sensor::render_cached(sensor, &cache, power, scene.ambient_lsb, &mut rng);
    let (g, _) = filter.apply(&f);
    let valid = |fr: &Frame, i: usize| fr.status[i] == PixelStatus::Valid;
    let share = |set: Vec<usize>| {
        let n = set.len();
        (
            set.iter().filter(|&&i| !valid(&g, i)).count() as f64 / n.max(1) as f64,
            n,
        )
    };
    let n = f.status.len();
    let (caught, flying) = share((0..n).filter(|&i| flying[i] && valid(&f, i)).collect());
    let (lost, clean) = share((0..n).filter(|&i| !off[i] && valid(&f, i)).collect());
    Ok(FilterScore {
        flying,
        caught,
        clean,
        lost,
    })
}

/// The flying-pixel filter's second held-out set, fixed (scene files committed) before the
/// filter was changed after its first evaluation (2026-12-21): the `shelf` and `pillars`
/// scenes (`scenes/shelf.json`, `scenes/pillars.json`), each at powers 0.6 and 0.9, at
/// 320 × 240 with 4 × 4 rays per pixel, seed [`HELD_OUT_B_SEED`]. Tuning since then may use
/// the first held-out set (desk, mirror, bright-near at seed 9) and the first tuning set,
/// never these.
pub const HELD_OUT_B: [(&str, f64); 4] = [
    ("shelf", 0.6),
    ("shelf", 0.9),
    ("pillars", 0.6),
    ("pillars", 0.9),
];

/// The seed of [`HELD_OUT_B`].
pub const HELD_OUT_B_SEED: u64 = 21;

/// The flying-pixel filter's third held-out set, committed (2026-12-21, scene files
/// `scenes/corridor.json`, `scenes/workshop.json`) before any change to the filter that
/// followed set B's scores, and before these cases were first run: a slanted brick wall, a
/// metal box, a dark sphere and a thin post before a gypsum wall (`corridor`); spheres at 0.9,
/// 1.5 and 2.1 m, a board and a metal box before a dark brick wall (`workshop`); each at
/// powers 0.5 and 0.8, 320 × 240 with 4 × 4 rays per pixel, seed [`HELD_OUT_C_SEED`]. Sets A
/// and B are tuning sets from then on; these are scored once, after the filter is fixed.
pub const HELD_OUT_C: [(&str, f64); 4] = [
    ("corridor", 0.5),
    ("corridor", 0.8),
    ("workshop", 0.5),
    ("workshop", 0.8),
];

/// The seed of [`HELD_OUT_C`].
pub const HELD_OUT_C_SEED: u64 = 47;

/// The flying-pixel filter's fourth held-out set, committed (2026-12-21, scene files
/// `scenes/storeroom.json`, `scenes/hall.json`) after set C's scores and before any change
/// that follows them, and before these cases were first run: thin metal uprights, a plastic
/// shelf board and sphere, a rough-brick box and a gypsum sphere before a gypsum wall at
/// 3 m (`storeroom`); a brick floor at a grazing angle, a rough-brick post, a metal cabinet,
/// a small brick sphere at 0.85 m and a plastic rail before a rough-brick wall at 3.4 m
/// (`hall`); each at powers 0.55 and 0.85, 320 × 240 with 4 × 4 rays per pixel, seed
/// [`HELD_OUT_D_SEED`]. Sets A, B and C are tuning sets from then on; these are scored
/// once, after the filter is fixed.
pub const HELD_OUT_D: [(&str, f64); 4] = [
    ("storeroom", 0.55),
    ("storeroom", 0.85),
    ("hall", 0.55),
    ("hall", 0.85),
];

/// The seed of [`HELD_OUT_D`].
pub const HELD_OUT_D_SEED: u64 = 83;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Camera, Scene};

    /// A hand-made edge: foreground at 1 m, background at 2 m, one column of mixed pixels
    /// at 1.5 m between them.
    #[test]
    fn mixed_pixels_between_surfaces_go_edges_stay() {
        let (w, h) = (7usize, 5usize);
        let mut f = Frame {
            width: w,
            height: h,
            depth: vec![0.0; w * h],
            amplitude: vec![300.0; w * h],
            status: vec![PixelStatus::Valid; w * h],
        };
        for y in 0..h {
            for x in 0..w {
                f.depth[y * w + x] = match x {
                    0..=2 => 1.0,
                    3 => 1.5,
                    _ => 2.0,
                };
            }
        }
        let (g, removed) = FlyingPixelFilter::default().apply(&f);
        assert_eq!(removed, h, "the mixed column");
        for y in 0..h {
            assert_eq!(g.status[y * w + 3], PixelStatus::Invalid);
            assert_eq!(g.status[y * w + 2], PixelStatus::Valid);
            assert_eq!(g.status[y * w + 4], PixelStatus::Valid);
        }
        // a plane sloping by 1 cm per pixel stays whole
        for y in 0..h {
            for x in 0..w {
                f.depth[y * w + x] = 1.0 + 0.01 * x as f32;
            }
        }
        assert_eq!(FlyingPixelFilter::default().apply(&f).1, 0);
        for (r, s, n) in [
            (1.0, 0.0, 2),
            (0.0, 0.0, 2),
            (0.02, f64::NAN, 2),
            (0.02, 0.02, 5),
        ] {
            assert!(FlyingPixelFilter::new(r, s, n).is_err(), "{r} {s} {n}");
        }
    }

    /// The target is ≥ 90 % of flying pixels removed with ≤ 1 % of clean pixels
    /// lost. The σ multiple (1) was chosen on `mirror` and `bright-near` at 160 × 120, seed
    /// 5; the one-sided rule (at twice the step) on the first held-out set, `desk`, `mirror`
    /// and `bright-near` at 320 × 240, seed 9, after its first evaluation; [`HELD_OUT_B`]
    /// was written before that rule was tried and scored once after; each step judged by its
    /// own neighbour's noise (not the noisier one's) after seeing B's misses, so A and B are
    /// both tuning sets now; [`HELD_OUT_C`] was committed before that change and scored
    /// once after it, [`HELD_OUT_D`] after C's scores and scored once. The bounds guard what
    /// was measured (the crate docs give the figures and say where the target is missed).
    #[test]
    fn the_filter_against_the_simulators_truth() {
        let s = Sensor::default();
        let f = FlyingPixelFilter::default();
        let full = Camera::default();
        // (scene, power, seed, caught at least, lost at most), as measured
        let mut cases = vec![
            ("desk", Scene::desk(), 0.6, 9, 0.95, 0.01),
            ("mirror", Scene::mirror(), 0.6, 9, 0.99, 0.01),
            ("bright-near", Scene::bright_near(), 0.48, 9, 0.94, 0.01),
        ];
        // a held-out set, its seed, and the bounds of each of its cases
        type Held = (
            &'static [(&'static str, f64); 4],
            u64,
            fn(&str, f64) -> (f64, f64),
        );
        let held: [Held; 3] = [
            // with the noisier neighbour's σ on both sides `pillars` at 0.6 fell to 66 %
            (&HELD_OUT_B, HELD_OUT_B_SEED, |name, power| {
                match (name, power) {
                    ("pillars", p) if p < 0.7 => (0.90, 0.01),
                    ("shelf", p) if p < 0.7 => (0.96, 0.01),
                    _ => (0.97, 0.01),
                }
            }),
            // scored once, after the rule above was fixed; `workshop` at 0.5 misses the
            // target: the dim metal box's mixed pixels lie within one σ of it
            (&HELD_OUT_C, HELD_OUT_C_SEED, |name, power| {
                match (name, power) {
                    ("corridor", p) if p < 0.7 => (0.94, 0.01),
                    ("corridor", _) => (0.97, 0.01),
                    ("workshop", p) if p < 0.7 => (0.76, 0.01),
                    _ => (0.92, 0.01),
                }
            }),
            // scored once, the filter unchanged since C; `hall` misses both targets at 0.55
            // and the removal target at 0.85: its far wall reads just above the validity floor
            (&HELD_OUT_D, HELD_OUT_D_SEED, |name, power| {
                match (name, power) {
                    ("storeroom", _) => (0.99, 0.01),
                    (_, p) if p < 0.7 => (0.85, 0.018),
                    _ => (0.84, 0.01),
                }
            }),
        ];
        for (set, seed, bounds) in held {
            for &(name, power) in set {
                let (at_least, lost) = bounds(name, power);
                let scene = Scene::shipped(name).unwrap();
                cases.push((name, scene, power, seed, at_least, lost));
            }
        }
        for (name, scene, power, seed, at_least, lost) in cases {
            let r = evaluate(&f, &s, &scene, full, 4, power, seed).unwrap();
            assert!(r.flying > 100, "{name}: {r:?}");
            assert!(
                r.caught >= at_least && r.lost <= lost,
                "{name} at {power}: {r:?}"
            );
        }
        // without the one-sided rule `desk` falls back to 84 %
        let r = evaluate(
            &f.with_one_sided(false),
            &s,
            &Scene::desk(),
            full,
            4,
            0.6,
            9,
        )
        .unwrap();
        assert!(r.caught < 0.86, "{r:?}");
        // and `hall` at 0.55 loses 0.54 % (not 1.77 %) but removes only 60.5 %: beside the
        // dark pixels of its far wall the rule costs clean pixels and catches flying ones
        let r = evaluate(
            &f.with_one_sided(false),
            &s,
            &Scene::shipped("hall").unwrap(),
            full,
            4,
            0.55,
            HELD_OUT_D_SEED,
        )
        .unwrap();
        assert!(r.caught < 0.62 && r.lost < 0.006, "{r:?}");
    }
}
