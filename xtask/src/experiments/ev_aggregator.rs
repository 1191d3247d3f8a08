//! ev-aggregator: Tables 3, 4 and 5 beside the paper's, the solvers' agreement, the figure.
use std::path::Path;
use std::time::Instant;

use ev_aggregator::bilevel::{HourProblem, HourResult, Method};
use ev_aggregator::day::{DayProblem, Slr};
use ev_aggregator::report::step_at;
use ev_aggregator::scenario::{Generator, Hourly, Scenario, Segment};
use ev_aggregator::sweep::{Range, Row, sweep};

use crate::plot::{Series, line_chart};
use crate::report::{Cell, Report, Table, group, int, noted, num, percent, text, versus};
use crate::reproduce::Scope;
use crate::util::{err, root};

/// A shipped scenario.
pub fn scenario(name: &str) -> Result<Scenario, String> {
    let p = root().join(format!("crates/ev-aggregator/scenarios/{name}.toml"));
    Scenario::from_path(&p).map_err(|e| format!("{}: {e}", p.display()))
}

/// The scenario's problem at its own hour.
pub fn hour_problem(s: &Scenario) -> Result<HourProblem, String> {
    HourProblem::of(s, s.hour).map_err(|e| e.to_string())
}

/// Table 3 of the paper: (incentive USD/MWh, charging load kW).
const TABLE3: [(f64, f64); 8] = [
    (0.0, 5548.2),
    (2.23, 5200.3),
    (4.15, 5099.1),
    (6.06, 4862.3),
    (7.78, 4273.5),
    (9.29, 3733.9),
    (11.11, 3564.1),
    (13.59, 3200.5),
];

/// Table 4 of the paper per case: price no/with, incentive, taxi kW no/with, private kW
/// no/with, profit no/with.
const TABLE4: [[f64; 9]; 4] = [
    [30.0, 30.0, 0.0, 3840.0, 3840.0, 748.2, 748.2, 91.8, 91.8],
    [35.14, 31.75, 5.81, 4800.0, 4200.0, 748.2, 748.2, 82.5, 87.1],
    [50.57, 42.63, 9.25, 4800.0, 3120.0, 748.2, 621.4, -3.2, 10.9],
    [
        64.79, 54.52, 11.40, 5760.0, 3840.0, 748.2, 518.9, -85.2, -43.7,
    ],
];

/// Runs the experiments.
pub fn run(out: &Path, _scope: Scope) -> Result<Report, String> {
    let mut r = Report::new("ev-aggregator", "ev-aggregator: reproduction");
    r.text(
        "Written by `cargo xtask reproduce ev-aggregator` from the scenarios in \
         `crates/ev-aggregator/scenarios/` (case1-4: Table 4's cases at 18:00; day: Table 5). Every value the paper does not \
         give is an assumption stated in the scenario files and in `docs/ev-aggregator.md`.",
    );
    table3(&mut r, out)?;
    table4(&mut r)?;
    table5(&mut r)?;
    demand_sweep(&mut r, out)?;
    supply_slope(&mut r)?;
    uncertain_arrivals(&mut r)?;
    Ok(r)
}

/// Without and with demand response in one cell: `a / b`.
fn pair(a: f64, b: f64, decimals: u8) -> Cell {
    group([num(a, decimals), num(b, decimals)])
}

