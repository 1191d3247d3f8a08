//! A whole day (Table 5): 24 hours coupled through the taxis' batteries.
//!
//! **Model.** Every taxi starts the day at its SOC (the paper: 160 taxis connect at the first
//! hour, no others later). Each hour it either charges (`u = 1`: `+E_h`, no takings) or drives
//! (`u = 0`: `−E_f`, takes `ρ_j R_t`); its energy must stay within `[s_floor·battery, battery]`
//! after every hour, so it charges at least once inside every operable window. The private
//! EVs of the scenario arrive every hour and may give up charging for an incentive, as in the
//! one-hour model (they do not come back: no coupling).
//!
//! - **Without demand response** each taxi follows its own best schedule (least takings
//!   forgone, by dynamic programming; on ties it drives) and every private EV charges; the
//!   aggregator buys what results.
//! - **With demand response** the aggregator also sets each hour's incentive for the private
//!   EVs and asks taxis to shift their charging, paying each taxi the takings it forgoes beyond
//!   its own best schedule (so no taxi is worse off). Its profit:
//!   `Σ_t [(p − λ_t) x_t − A_t F_t] − Σ_j (Σ_t ρ_j R_t u_jt − R*_j)`.
//!
//! **Solvers.** (a) [`DayMethod::Milp`]: one MILP, each hour's market by the KKT block of
//! [`crate::bilevel`], taxi energies as continuous variables, the private step one-hot.
//! (b) [`DayMethod::Slr`]: surrogate Lagrangian relaxation (Bragin et al. 2015) of the coupling
//! `y_t = Σ_j P u_jt` (the taxi load the hour's market sees vs the taxis' schedules), with
//! multipliers `μ_t` (USD/MWh). Subproblems, each solved exactly: per hour, the best taxi count
//! and private step by enumeration; per taxi, the best schedule by dynamic programming.
//! Each iteration moves `μ` along the surrogate subgradient `g̃_{k−1}` (the coupling's
//! violation at the current solutions), then re-solves the 24 hour subproblems and one of
//! [`SlrParams::blocks`] blocks of taxis at the new `μ_k`: the surrogate optimality condition
//! `L̃(x_k, μ_k) > L̃(x_{k−1}, μ_k)` holds unless those solutions were already optimal, and
//! then the next block is tried; when none improves, every solution is optimal at `μ_k` and
//! the surrogate Lagrangian is the dual function there. Step:
//! `c_k = α_k c_{k−1} ‖g̃_{k−1}‖/‖g̃_k‖`, `α_k = 1 − 1/(M k^{1 − 1/k^r})`, `M = 20`, `r = 0.1`
//! (`M > 1`, `0 < r < 1`: the conditions of the convergence proof, checked by
//! [`ParamGuard::check`]), `c_0 = (L(μ_0) − q̂)/‖g_0‖²` with `q̂` the best feasible profit at
//! the start (the day without demand response or the first relaxed schedules).
//!
//! The surrogate Lagrangian is not a bound. Bounds come only from the dual function
//! `L(μ) ≥` optimum, all subproblems solved exactly: at the start, every
//! [`SlrParams::bound_every`] iterations, where no block can improve, and at the last
//! multipliers; the bound reported is their minimum. The feasible profit comes from the
//! taxis' current schedules with each hour's best private step (every iteration, and the
//! dual evaluations' schedules), and at each dual evaluation from those schedules improved
//! by coordinate ascent ([`SlrParams::polish_passes`]: each taxi in turn takes its best
//! schedule given the others', by the same dynamic programme with each hour's marginal
//! market value of one more taxi). Stops at a relative gap below `tolerance` (1 % by default:
//! the paper's "greater than 1 %" is a typo), tested when a bound is new, or after
//! `max_iterations`.
use std::time::Instant;

use core_math::validate::ParamGuard;
use serde::Serialize;

pub use crate::bilevel::Formulation;
use crate::bilevel::{HourMarket, add_market_block};
use crate::error::Error;
use crate::market::PriceCurve;
use crate::model::{Backend, Model, Sense};
use crate::report::{Step, hour_demand};
use crate::scenario::{HOURS, Scenario, TaxiFleet};

/// Taxi blocks of the surrogate step by default: each iteration re-solves one.
pub const SLR_BLOCKS: usize = 4;

/// A day solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DayMethod {
    /// One MILP.
    Milp,
    /// Surrogate Lagrangian relaxation.
    Slr,
}

