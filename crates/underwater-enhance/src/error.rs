//! The crate's error type.

/// Everything that can go wrong, with the offending value.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter outside its domain.
    #[error("{name} = {value}: {why}")]
    Param {
        /// Parameter.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What it must be.
        why: &'static str,
    },
    /// Images that must match in size do not.
    #[error("size mismatch: {0}×{1} vs {2}×{3}")]
    Size(u32, u32, u32, u32),
    /// An image smaller than a window it needs.
    #[error("image {width}×{height} is smaller than the {patch}×{patch} patch")]
    TooSmall {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Patch side.
        patch: usize,
    },
    /// A grayscale image where colour is needed.
    #[error("{0}: a colour (RGB) image is needed, got {1}")]
    NotColour(String, String),
    /// Unknown water type.
    #[error("unknown water type `{0}` (I, IA, IB, II, III, 1C, 3C, 5C, 7C, 9C)")]
    Water(String),
}

/// Checks `lo <= v <= hi` (core-math's predicate; NaN fails).
pub(crate) fn in_range(name: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), Error> {
    core_math::validate::in_range(v, lo, hi).map_err(|why| Error::Param {
        name,
        value: v,
        why,
    })
}

/// Checks `v > 0` (and finiteness).
pub(crate) fn positive(name: &'static str, v: f64) -> Result<(), Error> {
    core_math::validate::positive(v).map_err(|why| Error::Param {
        name,
        value: v,
        why,
    })
}
