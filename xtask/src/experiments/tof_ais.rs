//! tof-ais: Fig. 2(a)/(b), AIS on vs off per meter, the step response, the two traps.
use std::path::Path;

use core_math::validate::ParamGuard;
use tof_ais::Error;
use tof_ais::meter::Meter;
use tof_ais::scene::{Camera, Scene};
use tof_ais::sensor::{Sensor, render};
use tof_ais::sim::{
    Prepared, RunConfig, Summary, accuracy, compare_meters, frames_to_settle, run as run_loop,
    summary, temporal_std,
};

use crate::plot::{Series, line_chart};
use crate::report::{Cell, Report, Table, int, num, percent};
use crate::reproduce::Scope;
use crate::util::err;

/// (power fraction, value) pairs of one curve.
type Curve = Vec<(f64, f64)>;

/// One frame of a flat `material` target at `d` metres at `power`, noise seeded.
fn flat_frame(material: &str, d: f64, power: f64, seed: u64) -> Result<(Prepared, f64), Error> {
    let s = Sensor::default();
    let p = Prepared::new(Scene::flat(material, d), Camera::default())?;
    let mut rng = core_math::rng::FastNormal::new(seed);
    let f = render(
        &s,
        &p.geometry,
        p.camera.width,
        power,
        p.scene.ambient_lsb,
        &mut rng,
    );
    let spatial = accuracy(&p, &f).depth_std_m.unwrap_or(f64::NAN);
    Ok((p, spatial))
}

/// Fig. 2(a): (distance, spatial STD eq. 1-2, temporal STD) for gypsum at fixed `power`.
fn std_vs_distance(distances: &[f64], power: f64) -> Result<Vec<(f64, f64, f64)>, Error> {
    let s = Sensor::default();
    let mut out = Vec::new();
    for &d in distances {
        let (p, spatial) = flat_frame("gypsum", d, power, 5)?;
        let temporal = temporal_std(&p, &s, power, 30, 6).unwrap_or(f64::NAN);
        out.push((d, spatial, temporal));
    }
    Ok(out)
}

/// Fig. 2(b): per material, (power, spatial STD) at `distance`.
fn std_vs_power(
    materials: &[&str],
    powers: &[f64],
    distance: f64,
) -> Result<Vec<(String, Curve)>, Error> {
    let mut out = Vec::new();
    for m in materials {
        let mut row = Vec::new();
        for &pw in powers {
            row.push((pw, flat_frame(m, distance, pw, 9)?.1));
        }
        out.push((m.to_string(), row));
    }
    Ok(out)
}

