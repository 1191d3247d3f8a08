//! Berman et al.'s haze-lines for underwater images (Berman, Levy, Avidan & Treibitz 2020,
//! *Underwater single image color restoration using haze-lines and a new quantitative
//! dataset*, arXiv 1811.01343), reimplemented from the paper.
//!
//! Per channel `I_c − B_c = t_c (J_c − B_c)` with `t_c = t_B^{β_c/β_B}`: the channels'
//! transmissions are powers of the blue one, with exponents fixed by the water type. Raising
//! each channel's `|I_c − B_c|` to `β_B/β_c` makes the three transmissions equal, so pixels of
//! one colour `J` at different distances lie on a line through the origin (a *haze-line*):
//! their radius is `t_B·‖J̃‖`. The pixels are clustered by direction (the nearest of
//! [`HazeLinesParams::points`] points spread evenly on the sphere, Fibonacci lattice, found by
//! a lookup table over the sphere's angles); in each cluster the farthest pixel is taken as
//! haze-free, `t̃_B = r / r_max`, bounded below by `J ≥ 0` (`t_c ≥ 1 − I_c/B_c` for every
//! channel). The map is refined by the guided filter (the paper regularises by weighted least
//! squares; the issue asks for the guided filter), turned into the three `t_c`, and the image
//! recovered. This is done for every Jerlov water type; the result that best satisfies the
//! gray-world assumption (the smallest spread of the channels' means) is kept, as in the paper.
//!
//! The background light comes from He's rule ([`crate::dcp::estimate_background`]) unless
//! one is given: the paper finds it from the largest smooth region; both pick the brightest
//! haze-only area.

use core_math::validate::ParamGuard;

use crate::dcp::{DcpParams, dark_channel, estimate_background, recover_with, refine};
use crate::error::Error;
use crate::formation::{JERLOV, Water};
use crate::planes::Rgb;
use crate::wb::{WhiteBalance, illuminant};

/// Parameters (defaults in [`HazeLinesParams::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct HazeLinesParams {
    /// Points on the sphere (500, as in the paper).
    pub points: usize,
    /// Patch radius for the background light, guided filter and `t0` (the DCP defaults).
    pub dcp: DcpParams,
    /// Water types tried: the Jerlov classes (all ten).
    pub waters: &'static [Water],
    /// The water type is chosen on the image subsampled by this factor (4; 1 = full size).
    pub choose_scale: usize,
}

impl Default for HazeLinesParams {
    fn default() -> Self {
        Self {
            points: 500,
            dcp: DcpParams::default(),
            waters: &JERLOV,
            choose_scale: 4,
        }
    }
}

/// The result.
#[derive(Debug, Clone)]
pub struct HazeLinesResult {
    /// The restored image (clamped to [0, 1]).
    pub image: Rgb,
    /// Background light.
    pub background: [f32; 3],
    /// The water type chosen.
    pub water: &'static str,
    /// Blue transmission before refinement.
    pub raw_transmission: Vec<f32>,
    /// After refinement.
    pub transmission: Vec<f32>,
}

/// `n` points spread evenly on the unit sphere (Fibonacci lattice).
pub fn sphere_points(n: usize) -> Vec<[f32; 3]> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            [(r * a.cos()) as f32, (r * a.sin()) as f32, z as f32]
        })
        .collect()
}

/// Nearest sphere point by direction, through a table over (polar angle, azimuth).
#[derive(Clone)]
struct Directions {
    table: Vec<u16>,
    rows: usize,
    cols: usize,
}

impl Directions {
    fn new(points: &[[f32; 3]]) -> Self {
        // cells about a third of the points' spacing: 4π/n steradians each
        let spacing = (4.0 * std::f32::consts::PI / points.len() as f32).sqrt();
        let rows = ((std::f32::consts::PI / spacing) * 3.0).ceil() as usize;
        let cols = 2 * rows;
        let mut table = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            let th = (i as f32 + 0.5) / rows as f32 * std::f32::consts::PI;
            for j in 0..cols {
                let ph = (j as f32 + 0.5) / cols as f32 * 2.0 * std::f32::consts::PI
                    - std::f32::consts::PI;
                let d = [th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()];
                let best = points
                    .iter()
                    .enumerate()
                    .max_by(|a, b| {
                        let s = |p: &[f32; 3]| p[0] * d[0] + p[1] * d[1] + p[2] * d[2];
                        s(a.1).total_cmp(&s(b.1))
                    })
                    .map_or(0, |(k, _)| k);
                table.push(best as u16);
            }
        }
        Self { table, rows, cols }
    }

    fn of(&self, v: [f32; 3], r: f32) -> usize {
        let th = (v[2] / r).clamp(-1.0, 1.0).acos();
        let ph = v[1].atan2(v[0]);
        let i = ((th / std::f32::consts::PI * self.rows as f32) as usize).min(self.rows - 1);
        let j = (((ph + std::f32::consts::PI) / (2.0 * std::f32::consts::PI) * self.cols as f32)
            as usize)
            .min(self.cols - 1);
        self.table[i * self.cols + j] as usize
    }
}

