//! Integration tests: the solvers agree (enumeration certifies the MILP), SLR's bounds
//! bracket the day's optimum, the paper's qualitative claims, the tool.
mod data;

use core_math::validate::ParamGuard;
use ev_aggregator::bilevel::{HourProblem, Method};
use ev_aggregator::day::{DayProblem, Formulation, Slr, SlrParams};
#[cfg(feature = "highs")]
use ev_aggregator::model::Backend;
use ev_aggregator::scenario::Scenario;
use proptest::prelude::*;

fn case(name: &str) -> Scenario {
    let p = format!("{}/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::from_path(std::path::Path::new(&p)).unwrap()
}

/// The scenario's samplers set to `taxis` taxis and `evs` private EVs, and with `seed` the
/// taxis' seed (the EVs' `seed + 1`; `None`: the seeds kept).
fn resample(s: &mut Scenario, taxis: usize, evs: usize, seed: Option<u64>) {
    if let Some(t) = s.taxis.sample.as_mut() {
        t.count = taxis;
        t.seed = seed.unwrap_or(t.seed);
    }
    if let Some(p) = s.private_evs.sample.as_mut() {
        p.count = evs;
        p.seed = seed.map_or(p.seed, |x| x + 1);
    }
}

fn problem(s: &Scenario, hour: usize) -> HourProblem {
    HourProblem::of(s, hour).unwrap()
}

#[test]
fn kkt_milp_equals_enumeration_on_every_shipped_case() {
    for name in ["case1", "case2", "case3", "case4", "day"] {
        let s = case(name);
        for hour in [s.hour, 3, 9, 17] {
            let p = problem(&s, hour);
            let a = p.solve(Method::Enumerate).unwrap();
            let b = p.solve(Method::KktMilp).unwrap();
            assert!(
                (a.profit_dr - b.profit_dr).abs() < 1e-6 * a.profit_dr.abs().max(1.0),
                "{name} hour {hour}: enumerate {} vs milp {}",
                a.profit_dr,
                b.profit_dr
            );
            assert!(a.profit_dr >= a.profit_no_dr - 1e-9);
        }
    }
}

#[test]
fn enumeration_is_the_best_step_by_brute_force() {
    let s = case("case3");
    let p = problem(&s, s.hour);
    let r = p.solve(Method::Enumerate).unwrap();
    let best = p
        .outcomes()
        .iter()
        .map(|o| o.profit)
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(r.profit_dr, best);
    // and each outcome equals eq. 6 recomputed from the step by hand
    for (i, st) in p.steps.iter().enumerate() {
        let o = p.outcome(i).unwrap();
        let x = st.load_kw() / 1000.0;
        let forgone = (p.steps[0].load_kw() - st.load_kw()) / 1000.0;
        let want = 50.0 * x - o.price * x - st.incentive.unwrap_or(0.0) * forgone;
        assert!((o.profit - want).abs() < 1e-9);
    }
}

/// Every case's claim (case 1: no incentive at a low wholesale price; cases 2-4: an incentive
/// that lowers the price and raises the profit), each with its verdict. Case 2 is a known
/// failure: at 85 MW the load sits 0.585 MW above G1's 90 MW step, and taking it below
/// lowers the price by only 0.14 USD/MWh (wind 35.14, G1 35) on the fleet's 5 MWh, less
/// than the incentive and the lost retail margin on the 0.585 MWh shed, so no incentive pays;
/// the paper's 31.75 USD/MWh is no generator's bid.
#[test]
fn the_papers_qualitative_claims_each_with_its_verdict() {
    // (case, the paper's claim holds here)
    for (name, holds) in [
        ("case1", true),
        ("case2", false),
        ("case3", true),
        ("case4", true),
    ] {
        let r = problem(&case(name), 18).solve(Method::Enumerate).unwrap();
        let claim = if name == "case1" {
            r.incentive_usd_per_mwh == 0.0 && r.profit_dr == r.profit_no_dr
        } else {
            r.incentive_usd_per_mwh > 0.0
                && r.price_dr < r.price_no_dr
                && r.profit_dr > r.profit_no_dr + 1.0
        };
        assert_eq!(claim, holds, "{name}: {r:?}");
        if !holds {
            // the known failure, as it fails: no incentive, nothing changes
            assert_eq!(r.incentive_usd_per_mwh, 0.0, "{name}");
            assert_eq!(r.profit_dr, r.profit_no_dr, "{name}");
        }
    }
}

/// The sweep's rows are the hour solved at each D: at 85 MW the case files' own results.
#[test]
fn the_demand_sweep_passes_through_the_case_files() {
    use ev_aggregator::sweep::{Range, sweep};
    for name in ["case1", "case2", "case3", "case4"] {
        let s = case(name);
        let rows = sweep(&s, "demand_mw", Range::new(80.0, 90.0, 5.0).unwrap(), 18).unwrap();
        let r = problem(&s, 18).solve(Method::Enumerate).unwrap();
        assert_eq!(rows[1].value, 85.0);
        assert_eq!(rows[1].profit_dr, r.profit_dr, "{name}");
        assert_eq!(rows[1].price_no_dr, r.price_no_dr, "{name}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    /// Random markets (bids, minimum outputs), fleets and other loads: the MILP equals the
    /// enumeration.
    #[test]
    fn kkt_milp_equals_enumeration_on_random_cases(
        seed in 0u64..1_000_000,
        bids in proptest::collection::vec(10.0f64..120.0, 2..5),
        load in 20.0f64..120.0,
        q_min in 0.0f64..6.0,
        taxis in 1usize..40,
        evs in 0usize..60,
    ) {
        let mut s = case("case3");
        s.generators.truncate(bids.len().min(4));
        for (g, b) in s.generators.iter_mut().zip(&bids) {
            g.bid = ev_aggregator::scenario::Hourly::Constant(b.round());
        }
        s.generators[0].q_min_mw = ev_aggregator::scenario::Hourly::Constant(q_min);
        let cap: f64 = s.generators.iter().map(|g| g.capacity_mw(s.hour)).sum();
        s.other_load_mw = ev_aggregator::scenario::Hourly::Constant(load.min(cap - 10.0).max(q_min));
        resample(&mut s, taxis, evs, Some(seed));
        let p = problem(&s, s.hour);
        let a = p.solve(Method::Enumerate).unwrap();
        let b = p.solve(Method::KktMilp).unwrap();
        prop_assert!((a.profit_dr - b.profit_dr).abs() < 1e-6 * a.profit_dr.abs().max(1.0),
            "enumerate {} vs milp {}", a.profit_dr, b.profit_dr);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, .. ProptestConfig::default() })]
    /// The target: on 200 random step-offer markets (2-4 generators, each a first
    /// block and 0-3 segments at rising prices), enumeration = KKT MILP (microlp), and = HiGHS
    /// with the `highs` feature, objectives equal to 1e-6 relative.
    #[test]
    fn step_offer_markets_enumeration_equals_the_milp(
        seed in 0u64..1_000_000,
        gens in proptest::collection::vec(
            (10.0f64..60.0, 5.0f64..40.0, proptest::collection::vec((0.5f64..15.0, 2.0f64..30.0), 0..4)),
            2..5,
        ),
        load in 0.2f64..0.9,
        taxis in 1usize..40,
        evs in 0usize..60,
    ) {
        let mut s = case("case3");
        s.generators = gens
            .iter()
            .enumerate()
            .map(|(i, (bid, mw, segs))| {
                let mut price = bid.round();
                ev_aggregator::scenario::Generator {
                    name: format!("G{i}"),
                    bid: ev_aggregator::scenario::Hourly::Constant(price),
                    q_min_mw: ev_aggregator::scenario::Hourly::Constant(0.0),
                    q_max_mw: ev_aggregator::scenario::Hourly::Constant(mw.round()),
                    segments: segs
                        .iter()
                        .map(|(up, m)| {
                            price += up.round();
                            ev_aggregator::scenario::Segment {
                                price: ev_aggregator::scenario::Hourly::Constant(price),
                                mw: m.round(),
                            }
                        })
                        .collect(),
                }
            })
            .collect();
        let cap: f64 = s.generators.iter().map(|g| g.capacity_mw(s.hour)).sum();
        // room for the fleet's load (at most 40 taxis × 30 kW + 60 EVs × 10 kW = 1.8 MW)
        s.other_load_mw = ev_aggregator::scenario::Hourly::Constant(((cap - 2.0) * load).max(0.0));
        resample(&mut s, taxis, evs, Some(seed));
        s.validate().unwrap();
        let p = problem(&s, s.hour);
        let a = p.solve(Method::Enumerate).unwrap();
        let b = p.solve(Method::KktMilp).unwrap();
        let tol = 1e-6 * a.profit_dr.abs().max(1.0);
        prop_assert!((a.profit_dr - b.profit_dr).abs() < tol,
            "enumerate {} vs milp {}", a.profit_dr, b.profit_dr);
        #[cfg(feature = "highs")]
        {
            let c = p.solve_with(Method::KktMilp, Backend::Highs).unwrap();
            prop_assert!((a.profit_dr - c.profit_dr).abs() < tol,
                "enumerate {} vs highs {}", a.profit_dr, c.profit_dr);
        }
    }
}

/// A day small enough for microlp to prove: `taxis` taxis, `evs` private EVs.
fn small_day(taxis: usize, evs: usize) -> Scenario {
    let mut s = case("day");
    resample(&mut s, taxis, evs, None);
    // scale the other load so that these few vehicles still meet the 90 MW step at the peak
    let scale = (taxis as f64 * 30.0 + evs as f64 * 3.0) / 5585.0;
    if let ev_aggregator::scenario::Hourly::PerHour(v) = &mut s.other_load_mw {
        for d in v.iter_mut() {
            *d = 90.0 - (92.0 - *d) * scale.max(0.05);
        }
    }
    s
}

/// The exact day optimum of a tiny fleet by dynamic programming over the joint state (every
/// taxi's number of charges so far): an independent reference for the MILP and SLR.
fn joint_dp(p: &DayProblem, f: &ev_aggregator::scenario::TaxiFleet) -> f64 {
    use std::collections::HashMap;
    let k = p.taxis();
    let taxis: Vec<_> = (0..k).map(|j| p.taxi(j)).collect();
    let mut states: HashMap<Vec<usize>, f64> = HashMap::from([(vec![0; k], 0.0)]);
    for h in 0..24 {
        let mut next: HashMap<Vec<usize>, f64> = HashMap::new();
        for (c, v) in &states {
            for mask in 0..(1u32 << k) {
                let mut c2 = c.clone();
                let mut val = *v;
                let mut ok = true;
                for j in 0..k {
                    let charge = mask >> j & 1 == 1;
                    if charge {
                        c2[j] += 1;
                        val -= taxis[j].1[h];
                    }
                    let e = taxis[j].0 + c2[j] as f64 * (f.charge_kw + f.drive_kwh)
                        - (h + 1) as f64 * f.drive_kwh;
                    ok &= e >= f.soc_floor * f.battery_kwh - 1e-9 && e <= f.battery_kwh + 1e-9;
                }
                if !ok {
                    continue;
                }
                val += p.hour_value(h, mask.count_ones() as usize);
                let slot = next.entry(c2).or_insert(f64::NEG_INFINITY);
                *slot = slot.max(val);
            }
        }
        states = next;
    }
    states.values().copied().fold(f64::NEG_INFINITY, f64::max) + p.own_forgone_usd()
}

#[test]
fn slr_profit_le_exact_optimum_le_slr_bound() {
    let s = small_day(3, 12);
    let p = DayProblem::new(&s).unwrap();
    let opt = joint_dp(&p, &s.taxis);
    // the defaults, the bound every iteration (the variant before issue 34), one block (every
    // taxi each iteration: no free bounds skipped), no heuristic
    let variants = [
        SlrParams::default(),
        SlrParams {
            bound_every: 1,
            ..SlrParams::default()
        },
        SlrParams {
            blocks: 1,
            ..SlrParams::default()
        },
        SlrParams {
            polish_passes: 0,
            blocks: 3,
            bound_every: 5,
            ..SlrParams::default()
        },
        // M near 1 collapses the step at once: the multipliers stop, no block can improve,
        // and every iteration's bound is the surrogate Lagrangian itself
        SlrParams {
            m: 1.01,
            max_iterations: 40,
            ..SlrParams::default()
        },
    ];
    let mut slr = None;
    for v in variants {
        let r = p.solve_slr(
            &SlrParams {
                tolerance: 1e-4,
                ..v
            }
            .check()
            .unwrap(),
        );
        assert!(
            r.profit_dr <= opt + 1e-6,
            "{v:?}: SLR feasible {} > optimum {opt}",
            r.profit_dr
        );
        assert!(
            opt <= r.bound + 1e-6,
            "{v:?}: optimum {opt} > SLR bound {}",
            r.bound
        );
        assert!(r.dual_evaluations >= 1 && r.dual_evaluations <= r.iterations + 2);
        if v.m < 2.0 {
            assert!(r.dual_evaluations > 30, "{r:?}");
        }
        slr.get_or_insert(r);
    }
    let slr = slr.unwrap();
    assert!(opt >= slr.profit_no_dr - 1e-9);
    // both day MILPs: the incumbent (the day without demand response) is feasible and earns
    // its stated profit
    for form in [Formulation::Kkt, Formulation::Segments] {
        let (m, _, start) = p.milp_model(form);
        assert!(
            m.violation(&start) < 1e-6,
            "{form:?}: {}",
            m.violation(&start)
        );
        assert!(
            (m.objective_at(&start) - slr.profit_no_dr).abs() < 1e-6,
            "{form:?}"
        );
    }
    // both MILPs reach the exact optimum through HiGHS (microlp does not finish: see the docs)
    #[cfg(feature = "highs")]
    for form in [Formulation::Kkt, Formulation::Segments] {
        let milp = p.solve_milp(form, Backend::Highs, Some(120.0)).unwrap();
        assert!(
            (milp.bound - opt).abs() < 1e-6 * opt.abs().max(1.0),
            "{form:?}: MILP {} vs exact {opt}",
            milp.bound
        );
        assert!((milp.profit_dr - opt).abs() < 1e-6 * opt.abs().max(1.0));
    }
}

/// The day-horizon target, its accuracy half (the time half is `cargo xtask bench
/// ev-aggregator`): on the shipped day, the day with a ten times larger fleet and a held-out
/// day (committed before it was first solved), SLR's feasible profit within 1 % of HiGHS's
/// proven optimum, its bound above it.
#[cfg(feature = "highs")]
#[test]
fn slr_within_one_percent_of_the_highs_optimum() {
    for name in ["day", "day-10x", "day-5x-heldout"] {
        let p = DayProblem::new(&case(name)).unwrap();
        let slr = p.solve_slr(&Slr::default());
        let milp = p
            .solve_milp(Formulation::Segments, Backend::Highs, Some(600.0))
            .unwrap();
        let opt = milp.bound;
        assert!(opt.is_finite(), "{name}: HiGHS proved nothing");
        assert!(
            slr.profit_dr <= opt + 1e-6 && opt <= slr.bound + 1e-6,
            "{name}: {} / {opt} / {}",
            slr.profit_dr,
            slr.bound
        );
        assert!(
            opt - slr.profit_dr <= 0.01 * opt.abs(),
            "{name}: SLR {} vs optimum {opt}",
            slr.profit_dr
        );
        eprintln!(
            "{name}: SLR {:.4} ({:.3} % below), bound {:.4}, optimum {opt:.4}, {} iterations",
            slr.profit_dr,
            100.0 * (opt - slr.profit_dr) / opt.abs(),
            slr.bound,
            slr.iterations
        );
    }
}

/// The full day: HiGHS proves both MILPs' optimum, equal, and SLR's bracket holds it.
#[cfg(feature = "highs")]
#[test]
fn day_milp_optimum_inside_the_slr_bracket() {
    let p = DayProblem::new(&case("day")).unwrap();
    let slr = p.solve_slr(&Slr::default());
    let kkt = p
        .solve_milp(Formulation::Kkt, Backend::Highs, Some(300.0))
        .unwrap();
    let seg = p
        .solve_milp(Formulation::Segments, Backend::Highs, Some(300.0))
        .unwrap();
    assert!(
        (kkt.bound - seg.bound).abs() < 1e-5 * kkt.bound.abs(),
        "{} vs {}",
        kkt.bound,
        seg.bound
    );
    assert!(slr.profit_dr <= kkt.bound + 1e-6 && kkt.bound <= slr.bound + 1e-6);
}

#[test]
fn day_with_demand_response_earns_more_and_slr_closes_the_gap() {
    let p = DayProblem::new(&case("day")).unwrap();
    let r = p.solve_slr(&Slr::default());
    assert!(r.gap < 0.01, "gap {}", r.gap);
    assert!(
        r.profit_dr > r.profit_no_dr * 1.05,
        "{} vs {}",
        r.profit_dr,
        r.profit_no_dr
    );
    assert!(r.taxi_compensation_usd >= -1e-9);
}

#[test]
fn bad_scenarios_name_the_field_or_hour() {
    let base = std::fs::read_to_string(format!(
        "{}/scenarios/case3.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let err = |text: String| Scenario::from_toml(&text).unwrap_err().to_string();
    assert!(err(base.replace("soc_max = 0.8", "soc_max = 1.2")).contains("taxis.sample.soc_max"));
    assert!(
        err(base.replace("q_max_mw = 20.0 },", "q_max_mw = -20.0 },"))
            .contains("generators[1].q_max_mw")
    );
    assert!(err(base.replace("[taxis]", "[taxis]\nwheels = 4")).contains("wheels"));
    // demand above total generation (140 MW): an error naming the hour
    let s = Scenario::from_toml(&base.replace("85.0, 85.0, 81.6", "185.0, 185.0, 81.6")).unwrap();
    let msg = HourProblem::of(&s, 18).unwrap_err().to_string();
    assert!(msg.contains("hour 18") && msg.contains("140"), "{msg}");
}

mod tool {
    /// Runs the tool; its exit code, stdout and stderr.
    fn run_captured(exe: &str, args: &[&str]) -> std::io::Result<(i32, String, String)> {
        let out = std::process::Command::new(exe).args(args).output()?;
        Ok((
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        ))
    }

    const EXE: &str = env!("CARGO_BIN_EXE_ev-aggregator");

    /// A fresh temporary folder for one test.
    fn temp(tag: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("ev-agg-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn path(name: &str) -> String {
        format!("{}/scenarios/{name}", env!("CARGO_MANIFEST_DIR"))
    }

    /// The interface: `sweep ... --json` rows with the six fields; bad ranges and
    /// unknown fields are one line naming them, exit 1.
    #[test]
    fn sweep_prints_its_rows_and_refuses_bad_ranges() {
        let dir = temp("sweep");
        let svg = dir.join("d.svg");
        let (code, out, err) = run_captured(
            EXE,
            &[
                "sweep",
                &path("case3.toml"),
                "--param",
                "demand_mw=80:90:5",
                "--hour",
                "18",
                "--json",
                "--svg",
                svg.to_str().unwrap(),
            ],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["param"], "demand_mw");
        let rows = v["rows"].as_array().unwrap();
        assert_eq!(rows.len(), 3);
        for r in rows {
            for k in [
                "value",
                "price_no_dr",
                "price_dr",
                "incentive_usd_per_mwh",
                "profit_no_dr",
                "profit_dr",
            ] {
                assert!(r[k].is_number(), "{k} in {out}");
            }
        }
        // at 85 MW, case 3's own answer
        assert!(rows[1]["incentive_usd_per_mwh"].as_f64().unwrap() > 0.0);
        assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
        std::fs::remove_dir_all(&dir).ok();
        for (param, needle) in [
            ("demand_mw=90:80:1", "empty"),
            ("demand_mw=80:90:0", "sweep step: 0"),
            ("demand_mw=80:90", "FROM:TO:STEP"),
            ("nothing=1:2:1", "no field `nothing`"),
            ("taxis.soc_floor=0.5:1.5:0.5", "taxis.soc_floor"),
        ] {
            let (code, _, err) =
                run_captured(EXE, &["sweep", &path("case3.toml"), "--param", param]).unwrap();
            assert_eq!(code, 1, "{param}");
            assert!(
                err.contains(needle) && err.lines().count() == 1,
                "{param}: {err}"
            );
        }
    }

    /// `import` from the shipped samples writes a scenario `solve` reads; a daylight-saving
    /// day and an ambiguous node are one line naming the row and field, exit 1.
    #[test]
    fn import_builds_a_scenario_from_the_samples() {
        let data = |f: &str| {
            format!(
                "{}/../../testdata/ev-aggregator/formats/{f}",
                env!("CARGO_MANIFEST_DIR")
            )
        };
        let dir = temp("import");
        let out = dir.join("s.json");
        let (lmp, load, acn) = (
            data("pjm_da_hrl_lmps.csv"),
            data("pjm_hrl_load_metered.csv"),
            data("acn_sessions.json"),
        );
        let (code, msg, err) = run_captured(
            EXE,
            &[
                "import",
                &path("case3.toml"),
                "--date",
                "2019-06-03",
                "--hour",
                "18",
                "--pjm-lmp",
                &lmp,
                "--pnode",
                "PSEG",
                "--pjm-load",
                &load,
                "--acn-sessions",
                &acn,
                out.to_str().unwrap(),
            ],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        assert!(msg.contains("5 private EVs"), "{msg}");
        let (code, v, err) =
            run_captured(EXE, &["solve", out.to_str().unwrap(), "--json"]).unwrap();
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&v).unwrap();
        assert_eq!(v["hour"], 18);
        std::fs::remove_dir_all(&dir).ok();
        let entsoe = data("entsoe_day_ahead_prices.csv");
        for (args, needle) in [
            (
                vec!["--date", "2019-10-27", "--entsoe-prices", entsoe.as_str()],
                "row 1, Day-ahead Price (EUR/MWh): 2019-10-27 has 25 hours",
            ),
            (
                vec!["--date", "2019-06-03", "--pjm-lmp", lmp.as_str()],
                "row 1, pnode_name: several in the file",
            ),
        ] {
            let case = path("case3.toml");
            let mut all = vec!["import", case.as_str()];
            all.extend(args);
            let (code, _, err) = run_captured(EXE, &all).unwrap();
            assert_eq!(code, 1);
            assert!(err.contains(needle) && err.lines().count() == 1, "{err}");
        }
    }

    /// `stochastic --json`: the result and the out-of-sample score, as the docs list them.
    #[test]
    fn stochastic_prints_the_saa_incentive_and_its_measures() {
        let (code, out, err) = run_captured(
            EXE,
            &[
                "stochastic",
                &path("case4.toml"),
                "--scenarios",
                "20",
                "--out-of-sample",
                "50",
                "--json",
            ],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let r = &v["result"];
        for k in [
            "expected_profit",
            "expected_profit_no_dr",
            "wait_and_see",
            "eev",
            "vss",
            "evpi",
        ] {
            assert!(r[k].is_number(), "{k} in {out}");
        }
        assert_eq!(r["scenarios"], 20);
        assert!(r["incentive_usd_per_mwh"].as_f64().unwrap() > 0.0, "{out}");
        let o = &v["out_of_sample"];
        assert_eq!(o["scenarios"], 50);
        assert!(o["saa_profit"].as_f64().unwrap() > o["no_dr_profit"].as_f64().unwrap());
        let (code, _, err) = run_captured(
            EXE,
            &["stochastic", &path("case4.toml"), "--scenarios", "0"],
        )
        .unwrap();
        assert_eq!(code, 2, "{err}");
    }

    #[test]
    fn solve_curve_export() {
        let (code, out, err) = run_captured(
            EXE,
            &["solve", &path("case3.toml"), "--hour", "18", "--json"],
        )
        .unwrap();
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        for k in [
            "incentive_usd_per_mwh",
            "price_no_dr",
            "price_dr",
            "taxi_load_kw_no_dr",
            "taxi_load_kw_dr",
            "private_load_kw_no_dr",
            "private_load_kw_dr",
            "profit_no_dr",
            "profit_dr",
            "taxis_responding",
            "private_responding",
        ] {
            assert!(v[k].is_number(), "{k} in {out}");
        }
        let who = v["responders"].as_array().unwrap();
        assert_eq!(
            who.len() as u64,
            v["taxis_responding"].as_u64().unwrap() + v["private_responding"].as_u64().unwrap()
        );
        assert!(
            who.iter().all(|r| r["threshold"].as_f64().unwrap()
                <= v["incentive_usd_per_mwh"].as_f64().unwrap())
        );
        let (code, out, _) =
            run_captured(EXE, &["solve", &path("day.toml"), "--day", "--json"]).unwrap();
        assert_eq!(code, 0);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert!(v["gap"].as_f64().unwrap() < 0.01 && v["hours"].as_array().unwrap().len() == 24);
        let (code, out, _) = run_captured(
            EXE,
            &["curve", &path("case3.toml"), "--hour", "18", "--json"],
        )
        .unwrap();
        assert_eq!(code, 0);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert!(v["steps"].as_array().unwrap().len() > 5);
        let dir = temp("export");
        let mps = dir.join("h.mps");
        let (code, out, _) = run_captured(
            EXE,
            &[
                "export",
                &path("case3.toml"),
                "--hour",
                "18",
                "--mps",
                mps.to_str().unwrap(),
            ],
        )
        .unwrap();
        assert_eq!(code, 0, "{out}");
        assert!(std::fs::read_to_string(&mps).unwrap().contains("ENDATA"));
    }

    #[test]
    fn bad_input_is_one_line_and_nonzero() {
        let bad = std::env::temp_dir().join(format!("ev-agg-bad-{}.toml", std::process::id()));
        let text = std::fs::read_to_string(path("case3.toml"))
            .unwrap()
            .replace("soc_floor = 0.2", "soc_floor = 2.0");
        std::fs::write(&bad, text).unwrap();
        let (bad, case3) = (bad.to_str().unwrap().to_string(), path("case3.toml"));
        // bad input: exit 1 and one line naming it
        for args in [
            vec!["solve", bad.as_str()],
            vec!["solve", "/nonexistent.toml"],
            vec!["solve", case3.as_str(), "--day", "--method", "enumerate"],
        ] {
            let (code, _, err) = run_captured(EXE, &args).unwrap();
            assert_eq!(code, 1, "{args:?}");
            assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        }
        // usage errors: exit 2 with clap's usage
        for args in [
            vec!["solve", case3.as_str(), "--hour", "24"],
            vec!["solve", case3.as_str(), "--method", "simplex"],
            vec!["export", case3.as_str(), "--hour", "18", "/tmp/x.mps"],
        ] {
            let (code, _, err) = run_captured(EXE, &args).unwrap();
            assert_eq!(code, 2, "{args:?}");
            assert!(err.starts_with("error:"), "{args:?}: {err}");
        }
    }
}
