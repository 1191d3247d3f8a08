/// Errors of `ld-thermal`; each carries the offending value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is out of range.
    #[error("parameter `{name}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Name.
        name: &'static str,
        /// Value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
    /// The setpoint cannot be held at this ambient with ≤ 90 % drive.
    #[error(
        "setpoint {setpoint_c} °C is outside the TEC's reachable range {coldest_c:.1}..{hottest_c:.1} °C at ambient {ambient_c} °C"
    )]
    Unreachable {
        /// The setpoint.
        setpoint_c: f64,
        /// The ambient.
        ambient_c: f64,
        /// Coldest steady state.
        coldest_c: f64,
        /// Hottest steady state.
        hottest_c: f64,
    },
    /// A tuning experiment failed.
    #[error("tuning failed: {0}")]
    Tuning(&'static str),
    /// A protection parameter is out of range.
    #[error("{0}")]
    Protection(crate::protect::Invalid),
    /// An error from core-math.
    #[error(transparent)]
    Math(#[from] core_math::Error),
}

impl From<crate::protect::Invalid> for Error {
    fn from(e: crate::protect::Invalid) -> Self {
        Error::Protection(e)
    }
}
