//! Uncertain arrivals: the incentive is announced before the aggregator knows which taxis and
//! private EVs will turn up and with what charge (the paper's motivation). The fleet's
//! samplers give `N` equally likely fleets; the sample-average approximation (SAA) chooses the
//! one incentive that maximises the mean profit over them, each fleet answering it with its
//! own responders and its own market price.
//!
//! Alongside, the textbook measures (Birge & Louveaux, *Introduction to Stochastic
//! Programming*, ch. 4): the wait-and-see value `WS` (each fleet's own optimum, averaged), the
//! expected value of perfect information `EVPI = WS − SAA`, and the value of the stochastic
//! solution `VSS = SAA − EEV`, where `EEV` is the mean profit of the incentive the
//! expected-value problem ([`Scenario::mean_fleet`]) chooses. All are in-sample; the incentive
//! can be scored on fresh fleets with [`Stochastic::expected_profit`].
//!
//! Each fleet's profit is a step function of the incentive, with breaks at its thresholds, so
//! the SAA optimum is one of the fleets' thresholds (or none): every candidate is scored on
//! every fleet by one merge per fleet, `O(N · (C + S))` for `C` candidates and `S` steps.
use serde::Serialize;

use crate::Error;
use crate::bilevel::{HourProblem, Method};
use crate::scenario::Scenario;

/// One fleet's curve reduced to what the incentive decides: per step (step 0 = no incentive)
/// its threshold, its margin `(p − λ)·x` and the energy it gives up.
#[derive(Debug, Clone)]
struct Fleet {
    threshold: Vec<f64>,
    margin: Vec<f64>,
    forgone_mwh: Vec<f64>,
}

impl Fleet {
    fn of(p: &HourProblem) -> Result<Self, Error> {
        let mut f = Fleet {
            threshold: Vec::with_capacity(p.steps.len()),
            margin: Vec::with_capacity(p.steps.len()),
            forgone_mwh: Vec::with_capacity(p.steps.len()),
        };
        for (k, st) in p.steps.iter().enumerate() {
            // a step whose load cannot clear ends the curve: no larger incentive is feasible
            let Ok((_, margin)) = p.margin(k) else {
                break;
            };
            f.threshold.push(st.incentive.unwrap_or(f64::NEG_INFINITY));
            f.margin.push(margin);
            f.forgone_mwh.push(st.forgone_kwh(&p.steps[0]) / 1000.0);
        }
        Ok(f)
    }

    /// The profit at incentive `a` given the step `k` in force.
    fn profit(&self, k: usize, a: f64) -> f64 {
        self.margin[k] - if k == 0 { 0.0 } else { a * self.forgone_mwh[k] }
    }
}

/// Where the seeds of fresh fleets start, past any in-sample seed: `seed + FRESH_SEEDS` scores
/// an incentive chosen on fleets `seed, seed + 1, …` out of sample.
pub const FRESH_SEEDS: u64 = 1_000_000;

/// `N` sampled fleets for one hour.
#[derive(Debug, Clone)]
pub struct Stochastic {
    fleets: Vec<Fleet>,
    hour: usize,
}

/// The stochastic incentive and its measures (all USD, means over the fleets).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StochasticResult {
    /// Hour of the day.
    pub hour: usize,
    /// Fleets sampled.
    pub scenarios: usize,
    /// The SAA incentive, USD/MWh (`None`: offering none is best).
    pub incentive_usd_per_mwh: Option<f64>,
    /// Its mean profit (the SAA objective, in-sample).
    pub expected_profit: f64,
    /// The mean profit without an incentive.
    pub expected_profit_no_dr: f64,
    /// Wait-and-see: each fleet's own optimal profit, averaged.
    pub wait_and_see: f64,
    /// The expected-value problem's incentive, USD/MWh (`None`: none).
    pub ev_incentive_usd_per_mwh: Option<f64>,
    /// EEV: that incentive's mean profit over the fleets.
    pub eev: f64,
    /// Value of the stochastic solution, `expected_profit − eev` (≥ 0).
    pub vss: f64,
    /// Expected value of perfect information, `wait_and_see − expected_profit` (≥ 0).
    pub evpi: f64,
}

