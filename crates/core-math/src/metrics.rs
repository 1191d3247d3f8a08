//! Full-reference image-quality metrics on `image` buffers (any pixel type, 8/16-bit or float
//! subpixels): MSE, PSNR, NMSE and SSIM.
//!
//! Definitions, with `x` the image under test and `y` the reference, over all samples (all
//! pixels and channels):
//! - `MSE = mean((x − y)²)`;
//! - `PSNR = 10·log10(peak² / MSE)` dB; [`psnr`] takes the peak (255 for 8-bit, 65535 for
//!   16-bit), [`psnr_reference_peak`] uses `max(y)` (the median-denoise paper's eq. 14, whose
//!   `N²` is the pixel count of its 256×256 image). Identical images give `+∞`;
//! - `NMSE = Σ(x − y)² / Σy²` (the median-denoise paper's eq. 13); an all-zero reference
//!   gives `+∞` unless `x = y` (then 0);
//! - SSIM (Wang, Bovik, Sheikh & Simoncelli 2004): Gaussian window 11×11 with σ = 1.5,
//!   `K1 = 0.01`, `K2 = 0.03`, `C1 = (K1·L)²`, `C2 = (K2·L)²` with `L` the data range;
//!   local statistics weighted by the window (no `N/(N−1)` factor); the index is the mean of
//!   the SSIM map over the *valid* positions (windows wholly inside the image), as in Wang's
//!   reference MATLAB code; colour images: the mean over channels. It matches
//!   `skimage.metrics.structural_similarity(..., gaussian_weights=True, sigma=1.5,
//!   use_sample_covariance=False, data_range=L)`.
//!
//! ```
//! use image::GrayImage;
//! use core_math::metrics::{psnr, ssim};
//! let a = GrayImage::from_fn(32, 32, |x, y| image::Luma([((x * 7 + y * 3) % 256) as u8]));
//! let mut b = a.clone();
//! b.put_pixel(3, 3, image::Luma([0]));
//! assert!(psnr(&b, &a, 255.0).unwrap() > 40.0);
//! assert!((ssim(&a, &a, 255.0).unwrap() - 1.0).abs() < 1e-12);
//! ```
use image::{ImageBuffer, Pixel};

use crate::window::Sample;
use crate::{Error, Result};

type Img<P> = ImageBuffer<P, Vec<<P as Pixel>::Subpixel>>;

fn same_shape<P: Pixel>(x: &Img<P>, y: &Img<P>) -> Result<()>
where
    P::Subpixel: Sample,
{
    if x.dimensions() != y.dimensions() {
        return Err(Error::SizeMismatch {
            what: "image sizes (width·height)",
            expected: (y.width() * y.height()) as usize,
            got: (x.width() * x.height()) as usize,
        });
    }
    if x.as_raw().is_empty() {
        return Err(Error::TooFew {
            what: "image pixels",
            min: 1,
            got: 0,
        });
    }
    Ok(())
}

fn sum_sq_diff<S: Sample>(x: &[S], y: &[S]) -> f64 {
    x.iter()
        .zip(y)
        .map(|(a, b)| {
            let d = a.to_f64() - b.to_f64();
            d * d
        })
        .sum()
}

/// Mean squared error over all samples.
///
/// Errors: different sizes, empty images.
pub fn mse<P: Pixel>(x: &Img<P>, y: &Img<P>) -> Result<f64>
where
    P::Subpixel: Sample,
{
    same_shape(x, y)?;
    Ok(sum_sq_diff(x.as_raw(), y.as_raw()) / x.as_raw().len() as f64)
}

/// PSNR in dB with the given peak value (> 0); `+∞` for identical images.
pub fn psnr<P: Pixel>(x: &Img<P>, y: &Img<P>, peak: f64) -> Result<f64>
where
    P::Subpixel: Sample,
{
    crate::validate::require_positive("peak", peak)?;
    let m = mse(x, y)?;
    Ok(10.0 * (peak * peak / m).log10())
}

/// PSNR in dB with the peak taken as the reference image's maximum sample (paper eq. 14).
/// An all-zero reference is an error (the peak would be 0).
pub fn psnr_reference_peak<P: Pixel>(x: &Img<P>, y: &Img<P>) -> Result<f64>
where
    P::Subpixel: Sample,
{
    same_shape(x, y)?;
    let peak = y
        .as_raw()
        .iter()
        .map(|v| v.to_f64())
        .fold(f64::NEG_INFINITY, f64::max);
    psnr(x, y, peak)
}

