//! Planar RGB images in `f32`, values in [0, 1] (the sRGB-encoded pixel values divided by 255,
//! as the dehazing literature works on them).
use image::RgbImage;

use crate::error::Error;

/// A planar RGB image.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgb {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// R, G, B planes, row-major, values nominally in [0, 1].
    pub c: [Vec<f32>; 3],
}

impl Rgb {
    /// A constant image.
    pub fn filled(width: usize, height: usize, v: [f32; 3]) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            c: [vec![v[0]; n], vec![v[1]; n], vec![v[2]; n]],
        }
    }
    /// Pixels.
    pub fn len(&self) -> usize {
        self.width * self.height
    }
    /// No pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// From an 8-bit image.
    pub fn from_image(img: &RgbImage) -> Self {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let mut c = [vec![0.0; w * h], vec![0.0; w * h], vec![0.0; w * h]];
        for (i, p) in img.pixels().enumerate() {
            for k in 0..3 {
                c[k][i] = f32::from(p[k]) / 255.0;
            }
        }
        Self {
            width: w,
            height: h,
            c,
        }
    }
    /// From any decoded image that has colour (8- or 16-bit, with or without alpha; converted
    /// to 8-bit RGB). `name` labels the error for a grayscale image.
    pub fn from_dynamic(img: &image::DynamicImage, name: &str) -> Result<Self, Error> {
        if !img.color().has_color() {
            return Err(Error::NotColour(
                name.to_string(),
                format!("{:?}", img.color()),
            ));
        }
        Ok(Self::from_image(&img.to_rgb8()))
    }
    /// To an 8-bit image (clamped to [0, 1], rounded).
    pub fn to_image(&self) -> RgbImage {
        let mut out = RgbImage::new(self.width as u32, self.height as u32);
        for (i, p) in out.pixels_mut().enumerate() {
            for k in 0..3 {
                p[k] = (self.c[k][i].clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
        out
    }
    /// Box-averaged by `s` in both directions (edge boxes average what they cover); `s = 1`
    /// copies.
    pub fn downsample(&self, s: usize) -> Rgb {
        let s = s.max(1);
        let (w, h) = (self.width.div_ceil(s), self.height.div_ceil(s));
        let mut out = Rgb::filled(w, h, [0.0; 3]);
        for (dst, src) in out.c.iter_mut().zip(&self.c) {
            *dst = box_downsample(src, self.width, self.height, s).0;
        }
        out
    }

    /// The mean of the three channels, per pixel (the guide image of the filters).
    pub fn gray(&self) -> Vec<f32> {
        let [r, g, b] = &self.c;
        r.iter()
            .zip(g)
            .zip(b)
            .map(|((r, g), b)| (r + g + b) / 3.0)
            .collect()
    }
}

/// Box-averages the `w × h` plane `x` by `s` (the last boxes may be partial); the result and
/// its size.
pub fn box_downsample(x: &[f32], w: usize, h: usize, s: usize) -> (Vec<f32>, usize, usize) {
    let (ws, hs) = (w.div_ceil(s), h.div_ceil(s));
    let mut sum = vec![0.0f32; ws * hs];
    let mut cnt = vec![0u32; ws * hs];
    for y in 0..h {
        for xx in 0..w {
            let k = (y / s) * ws + xx / s;
            sum[k] += x[y * w + xx];
            cnt[k] += 1;
        }
    }
    (
        sum.iter().zip(&cnt).map(|(a, c)| a / *c as f32).collect(),
        ws,
        hs,
    )
}
