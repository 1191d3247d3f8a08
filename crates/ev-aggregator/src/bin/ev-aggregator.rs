//! `ev-aggregator`: solve a scenario's hour or day, print its incentive curve, export its MILP.
//!
//! ```text
//! ev-aggregator solve SCENARIO [--hour H | --day] [--method enumerate|milp|slr] [--json]
//! ev-aggregator curve SCENARIO [--hour H] [--json]
//! ev-aggregator export SCENARIO [--hour H | --day] (--mps | --lp) OUT
//! ev-aggregator completions SHELL
//! ```
//! SCENARIO is TOML or JSON (by the `.json` extension; `-` reads standard input, JSON if it
//! starts with `{`). OUT `-` writes standard output. The hour defaults to the scenario's
//! `hour`; `--day` solves 24 hours (`slr` by default, or `milp`). Exit codes: 0, 1 for bad
//! input (one line on stderr), 2 for a usage error.
use std::io::Write;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{CommandFactory, Parser, Subcommand, ValueEnum};
use ev_aggregator::bilevel::{HourProblem, Method};
use ev_aggregator::day::{DayProblem, Formulation, Slr};
use ev_aggregator::model::Backend;
use ev_aggregator::scenario::{HOURS, Scenario};
use ev_aggregator::sweep;
use patharg::{InputArg, OutputArg};
use serde_json::json;

/// An EV aggregator's incentive and purchase in the real-time market: one hour (exact
/// enumeration or the paper's KKT MILP) or a whole day (surrogate Lagrangian relaxation or one
/// MILP).
#[derive(Parser)]
#[command(name = "ev-aggregator", version, about)]
struct Cli {
    #[command(subcommand)]
    verb: Verb,
}

