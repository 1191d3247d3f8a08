//! The paper's experiments on the simulated camera, for `cargo xtask reproduce tof-ais`.
use crate::Error;
use crate::meter::Meter;
use crate::scene::{Camera, Scene};
use crate::sensor::{Sensor, render};
use crate::sim::{Prepared, RunConfig, accuracy, frames_to_settle, run, summary, temporal_std};

/// (power fraction, value) pairs of one curve.
pub type Curve = Vec<(f64, f64)>;

/// A step response: per-frame (power, reading), frames to settle from power-on and after the step.
pub type StepResponse = (Curve, Option<usize>, Option<usize>);

/// Every meter, in report order.
pub const METERS: [Meter; 5] = [
    Meter::PaperDwam,
    Meter::NearDwam,
    Meter::Average,
    Meter::CenterWeighted,
    Meter::SaturationAware,
];

/// The meter's command-line name.
pub fn meter_name(m: Meter) -> &'static str {
    match m {
        Meter::PaperDwam => "paper",
        Meter::NearDwam => "near",
        Meter::Average => "average",
        Meter::CenterWeighted => "center",
        Meter::SaturationAware => "saturation-aware",
    }
}

/// The mirror scene (`crates/tof-ais/scenes/mirror.json`): a dark rough-brick box 0.7 m away left
/// of centre (the object of interest), a mirror-like panel at 2 m filling the right half, a
/// gypsum wall at 2.6 m.
pub fn mirror_scene() -> Scene {
    serde_json::from_str(include_str!("../scenes/mirror.json"))
        .expect("the shipped mirror scene parses")
}

/// The bright-near scene (`crates/tof-ais/scenes/bright-near.json`): a white plastic sphere 0.75 m
/// away (the object of interest) before a dark brick wall at 2.5 m.
pub fn bright_near_scene() -> Scene {
    serde_json::from_str(include_str!("../scenes/bright-near.json"))
        .expect("the shipped scene parses")
}

/// Fig. 2(a): (distance, spatial STD eq. 1-2, temporal STD) for gypsum at fixed `power`.
pub fn std_vs_distance(distances: &[f64], power: f64) -> Result<Vec<(f64, f64, f64)>, Error> {
    let s = Sensor::default();
    let mut out = Vec::new();
    for &d in distances {
        let p = Prepared::new(Scene::flat("gypsum", d), Camera::default())?;
        let mut rng = core_math::rng::FastNormal::new(5);
        let f = render(
            &s,
            &p.geometry,
            p.camera.width,
            power,
            p.scene.ambient_lsb,
            &mut rng,
        );
        let spatial = accuracy(&p, &f).depth_std_m.unwrap_or(f64::NAN);
        let temporal = temporal_std(&p, &s, power, 30, 6).unwrap_or(f64::NAN);
        out.push((d, spatial, temporal));
    }
    Ok(out)
}

/// Fig. 2(b): per material, (power, spatial STD) at `distance`.
pub fn std_vs_power(
    materials: &[&str],
    powers: &[f64],
    distance: f64,
) -> Result<Vec<(String, Curve)>, Error> {
    let s = Sensor::default();
    let mut out = Vec::new();
    for m in materials {
        let p = Prepared::new(Scene::flat(m, distance), Camera::default())?;
        let mut row = Vec::new();
        for &pw in powers {
            let mut rng = core_math::rng::FastNormal::new(9);
            let f = render(
                &s,
                &p.geometry,
                p.camera.width,
                pw,
                p.scene.ambient_lsb,
                &mut rng,
            );
            row.push((pw, accuracy(&p, &f).depth_std_m.unwrap_or(f64::NAN)));
        }
        out.push((m.to_string(), row));
    }
    Ok(out)
}

/// AIS on (per meter) vs off (power-on default): mean depth STD over the last half of 40
/// frames, per distance, for a `material` target filling the view.
pub fn ais_vs_distance(
    material: &str,
    distances: &[f64],
) -> Result<Vec<(f64, f64, Vec<f64>)>, Error> {
    let mut out = Vec::new();
    for &d in distances {
        let p = Prepared::new(Scene::flat(material, d), Camera::default())?;
        let off = summary(&run(
            std::slice::from_ref(&p),
            &[0],
            &RunConfig {
                ais: false,
                frames: 10,
                ..RunConfig::default()
            },
        )?)
        .depth_std_m
        .unwrap_or(f64::NAN);
        let mut on = Vec::new();
        for m in METERS {
            let r = run(
                std::slice::from_ref(&p),
                &[0],
                &RunConfig {
                    meter: m,
                    frames: 40,
                    ..RunConfig::default()
                },
            )?;
            on.push(summary(&r).depth_std_m.unwrap_or(f64::NAN));
        }
        out.push((d, off, on));
    }
    Ok(out)
}

/// Step response: gypsum at 1.3 m for 30 frames, then at 1.5 m (both reachable with the
/// 48-100 % power range at the 400 LSB target); (per-frame power, reading) and the frames
/// until the power stays within ±2 % of its final value, from the start and after the change.
pub fn step_response(meter: Meter) -> Result<StepResponse, Error> {
    let near = Prepared::new(Scene::flat("gypsum", 1.3), Camera::default())?;
    let far = Prepared::new(Scene::flat("gypsum", 1.5), Camera::default())?;
    let cfg = RunConfig {
        meter,
        frames: 60,
        ..RunConfig::default()
    };
    let r = run(&[near, far], &[0, 30], &cfg)?;
    Ok((
        r.iter().map(|f| (f.power, f.meter_reading)).collect(),
        frames_to_settle(&r[..30], 0, 0.02),
        frames_to_settle(&r, 30, 0.02),
    ))
}

/// A scene per meter: (meter, summary of the last half of 40 frames on the object of
/// interest, saturated fraction of the whole frame at the end).
pub fn per_meter(
    scene: Scene,
    meters: &[Meter],
) -> Result<Vec<(Meter, crate::sim::Summary, f64)>, Error> {
    let p = Prepared::new(scene, Camera::default())?;
    let mut out = Vec::new();
    for &m in meters {
        let cfg = RunConfig {
            meter: m,
            frames: 40,
            ..RunConfig::default()
        };
        let r = run(std::slice::from_ref(&p), &[0], &cfg)?;
        let last = r.last().map_or(cfg.power, |f| f.power);
        let mut rng = core_math::rng::FastNormal::new(77);
        let f = render(
            &cfg.sensor,
            &p.geometry,
            p.camera.width,
            last,
            p.scene.ambient_lsb,
            &mut rng,
        );
        let sat = f
            .status
            .iter()
            .filter(|s| **s == crate::sensor::PixelStatus::Saturated)
            .count() as f64
            / f.status.len() as f64;
        out.push((m, summary(&r), sat));
    }
    Ok(out)
}