/// Normalised MSE `Σ(x − y)² / Σy²`.
pub fn nmse<P: Pixel>(x: &Img<P>, y: &Img<P>) -> Result<f64>
where
    P::Subpixel: Sample,
{
    same_shape(x, y)?;
    let num = sum_sq_diff(x.as_raw(), y.as_raw());
    let den: f64 = y.as_raw().iter().map(|v| v.to_f64().powi(2)).sum();
    Ok(if num == 0.0 { 0.0 } else { num / den })
}

/// The normalised 11-tap Gaussian (σ = 1.5) of SSIM.
pub fn ssim_window() -> [f64; 11] {
    let mut w = [0.0; 11];
    for (i, v) in w.iter_mut().enumerate() {
        let d = i as f64 - 5.0;
        *v = (-d * d / (2.0 * 1.5 * 1.5)).exp();
    }
    let s: f64 = w.iter().sum();
    w.map(|v| v / s)
}

/// Valid separable convolution of a `w × h` plane with the 11-tap window.
fn gauss_valid(src: &[f64], w: usize, h: usize, k: &[f64; 11]) -> Vec<f64> {
    let (ow, oh) = (w - 10, h - 10);
    let mut tmp = vec![0.0; ow * h];
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        for x in 0..ow {
            tmp[y * ow + x] = k.iter().zip(&row[x..x + 11]).map(|(a, b)| a * b).sum();
        }
    }
    let mut out = vec![0.0; ow * oh];
    for (i, kv) in k.iter().enumerate() {
        for y in 0..oh {
            let src_row = &tmp[(y + i) * ow..(y + i + 1) * ow];
            for (o, s) in out[y * ow..(y + 1) * ow].iter_mut().zip(src_row) {
                *o += kv * s;
            }
        }
    }
    out
}

