//! Underwater image formation, for ground truth by synthesis.
//!
//! Per channel `c`, with the clean image `J`, the range `d` (m) from the camera and the
//! background (veiling) light `B`:
//!
//! ```text
//! I_c = J_c · t_c + B_c · (1 − t_c),     t_c = N_c^d
//! ```
//!
//! `N_c` is the water type's fraction of light left per metre (Jerlov's classes as tabulated
//! for synthesis by Li et al. 2020, UWCNN, arXiv 1807.03528, Table 1: [`JERLOV`]). The
//! background light is the light that has crossed `D_b` metres of water,
//! `B_c = N_c^{D_b}` (UWCNN's recipe scales this by 1.5, which saturates green and blue for
//! clear water; we do not). Direct signal and backscatter only: no forward scatter, no
//! artificial light.
use crate::error::{Error, in_range, positive};
use crate::planes::Rgb;

/// A water type: per-metre transmission ratio `N` for R, G, B.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Water {
    /// Jerlov class.
    pub name: &'static str,
    /// `N_c` (R, G, B).
    pub n: [f32; 3],
}

/// The ten classes of UWCNN's Table 1: open ocean I, IA, IB, II, III and coastal 1C-9C.
pub const JERLOV: [Water; 10] = [
    Water {
        name: "I",
        n: [0.85, 0.961, 0.982],
    },
    Water {
        name: "IA",
        n: [0.84, 0.955, 0.975],
    },
    Water {
        name: "IB",
        n: [0.83, 0.95, 0.968],
    },
    Water {
        name: "II",
        n: [0.80, 0.925, 0.94],
    },
    Water {
        name: "III",
        n: [0.75, 0.885, 0.89],
    },
    Water {
        name: "1C",
        n: [0.75, 0.885, 0.875],
    },
    Water {
        name: "3C",
        n: [0.71, 0.82, 0.80],
    },
    Water {
        name: "5C",
        n: [0.67, 0.73, 0.67],
    },
    Water {
        name: "7C",
        n: [0.62, 0.61, 0.50],
    },
    Water {
        name: "9C",
        n: [0.55, 0.46, 0.29],
    },
];

/// The water type called `name` (case-insensitive).
pub fn water(name: &str) -> Result<Water, Error> {
    JERLOV
        .iter()
        .find(|w| w.name.eq_ignore_ascii_case(name))
        .copied()
        .ok_or_else(|| Error::Water(name.to_string()))
}

/// Depth in metres ready for [`render`]: pixels without ground truth (≤ 0 or not finite) take
/// the farthest known depth, then everything is multiplied by `scale`.
///
/// Errors: no valid depth at all, `scale` not finite and > 0.
pub fn fill_depth(mut metres: Vec<f32>, scale: f32) -> Result<Vec<f32>, Error> {
    positive("depth_scale", f64::from(scale))?;
    let far = metres
        .iter()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(0.0f32, f32::max);
    if far == 0.0 {
        return Err(Error::InvalidParameter {
            name: "depth",
            value: 0.0,
            reason: "has no valid (positive, finite) pixel",
        });
    }
    for v in &mut metres {
        if !(v.is_finite() && *v > 0.0) {
            *v = far;
        }
        *v *= scale;
    }
    Ok(metres)
}

/// [`fill_depth`] of a depth map in millimetres (0 = no ground truth), as a 16-bit PNG stores it.
pub fn depth_from_mm(mm: &[u16], scale: f32) -> Result<Vec<f32>, Error> {
    fill_depth(mm.iter().map(|&v| f32::from(v) / 1000.0).collect(), scale)
}

/// The medium of a rendered image: what the recovery needs to invert it exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct Medium {
    /// `t_c` per pixel.
    pub transmission: [Vec<f32>; 3],
    /// `B_c`.
    pub background: [f32; 3],
}

/// Background light after `background_depth_m` metres of `water`.
pub fn background_light(water: &Water, background_depth_m: f32) -> [f32; 3] {
    water.n.map(|n| n.powf(background_depth_m))
}

/// Renders `clean` seen through `depth_m` metres (per pixel, > 0) of `water`, with the
/// background light of [`background_light`].
///
/// Errors: size mismatch, a depth that is negative or not finite, `background_depth_m` ∉ [0, 100].
pub fn render(
    clean: &Rgb,
    depth_m: &[f32],
    water: &Water,
    background_depth_m: f32,
) -> Result<(Rgb, Medium), Error> {
    if depth_m.len() != clean.len() {
        return Err(Error::Length {
            what: "depth map",
            width: clean.width,
            height: clean.height,
            expected: clean.len(),
            got: depth_m.len(),
        });
    }
    in_range(
        "background_depth_m",
        f64::from(background_depth_m),
        0.0,
        100.0,
    )?;
    if let Some(&d) = depth_m.iter().find(|d| !(d.is_finite() && **d >= 0.0)) {
        return Err(Error::InvalidParameter {
            name: "depth",
            value: f64::from(d),
            reason: "must be finite and non-negative (metres)",
        });
    }
    let b = background_light(water, background_depth_m);
    let mut out = clean.clone();
    let mut t: [Vec<f32>; 3] = Default::default();
    for k in 0..3 {
        let ln_n = water.n[k].ln();
        t[k] = depth_m.iter().map(|&d| (ln_n * d).exp()).collect();
        for ((o, &j), &tk) in out.c[k].iter_mut().zip(&clean.c[k]).zip(&t[k]) {
            *o = j * tk + b[k] * (1.0 - tk);
        }
    }
    Ok((
        out,
        Medium {
            transmission: t,
            background: b,
        },
    ))
}
