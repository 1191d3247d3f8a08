//! # ev-aggregator
//!
//! An EV aggregator's incentive-based demand response in the real-time market (the paper in
//! `../shared/papers/ev-aggregator.md`): the users report what they want for giving up
//! charging, the aggregator picks the incentive and the purchase that maximise its profit,
//! knowing the market price follows from the merit order (a bilevel problem).
//!
//! The central design choice: the lower level is a one-bus merit order, so the price is a step
//! function of load and the upper level's choice is one of the report curve's steps; the
//! default solver enumerates them (exact, microseconds), and the paper's KKT big-M MILP, with
//! big-Ms derived from the bids, must agree with it. A whole day couples the hours through
//! the taxis' batteries; it is solved as one MILP and by surrogate Lagrangian relaxation.
//!
//! ```
//! use ev_aggregator::{bilevel::{HourProblem, Method}, scenario::Scenario};
//! let s = Scenario::from_toml(include_str!("../scenarios/case3.toml"))?;
//! let p = HourProblem::of(&s, s.hour)?;
//! let r = p.solve(Method::Enumerate)?;
//! assert!(r.profit_dr >= r.profit_no_dr);
//! # Ok::<(), ev_aggregator::Error>(())
//! ```
//!
//! ## Features
//!
//! - `cli` (default): the `ev-aggregator` command-line tool (clap); turn default features off
//!   to depend on the library alone.
//! - `highs`: HiGHS as the MILP backend (built from source: needs cmake and libclang); the
//!   day's MILP needs it, the hour's KKT MILP runs on the pure-Rust microlp without it.
//! - `peers`: the benchmark's in-crate HiGHS rows (`cargo xtask bench`); implies `highs`.
#![deny(missing_docs)]
#![cfg_attr(docsrs, feature(doc_cfg))]

pub mod bilevel;
pub mod data;
pub mod day;
pub mod error;
pub mod market;
pub mod model;
pub mod report;
pub mod scenario;
pub mod stochastic;
pub mod sweep;

pub use error::Error;
