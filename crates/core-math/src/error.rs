/// Errors of `core-math`. Every variant carries the offending value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is outside its allowed range.
    #[error("parameter `{name}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Parameter name as spelled in the API.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
    /// Two inputs that must agree in size do not.
    #[error("size mismatch for `{what}`: expected {expected}, got {got}")]
    SizeMismatch {
        /// What was compared.
        what: &'static str,
        /// The required size.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// An input is empty where at least `min` elements are needed.
    #[error("`{what}` needs at least {min} elements, got {got}")]
    TooFew {
        /// What was empty.
        what: &'static str,
        /// Minimum count.
        min: usize,
        /// Count given.
        got: usize,
    },
    /// An input holds NaN or an infinity.
    #[error("`{what}` holds a non-finite value at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// The first offending index (row-major for matrices).
        index: usize,
    },
    /// A rotation parameterisation is singular at this input (e.g. Cayley at 180°).
    #[error("{what} is singular here (rotation angle {angle_rad} rad)")]
    Singular {
        /// Which parameterisation.
        what: &'static str,
        /// The rotation angle of the input.
        angle_rad: f64,
    },
}
