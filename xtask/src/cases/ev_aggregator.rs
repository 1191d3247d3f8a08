//! ev-aggregator case kinds: the paper's cases solved for one hour, and the day by SLR.
use serde_json::{Value, json};

use crate::experiments::ev_aggregator::{hour_problem, scenario};

fn names(input: &Value) -> Result<Vec<String>, String> {
    input["scenarios"]
        .as_array()
        .ok_or("input.scenarios: expected an array of scenario names")?
        .iter()
        .map(|v| {
            v.as_str()
                .map(str::to_string)
                .ok_or("scenario names are strings".to_string())
        })
        .collect()
}

/// Each scenario's hour by enumeration (the MILP must agree: checked here too).
pub fn hour_solve(input: &Value) -> Result<Value, String> {
    let mut out = serde_json::Map::new();
    for n in names(input)? {
        let p = hour_problem(&scenario(&n)?)?;
        let a = p
            .solve(ev_aggregator::bilevel::Method::Enumerate)
            .map_err(|e| e.to_string())?;
        let b = p
            .solve(ev_aggregator::bilevel::Method::KktMilp)
            .map_err(|e| e.to_string())?;
        if (a.profit_dr - b.profit_dr).abs() > 1e-6 * a.profit_dr.abs().max(1.0) {
            return Err(format!(
                "{n}: enumerate {} ≠ milp {}",
                a.profit_dr, b.profit_dr
            ));
        }
        out.insert(
            n,
            json!({
                "incentive_usd_per_mwh": a.incentive_usd_per_mwh,
                "price_no_dr": a.price_no_dr,
                "price_dr": a.price_dr,
                "load_kw_no_dr": a.taxi_load_kw_no_dr + a.private_load_kw_no_dr,
                "load_kw_dr": a.taxi_load_kw_dr + a.private_load_kw_dr,
                "profit_no_dr": a.profit_no_dr,
                "profit_dr": a.profit_dr,
            }),
        );
    }
    Ok(Value::Object(out))
}

/// The day by SLR: profits and bound.
pub fn day_slr(input: &Value) -> Result<Value, String> {
    let n = input["scenario"].as_str().ok_or("input.scenario: a name")?;
    let d = ev_aggregator::day::DayProblem::new(&scenario(n)?).map_err(|e| e.to_string())?;
    let r = d.solve_slr(&ev_aggregator::day::Slr::default());
    Ok(json!({
        "profit_no_dr": r.profit_no_dr,
        "profit_dr": r.profit_dr,
        "bound": r.bound,
        "iterations": r.iterations,
        "dual_evaluations": r.dual_evaluations,
    }))
}
