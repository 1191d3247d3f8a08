//! tof-ais case kinds.
use core_math::validate::ParamGuard;
use serde_json::{Value, json};
use tof_ais::scene::{Camera, Scene};
use tof_ais::sim::{Prepared, RunConfig, run};

/// A closed-loop run on a scene (small camera to keep it quick): per-frame power and reading.
pub fn closed_loop(input: &Value) -> Result<Value, String> {
    let scene: Scene = serde_json::from_value(input["scene"].clone()).map_err(|e| e.to_string())?;
    let meter = input["meter"]
        .as_str()
        .unwrap_or("saturation-aware")
        .parse()
        .map_err(|e: tof_ais::Error| e.to_string())?;
    let cam = Camera {
        width: 80,
        height: 60,
        ..Camera::default()
    };
    let p = Prepared::new(scene, cam).map_err(|e| e.to_string())?;
    let frames = input["frames"].as_u64().unwrap_or(20) as usize;
    let r = run(
        std::slice::from_ref(&p),
        &[0],
        &RunConfig {
            meter,
            frames,
            ..RunConfig::default()
        }
        .check()
        .map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    Ok(json!({
        "power": r.iter().map(|f| f.power).collect::<Vec<_>>(),
        "meter_reading": r.iter().map(|f| f.meter_reading).collect::<Vec<_>>(),
        "depth_std_m": r.iter().map(|f| f.accuracy.depth_std_m).collect::<Vec<_>>(),
    }))
}