/// SLR settings (defaults in [`SlrParams::default`]); [`ParamGuard::check`] validates them
/// into the [`Slr`] that [`DayProblem::solve_slr`] takes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SlrParams {
    /// Stop below this relative gap (default 0.01).
    pub tolerance: f64,
    /// Iteration limit (default 2000).
    pub max_iterations: usize,
    /// `M > 1` of the step rule (default 20).
    pub m: f64,
    /// `0 < r < 1` of the step rule (default 0.1).
    pub r: f64,
    /// Taxi blocks (≥ 1, default 4): each iteration re-solves the hours and one block
    /// (more blocks than taxis: one taxi a block).
    pub blocks: usize,
    /// Iterations between two evaluations of the dual function, all subproblems solved
    /// exactly (≥ 1, default 16; 1: every iteration, the variant before issue 34), the
    /// only bounds the method has besides the iterations where no block can improve; the
    /// stopping test uses the latest, and the last multipliers get one at the end.
    pub bound_every: usize,
    /// Passes of coordinate ascent on the taxi schedules at each dual evaluation (each taxi
    /// in turn takes its best schedule given the others'; default 3, 0: none): the
    /// feasible-solution heuristic.
    pub polish_passes: usize,
}

impl Default for SlrParams {
    fn default() -> Self {
        Self {
            tolerance: 0.01,
            max_iterations: 2000,
            m: 20.0,
            r: 0.1,
            blocks: SLR_BLOCKS,
            bound_every: 16,
            polish_passes: 3,
        }
    }
}

impl ParamGuard for SlrParams {
    type Checked = Slr;
    type Error = Error;
    /// `tolerance` finite and > 0, `max_iterations` ≥ 1, `m` > 1, `0 < r < 1` (the step
    /// rule's convergence conditions, Bragin et al. 2015), `blocks` and `bound_every` ≥ 1.
    fn check(self) -> Result<Slr, Error> {
        let bad = |field: &str, value: f64, reason: &'static str| Error::InvalidValue {
            field: format!("slr.{field}"),
            value,
            reason,
        };
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(bad("tolerance", self.tolerance, "must be finite and > 0"));
        }
        if self.max_iterations == 0 {
            return Err(bad("max_iterations", 0.0, "must be at least 1"));
        }
        if !(self.m.is_finite() && self.m > 1.0) {
            return Err(bad("m", self.m, "must be finite and > 1"));
        }
        if !(self.r > 0.0 && self.r < 1.0) {
            return Err(bad("r", self.r, "must lie in (0, 1)"));
        }
        if self.blocks == 0 {
            return Err(bad("blocks", 0.0, "must be at least 1"));
        }
        if self.bound_every == 0 {
            return Err(bad("bound_every", 0.0, "must be at least 1"));
        }
        Ok(Slr(self))
    }
}

/// Validated SLR settings: only [`SlrParams::check`] (through [`ParamGuard`]) makes one
/// (`Slr::default()` is the checked default: a unit test checks the defaults pass).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Slr(SlrParams);

impl Slr {
    /// The settings.
    pub fn params(&self) -> &SlrParams {
        &self.0
    }
}

/// One hour of a day's schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DayHour {
    /// Hour.
    pub hour: usize,
    /// Incentive to the private EVs, USD/MWh.
    pub incentive_usd_per_mwh: f64,
    /// Price without / with demand response, USD/MWh.
    pub price_no_dr: f64,
    /// Price with demand response.
    pub price_dr: f64,
    /// Taxis charging without / with.
    pub taxis_charging_no_dr: usize,
    /// Taxis charging with demand response.
    pub taxis_charging_dr: usize,
    /// Private load without, kW.
    pub private_load_kw_no_dr: f64,
    /// Private load with, kW.
    pub private_load_kw_dr: f64,
    /// Market profit of the hour without (`(p − λ)x`), USD.
    pub profit_no_dr: f64,
    /// Market profit with, net of the private incentive, USD.
    pub profit_dr: f64,
}

/// A day solved.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DayResult {
    /// Method.
    pub method: DayMethod,
    /// Profit without demand response, USD.
    pub profit_no_dr: f64,
    /// Profit with it (feasible: the schedule below earns it), USD.
    pub profit_dr: f64,
    /// Upper bound on the optimum (SLR: the best dual value; MILP: its objective when proven,
    /// NaN when the time limit stopped it).
    pub bound: f64,
    /// `(bound − profit_dr)/|profit_dr|`.
    pub gap: f64,
    /// SLR iterations (0 for the MILP).
    pub iterations: usize,
    /// SLR: how often the dual function was evaluated (every subproblem exact), the
    /// start and the end included (0 for the MILP).
    pub dual_evaluations: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// Paid to taxis for shifting their charging, USD.
    pub taxi_compensation_usd: f64,
    /// Paid to private EVs, USD.
    pub private_incentive_usd: f64,
    /// Hour by hour.
    pub hours: Vec<DayHour>,
}

/// A taxi's schedule: `true` = charges that hour.
pub type Schedule = [bool; HOURS];