/// AIS on (per meter) vs off (power-on default): mean depth STD over the last half of 40
/// frames, per distance, for a `material` target filling the view.
fn ais_vs_distance(material: &str, distances: &[f64]) -> Result<Vec<(f64, f64, Vec<f64>)>, Error> {
    let mut out = Vec::new();
    for &d in distances {
        let p = Prepared::new(Scene::flat(material, d), Camera::default())?;
        let std = |cfg: RunConfig| -> Result<f64, Error> {
            Ok(
                summary(&run_loop(std::slice::from_ref(&p), &[0], &cfg.check()?)?)
                    .depth_std_m
                    .unwrap_or(f64::NAN),
            )
        };
        let off = std(RunConfig {
            ais: false,
            frames: 10,
            ..RunConfig::default()
        })?;
        let on = Meter::ALL
            .iter()
            .map(|&meter| {
                std(RunConfig {
                    meter,
                    frames: 40,
                    ..RunConfig::default()
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        out.push((d, off, on));
    }
    Ok(out)
}

/// A step response: per-frame power, and the frames until the power stays within ±2 % of its
/// final value, from power-on and after the step.
struct Step {
    powers: Vec<f64>,
    from_power_on: Option<usize>,
    after_step: Option<usize>,
}

/// Step response: gypsum at 1.3 m for 30 frames, then at 1.5 m (both reachable with the
/// 48-100 % power range at the 400 LSB target).
fn step_response(meter: Meter) -> Result<Step, Error> {
    let near = Prepared::new(Scene::flat("gypsum", 1.3), Camera::default())?;
    let far = Prepared::new(Scene::flat("gypsum", 1.5), Camera::default())?;
    let cfg = RunConfig {
        meter,
        frames: 60,
        ..RunConfig::default()
    }
    .check()?;
    let r = run_loop(&[near, far], &[0, 30], &cfg)?;
    Ok(Step {
        powers: r.iter().map(|f| f.power).collect(),
        from_power_on: frames_to_settle(&r[..30], 0, 0.02),
        after_step: frames_to_settle(&r, 30, 0.02),
    })
}

/// Runs the experiments.
pub fn run(out: &Path, _scope: Scope) -> Result<Report, String> {
    let s = Sensor::default();
    let mut r = Report::new("tof-ais", "tof-ais: reproduction");
    r.text(format!(
        "Written by `cargo xtask reproduce tof-ais`. Simulated OPT8241-class camera \
         (320 × 240, 74.4° × 59.3°), {:.0} MHz modulation ({:.2} m unambiguous), κ = {} LSB·m², 4 e⁻/LSB, \
         {} LSB read noise, 12-bit samples and phase, ambient 60 LSB; power fraction 48-100 % on the CDK's \
         8-bit register (power-on 51 %); loop target 400 LSB, PI in logarithms (K = 0.25, 0.3/frame). \
         Depth STD = eqs. 1-2 over the object of interest (sample STD of measured − true depth).",
        s.f_mod / 1e6,
        s.unambiguous_range(),
        s.kappa,
        s.read_noise_lsb
    ));
    fig2a(&mut r, out, &s)?;
    fig2b(&mut r, out)?;
    ais_on_off(&mut r, out)?;
    step(&mut r, out)?;
    traps(&mut r)?;
    Ok(r)
}

/// The position of `m` in [`Meter::ALL`].
fn index_of(m: Meter) -> Result<usize, String> {
    Meter::ALL
        .iter()
        .position(|x| *x == m)
        .ok_or_else(|| format!("{} is not in Meter::ALL", m.name()))
}

/// Fig. 2(a): depth STD against distance at a fixed power.
fn fig2a(r: &mut Report, out: &Path, s: &Sensor) -> Result<(), String> {
    // Fig. 2(a)
    let dists: Vec<f64> = (1..=12).map(|k| 0.25 * k as f64 + 0.25).collect();
    let a = std_vs_distance(&dists, 0.51).map_err(err)?;
    r.heading("Fig. 2(a): gypsum filling the view, fixed power 51 %");
    let mut t = Table::new(
        "fig2a",
        [
            "distance (m)",
            "STD eq. 1-2 (mm)",
            "mean temporal STD (mm)",
            "Lange-Seitz at the centre (mm)",
        ],
    );
    for &(d, sp, tp) in &a {
        let amp = s.kappa * 0.51 * 0.85 / (d * d);
        let pred = s.predicted_sigma(amp, 60.0 + s.dark_lsb + amp);
        t.row([
            num(d, 2),
            num(sp * 1e3, 2),
            num(tp * 1e3, 2),
            num(pred * 1e3, 2),
        ]);
    }
    r.table(t);
    line_chart(
        &out.join("tof-ais-fig2a.png"),
        "Fig. 2(a): depth STD vs distance, gypsum, 51 % power",
        "distance (m)",
        "STD (mm)",
        &[
            Series {
                name: "STD eq. 1-2".into(),
                points: a.iter().map(|p| (p.0, p.1 * 1e3)).collect(),
            },
            Series {
                name: "temporal STD".into(),
                points: a.iter().map(|p| (p.0, p.2 * 1e3)).collect(),
            },
        ],
        false,
    )?;
    r.figure("tof-ais-fig2a.png", "Fig. 2(a)");
    Ok(())
}

/// Fig. 2(b): depth STD against power for five materials.
fn fig2b(r: &mut Report, out: &Path) -> Result<(), String> {
    // Fig. 2(b)
    let powers: Vec<f64> = (0..=13).map(|k| 0.48 + 0.04 * k as f64).collect();
    let mats = ["gypsum", "plastic", "metal", "rough_brick", "smooth_brick"];
    let b = std_vs_power(&mats, &powers, 1.5).map_err(err)?;
    r.heading("Fig. 2(b): materials at 1.5 m vs power");
    let mut cols = vec!["power (%)".to_string()];
    cols.extend(b.iter().map(|(m, _)| format!("{m} (mm)")));
    let mut t = Table::new("fig2b", cols);
    for (k, p) in powers.iter().enumerate() {
        let mut row = vec![num(p * 100.0, 0)];
        row.extend(b.iter().map(|(_, c)| num(c[k].1 * 1e3, 2)));
        t.row(row);
    }
    r.table(t);
    let series: Vec<Series> = b
        .iter()
        .map(|(m, row)| Series {
            name: m.clone(),
            points: row.iter().map(|(p, v)| (p * 100.0, v * 1e3)).collect(),
        })
        .collect();
    line_chart(
        &out.join("tof-ais-fig2b.png"),
        "Fig. 2(b): depth STD vs power at 1.5 m",
        "power (%)",
        "STD (mm)",
        &series,
        true,
    )?;
    r.figure("tof-ais-fig2b.png", "Fig. 2(b)");
    r.text(
        "Smooth, specular materials (metal, plastic, smooth brick) image worse off-axis than their \
         albedo suggests: most of their light leaves in the mirror direction, as the paper observes.",
    );
    Ok(())
}

/// AIS on (every meter) against off, 0.5-3 m.
fn ais_on_off(r: &mut Report, out: &Path) -> Result<(), String> {
    // AIS on vs off
    let dists: Vec<f64> = (0..=10).map(|k| 0.5 + 0.25 * k as f64).collect();
    let c = ais_vs_distance("rough_brick", &dists).map_err(err)?;
    r.heading("AIS on vs off: rough brick filling the view, 0.5-3 m");
    r.text("Depth STD (mm), mean over the last 20 of 40 frames; off = the power-on 51 %.");
    let mut cols = vec!["distance (m)".to_string(), "AIS off".into()];
    cols.extend(Meter::ALL.iter().map(|m| m.name().to_string()));
    let mut t = Table::new("ais-vs-distance", cols);
    for (d, off, on) in &c {
        let mut row = vec![num(*d, 2), num(off * 1e3, 2)];
        row.extend(on.iter().map(|v| num(v * 1e3, 2)));
        t.row(row);
    }
    r.table(t);
    let mut series = vec![Series {
        name: "AIS off (51 %)".into(),
        points: c.iter().map(|x| (x.0, x.1 * 1e3)).collect(),
    }];
    for (k, m) in Meter::ALL.iter().enumerate() {
        series.push(Series {
            name: format!("AIS on, {}", m.name()),
            points: c.iter().map(|x| (x.0, x.2[k] * 1e3)).collect(),
        });
    }
    line_chart(
        &out.join("tof-ais-ais-vs-distance.png"),
        "Depth STD vs distance, rough brick: AIS on vs off",
        "distance (m)",
        "STD (mm)",
        &series,
        true,
    )?;
    r.figure("tof-ais-ais-vs-distance.png", "AIS on vs off");
    let (ours, avg) = (index_of(Meter::SaturationAware)?, index_of(Meter::Average)?);
    let (d3, off3, on3) = c.last().ok_or("no distances")?;
    r.text(format!(
        "On a uniform target the mean-based meters agree: they lower the power where the target \
         is near and bright (reading held at 400 LSB) and raise it to the maximum where it is far: \
         at {d3} m the STD falls from {:.1} mm (fixed 51 %) to {:.1} mm ({:.2}×). The \
         saturation-aware meter instead uses the highest power that keeps the target unsaturated, \
         so it is also best near ({:.1} vs {:.1} mm at {} m).",
        off3 * 1e3,
        on3[ours] * 1e3,
        on3[ours] / off3,
        c[0].2[ours] * 1e3,
        c[0].2[avg] * 1e3,
        c[0].0
    ));
    Ok(())
}

/// The loop's step response per meter.
fn step(r: &mut Report, out: &Path) -> Result<(), String> {
    // step response
    r.heading("Step response: gypsum 1.3 m → 1.5 m at frame 30");
    r.text("Frames until the power stays within ±2 % of its final value.");
    let mut t = Table::new(
        "step-response",
        ["meter", "from power-on", "after the step"],
    );
    let mut series = Vec::new();
    for m in Meter::ALL {
        let step = step_response(m).map_err(err)?;
        let f = |v: Option<usize>| v.map_or(Cell::Text("never".into()), int);
        t.row([
            Cell::Text(m.name().into()),
            f(step.from_power_on),
            f(step.after_step),
        ]);
        if m == Meter::SaturationAware || m == Meter::Average {
            series.push(Series {
                name: format!("power, {}", m.name()),
                points: step
                    .powers
                    .iter()
                    .enumerate()
                    .map(|(k, p)| (k as f64, p * 100.0))
                    .collect(),
            });
        }
    }
    r.table(t);
    line_chart(
        &out.join("tof-ais-step.png"),
        "Step response: power per frame (target moved 1.3 m → 1.5 m at frame 30)",
        "frame",
        "power (%)",
        &series,
        false,
    )?;
    r.figure("tof-ais-step.png", "Step response");
    Ok(())
}

/// The two scenes that trap frame-wide meters.
fn traps(r: &mut Report) -> Result<(), String> {
    // the two traps
    let mut traps = Vec::new();
    for (name, scene, what) in [
        (
            "mirror",
            Scene::mirror(),
            "dark rough-brick box at 0.7 m (object of interest), mirror-like panel at 2 m, gypsum wall at 2.6 m",
        ),
        (
            "bright-near",
            Scene::bright_near(),
            "white plastic sphere at 0.75 m (object of interest), dark brick wall at 2.5 m",
        ),
    ] {
        let res = compare_meters(scene, &Meter::ALL).map_err(err)?;
        r.heading(format!("Scene `{name}`: {what}"));
        let mut t = Table::new(
            format!("scene-{name}"),
            [
                "meter",
                "power (%)",
                "object STD (mm)",
                "object valid (%)",
                "object saturated (%)",
                "frame saturated (%)",
            ],
        );
        for (m, s, sat) in &res {
            t.row([
                Cell::Text(m.name().into()),
                num(s.power * 100.0, 1),
                s.depth_std_m.map_or(Cell::Missing, |v| num(v * 1e3, 2)),
                num(s.valid_fraction * 100.0, 1),
                num(s.saturated_fraction * 100.0, 1),
                num(sat * 100.0, 1),
            ]);
        }
        r.table(t);
        traps.push(res);
    }
    let ours = index_of(Meter::SaturationAware)?;
    let (m, b) = (&traps[0], &traps[1]);
    let std = |r: &[(Meter, Summary, f64)], k: usize| r[k].1.depth_std_m.unwrap_or(f64::NAN);
    let worst = (0..Meter::ALL.len())
        .map(|k| std(m, k))
        .fold(0.0f64, f64::max);
    let sat = (0..Meter::ALL.len())
        .map(|k| b[k].1.saturated_fraction)
        .fold(0.0f64, f64::max);
    r.text(format!(
        "In `mirror` the saturation-aware meter gives the dark box the most light it can use (STD {:.2} mm); the worst \
         meter leaves it at {:.2} mm ({:.2}×). In `bright-near` the meters that average the dark wall raise the power and \
         saturate up to {} of the sphere; ours keeps it unsaturated ({}). Only the saturation-aware meter is \
         right in both.",
        std(m, ours) * 1e3,
        worst * 1e3,
        worst / std(m, ours),
        percent(sat, 0).render(),
        percent(b[ours].1.saturated_fraction, 1).render()
    ));
    Ok(())
}
