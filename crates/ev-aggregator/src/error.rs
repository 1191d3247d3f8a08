//! The crate's error type.

/// Everything that can go wrong, with the offending field, hour or value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A scenario value outside its domain.
    #[error("{field}: {value} {reason}")]
    InvalidValue {
        /// Where in the scenario (e.g. `taxis.list[3].soc`).
        field: String,
        /// The value found.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// A scenario that is structurally wrong (missing, mis-sized or unknown fields).
    #[error("scenario: {0}")]
    Scenario(String),
    /// More load than the generators can serve, or less than their minimum output.
    #[error("hour {hour}: load {load_mw} MW outside the generators' range [{min_mw}, {max_mw}] MW")]
    Infeasible {
        /// Hour of the day.
        hour: usize,
        /// Total load, MW.
        load_mw: f64,
        /// Sum of minimum outputs, MW.
        min_mw: f64,
        /// Sum of capacities, MW.
        max_mw: f64,
    },
    /// An hour outside the scenario's horizon.
    #[error("hour {hour} outside 0..{hours}")]
    Hour {
        /// Requested.
        hour: usize,
        /// Horizon.
        hours: usize,
    },
    /// The optimisation backend failed (infeasible model, time limit, numerical trouble).
    #[error("solver: {0}")]
    Solver(String),
    /// A market or charging-session file that does not read: the row (1-based line of a CSV
    /// file with its header as row 1, or the index in a JSON list) and the field.
    #[error("{source_name} row {row}, {field}: {reason}")]
    Data {
        /// Which reader (e.g. `PJM LMP`).
        source_name: &'static str,
        /// The row.
        row: usize,
        /// The field or column.
        field: String,
        /// What is wrong, with the value found.
        reason: String,
    },
    /// Reading or writing a file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// `field`'s value `v`, rejected for `check`'s reason (core-math's predicates).
fn field(field: impl Into<String>, v: f64, check: Result<(), &'static str>) -> Result<(), Error> {
    check.map_err(|reason| Error::InvalidValue {
        field: field.into(),
        value: v,
        reason,
    })
}

/// Checks `v` is finite.
pub(crate) fn finite(name: impl Into<String>, v: f64) -> Result<(), Error> {
    field(name, v, core_math::validate::finite(v))
}

/// Checks `lo <= v <= hi` (NaN fails).
pub(crate) fn in_range(name: impl Into<String>, v: f64, lo: f64, hi: f64) -> Result<(), Error> {
    field(name, v, core_math::validate::in_range(v, lo, hi))
}

/// Checks `v >= 0` (and finiteness).
pub(crate) fn non_negative(name: impl Into<String>, v: f64) -> Result<(), Error> {
    field(name, v, core_math::validate::non_negative(v))
}

/// Checks `v > 0` (and finiteness).
pub(crate) fn positive(name: impl Into<String>, v: f64) -> Result<(), Error> {
    field(name, v, core_math::validate::positive(v))
}