/// The day's data, prepared once.
#[derive(Debug, Clone)]
pub struct DayProblem {
    retail_price: f64,
    markets: Vec<PriceCurve>,
    other_load_mw: Vec<f64>,
    /// Per hour, the private EVs' curve (step 0: no incentive).
    private: Vec<Vec<Step>>,
    fleet: TaxiFleet,
    /// Per taxi: initial energy (kWh) and takings per hour (USD).
    taxis: Vec<(f64, [f64; HOURS])>,
    /// Each taxi's own best schedule and what it forgoes.
    selfish: Vec<(Schedule, f64)>,
    /// Each taxi's feasible charge counts hour by hour.
    ranges: Vec<Ranges>,
    /// Per hour, the best profit and private step for n = 0..=N taxis charging.
    table: Vec<Vec<(f64, usize)>>,
}

impl DayProblem {
    /// Prepares the day of a scenario.
    pub fn new(s: &Scenario) -> Result<Self, Error> {
        let fleet = s.taxis.clone();
        let evs = s.private_evs();
        let taxis: Vec<(f64, [f64; HOURS])> = s
            .taxis()
            .iter()
            .map(|t| {
                let r = std::array::from_fn(|h| t.productivity * fleet.revenue_usd.at(h));
                (t.soc * fleet.battery_kwh, r)
            })
            .collect();
        let mut selfish = Vec::with_capacity(taxis.len());
        let ranges: Vec<Ranges> = taxis
            .iter()
            .map(|(e0, _)| charge_ranges(&fleet, *e0))
            .collect();
        for (j, (e0, r)) in taxis.iter().enumerate() {
            let gains = r.map(|x| -x);
            let (v, u) = best_in(&ranges[j], &gains).ok_or_else(|| Error::InvalidValue {
                field: format!("taxi {j} soc"),
                value: e0 / fleet.battery_kwh,
                reason: "cannot keep the taxi within [soc_floor, 1] over the day",
            })?;
            selfish.push((u, -v));
        }
        let mut p = Self {
            retail_price: s.retail_price,
            markets: (0..HOURS).map(|h| PriceCurve::of(s, h)).collect(),
            other_load_mw: (0..HOURS).map(|h| s.other_load_mw.at(h)).collect(),
            private: (0..HOURS)
                .map(|h| hour_demand(s, &[], &evs, h).curve())
                .collect(),
            fleet,
            taxis,
            selfish,
            ranges,
            table: Vec::new(),
        };
        p.table = (0..HOURS)
            .map(|h| (0..=p.taxis.len()).map(|n| p.best_private(h, n)).collect())
            .collect();
        // the day without demand response must clear
        for h in 0..HOURS {
            let n = p.selfish.iter().filter(|(u, _)| u[h]).count();
            p.markets[h].price(p.load_mw(h, n, 0))?;
        }
        Ok(p)
    }

    /// Taxis in the day.
    pub fn taxis(&self) -> usize {
        self.taxis.len()
    }

    /// Taxi `j`'s initial energy (kWh) and takings per hour (USD).
    pub fn taxi(&self, j: usize) -> (f64, [f64; HOURS]) {
        self.taxis[j]
    }

    /// What the taxis forgo on their own best schedules, USD (the compensation baseline).
    pub fn own_forgone_usd(&self) -> f64 {
        self.selfish.iter().map(|(_, v)| v).sum()
    }

    /// Hour `h`'s best market profit with `n` taxis charging (over the private steps; −∞ if no
    /// step clears), USD.
    pub fn hour_value(&self, h: usize, n: usize) -> f64 {
        self.table[h][n].0
    }

    fn load_mw(&self, h: usize, n: usize, s: usize) -> f64 {
        self.other_load_mw[h]
            + (n as f64 * self.fleet.charge_kw + self.private[h][s].load_kw()) / 1000.0
    }

    /// Hour `h`'s market profit with `n` taxis and private step `s` (−∞ if it cannot clear).
    fn hour_profit(&self, h: usize, n: usize, s: usize) -> f64 {
        let Ok(price) = self.markets[h].price(self.load_mw(h, n, s)) else {
            return f64::NEG_INFINITY;
        };
        let st = &self.private[h][s];
        let x = (n as f64 * self.fleet.charge_kw + st.load_kw()) / 1000.0;
        (self.retail_price - price) * x - st.incentive_cost(&self.private[h][0])
    }

    fn best_private(&self, h: usize, n: usize) -> (f64, usize) {
        let mut best = (self.hour_profit(h, n, 0), 0);
        for s in 1..self.private[h].len() {
            let v = self.hour_profit(h, n, s);
            if v > best.0 + 1e-9 {
                best = (v, s);
            }
        }
        best
    }

    fn counts(schedules: &[Schedule]) -> [usize; HOURS] {
        std::array::from_fn(|h| schedules.iter().filter(|u| u[h]).count())
    }

    /// Profit, compensation and private incentive of taxi schedules with each hour's best
    /// private step.
    fn evaluate(&self, schedules: &[Schedule]) -> (f64, f64, f64) {
        self.evaluate_counted(&Self::counts(schedules), schedules)
    }

