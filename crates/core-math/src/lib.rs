//! # core-math
//!
//! The mathematics that two or more crates of this workspace need, and nothing that belongs
//! to one crate alone:
//!
//! | module | what | used by |
//! |---|---|---|
//! | [`rotation`] | Cayley/Rodrigues parameters, axis-angle, z-y-x Euler robust at gimbal lock, geodesic angle, nearest rotation | pose-calib, tof-ais (scene poses) |
//! | [`lstsq`] | dense least squares by SVD or column-pivoted QR (faer) with a rank report | pose-calib, ld-thermal, tof-ais |
//! | [`stats`] | mean, standard deviation, Welford accumulation, RMS, percentiles | every crate |
//! | [`distributions`] | χ² and F survival functions and quantiles, incomplete gamma and beta | pose-calib (residual tests) |
//! | [`metrics`] | MSE, PSNR, NMSE, SSIM (Wang et al. 2004) on `image` buffers | median-denoise, underwater-enhance |
//! | [`window`] | O(1)-per-pixel sliding min/max (van Herk / Gil-Werman) and box statistics | median-denoise, underwater-enhance |
//! | [`pid`] | discrete PID/PI, positional and incremental, `no_std` | tof-ais, ld-thermal |
//! | [`rng`] | seeded SplitMix64 and Box-Muller normals for reproducible simulations | pose-calib, ld-thermal, tof-ais, median-denoise |
//! | [`validate`] | the parameter-guard pattern every crate follows | every crate |
//!
//! ## The central design choice
//!
//! Each kernel has a naïve reference beside it (in its tests) and is checked against it by a
//! property test; conventions that peers disagree on (borders, Euler angles at the singularity,
//! the PSNR peak) are parameters or are stated on the function, never implied.
//!
//! Without the default `std` feature only [`pid`], [`validate`] and [`Error`] are compiled, so
//! the controller runs on a microcontroller (`no_std`, no allocation).
//!
//! ```
//! use core_math::rotation::{euler_zyx_from_matrix, matrix_from_euler_zyx, geodesic_angle};
//! let r = matrix_from_euler_zyx(0.3, 1.2, -0.4);
//! let e = euler_zyx_from_matrix(&r);
//! assert!(geodesic_angle(&r, &matrix_from_euler_zyx(e.yaw, e.pitch, e.roll)) < 1e-12);
//! ```
//!
//! ## Features
//!
//! - `std` (default): everything; without it only [`pid`] and [`validate`] remain, `no_std`
//!   and allocation-free for a microcontroller.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![cfg_attr(docsrs, feature(doc_cfg))]

mod error;
pub mod pid;
pub mod validate;

#[cfg(feature = "std")]
pub mod distributions;
#[cfg(feature = "std")]
pub mod lstsq;
#[cfg(feature = "std")]
pub mod metrics;
#[cfg(feature = "std")]
pub mod rng;
#[cfg(feature = "std")]
pub mod rotation;
#[cfg(feature = "std")]
pub mod stats;
#[cfg(feature = "std")]
pub mod text;
#[cfg(feature = "std")]
pub mod window;

pub use error::Error;

/// Result alias with this crate's [`Error`].
pub type Result<T, E = Error> = core::result::Result<T, E>;
