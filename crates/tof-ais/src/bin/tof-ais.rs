//! `tof-ais`: simulate the camera with automatic illumination, or meter real frames.
//!
//! ```text
//! tof-ais simulate (SCENE.json | --target MATERIAL --distance M) [--frames N] [--ais on|off]
//!     [--meter paper|near|average|center|saturation-aware] [--power P] [--seed N] [--json]
//! tof-ais meter --depth DEPTH.png --amplitude AMP.png [--meter ...] [--json]
//! ```
//! `--power` is a fraction in (0, 1] or a percentage (> 1, e.g. 51): the fixed power with
//! `--ais off`, the start with `--ais on`; default the driver's power-on 51 %.
//! Real frames: 16-bit gray PNGs of equal size; depth in millimetres (0 = invalid), amplitude
//! in sensor LSB (65535 = saturated). Bad input: one line on stderr, exit 1 (2 for usage).
use std::process::ExitCode;

use core_math::cli::{self, Args};
use serde_json::json;
use tof_ais::meter::{Meter, MeterContext};
use tof_ais::scene::{Camera, Scene};
use tof_ais::sensor::{Frame, PixelStatus, Sensor};
use tof_ais::sim::{Prepared, RunConfig, run, summary};

const USAGE: &str = "usage: tof-ais simulate (SCENE.json | --target MATERIAL --distance M) [--frames N] [--ais on|off]
           [--meter paper|near|average|center|saturation-aware] [--power P] [--seed N] [--json]
       tof-ais meter --depth DEPTH.png --amplitude AMP.png [--meter ...] [--json]
materials: gypsum, plastic, metal, rough_brick, smooth_brick, mirror";

fn simulate_cmd(mut a: Args) -> Result<String, String> {
    let target = a.take("--target")?;
    let distance = a.num("--distance")?;
    let frames = a.num("--frames")?.unwrap_or(60.0);
    let ais = match a.take("--ais")?.as_deref() {
        None | Some("on") => true,
        Some("off") => false,
        Some(o) => return Err(format!("--ais `{o}`: expected on or off")),
    };
    let meter: Meter = a
        .take("--meter")?
        .map_or(Ok(Meter::SaturationAware), |m| m.parse())?;
    let power = a
        .num("--power")?
        .map(|p| if p > 1.0 { p / 100.0 } else { p })
        .unwrap_or(0.51);
    let seed = a.num("--seed")?.unwrap_or(1.0);
    let as_json = a.flag("--json");
    let scene = match (a.first().map(str::to_string), target, distance) {
        (Some(f), None, None) if !f.starts_with('-') => {
            a.remove_first();
            let text = std::fs::read_to_string(&f).map_err(|e| format!("cannot read {f}: {e}"))?;
            serde_json::from_str::<Scene>(&text).map_err(|e| format!("{f}: {e}"))?
        }
        (_, Some(m), Some(d)) => {
            if !(d.is_finite() && d > 0.0) {
                return Err(format!("--distance {d} must be > 0"));
            }
            Scene::flat(&m, d)
        }
        _ => return Err("give a SCENE.json or both --target MATERIAL and --distance M".into()),
    };
    a.done()?;
    if !(frames >= 1.0 && frames.fract() == 0.0 && frames <= 100_000.0) {
        return Err(format!(
            "--frames {frames} must be a whole number in 1..=100000"
        ));
    }
    if !(seed >= 0.0 && seed.fract() == 0.0) {
        return Err(format!("--seed {seed} must be a non-negative integer"));
    }
    let p = Prepared::new(scene, Camera::default()).map_err(|e| e.to_string())?;
    let cfg = RunConfig {
        frames: frames as usize,
        ais,
        meter,
        power,
        seed: seed as u64,
        ..RunConfig::default()
    };
    let r = run(std::slice::from_ref(&p), &[0], &cfg).map_err(|e| e.to_string())?;
    let s = summary(&r);
    let v = json!({ "ais": ais, "meter": meter, "frames": r, "summary": s });
    if as_json {
        serde_json::to_string_pretty(&v).map_err(|e| e.to_string())
    } else {
        let std = s
            .depth_std_m
            .map_or("undefined".to_string(), |v| format!("{:.2} mm", v * 1000.0));
        Ok(format!(
            "{} frames, AIS {}, meter {meter:?}\nlast half: power {:.1} %, reading {:.1} LSB, depth STD {std}, valid {:.1} %, saturated {:.1} %",
            r.len(),
            if ais { "on" } else { "off" },
            s.power * 100.0,
            s.meter_reading,
            s.valid_fraction * 100.0,
            s.saturated_fraction * 100.0
        ))
    }
}

fn load16(path: &str) -> Result<image::ImageBuffer<image::Luma<u16>, Vec<u16>>, String> {
    let img = image::open(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    match img {
        image::DynamicImage::ImageLuma16(b) => Ok(b),
        other => Err(format!(
            "{path}: expected a 16-bit gray PNG, got {:?}",
            other.color()
        )),
    }
}

fn meter_cmd(mut a: Args) -> Result<String, String> {
    let depth = a.take("--depth")?.ok_or("meter needs --depth DEPTH.png")?;
    let amp = a
        .take("--amplitude")?
        .ok_or("meter needs --amplitude AMP.png")?;
    let meter: Meter = a
        .take("--meter")?
        .map_or(Ok(Meter::SaturationAware), |m| m.parse())?;
    let target = a.num("--target")?.unwrap_or(400.0);
    let as_json = a.flag("--json");
    a.done()?;
    let (d, am) = (load16(&depth)?, load16(&amp)?);
    if d.dimensions() != am.dimensions() {
        return Err(format!(
            "depth is {:?} but amplitude is {:?}",
            d.dimensions(),
            am.dimensions()
        ));
    }
    if d.width() == 0 || d.height() == 0 {
        return Err("empty image".into());
    }
    let mut f = Frame {
        width: d.width() as usize,
        height: d.height() as usize,
        depth: vec![],
        amplitude: vec![],
        status: vec![],
    };
    let sensor = Sensor::default();
    for (dv, av) in d.as_raw().iter().zip(am.as_raw()) {
        let (st, dm) = if *av == u16::MAX {
            (PixelStatus::Saturated, f32::NAN)
        } else if *dv == 0 || f64::from(*av) < sensor.min_amplitude {
            (PixelStatus::Invalid, f32::NAN)
        } else {
            (PixelStatus::Valid, f32::from(*dv) / 1000.0)
        };
        f.depth.push(dm);
        f.amplitude.push(f32::from(*av));
        f.status.push(st);
    }
    let ctx = MeterContext {
        target,
        saturation_amplitude: sensor.saturation_amplitude(60.0),
    };
    let reading = meter.read(&f, &ctx);
    let n = f.status.len() as f64;
    let valid = f
        .status
        .iter()
        .filter(|s| **s == PixelStatus::Valid)
        .count() as f64
        / n;
    let sat = f
        .status
        .iter()
        .filter(|s| **s == PixelStatus::Saturated)
        .count() as f64
        / n;
    let v = json!({"meter": meter, "reading_lsb": reading, "valid_fraction": valid, "saturated_fraction": sat});
    if as_json {
        serde_json::to_string_pretty(&v).map_err(|e| e.to_string())
    } else {
        Ok(format!("{reading:.2}"))
    }
}

fn main() -> ExitCode {
    cli::run(
        "tof-ais",
        USAGE,
        &[("simulate", simulate_cmd), ("meter", meter_cmd)],
    )
}