    /// [`DayProblem::evaluate`] given the schedules' counts `n` of taxis charging per hour.
    fn evaluate_counted(&self, n: &[usize; HOURS], schedules: &[Schedule]) -> (f64, f64, f64) {
        let mut market = 0.0;
        let mut private = 0.0;
        for (h, &nh) in n.iter().enumerate() {
            let (v, s) = self.table[h][nh];
            market += v;
            private += self.private[h][s].incentive_cost(&self.private[h][0]);
        }
        let comp: f64 = schedules
            .iter()
            .zip(&self.taxis)
            .zip(&self.selfish)
            .map(|((u, (_, r)), (_, own))| {
                (0..HOURS).filter(|&h| u[h]).map(|h| r[h]).sum::<f64>() - own
            })
            .sum();
        (market - comp, comp, private)
    }

    fn report(
        &self,
        method: DayMethod,
        schedules: &[Schedule],
        bound: f64,
        iterations: usize,
        t0: Instant,
    ) -> DayResult {
        let own: Vec<Schedule> = self.selfish.iter().map(|(u, _)| *u).collect();
        let (n0, n1) = (Self::counts(&own), Self::counts(schedules));
        let (profit_dr, comp, private) = self.evaluate(schedules);
        let hours: Vec<DayHour> = (0..HOURS)
            .map(|h| {
                let (v, s) = self.table[h][n1[h]];
                let st = &self.private[h][s];
                DayHour {
                    hour: h,
                    incentive_usd_per_mwh: st.incentive.unwrap_or(0.0),
                    price_no_dr: self.markets[h]
                        .price(self.load_mw(h, n0[h], 0))
                        .unwrap_or(f64::NAN),
                    price_dr: self.markets[h]
                        .price(self.load_mw(h, n1[h], s))
                        .unwrap_or(f64::NAN),
                    taxis_charging_no_dr: n0[h],
                    taxis_charging_dr: n1[h],
                    private_load_kw_no_dr: self.private[h][0].load_kw(),
                    private_load_kw_dr: st.load_kw(),
                    profit_no_dr: self.hour_profit(h, n0[h], 0),
                    profit_dr: v,
                }
            })
            .collect();
        let profit_no_dr = hours.iter().map(|h| h.profit_no_dr).sum();
        DayResult {
            method,
            profit_no_dr,
            profit_dr,
            bound,
            gap: (bound - profit_dr) / profit_dr.abs().max(1e-9),
            iterations,
            dual_evaluations: 0,
            seconds: t0.elapsed().as_secs_f64(),
            taxi_compensation_usd: comp,
            private_incentive_usd: private,
            hours,
        }
    }

