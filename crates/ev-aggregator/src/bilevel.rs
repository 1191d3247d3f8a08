//! The aggregator's bilevel problem for one hour (eqs. 6-8 over eqs. 1-3).
//!
//! Upper level: choose the incentive `A` (one of the curve's steps: between two reported
//! thresholds, a higher incentive buys no more response and costs more) to maximise
//! `p·x − λ·x − A·(x_0 − x)` (eq. 6; `x` the load at that step, `x_0` without incentive, MWh in
//! the one-hour period). Lower level: the market price `λ` of load `x + D`.
//!
//! Two solvers, one [`HourResult`]:
//! - [`Method::Enumerate`] (default, exact): every step's load is priced by the merit order,
//!   `O(S log N)` after the `O(S log S)` sort of the reports. Ties: the lowest incentive.
//! - [`Method::KktMilp`]: the paper's reformulation. The lower level becomes its KKT
//!   conditions: stationarity `c_i − λ − ω_min,i + ω_max,i = 0` (9), balance (10), and the
//!   complementarity (11)-(12) by big-M binaries (13)-(16); `λ·x` by strong duality (18),
//!   `λ x = Σ c_i q_i + Σ ω_max,i q_max,i − Σ ω_min,i q_min,i − λ D`; the step by one-hot
//!   binaries (19). The big-Ms come from the data, never guessed: `λ ∈ [c_lo, c_hi]` (the
//!   lowest and highest bid with headroom: every optimistic price lies there, see
//!   [`crate::market`]), so `ω_max,i ≤ c_hi − c_i` and `ω_min,i ≤ c_i − c_lo` (at most one
//!   of the pair is non-zero for a unit with headroom; a fixed unit can always take the
//!   smallest pair), and the slacks are bounded by the headroom `q_max,i − q_min,i`.
use serde::Serialize;

use crate::error::Error;
use crate::market::PriceCurve;
use crate::model::{Backend, Model, Sense};
use crate::report::{HourDemand, Report, Step};
use crate::scenario::Scenario;

/// A one-hour solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Exact enumeration of the curve's steps (the default).
    #[default]
    Enumerate,
    /// The KKT big-M MILP.
    KktMilp,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "enumerate" => Ok(Self::Enumerate),
            "milp" | "kkt-milp" => Ok(Self::KktMilp),
            o => Err(format!("unknown method `{o}` (enumerate, milp)")),
        }
    }
}

/// One hour's inputs: retail price, the market, the demand curve.
#[derive(Debug, Clone)]
pub struct HourProblem {
    /// Hour of the day.
    pub hour: usize,
    /// Retail price, USD/MWh.
    pub retail_price: f64,
    /// Other load, MW.
    pub other_load_mw: f64,
    /// The market.
    pub market: PriceCurve,
    /// The curve (step 0: no incentive).
    pub steps: Vec<Step>,
    /// The responders' reports, by threshold.
    pub reports: Vec<Report>,
}

/// What one step earns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Outcome {
    /// Index of the step.
    pub step: usize,
    /// Price, USD/MWh.
    pub price: f64,
    /// Profit, USD.
    pub profit: f64,
}

/// One hour solved.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HourResult {
    /// Hour of the day.
    pub hour: usize,
    /// Method used.
    pub method: Method,
    /// The incentive offered, USD/MWh (0 when none).
    pub incentive_usd_per_mwh: f64,
    /// Price without demand response, USD/MWh.
    pub price_no_dr: f64,
    /// Price with it.
    pub price_dr: f64,
    /// Taxi load without / with, kW.
    pub taxi_load_kw_no_dr: f64,
    /// Taxi load with demand response, kW.
    pub taxi_load_kw_dr: f64,
    /// Private load without, kW.
    pub private_load_kw_no_dr: f64,
    /// Private load with, kW.
    pub private_load_kw_dr: f64,
    /// Profit without demand response, USD.
    pub profit_no_dr: f64,
    /// Profit with it.
    pub profit_dr: f64,
    /// Incentive paid, USD.
    pub incentive_paid_usd: f64,
    /// Taxis that gave up charging.
    pub taxis_responding: usize,
    /// Private EVs that gave up charging.
    pub private_responding: usize,
    /// Binary variables of the model (0 for enumeration).
    pub binaries: usize,
    /// Who gave up charging, with what each reported.
    pub responders: Vec<Report>,
}

