//! tof-ais: Fig. 2(a)/(b), AIS on vs off per meter, the step response, the two traps.
use std::path::Path;

use tof_ais::experiments::{self as ex, METERS, meter_name};
use tof_ais::meter::Meter;
use tof_ais::sensor::Sensor;

use crate::plot::{Series, line_chart};

/// Runs the experiments and returns the Markdown report.
pub fn run(out: &Path) -> Result<String, String> {
    let e = |x: tof_ais::Error| x.to_string();
    let s = Sensor::default();
    let mut md = format!(
        "# tof-ais: reproduction\n\nWritten by `cargo xtask reproduce tof-ais`. Simulated OPT8241-class camera \
         (320 × 240, 74.4° × 59.3°), {:.0} MHz modulation ({:.2} m unambiguous), κ = {} LSB·m², 4 e⁻/LSB, \
         {} LSB read noise, 12-bit samples and phase, ambient 60 LSB; power fraction 48-100 % on the CDK's \
         8-bit register (power-on 51 %); loop target 400 LSB, PI in logarithms (K = 0.25, 0.3/frame). \
         Depth STD = eqs. 1-2 over the object of interest (sample STD of measured − true depth).\n\n",
        s.f_mod / 1e6,
        s.unambiguous_range(),
        s.kappa,
        s.read_noise_lsb
    );

    // Fig. 2(a)
    let dists: Vec<f64> = (1..=12).map(|k| 0.25 * k as f64 + 0.25).collect();
    let a = ex::std_vs_distance(&dists, 0.51).map_err(e)?;
    md.push_str("## Fig. 2(a): gypsum filling the view, fixed power 51 %\n\n| distance (m) | STD eq. 1-2 (mm) | mean temporal STD (mm) | Lange-Seitz at the centre (mm) |\n|---|---|---|---|\n");
    for &(d, sp, tp) in &a {
        let amp = s.kappa * 0.51 * 0.85 / (d * d);
        let pred = s.predicted_sigma(amp, 60.0 + s.dark_lsb + amp);
        md.push_str(&format!(
            "| {d:.2} | {:.2} | {:.2} | {:.2} |\n",
            sp * 1e3,
            tp * 1e3,
            pred * 1e3
        ));
    }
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
    md.push_str("\n![Fig. 2(a)](tof-ais-fig2a.png)\n\n");

    // Fig. 2(b)
    let powers: Vec<f64> = (0..=13).map(|k| 0.48 + 0.04 * k as f64).collect();
    let mats = ["gypsum", "plastic", "metal", "rough_brick", "smooth_brick"];
    let b = ex::std_vs_power(&mats, &powers, 1.5).map_err(e)?;
    md.push_str("## Fig. 2(b): materials at 1.5 m vs power\n\n| power (%) |");
    for (m, _) in &b {
        md.push_str(&format!(" {m} (mm) |"));
    }
    md.push_str("\n|---|");
    for _ in &b {
        md.push_str("---|");
    }
    md.push('\n');
    for (k, p) in powers.iter().enumerate() {
        md.push_str(&format!("| {:.0} |", p * 100.0));
        for (_, row) in &b {
            md.push_str(&format!(" {:.2} |", row[k].1 * 1e3));
        }
        md.push('\n');
    }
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
    md.push_str("\n![Fig. 2(b)](tof-ais-fig2b.png)\n\nSmooth, specular materials (metal, plastic, smooth brick) image worse off-axis than their \
        albedo suggests: most of their light leaves in the mirror direction, as the paper observes.\n\n");

    // AIS on vs off
    let dists: Vec<f64> = (0..=10).map(|k| 0.5 + 0.25 * k as f64).collect();
    let c = ex::ais_vs_distance("rough_brick", &dists).map_err(e)?;
    md.push_str("## AIS on vs off: rough brick filling the view, 0.5-3 m\n\nDepth STD (mm), mean over the last 20 of 40 frames; off = the power-on 51 %.\n\n| distance (m) | AIS off |");
    for m in METERS {
        md.push_str(&format!(" {} |", meter_name(m)));
    }
    md.push_str("\n|---|---|");
    for _ in METERS {
        md.push_str("---|");
    }
    md.push('\n');
    for (d, off, on) in &c {
        md.push_str(&format!("| {d:.2} | {:.2} |", off * 1e3));
        for v in on {
            md.push_str(&format!(" {:.2} |", v * 1e3));
        }
        md.push('\n');
    }
    let mut series = vec![Series {
        name: "AIS off (51 %)".into(),
        points: c.iter().map(|x| (x.0, x.1 * 1e3)).collect(),
    }];
    for (k, m) in METERS.iter().enumerate() {
        series.push(Series {
            name: format!("AIS on, {}", meter_name(*m)),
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
    let (d3, off3, on3) = c.last().ok_or("no distances")?;
    md.push_str(&format!(
        "\n![AIS on vs off](tof-ais-ais-vs-distance.png)\n\nOn a uniform target the mean-based meters agree: they lower the \
         power where the target is near and bright (reading held at 400 LSB) and raise it to the maximum where it is far: \
         at {d3} m the STD falls from {:.1} mm (fixed 51 %) to {:.1} mm ({:.2}×). The saturation-aware meter instead \
         uses the highest power that keeps the target unsaturated, so it is also best near ({:.1} vs {:.1} mm at {} m).\n\n",
        off3 * 1e3,
        on3[4] * 1e3,
        on3[4] / off3,
        c[0].2[4] * 1e3,
        c[0].2[2] * 1e3,
        c[0].0
    ));

    // step response
    md.push_str("## Step response: gypsum 1.3 m → 1.5 m at frame 30\n\nFrames until the power stays within ±2 % of its final value.\n\n| meter | from power-on | after the step |\n|---|---|---|\n");
    let mut series = Vec::new();
    for m in METERS {
        let (tr, s0, s1) = ex::step_response(m).map_err(e)?;
        let f = |v: Option<usize>| v.map_or("never".to_string(), |v| v.to_string());
        md.push_str(&format!("| {} | {} | {} |\n", meter_name(m), f(s0), f(s1)));
        if m == Meter::SaturationAware || m == Meter::Average {
            series.push(Series {
                name: format!("power, {}", meter_name(m)),
                points: tr
                    .iter()
                    .enumerate()
                    .map(|(k, p)| (k as f64, p.0 * 100.0))
                    .collect(),
            });
        }
    }
    line_chart(
        &out.join("tof-ais-step.png"),
        "Step response: power per frame (target moved 1.3 m → 1.5 m at frame 30)",
        "frame",
        "power (%)",
        &series,
        false,
    )?;
    md.push_str("\n![Step response](tof-ais-step.png)\n\n");

    // the two traps
    let mut traps = Vec::new();
    for (name, scene, what) in [
        (
            "mirror",
            ex::mirror_scene(),
            "dark rough-brick box at 0.7 m (object of interest), mirror-like panel at 2 m, gypsum wall at 2.6 m",
        ),
        (
            "bright-near",
            ex::bright_near_scene(),
            "white plastic sphere at 0.75 m (object of interest), dark brick wall at 2.5 m",
        ),
    ] {
        let r = ex::per_meter(scene, &METERS).map_err(e)?;
        md.push_str(&format!(
            "## Scene `{name}`: {what}\n\n| meter | power (%) | object STD (mm) | object valid (%) | object saturated (%) | frame saturated (%) |\n|---|---|---|---|---|---|\n"
        ));
        for (m, s, sat) in &r {
            md.push_str(&format!(
                "| {} | {:.1} | {} | {:.1} | {:.1} | {:.1} |\n",
                meter_name(*m),
                s.power * 100.0,
                s.depth_std_m
                    .map_or("-".into(), |v| format!("{:.2}", v * 1e3)),
                s.valid_fraction * 100.0,
                s.saturated_fraction * 100.0,
                sat * 100.0
            ));
        }
        md.push('\n');
        traps.push(r);
    }
    let (m, b) = (&traps[0], &traps[1]);
    let std = |r: &[(Meter, tof_ais::sim::Summary, f64)], k: usize| {
        r[k].1.depth_std_m.unwrap_or(f64::NAN)
    };
    let worst = (0..METERS.len()).map(|k| std(m, k)).fold(0.0f64, f64::max);
    let sat = (0..METERS.len())
        .map(|k| b[k].1.saturated_fraction)
        .fold(0.0f64, f64::max);
    md.push_str(&format!(
        "In `mirror` the saturation-aware meter gives the dark box the most light it can use (STD {:.2} mm); the worst \
         meter leaves it at {:.2} mm ({:.2}×). In `bright-near` the meters that average the dark wall raise the power and \
         saturate up to {:.0} % of the sphere; ours keeps it unsaturated ({:.1} %). Only the saturation-aware meter is \
         right in both.\n",
        std(m, 4) * 1e3,
        worst * 1e3,
        worst / std(m, 4),
        sat * 100.0,
        b[4].1.saturated_fraction * 100.0
    ));
    Ok(md)
}
