//! The paper's improved adaptive median filter, with every open decision made (see
//! [`PaperParams`] and `docs/median-denoise.md`).
//!
//! One file per stage: `params` (what the user sets), `detector` (eqs. 1-6), `lines`
//! (eqs. 9-11), `filter` (eqs. 7-8 and the passes over the image), and the AVX-512
//! intrinsic kernels of the detector and the lines (`avx512`, x86-64 only).

#[cfg(target_arch = "x86_64")]
mod avx512;
mod detector;
mod directions;
mod filter;
mod lines;
mod params;

pub(crate) use filter::filter;
pub use params::PaperParams;