/// Table 3: the incentive curve of case 3, the fit of the revenue amplitude, the figure.
fn table3(r: &mut Report, out: &Path) -> Result<(), String> {
    // Table 3
    let s3 = scenario("case3")?;
    let p3 = hour_problem(&s3)?;
    r.heading("Table 3: incentive → charging load (case 3, 160 taxis, 250 private EVs)");
    r.text("Our curve has one step per distinct report; the load at the paper's incentives is read off it.");
    let mut t = Table::new(
        "table3",
        [
            "incentive (USD/MWh)",
            "paper load (kW)",
            "our load (kW)",
            "our taxis responding",
            "our private EVs responding",
        ],
    );
    for (a, paper) in TABLE3 {
        let st = step_at(&p3.steps, a).ok_or("empty curve")?;
        t.row([
            num(a, 2),
            num(paper, 1),
            num(st.load_kw(), 1),
            int(st.taxis_responding),
            int(st.private_responding),
        ]);
    }
    r.table(t);
    r.text(format!(
        "Our curve has {} steps from {:.1} kW (no incentive) down to {:.1} kW (every responder out; {} of {} taxis \
         must charge now and never respond, as do the class-1 EVs).",
        p3.steps.len(),
        p3.steps[0].load_kw(),
        p3.steps.last().map_or(0.0, |s| s.load_kw()),
        s3.taxis()
            .iter()
            .filter(|t| ev_aggregator::report::taxi_threshold(&s3.taxis, t, s3.hour).is_none())
            .count(),
        s3.taxis().len()
    ));
    // the assumption behind the taxi reports: the revenue profile's amplitude, fitted to Table 3
    r.text(
        "Fit of the taxi revenue profile's amplitude (R_t = 20 USD + a × shape_t, shape from the scenario) to Table 3: \
         root of the summed squared load differences at the paper's eight incentives. The shipped a = 1.5 is \
         fitted to Table 3.",
    );
    let mut t = Table::new("table3-fit", ["a (USD)", "misfit (kW)"]);
    let shape: Vec<f64> = (0..24)
        .map(|h| (s3.taxis.revenue_usd.at(h) - 20.0) / 1.5)
        .collect();
    for a in [0.4, 0.8, 1.0, 1.2, 1.5, 2.0] {
        let mut s = s3.clone();
        s.taxis.revenue_usd =
            ev_aggregator::scenario::Hourly::PerHour(shape.iter().map(|x| 20.0 + a * x).collect());
        let p = hour_problem(&s)?;
        let misfit = TABLE3
            .iter()
            .map(|&(inc, paper)| step_at(&p.steps, inc).map(|st| (st.load_kw() - paper).powi(2)))
            .sum::<Option<f64>>()
            .ok_or("empty curve")?
            .sqrt();
        let a_cell = if a == 1.5 {
            noted(num(a, 1), "shipped")
        } else {
            num(a, 1)
        };
        t.row([a_cell, num(misfit, 0)]);
    }
    r.table(t);
    let outcomes = p3.outcomes();
    let curve: Vec<(f64, f64)> = outcomes
        .iter()
        .map(|o| {
            let st = &p3.steps[o.step];
            (st.incentive.unwrap_or(0.0), st.load_kw() / 1000.0)
        })
        .take_while(|p| p.0 <= 20.0)
        .collect();
    let profit: Vec<(f64, f64)> = outcomes
        .iter()
        .map(|o| (p3.steps[o.step].incentive.unwrap_or(0.0), o.profit / 20.0))
        .take_while(|p| p.0 <= 20.0)
        .collect();
    line_chart(
        &out.join("ev-aggregator-curve.png"),
        "Case 3: incentive -> charging load and profit",
        "incentive (USD/MWh)",
        "load (MW) / profit (USD / 20)",
        &[
            Series {
                name: "our charging load (MW)".into(),
                points: curve,
            },
            Series {
                name: "paper Table 3 load (MW)".into(),
                points: TABLE3.iter().map(|&(a, l)| (a, l / 1000.0)).collect(),
            },
            Series {
                name: "our profit (USD / 20)".into(),
                points: profit,
            },
        ],
        false,
    )?;
    r.figure("ev-aggregator-curve.png", "incentive curve");
    Ok(())
}

