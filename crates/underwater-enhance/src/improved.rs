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

use crate::error::Error;
use crate::hazelines::{HazeLines, HazeLinesParams, restore};
use crate::paper::{PaperParams, regions_into, stepwise};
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

/// The whole method.
pub fn enhance(img: &Rgb, p: &ImprovedParams) -> Result<ImprovedResult, Error> {
    p.paper.validate(img)?;
    let (mut segments, mut bright) = (Segments::default(), Vec::new());
    let background = regions_into(
        img,
        &p.paper,
        &mut segments,
        &mut bright,
        &mut Vec::new(),
        &mut Vec::new(),
    )?
    .background;
    let hl = HazeLinesParams {
        dcp: p.paper.dcp,
        ..p.hazelines
    };
    let lines = HazeLines::new(&hl)?;
    let water = lines.choose_water(img, background, &hl)?;
    let raw = stepwise(
        &lines.transmission(img, background, water),
        &bright,
        p.paper.step_quantile,
    );
    let (mut image, transmission) = restore(img, &raw, background, water, &p.paper.dcp)?;
    if let Some(m) = p.paper.white_balance {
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