impl HourProblem {
    /// The problem of `hour` for a scenario's fleet (sampled once by the caller).
    pub fn new(s: &Scenario, demand: &HourDemand) -> Result<Self, Error> {
        let hour = demand.hour;
        let p = Self {
            hour,
            retail_price: s.retail_price,
            other_load_mw: s.other_load_mw.at(hour),
            market: PriceCurve::of(s, hour),
            steps: demand.curve(),
            reports: demand.reports.clone(),
        };
        // the no-incentive load must clear: that is the market without the aggregator's choice
        p.market.price(p.load_mw(0))?;
        Ok(p)
    }

    /// The problem of `hour` for the scenario's own fleet (sampled here; use [`HourProblem::new`]
    /// with [`crate::report::hour_demand`] to reuse a sampled fleet across hours).
    pub fn of(s: &Scenario, hour: usize) -> Result<Self, Error> {
        let (taxis, evs) = (s.taxis(), s.private_evs());
        Self::new(s, &crate::report::hour_demand(s, &taxis, &evs, hour))
    }

    /// Market load at step `s`, MW.
    pub fn load_mw(&self, s: usize) -> f64 {
        self.other_load_mw + self.steps[s].load_kw() / 1000.0
    }

    /// Price and retail margin `(p − λ)·x` of step `s`, before any incentive (error if its
    /// load cannot clear).
    pub fn margin(&self, s: usize) -> Result<(f64, f64), Error> {
        let price = self.market.price(self.load_mw(s))?;
        Ok((
            price,
            (self.retail_price - price) * self.steps[s].load_kw() / 1000.0,
        ))
    }

    /// Price and profit of step `s` (error if its load cannot clear).
    pub fn outcome(&self, s: usize) -> Result<Outcome, Error> {
        let (price, margin) = self.margin(s)?;
        Ok(Outcome {
            step: s,
            price,
            profit: margin - self.steps[s].incentive_cost(&self.steps[0]),
        })
    }

    /// Solves with `method`.
    pub fn solve(&self, method: Method) -> Result<HourResult, Error> {
        self.solve_with(method, Backend::default())
    }

    /// Solves with `method` and, for the MILP, `backend`.
    pub fn solve_with(&self, method: Method, backend: Backend) -> Result<HourResult, Error> {
        let (best, binaries) = match method {
            Method::Enumerate => (self.enumerate()?, 0),
            Method::KktMilp => {
                let k = self.kkt_model()?;
                let sol = k.model.solve(backend, None, k.start.as_deref())?;
                let step =
                    k.z.iter()
                        .max_by(|a, b| sol.values[a.1].total_cmp(&sol.values[b.1]))
                        .map_or(0, |&(s, _)| s);
                let mut o = self.outcome(step)?;
                // the MILP's own objective, not the merit order's re-evaluation
                o.profit = sol.objective;
                (o, k.model.integers())
            }
        };
        let none = self.outcome(0)?;
        let (s0, st) = (&self.steps[0], &self.steps[best.step]);
        Ok(HourResult {
            hour: self.hour,
            method,
            incentive_usd_per_mwh: st.incentive.unwrap_or(0.0),
            price_no_dr: none.price,
            price_dr: best.price,
            taxi_load_kw_no_dr: s0.taxi_kw,
            taxi_load_kw_dr: st.taxi_kw,
            private_load_kw_no_dr: s0.private_kw,
            private_load_kw_dr: st.private_kw,
            profit_no_dr: none.profit,
            profit_dr: best.profit,
            incentive_paid_usd: st.incentive_cost(s0),
            taxis_responding: st.taxis_responding,
            private_responding: st.private_responding,
            binaries,
            responders: match st.incentive {
                Some(a) => self
                    .reports
                    .iter()
                    .filter(|r| r.threshold <= a)
                    .copied()
                    .collect(),
                None => Vec::new(),
            },
        })
    }

    /// Every step's outcome; steps whose load cannot clear (below the units' minimum) are
    /// skipped.
    pub fn outcomes(&self) -> Vec<Outcome> {
        (0..self.steps.len())
            .filter_map(|s| self.outcome(s).ok())
            .collect()
    }

    fn enumerate(&self) -> Result<Outcome, Error> {
        let mut best = self.outcome(0)?;
        for o in self.outcomes() {
            // strictly better only: ties keep the lower incentive
            if o.profit > best.profit + 1e-9 {
                best = o;
            }
        }
        Ok(best)
    }

