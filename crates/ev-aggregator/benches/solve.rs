//! One hour by enumeration and by the KKT MILP (microlp), the day by SLR, enumeration at
//! scale, the stochastic incentive over 100 fleets (`cargo xtask bench ev-aggregator`). Setup writes the case-3 hour's and the day's
//! MILPs as MPS, with our objectives, to `target/ev-aggregator-peer/` for the HiGHS peer
//! (`xtask/peers/ev-aggregator.py`).
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ev_aggregator::bilevel::{HourProblem, Method};
use ev_aggregator::day::{DayProblem, Formulation, Slr};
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
    g.bench_function("slr/day", |b| {
        b.iter(|| black_box(day.solve_slr(&Slr::default())))
    });
    #[cfg(feature = "highs")]
    for (name, form) in [
        ("kkt", Formulation::Kkt),
        ("segments", Formulation::Segments),
    ] {
        use ev_aggregator::model::Backend;
        let r = day
            .solve_milp(form, Backend::Highs, Some(600.0))
            .expect("HiGHS solves the day");
        println!("day {name} MILP (HiGHS): proven optimum {:.4} USD", r.bound);
        g.bench_function(format!("milp_{name}_highs/day"), |b| {
            b.iter(|| black_box(day.solve_milp(form, Backend::Highs, Some(600.0))))
        });
    }
    g.bench_function("prepare/day", |b| {
        b.iter(|| black_box(DayProblem::new(&load("day"))))
    });
    g.finish();
}

criterion_group!(solve, benches);
criterion_main!(solve);
