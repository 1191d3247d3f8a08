//! The parameter-guard pattern every crate of the workspace follows (after linfa's
//! `ParamGuard`).
//!
//! A parameter struct is built with documented defaults, then validated once into a type that
//! can only hold valid values; algorithms take the checked type, so they never re-validate and
//! never see a bad value.
//!
//! ```
//! use core_math::validate::{ParamGuard, require_positive};
//! struct Params { radius: f64 }
//! struct Checked(Params);
//! impl ParamGuard for Params {
//!     type Checked = Checked;
//!     type Error = core_math::Error;
//!     fn check_ref(&self) -> Result<(), Self::Error> {
//!         require_positive("radius", self.radius)
//!     }
//!     fn check_unwrap(self) -> Checked { Checked(self) }
//! }
//! assert!(Params { radius: -1.0 }.check().is_err());
//! assert!(Params { radius: 2.0 }.check().is_ok());
//! ```
use crate::Error;

/// A set of parameters that can be validated into [`ParamGuard::Checked`].
pub trait ParamGuard: Sized {
    /// The validated form.
    type Checked;
    /// The error a rejection yields.
    type Error;
    /// Validates without consuming.
    fn check_ref(&self) -> Result<(), Self::Error>;
    /// Wraps `self` as checked without validating; only [`ParamGuard::check`] calls it.
    fn check_unwrap(self) -> Self::Checked;
    /// Validates and converts.
    fn check(self) -> Result<Self::Checked, Self::Error> {
        self.check_ref()?;
        Ok(self.check_unwrap())
    }
}

/// `value` must be finite.
pub fn require_finite(name: &'static str, value: f64) -> Result<(), Error> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be finite",
        })
    }
}

/// `value` must be finite and > 0.
pub fn require_positive(name: &'static str, value: f64) -> Result<(), Error> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// `value` must be finite and ≥ 0.
pub fn require_non_negative(name: &'static str, value: f64) -> Result<(), Error> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be finite and >= 0",
        })
    }
}

/// `value` must lie in the closed interval `[lo, hi]`.
pub fn require_in_range(name: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), Error> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            reason: "outside the allowed range",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejections_carry_the_value() {
        let e = require_positive("gain", -2.5).unwrap_err();
        assert_eq!(
            e,
            Error::InvalidParameter {
                name: "gain",
                value: -2.5,
                reason: "must be finite and > 0"
            }
        );
        assert!(require_finite("x", f64::NAN).is_err());
        assert!(require_non_negative("x", 0.0).is_ok());
        assert!(require_non_negative("x", -0.0).is_ok());
        assert!(require_in_range("x", 1.5, 0.0, 1.0).is_err());
        assert!(require_in_range("x", f64::NAN, 0.0, 1.0).is_err());
    }
}
