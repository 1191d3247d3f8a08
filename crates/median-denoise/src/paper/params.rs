//! The parameters of the paper's method and their check.

use crate::error::{Error, Result};

/// Parameters of [`crate::Method::Paper`].
///
/// Defaults: `r1 = 0.5`, `r2 = 0.8`, `exclude_flagged = true` (the best of the sweep over both
/// readings that `cargo xtask reproduce median-denoise` reruns: mean PSNR over camera, coins
/// and brick at 5-90 % noise), `density_window = 5`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default))]
pub struct PaperParams {
    /// Eq. (8): local noise density up to which the 3 × 3 window is used.
    pub r1: f64,
    /// Eq. (8): local noise density from which the 7 × 7 window is used (5 × 5 between).
    pub r2: f64,
    /// Eq. (7): side of the (odd, ≥ 3) window over which the local density R is counted.
    pub density_window: usize,
    /// Whether the directional medians skip pixels the detector flagged (the paper does not
    /// say; `false` is the literal reading, every pixel on the line; `true`, the default,
    /// measured 8 dB better on average). A line whose samples are all flagged is left out;
    /// when all four are, the literal medians are used.
    pub exclude_flagged: bool,
}

impl Default for PaperParams {
    fn default() -> Self {
        PaperParams {
            r1: 0.5,
            r2: 0.8,
            density_window: 5,
            exclude_flagged: true,
        }
    }
}

impl PaperParams {
    pub(crate) fn validate(&self) -> Result<()> {
        if !(self.r1.is_finite() && (0.0..=1.0).contains(&self.r1)) {
            return Err(Error::InvalidParameter {
                name: "r1",
                value: self.r1,
                reason: "must lie in [0, 1]",
            });
        }
        if !(self.r2.is_finite() && self.r1 <= self.r2 && self.r2 <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "r2",
                value: self.r2,
                reason: "must lie in [r1, 1]",
            });
        }
        if self.density_window < 3
            || self.density_window.is_multiple_of(2)
            || self.density_window > 15
        {
            return Err(Error::InvalidParameter {
                name: "density_window",
                value: self.density_window as f64,
                reason: "must be odd, 3 to 15",
            });
        }
        Ok(())
    }
}
