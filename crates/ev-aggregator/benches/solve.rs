//! One hour by enumeration and by the KKT MILP (microlp), enumeration at scale, the
//! stochastic incentive over 100 fleets, the day and the day with a ten times larger fleet
//! (`scenarios/day-10x.toml`) and a held-out day by SLR (as published, and its previous
//! variant: the dual function every iteration, no coordinate ascent) and,
//! with `highs` (on under `cargo xtask bench ev-aggregator`), by HiGHS as SLR's peers; the
//! gaps go to `target/criterion/ev-aggregator-extra.json`. Setup writes the case-3 hour's and
//! the day's MILPs as MPS, with our objectives, to `target/ev-aggregator-peer/` for the SciPy
//! peer (`xtask/peers/ev-aggregator.py`).
use std::hint::black_box;

use core_math::validate::ParamGuard;
use criterion::{Criterion, criterion_group, criterion_main};
use ev_aggregator::bilevel::{HourProblem, Method};
use ev_aggregator::day::{DayProblem, Formulation, Slr, SlrParams};
use ev_aggregator::report::hour_demand;
use ev_aggregator::scenario::Scenario;

fn load(name: &str) -> Scenario {
    let p = format!("{}/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::from_path(std::path::Path::new(&p)).expect("shipped scenario")
}

fn hour(s: &Scenario) -> HourProblem {
    HourProblem::of(s, s.hour).expect("clears")
}

fn export_for_peer(case3: &HourProblem, day: &DayProblem) {
    let dir =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/ev-aggregator-peer");
    std::fs::create_dir_all(&dir).expect("target is writable");
    let k = case3.kkt_model().expect("model");
    std::fs::write(dir.join("hour.mps"), k.model.to_mps("case3_h18")).expect("write");
    std::fs::write(
        dir.join("day.mps"),
        day.milp_model(Formulation::Kkt).0.to_mps("day"),
    )
    .expect("write");
    let h = case3.solve(Method::Enumerate).expect("solves");
    let d = day.solve_slr(&Slr::default());
    let ours = serde_json::json!({"hour": h.profit_dr, "day": d.profit_dr, "day_bound": d.bound});
    std::fs::write(dir.join("ours.json"), ours.to_string()).expect("write");
}

fn benches(c: &mut Criterion) {
    let s3 = load("case3");
    let p3 = hour(&s3);
    let day = DayProblem::new(&load("day")).expect("day");
    export_for_peer(&p3, &day);
    let mut g = c.benchmark_group("hour");
    g.bench_function("enumerate/case3", |b| {
        b.iter(|| black_box(p3.solve(Method::Enumerate)))
    });
    let (taxis, evs) = (s3.taxis(), s3.private_evs());
    g.bench_function("enumerate_from_fleet/case3", |b| {
        b.iter(|| {
            let d = hour_demand(&s3, &taxis, &evs, s3.hour);
            black_box(HourProblem::new(&s3, &d).and_then(|p| p.solve(Method::Enumerate)))
        })
    });
    g.sample_size(10);
    g.bench_function("kkt_milp_microlp/case3", |b| {
        b.iter(|| black_box(p3.solve(Method::KktMilp)))
    });
    #[cfg(feature = "highs")]
    g.bench_function("kkt_milp_highs/case3", |b| {
        b.iter(|| black_box(p3.solve_with(Method::KktMilp, ev_aggregator::model::Backend::Highs)))
    });
    // 10,000 taxis and 100,000 private EVs (the market scaled so the load still clears)
    let mut big = s3.clone();
    if let Some(t) = big.taxis.sample.as_mut() {
        t.count = 10_000;
    }
    if let Some(p) = big.private_evs.sample.as_mut() {
        p.count = 100_000;
    }
    for unit in &mut big.generators {
        unit.q_max_mw = unit.q_max_mw.scaled(10.0);
    }
    let (bt, be) = (big.taxis(), big.private_evs());
    let bd = hour_demand(&big, &bt, &be, big.hour);
    g.bench_function("enumerate_from_fleet/10k_taxis_100k_evs", |b| {
        b.iter(|| {
            let d = hour_demand(&big, &bt, &be, big.hour);
            black_box(HourProblem::new(&big, &d).and_then(|p| p.solve(Method::Enumerate)))
        })
    });
    let bp = HourProblem::new(&big, &bd).expect("clears");
    g.bench_function("enumerate/10k_taxis_100k_evs", |b| {
        b.iter(|| black_box(bp.solve(Method::Enumerate)))
    });
    // the stochastic incentive: 100 fleets sampled and the SAA solved (the target:
    // ≤ 1 s per hour)
    g.bench_function("stochastic_100_fleets/case3", |b| {
        b.iter(|| {
            let st = ev_aggregator::stochastic::Stochastic::sample(&s3, s3.hour, 100, 1);
            black_box(st.and_then(|st| st.solve(&s3.mean_fleet())))
        })
    });
    g.finish();
    let mut g = c.benchmark_group("day");
    g.sample_size(10);
    let ten = DayProblem::new(&load("day-10x")).expect("day-10x");
    let held = DayProblem::new(&load("day-5x-heldout")).expect("day-5x-heldout");
    // the variant before issue 34: the dual function every iteration, no coordinate ascent
    let every = SlrParams {
        bound_every: 1,
        polish_passes: 0,
        ..SlrParams::default()
    }
    .check()
    .expect("valid");
    let mut notes = Vec::new();
    let days = [("day", &day), ("day-10x", &ten), ("day-5x-heldout", &held)];
    for (name, p) in days {
        let slr = p.solve_slr(&Slr::default());
        let old = p.solve_slr(&every);
        println!(
            "{name} SLR: {:.4} USD feasible, bound {:.4}, {} iterations, {} dual evaluations; \
             previous variant: {:.4} USD, {} iterations",
            slr.profit_dr,
            slr.bound,
            slr.iterations,
            slr.dual_evaluations,
            old.profit_dr,
            old.iterations
        );
        notes.push(serde_json::json!({
            "what": format!("{name}: SLR feasible / bound (iterations, dual evaluations)"),
            "value": format!("{:.4} / {:.4} USD ({}, {})", slr.profit_dr, slr.bound, slr.iterations, slr.dual_evaluations),
        }));
        notes.push(serde_json::json!({
            "what": format!("{name}: SLR's previous variant (dual every iteration, no ascent), feasible / bound (iterations)"),
            "value": format!("{:.4} / {:.4} USD ({})", old.profit_dr, old.bound, old.iterations),
        }));
        g.bench_function(format!("slr/{name}"), |b| {
            b.iter(|| black_box(p.solve_slr(&Slr::default())))
        });
        g.bench_function(format!("slr_previous/{name}"), |b| {
            b.iter(|| black_box(p.solve_slr(&every)))
        });
        #[cfg(feature = "highs")]
        {
            use ev_aggregator::model::Backend;
            let r = p
                .solve_milp(Formulation::Segments, Backend::Highs, Some(600.0))
                .expect("HiGHS solves the day");
            println!(
                "{name} MILP (HiGHS, segment blocks): proven optimum {:.4} USD",
                r.bound
            );
            notes.push(serde_json::json!({
                "what": format!("{name}: HiGHS proven optimum; SLR's feasible profit below it"),
                "value": format!("{:.4} USD; {:.3} %", r.bound, 100.0 * (r.bound - slr.profit_dr) / r.bound.abs()),
            }));
        }
    }
    g.bench_function("prepare/day", |b| {
        b.iter(|| black_box(DayProblem::new(&load("day"))))
    });
    g.finish();
    // with `highs`, the in-crate HiGHS solves of the same days, as peers of SLR
    #[cfg(feature = "highs")]
    {
        use ev_aggregator::model::Backend;
        let mut peer = c.benchmark_group("peer");
        peer.sample_size(10);
        for (name, p) in days {
            // the KKT blocks, slower for HiGHS than the segment blocks, on the shipped day only
            let forms: &[_] = if name == "day" {
                &[
                    ("kkt", Formulation::Kkt),
                    ("segments", Formulation::Segments),
                ]
            } else {
                &[("segments", Formulation::Segments)]
            };
            for &(form, f) in forms {
                peer.bench_function(format!("HiGHS MILP ({form} blocks)@day/slr/{name}"), |b| {
                    b.iter(|| black_box(p.solve_milp(f, Backend::Highs, Some(600.0))))
                });
            }
        }
        peer.finish();
    }
    let target = std::env::var("CARGO_TARGET_DIR").unwrap_or_else(|_| "../../target".into());
    let out = std::path::Path::new(&target).join("criterion");
    let _ = std::fs::create_dir_all(&out);
    let _ = std::fs::write(
        out.join("ev-aggregator-extra.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "notes": notes })).unwrap(),
    );
}

criterion_group!(solve, benches);
criterion_main!(solve);