/// SSIM of one channel plane (`w`, `h` ≥ 11).
fn ssim_plane(x: &[f64], y: &[f64], w: usize, h: usize, data_range: f64) -> f64 {
    let k = ssim_window();
    let c1 = (0.01 * data_range).powi(2);
    let c2 = (0.03 * data_range).powi(2);
    let xx: Vec<f64> = x.iter().map(|v| v * v).collect();
    let yy: Vec<f64> = y.iter().map(|v| v * v).collect();
    let xy: Vec<f64> = x.iter().zip(y).map(|(a, b)| a * b).collect();
    let mx = gauss_valid(x, w, h, &k);
    let my = gauss_valid(y, w, h, &k);
    let sxx = gauss_valid(&xx, w, h, &k);
    let syy = gauss_valid(&yy, w, h, &k);
    let sxy = gauss_valid(&xy, w, h, &k);
    let n = mx.len();
    let mut total = 0.0;
    for i in 0..n {
        let (ux, uy) = (mx[i], my[i]);
        let vx = sxx[i] - ux * ux;
        let vy = syy[i] - uy * uy;
        let cxy = sxy[i] - ux * uy;
        total +=
            ((2.0 * ux * uy + c1) * (2.0 * cxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
    }
    total / n as f64
}

/// Mean SSIM (see the module docs). `data_range` is `L` (255 for 8-bit data).
///
/// Errors: different sizes, an image smaller than 11×11, `data_range` ≤ 0.
pub fn ssim<P: Pixel>(x: &Img<P>, y: &Img<P>, data_range: f64) -> Result<f64>
where
    P::Subpixel: Sample,
{
    same_shape(x, y)?;
    crate::validate::require_positive("data_range", data_range)?;
    let (w, h) = (x.width() as usize, x.height() as usize);
    if w < 11 || h < 11 {
        return Err(Error::TooFew {
            what: "pixels per side for the 11x11 SSIM window",
            min: 11,
            got: w.min(h),
        });
    }
    let c = usize::from(P::CHANNEL_COUNT);
    let mut acc = 0.0;
    let plane = |img: &Img<P>, ch: usize| -> Vec<f64> {
        img.as_raw()
            .iter()
            .skip(ch)
            .step_by(c)
            .map(|v| v.to_f64())
            .collect()
    };
    for ch in 0..c {
        let (px, py) = (plane(x, ch), plane(y, ch));
        acc += ssim_plane(&px, &py, w, h, data_range);
    }
    Ok(acc / c as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma, Rgb, RgbImage};
    use proptest::prelude::*;

    /// Naïve reference: SSIM window by window with explicit 2-D weights.
    fn reference_ssim(x: &GrayImage, y: &GrayImage, l: f64) -> f64 {
        let k = ssim_window();
        let (w, h) = x.dimensions();
        let (c1, c2) = ((0.01 * l).powi(2), (0.03 * l).powi(2));
        let mut total = 0.0;
        let mut count = 0.0;
        for oy in 0..=(h - 11) {
            for ox in 0..=(w - 11) {
                let (mut ux, mut uy) = (0.0, 0.0);
                for j in 0..11 {
                    for i in 0..11 {
                        let wgt = k[i] * k[j];
                        ux += wgt * f64::from(x.get_pixel(ox + i as u32, oy + j as u32)[0]);
                        uy += wgt * f64::from(y.get_pixel(ox + i as u32, oy + j as u32)[0]);
                    }
                }
                let (mut vx, mut vy, mut cxy) = (0.0, 0.0, 0.0);
                for j in 0..11 {
                    for i in 0..11 {
                        let wgt = k[i] * k[j];
                        let a = f64::from(x.get_pixel(ox + i as u32, oy + j as u32)[0]) - ux;
                        let b = f64::from(y.get_pixel(ox + i as u32, oy + j as u32)[0]) - uy;
                        vx += wgt * a * a;
                        vy += wgt * b * b;
                        cxy += wgt * a * b;
                    }
                }
                total += ((2.0 * ux * uy + c1) * (2.0 * cxy + c2))
                    / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
                count += 1.0;
            }
        }
        total / count
    }

    #[test]
    fn psnr_and_nmse_by_hand() {
        let y = GrayImage::from_raw(2, 2, vec![100, 100, 100, 200]).unwrap();
        let x = GrayImage::from_raw(2, 2, vec![110, 100, 100, 190]).unwrap();
        // MSE = (100 + 100) / 4 = 50
        assert_eq!(mse(&x, &y).unwrap(), 50.0);
        let p = psnr(&x, &y, 255.0).unwrap();
        assert!((p - 10.0 * (255.0f64 * 255.0 / 50.0).log10()).abs() < 1e-12);
        let pr = psnr_reference_peak(&x, &y).unwrap();
        assert!((pr - 10.0 * (200.0f64 * 200.0 / 50.0).log10()).abs() < 1e-12);
        // NMSE = 200 / (3·100² + 200²) = 200 / 70000
        assert!((nmse(&x, &y).unwrap() - 200.0 / 70000.0).abs() < 1e-15);
        assert_eq!(psnr(&y, &y, 255.0).unwrap(), f64::INFINITY);
        assert_eq!(nmse(&y, &y).unwrap(), 0.0);
    }

    #[test]
    fn errors() {
        let a = GrayImage::new(12, 12);
        let b = GrayImage::new(12, 13);
        assert!(matches!(mse(&a, &b), Err(Error::SizeMismatch { .. })));
        let small = GrayImage::new(10, 20);
        assert!(matches!(
            ssim(&small, &small, 255.0),
            Err(Error::TooFew { got: 10, .. })
        ));
        assert!(psnr(&a, &a, 0.0).is_err());
        assert!(psnr_reference_peak(&a, &a).is_err());
    }

    #[test]
    fn colour_ssim_is_the_channel_mean() {
        let rgb = RgbImage::from_fn(16, 16, |x, y| Rgb([(x * 9) as u8, (y * 13) as u8, 77]));
        let mut noisy = rgb.clone();
        noisy.put_pixel(5, 5, Rgb([255, 0, 77]));
        let chan = |img: &RgbImage, c: usize| {
            GrayImage::from_fn(16, 16, |x, y| Luma([img.get_pixel(x, y)[c]]))
        };
        let want = (0..3)
            .map(|c| ssim(&chan(&noisy, c), &chan(&rgb, c), 255.0).unwrap())
            .sum::<f64>()
            / 3.0;
        assert!((ssim(&noisy, &rgb, 255.0).unwrap() - want).abs() < 1e-12);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn ssim_matches_window_by_window(w in 11u32..16, h in 11u32..16, seed in any::<u64>()) {
            let mut s = seed | 1;
            let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s >> 56) as u8 };
            let a = GrayImage::from_fn(w, h, |_, _| Luma([next()]));
            let b = GrayImage::from_fn(w, h, |x, y| {
                let v = a.get_pixel(x, y)[0];
                Luma([if next() < 40 { next() } else { v }])
            });
            let got = ssim(&b, &a, 255.0).unwrap();
            let want = reference_ssim(&b, &a, 255.0);
            prop_assert!((got - want).abs() < 1e-10, "{} vs {}", got, want);
            prop_assert!(got <= 1.0 + 1e-12);
        }
    }
}