    /// The KKT big-M MILP of this hour (for solving or export).
    pub fn kkt_model(&self) -> Result<KktModel, Error> {
        let mut m = Model::default();
        let x0 = self.steps[0].load_kw();
        let (lo, hi) = self.market.range_mw();
        // steps whose load cannot clear are left out (they are infeasible anyway)
        let feasible: Vec<usize> = (0..self.steps.len())
            .filter(|&s| (lo - 1e-6..=hi + 1e-6).contains(&self.load_mw(s)))
            .collect();
        if feasible.is_empty() {
            return Err(Error::Infeasible {
                hour: self.hour,
                load_mw: self.load_mw(0),
                min_mw: lo,
                max_mw: hi,
            });
        }
        let mut z = Vec::with_capacity(feasible.len());
        let mut balance = Vec::new();
        for &s in &feasible {
            let st = &self.steps[s];
            let v = m.binary(format!("z_{s}"));
            z.push((s, v));
            let x_mwh = st.load_kw() / 1000.0;
            // − A (x0 − x); p x − λ x enter through `add_market`
            let paid = st.incentive.unwrap_or(0.0) * (x0 - st.load_kw()) / 1000.0;
            m.objective.push((v, -paid));
            balance.push((v, x_mwh));
        }
        m.row(
            "one_step",
            z.iter().map(|&(_, v)| (v, 1.0)).collect(),
            Sense::Eq,
            1.0,
        );
        let range = feasible
            .iter()
            .map(|&s| self.load_mw(s))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), l| {
                (a.min(l), b.max(l))
            });
        let hm = HourMarket {
            tag: "",
            market: &self.market,
            other_load_mw: self.other_load_mw,
            retail_price: self.retail_price,
            range_mw: range,
        };
        let market = add_market(&mut m, &hm, balance);
        // the incumbent: no incentive (when step 0 clears, as `new` checks)
        let start = if z[0].0 == 0 {
            let mut x = vec![0.0; m.vars.len()];
            x[z[0].1] = 1.0;
            market.fill(&self.market, self.load_mw(0), &mut x)?;
            Some(x)
        } else {
            None
        };
        Ok(KktModel {
            model: m,
            z,
            lambda: market.lambda,
            start,
        })
    }
}

/// The KKT MILP of one hour and where its variables are.
#[derive(Debug, Clone)]
pub struct KktModel {
    /// The model.
    pub model: Model,
    /// `(step, binary)` for every step whose load can clear.
    pub z: Vec<(usize, usize)>,
    /// The price variable.
    pub lambda: usize,
    /// A feasible point (no incentive), when step 0 clears.
    pub start: Option<Vec<f64>>,
}

/// Where one hour's market block sits in a [`Model`].
#[derive(Debug, Clone)]
pub struct MarketVars {
    /// The price.
    pub lambda: usize,
    /// Per unit: `[q, ω_max, ω_min, θ_max, θ_min]`.
    pub units: Vec<[usize; 5]>,
}

impl MarketVars {
    /// Writes the merit-order clearing at `load_mw` into `x` (a feasible point of the block:
    /// an incumbent for branch and bound).
    pub fn fill(&self, market: &PriceCurve, load_mw: f64, x: &mut [f64]) -> Result<(), Error> {
        let c = market.clear(load_mw)?;
        x[self.lambda] = c.price;
        for ((o, &q), u) in market.offers().iter().zip(&c.dispatch_mw).zip(&self.units) {
            let at_max = q >= o.q_max - 1e-9;
            let at_min = q <= o.q_min + 1e-9;
            x[u[0]] = q;
            x[u[1]] = if at_max {
                (c.price - o.bid).max(0.0)
            } else {
                0.0
            };
            x[u[2]] = if at_min {
                (o.bid - c.price).max(0.0)
            } else {
                0.0
            };
            x[u[3]] = f64::from(u8::from(at_max));
            x[u[4]] = f64::from(u8::from(at_min));
        }
        Ok(())
    }
}

/// One hour's market as a MILP block sees it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct HourMarket<'a> {
    /// Suffix of the block's names (one block per hour in the day model).
    pub tag: &'a str,
    /// The merit order.
    pub market: &'a PriceCurve,
    /// `D`, MW.
    pub other_load_mw: f64,
    /// `p`, USD/MWh.
    pub retail_price: f64,
    /// Bounds of the market load `x + D`, MW (for the presolve).
    pub range_mw: (f64, f64),
}