/// The hour or the day to solve.
#[derive(clap::Args)]
struct When {
    /// The hour (0-23; default: the scenario's `hour`).
    #[arg(long, value_parser = clap::value_parser!(u8).range(0..HOURS as i64), conflicts_with = "day")]
    hour: Option<u8>,
    /// All 24 hours, coupled through the taxis' batteries.
    #[arg(long)]
    day: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum Solver {
    /// Every step of the report curve (exact; the hour's default).
    Enumerate,
    /// The KKT big-M MILP (an hour), or the day as one MILP (needs feature `highs`).
    Milp,
    /// Surrogate Lagrangian relaxation (the day's default).
    Slr,
}

#[derive(Subcommand)]
enum Verb {
    /// Solve the hour's or the day's incentive and purchase.
    Solve {
        /// The scenario (TOML, or JSON by extension); `-` reads standard input.
        scenario: InputArg,
        #[command(flatten)]
        when: When,
        /// The solver (default: enumerate for an hour, slr for the day).
        #[arg(long, value_enum)]
        method: Option<Solver>,
        /// Print the whole result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print the hour's incentive curve: load, price and profit at every step.
    Curve {
        /// The scenario (TOML, or JSON by extension); `-` reads standard input.
        scenario: InputArg,
        /// The hour (0-23; default: the scenario's `hour`).
        #[arg(long, value_parser = clap::value_parser!(u8).range(0..HOURS as i64))]
        hour: Option<u8>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Step one scenario field over a range and solve the hour at every value.
    Sweep {
        /// The scenario (TOML, or JSON by extension); `-` reads standard input.
        scenario: InputArg,
        /// `FIELD=FROM:TO:STEP`: a path in the scenario (`demand_mw`, `retail_price`,
        /// `generators[3].bid`, `other_load_mw[18]`, …) and its range.
        #[arg(long)]
        param: String,
        /// The hour (0-23; default: the scenario's `hour`).
        #[arg(long, value_parser = clap::value_parser!(u8).range(0..HOURS as i64))]
        hour: Option<u8>,
        /// Also draw the sweep as an SVG chart into this file.
        #[arg(long)]
        svg: Option<std::path::PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// The incentive announced before the fleet is known: sample-average over sampled fleets,
    /// with the wait-and-see value, EVPI and VSS, and its score on fresh fleets.
    Stochastic {
        /// The scenario (TOML, or JSON by extension); its samplers give the fleets.
        scenario: InputArg,
        /// The hour (0-23; default: the scenario's `hour`).
        #[arg(long, value_parser = clap::value_parser!(u8).range(0..HOURS as i64))]
        hour: Option<u8>,
        /// Fleets sampled (seeds SEED, SEED+1, …).
        #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        scenarios: u64,
        /// The first fleet's seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Fresh fleets (seeds from SEED + 1000000) to score the incentives on; 0: none.
        #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(0..=100_000))]
        out_of_sample: u64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Build a scenario from market and charging data: a template's generators and fleet,
    /// the prices as its marginal generator's bids, the load's shape, the sessions charging at
    /// the hour as its private EVs; prints (or writes) the scenario as JSON.
    Import(ImportArgs),
    /// Write the hour's KKT MILP or the day's MILP for another solver.
    Export {
        /// The scenario (TOML, or JSON by extension); `-` reads standard input.
        scenario: InputArg,
        #[command(flatten)]
        when: When,
        /// Free MPS.
        #[arg(long, required_unless_present = "lp", conflicts_with = "lp")]
        mps: bool,
        /// CPLEX LP.
        #[arg(long)]
        lp: bool,
        /// The model file; `-` writes standard output.
        out: OutputArg,
    },
    /// Print a shell completion script.
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

fn scenario(input: &InputArg) -> Result<Scenario> {
    let s = match input {
        InputArg::Path(p) => Scenario::from_path(p)?,
        InputArg::Stdin => {
            let text = input
                .read_to_string()
                .context("cannot read standard input")?;
            if text.trim_start().starts_with('{') {
                Scenario::from_json(&text)?
            } else {
                Scenario::from_toml(&text)?
            }
        }
    };
    Ok(s)
}

fn hour(h: Option<u8>, s: &Scenario) -> usize {
    h.map_or(s.hour, usize::from)
}

fn pretty(v: &impl serde::Serialize) -> Result<String> {
    Ok(serde_json::to_string_pretty(v)?)
}

fn solve_cmd(
    input: &InputArg,
    when: &When,
    method: Option<Solver>,
    as_json: bool,
) -> Result<String> {
    let s = scenario(input)?;
    if when.day {
        let p = DayProblem::new(&s)?;
        let r = match method {
            None | Some(Solver::Slr) => p.solve_slr(&Slr::default()),
            Some(Solver::Milp) if cfg!(feature = "highs") => p.solve_milp(
                Formulation::default(),
                Backend::best_available(),
                Some(600.0),
            )?,
            Some(Solver::Milp) => bail!(
                "--day --method milp needs the `highs` feature (microlp does not prove a day's \
                 MILP in minutes: see docs/ev-aggregator.md); use --method slr, or \
                 `ev-aggregator export --day --mps` for another solver"
            ),
            Some(Solver::Enumerate) => bail!("--method enumerate: for --day use slr or milp"),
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
    let m = match method {
        None | Some(Solver::Enumerate) => Method::Enumerate,
        Some(Solver::Milp) => Method::KktMilp,
        Some(Solver::Slr) => bail!("--method slr solves a day: add --day"),
    };
    let r = HourProblem::of(&s, hour(when.hour, &s))?.solve(m)?;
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

fn curve_cmd(input: &InputArg, h: Option<u8>, as_json: bool) -> Result<String> {
    let s = scenario(input)?;
    let h = hour(h, &s);
    let p = HourProblem::of(&s, h)?;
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
    Ok(out)
}

fn sweep_cmd(
    input: &InputArg,
    param: &str,
    h: Option<u8>,
    svg: Option<&std::path::Path>,
    as_json: bool,
) -> Result<String> {
    let s = scenario(input)?;
    let h = hour(h, &s);
    let Some((field, range)) = param.split_once('=') else {
        bail!("--param `{param}`: need FIELD=FROM:TO:STEP");
    };
    let range: sweep::Range = range.parse()?;
    let rows = sweep::sweep(&s, field, range, h)?;
    if let Some(path) = svg {
        std::fs::write(path, sweep::svg(field, &rows))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if as_json {
        return pretty(&json!({ "param": field, "hour": h, "rows": rows }));
    }
    let mut out =
        format!("{field} price_no_dr price_dr incentive_usd_per_mwh profit_no_dr profit_dr\n");
    for r in &rows {
        out += &format!(
            "{} {:.2} {:.2} {:.2} {:.2} {:.2}\n",
            r.value,
            r.price_no_dr,
            r.price_dr,
            r.incentive_usd_per_mwh,
            r.profit_no_dr,
            r.profit_dr
        );
    }
    Ok(out)
}

fn stochastic_cmd(
    input: &InputArg,
    h: Option<u8>,
    n: u64,
    seed: u64,
    fresh: u64,
    as_json: bool,
) -> Result<String> {
    use ev_aggregator::stochastic::{FRESH_SEEDS, Stochastic};
    let s = scenario(input)?;
    let h = hour(h, &s);
    let st = Stochastic::sample(&s, h, n as usize, seed)?;
    let r = st.solve(&s.mean_fleet())?;
    let held_out = if fresh > 0 {
        let t = Stochastic::sample(&s, h, fresh as usize, seed.wrapping_add(FRESH_SEEDS))?;
        Some((
            t.expected_profit(r.incentive_usd_per_mwh),
            t.expected_profit(r.ev_incentive_usd_per_mwh),
            t.expected_profit(None),
        ))
    } else {
        None
    };
    if as_json {
        return pretty(&json!({
            "result": r,
            "out_of_sample": held_out.map(|(saa, ev, none)| json!({
                "scenarios": fresh,
                "first_seed": seed.wrapping_add(FRESH_SEEDS),
                "saa_profit": saa,
                "ev_profit": ev,
                "no_dr_profit": none,
            })),
        }));
    }
    let inc = |a: Option<f64>| a.map_or("none".to_string(), |a| format!("{a:.2} USD/MWh"));
    let mut out = format!(
        "{} hour {}, {} fleets: incentive {} (expected profit {:.2} USD, {:.2} without); \
         wait-and-see {:.2}, EVPI {:.2}; the mean-value fleet's incentive {} earns {:.2}, VSS {:.2}",
        s.name,
        h,
        r.scenarios,
        inc(r.incentive_usd_per_mwh),
        r.expected_profit,
        r.expected_profit_no_dr,
        r.wait_and_see,
        r.evpi,
        inc(r.ev_incentive_usd_per_mwh),
        r.eev,
        r.vss
    );
    if let Some((saa, ev, none)) = held_out {
        out += &format!(
            "\non {fresh} fresh fleets: SAA {saa:.2} USD, mean-value {ev:.2}, none {none:.2}"
        );
    }
    Ok(out)
}

/// `import`'s arguments.
#[derive(clap::Args)]
struct ImportArgs {
    /// The template scenario (TOML, or JSON by extension).
    template: InputArg,
    /// The local day to read (YYYY-MM-DD).
    #[arg(long)]
    date: jiff::civil::Date,
    /// The hour the scenario's one-hour solve uses (default: the template's).
    #[arg(long, value_parser = clap::value_parser!(u8).range(0..HOURS as i64))]
    hour: Option<u8>,
    /// PJM hourly LMPs (Data Miner 2 `da_hrl_lmps` / `rt_hrl_lmps` CSV).
    #[arg(long, conflicts_with = "entsoe_prices")]
    pjm_lmp: Option<std::path::PathBuf>,
    /// The pricing node (`pnode_name`) in the PJM file.
    #[arg(long, requires = "pjm_lmp")]
    pnode: Option<String>,
    /// ENTSO-E day-ahead prices (Transparency Platform CSV export).
    #[arg(long)]
    entsoe_prices: Option<std::path::PathBuf>,
    /// The bidding zone's time zone for the ENTSO-E file.
    #[arg(long, default_value = "Europe/Brussels", requires = "entsoe_prices")]
    zone: String,
    /// Which generator takes the prices as its bid (default: the template's last).
    #[arg(long)]
    marginal: Option<String>,
    /// PJM metered hourly load (Data Miner 2 `hrl_load_metered` CSV).
    #[arg(long)]
    pjm_load: Option<std::path::PathBuf>,
    /// The load area (`load_area`) in the PJM load file.
    #[arg(long, requires = "pjm_load")]
    load_area: Option<String>,
    /// The peak the load's shape is scaled to, MW (default: the template's peak).
    #[arg(long, requires = "pjm_load")]
    peak_mw: Option<f64>,
    /// EV charging sessions (ACN-Data JSON).
    #[arg(long)]
    acn_sessions: Option<std::path::PathBuf>,
    /// The scenario file to write (JSON); `-` or none prints it.
    #[arg(default_value = "-")]
    out: OutputArg,
}

fn import_cmd(a: &ImportArgs) -> Result<String> {
    use ev_aggregator::data;
    let t = scenario(&a.template)?;
    let read = |p: &std::path::Path| {
        std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))
    };
    let prices = match (&a.pjm_lmp, &a.entsoe_prices) {
        (Some(p), _) => Some(data::read_pjm_lmp(&read(p)?, a.pnode.as_deref())?),
        (None, Some(p)) => Some(data::read_entsoe_prices(&read(p)?, &a.zone)?),
        (None, None) => None,
    };
    let load = match &a.pjm_load {
        Some(p) => Some(data::read_pjm_load(&read(p)?, a.load_area.as_deref())?),
        None => None,
    };
    let sessions = match &a.acn_sessions {
        Some(p) => Some(data::read_acn_sessions(&read(p)?)?),
        None => None,
    };
    let s = data::build(&data::Import {
        template: &t,
        date: a.date,
        hour: hour(a.hour, &t),
        prices: prices.as_ref(),
        marginal: a.marginal.as_deref(),
        load: load.as_ref(),
        peak_mw: a.peak_mw,
        sessions: sessions.as_deref(),
    })?;
    let text = pretty(&s)?;
    if a.out.is_stdout() {
        return Ok(text);
    }
    a.out
        .create()
        .and_then(|mut f| f.write_all(text.as_bytes()))
        .with_context(|| format!("cannot write {}", a.out))?;
    Ok(format!(
        "wrote {}: {} for hour {} ({} private EVs)",
        a.out,
        s.name,
        s.hour,
        s.private_evs.list.len()
    ))
}

fn export_cmd(input: &InputArg, when: &When, lp: bool, out: &OutputArg) -> Result<String> {
    let s = scenario(input)?;
    let h = hour(when.hour, &s);
    let (model, name) = if when.day {
        let m = DayProblem::new(&s)?.milp_model(Formulation::Kkt).0;
        (m, format!("{}_day", s.name))
    } else {
        (
            HourProblem::of(&s, h)?.kkt_model()?.model,
            format!("{}_h{h}", s.name),
        )
    };
    let text = if lp {
        model.to_lp(&name)
    } else {
        model.to_mps(&name)
    };
    out.create()
        .and_then(|mut f| f.write_all(text.as_bytes()))
        .with_context(|| format!("cannot write {out}"))?;
    Ok(if out.is_stdout() {
        String::new()
    } else {
        format!(
            "wrote {out}: {} variables ({} integer), {} rows",
            model.vars.len(),
            model.integers(),
            model.rows.len()
        )
    })
}

fn run(cli: Cli) -> Result<String> {
    match cli.verb {
        Verb::Solve {
            scenario,
            when,
            method,
            json,
        } => solve_cmd(&scenario, &when, method, json),
        Verb::Curve {
            scenario,
            hour,
            json,
        } => curve_cmd(&scenario, hour, json),
        Verb::Sweep {
            scenario,
            param,
            hour,
            svg,
            json,
        } => sweep_cmd(&scenario, &param, hour, svg.as_deref(), json),
        Verb::Import(a) => import_cmd(&a),
        Verb::Stochastic {
            scenario,
            hour,
            scenarios,
            seed,
            out_of_sample,
            json,
        } => stochastic_cmd(&scenario, hour, scenarios, seed, out_of_sample, json),
        Verb::Export {
            scenario,
            when,
            mps: _,
            lp,
            out,
        } => export_cmd(&scenario, &when, lp, &out),
        Verb::Completions { shell } => {
            let mut out = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "ev-aggregator", &mut out);
            Ok(String::from_utf8(out)?)
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(s) => {
            let s = s.trim_end();
            if !s.is_empty() {
                println!("{s}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("ev-aggregator: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}
