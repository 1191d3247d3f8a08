//! The one dispatch from a [`image::DynamicImage`] to the typed buffers the filters take.

/// Runs `$body` on the typed buffer `$i` of every 8- and 16-bit layout of `$img`; `$body`
/// yields `(buffer of the same layout, extra)` and the macro yields `(DynamicImage, extra)`.
/// Floating-point images return `Error::Unsupported` from the enclosing function.
macro_rules! map_dynamic {
    ($img:expr, |$i:ident| $body:expr) => {{
        use image::DynamicImage as D;
        match $img {
            D::ImageLuma8($i) => $body.map(|(a, x)| (D::ImageLuma8(a), x))?,
            D::ImageLumaA8($i) => $body.map(|(a, x)| (D::ImageLumaA8(a), x))?,
            D::ImageRgb8($i) => $body.map(|(a, x)| (D::ImageRgb8(a), x))?,
            D::ImageRgba8($i) => $body.map(|(a, x)| (D::ImageRgba8(a), x))?,
            D::ImageLuma16($i) => $body.map(|(a, x)| (D::ImageLuma16(a), x))?,
            D::ImageLumaA16($i) => $body.map(|(a, x)| (D::ImageLumaA16(a), x))?,
            D::ImageRgb16($i) => $body.map(|(a, x)| (D::ImageRgb16(a), x))?,
            D::ImageRgba16($i) => $body.map(|(a, x)| (D::ImageRgba16(a), x))?,
            other => {
                return Err($crate::Error::Unsupported(format!(
                    "{:?} (8- or 16-bit integer samples only)",
                    other.color()
                )));
            }
        }
    }};
}
