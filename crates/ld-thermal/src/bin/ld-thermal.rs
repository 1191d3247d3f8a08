//! `ld-thermal`: simulate and tune the laser-diode TEC loop.
//!
//! ```text
//! ld-thermal simulate --setpoint C [--ambient C] [--initial C] [--duration S]
//!     [--controller pid|incremental|onoff|p|paper] [--gains auto|KP,TI,TD] [--tune simc|relay]
//!     [--seed N] [--csv TRACE.csv] [--json]
//! ld-thermal tune [--method simc|relay] [--ambient C] [--setpoint C] [--json]
//! ```
//! Bad input: a one-line reason on stderr, exit 1 (2 for usage).
use std::process::ExitCode;

use core_math::cli::{self, Args};
use ld_thermal::plant::PlantParams;
use ld_thermal::sim::{ControllerKind, Gains, SimConfig, simulate};
use ld_thermal::tune::{self, Method};
use serde_json::json;

const USAGE: &str =
    "usage: ld-thermal simulate --setpoint C [--ambient C] [--initial C] [--duration S]
         [--controller pid|incremental|onoff|p|paper] [--gains auto|KP,TI,TD] [--tune simc|relay]
         [--seed N] [--csv TRACE.csv] [--json]
       ld-thermal tune [--method simc|relay] [--ambient C] [--setpoint C] [--json]
KP in drive per kelvin (drive 1 = full PWM), TI and TD in seconds (TI = inf: no integral).";

fn parse_gains(s: &str) -> Result<Gains, String> {
    let parts: Vec<&str> = s.split(',').collect();
    let [kp, ti, td] = parts[..] else {
        return Err(format!("--gains `{s}`: expected auto or KP,TI,TD"));
    };
    let f = |name: &str, v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("--gains: {name} `{v}` is not a number"))
    };
    let ti = if ti.trim() == "inf" {
        None
    } else {
        Some(f("TI", ti)?)
    };
    Ok(Gains {
        kp: f("KP", kp)?,
        ti,
        td: f("TD", td)?,
    })
}

fn method(s: Option<String>) -> Result<Method, String> {
    match s.as_deref() {
        None | Some("simc") => Ok(Method::Simc),
        Some("relay") => Ok(Method::Relay),
        Some(o) => Err(format!("unknown tuning method `{o}` (simc, relay)")),
    }
}

fn simulate_cmd(mut a: Args) -> Result<String, String> {
    let setpoint = a.num("--setpoint")?.ok_or("simulate needs --setpoint C")?;
    let ambient = a.num("--ambient")?.unwrap_or(25.0);
    let initial = a.num("--initial")?.unwrap_or(ambient);
    let duration = a.num("--duration")?.unwrap_or(300.0);
    let controller: ControllerKind = a
        .take("--controller")?
        .map_or(Ok(ControllerKind::Pid), |c| c.parse())?;
    let gains_arg = a.take("--gains")?.unwrap_or_else(|| "auto".into());
    let tune_method = method(a.take("--tune")?)?;
    let seed = a.num("--seed")?.unwrap_or(1.0);
    let csv = a.take("--csv")?;
    let as_json = a.flag("--json");
    a.done()?;
    if !(seed >= 0.0 && seed.fract() == 0.0) {
        return Err(format!("--seed `{seed}` must be a non-negative integer"));
    }
    let plant = PlantParams::default();
    let gains = if gains_arg == "auto" {
        tune::auto_gains(&plant, ambient, setpoint, tune_method).map_err(|e| e.to_string())?
    } else {
        parse_gains(&gains_arg)?
    };
    let mut cfg = SimConfig::new(setpoint, gains);
    cfg.ambient_c = ambient;
    cfg.initial_c = initial;
    cfg.duration_s = duration;
    cfg.controller = controller;
    cfg.seed = seed as u64;
    let res = simulate(&cfg).map_err(|e| e.to_string())?;
    if let Some(path) = csv {
        let mut s = String::from("t_s,diode_c,measured_c,sink_c,drive,current_a\n");
        for p in &res.trace {
            s.push_str(&format!(
                "{},{},{},{},{},{}\n",
                p.t_s, p.diode_c, p.measured_c, p.sink_c, p.drive, p.current_a
            ));
        }
        std::fs::write(&path, s).map_err(|e| format!("cannot write {path}: {e}"))?;
    }
    let m = res.metrics;
    if as_json {
        let v = json!({
            "setpoint_c": setpoint, "ambient_c": ambient, "initial_c": initial, "duration_s": duration,
            "controller": controller, "gains": gains,
            "settling_time_s": m.settling_time_s,
            "steady_state_error_c": m.steady_state_error_c,
            "max_abs_error_after_settling_c": m.max_abs_error_after_settling_c,
            "overshoot_c": m.overshoot_c,
            "final_c": m.final_c,
            "trace": res.trace,
        });
        serde_json::to_string_pretty(&v).map_err(|e| e.to_string())
    } else {
        Ok(format!(
            "setpoint {setpoint} °C from {initial} °C at ambient {ambient} °C, {controller:?}, gains K = {:.4}/K, Ti = {}, Td = {:.3} s\n\
             settling (±0.03 °C): {}\nmean |error| over the last 60 s: {:.5} °C\nmax |error| after settling: {}\novershoot: {:.4} °C\nfinal: {:.4} °C",
            gains.kp,
            gains.ti.map_or("inf".to_string(), |t| format!("{t:.3} s")),
            gains.td,
            m.settling_time_s
                .map_or("never".to_string(), |t| format!("{t:.2} s")),
            m.steady_state_error_c,
            m.max_abs_error_after_settling_c
                .map_or("-".to_string(), |v| format!("{v:.5} °C")),
            m.overshoot_c,
            m.final_c
        ))
    }
}

fn tune_cmd(mut a: Args) -> Result<String, String> {
    let m = method(a.take("--method")?)?;
    let ambient = a.num("--ambient")?.unwrap_or(25.0);
    let setpoint = a.num("--setpoint")?.unwrap_or(ambient);
    let as_json = a.flag("--json");
    a.done()?;
    if !ambient.is_finite() || !setpoint.is_finite() {
        return Err("ambient and setpoint must be finite".into());
    }
    let plant = PlantParams::default();
    let v = match m {
        Method::Simc => {
            let (model, g) = tune::simc_auto(&plant, ambient).map_err(|e| e.to_string())?;
            json!({"method": "simc", "model": model, "gains": g})
        }
        Method::Relay => {
            let r =
                tune::relay(&plant, ambient, setpoint, 0.1, 0.005).map_err(|e| e.to_string())?;
            json!({"method": "relay", "relay": r, "gains": tune::relay_gains(&r)})
        }
    };
    if as_json {
        serde_json::to_string_pretty(&v).map_err(|e| e.to_string())
    } else {
        Ok(format!("{v}"))
    }
}

fn main() -> ExitCode {
    cli::run(
        "ld-thermal",
        USAGE,
        &[("simulate", simulate_cmd), ("tune", tune_cmd)],
    )
}
