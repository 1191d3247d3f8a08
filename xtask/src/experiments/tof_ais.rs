//! tof-ais: Fig. 2(a)/(b), AIS on vs off per meter, the step response, the two traps.
use std::path::Path;

use core_math::validate::ParamGuard;
use tof_ais::Error;
use tof_ais::exposure::IntegrationRange;
use tof_ais::meter::MeterKind as Meter;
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

/// The targets each meter is tried at (LSB): its statistic's set point, from a quarter of
/// the default sensor's clip level (~2000 LSB with 60 LSB ambient) to just under it.
const TARGET_GRID: [f64; 9] = [
    200.0, 300.0, 400.0, 600.0, 800.0, 1000.0, 1200.0, 1400.0, 1600.0,
];

/// The tuning set the targets are chosen on (material, distance m): declared with the
/// held-out set below, before either was run, and disjoint from it.
const TUNING: [(&str, f64); 6] = [
    ("gypsum", 0.75),
    ("gypsum", 1.5),
    ("plastic", 0.75),
    ("rough_brick", 1.25),
    ("smooth_brick", 0.75),
    ("metal", 1.5),
];

/// The held-out distances (the 0.5, 1, 2, 3 m) and materials.
const HELD_OUT_DISTANCES: [f64; 4] = [0.5, 1.0, 2.0, 3.0];
const HELD_OUT_MATERIALS: [&str; 5] = ["gypsum", "plastic", "metal", "rough_brick", "smooth_brick"];

/// A tuning or held-out score: the depth STD over the last half of 40 frames on a flat
/// target (m), `None` when more than 1 % of the target saturates (a setting that clips the
/// object of interest is out, however smooth the rest).
/// With `integration` the loop also controls the integration time (the default range).
fn scored(
    meter: Meter,
    target: f64,
    material: &str,
    d: f64,
    integration: bool,
) -> Result<Option<f64>, Error> {
    Ok(scored_at(meter, target, material, d, integration)?.0)
}

/// [`scored`], and whether the exposure sat at its top (full power, and with `integration`
/// the longest time too) over the last half.
fn scored_at(
    meter: Meter,
    target: f64,
    material: &str,
    d: f64,
    integration: bool,
) -> Result<(Option<f64>, bool), Error> {
    let p = Prepared::new(Scene::flat(material, d), Camera::default())?;
    let range = IntegrationRange::default();
    let cfg = RunConfig {
        meter,
        frames: 40,
        params: tof_ais::ais::AisParams {
            target: Some(target),
            ..Default::default()
        },
        integration: integration.then_some(range),
        ..RunConfig::default()
    }
    .check()?;
    let s = summary(&run_loop(std::slice::from_ref(&p), &[0], &cfg)?);
    let top = s.power >= 0.99 && (!integration || s.integration_us >= 0.99 * range.max_us);
    Ok((s.depth_std_m.filter(|_| s.saturated_fraction <= 0.01), top))
}

