//! ld-thermal: Tables 1 and 2, Fig. 4 and the wavelength drift on the simulated plant.
use std::path::Path;

use ld_thermal::experiments::{self as ex, CONTROLLERS, PAPER_TABLE1, PAPER_TABLE2};
use ld_thermal::plant::PlantParams;
use ld_thermal::sim::ControllerKind;
use ld_thermal::tune;

use crate::plot::{Series, line_chart};

fn name(c: ControllerKind) -> &'static str {
    match c {
        ControllerKind::Pid => "pid",
        ControllerKind::Incremental => "incremental",
        ControllerKind::Paper => "paper eq. 6",
        ControllerKind::P => "p",
        ControllerKind::OnOff => "on-off",
    }
}

/// Runs the experiments and returns the Markdown report.
pub fn run(out: &Path) -> Result<String, String> {
    let e = |x: ld_thermal::Error| x.to_string();
    let (model, g) = tune::simc_auto(&PlantParams::default(), 25.0).map_err(e)?;
    let mut md = String::from("# ld-thermal: reproduction\n\n");
    md.push_str(&format!(
        "Written by `cargo xtask reproduce ld-thermal`. Simulated plant (`PlantParams::default()`: \
         TEC1-12706 on a 5 V PWM H-bridge, 10 J/K mount, 150 J/K sink, thermistor τ = 1 s, 60 mW \
         diode heat), 10 kΩ B3950 thermistor in the paper's bridge (R1 = R2 = 10 kΩ, R3 = 4.9 kΩ, \
         AD620 G = 2.98), AD5541 setpoint, 12-bit ADC with 0.5 LSB noise and 16× oversampling, \
         PWM 400 counts at 20 kHz dithered over the 10 ms control period. Ambient 25 °C, start at \
         ambient. Gains by `--gains auto` (step identification + SIMC): model k = {:.2} K/drive, \
         τ₁ = {:.2} s, τ₂ = {:.2} s, θ = {:.2} s → K = {:.4} /K, Ti = {:.3} s, Td = {:.3} s, the same \
         for every controller (P uses K; on-off ±0.02 °C hysteresis).\n\n",
        model.gain_k_per_drive, model.tau_s, model.tau2_s, model.dead_time_s, g.kp, g.ti.unwrap_or(f64::INFINITY), g.td
    ));

    // Table 1
    let t1 = ex::table1(g).map_err(e)?;
    md.push_str("## Table 1: temperature 5 minutes after start\n\n| setpoint (°C) | paper: measured (°C) | paper: error (°C) |");
    for c in CONTROLLERS {
        md.push_str(&format!(" {} (°C) | error (°C) |", name(c)));
    }
    md.push_str("\n|---|---|---|");
    for _ in CONTROLLERS {
        md.push_str("---|---|");
    }
    md.push('\n');
    for (sp, meas, err) in PAPER_TABLE1 {
        md.push_str(&format!("| {sp} | {meas} | {err} |"));
        for c in CONTROLLERS {
            let r = t1
                .iter()
                .find(|r| r.controller == c && r.setpoint_c == sp)
                .ok_or("missing row")?;
            md.push_str(&format!(" {:.4} | {:+.4} |", r.at_300s_c, sp - r.at_300s_c));
        }
        md.push('\n');
    }
    md.push_str("\nSettling (±0.03 °C) and mean |error| over the last 60 s per controller:\n\n| setpoint (°C) |");
    for c in CONTROLLERS {
        md.push_str(&format!(" {} settle (s) | mean err (°C) |", name(c)));
    }
    md.push_str("\n|---|");
    for _ in CONTROLLERS {
        md.push_str("---|---|");
    }
    md.push('\n');
    for sp in ex::TABLE1_SETPOINTS {
        md.push_str(&format!("| {sp} |"));
        for c in CONTROLLERS {
            let r = t1
                .iter()
                .find(|r| r.controller == c && r.setpoint_c == sp)
                .ok_or("missing row")?;
            let s = r
                .metrics
                .settling_time_s
                .map_or("never".to_string(), |t| format!("{t:.1}"));
            md.push_str(&format!(" {s} | {:.5} |", r.metrics.steady_state_error_c));
        }
        md.push('\n');
    }

    // Table 2
    let t2 = ex::table2(g).map_err(e)?;
    md.push_str(
        "\n## Table 2: setpoint 20 °C from 25 °C, readings every 10 s\n\n| t (s) | paper (°C) |",
    );
    for (c, _, _) in &t2 {
        md.push_str(&format!(" {} (°C) |", name(*c)));
    }
    md.push_str("\n|---|---|");
    for _ in &t2 {
        md.push_str("---|");
    }
    md.push('\n');
    for (k, p) in PAPER_TABLE2.iter().enumerate() {
        md.push_str(&format!("| {} | {p:.2} |", 10 * (k + 1)));
        for (_, r, _) in &t2 {
            md.push_str(&format!(" {:.3} |", r[k]));
        }
        md.push('\n');
    }
    let series: Vec<Series> = t2
        .iter()
        .map(|(c, r, _)| Series {
            name: name(*c).into(),
            points: std::iter::once((0.0, 25.0))
                .chain(
                    r.iter()
                        .enumerate()
                        .map(|(k, v)| (10.0 * (k + 1) as f64, *v)),
                )
                .collect(),
        })
        .chain(std::iter::once(Series {
            name: "paper".into(),
            points: std::iter::once((0.0, 25.0))
                .chain(
                    PAPER_TABLE2
                        .iter()
                        .enumerate()
                        .map(|(k, v)| (10.0 * (k + 1) as f64, *v)),
                )
                .collect(),
        }))
        .collect();
    line_chart(
        &out.join("ld-thermal-table2.png"),
        "Table 2: setpoint 20 °C from 25 °C",
        "time (s)",
        "temperature (°C)",
        &series,
        false,
    )?;
    md.push_str("\n![Table 2](ld-thermal-table2.png)\n");

    // Fig. 4
    let (trace, m4) = ex::figure4().map_err(e)?;
    let pts: Vec<(f64, f64)> = trace
        .iter()
        .map(|p| (p.t_s / 60.0, (p.diode_c - 22.0) * 1000.0))
        .collect();
    let settle = m4.settling_time_s.unwrap_or(f64::NAN);
    let hold: Vec<f64> = trace
        .iter()
        .filter(|p| p.t_s > settle)
        .map(|p| p.diode_c - 22.0)
        .collect();
    let hold_max = hold.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    let hold_std =
        core_math::stats::std_dev(&hold, core_math::stats::Ddof::Population).unwrap_or(f64::NAN);
    line_chart(
        &out.join("ld-thermal-fig4.png"),
        "Fig. 4: 15 min at 22 °C, ambient 27 ± 0.5 °C",
        "time (min)",
        "T − 22 °C (mK)",
        &[Series {
            name: "diode temperature error".into(),
            points: pts.into_iter().filter(|p| p.0 > 0.5).collect(),
        }],
        false,
    )?;
    md.push_str(&format!(
        "\n## Fig. 4: 15-minute hold at 22 °C, ambient 27 °C ± 0.5 °C (10 min period)\n\n\
         Settles (±0.03 °C) after {settle:.1} s (paper: 0.5 min); afterwards max |error| = {:.2} mK, \
         standard deviation {:.2} mK (paper: within ±30 mK). The plot starts at 30 s.\n\n![Fig. 4](ld-thermal-fig4.png)\n",
        hold_max * 1000.0,
        hold_std * 1000.0
    ));

    // wavelength
    let (l0, a, b, rms) = ex::wavelength_fit().map_err(e)?;
    let worst = t1
        .iter()
        .filter(|r| r.controller == ControllerKind::Pid)
        .map(|r| r.metrics.steady_state_error_c)
        .fold(0.0, f64::max);
    md.push_str(&format!(
        "\n## Wavelength\n\nLeast squares on the paper's six peaks (30/50/70 mA at 18 and 22 °C): \
         λ = {l0:.4} nm + {a:.4} nm/°C·(T − 20 °C) + {b:.5} nm/mA·(I − 50 mA), RMS residual {rms:.4} nm. \
         The temperature coefficient {a:.4} nm/°C confirms the errata (the introduction's 0.9 nm/°C \
         is a typo). Our worst mean |error| in Table 1 ({:.2} mK) implies a wavelength error of \
         {:.2} pm; the paper's ±0.03 °C implies ±{:.1} pm.\n",
        worst * 1000.0,
        worst * a * 1000.0,
        0.03 * a * 1000.0
    ));
    Ok(md)
}
