//! The parameter-guard pattern every crate of the workspace follows (after linfa's
//! `ParamGuard`).
//!
//! A parameter struct is built with documented defaults, then validated once into a type that
//! can only hold valid values; algorithms take the checked type, so they never re-validate and
//! never see a bad value. The checked type's field is private to the module that validates:
//! [`ParamGuard::check`] is the only way to make one (there is no unchecked constructor).
//!
//! ```
//! use core_math::validate::ParamGuard;
//! mod blur {
//!     use core_math::validate::{ParamGuard, require_positive};
//!     #[derive(Clone)]
//!     pub struct Params { pub radius: f64 }
//!     /// Only `check` can make one: its field is private to this module.
//!     pub struct Checked(Params);
//!     impl Checked {
//!         pub fn radius(&self) -> f64 { self.0.radius }
//!     }
//!     impl ParamGuard for Params {
//!         type Checked = Checked;
//!         type Error = core_math::Error;
//!         fn check(self) -> Result<Checked, Self::Error> {
//!             require_positive("radius", self.radius)?;
//!             Ok(Checked(self))
//!         }
//!     }
//! }
//! assert!(blur::Params { radius: -1.0 }.check().is_err());
//! assert!(blur::Params { radius: -1.0 }.check_ref().is_err());
//! assert_eq!(blur::Params { radius: 2.0 }.check().unwrap().radius(), 2.0);
//! ```
use crate::Error;

/// A set of parameters that can be validated into [`ParamGuard::Checked`], a type only this
/// validation makes.
pub trait ParamGuard: Sized {
    /// The validated form.
    type Checked;
    /// The error a rejection yields (naming the parameter and its value).
    type Error;
    /// Validates and converts.
    fn check(self) -> Result<Self::Checked, Self::Error>;
    /// Validates a copy, keeping `self` (for a caller that goes on editing the parameters).
    fn check_ref(&self) -> Result<(), Self::Error>
    where
        Self: Clone,
    {
        self.clone().check().map(drop)
    }
}

/// Why `value` is not finite (`Ok` when it is). The predicates below return the reason of a
/// rejection, so that crates whose field names are built at run time (`list[3].soc`) can wrap
/// it in their own error; the `require_*` functions wrap it in [`Error::InvalidParameter`].
pub fn finite(value: f64) -> Result<(), &'static str> {
    if value.is_finite() {
        Ok(())
    } else {
        Err("must be finite")
    }
}

/// Why `value` is not finite and > 0.
pub fn positive(value: f64) -> Result<(), &'static str> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err("must be finite and > 0")
    }
}

/// Why `value` is not finite and ≥ 0.
pub fn non_negative(value: f64) -> Result<(), &'static str> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err("must be finite and >= 0")
    }
}

/// Why `value` is not in the closed interval `[lo, hi]` (NaN never is).
pub fn in_range(value: f64, lo: f64, hi: f64) -> Result<(), &'static str> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err("outside the allowed range")
    }
}

fn named(name: &'static str, value: f64, check: Result<(), &'static str>) -> Result<(), Error> {
    check.map_err(|reason| Error::InvalidParameter {
        name,
        value,
        reason,
    })
}

/// `value` must be finite.
pub fn require_finite(name: &'static str, value: f64) -> Result<(), Error> {
    named(name, value, finite(value))
}

/// `value` must be finite and > 0.
pub fn require_positive(name: &'static str, value: f64) -> Result<(), Error> {
    named(name, value, positive(value))
}

/// `value` must be finite and ≥ 0.
pub fn require_non_negative(name: &'static str, value: f64) -> Result<(), Error> {
    named(name, value, non_negative(value))
}

/// `value` must lie in the closed interval `[lo, hi]`.
pub fn require_in_range(name: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), Error> {
    named(name, value, in_range(value, lo, hi))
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