/// Table 4: the four cases by enumeration and by the MILP, and the paper's claims.
fn table4(r: &mut Report) -> Result<(), String> {
    // Table 4
    r.heading("Table 4: the four cases, without / with demand response (ours | paper)");
    let mut t = Table::new(
        "table4",
        [
            "case",
            "price (USD/MWh)",
            "incentive (USD/MWh)",
            "taxi load (kW)",
            "private load (kW)",
            "profit (USD)",
            "enumerate = MILP",
            "time enumerate (µs) / MILP (ms)",
        ],
    );
    let mut results: Vec<HourResult> = Vec::new();
    for (k, paper) in TABLE4.iter().enumerate() {
        let s = scenario(&format!("case{}", k + 1))?;
        let p = hour_problem(&s)?;
        let t0 = Instant::now();
        let a = p.solve(Method::Enumerate).map_err(err)?;
        let ta = t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let b = p.solve(Method::KktMilp).map_err(err)?;
        let tb = t0.elapsed().as_secs_f64();
        let same = (a.profit_dr - b.profit_dr).abs() < 1e-6 * a.profit_dr.abs().max(1.0);
        t.row([
            int(k + 1),
            versus(
                pair(a.price_no_dr, a.price_dr, 2),
                pair(paper[0], paper[1], 2),
            ),
            versus(num(a.incentive_usd_per_mwh, 2), num(paper[2], 2)),
            versus(
                pair(a.taxi_load_kw_no_dr, a.taxi_load_kw_dr, 0),
                pair(paper[3], paper[4], 0),
            ),
            versus(
                pair(a.private_load_kw_no_dr, a.private_load_kw_dr, 1),
                pair(paper[5], paper[6], 1),
            ),
            versus(
                pair(a.profit_no_dr, a.profit_dr, 2),
                pair(paper[7], paper[8], 1),
            ),
            noted(
                text(if same { "yes" } else { "**NO**" }),
                format!("{} binaries", b.binaries),
            ),
            pair(ta * 1e6, tb * 1e3, 1),
        ]);
        results.push(a);
    }
    r.table(t);
    r.text(
        "What matches and why the rest cannot:\n\n\
         - **Without demand response** the price is a bid, and with D = 85 MW at 18:00 (our assumption: the paper's \
         reference [14] is not given) each case's wind bid sets it: 30 / 35.14 / 50.57 / 64.79 USD/MWh, the paper's \
         no-DR prices by construction (the four wind bids were set to them: fitted to Table 4, not reproduced). \
         Our no-DR profits follow from eq. 6 with our fleet's loads; the paper's own row obeys \
         `(p − λ)·x` for cases 1-3 (e.g. case 3: (50 − 50.57) × 5.5482 MWh = −3.16 ≈ −3.2) but not case 4: \
         (50 − 64.79) × 6.5082 MWh = −96.26, printed −85.2.\n\
         - **With demand response** the paper's prices 31.75, 42.63, 54.52 are no generator's bid: with constant bids on \
         one bus the uniform price is always some bid (the merit order and the LP dual agree: `market` tests), so \
         these rows cannot come from Table 2's market; our prices with demand response are bids (35: the load drops \
         below G1's 90 MW step, so wind no longer sets the price).\n\
         - **Loads**: the paper's taxi loads are multiples of 30 kW (128, 160, 192 taxis charging): our cases use those \
         fleet sizes. Its private load 748.2 kW is one draw of Table 1's distributions; ours is another (seeded).\n\
         - **Incentives**: ours sit at the first step of our curve that takes the load below G1's 90 MW step (the \
         price falls from the wind bid to 35 USD/MWh and nothing further down the curve pays for itself); the \
         paper's larger incentives buy reductions (1680-1920 kW of taxis) that its prices, not being bids, cannot \
         be checked against. The next section gives each of the paper's claims its verdict.",
    );
    r.heading("The paper's qualitative claims");
    let r1 = &results[0];
    let mut claims = format!(
        "- No incentive when the wholesale price is low (case 1): incentive {:.2} USD/MWh, profit {:.2} = {:.2} USD: **{}**.\n",
        r1.incentive_usd_per_mwh,
        r1.profit_no_dr,
        r1.profit_dr,
        if r1.incentive_usd_per_mwh == 0.0 {
            "holds"
        } else {
            "fails"
        }
    );
    for (k, x) in results.iter().enumerate().skip(1) {
        claims.push_str(&format!(
            "- Case {}: {}: price {:.2} → {:.2} USD/MWh, profit {:.2} → {:.2} USD.\n",
            k + 1,
            if x.incentive_usd_per_mwh > 0.0 && x.profit_dr > x.profit_no_dr {
                "an incentive raises the profit (holds)"
            } else if x.incentive_usd_per_mwh == 0.0 {
                "the paper offers an incentive and raises the profit; here **it fails**: no incentive \
                 pays, the load cannot be moved below a step for less than it saves"
            } else {
                "**fails**"
            },
            x.price_no_dr,
            x.price_dr,
            x.profit_no_dr,
            x.profit_dr
        ));
    }
    r.text(claims);
    Ok(())
}

