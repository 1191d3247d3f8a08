//! underwater-enhance case kinds.
use serde_json::{Value, json};
use underwater_enhance::planes::Rgb;
use underwater_enhance::{dcp, formation, hazelines, improved, paper};

use crate::util::root;

/// PSNR (peak 255) and SSIM against the clean image of the input and of every method, on the
/// shipped motorcycle (box-averaged by `"downsample"`) rendered with its Middlebury depth ×
/// `"depth_scale"` in each of `"waters"` (background light after 2 m).
pub fn psnr_table(input: &Value) -> Result<Value, String> {
    let e = |x: underwater_enhance::Error| x.to_string();
    let s = input["downsample"].as_u64().unwrap_or(1).max(1) as usize;
    let scale = input["depth_scale"].as_f64().unwrap_or(1.0) as f32;
    let dir = root().join("testdata/underwater-enhance");
    let open = |f: &str| image::open(dir.join(f)).map_err(|e| format!("{f}: {e}"));
    let full = Rgb::from_image(&open("motorcycle_left.png")?.to_rgb8());
    let mm = open("motorcycle_depth_mm.png")?.to_luma16();
    let depth = formation::depth_from_mm(mm.as_raw(), scale).map_err(e)?;
    let clean = full.downsample(s);
    let (depth, _, _) =
        underwater_enhance::planes::box_downsample(&depth, full.width, full.height, s);
    let waters = input["waters"].as_array().ok_or("input has no `waters`")?;
    let score = |x: &Rgb| -> Result<(f64, f64), String> {
        let (a, b) = (x.to_image(), clean.to_image());
        Ok((
            core_math::metrics::psnr(&a, &b, 255.0).map_err(|e| e.to_string())?,
            core_math::metrics::ssim(&a, &b, 255.0).map_err(|e| e.to_string())?,
        ))
    };
    let names = [
        "input",
        "dcp",
        "udcp",
        "hazelines",
        "paper",
        "tuned",
        "per_channel",
    ];
    let mut table: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); names.len()];
    for w in waters {
        let w = formation::water(w.as_str().ok_or("a water name")?).map_err(e)?;
        let (hazy, _) = formation::render(&clean, &depth, &w, 2.0).map_err(e)?;
        let p = dcp::DcpParams::default();
        let results = [
            hazy.clone(),
            dcp::dcp(&hazy, &p).map_err(e)?.image,
            dcp::udcp(&hazy, &p).map_err(e)?.image,
            hazelines::hazelines(&hazy, &hazelines::HazeLinesParams::default())
                .map_err(e)?
                .image,
            paper::enhance(&hazy, &paper::PaperParams::default())
                .map_err(e)?
                .image,
            paper::enhance(&hazy, &paper::PaperParams::tuned())
                .map_err(e)?
                .image,
            improved::enhance(&hazy, &improved::ImprovedParams::default())
                .map_err(e)?
                .image,
        ];
        for (row, r) in table.iter_mut().zip(&results) {
            let (ps, ss) = score(r)?;
            row.0.push(ps);
            row.1.push(ss);
        }
    }
    let mut out = serde_json::Map::new();
    for (name, (ps, ss)) in names.iter().zip(table) {
        out.insert(name.to_string(), json!({ "psnr": ps, "ssim": ss }));
    }
    Ok(Value::Object(out))
}
