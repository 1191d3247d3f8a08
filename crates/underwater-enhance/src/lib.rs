//! # underwater-enhance
//!
//! Underwater image enhancement and its ground truth: an image-formation model that renders
//! clean images and depth maps through Jerlov water types ([`formation`]), SLIC superpixels
//! ([`slic`]), the paper's pipeline ([`paper`]; [`paper::PaperParams::tuned`] is the setting we
//! recommend, [`paper::PaperParams::default`] the paper's), the dark-channel stages and the DCP / UDCP
//! baselines ([`dcp`]), Berman's haze-lines baseline ([`hazelines`]), the guided filter, exact
//! and fast, the no-reference UIQM and UCIQE ([`quality`])
//! ([`guided`]), white balance ([`wb`]) and CIEDE2000 ([`color`]).
//!
//! The central design choice: every stage is a public function on planar `f32` images
//! ([`planes::Rgb`], values in [0, 1]), so a user can take the stages they need and a test
//! can check each against its definition; the recovery inverts the synthesis exactly when
//! given the true transmission and background light.
//!
//! ```
//! use underwater_enhance::{formation, dcp, planes::Rgb};
//! let clean = Rgb::filled(64, 48, [0.8, 0.5, 0.3]);
//! let depth = vec![3.0f32; 64 * 48];
//! let (hazy, medium) = formation::render(&clean, &depth, &formation::water("II")?, 2.0)?;
//! let t = &medium.transmission;
//! let back = dcp::recover(&hazy, &[&t[0], &t[1], &t[2]], medium.background, 0.01);
//! assert!((back.c[0][0] - 0.8).abs() < 1e-5);
//! let out = dcp::udcp(&hazy, &dcp::DcpParams::default())?;
//! assert_eq!(out.image.width, 64);
//! # Ok::<(), underwater_enhance::Error>(())
//! ```
//!
//! ## Features
//!
//! - `cli` (default): the `underwater-enhance` command-line tool (clap); turn default
//!   features off to depend on the library alone.
//! - `serde` (with `cli`): `Serialize` on the parameter and result types.
#![deny(missing_docs)]
#![cfg_attr(docsrs, feature(doc_cfg))]

pub mod color;
pub mod dcp;
pub mod error;
pub mod formation;
pub mod guided;
pub mod hazelines;
pub mod improved;
pub mod paper;
pub mod planes;
pub mod quality;
pub mod slic;
pub mod wb;

pub use error::Error;
