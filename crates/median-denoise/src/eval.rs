//! Scoring a result against the clean image and the true noise mask.
use std::time::Instant;

use core_math::metrics;
use image::{GrayImage, ImageBuffer, Pixel};

use crate::error::{Error, Result};
use crate::sample::Sample;
use crate::{Denoised, Method, denoise_image};

type Img<P> = ImageBuffer<P, Vec<<P as Pixel>::Subpixel>>;

/// Quality of one result.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Scores {
    /// PSNR in dB with the type's peak (255 or 65535).
    pub psnr: f64,
    /// The paper's eq. (14): PSNR with the clean image's own maximum as the peak.
    pub psnr_paper: f64,
    /// Eq. (13): Σ(g − y)² / Σy².
    pub nmse: f64,
    /// SSIM (Wang et al. 2004, Gaussian 11 × 11, σ = 1.5), data range = the type's peak.
    pub ssim: f64,
    /// Of the pixels the method treated as noise, the share that were noise (1 when it
    /// flagged none).
    pub precision: f64,
    /// Of the noise pixels, the share the method treated as noise (1 when there were none).
    pub recall: f64,
    /// Wall time of the filter in milliseconds.
    pub millis: f64,
}

/// Precision and recall of a detected mask against the true one (nonzero = noise).
///
/// Errors: different sizes.
pub fn mask_scores(detected: &GrayImage, truth: &GrayImage) -> Result<(f64, f64)> {
    if detected.dimensions() != truth.dimensions() {
        return Err(Error::SizeMismatch {
            expected: truth.dimensions(),
            got: detected.dimensions(),
        });
    }
    let (mut tp, mut det, mut tru) = (0usize, 0usize, 0usize);
    for (&d, &t) in detected.as_raw().iter().zip(truth.as_raw()) {
        let (d, t) = (d != 0, t != 0);
        tp += (d && t) as usize;
        det += d as usize;
        tru += t as usize;
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    Ok((ratio(tp, det), ratio(tp, tru)))
}

/// Scores a result.
///
/// Errors: sizes differ, empty images.
pub fn score<P>(
    clean: &Img<P>,
    result: &Denoised<Img<P>>,
    truth: &GrayImage,
    millis: f64,
) -> Result<Scores>
where
    P: Pixel,
    P::Subpixel: Sample,
{
    let (precision, recall) = mask_scores(&result.mask, truth)?;
    image_scores(clean, &result.image, precision, recall, millis)
}

/// The image metrics of `image` against `clean`, with the given detection scores and time.
fn image_scores<P>(
    clean: &Img<P>,
    image: &Img<P>,
    precision: f64,
    recall: f64,
    millis: f64,
) -> Result<Scores>
where
    P: Pixel,
    P::Subpixel: Sample,
{
    let peak = <P::Subpixel as Sample>::MAX.raw() as f64;
    Ok(Scores {
        psnr: metrics::psnr(image, clean, peak)?,
        psnr_paper: metrics::psnr_reference_peak(image, clean)?,
        nmse: metrics::nmse(image, clean)?,
        ssim: metrics::ssim(image, clean, peak)?,
        precision,
        recall,
        millis,
    })
}

/// Runs a method and times it (wall clock, milliseconds).
///
/// Errors: as [`denoise_image`].
pub fn timed<P>(noisy: &Img<P>, method: &Method) -> Result<(Denoised<Img<P>>, f64)>
where
    P: Pixel,
    P::Subpixel: Sample,
{
    let t = Instant::now();
    let d = denoise_image(noisy, method)?;
    Ok((d, t.elapsed().as_secs_f64() * 1e3))
}

/// The scores of the noisy input itself (nothing flagged: precision NaN, recall 0).
///
/// Errors: sizes differ, empty images.
pub fn score_input<P>(clean: &Img<P>, noisy: &Img<P>, truth: &GrayImage) -> Result<Scores>
where
    P: Pixel,
    P::Subpixel: Sample,
{
    if truth.dimensions() != noisy.dimensions() {
        return Err(Error::SizeMismatch {
            expected: noisy.dimensions(),
            got: truth.dimensions(),
        });
    }
    image_scores(clean, noisy, f64::NAN, 0.0, 0.0)
}