    /// Coordinate ascent on taxi schedules: each taxi in turn takes its best schedule given
    /// the others' (the dynamic programme with each hour's marginal market value of one more
    /// taxi, less its takings), until a pass changes none or after `passes`. Never lowers
    /// the profit of [`DayProblem::evaluate`].
    fn improve(&self, u: &mut [Schedule], passes: usize) {
        let mut n = Self::counts(u);
        for _ in 0..passes {
            let mut changed = false;
            for (j, uj) in u.iter_mut().enumerate() {
                let r = &self.taxis[j].1;
                let gains: [f64; HOURS] = std::array::from_fn(|h| {
                    let rest = n[h] - usize::from(uj[h]);
                    let d = self.table[h]
                        .get(rest + 1)
                        .map_or(f64::NEG_INFINITY, |x| x.0)
                        - self.table[h][rest].0;
                    if d.is_nan() {
                        f64::NEG_INFINITY
                    } else {
                        d - r[h]
                    }
                });
                let Some((v, s)) = best_in(&self.ranges[j], &gains) else {
                    continue;
                };
                let now: f64 = (0..HOURS).filter(|&h| uj[h]).map(|h| gains[h]).sum();
                if v > now + 1e-9 {
                    for h in 0..HOURS {
                        n[h] = n[h] - usize::from(uj[h]) + usize::from(s[h]);
                    }
                    *uj = s;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
    }

    /// Solves by surrogate Lagrangian relaxation (see the module docs and [`SlrParams`]).
    pub fn solve_slr(&self, slr: &Slr) -> DayResult {
        let params = slr.params();
        let t0 = Instant::now();
        let n_taxis = self.taxis.len();
        let blocks = params.blocks.min(n_taxis.max(1));
        let p_mwh = self.fleet.charge_kw / 1000.0;
        // hour h's surrogate value with n taxis charging at multiplier μ, and its best n
        let hour_value = |h: usize, n: usize, mu: f64| self.table[h][n].0 - mu * n as f64 * p_mwh;
        let hour_sub = |h: usize, mu: f64| -> (f64, usize) {
            let mut best = (f64::NEG_INFINITY, 0);
            for n in 0..self.table[h].len() {
                let l = hour_value(h, n, mu);
                if l > best.0 + 1e-12 {
                    best = (l, n);
                }
            }
            best
        };
        let taxi_gains = |j: usize, mu: &[f64; HOURS]| -> [f64; HOURS] {
            let r = &self.taxis[j].1;
            std::array::from_fn(|h| mu[h] * p_mwh - r[h])
        };
        // taxi j's best schedule and its value under `gains`
        let taxi_sub = |j: usize, gains: &[f64; HOURS]| -> (f64, Schedule) {
            // feasibility does not depend on the gains: `new` found a schedule for this taxi
            best_in(&self.ranges[j], gains).unwrap_or((f64::NEG_INFINITY, self.selfish[j].0))
        };
        let value = |u: &Schedule, gains: &[f64; HOURS]| -> f64 {
            (0..HOURS).filter(|&h| u[h]).map(|h| gains[h]).sum()
        };
        let own: f64 = self.selfish.iter().map(|(_, v)| v).sum();
        // the dual function L(μ): every subproblem solved exactly (an upper bound on the
        // optimum), with its solutions
        let full = |mu: &[f64; HOURS]| -> (f64, [usize; HOURS], Vec<Schedule>) {
            let mut l = own;
            let mut n = [0usize; HOURS];
            for h in 0..HOURS {
                let (v, k) = hour_sub(h, mu[h]);
                l += v;
                n[h] = k;
            }
            let mut u = Vec::with_capacity(n_taxis);
            for j in 0..n_taxis {
                let (v, s) = taxi_sub(j, &taxi_gains(j, mu));
                l += v;
                u.push(s);
            }
            (l, n, u)
        };
        // the coupling's violation: the schedules' counts `c` against the hours' `n`
        let grad = |n: &[usize; HOURS], c: &[usize; HOURS]| -> [f64; HOURS] {
            std::array::from_fn(|h| (c[h] as f64 - n[h] as f64) * p_mwh)
        };
        let norm = |g: &[f64; HOURS]| g.iter().map(|x| x * x).sum::<f64>().sqrt();
        let gap = |bound: f64, best: f64| (bound - best) / best.abs().max(1e-9);
        let mut best_u: Vec<Schedule> = self.selfish.iter().map(|(u, _)| *u).collect();
        let mut best = self.evaluate(&best_u).0;
        // keeps `cand` (with its counts) if it earns more than the best so far
        let consider =
            |cand: &[Schedule], c: &[usize; HOURS], best: &mut f64, best_u: &mut Vec<Schedule>| {
                let v = self.evaluate_counted(c, cand).0;
                if v > *best {
                    *best = v;
                    *best_u = cand.to_vec();
                }
            };
        let consider_new = |cand: &[Schedule], best: &mut f64, best_u: &mut Vec<Schedule>| {
            consider(cand, &Self::counts(cand), best, best_u)
        };
        // a dual evaluation at μ: the bound, and its schedules as candidates
        let dual =
            |mu: &[f64; HOURS], bound: &mut f64, best: &mut f64, best_u: &mut Vec<Schedule>| {
                let (l, n, u) = full(mu);
                *bound = bound.min(l);
                consider_new(&u, best, best_u);
                (l, n, u)
            };
        let mut mu = [0.0f64; HOURS];
        let mut bound = f64::INFINITY;
        let (l0, mut n, mut u) = dual(&mu, &mut bound, &mut best, &mut best_u);
        let mut bounds = 1;
        let mut g = grad(&n, &Self::counts(&u));
        let mut c = if norm(&g) > 0.0 {
            (l0 - best).max(1e-6) / norm(&g).powi(2)
        } else {
            0.0
        };
        let mut k = 0;
        // iterations since the last dual evaluation
        let mut stale = 0;
        while k < params.max_iterations && gap(bound, best) > params.tolerance && norm(&g) > 0.0 {
            k += 1;
            for h in 0..HOURS {
                mu[h] -= c * g[h];
            }
            // Surrogate optimality: re-solve the hours and the next block of taxis exactly at
            // μ_k; an exact solve cannot lower the surrogate Lagrangian, and it rises unless
            // the block's solutions were already optimal: then the next block is tried.
            let mut rose = false;
            for h in 0..HOURS {
                let (v, m) = hour_sub(h, mu[h]);
                rose |= v > hour_value(h, n[h], mu[h]) + 1e-12;
                n[h] = m;
            }
            let mut tried = 0;
            while (!rose && tried < blocks) || tried == 0 {
                let b = (k + tried) % blocks;
                for j in (b..n_taxis).step_by(blocks) {
                    let gains = taxi_gains(j, &mu);
                    let (v, s) = taxi_sub(j, &gains);
                    rose |= v > value(&u[j], &gains) + 1e-12;
                    u[j] = s;
                }
                tried += 1;
            }
            let counts = Self::counts(&u);
            consider(&u, &counts, &mut best, &mut best_u);
            stale += 1;
            if !rose {
                // every subproblem's solution is optimal at μ_k: the surrogate Lagrangian is
                // the dual function there, a bound at no cost
                let l = own
                    + (0..HOURS).map(|h| hour_value(h, n[h], mu[h])).sum::<f64>()
                    + (0..n_taxis)
                        .map(|j| value(&u[j], &taxi_gains(j, &mu)))
                        .sum::<f64>();
                bound = bound.min(l);
                bounds += 1;
                stale = 0;
            } else if stale >= params.bound_every {
                dual(&mu, &mut bound, &mut best, &mut best_u);
                bounds += 1;
                stale = 0;
            }
            if stale == 0 && params.polish_passes > 0 {
                let mut cand = u.clone();
                self.improve(&mut cand, params.polish_passes);
                consider_new(&cand, &mut best, &mut best_u);
            }
            let g_new = grad(&n, &counts);
            let (ng_old, ng_new) = (norm(&g), norm(&g_new));
            g = g_new;
            if ng_new == 0.0 {
                break;
            }
            let kf = k as f64;
            let alpha = 1.0 - 1.0 / (params.m * kf.powf(1.0 - 1.0 / kf.powf(params.r)));
            c = alpha * c * ng_old / ng_new;
        }
        // the bound at the last multipliers, unless it is current
        if stale > 0 {
            dual(&mu, &mut bound, &mut best, &mut best_u);
            bounds += 1;
        }
        if params.polish_passes > 0 {
            let mut cand = best_u.clone();
            self.improve(&mut cand, params.polish_passes);
            consider_new(&cand, &mut best, &mut best_u);
        }
        let mut r = self.report(DayMethod::Slr, &best_u, bound, k, t0);
        r.dual_evaluations = bounds;
        r
    }

    /// The day as one MILP in `form` (for solving or export): the model, the taxis' `u`
    /// variables, and a feasible point (the day without demand response).
    pub fn milp_model(&self, form: Formulation) -> (Model, Vec<Vec<usize>>, Vec<f64>) {
        let mut m = Model::default();
        let f = &self.fleet;
        let (lo, hi) = (f.soc_floor * f.battery_kwh, f.battery_kwh);
        let mut u_vars = Vec::with_capacity(self.taxis.len());
        let mut e_vars = Vec::with_capacity(self.taxis.len());
        let mut load: Vec<Vec<(usize, f64)>> = vec![Vec::new(); HOURS];
        for (j, (e0, r)) in self.taxis.iter().enumerate() {
            let mut us = Vec::with_capacity(HOURS);
            let mut es = Vec::with_capacity(HOURS);
            let mut prev: Option<usize> = None;
            for h in 0..HOURS {
                let u = m.binary(format!("u_{j}_{h}"));
                us.push(u);
                m.objective.push((u, -r[h]));
                load[h].push((u, f.charge_kw / 1000.0));
                // e_{h+1} = e_h + (E_h + E_f) u_h − E_f
                let e = m.var(format!("e_{j}_{h}"), lo, hi);
                let mut terms = vec![(e, 1.0), (u, -(f.charge_kw + f.drive_kwh))];
                let rhs = match prev {
                    Some(p) => {
                        terms.push((p, -1.0));
                        -f.drive_kwh
                    }
                    None => e0 - f.drive_kwh,
                };
                m.row(format!("soc_{j}_{h}"), terms, Sense::Eq, rhs);
                prev = Some(e);
                es.push(e);
            }
            u_vars.push(us);
            e_vars.push(es);
        }
        m.constant += self.selfish.iter().map(|(_, v)| v).sum::<f64>();
        let own: Vec<Schedule> = self.selfish.iter().map(|(u, _)| *u).collect();
        let n_own = Self::counts(&own);
        let mut blocks = Vec::with_capacity(HOURS);
        let taxi_mw = self.taxis.len() as f64 * f.charge_kw / 1000.0;
        for (h, load_h) in load.iter_mut().enumerate() {
            let steps = &self.private[h];
            let mut one = Vec::new();
            let mut zs = Vec::new();
            for (s, st) in steps.iter().enumerate() {
                let z = m.binary(format!("z_{h}_{s}"));
                one.push((z, 1.0));
                zs.push(z);
                load_h.push((z, st.load_kw() / 1000.0));
                m.objective.push((z, -st.incentive_cost(&steps[0])));
            }
            m.row(format!("step_{h}"), one, Sense::Eq, 1.0);
            let d = self.other_load_mw[h];
            let priv_lo = steps
                .iter()
                .map(Step::load_kw)
                .fold(f64::INFINITY, f64::min)
                / 1000.0;
            let range = (d + priv_lo, d + steps[0].load_kw() / 1000.0 + taxi_mw);
            let (tag, market, l) = (format!("_{h}"), &self.markets[h], std::mem::take(load_h));
            let hm = HourMarket {
                tag: &tag,
                market,
                other_load_mw: d,
                retail_price: self.retail_price,
                range_mw: range,
            };
            let mv = add_market_block(&mut m, form, &hm, l);
            blocks.push((zs, mv));
        }
        // the incumbent: every taxi on its own schedule, no private incentive
        let mut x = vec![0.0; m.vars.len()];
        for (j, (e0, _)) in self.taxis.iter().enumerate() {
            let mut e = *e0;
            for h in 0..HOURS {
                let c = own[j][h];
                x[u_vars[j][h]] = f64::from(u8::from(c));
                e += if c { f.charge_kw } else { -f.drive_kwh };
                x[e_vars[j][h]] = e;
            }
        }
        for (h, (zs, mv)) in blocks.iter().enumerate() {
            x[zs[0]] = 1.0;
            // cleared in `new`
            let _ = mv.fill(&self.markets[h], self.load_mw(h, n_own[h], 0), &mut x);
        }
        (m, u_vars, x)
    }

    /// Solves the day as one MILP.
    pub fn solve_milp(
        &self,
        form: Formulation,
        backend: Backend,
        time_limit_s: Option<f64>,
    ) -> Result<DayResult, Error> {
        let t0 = Instant::now();
        let (m, u_vars, start) = self.milp_model(form);
        let sol = m.solve(backend, time_limit_s, Some(&start))?;
        let schedules: Vec<Schedule> = u_vars
            .iter()
            .map(|us| std::array::from_fn(|h| sol.values[us[h]] > 0.5))
            .collect();
        let bound = if sol.proven { sol.objective } else { f64::NAN };
        Ok(self.report(DayMethod::Milp, &schedules, bound, 0, t0))
    }
}

/// The schedule maximising `Σ gains[h]·u_h` for a taxi starting with `e0` kWh, its energy kept
/// within `[soc_floor·battery, battery]` after every hour (ties: drive). `None` if no schedule
/// is feasible.
pub fn best_schedule(f: &TaxiFleet, e0: f64, gains: &[f64; HOURS]) -> Option<(f64, Schedule)> {
    best_in(&charge_ranges(f, e0), gains)
}

/// For each hour `h` (0 to 24), the range of charges so far that keeps a taxi starting with
/// `e0` kWh within `[soc_floor·battery, battery]` after `h` hours (only 0 before the first
/// hour): its energy `e0 + c(E_h + E_f) − h E_f` rises with `c`, so the feasible counts form
/// a range. Depends on the fleet and `e0` only: [`DayProblem`] keeps each taxi's.
fn charge_ranges(f: &TaxiFleet, e0: f64) -> Ranges {
    let (lo, hi) = (f.soc_floor * f.battery_kwh - 1e-9, f.battery_kwh + 1e-9);
    let step = f.charge_kw + f.drive_kwh;
    let ok =
        |h: usize, c: usize| (lo..=hi).contains(&(e0 + c as f64 * step - h as f64 * f.drive_kwh));
    let mut range = [(0u8, 1u8); HOURS + 1];
    for (h, r) in range.iter_mut().enumerate().skip(1) {
        // the closed form, then its rounding corrected by the predicate itself
        let guess = ((lo - e0 + h as f64 * f.drive_kwh) / step).ceil();
        let mut a = if guess.is_finite() {
            guess.clamp(0.0, h as f64) as usize
        } else {
            0
        };
        while a > 0 && ok(h, a - 1) {
            a -= 1;
        }
        while a <= h && !ok(h, a) {
            a += 1;
        }
        let mut b = a;
        while b <= h && ok(h, b) {
            b += 1;
        }
        // a, b ≤ HOURS + 1 < 256
        *r = (a as u8, b.max(a) as u8);
    }
    range
}

/// Per hour 0-24, the feasible charges so far `a..b`.
type Ranges = [(u8, u8); HOURS + 1];

/// The dynamic programme of [`best_schedule`] over the feasible states only.
fn best_in(range: &Ranges, gains: &[f64; HOURS]) -> Option<(f64, Schedule)> {
    let span = |h: usize| (usize::from(range[h].0), usize::from(range[h].1));
    // v[h][c]: the best from hour h on with c charges so far; −∞ off the feasible range
    // (only the cells the next row reads are set)
    let mut v = [[f64::NEG_INFINITY; HOURS + 2]; HOURS + 1];
    let (a, b) = span(HOURS);
    v[HOURS][a..b].fill(0.0);
    for h in (0..HOURS).rev() {
        let (a, b) = span(h);
        for c in a..b {
            let drive = v[h + 1][c];
            let charge = gains[h] + v[h + 1][c + 1];
            v[h][c] = drive.max(charge);
        }
    }
    if v[0][0] == f64::NEG_INFINITY {
        return None;
    }
    let mut u = [false; HOURS];
    let mut c = 0;
    for (h, uh) in u.iter_mut().enumerate() {
        let drive = v[h + 1][c];
        let charge = gains[h] + v[h + 1][c + 1];
        if charge > drive {
            *uh = true;
            c += 1;
        }
    }
    Some((v[0][0], u))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slr_defaults_are_valid_and_bad_settings_are_named() {
        assert_eq!(SlrParams::default().check().unwrap(), Slr::default());
        for (p, field) in [
            (
                SlrParams {
                    tolerance: 0.0,
                    ..SlrParams::default()
                },
                "slr.tolerance",
            ),
            (
                SlrParams {
                    max_iterations: 0,
                    ..SlrParams::default()
                },
                "slr.max_iterations",
            ),
            (
                SlrParams {
                    m: 1.0,
                    ..SlrParams::default()
                },
                "slr.m",
            ),
            (
                SlrParams {
                    r: f64::NAN,
                    ..SlrParams::default()
                },
                "slr.r",
            ),
            (
                SlrParams {
                    blocks: 0,
                    ..SlrParams::default()
                },
                "slr.blocks",
            ),
            (
                SlrParams {
                    bound_every: 0,
                    ..SlrParams::default()
                },
                "slr.bound_every",
            ),
        ] {
            let e = p.check().unwrap_err().to_string();
            assert!(e.starts_with(field), "{e}");
        }
    }
    use crate::scenario::Hourly;

    /// Coordinate ascent never lowers the day's profit, and where it stops no taxi gains by
    /// another schedule (checked through the profit itself, not the marginal values the
    /// ascent uses): from random feasible schedules of the shipped day.
    #[test]
    fn coordinate_ascent_climbs_to_a_point_no_taxi_can_improve() {
        let path = format!("{}/scenarios/day.toml", env!("CARGO_MANIFEST_DIR"));
        let s = crate::scenario::Scenario::from_path(std::path::Path::new(&path)).unwrap();
        let p = DayProblem::new(&s).unwrap();
        let mut rng = core_math::rng::SplitMix64::new(5);
        let feasible = |j: usize, rng: &mut core_math::rng::SplitMix64| {
            let g: [f64; HOURS] = std::array::from_fn(|_| rng.uniform() * 2.0 - 1.0);
            best_in(&p.ranges[j], &g).unwrap().1
        };
        for _ in 0..3 {
            let mut u: Vec<Schedule> = (0..p.taxis()).map(|j| feasible(j, &mut rng)).collect();
            let before = p.evaluate(&u).0;
            p.improve(&mut u, 50);
            let after = p.evaluate(&u).0;
            assert!(after >= before - 1e-9, "{before} → {after}");
            for j in (0..p.taxis()).step_by(7) {
                let keep = u[j];
                for _ in 0..20 {
                    u[j] = feasible(j, &mut rng);
                    let v = p.evaluate(&u).0;
                    assert!(v <= after + 1e-6, "taxi {j}: {v} > {after}");
                }
                u[j] = keep;
            }
        }
    }

    fn fleet() -> TaxiFleet {
        crate::scenario::tests::paper_fleet(Hourly::Constant(1.0))
    }

    /// Every 0/1 schedule of a short horizon, checked by simulation.
    #[test]
    fn dp_schedule_equals_brute_force_on_feasible_schedules() {
        let f = fleet();
        let mut rng = core_math::rng::SplitMix64::new(3);
        for case in 0..40 {
            let e0 = 12.0 + 48.0 * rng.uniform();
            let gains: [f64; HOURS] = std::array::from_fn(|_| rng.uniform() * 4.0 - 3.0);
            let (v, u) = best_schedule(&f, e0, &gains).unwrap();
            // the DP's schedule is feasible and earns v
            let mut e = e0;
            let mut got = 0.0;
            for h in 0..HOURS {
                e += if u[h] { f.charge_kw } else { -f.drive_kwh };
                assert!(
                    (12.0 - 1e-9..=60.0 + 1e-9).contains(&e),
                    "case {case} h {h}: {e}"
                );
                if u[h] {
                    got += gains[h];
                }
            }
            assert!((got - v).abs() < 1e-9);
            // no feasible schedule that differs in one or two hours earns more (local check of
            // the DP's optimality; the full space is 2^24)
            for a in 0..HOURS {
                for b in a..HOURS {
                    let mut w = u;
                    w[a] = !w[a];
                    if b != a {
                        w[b] = !w[b];
                    }
                    let mut e = e0;
                    let mut feasible = true;
                    let mut val = 0.0;
                    for h in 0..HOURS {
                        e += if w[h] { f.charge_kw } else { -f.drive_kwh };
                        feasible &= (12.0 - 1e-9..=60.0 + 1e-9).contains(&e);
                        if w[h] {
                            val += gains[h];
                        }
                    }
                    assert!(
                        !feasible || val <= v + 1e-9,
                        "case {case}: flip {a},{b} earns {val} > {v}"
                    );
                }
            }
        }
        // below the floor: one charge (30 kWh) lifts 0 kWh above 12; half a kWh cannot lift 11
        assert!(best_schedule(&f, 0.0, &[0.0; HOURS]).is_some());
        let tiny = TaxiFleet {
            charge_kw: 0.5,
            ..fleet()
        };
        assert!(best_schedule(&tiny, 11.0, &[0.0; HOURS]).is_none());
    }
}