/// Table 5: the day by surrogate Lagrangian relaxation, hour by hour.
fn table5(r: &mut Report) -> Result<(), String> {
    // Table 5
    let d = scenario("day")?;
    let day = DayProblem::new(&d).map_err(err)?;
    let slr = day.solve_slr(&Slr::default());
    r.heading("Table 5: the day (160 taxis from 0:00, case 3's market, D = 92 MW × IEEE RTS-79)");
    let mut t = Table::new("table5", ["", "paper", "ours"]);
    t.row([
        text("profit without demand response (USD)"),
        num(351.5, 1),
        num(slr.profit_no_dr, 2),
    ]);
    t.row([
        text("profit with incentive demand response (USD)"),
        num(426.8, 1),
        num(slr.profit_dr, 2),
    ]);
    t.row([
        text("gain"),
        Cell::Percent {
            value: 0.214,
            decimals: 1,
        },
        percent(slr.profit_dr / slr.profit_no_dr - 1.0, 1),
    ]);
    r.table(t);
    r.text(format!(
        "Ours by surrogate Lagrangian relaxation: dual bound {:.2} USD, gap {:.3} % (stop below 1 %), {} iterations, \
         {:.0} ms; paid {:.2} USD to taxis for shifting their charging and {:.2} USD to private EVs. The day's MILP \
         (big-M KKT, {} binaries), solved by HiGHS in `cargo xtask bench ev-aggregator`, gives the proven optimum \
         (see `docs/ev-aggregator.md`; `cargo test -p ev-aggregator --features highs` checks it lies in SLR's \
         bracket). The paper's absolute values depend on its unpublished other load and revenue data.",
        slr.bound,
        100.0 * slr.gap,
        slr.iterations,
        slr.seconds * 1e3,
        slr.taxi_compensation_usd,
        slr.private_incentive_usd,
        day.milp_model(ev_aggregator::day::Formulation::Kkt).0.integers()
    ));
    slr_variants(r)?;
    let mut t = Table::new(
        "table5-hours",
        [
            "hour",
            "D (MW)",
            "taxis charging no DR / DR",
            "price no DR / DR",
            "incentive",
            "profit no DR / DR (USD)",
        ],
    );
    for h in &slr.hours {
        t.row([
            int(h.hour),
            num(d.other_load_mw.at(h.hour), 2),
            group([int(h.taxis_charging_no_dr), int(h.taxis_charging_dr)]),
            pair(h.price_no_dr, h.price_dr, 2),
            num(h.incentive_usd_per_mwh, 2),
            pair(h.profit_no_dr, h.profit_dr, 2),
        ]);
    }
    r.table(t);
    Ok(())
}

/// SLR as published (one block of taxis an iteration under the surrogate optimality
/// condition, the dual function every 16 iterations, coordinate ascent for feasible
/// schedules) against its previous variant (the dual function every iteration, no ascent),
/// on the shipped day, the day with a ten times larger fleet and the held-out day.
fn slr_variants(r: &mut Report) -> Result<(), String> {
    use core_math::validate::ParamGuard;
    use ev_aggregator::day::SlrParams;
    r.heading("SLR as published and its previous variant");
    r.text(
        "Each day solved by SLR with its defaults (one of 4 taxi blocks an iteration under the \
         surrogate optimality condition, the dual function evaluated every 16 iterations, 3 \
         passes of coordinate ascent on the schedules at each evaluation) and by the variant \
         before issue 34 (the dual function every iteration, no ascent); both stop below a 1 % \
         gap to their own bound. `day-10x` has 1600 taxis and 2500 private EVs (the market ten \
         times larger); `day-5x-heldout` (800 taxis, 1250 EVs, other seeds) was committed \
         before it was first solved, after the defaults were set on the other two. HiGHS's \
         proven optima and its times, in the same run as SLR's, are in `cargo xtask bench \
         ev-aggregator` (docs/ev-aggregator.md); times here are one run of this build.",
    );
    let previous = SlrParams {
        bound_every: 1,
        polish_passes: 0,
        ..SlrParams::default()
    }
    .check()
    .map_err(err)?;
    let mut t = Table::new(
        "slr-variants",
        [
            "day",
            "variant",
            "iterations",
            "dual evaluations",
            "feasible profit (USD)",
            "bound (USD)",
            "gap (%)",
            "time (ms)",
        ],
    );
    for name in ["day", "day-10x", "day-5x-heldout"] {
        let p = DayProblem::new(&scenario(name)?).map_err(err)?;
        for (variant, params) in [("as published", Slr::default()), ("previous", previous)] {
            let x = p.solve_slr(&params);
            t.row([
                text(name),
                text(variant),
                int(x.iterations),
                int(x.dual_evaluations),
                num(x.profit_dr, 2),
                num(x.bound, 2),
                num(100.0 * x.gap, 3),
                num(x.seconds * 1e3, 0),
            ]);
        }
    }
    r.table(t);
    Ok(())
}