/// `β_B / β_c` for R, G, B of a water type (`β = −ln N`).
pub fn exponents(w: &Water) -> [f32; 3] {
    let b = w.n.map(|n| -n.max(1e-6).ln());
    [b[2] / b[0], b[2] / b[1], 1.0]
}

/// The raw blue transmission by haze-lines for one water type.
fn raw_transmission(
    img: &Rgb,
    background: [f32; 3],
    w: &Water,
    dirs: &Directions,
    n: usize,
) -> Vec<f32> {
    let e = exponents(w);
    let len = img.len();
    let mut radius = vec![0f32; len];
    let mut label = vec![0u32; len];
    let mut rmax = vec![0f32; n];
    for i in 0..len {
        let mut v = [0f32; 3];
        for c in 0..3 {
            let d = img.c[c][i] - background[c];
            v[c] = d.signum() * d.abs().powf(e[c]);
        }
        let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        radius[i] = r;
        if r > 1e-6 {
            let k = dirs.of(v, r);
            label[i] = k as u32;
            rmax[k] = rmax[k].max(r);
        } else {
            label[i] = u32::MAX;
        }
    }
    (0..len)
        .map(|i| {
            let t = if label[i] == u32::MAX {
                0.0
            } else {
                let m = rmax[label[i] as usize];
                if m > 0.0 { radius[i] / m } else { 1.0 }
            };
            // J ≥ 0: t_c ≥ 1 − I_c/B_c, i.e. t_B ≥ (1 − I_c/B_c)^{β_B/β_c}
            let lb = (0..3)
                .map(|c| {
                    let b = background[c].max(1e-3);
                    (1.0 - img.c[c][i] / b).max(0.0).powf(e[c])
                })
                .fold(0.0, f32::max);
            t.max(lb).clamp(0.0, 1.0)
        })
        .collect()
}

/// Refines the blue transmission, forms `t_c = t_B^{β_c/β_B}`, recovers (clamped to [0, 1]).
/// Returns the image and the refined blue transmission.
pub fn restore(
    img: &Rgb,
    raw: &[f32],
    background: [f32; 3],
    w: &Water,
    p: &DcpParams,
) -> Result<(Rgb, Vec<f32>), Error> {
    let t = refine(img, raw, p)?;
    let e = exponents(w);
    let tc = |c: usize, tb: f32| tb.clamp(p.t0, 1.0).powf(1.0 / e[c]).max(p.t0);
    let out = recover_with(img, [&t, &t, &t], background, tc, true);
    Ok((out, t))
}

/// The spread of the channels' means (gray world: 0).
fn gray_world_spread(img: &Rgb) -> f64 {
    let m = illuminant(img, WhiteBalance::GrayWorld).map(f64::from);
    let mean = (m[0] + m[1] + m[2]) / 3.0;
    m.iter().map(|x| (x - mean).powi(2)).sum::<f64>().sqrt()
}

