//! The crate's error type.

/// Everything that can go wrong, with the offending value (the workspace's one shape: a
/// parameter is `InvalidParameter { name, value, reason }`, everything else a named variant).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter outside its domain.
    #[error("{name} = {value}: {reason}")]
    InvalidParameter {
        /// Parameter.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// A buffer whose length must match an image's does not.
    #[error("{what}: {got} values for a {width}×{height} image ({expected} expected)")]
    Length {
        /// The buffer (`depth map`, `guide`, …).
        what: &'static str,
        /// The image's width.
        width: usize,
        /// The image's height.
        height: usize,
        /// Values expected (`width × height`).
        expected: usize,
        /// Values given.
        got: usize,
    },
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
    #[error("{image}: a colour (RGB) image is needed, got {color}")]
    NotColour {
        /// The image (its path, or what it is).
        image: String,
        /// Its colour type.
        color: String,
    },
    /// Unknown water type.
    #[error("unknown water type `{0}` (I, IA, IB, II, III, 1C, 3C, 5C, 7C, 9C)")]
    Water(String),
}

/// Checks `lo <= v <= hi` (core-math's predicate; NaN fails).
pub(crate) fn in_range(name: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), Error> {
    core_math::validate::in_range(v, lo, hi).map_err(|reason| Error::InvalidParameter {
        name,
        value: v,
        reason,
    })
}

/// Checks `v > 0` (and finiteness).
pub(crate) fn positive(name: &'static str, v: f64) -> Result<(), Error> {
    core_math::validate::positive(v).map_err(|reason| Error::InvalidParameter {
        name,
        value: v,
        reason,
    })
}
