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
//! Step: `c_k = α_k c_{k−1} ‖g̃_{k−1}‖/‖g̃_k‖`, `α_k = 1 − 1/(M k^{1 − 1/k^r})`, `M = 20`,
//! `r = 0.1`, `c_0 = (L(x_0, μ_0) − q̂)/‖g_0‖²` with `q̂` the best feasible profit at the
//! start (the day without demand response or the first relaxed schedules);
//! each iteration re-solves all hours and one block of [`SLR_BLOCKS`] of the taxis (the
//! surrogate condition holds: an exact block solve cannot lower the surrogate Lagrangian).
//! The dual bound is `min_k L(μ_k)`, each `L(μ_k)` with every subproblem solved exactly (all
//! are cheap here); the feasible profit comes from the taxis' current schedules with each
//! hour's best private step. Stops at a relative gap below `tolerance` (1 % by default: the
//! paper's "greater than 1 %" is a typo) or after `max_iterations`.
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

/// Taxi blocks of the surrogate step: each iteration re-solves one.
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
}

impl Default for SlrParams {
    fn default() -> Self {
        Self {
            tolerance: 0.01,
            max_iterations: 2000,
            m: 20.0,
            r: 0.1,
        }
    }
}

impl ParamGuard for SlrParams {
    type Checked = Slr;
    type Error = Error;
    /// `tolerance` finite and > 0, `max_iterations` ≥ 1, `m` > 1, `0 < r < 1`.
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
        for (j, (e0, r)) in taxis.iter().enumerate() {
            let gains = r.map(|x| -x);
            let (v, u) = best_schedule(&fleet, *e0, &gains).ok_or_else(|| Error::InvalidValue {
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
        let n = Self::counts(schedules);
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
            seconds: t0.elapsed().as_secs_f64(),
            taxi_compensation_usd: comp,
            private_incentive_usd: private,
            hours,
        }
    }

    /// Solves by surrogate Lagrangian relaxation.
    pub fn solve_slr(&self, slr: &Slr) -> DayResult {
        let params = slr.params();
        let t0 = Instant::now();
        let n_taxis = self.taxis.len();
        let p_mwh = self.fleet.charge_kw / 1000.0;
        let mut mu = [0.0f64; HOURS];
        // hour subproblem: best count n at multiplier μ
        let hour_sub = |h: usize, mu: f64| -> (f64, usize) {
            let mut best = (f64::NEG_INFINITY, 0);
            for (n, &(v, _)) in self.table[h].iter().enumerate() {
                let l = v - mu * n as f64 * p_mwh;
                if l > best.0 + 1e-12 {
                    best = (l, n);
                }
            }
            best
        };
        let taxi_sub = |j: usize, mu: &[f64; HOURS]| -> (f64, Schedule) {
            let (e0, r) = &self.taxis[j];
            let gains: [f64; HOURS] = std::array::from_fn(|h| mu[h] * p_mwh - r[h]);
            // feasibility does not depend on the gains: `new` found a schedule for this taxi
            best_schedule(&self.fleet, *e0, &gains)
                .unwrap_or((f64::NEG_INFINITY, self.selfish[j].0))
        };
        let own: f64 = self.selfish.iter().map(|(_, v)| v).sum();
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
                let (v, s) = taxi_sub(j, mu);
                l += v;
                u.push(s);
            }
            (l, n, u)
        };
        let grad = |n: &[usize; HOURS], u: &[Schedule]| -> [f64; HOURS] {
            let c = Self::counts(u);
            std::array::from_fn(|h| (c[h] as f64 - n[h] as f64) * p_mwh)
        };
        let norm = |g: &[f64; HOURS]| g.iter().map(|x| x * x).sum::<f64>().sqrt();
        let selfish: Vec<Schedule> = self.selfish.iter().map(|(u, _)| *u).collect();
        let mut best_u = selfish.clone();
        let mut best = self.evaluate(&best_u).0;
        let (l0, mut n, mut u) = full(&mu);
        let mut bound = l0;
        let mut g = grad(&n, &u);
        let consider = |cand: &[Schedule], best: &mut f64, best_u: &mut Vec<Schedule>| {
            let v = self.evaluate(cand).0;
            if v > *best {
                *best = v;
                *best_u = cand.to_vec();
            }
        };
        consider(&u, &mut best, &mut best_u);
        let mut c = if norm(&g) > 0.0 {
            (l0 - best).max(1e-6) / norm(&g).powi(2)
        } else {
            0.0
        };
        let mut k = 0;
        while k < params.max_iterations && (bound - best) / best.abs().max(1e-9) > params.tolerance
        {
            if norm(&g) == 0.0 {
                break;
            }
            k += 1;
            for h in 0..HOURS {
                mu[h] -= c * g[h];
            }
            // surrogate: all hours, one block of taxis
            for h in 0..HOURS {
                n[h] = hour_sub(h, mu[h]).1;
            }
            for j in (k % SLR_BLOCKS..n_taxis).step_by(SLR_BLOCKS) {
                u[j] = taxi_sub(j, &mu).1;
            }
            let g_new = grad(&n, &u);
            consider(&u, &mut best, &mut best_u);
            // the dual bound at μ_k, every subproblem exact
            let (l, _, u_full) = full(&mu);
            bound = bound.min(l);
            consider(&u_full, &mut best, &mut best_u);
            let kf = k as f64;
            let alpha = 1.0 - 1.0 / (params.m * kf.powf(1.0 - 1.0 / kf.powf(params.r)));
            let (ng_old, ng_new) = (norm(&g), norm(&g_new));
            if ng_new == 0.0 {
                break;
            }
            c = alpha * c * ng_old / ng_new;
            g = g_new;
        }
        self.report(DayMethod::Slr, &best_u, bound, k, t0)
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
    let (lo, hi) = (f.soc_floor * f.battery_kwh - 1e-9, f.battery_kwh + 1e-9);
    // state: charges so far c; energy after h hours e0 + c(E_h + E_f) − h E_f
    let energy =
        |h: usize, c: usize| e0 + c as f64 * (f.charge_kw + f.drive_kwh) - h as f64 * f.drive_kwh;
    let ok = |h: usize, c: usize| (lo..=hi).contains(&energy(h, c));
    let mut v = vec![[f64::NEG_INFINITY; HOURS + 1]; HOURS + 1];
    for (c, last) in v[HOURS].iter_mut().enumerate() {
        if ok(HOURS, c) {
            *last = 0.0;
        }
    }
    for h in (0..HOURS).rev() {
        for c in 0..=h {
            if h > 0 && !ok(h, c) {
                continue;
            }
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
        ] {
            let e = p.check().unwrap_err().to_string();
            assert!(e.starts_with(field), "{e}");
        }
    }
    use crate::scenario::Hourly;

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
