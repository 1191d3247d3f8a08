//! median-denoise case kinds.
use image::{GrayImage, ImageBuffer, Luma};
use median_denoise::noise::salt_and_pepper;
use median_denoise::{Method, denoise, synth};
use serde_json::{Value, json};

use crate::util::gray_test_image;

/// Our standard median (3 × 3, 5 × 5) on recorded inputs: compared with OpenCV's
/// `medianBlur` (8- and 16-bit, replicated border).
pub fn median_peer(input: &Value) -> Result<Value, String> {
    let cases = input["cases"].as_array().ok_or("input has no `cases`")?;
    let mut outs = Vec::new();
    for c in cases {
        let w = c["width"].as_u64().ok_or("width")? as u32;
        let h = c["height"].as_u64().ok_or("height")? as u32;
        let k = c["ksize"].as_u64().ok_or("ksize")? as usize;
        let px: Vec<u64> = c["input"]
            .as_array()
            .ok_or("input")?
            .iter()
            .map(|v| v.as_u64().unwrap_or(u64::MAX))
            .collect();
        let m = Method::Median { size: k };
        let out: Vec<u64> = if c["depth"].as_u64() == Some(16) {
            let img: ImageBuffer<Luma<u16>, Vec<u16>> =
                ImageBuffer::from_raw(w, h, px.iter().map(|&v| v as u16).collect())
                    .ok_or("size")?;
            let d = denoise(&img, &m).map_err(|e| e.to_string())?;
            d.image.into_raw().into_iter().map(u64::from).collect()
        } else {
            let img =
                GrayImage::from_raw(w, h, px.iter().map(|&v| v as u8).collect()).ok_or("size")?;
            let d = denoise(&img, &m).map_err(|e| e.to_string())?;
            d.image.into_raw().into_iter().map(u64::from).collect()
        };
        outs.push(json!(out));
    }
    Ok(json!({ "outputs": outs }))
}

/// PSNR (peak 255) and SSIM of every method at each density on one image: a shipped image
/// (`"image": "camera"`, optional `"crop": [x, y, w, h]`) or a generated one (`"fringes"`,
/// `"stripes"`, with `"size": [w, h]`).
pub fn psnr_table(input: &Value) -> Result<Value, String> {
    let name = input["image"].as_str().ok_or("input has no `image`")?;
    let size = |i: usize, d: u64| input["size"][i].as_u64().unwrap_or(d) as u32;
    let img = match name {
        "fringes" => synth::fringes(size(0, 128), size(1, 96), 3).map_err(|e| e.to_string())?,
        "stripes" => {
            synth::stripes(&synth::StripeParams {
                width: size(0, 128),
                height: size(1, 96),
                ..Default::default()
            })
            .map_err(|e| e.to_string())?
            .image
        }
        n => {
            let full = gray_test_image(n)?;
            match input["crop"].as_array() {
                Some(c) => {
                    let v: Vec<u32> = c.iter().map(|x| x.as_u64().unwrap_or(0) as u32).collect();
                    let [x, y, w, h] = v[..] else {
                        return Err(format!("`crop` must be [x, y, w, h], got {c:?}"));
                    };
                    image::imageops::crop_imm(&full, x, y, w, h).to_image()
                }
                None => full,
            }
        }
    };
    let densities = super::f64s(input, "densities")?;
    let seed = input["seed"].as_u64().unwrap_or(1);
    let mut out = serde_json::Map::new();
    for m in Method::all() {
        let mut psnr = Vec::new();
        let mut ssim = Vec::new();
        for (j, &d) in densities.iter().enumerate() {
            let (noisy, _) =
                salt_and_pepper(&img, d, seed + j as u64).map_err(|e| e.to_string())?;
            let o = denoise(&noisy, &m).map_err(|e| e.to_string())?;
            psnr.push(core_math::metrics::psnr(&o.image, &img, 255.0).map_err(|e| e.to_string())?);
            ssim.push(core_math::metrics::ssim(&o.image, &img, 255.0).map_err(|e| e.to_string())?);
        }
        out.insert(m.name(), json!({ "psnr": psnr, "ssim": ssim }));
    }
    Ok(Value::Object(out))
}