impl Stochastic {
    /// `n ≥ 1` fleets of the scenario at `hour`, the `i`-th with its taxi sampler's seed
    /// `seed + i` and its private sampler's `seed + i + 2^32` (listed vehicles in every fleet).
    pub fn sample(s: &Scenario, hour: usize, n: usize, seed: u64) -> Result<Self, Error> {
        if n == 0 {
            return Err(Error::InvalidValue {
                field: "scenarios".into(),
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        let fleets = (0..n as u64)
            .map(|i| {
                let mut si = s.clone();
                if let Some(t) = si.taxis.sample.as_mut() {
                    t.seed = seed.wrapping_add(i);
                }
                if let Some(p) = si.private_evs.sample.as_mut() {
                    p.seed = seed.wrapping_add(i).wrapping_add(1 << 32);
                }
                Fleet::of(&HourProblem::of(&si, hour)?)
            })
            .collect::<Result<_, Error>>()?;
        Ok(Self { fleets, hour })
    }

    /// The mean profit of announcing `incentive` (USD/MWh; `None`: no incentive, so nobody
    /// gives up charging) to these fleets: in each, every vehicle whose threshold is at most
    /// the incentive gives up and is paid it.
    pub fn expected_profit(&self, incentive: Option<f64>) -> f64 {
        let total: f64 = self
            .fleets
            .iter()
            .map(|f| match incentive {
                None => f.profit(0, 0.0),
                Some(a) => {
                    let k = f.threshold.partition_point(|&t| t <= a).saturating_sub(1);
                    f.profit(k, a)
                }
            })
            .sum();
        total / self.fleets.len() as f64
    }

    /// The SAA incentive over these fleets, and the measures beside it; `mean_fleet` is the
    /// expected-value problem (usually `Scenario::mean_fleet` of the sampled scenario).
    pub fn solve(&self, mean_fleet: &Scenario) -> Result<StochasticResult, Error> {
        // candidates: every fleet's thresholds, ascending
        let mut cand: Vec<f64> = self
            .fleets
            .iter()
            .flat_map(|f| f.threshold.iter().skip(1).copied())
            .collect();
        cand.sort_by(f64::total_cmp);
        cand.dedup();
        // one pointer per fleet: the step in force at the current candidate
        let mut at = vec![0usize; self.fleets.len()];
        let no_dr = self.expected_profit(None);
        let mut best = (None, no_dr);
        for &a in &cand {
            let mut total = 0.0;
            for (f, k) in self.fleets.iter().zip(at.iter_mut()) {
                while *k + 1 < f.threshold.len() && f.threshold[*k + 1] <= a {
                    *k += 1;
                }
                total += f.profit(*k, a);
            }
            let mean = total / self.fleets.len() as f64;
            // strictly better only: ties keep the lower incentive
            if mean > best.1 + 1e-9 {
                best = (Some(a), mean);
            }
        }
        let wait_and_see = self
            .fleets
            .iter()
            .map(|f| {
                (0..f.threshold.len())
                    .map(|k| f.profit(k, f.threshold[k].max(0.0)))
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .sum::<f64>()
            / self.fleets.len() as f64;
        let ev = HourProblem::of(mean_fleet, self.hour)?.solve(Method::Enumerate)?;
        let ev_incentive =
            (ev.taxis_responding + ev.private_responding > 0).then_some(ev.incentive_usd_per_mwh);
        let eev = self.expected_profit(ev_incentive);
        Ok(StochasticResult {
            hour: self.hour,
            scenarios: self.fleets.len(),
            incentive_usd_per_mwh: best.0,
            expected_profit: best.1,
            expected_profit_no_dr: no_dr,
            wait_and_see,
            ev_incentive_usd_per_mwh: ev_incentive,
            eev,
            vss: best.1 - eev,
            evpi: wait_and_see - best.1,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(name: &str) -> Scenario {
        let text = match name {
            "case3" => include_str!("../scenarios/case3.toml"),
            _ => include_str!("../scenarios/case4.toml"),
        };
        Scenario::from_toml(text).unwrap()
    }

    /// Brute force: every candidate incentive scored fleet by fleet through the hour problem
    /// itself (the step in force found by `step_at`, eq. 6 at the announced incentive).
    #[test]
    fn the_saa_incentive_is_the_best_candidate_by_brute_force() {
        let s = case("case3");
        let st = Stochastic::sample(&s, 18, 12, 40).unwrap();
        let r = st.solve(&s.mean_fleet()).unwrap();
        let problems: Vec<HourProblem> = (0..12u64)
            .map(|i| {
                let mut si = s.clone();
                si.taxis.sample.as_mut().unwrap().seed = 40 + i;
                si.private_evs.sample.as_mut().unwrap().seed = 40 + i + (1 << 32);
                HourProblem::of(&si, 18).unwrap()
            })
            .collect();
        let mean_at = |a: f64| {
            problems
                .iter()
                .map(|p| {
                    let st = crate::report::step_at(&p.steps, a).unwrap();
                    let x = st.load_kw() / 1000.0;
                    let price = p.market.price(p.other_load_mw + x).unwrap();
                    let paid = if st.incentive.is_some() { a } else { 0.0 };
                    (p.retail_price - price) * x - paid * st.forgone_kwh(&p.steps[0]) / 1000.0
                })
                .sum::<f64>()
                / 12.0
        };
        let none = problems
            .iter()
            .map(|p| p.outcome(0).unwrap().profit)
            .sum::<f64>()
            / 12.0;
        let mut best = (None, none);
        for p in &problems {
            for st in &p.steps[1..] {
                let a = st.incentive.unwrap();
                if mean_at(a) > best.1 + 1e-9 {
                    best = (Some(a), mean_at(a));
                }
            }
        }
        assert!(
            (r.expected_profit - best.1).abs() < 1e-9,
            "{r:?} vs {best:?}"
        );
        assert_eq!(r.incentive_usd_per_mwh.is_some(), best.0.is_some());
        assert!((st.expected_profit(r.incentive_usd_per_mwh) - best.1).abs() < 1e-9);
        assert!((r.expected_profit_no_dr - none).abs() < 1e-9);
        // the measures' signs: WS ≥ SAA ≥ EEV, and the no-DR mean is a candidate's
        assert!(r.evpi >= -1e-9 && r.vss >= -1e-9, "{r:?}");
        assert!(r.expected_profit >= r.expected_profit_no_dr - 1e-9);
        // one fleet: SAA is that fleet's own optimum, EVPI 0
        let one = Stochastic::sample(&s, 18, 1, 40).unwrap();
        let r1 = one.solve(&s.mean_fleet()).unwrap();
        assert!(r1.evpi.abs() < 1e-9);
        assert_eq!(
            r1.expected_profit,
            problems[0].solve(Method::Enumerate).unwrap().profit_dr
        );
        assert!(Stochastic::sample(&s, 18, 0, 1).is_err());
    }

    /// The mean-value fleet: identical taxis at the midpoints, private EVs at the means, the
    /// class counts exact.
    #[test]
    fn the_mean_fleet_puts_every_sampled_vehicle_at_its_mean() {
        let s = case("case4");
        let m = s.mean_fleet();
        assert!(m.taxis.sample.is_none() && m.private_evs.sample.is_none());
        let t = m.taxis();
        assert_eq!(t.len(), 192);
        assert!(t.iter().all(|x| x.soc == 0.5 && x.productivity == 1.0));
        let e = m.private_evs();
        assert_eq!(e.len(), 250);
        assert_eq!(e.iter().filter(|x| x.class == 1).count(), 50);
        assert!(
            e.iter()
                .all(|x| x.battery_kwh == 18.0 && (x.soc - 0.673).abs() < 1e-3)
        );
        m.validate().unwrap();
    }
}
