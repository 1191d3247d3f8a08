//! Our method beyond the paper: the paper's superpixel machinery with one transmission per
//! channel.
//!
//! The paper's pipeline (and DCP, UDCP) recovers all three channels with one transmission,
//! which cannot undo per-channel attenuation: red fades within metres, blue (or, in coastal
//! water, green) last. Here the paper's stages stay (SLIC, the bright/dark partition, the
//! background light from the brightest superpixel, the stepwise floor in the bright area, the
//! guided filter, white balance), but the transmission is the blue channel's, estimated by
//! haze-lines in the water type's attenuation space ([`crate::hazelines`]), and each channel is
//! recovered with its own `t_c = t_B^{β_c/β_B}`. The water type is chosen by gray world among
//! the Jerlov classes.

use core_math::validate::ParamGuard;

use crate::error::Error;
use crate::hazelines::{HazeLines, HazeLinesParams, restore};
use crate::paper::{Paper, PaperParams, regions_into, stepwise};
use crate::planes::Rgb;
use crate::slic::Segments;
use crate::wb::white_balance;

/// Parameters (defaults: the paper pipeline's and haze-lines' defaults).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct ImprovedParams {
    /// Superpixels, stepwise quantile, white balance, guided filter, `t0`.
    pub paper: PaperParams,
    /// Sphere points and water types.
    pub hazelines: HazeLinesParams,
}

/// The result and its maps.
#[derive(Debug, Clone)]
pub struct ImprovedResult {
    /// The enhanced image.
    pub image: Rgb,
    /// Superpixels.
    pub segments: Segments,
    /// Per pixel: in the bright area.
    pub bright: Vec<bool>,
    /// Background light.
    pub background: [f32; 3],
    /// The water type chosen.
    pub water: &'static str,
    /// Blue transmission by haze-lines, after the stepwise floor.
    pub raw_transmission: Vec<f32>,
    /// After refinement.
    pub transmission: Vec<f32>,
}

impl ParamGuard for ImprovedParams {
    type Checked = Improved;
    type Error = Error;
    /// The paper's parameters and haze-lines' (whose `dcp` is the paper's); the image's size
    /// is checked against the patch per image.
    fn check(self) -> Result<Improved, Error> {
        let lines = HazeLinesParams {
            dcp: self.paper.dcp,
            ..self.hazelines
        }
        .check()?;
        Ok(Improved {
            paper: self.paper.check()?,
            lines,
        })
    }
}

/// Validated [`ImprovedParams`], with haze-lines' table built: only [`ParamGuard::check`]
/// makes one. Build it once and run it on many images.
#[derive(Debug, Clone)]
pub struct Improved {
    paper: Paper,
    lines: HazeLines,
}

impl Improved {
    /// The paper's stages' parameters.
    pub fn paper(&self) -> &Paper {
        &self.paper
    }

    /// Haze-lines, with the paper's `dcp`.
    pub fn lines(&self) -> &HazeLines {
        &self.lines
    }

    /// The whole method on one image.
    pub fn enhance(&self, img: &Rgb) -> Result<ImprovedResult, Error> {
        let p = self.paper.params();
        p.dcp.fits(img)?;
        let (mut segments, mut bright) = (Segments::default(), Vec::new());
        let background = regions_into(
            img,
            p,
            &mut segments,
            &mut bright,
            &mut Vec::new(),
            &mut Vec::new(),
        )?
        .background;
        let water = self.lines.choose_water(img, background)?;
        let raw = stepwise(
            &self.lines.transmission(img, background, water),
            &bright,
            p.step_quantile,
        );
        let (mut image, transmission) = restore(img, &raw, background, water, &p.dcp)?;
        if let Some(m) = p.white_balance {
            image = white_balance(&image, m);
        }
        Ok(ImprovedResult {
            image,
            segments,
            bright,
            background,
            water: water.name,
            raw_transmission: raw,
            transmission,
        })
    }
}

/// The whole method (checks `p` and builds haze-lines' table: for many images, check once
/// and call [`Improved::enhance`]).
pub fn enhance(img: &Rgb, p: &ImprovedParams) -> Result<ImprovedResult, Error> {
    p.check()?.enhance(img)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::{render, water};

    /// A bad value in either part is refused by name; haze-lines runs with the paper's `dcp`
    /// (its own is replaced); a checked `Improved` run twice equals the free function.
    #[test]
    fn checks_both_parts_and_runs_like_the_free_function() {
        let d = ImprovedParams::default();
        let named = |p: ImprovedParams| match p.check() {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("{other:?}"),
        };
        let mut bad = d;
        bad.paper.step_quantile = 1.5;
        assert_eq!(named(bad), "step_quantile");
        let mut bad = d;
        bad.hazelines.points = 3;
        assert_eq!(named(bad), "points");
        let mut shadowed = d;
        shadowed.hazelines.dcp.t0 = -1.0;
        let m = shadowed.check().unwrap();
        assert_eq!(m.lines().params().dcp, d.paper.dcp);
        let (w, h) = (48, 36);
        let mut clean = Rgb::filled(w, h, [0.0; 3]);
        for c in 0..3 {
            for (i, v) in clean.c[c].iter_mut().enumerate() {
                *v = 0.15 + 0.7 * (((i / 6) * (c + 3)) % 13) as f32 / 13.0;
            }
        }
        let depth: Vec<f32> = (0..w * h).map(|i| 2.0 + (i / w) as f32 / 6.0).collect();
        let (hazy, _) = render(&clean, &depth, &water("II").unwrap(), 2.0).unwrap();
        let (a, b) = (m.enhance(&hazy).unwrap(), m.enhance(&hazy).unwrap());
        let c = enhance(&hazy, &d).unwrap();
        assert_eq!((&a.image.c, a.water), (&c.image.c, c.water));
        assert_eq!(b.transmission, c.transmission);
    }
}