/// The aggregator's purchase `x` (`load`, MWh per unit of each variable): `p·x` into the
/// objective, `−x` as the start of the balance row `Σ q − x = D`.
fn purchase(m: &mut Model, retail_price: f64, load: Vec<(usize, f64)>) -> Vec<(usize, f64)> {
    for &(v, a) in &load {
        m.objective.push((v, retail_price * a));
    }
    load.into_iter().map(|(v, a)| (v, -a)).collect()
}

/// Adds one hour's market to `m` as KKT conditions with data-derived big-Ms, and the
/// aggregator's `p·x − λ·x` (by strong duality) to the objective; `load` is the aggregator's
/// purchase `x` as `(variable, MWh per unit)`. Presolve from `h.range_mw`: a unit full below
/// it has `θ_max = 1, θ_min = 0` fixed, one not yet started above it `θ_max = 0, θ_min = 1`;
/// a unit without headroom has both at 1.
pub(crate) fn add_market(m: &mut Model, h: &HourMarket, load: Vec<(usize, f64)>) -> MarketVars {
    let HourMarket {
        tag,
        market,
        other_load_mw,
        retail_price,
        range_mw,
    } = *h;
    let (c_lo, c_hi) = market.price_bounds();
    let lambda = m.var(format!("lambda{tag}"), c_lo, c_hi);
    let mut balance = purchase(m, retail_price, load);
    let mut spans = vec![None; market.offers().len()];
    for (i, start, full) in market.merit() {
        spans[i] = Some((start, full));
    }
    let mut units = Vec::with_capacity(spans.len());
    for (i, o) in market.offers().iter().enumerate() {
        let q = m.var(format!("q{tag}_{i}"), o.q_min, o.q_max);
        balance.push((q, 1.0));
        let (m_max, m_min) = ((c_hi - o.bid).max(0.0), (o.bid - c_lo).max(0.0));
        let w_max = m.var(format!("wmax{tag}_{i}"), 0.0, m_max);
        let w_min = m.var(format!("wmin{tag}_{i}"), 0.0, m_min);
        // (9) c_i − λ − ω_min + ω_max = 0
        m.row(
            format!("stat{tag}_{i}"),
            vec![(lambda, -1.0), (w_min, -1.0), (w_max, 1.0)],
            Sense::Eq,
            -o.bid,
        );
        let room = o.q_max - o.q_min;
        let t_max = m.binary(format!("tmax{tag}_{i}"));
        let t_min = m.binary(format!("tmin{tag}_{i}"));
        match spans[i] {
            None => {
                m.fix(t_max, 1.0);
                m.fix(t_min, 1.0);
            }
            Some((_, full)) if full < range_mw.0 - 1e-6 => {
                m.fix(t_max, 1.0);
                m.fix(t_min, 0.0);
            }
            Some((start, _)) if start > range_mw.1 + 1e-6 => {
                m.fix(t_max, 0.0);
                m.fix(t_min, 1.0);
            }
            Some(_) => {}
        }
        units.push([q, w_max, w_min, t_max, t_min]);
        // (13) ω_max ≤ M θ_max; (14) q_max − q ≤ room·(1 − θ_max)
        m.row(
            format!("wmaxon{tag}_{i}"),
            vec![(w_max, 1.0), (t_max, -m_max)],
            Sense::Le,
            0.0,
        );
        m.row(
            format!("slackmax{tag}_{i}"),
            vec![(q, -1.0), (t_max, room)],
            Sense::Le,
            room - o.q_max,
        );
        // (15) ω_min ≤ M θ_min; (16) q − q_min ≤ room·(1 − θ_min)
        m.row(
            format!("wminon{tag}_{i}"),
            vec![(w_min, 1.0), (t_min, -m_min)],
            Sense::Le,
            0.0,
        );
        m.row(
            format!("slackmin{tag}_{i}"),
            vec![(q, 1.0), (t_min, room)],
            Sense::Le,
            room + o.q_min,
        );
        // −λx = −(Σ c q + Σ ω_max q_max − Σ ω_min q_min − λ D)   (18)
        m.objective.push((q, -o.bid));
        m.objective.push((w_max, -o.q_max));
        m.objective.push((w_min, o.q_min));
    }
    m.objective.push((lambda, other_load_mw));
    // (10) Σ q = x + D
    m.row(format!("balance{tag}"), balance, Sense::Eq, other_load_mw);
    MarketVars { lambda, units }
}