/// The sweep values whose rows satisfy `keep`, as runs of consecutive values (`step` apart):
/// "84-134", "60, 70-80", or "none".
fn intervals(rows: &[Row], step: f64, keep: impl Fn(&Row) -> bool) -> String {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for r in rows.iter().filter(|r| keep(r)) {
        match out.last_mut() {
            Some(last) if (r.value - last.1 - step).abs() < 1e-9 => last.1 = r.value,
            _ => out.push((r.value, r.value)),
        }
    }
    if out.is_empty() {
        return "none".into();
    }
    out.iter()
        .map(|&(a, b)| {
            if a == b {
                format!("{a}")
            } else {
                format!("{a}-{b}")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The system demand D, the assumption every Table 4 verdict rests on, swept for the four
/// cases at 18:00 and for the day; where each of the paper's claims holds.
fn demand_sweep(r: &mut Report, out: &Path) -> Result<(), String> {
    r.heading("Assumptions as sweeps: the system demand D");
    let (from, to, step) = (60.0, 133.0, 1.0);
    r.text(format!(
        "D at 18:00 (the scenario's `other_load_mw[18]`, 85 MW in every case file) stepped from {from} to {to} MW \
         in {step} MW steps (`ev-aggregator sweep crates/ev-aggregator/scenarios/caseN.toml --param \
         demand_mw={from}:{to}:{step} --hour 18`; above {to} MW the fleet's load no longer fits the 140 MW of \
         generators), each value solved exactly by enumeration. The claims: case 1, no incentive when the wholesale \
         price is low; cases 2-4, an incentive raises the profit. \"Wind marginal\" is where the no-DR price is the \
         wind bid, i.e. where our no-DR price equals Table 4's (the wind bids were fitted to it at 85 MW)."
    ));
    let mut t = Table::new(
        "sweep-demand",
        [
            "case",
            "wind marginal (D, MW)",
            "the claim holds (D, MW)",
            "DR profit gain at 85 MW (USD)",
            "largest gain (USD) at D (MW)",
        ],
    );
    let mut series = Vec::new();
    let mut counts = Vec::new();
    for k in 1..=4 {
        let s = scenario(&format!("case{k}"))?;
        let rows = sweep(
            &s,
            "demand_mw",
            Range::new(from, to, step).map_err(err)?,
            18,
        )
        .map_err(err)?;
        let wind = s
            .generators
            .iter()
            .find(|g| g.name == "wind")
            .map(|g| g.bid.at(18))
            .ok_or("no wind generator")?;
        let claim: Box<dyn Fn(&Row) -> bool> = if k == 1 {
            Box::new(|x: &Row| x.incentive_usd_per_mwh == 0.0)
        } else {
            Box::new(|x: &Row| x.incentive_usd_per_mwh > 0.0 && x.profit_dr > x.profit_no_dr)
        };
        let at85 = rows
            .iter()
            .find(|x| x.value == 85.0)
            .ok_or("85 MW not in the sweep")?;
        let top = rows
            .iter()
            .max_by(|a, b| {
                (a.profit_dr - a.profit_no_dr).total_cmp(&(b.profit_dr - b.profit_no_dr))
            })
            .ok_or("empty sweep")?;
        counts.push((rows.iter().filter(|x| claim(x)).count(), rows.len()));
        t.row([
            int(k),
            text(intervals(&rows, step, |x| {
                (x.price_no_dr - wind).abs() < 1e-9
            })),
            text(intervals(&rows, step, claim)),
            num(at85.profit_dr - at85.profit_no_dr, 2),
            group([num(top.profit_dr - top.profit_no_dr, 2), num(top.value, 0)]),
        ]);
        series.push(Series {
            name: format!("case {k}"),
            points: rows
                .iter()
                .map(|x| (x.value, x.profit_dr - x.profit_no_dr))
                .collect(),
        });
    }
    r.table(t);
    r.text(format!(
        "Of the {} values of D, the claim holds for case 1 at {}, case 2 at {}, case 3 at {} and case 4 at {}. \
         The verdicts of Table 4 at 85 MW (case 2 fails, cases 1, 3 and 4 hold) are therefore verdicts at one \
         chosen D: case 3's incentive pays only while its load can be taken below G1's 90 MW step by shedding \
         a few taxis, and case 2's never pays, at any D, since below the step the price falls by only \
         0.14 USD/MWh.",
        counts[0].1, counts[0].0, counts[1].0, counts[2].0, counts[3].0
    ));
    line_chart(
        &out.join("ev-aggregator-sweep-demand.png"),
        "Demand response's profit gain at 18:00 against the system demand D",
        "D at 18:00 (MW)",
        "profit with DR - without (USD)",
        &series,
        false,
    )?;
    r.figure("ev-aggregator-sweep-demand.png", "DR profit gain against D");

    // the day: D scales the whole RTS-79 profile (the day file's 92 MW peak)
    let d = scenario("day")?;
    let peak = d.other_load_mw.peak();
    let mut t = Table::new(
        "sweep-demand-day",
        [
            "D, the day's peak (MW)",
            "profit no DR / DR (USD)",
            "gain (%)",
            "gap (%)",
        ],
    );
    let (mut holds, mut fails) = (Vec::new(), Vec::new());
    for dp in (80..=130).step_by(5) {
        let mut s = d.clone();
        s.other_load_mw = d.other_load_mw.scaled(f64::from(dp) / peak);
        let slr = DayProblem::new(&s).map_err(err)?.solve_slr(&Slr::default());
        let gain = slr.profit_dr - slr.profit_no_dr;
        if gain > 1e-9 {
            holds.push(dp);
        } else {
            fails.push(dp);
        }
        t.row([
            int(dp as usize),
            pair(slr.profit_no_dr, slr.profit_dr, 2),
            percent(slr.profit_dr / slr.profit_no_dr - 1.0, 1),
            num(100.0 * slr.gap, 2),
        ]);
    }
    let list = |v: &[u32]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    r.text(format!(
        "The day (Table 5's scenario) with the whole RTS-79 profile scaled to a peak D from 80 to 130 MW in 5 MW \
         steps, each solved by surrogate Lagrangian relaxation (stop below a 1 % gap or after 2000 iterations). \
         The paper's claim, that demand response raises the day's profit (351.5 → 426.8 USD), holds at D = {} MW; \
         at D = {} MW SLR finds no gain, and its dual bound leaves at most the gap shown to be found.",
        list(&holds),
        list(&fails)
    ));
    r.table(t);
    Ok(())
}

/// The supply-slope reading of Table 4: the paper's price falls in proportion to the load shed
/// (5.65, 4.39, 4.78 USD/MWh per MW in cases 2-4), which constant bids cannot do. Replace the
/// market by one linear supply curve through each case's no-DR point (steps of `STEP_MW`),
/// its slope fitted to Table 4, and see whether the bilevel optimum then reproduces the
/// paper's incentive, shed, price and profit.
fn supply_slope(r: &mut Report) -> Result<(), String> {
    const STEP_MW: f64 = 0.05;
    const WINDOW_MW: f64 = 10.0;
    r.heading("The supply-slope reading of Table 4 (cases 2-4)");
    // the paper's shed (MW) and price fall per case
    let paper: Vec<(f64, f64)> = TABLE4[1..]
        .iter()
        .map(|p| {
            let shed = (p[3] + p[5] - p[4] - p[6]) / 1000.0;
            (shed, (p[0] - p[1]) / shed)
        })
        .collect();
    // one slope for all three: least squares through the origin, Δp = s · shed
    let common = TABLE4[1..]
        .iter()
        .zip(&paper)
        .map(|(p, (x, _))| (p[0] - p[1]) * x)
        .sum::<f64>()
        / paper.iter().map(|(x, _)| x * x).sum::<f64>();
    r.text(format!(
        "Each case's market replaced by one supply curve: {WINDOW_MW} MW below the case's no-DR load L0 at the \
         curve's lowest price (or 0), then steps of {STEP_MW} MW rising by `s × {STEP_MW}` USD/MWh through Table 4's no-DR price at L0 \
         (so the no-DR rows stay the paper's), up to L0 + {WINDOW_MW} MW. The slope `s` is fitted to Table 4: per \
         case, the paper's price fall over its load shed ({}); or one for all, least squares through the origin \
         ({common:.2} USD/MWh per MW). Our fleet, reports and D as in the case files; the hour solved exactly by \
         enumeration (the curve is a step offer).",
        paper
            .iter()
            .map(|(_, s)| format!("{s:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let mut t = Table::new(
        "supply-slope",
        [
            "case",
            "slope (USD/MWh per MW)",
            "incentive (USD/MWh)",
            "load shed (MW)",
            "price with DR (USD/MWh)",
            "profit no DR / DR (USD)",
        ],
    );
    // largest |ours − paper| with the sloped supply: price with DR, profit with DR; and the
    // profit's with Table 2's constant bids
    let mut worst: (f64, f64) = (0.0, 0.0);
    let mut worst_constant: f64 = 0.0;
    let mut case2_incentive = 0.0;
    for (k, (shed_paper, s_case)) in paper.iter().enumerate() {
        let row = &TABLE4[k + 1];
        let base = scenario(&format!("case{}", k + 2))?;
        let no_dr = hour_problem(&base)?.solve(Method::Enumerate).map_err(err)?;
        worst_constant = worst_constant.max((no_dr.profit_dr - row[8]).abs());
        let l0 = base.other_load_mw.at(base.hour)
            + (no_dr.taxi_load_kw_no_dr + no_dr.private_load_kw_no_dr) / 1000.0;
        for (label, slope) in [("fitted per case", *s_case), ("one for all", common)] {
            let mut s = base.clone();
            let n = (2.0 * WINDOW_MW / STEP_MW).round() as usize;
            s.generators = vec![Generator {
                name: "supply".into(),
                // below the sloped part, whatever its price there
                bid: Hourly::Constant((row[0] - slope * WINDOW_MW).min(0.0)),
                q_min_mw: Hourly::Constant(0.0),
                q_max_mw: Hourly::Constant(l0 - WINDOW_MW),
                segments: (1..=n)
                    .map(|j| Segment {
                        price: Hourly::Constant(row[0] + slope * (j as f64 * STEP_MW - WINDOW_MW)),
                        mw: STEP_MW,
                    })
                    .collect(),
            }];
            s.validate().map_err(err)?;
            let a = hour_problem(&s)?.solve(Method::Enumerate).map_err(err)?;
            let shed = (a.taxi_load_kw_no_dr + a.private_load_kw_no_dr
                - a.taxi_load_kw_dr
                - a.private_load_kw_dr)
                / 1000.0;
            if k == 0 && label == "fitted per case" {
                case2_incentive = a.incentive_usd_per_mwh;
            }
            worst.0 = worst.0.max((a.price_dr - row[1]).abs());
            worst.1 = worst.1.max((a.profit_dr - row[8]).abs());
            t.row([
                group([int(k + 2), text(label)]),
                num(slope, 2),
                versus(num(a.incentive_usd_per_mwh, 2), num(row[2], 2)),
                versus(num(shed, 3), num(*shed_paper, 3)),
                versus(num(a.price_dr, 2), num(row[1], 2)),
                versus(
                    pair(a.profit_no_dr, a.profit_dr, 2),
                    pair(row[7], row[8], 1),
                ),
            ]);
        }
    }
    r.table(t);
    r.text(format!(
        "Ours | the paper's. The slopes are fitted to Table 4 (its price fall per MW shed), so a price between \
         bids is built in; what is not is where the bilevel optimum stops, which our fleet's reports decide: \
         the load shed differs from the paper's (the table), so do the prices with DR, by at most {:.2} USD/MWh. \
         The profits with DR come within {:.2} USD of the paper's on all six rows, where Table 2's constant bids \
         (the Table 4 section) miss by up to {:.2} USD; and case 2 offers an incentive ({:.2} USD/MWh, the \
         paper 5.81), which case 2's constant bids do at no D from 60 to 133 MW (the sweep above). The supply-slope reading is \
         therefore consistent with Table 4's DR rows, with a slope fitted to them: evidence for it, not a \
         reproduction.",
        worst.0, worst.1, worst_constant, case2_incentive
    ));
    Ok(())
}

/// The incentive announced before the fleet is known (sample average over sampled fleets),
/// its value against the deterministic answer, and its score on fresh fleets.
fn uncertain_arrivals(r: &mut Report) -> Result<(), String> {
    use ev_aggregator::stochastic::{FRESH_SEEDS, Stochastic};
    const N: usize = 100;
    const FRESH: usize = 1000;
    const SEED: u64 = 1;
    r.heading("Uncertain arrivals: one incentive for fleets not yet known (18:00)");
    r.text(format!(
        "Each case's samplers draw {N} fleets (taxi SOC and productivity, private EVs: seeds {SEED}-{}), the \
         sample-average incentive maximises the mean profit over them (`ev-aggregator stochastic`); beside it \
         the wait-and-see value WS (each fleet's own optimum), EVPI = WS − SAA, and VSS = SAA − EEV, EEV being \
         the mean profit of the incentive the expected-value problem picks (every sampled vehicle at its \
         distribution's mean). In-sample figures are optimistic for the SAA incentive, which was chosen on \
         them: the last columns score both incentives on {FRESH} fresh fleets (seeds from {}).",
        SEED + N as u64 - 1,
        SEED + FRESH_SEEDS
    ));
    let mut t = Table::new(
        "stochastic",
        [
            "case",
            "SAA incentive (USD/MWh)",
            "mean profit: none / SAA / WS (USD)",
            "EVPI (USD)",
            "mean-value incentive (USD/MWh)",
            "EEV / VSS (USD)",
            "fresh fleets: SAA / mean-value / none (USD)",
            "time (ms)",
        ],
    );
    let inc = |a: Option<f64>| a.map_or_else(|| text("none"), |a| num(a, 2));
    for k in 1..=4 {
        let s = scenario(&format!("case{k}"))?;
        let t0 = Instant::now();
        let st = Stochastic::sample(&s, s.hour, N, SEED).map_err(err)?;
        let x = st.solve(&s.mean_fleet()).map_err(err)?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let fresh = Stochastic::sample(&s, s.hour, FRESH, SEED + FRESH_SEEDS).map_err(err)?;
        t.row([
            int(k),
            inc(x.incentive_usd_per_mwh),
            group([
                num(x.expected_profit_no_dr, 2),
                num(x.expected_profit, 2),
                num(x.wait_and_see, 2),
            ]),
            num(x.evpi, 2),
            inc(x.ev_incentive_usd_per_mwh),
            pair(x.eev, x.vss, 2),
            group([
                num(fresh.expected_profit(x.incentive_usd_per_mwh), 2),
                num(fresh.expected_profit(x.ev_incentive_usd_per_mwh), 2),
                num(fresh.expected_profit(None), 2),
            ]),
            num(ms, 1),
        ]);
    }
    r.table(t);
    r.text(
        "Time: sampling the 100 fleets and solving (reproduction build; `cargo xtask bench ev-aggregator` measures \
         it optimised, `hour/stochastic_100_fleets/case3`). The mean-value fleet is a fleet of identical vehicles, \
         which respond all at once or not at all: its incentive is a poor guide to a real, spread-out fleet, \
         which is what VSS measures.",
    );
    Ok(())
}
