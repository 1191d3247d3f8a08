//! `ev-aggregator`: solve a scenario's hour or day, print its incentive curve, export its MILP.
//!
//! ```text
//! ev-aggregator solve SCENARIO [--hour H | --day] [--method enumerate|milp|slr] [--json]
//! ev-aggregator curve SCENARIO [--hour H] [--json]
//! ev-aggregator export SCENARIO [--hour H | --day] (--mps | --lp) OUT
//! ```
//! SCENARIO is TOML or JSON (`.json`). The hour defaults to the scenario's `hour`; `--day`
//! solves 24 hours (`slr` by default, or `milp`). Bad input: one line on stderr, exit 1.
use std::process::ExitCode;

use core_math::cli::{self, Args};
use ev_aggregator::bilevel::{HourProblem, Method};
use ev_aggregator::day::{DayProblem, Formulation, SlrParams};
use ev_aggregator::model::Backend;
use ev_aggregator::scenario::{HOURS, Scenario};
use serde_json::json;

const USAGE: &str =
    "usage: ev-aggregator solve SCENARIO [--hour H | --day] [--method enumerate|milp|slr] [--json]
       ev-aggregator curve SCENARIO [--hour H] [--json]
       ev-aggregator export SCENARIO [--hour H | --day] (--mps | --lp) OUT";

fn scenario(a: &mut Args) -> Result<Scenario, String> {
    let path = a
        .remove_first()
        .filter(|p| !p.starts_with('-'))
        .ok_or("give a SCENARIO file (TOML or JSON)")?;
    Scenario::from_path(std::path::Path::new(&path)).map_err(|e| format!("{path}: {e}"))
}

fn hour(a: &mut Args, s: &Scenario) -> Result<usize, String> {
    match a.num("--hour")? {
        None => Ok(s.hour),
        Some(h) if h >= 0.0 && h.fract() == 0.0 && h < HOURS as f64 => Ok(h as usize),
        Some(h) => Err(format!("--hour {h}: expected a whole hour in 0..{HOURS}")),
    }
}

fn hour_problem(s: &Scenario, h: usize) -> Result<HourProblem, String> {
    HourProblem::of(s, h).map_err(|e| e.to_string())
}

fn pretty(v: &impl serde::Serialize) -> Result<String, String> {
    serde_json::to_string_pretty(v).map_err(|e| e.to_string())
}

fn solve_cmd(mut a: Args) -> Result<String, String> {
    let s = scenario(&mut a)?;
    let day = a.flag("--day");
    let method = a.take("--method")?;
    let as_json = a.flag("--json");
    let h = hour(&mut a, &s)?;
    a.done()?;
    if day {
        let p = DayProblem::new(&s).map_err(|e| e.to_string())?;
        let r = match method.as_deref() {
            None | Some("slr") => p.solve_slr(&SlrParams::default()),
            Some("milp") if cfg!(feature = "highs") => p
                .solve_milp(
                    Formulation::default(),
                    Backend::best_available(),
                    Some(600.0),
                )
                .map_err(|e| e.to_string())?,
            Some("milp") => {
                return Err(
                    "--day --method milp needs the `highs` feature (microlp does not \
                            prove a day's MILP in minutes: see docs/ev-aggregator.md); use \
                            --method slr, or `ev-aggregator export --day --mps` for another solver"
                        .into(),
                );
            }
            Some(o) => return Err(format!("--method {o}: for --day use slr or milp")),
        };
        if as_json {
            return pretty(&r);
        }
        return Ok(format!(
            "{}: day by {:?}: profit {:.2} USD without demand response, {:.2} USD with (bound {:.2}, gap {:.3} %, {} iterations, {:.3} s)",
            s.name,
            r.method,
            r.profit_no_dr,
            r.profit_dr,
            r.bound,
            100.0 * r.gap,
            r.iterations,
            r.seconds
        ));
    }
    let m: Method = method.as_deref().unwrap_or("enumerate").parse()?;
    let r = hour_problem(&s, h)?.solve(m).map_err(|e| e.to_string())?;
    if as_json {
        return pretty(&r);
    }
    Ok(format!(
        "{} hour {}: incentive {:.2} USD/MWh; price {:.2} → {:.2} USD/MWh; load {:.1} → {:.1} kW; profit {:.2} → {:.2} USD",
        s.name,
        r.hour,
        r.incentive_usd_per_mwh,
        r.price_no_dr,
        r.price_dr,
        r.taxi_load_kw_no_dr + r.private_load_kw_no_dr,
        r.taxi_load_kw_dr + r.private_load_kw_dr,
        r.profit_no_dr,
        r.profit_dr
    ))
}

fn curve_cmd(mut a: Args) -> Result<String, String> {
    let s = scenario(&mut a)?;
    let as_json = a.flag("--json");
    let h = hour(&mut a, &s)?;
    a.done()?;
    let p = hour_problem(&s, h)?;
    let rows: Vec<_> = p
        .steps
        .iter()
        .enumerate()
        .map(|(i, st)| {
            let o = p.outcome(i).ok();
            json!({
                "incentive_usd_per_mwh": st.incentive.unwrap_or(0.0),
                "load_kw": st.load_kw(),
                "taxi_load_kw": st.taxi_kw,
                "private_load_kw": st.private_kw,
                "taxis_responding": st.taxis_responding,
                "private_responding": st.private_responding,
                "price": o.map(|o| o.price),
                "profit": o.map(|o| o.profit),
            })
        })
        .collect();
    if as_json {
        return pretty(&json!({ "hour": h, "steps": rows }));
    }
    let mut out = String::from("incentive_usd_per_mwh load_kw price profit_usd\n");
    for r in &rows {
        out += &format!(
            "{:.2} {:.1} {} {}\n",
            r["incentive_usd_per_mwh"].as_f64().unwrap_or(0.0),
            r["load_kw"].as_f64().unwrap_or(0.0),
            r["price"],
            r["profit"]
        );
    }
    Ok(out.trim_end().to_string())
}

fn export_cmd(mut a: Args) -> Result<String, String> {
    let s = scenario(&mut a)?;
    let day = a.flag("--day");
    let (mps, lp) = (a.flag("--mps"), a.flag("--lp"));
    let h = hour(&mut a, &s)?;
    let out = a.remove_first().ok_or("give the OUT file")?;
    a.done()?;
    let model = if day {
        DayProblem::new(&s)
            .map_err(|e| e.to_string())?
            .milp_model(Formulation::Kkt)
            .0
    } else {
        hour_problem(&s, h)?
            .kkt_model()
            .map_err(|e| e.to_string())?
            .model
    };
    let name = if day {
        format!("{}_day", s.name)
    } else {
        format!("{}_h{h}", s.name)
    };
    let text = match (mps, lp) {
        (true, false) => model.to_mps(&name),
        (false, true) => model.to_lp(&name),
        _ => return Err("give exactly one of --mps and --lp".into()),
    };
    std::fs::write(&out, text).map_err(|e| format!("cannot write {out}: {e}"))?;
    Ok(format!(
        "wrote {out}: {} variables ({} integer), {} rows",
        model.vars.len(),
        model.integers(),
        model.rows.len()
    ))
}

fn main() -> ExitCode {
    cli::run(
        "ev-aggregator",
        USAGE,
        &[
            ("solve", solve_cmd),
            ("curve", curve_cmd),
            ("export", export_cmd),
        ],
    )
}
