//! The paper's experiments on the simulated plant, for `cargo xtask reproduce ld-thermal`.
//!
//! Set-up (assumptions, the paper states none of them): the default plant
//! ([`crate::plant::PlantParams::default`]), ambient 25 °C for Table 1 and Table 2 (the paper
//! starts Table 2 "from about 25 °C"), 27 °C for Fig. 4 ("ambient about 5 °C above the 22 °C
//! setpoint") with a ±0.5 °C ambient wave of period 10 min as the disturbance, start at
//! ambient, gains by `--gains auto` (SIMC), realistic noise and quantisation (defaults).
use core_math::lstsq::Lstsq;
use nalgebra::{DMatrix, DVector};

use crate::Error;
use crate::plant::PlantParams;
use crate::sim::{ControllerKind, Gains, Metrics, SimConfig, TracePoint, simulate};
use crate::tune::simc_auto;

/// Table 1's setpoints, °C.
pub const TABLE1_SETPOINTS: [f64; 6] = [22.0, 25.0, 28.0, 30.3, 33.7, 38.5];

/// The paper's Table 1, own method: (setpoint, measured after 5 min, error) °C.
pub const PAPER_TABLE1: [(f64, f64, f64); 6] = [
    (22.0, 21.99, 0.01),
    (25.0, 25.0, 0.0),
    (28.0, 28.02, -0.02),
    (30.3, 30.27, 0.03),
    (33.7, 33.7, 0.0),
    (38.5, 38.51, -0.01),
];

/// The paper's Table 2, own method: readings every 10 s, 10-180 s, °C (setpoint 20 °C).
pub const PAPER_TABLE2: [f64; 18] = [
    24.45, 22.93, 20.03, 20.02, 19.97, 19.99, 20.01, 20.00, 20.02, 20.01, 20.02, 20.00, 19.98,
    19.98, 20.00, 20.03, 20.01, 20.02,
];

/// The controllers compared.
pub const CONTROLLERS: [ControllerKind; 5] = [
    ControllerKind::Pid,
    ControllerKind::Incremental,
    ControllerKind::Paper,
    ControllerKind::P,
    ControllerKind::OnOff,
];

/// The auto gains (SIMC) for the default plant at `ambient`.
pub fn gains(ambient: f64) -> Result<Gains, Error> {
    Ok(simc_auto(&PlantParams::default(), ambient)?.1)
}

/// One Table 1 cell: the run's metrics and the temperature at 300 s.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Table1Row {
    /// Controller.
    pub controller: ControllerKind,
    /// Setpoint, °C.
    pub setpoint_c: f64,
    /// Temperature 5 minutes after start, °C.
    pub at_300s_c: f64,
    /// The run's metrics.
    pub metrics: Metrics,
}

/// Table 1 for every controller with gains `g` (300 s runs, ambient 25 °C).
pub fn table1(g: Gains) -> Result<Vec<Table1Row>, Error> {
    let mut rows = Vec::new();
    for c in CONTROLLERS {
        for sp in TABLE1_SETPOINTS {
            let mut cfg = SimConfig::new(sp, g);
            cfg.controller = c;
            cfg.duration_s = 300.0;
            let r = simulate(&cfg)?;
            rows.push(Table1Row {
                controller: c,
                setpoint_c: sp,
                at_300s_c: r.metrics.final_c,
                metrics: r.metrics,
            });
        }
    }
    Ok(rows)
}

/// Table 2 with gains `g`: setpoint 20 °C from 25 °C; readings every 10 s to 180 s, per
/// controller.
pub fn table2(g: Gains) -> Result<Vec<(ControllerKind, Vec<f64>, Metrics)>, Error> {
    let mut out = Vec::new();
    for c in CONTROLLERS {
        let mut cfg = SimConfig::new(20.0, g);
        cfg.controller = c;
        cfg.duration_s = 180.001;
        let r = simulate(&cfg)?;
        let readings = (1..=18)
            .map(|k| r.trace[(k * 10).min(r.trace.len() - 1)].diode_c)
            .collect();
        out.push((c, readings, r.metrics));
    }
    Ok(out)
}

/// Fig. 4: 15 minutes at 22 °C with ambient 27 °C ± 0.5 °C (10 min period).
pub fn figure4() -> Result<(Vec<TracePoint>, Metrics), Error> {
    let g = gains(27.0)?;
    let mut cfg = SimConfig::new(22.0, g);
    cfg.ambient_c = 27.0;
    cfg.initial_c = 27.0;
    cfg.duration_s = 900.0;
    cfg.ambient_wave = Some((0.5, 600.0));
    let r = simulate(&cfg)?;
    Ok((r.trace, r.metrics))
}

/// The paper's peak wavelengths: (current mA, temperature °C, wavelength nm).
pub const PAPER_WAVELENGTHS: [(f64, f64, f64); 6] = [
    (30.0, 18.0, 1451.60),
    (30.0, 22.0, 1451.98),
    (50.0, 18.0, 1451.64),
    (50.0, 22.0, 1452.04),
    (70.0, 18.0, 1451.77),
    (70.0, 22.0, 1452.15),
];

/// Least-squares fit `λ = λ₀ + a·(T − 20 °C) + b·(I − 50 mA)` to the paper's six points:
/// `(λ₀ nm, a nm/°C, b nm/mA, RMS residual nm)`.
pub fn wavelength_fit() -> Result<(f64, f64, f64, f64), Error> {
    let a = DMatrix::from_fn(6, 3, |i, j| match j {
        0 => 1.0,
        1 => PAPER_WAVELENGTHS[i].1 - 20.0,
        _ => PAPER_WAVELENGTHS[i].0 - 50.0,
    });
    let b = DVector::from_fn(6, |i, _| PAPER_WAVELENGTHS[i].2);
    let s = Lstsq::svd().solve(&a, &b)?;
    Ok((s.x[0], s.x[1], s.x[2], s.residual_norm / 6f64.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wavelength_coefficient_is_the_errata_value() {
        let (l0, a, b, rms) = wavelength_fit().unwrap();
        // per current: 0.095, 0.100, 0.095 nm/°C → mean 0.0967
        assert!((a - 0.29 / 3.0).abs() < 1e-9, "{a}");
        assert!((l0 - 1451.863333).abs() < 1e-5 && b > 0.0 && rms < 0.03);
    }
}
