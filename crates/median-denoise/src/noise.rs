//! Seeded salt-and-pepper noise with its true mask.
use core_math::rng::SplitMix64;
use image::{GrayImage, ImageBuffer, Luma, Pixel};

use crate::error::{Error, Result, non_empty};
use crate::sample::Sample;

/// An image buffer of pixel type `P`.
type Img<P> = ImageBuffer<P, Vec<<P as Pixel>::Subpixel>>;

/// Salt-and-pepper noise: each sample is, independently with probability `density`, replaced
/// by salt ([`Sample::MAX`]) with probability `salt_ratio`, else by pepper (0).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SaltPepper {
    /// Probability that a sample is hit, in `[0, 1]`.
    pub density: f64,
    /// Share of the hits that are salt, in `[0, 1]` (default 0.5).
    pub salt_ratio: f64,
    /// Seed of the generator (SplitMix64).
    pub seed: u64,
}

impl SaltPepper {
    /// Density `d` with equal salt and pepper.
    pub fn new(density: f64, seed: u64) -> Self {
        SaltPepper {
            density,
            salt_ratio: 0.5,
            seed,
        }
    }

    fn validate(&self) -> Result<()> {
        for (name, v) in [("density", self.density), ("salt_ratio", self.salt_ratio)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "must lie in [0, 1]",
                });
            }
        }
        Ok(())
    }

    /// Corrupts a plane in place; returns the true mask (1 = hit, even where the impulse
    /// equals the original value).
    pub(crate) fn apply_plane<T: Sample>(&self, data: &mut [T], rng: &mut SplitMix64) -> Vec<u8> {
        data.iter_mut()
            .map(|v| {
                if rng.uniform() < self.density {
                    *v = if rng.uniform() < self.salt_ratio {
                        T::MAX
                    } else {
                        T::ZERO
                    };
                    1
                } else {
                    0
                }
            })
            .collect()
    }

    /// Corrupts an image, every channel independently. Returns the noisy image and the true
    /// mask (255 where any channel of the pixel was hit).
    ///
    /// Errors: density or salt ratio outside `[0, 1]`, empty image.
    pub fn apply<P>(&self, img: &Img<P>) -> Result<(Img<P>, GrayImage)>
    where
        P: Pixel,
        P::Subpixel: Sample,
    {
        self.validate()?;
        non_empty(img.width(), img.height())?;
        let mut out = img.clone();
        let mut rng = SplitMix64::new(self.seed);
        let hit = self.apply_plane(&mut out, &mut rng);
        let c = P::CHANNEL_COUNT as usize;
        let mask = hit
            .chunks(c)
            .map(|px| if px.iter().any(|&h| h != 0) { 255 } else { 0 })
            .collect();
        let mask =
            GrayImage::from_raw(img.width(), img.height(), mask).ok_or(Error::SizeMismatch {
                expected: img.dimensions(),
                got: (hit.len() as u32, 1),
            })?;
        Ok((out, mask))
    }
}

/// [`SaltPepper::apply`] on a gray image: returns the noisy image and the true mask.
pub fn salt_and_pepper<T: Sample>(
    img: &Img<Luma<T>>,
    density: f64,
    seed: u64,
) -> Result<(Img<Luma<T>>, GrayImage)> {
    SaltPepper::new(density, seed).apply(img)
}

/// [`SaltPepper::apply`] on a [`DynamicImage`](image::DynamicImage) of 8- or 16-bit samples,
/// keeping its layout.
///
/// Errors: floating-point images, as [`SaltPepper::apply`].
pub fn apply_dynamic(
    img: &image::DynamicImage,
    noise: &SaltPepper,
) -> Result<(image::DynamicImage, GrayImage)> {
    Ok(map_dynamic!(img, |i| noise.apply(i)))
}