/// The comparison of meters at one operating point each: every meter's target swept on the
/// tuning set, the best kept, then scored on the held-out set.
fn fair(r: &mut Report, integration: bool) -> Result<(), String> {
    let (tag, how) = if integration {
        ("-integration", "power and integration time")
    } else {
        ("", "power only")
    };
    r.heading(format!(
        "Meters compared fairly ({how}): each at its best target"
    ));
    if integration {
        r.text(
            "The same comparison with the loop controlling the integration time as well (power \
             first, then 100-2000 µs in 10 µs steps; the same grid, sets and seeds).",
        );
    } else {
        r.text(format!(
            "A meter's reading is a statistic in LSB and the loop drives it to a target; comparing meters at their default targets (400 LSB for the means, 80 % of the clip level for the saturation-aware percentile) would compare set points, not metering. Here every meter's target is chosen from {{{}}} LSB on a tuning set (flat {}), by the mean depth STD over the last 20 of 40 frames, a target that saturates more than 1 % of the object counting as failed; then each meter runs at its chosen target on the held-out set (the five materials at 0.5, 1, 2 and 3 m, none of them in the tuning set), seeds fixed. Both sets were fixed in the code before the sweep was first run.",
            TARGET_GRID.map(|t| format!("{t:.0}")).join(", "),
            TUNING
                .iter()
                .map(|(m, d)| format!("{m} {d} m"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let mut sweep = Table::new(
        format!("fair-sweep{tag}"),
        std::iter::once("meter".to_string())
            .chain(TARGET_GRID.iter().map(|t| format!("{t:.0} LSB (mm)")))
            .chain(std::iter::once("chosen (LSB)".to_string())),
    );
    let mut chosen = Vec::new();
    for m in Meter::ALL {
        let mut row = vec![Cell::Text(m.name().into())];
        let mut best = (f64::INFINITY, f64::NAN);
        for &t in &TARGET_GRID {
            let mut sum = 0.0;
            let mut failed = false;
            for &(mat, d) in &TUNING {
                match scored(m, t, mat, d, integration).map_err(err)? {
                    Some(v) => sum += v,
                    None => failed = true,
                }
            }
            let mean = sum / TUNING.len() as f64;
            row.push(if failed {
                Cell::Text("saturates".into())
            } else {
                num(mean * 1e3, 3)
            });
            if !failed && mean < best.0 {
                best = (mean, t);
            }
        }
        row.push(num(best.1, 0));
        sweep.row(row);
        chosen.push((m, best.1));
    }
    r.text("Tuning set: mean depth STD (mm) per target.");
    r.table(sweep);
    let mut held = Table::new(
        format!("fair-held-out{tag}"),
        ["material", "distance (m)"]
            .into_iter()
            .map(String::from)
            .chain(Meter::ALL.iter().map(|m| format!("{} (mm)", m.name())))
            .chain(["lowest".to_string(), "margin to the next".to_string()]),
    );
    let (mut wins, mut ties, mut full_power_ties) =
        (vec![0usize; Meter::ALL.len()], 0usize, 0usize);
    for mat in HELD_OUT_MATERIALS {
        for d in HELD_OUT_DISTANCES {
            let mut row = vec![Cell::Text(mat.into()), num(d, 1)];
            let mut v = Vec::new();
            let mut all_full = true;
            for &(m, t) in &chosen {
                let (s, power) = if t.is_finite() {
                    scored_at(m, t, mat, d, integration).map_err(err)?
                } else {
                    (None, false)
                };
                all_full &= power;
                row.push(s.map_or(Cell::Text("saturates".into()), |x| num(x * 1e3, 3)));
                v.push(s.unwrap_or(f64::INFINITY));
            }
            let mut order: Vec<usize> = (0..v.len()).collect();
            order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
            let (b0, b1) = (v[order[0]], v[order[1]]);
            let margin = b1 / b0 - 1.0;
            if !b0.is_finite() {
                row.extend([Cell::Text("none".into()), Cell::Missing]);
            } else if margin < 0.01 {
                ties += 1;
                full_power_ties += usize::from(all_full);
                let tied: Vec<&str> = order
                    .iter()
                    .filter(|&&k| v[k] <= 1.01 * b0)
                    .map(|&k| Meter::ALL[k].name())
                    .collect();
                row.extend([
                    Cell::Text(format!("tie: {}", tied.join(", "))),
                    percent(margin, 1),
                ]);
            } else {
                wins[order[0]] += 1;
                row.extend([
                    Cell::Text(Meter::ALL[order[0]].name().into()),
                    percent(margin, 1),
                ]);
            }
            held.row(row);
        }
    }
    r.text(
        "Held-out set: depth STD (mm) at each meter's chosen target; the lowest, and its margin to the next meter (a tie: within 1 %).",
    );
    r.table(held);
    let total = HELD_OUT_MATERIALS.len() * HELD_OUT_DISTANCES.len();
    r.text(format!(
        "Of {total} held-out cases {ties} are ties within 1 %, {full_power_ties} of them with every \
         meter at the top of its exposure (full power{}): the loop cannot tell the meters \
         apart there. Outright lowest: {}.",
        if integration { " and the longest integration time" } else { "" },
        Meter::ALL
            .iter()
            .zip(&wins)
            .map(|(m, w)| format!("{} {w}", m.name()))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    Ok(())
}

/// The last half of 60 frames of the default (saturation-aware) loop on `scene`, power only
/// or with the integration time, HDR at `hdr`.
fn exposure_run(
    scene: Scene,
    meter: Meter,
    integration: bool,
    hdr: Option<f64>,
) -> Result<Summary, Error> {
    let p = Prepared::new(scene, Camera::default())?;
    let cfg = RunConfig {
        meter,
        frames: 60,
        integration: integration.then(IntegrationRange::default),
        hdr_ratio: hdr,
        ..RunConfig::default()
    }
    .check()?;
    Ok(summary(&run_loop(std::slice::from_ref(&p), &[0], &cfg)?))
}

/// Integration time beyond the power range, and HDR on the bright-near scene.
fn exposure(r: &mut Report) -> Result<(), String> {
    r.heading("Integration time beyond the power range");
    r.text(
        "The saturation-aware loop with power only (the paper's actuator, 48-100 %) and with the \
         integration time as well (power first, then 100-2000 µs in 10 µs steps, κ stated at \
         500 µs; amplitude and ambient scale with the time), last 30 of 60 frames.",
    );
    let mut t = Table::new(
        "integration",
        [
            "material",
            "distance (m)",
            "power only: STD (mm)",
            "saturated (%)",
            "with integration: STD (mm)",
            "saturated (%)",
            "power (%)",
            "integration (µs)",
            "STD ratio",
        ],
    );
    for mat in ["gypsum", "rough_brick"] {
        for d in HELD_OUT_DISTANCES {
            let a = exposure_run(Scene::flat(mat, d), Meter::SaturationAware, false, None)
                .map_err(err)?;
            let b = exposure_run(Scene::flat(mat, d), Meter::SaturationAware, true, None)
                .map_err(err)?;
            let std = |s: &Summary| s.depth_std_m.map_or(Cell::Missing, |v| num(v * 1e3, 2));
            let ratio = match (a.depth_std_m, b.depth_std_m) {
                (Some(x), Some(y)) => num(y / x, 2),
                _ => Cell::Missing,
            };
            t.row([
                Cell::Text(mat.into()),
                num(d, 1),
                std(&a),
                num(a.saturated_fraction * 100.0, 1),
                std(&b),
                num(b.saturated_fraction * 100.0, 1),
                num(b.power * 100.0, 1),
                num(b.integration_us, 0),
                ratio,
            ]);
        }
    }
    r.table(t);
    r.heading("HDR: two exposures merged, scene `bright-near`");
    r.text(
        "Each reported frame merges the loop's exposure with one 4× shorter in integration time \
         (per pixel: both valid → the inverse-variance mean with σ ∝ 1/A; one valid → that one); \
         integration time in the loop, last 30 of 60 frames; the sphere is the object of interest.",
    );
    let mut t = Table::new(
        "hdr",
        [
            "meter",
            "one exposure: sphere STD (mm)",
            "sphere saturated (%)",
            "HDR: sphere STD (mm)",
            "sphere saturated (%)",
        ],
    );
    for m in Meter::ALL {
        let a = exposure_run(Scene::bright_near(), m, true, None).map_err(err)?;
        let b = exposure_run(Scene::bright_near(), m, true, Some(4.0)).map_err(err)?;
        let std = |s: &Summary| s.depth_std_m.map_or(Cell::Missing, |v| num(v * 1e3, 2));
        t.row([
            Cell::Text(m.name().into()),
            std(&a),
            num(a.saturated_fraction * 100.0, 1),
            std(&b),
            num(b.saturated_fraction * 100.0, 1),
        ]);
    }
    r.table(t);
    Ok(())
}

/// Two frequencies (80 and 60 MHz) unwrapped: per distance, the share of the target's pixels
/// each alone and the pair place within 10 cm of the truth, the pair's refusals, and the
/// depth STD.
fn dual_frequency(r: &mut Report) -> Result<(), String> {
    use tof_ais::sensor::PixelStatus;
    use tof_ais::unwrap::{DualFrequency, render_dual, unwrap_frames};
    let pair = DualFrequency::new(80e6, 60e6).map_err(err)?;
    let [l1, l2] = pair.ranges();
    r.heading("Two modulation frequencies: 80 and 60 MHz unwrapped");
    r.text(format!(
        "80 MHz alone is unambiguous to {l1:.2} m, 60 MHz to {l2:.2} m; together (greatest \
         common divisor 20 MHz) to {:.2} m, unwrapped by search over the wrap pairs, a pixel \
         refused when its best pair disagrees by more than {:.3} m (half the smallest \
         separation of distinct pairs). Gypsum filling the view at full power, one frame \
         per frequency; the view's corners are 1.38× farther than its centre, so past \
         {:.1} m they leave the pair's range too. Correct: within 10 cm of the true depth, \
         share of the target's pixels.",
        pair.unambiguous_range(),
        pair.tolerance(),
        pair.unambiguous_range() / 1.38
    ));
    let s = Sensor::default();
    let mut t = Table::new(
        "dual-frequency",
        [
            "distance (m)",
            "80 MHz alone correct (%)",
            "60 MHz alone correct (%)",
            "unwrapped correct (%)",
            "refused (%)",
            "unwrapped STD (mm)",
        ],
    );
    let mut rng = core_math::rng::FastNormal::new(41);
    for d in [0.8, 1.5, 2.2, 3.1, 4.0, 4.6, 5.2, 6.0] {
        let p = Prepared::new(Scene::flat("gypsum", d), Camera::default()).map_err(err)?;
        let (a, b, k) = render_dual(&s, &p.geometry, p.camera.width, &pair, 1.0, 60.0, &mut rng);
        let (u, _) = unwrap_frames(&pair, &a, &b, &k).map_err(err)?;
        let roi: Vec<usize> = p.roi().collect();
        let correct = |f: &tof_ais::sensor::Frame| {
            roi.iter()
                .filter(|&&i| {
                    f.status[i] == PixelStatus::Valid && (f.depth[i] - p.geometry[i].z).abs() < 0.1
                })
                .count() as f64
                / roi.len() as f64
        };
        let refused = roi
            .iter()
            .filter(|&&i| {
                a.status[i] == PixelStatus::Valid
                    && b.status[i] == PixelStatus::Valid
                    && u.status[i] == PixelStatus::Invalid
            })
            .count() as f64
            / roi.len() as f64;
        t.row([
            num(d, 1),
            num(correct(&a) * 100.0, 1),
            num(correct(&b) * 100.0, 1),
            num(correct(&u) * 100.0, 1),
            num(refused * 100.0, 2),
            accuracy(&p, &u)
                .depth_std_m
                .map_or(Cell::Missing, |v| num(v * 1e3, 2)),
        ]);
    }
    r.table(t);
    Ok(())
}

/// The flying-pixel filter against the simulator's truth (4 × 4 rays per pixel).
fn flying_pixels(r: &mut Report) -> Result<(), String> {
    use tof_ais::filter::{
        FlyingPixelFilter, HELD_OUT_B, HELD_OUT_B_SEED, HELD_OUT_C, HELD_OUT_C_SEED, HELD_OUT_D,
        HELD_OUT_D_SEED, evaluate,
    };
    r.heading("Flying pixels: supersampled edges and the neighbourhood filter");
    r.text(
        "Each pixel's footprint cast with 4 × 4 rays and its returns mixed as phasors; a pixel \
         is flying when its noise-free depth is off every surface its footprint sees by more \
         than 5 % (at least 5 cm), clean when within 2 % (or 2 cm) of one. Target: ≥ 90 % of \
         flying pixels removed, ≤ 1 % of clean pixels lost. Set A (320 × 240, seed 9) was the \
         first held-out set; the one-sided rule was added after seeing it, so it is a tuning \
         set now. Set B (`shelf`, `pillars`, seed 21) was written before that rule was tried \
         and scored once after; each step is judged by its own neighbour's noise since seeing \
         B's misses, so B is a tuning set too. Set C (`corridor`, `workshop`, seed 47) was \
         committed before that change and scored once after it; set D (`storeroom`, `hall`, \
         seed 83) was committed after C's scores and scored once, the filter unchanged: C and \
         D are the held-out result.",
    );
    let mut t = Table::new(
        "flying-pixels",
        [
            "set",
            "scene",
            "power (%)",
            "flying pixels",
            "removed (%)",
            "clean pixels",
            "lost (%)",
        ],
    );
    let s = Sensor::default();
    let mut cases = vec![
        ("A", "desk".to_string(), Scene::desk(), 0.6, 9),
        ("A", "mirror".to_string(), Scene::mirror(), 0.6, 9),
        (
            "A",
            "bright-near".to_string(),
            Scene::bright_near(),
            0.48,
            9,
        ),
    ];
    for (set, list, seed) in [
        ("B", HELD_OUT_B, HELD_OUT_B_SEED),
        ("C", HELD_OUT_C, HELD_OUT_C_SEED),
        ("D", HELD_OUT_D, HELD_OUT_D_SEED),
    ] {
        for (name, power) in list {
            cases.push((
                set,
                name.to_string(),
                Scene::shipped(name).map_err(err)?,
                power,
                seed,
            ));
        }
    }
    for (set, name, scene, power, seed) in cases {
        let f = evaluate(
            &FlyingPixelFilter::default(),
            &s,
            &scene,
            Camera::default(),
            4,
            power,
            seed,
        )
        .map_err(err)?;
        t.row([
            Cell::Text(set.into()),
            Cell::Text(name),
            num(power * 100.0, 0),
            int(f.flying),
            num(f.caught * 100.0, 1),
            int(f.clean),
            num(f.lost * 100.0, 2),
        ]);
    }
    r.table(t);
    Ok(())
}

/// The two-path multipath model on a concave corner: the depth bias along the middle row.
fn multipath(r: &mut Report) -> Result<(), String> {
    use tof_ais::multipath::{bias, corner_scene, multipath_cache};
    r.heading("Multipath: a concave corner");
    r.text(
        "Two gypsum walls meeting at 90° along a vertical edge at the given distance, each at \
         45° to the view; the two-path model (camera → Y → X → camera between the walls, \
         Lambertian, occlusion ignored, every 4th pixel a secondary source). Noise-free \
         depth error (measured − true) along the middle row, at the frame's edge, a quarter \
         in, and at the corner's edge; 30 MHz.",
    );
    let s = Sensor::default();
    let cam = Camera::default();
    let mut t = Table::new(
        "multipath-corner",
        [
            "corner at (m)",
            "frame edge (mm)",
            "quarter (mm)",
            "corner edge (mm)",
            "mean over the frame (mm)",
        ],
    );
    for d in [1.0, 1.5, 2.5] {
        let scene = corner_scene(d);
        let cache = multipath_cache(&s, &scene, &cam, 4).map_err(err)?;
        let truth = tof_ais::scene::cast(&scene, &cam).map_err(err)?;
        let b = bias(&s, &cache, &truth);
        let row = cam.height / 2 * cam.width;
        let at = |x: usize| b[row + x].map_or(Cell::Missing, |v| num(v * 1e3, 1));
        let all: Vec<f64> = b.iter().flatten().copied().collect();
        t.row([
            num(d, 1),
            at(0),
            at(cam.width / 4),
            at(cam.width / 2),
            core_math::stats::mean(&all).map_or(Cell::Missing, |v| num(v * 1e3, 1)),
        ]);
    }
    r.table(t);
    Ok(())
}

/// Runs the experiments.
pub fn run(out: &Path, _scope: Scope) -> Result<Report, String> {
    let s = Sensor::default();
    let mut r = Report::new("tof-ais", "tof-ais: reproduction");
    r.text(format!(
        "Written by `cargo xtask reproduce tof-ais`. Simulated OPT8241-class camera \
         (320 × 240, 74.4° × 59.3°), {:.0} MHz modulation ({:.2} m unambiguous), κ = {} LSB·m², 4 e⁻/LSB, \
         {} LSB read noise, 12-bit samples and phase, ambient 60 LSB; power fraction 48-100 % on the CDK's \
         8-bit register (power-on 51 %); loop targets at the meters' defaults (400 LSB for the means, 80 % of \
         the clip level for the saturation-aware percentile) unless a section says otherwise, PI in logarithms \
         (K = 0.25, 0.3/frame), power down when more than 1 % of the pixels a meter counts saturate. \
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
    exposure(&mut r)?;
    dual_frequency(&mut r)?;
    flying_pixels(&mut r)?;
    multipath(&mut r)?;
    fair(&mut r, false)?;
    fair(&mut r, true)?;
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
         at {d3} m the STD falls from {:.1} mm (fixed 51 %) to {:.1} mm ({:.2}×). Near, the \
         saturation-aware meter at its default target (80 % of the clip level on the near \
         scene's 95th percentile) runs brighter than the means at theirs ({:.1} vs {:.1} mm at \
         {} m): that difference is the set point, not the metering; the fair comparison below \
         gives every meter its best target.",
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