impl ParamGuard for HazeLinesParams {
    type Checked = HazeLines;
    type Error = Error;
    /// The ranges (`points` 10-65535, at least one water type, `choose_scale` ≥ 1, the DCP
    /// parameters'; the image's size is checked against the patch per image), then the
    /// sphere's lookup table is built.
    fn check(self) -> Result<HazeLines, Error> {
        if self.points < 10 || self.points > u16::MAX as usize {
            return Err(Error::InvalidParameter {
                name: "points",
                value: self.points as f64,
                reason: "must be 10-65535",
            });
        }
        if self.waters.is_empty() {
            return Err(Error::InvalidParameter {
                name: "waters",
                value: 0.0,
                reason: "need at least one water type",
            });
        }
        if self.choose_scale == 0 {
            return Err(Error::InvalidParameter {
                name: "choose_scale",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        self.dcp.check()?;
        Ok(HazeLines {
            dirs: Directions::new(&sphere_points(self.points)),
            params: self,
        })
    }
}

/// Validated [`HazeLinesParams`] with the sphere's points and their lookup table: only
/// [`ParamGuard::check`] makes one. Build it once and run it on many images.
#[derive(Clone)]
pub struct HazeLines {
    dirs: Directions,
    params: HazeLinesParams,
}

impl std::fmt::Debug for HazeLines {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HazeLines")
            .field("params", &self.params)
            .finish_non_exhaustive()
    }
}

impl HazeLines {
    /// The parameters.
    pub fn params(&self) -> &HazeLinesParams {
        &self.params
    }

    /// The raw blue transmission for water type `w` (haze-lines, bounded below by `J ≥ 0`).
    pub fn transmission(&self, img: &Rgb, background: [f32; 3], w: &Water) -> Vec<f32> {
        raw_transmission(img, background, w, &self.dirs, self.params.points)
    }

    /// The water type among the parameters' `waters` whose restoration best satisfies gray
    /// world, judged on the image subsampled by `choose_scale`.
    pub fn choose_water(&self, img: &Rgb, background: [f32; 3]) -> Result<&'static Water, Error> {
        let p = &self.params;
        let small = img.downsample(p.choose_scale);
        let sp = DcpParams {
            guided_radius: (p.dcp.guided_radius / p.choose_scale).max(1),
            guided_scale: 1,
            ..p.dcp
        };
        let mut best = (f64::INFINITY, &p.waters[0]);
        for w in p.waters {
            let raw = self.transmission(&small, background, w);
            let (out, _) = restore(&small, &raw, background, w, &sp)?;
            let s = gray_world_spread(&out);
            if s < best.0 {
                best = (s, w);
            }
        }
        Ok(best.1)
    }

    /// Haze-lines with a given background light.
    pub fn enhance_with(&self, img: &Rgb, background: [f32; 3]) -> Result<HazeLinesResult, Error> {
        let dcp = &self.params.dcp;
        dcp.fits(img)?;
        let w = self.choose_water(img, background)?;
        let raw = self.transmission(img, background, w);
        let (image, t) = restore(img, &raw, background, w, dcp)?;
        Ok(HazeLinesResult {
            image,
            background,
            water: w.name,
            raw_transmission: raw,
            transmission: t,
        })
    }

    /// Haze-lines with He's background light.
    pub fn enhance(&self, img: &Rgb) -> Result<HazeLinesResult, Error> {
        let dcp = &self.params.dcp;
        dcp.fits(img)?;
        let dark = dark_channel(img, &[0, 1, 2], dcp.patch_radius);
        self.enhance_with(img, estimate_background(img, &dark))
    }
}

/// Haze-lines with a given background light (checks `p` and builds the table: for many
/// images, check once and call [`HazeLines::enhance_with`]).
pub fn hazelines_with(
    img: &Rgb,
    background: [f32; 3],
    p: &HazeLinesParams,
) -> Result<HazeLinesResult, Error> {
    p.check()?.enhance_with(img, background)
}

/// Haze-lines with He's background light (checks `p` and builds the table: for many images,
/// check once and call [`HazeLines::enhance`]).
pub fn hazelines(img: &Rgb, p: &HazeLinesParams) -> Result<HazeLinesResult, Error> {
    p.check()?.enhance(img)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::{render, water};

    #[test]
    fn sphere_points_are_unit_and_the_table_finds_the_nearest() {
        let pts = sphere_points(500);
        assert!(
            pts.iter()
                .all(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs() < 1e-5)
        );
        let dirs = Directions::new(&pts);
        // random directions: the table's answer is the nearest point or within a cell of it
        let mut rng = core_math::rng::SplitMix64::new(3);
        let mut exact = 0;
        for _ in 0..2000 {
            let v = [
                rng.uniform() as f32 * 2.0 - 1.0,
                rng.uniform() as f32 * 2.0 - 1.0,
                rng.uniform() as f32 * 2.0 - 1.0,
            ];
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let dot = |p: &[f32; 3]| (p[0] * v[0] + p[1] * v[1] + p[2] * v[2]) / r;
            let brute = (0..pts.len())
                .max_by(|&a, &b| dot(&pts[a]).total_cmp(&dot(&pts[b])))
                .unwrap();
            let got = dirs.of(v, r);
            if got == brute {
                exact += 1;
            }
            // never far: the chosen point is within 0.02 (cosine) of the best
            assert!(dot(&pts[brute]) - dot(&pts[got]) < 0.02);
        }
        assert!(exact > 1700, "{exact} of 2000 exact");
    }

    #[test]
    fn exponents_follow_the_attenuation_ratios() {
        let w = water("3C").unwrap();
        let e = exponents(&w);
        let b = w.n.map(|n| -n.ln());
        assert!((e[0] - b[2] / b[0]).abs() < 1e-6 && (e[1] - b[2] / b[1]).abs() < 1e-6);
        assert_eq!(e[2], 1.0);
    }

    /// On a render of a few colour patches at several depths, with the true background and
    /// the true water type, the haze-lines transmission is close to the truth.
    #[test]
    fn recovers_the_transmission_of_a_render() {
        let (w, h) = (96, 64);
        let mut clean = Rgb::filled(w, h, [0.0; 3]);
        let colours = [
            [0.8, 0.3, 0.2],
            [0.2, 0.7, 0.3],
            [0.6, 0.6, 0.7],
            [0.9, 0.8, 0.2],
        ];
        let mut depth = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let k = (x / 24) % 4;
                for (plane, v) in clean.c.iter_mut().zip(colours[k]) {
                    plane[y * w + x] = v;
                }
                depth[y * w + x] = 1.0 + 6.0 * y as f32 / h as f32;
            }
        }
        let ww = water("II").unwrap();
        let (hazy, medium) = render(&clean, &depth, &ww, 2.0).unwrap();
        let pts = sphere_points(500);
        let dirs = Directions::new(&pts);
        let raw = raw_transmission(&hazy, medium.background, &ww, &dirs, 500);
        // each column's nearest row (depth 1 m) is its haze line's farthest point: t there is 1
        // by construction, and t elsewhere is the ratio to it
        let tb = &medium.transmission[2];
        let mut err = 0f64;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let want = tb[i] / tb[x];
                err += f64::from((raw[i] - want).abs());
            }
        }
        let mean = err / (w * h) as f64;
        assert!(mean < 0.03, "mean |t − t_true/t_nearest| = {mean}");
    }

    #[test]
    fn chooses_a_water_type_and_improves_a_render() {
        let (w, h) = (120, 90);
        let mut clean = Rgb::filled(w, h, [0.0; 3]);
        let mut depth = vec![0f32; w * h];
        let mut rng = core_math::rng::SplitMix64::new(5);
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let blob = ((x / 10) * 7 + (y / 10) * 13) % 9;
                for c in 0..3 {
                    clean.c[c][i] =
                        (0.15 + 0.08 * ((blob + 3 * c) % 9) as f32 + 0.02 * rng.uniform() as f32)
                            .min(1.0);
                }
                depth[i] = 2.0 + 6.0 * y as f32 / h as f32;
            }
        }
        let (hazy, medium) = render(&clean, &depth, &water("3C").unwrap(), 2.0).unwrap();
        let p = HazeLinesParams {
            dcp: DcpParams {
                guided_radius: 8,
                ..DcpParams::default()
            },
            choose_scale: 2,
            ..HazeLinesParams::default()
        };
        let r = hazelines_with(&hazy, medium.background, &p).unwrap();
        assert!(JERLOV.iter().any(|x| x.name == r.water));
        let err = |a: &Rgb| -> f64 {
            a.c.iter()
                .zip(&clean.c)
                .flat_map(|(p, q)| p.iter().zip(q))
                .map(|(x, y)| f64::from((x - y).powi(2)))
                .sum::<f64>()
        };
        assert!(
            err(&r.image) < err(&hazy),
            "restored {} vs hazy {}",
            err(&r.image),
            err(&hazy)
        );
    }

    /// Every out-of-range parameter is refused by name, before any table is built or image
    /// read; a checked `HazeLines` run twice equals the free function.
    #[test]
    fn bad_parameters_are_refused_by_name_and_a_checked_one_is_reusable() {
        let named = |p: HazeLinesParams| match p.check() {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("{p:?}: {other:?}"),
        };
        let d = HazeLinesParams::default();
        assert_eq!(named(HazeLinesParams { points: 9, ..d }), "points");
        assert_eq!(
            named(HazeLinesParams {
                points: 65_536,
                ..d
            }),
            "points"
        );
        assert_eq!(named(HazeLinesParams { waters: &[], ..d }), "waters");
        assert_eq!(
            named(HazeLinesParams {
                choose_scale: 0,
                ..d
            }),
            "choose_scale"
        );
        let dcp = DcpParams {
            t0: 0.0,
            ..DcpParams::default()
        };
        assert_eq!(named(HazeLinesParams { dcp, ..d }), "t0");
        let (w, h) = (40, 30);
        let mut clean = Rgb::filled(w, h, [0.0; 3]);
        for (i, v) in clean.c[1].iter_mut().enumerate() {
            *v = 0.2 + 0.6 * ((i * 7) % 11) as f32 / 11.0;
        }
        let (hazy, _) = render(&clean, &vec![3.0; w * h], &water("II").unwrap(), 2.0).unwrap();
        let lines = d.check().unwrap();
        let (a, b) = (lines.enhance(&hazy).unwrap(), lines.enhance(&hazy).unwrap());
        let c = hazelines(&hazy, &d).unwrap();
        assert_eq!((a.image.c, a.water), (c.image.c.clone(), c.water));
        assert_eq!(b.image.c, c.image.c);
        // the image's size against the patch, per image
        let tiny = Rgb::filled(3, 3, [0.5; 3]);
        assert!(matches!(lines.enhance(&tiny), Err(Error::TooSmall { .. })));
    }
}