/// How a MILP states an hour's market (the hour's `KktMilp` uses the KKT block).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// The paper's KKT conditions with big-M binaries (exported for HiGHS in the bench).
    Kkt,
    /// One binary per merit-order segment in convex-hull form (the default: far tighter).
    #[default]
    Segments,
}

/// Adds one hour's market in `form`.
pub(crate) fn add_market_block(
    m: &mut Model,
    form: Formulation,
    h: &HourMarket,
    load: Vec<(usize, f64)>,
) -> MarketBlock {
    match form {
        Formulation::Kkt => MarketBlock::Kkt(add_market(m, h, load)),
        Formulation::Segments => add_market_segments(m, h, load),
    }
}

/// Where one hour's market sits in a [`Model`], by formulation.
#[derive(Debug, Clone)]
pub enum MarketBlock {
    /// KKT conditions with big-Ms (`add_market`).
    Kkt(MarketVars),
    /// One binary per merit-order segment, load disaggregated (`add_market_segments`):
    /// `(binary w_k, load L_k, unit)` per segment kept.
    Segments(Vec<(usize, usize, usize)>),
}

impl MarketBlock {
    /// Writes the clearing at `load_mw` into `x` (a feasible point of the block).
    pub fn fill(&self, market: &PriceCurve, load_mw: f64, x: &mut [f64]) -> Result<(), Error> {
        match self {
            MarketBlock::Kkt(v) => v.fill(market, load_mw, x),
            MarketBlock::Segments(segs) => {
                let price = market.price(load_mw)?;
                let spans: Vec<(usize, f64, f64)> = market.merit().collect();
                // the lowest-priced segment that holds the load: the merit order's price
                let pick = segs.iter().position(|&(_, _, unit)| {
                    spans.iter().any(|&(i, s, f)| {
                        i == unit
                            && (s - 1e-6..=f + 1e-6).contains(&load_mw)
                            && market.offers()[i].bid == price
                    })
                });
                for (k, &(w, l, _)) in segs.iter().enumerate() {
                    let on = Some(k) == pick;
                    x[w] = f64::from(u8::from(on));
                    x[l] = if on { load_mw } else { 0.0 };
                }
                match pick {
                    Some(_) => Ok(()),
                    None => Err(Error::Solver(format!(
                        "no segment kept for load {load_mw} MW"
                    ))),
                }
            }
        }
    }
}

/// Adds one hour's market as a disjunction over merit-order segments, in its convex-hull
/// (disaggregated) form: binaries `w_k` (Σ = 1), loads `L_k` with
/// `S_k w_k ≤ L_k ≤ F_k w_k` (segment `k` spans `[S_k, F_k]`, price `c_k`), `Σ L_k = x + D`,
/// and `p x − λ x = p x − Σ c_k (L_k − D w_k)`. Exact for a one-bus merit order (on a step
/// the maximiser takes the lower price, as [`crate::market`]'s rule), and much tighter than
/// the big-M KKT block; segments outside `range_mw` are left out.
fn add_market_segments(m: &mut Model, h: &HourMarket, load: Vec<(usize, f64)>) -> MarketBlock {
    let HourMarket {
        tag,
        market,
        other_load_mw,
        retail_price,
        range_mw,
    } = *h;
    let mut balance = purchase(m, retail_price, load);
    let mut one = Vec::new();
    let mut segs = Vec::new();
    for (i, start, full) in market.merit() {
        if full < range_mw.0 - 1e-6 || start > range_mw.1 + 1e-6 {
            continue;
        }
        let c = market.offers()[i].bid;
        let w = m.binary(format!("w{tag}_{i}"));
        let l = m.var(format!("l{tag}_{i}"), 0.0, full);
        m.row(
            format!("segmin{tag}_{i}"),
            vec![(l, 1.0), (w, -start)],
            Sense::Ge,
            0.0,
        );
        m.row(
            format!("segmax{tag}_{i}"),
            vec![(l, 1.0), (w, -full)],
            Sense::Le,
            0.0,
        );
        m.objective.push((l, -c));
        m.objective.push((w, c * other_load_mw));
        one.push((w, 1.0));
        balance.push((l, 1.0));
        segs.push((w, l, i));
    }
    m.row(format!("segment{tag}"), one, Sense::Eq, 1.0);
    m.row(format!("balance{tag}"), balance, Sense::Eq, other_load_mw);
    MarketBlock::Segments(segs)
}
