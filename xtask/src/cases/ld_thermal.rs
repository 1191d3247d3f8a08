//! ld-thermal case kinds.
use core_math::validate::ParamGuard;
use ld_thermal::sim::{ControllerKind, Gains, SimConfig, simulate};
use serde_json::{Value, json};

use super::num;

/// A closed-loop run with fixed gains: the metrics and the diode temperature every 10 s.
pub fn closed_loop(input: &Value) -> Result<Value, String> {
    let gains = Gains {
        kp: num(input, "kp")?,
        ti: Some(num(input, "ti")?),
        td: num(input, "td")?,
    };
    let mut cfg = SimConfig::new(num(input, "setpoint_c")?, gains);
    cfg.initial_c = num(input, "initial_c")?;
    cfg.ambient_c = num(input, "ambient_c")?;
    cfg.duration_s = num(input, "duration_s")?;
    cfg.controller = match input["controller"].as_str().unwrap_or("pid") {
        "pid" => ControllerKind::Pid,
        "incremental" => ControllerKind::Incremental,
        "paper" => ControllerKind::Paper,
        o => return Err(format!("unknown controller {o}")),
    };
    let r = simulate(&cfg.check().map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
    let every10: Vec<f64> = r.trace.iter().step_by(10).map(|p| p.diode_c).collect();
    Ok(json!({ "metrics": r.metrics, "diode_c_every_10s": every10 }))
}
