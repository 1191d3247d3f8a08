//! Real-time market clearing (eqs. 1-3): one bus, uniform price, step offers (each generator's
//! blocks are units here).
//!
//! **Merit order** ([`PriceCurve`]): every unit runs at `q_min`; the rest of the load fills the
//! units' headroom `q_max − q_min` in order of bid (ties by index). The price is the bid of the
//! last unit that received load. Boundary rules (where the LP's dual is not unique):
//! - load exactly at a step (a unit just full): the bid of that unit, the lowest of the valid
//!   duals `[c_k, c_{k+1}]`: the price an optimistic bilevel leader obtains, which keeps the
//!   merit order and the KKT MILP on the same answer;
//! - load exactly `Σ q_min`: the lowest bid of a unit with headroom (any `λ ≤` it is a dual).
//!
//! Units with `q_min = q_max` take no part in the price. Load outside `[Σ q_min, Σ q_max]` is
//! an [`Error::Infeasible`]. **LP** ([`clear_lp`]): the same model through `good_lp` and
//! Clarabel, whose dual of the balance row is the price; the tests check the two agree off
//! the boundaries.
use good_lp::{
    DualValues, Expression, ProblemVariables, Solution, SolutionWithDual, SolverModel, clarabel,
    variable,
};

use crate::error::Error;
use crate::scenario::{Generator, Scenario};

/// One unit's offer for one hour.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Offer {
    /// Bid, USD/MWh.
    pub bid: f64,
    /// Minimum output, MW.
    pub q_min: f64,
    /// Capacity, MW.
    pub q_max: f64,
}

/// The offers of a scenario's generators at `hour`: one block per generator and segment, in
/// order (a step supply curve is its blocks, so everything below, merit order, LP and the
/// bilevel models, is exact for it).
pub fn offers(gens: &[Generator], hour: usize) -> Vec<Offer> {
    gens.iter()
        .flat_map(|g| {
            std::iter::once(Offer {
                bid: g.bid.at(hour),
                q_min: g.q_min_mw.at(hour),
                q_max: g.q_max_mw.at(hour),
            })
            .chain(g.segments.iter().map(move |s| Offer {
                bid: s.price.at(hour),
                q_min: 0.0,
                q_max: s.mw,
            }))
        })
        .collect()
}

/// A cleared market.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Clearing {
    /// Price `λ`, USD/MWh.
    pub price: f64,
    /// Output per unit, MW.
    pub dispatch_mw: Vec<f64>,
    /// Generation cost `Σ c q`, USD (one hour).
    pub cost: f64,
}

/// The merit order of one hour, precomputed: price as a function of load in `O(log N)`.
#[derive(Debug, Clone)]
pub struct PriceCurve {
    offers: Vec<Offer>,
    /// Flexible units in merit order.
    order: Vec<usize>,
    /// Load at which each of them is full, MW.
    full_at: Vec<f64>,
    min_total: f64,
    max_total: f64,
    hour: usize,
}

/// Loads within this of a bound or a step count as on it, MW (1 W).
const EPS_MW: f64 = 1e-6;

impl PriceCurve {
    /// Builds the curve for `hour` (the hour only labels errors).
    pub fn new(offers: Vec<Offer>, hour: usize) -> Self {
        let mut order: Vec<usize> = (0..offers.len())
            .filter(|&i| offers[i].q_max > offers[i].q_min)
            .collect();
        order.sort_by(|&a, &b| offers[a].bid.total_cmp(&offers[b].bid).then(a.cmp(&b)));
        let min_total: f64 = offers.iter().map(|o| o.q_min).sum();
        let mut acc = min_total;
        let full_at = order
            .iter()
            .map(|&i| {
                acc += offers[i].q_max - offers[i].q_min;
                acc
            })
            .collect();
        let max_total = offers.iter().map(|o| o.q_max).sum();
        Self {
            offers,
            order,
            full_at,
            min_total,
            max_total,
            hour,
        }
    }

    /// The scenario's curve at `hour`.
    pub fn of(s: &Scenario, hour: usize) -> Self {
        Self::new(offers(&s.generators, hour), hour)
    }

    /// The offers.
    pub fn offers(&self) -> &[Offer] {
        &self.offers
    }

    /// The units with headroom in merit order: `(unit, load where it starts, load where it is
    /// full)`, MW.
    pub fn merit(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        self.order.iter().zip(&self.full_at).map(|(&i, &f)| {
            let o = &self.offers[i];
            (i, f - (o.q_max - o.q_min), f)
        })
    }

    /// `[Σ q_min, Σ q_max]`, MW.
    pub fn range_mw(&self) -> (f64, f64) {
        (self.min_total, self.max_total)
    }

    /// The lowest and highest bid among units with headroom: every price the market can set
    /// lies between them (the bounds the KKT MILP's big-Ms come from).
    pub fn price_bounds(&self) -> (f64, f64) {
        match (self.order.first(), self.order.last()) {
            (Some(&a), Some(&b)) => (self.offers[a].bid, self.offers[b].bid),
            _ => {
                let lo = self
                    .offers
                    .iter()
                    .map(|o| o.bid)
                    .fold(f64::INFINITY, f64::min);
                (lo, lo)
            }
        }
    }

    fn check(&self, load_mw: f64) -> Result<(), Error> {
        if load_mw.is_finite()
            && load_mw >= self.min_total - EPS_MW
            && load_mw <= self.max_total + EPS_MW
        {
            Ok(())
        } else {
            Err(Error::Infeasible {
                hour: self.hour,
                load_mw,
                min_mw: self.min_total,
                max_mw: self.max_total,
            })
        }
    }

    /// Index in `order` of the marginal unit at `load_mw` (the first whose full point is at or
    /// beyond the load), or `None` at `Σ q_min`.
    fn marginal(&self, load_mw: f64) -> Option<usize> {
        if load_mw <= self.min_total + EPS_MW {
            return None;
        }
        let k = self.full_at.partition_point(|&f| f < load_mw - EPS_MW);
        Some(k.min(self.order.len().saturating_sub(1)))
    }

    /// The clearing price at `load_mw`, USD/MWh.
    pub fn price(&self, load_mw: f64) -> Result<f64, Error> {
        self.check(load_mw)?;
        Ok(match self.marginal(load_mw) {
            Some(k) => self.offers[self.order[k]].bid,
            None => self.price_bounds().0,
        })
    }

    /// The full clearing at `load_mw`.
    pub fn clear(&self, load_mw: f64) -> Result<Clearing, Error> {
        let price = self.price(load_mw)?;
        let mut q: Vec<f64> = self.offers.iter().map(|o| o.q_min).collect();
        let mut rest = (load_mw - self.min_total).max(0.0);
        for &i in &self.order {
            let take = rest.min(self.offers[i].q_max - self.offers[i].q_min);
            q[i] += take;
            rest -= take;
        }
        let cost = q.iter().zip(&self.offers).map(|(q, o)| q * o.bid).sum();
        Ok(Clearing {
            price,
            dispatch_mw: q,
            cost,
        })
    }
}

/// Clears by LP (good_lp + Clarabel): `min Σ c q` s.t. `Σ q = load`, bounds; the price is the
/// balance row's dual. Used to cross-check [`PriceCurve`].
pub fn clear_lp(offers: &[Offer], load_mw: f64) -> Result<Clearing, Error> {
    let mut vars = ProblemVariables::new();
    let q: Vec<_> = offers
        .iter()
        .map(|o| vars.add(variable().min(o.q_min).max(o.q_max)))
        .collect();
    let cost: Expression = q.iter().zip(offers).map(|(v, o)| o.bid * *v).sum();
    let total: Expression = q.iter().copied().sum();
    let mut model = vars.minimise(cost.clone()).using(clarabel);
    let balance = model.add_constraint(total.eq(load_mw));
    let mut sol = model.solve().map_err(|e| Error::Solver(e.to_string()))?;
    let dispatch_mw: Vec<f64> = q.iter().map(|v| sol.value(*v)).collect();
    let price = sol.compute_dual().dual(balance);
    let cost = dispatch_mw.iter().zip(offers).map(|(q, o)| q * o.bid).sum();
    Ok(Clearing {
        price,
        dispatch_mw,
        cost,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table2(wind: f64) -> Vec<Offer> {
        [(35.0, 50.0), (30.0, 20.0), (25.0, 20.0), (wind, 50.0)]
            .map(|(bid, q_max)| Offer {
                bid,
                q_min: 0.0,
                q_max,
            })
            .to_vec()
    }

    /// A generator's segments clear as separate units with the same blocks would.
    #[test]
    fn a_step_offer_is_its_blocks() {
        let text = |gens: &str| {
            format!(
                "name = \"m\"\nretail_price = 50.0\ngenerators = [{gens}]\nother_load_mw = 1.0\n\
                 [taxis]\nbattery_kwh = 60.0\ncharge_kw = 30.0\ndrive_kwh = 10.0\n\
                 soc_floor = 0.2\nrevenue_usd = 1.0\n"
            )
        };
        let one = Scenario::from_toml(&text(
            r#"{ name = "A", bid = 20.0, q_min_mw = 5.0, q_max_mw = 10.0, segments = [{ price = 32.0, mw = 15.0 }, { price = 41.0, mw = 20.0 }] }, { name = "B", bid = 30.0, q_max_mw = 25.0 }"#,
        ))
        .unwrap();
        let many = Scenario::from_toml(&text(
            r#"{ name = "A", bid = 20.0, q_min_mw = 5.0, q_max_mw = 10.0 }, { name = "A2", bid = 32.0, q_max_mw = 15.0 }, { name = "A3", bid = 41.0, q_max_mw = 20.0 }, { name = "B", bid = 30.0, q_max_mw = 25.0 }"#,
        ))
        .unwrap();
        let (a, b) = (PriceCurve::of(&one, 0), PriceCurve::of(&many, 0));
        assert_eq!(a.range_mw(), (5.0, 70.0));
        for load in [5.0, 9.0, 10.0, 22.0, 35.0, 36.0, 50.0, 50.5, 70.0] {
            let (x, y) = (a.clear(load).unwrap(), b.clear(load).unwrap());
            assert_eq!(x.price, y.price, "{load} MW");
            assert!((x.cost - y.cost).abs() < 1e-9, "{load} MW");
        }
        // and the LP's dual agrees off the steps
        assert_eq!(a.price(40.0).unwrap(), 32.0);
        assert!((clear_lp(a.offers(), 40.0).unwrap().price - 32.0).abs() < 1e-6);
    }

    #[test]
    fn merit_order_steps_and_boundaries() {
        let c = PriceCurve::new(table2(50.57), 0);
        // 25 (20 MW), 30 (20), 35 (50), wind 50.57 (50): steps at 20, 40, 90, 140
        assert_eq!(c.price(10.0).unwrap(), 25.0);
        assert_eq!(
            c.price(20.0).unwrap(),
            25.0,
            "a step belongs to the lower bid"
        );
        assert_eq!(c.price(20.5).unwrap(), 30.0);
        assert_eq!(c.price(90.0).unwrap(), 35.0);
        assert_eq!(c.price(90.5).unwrap(), 50.57);
        assert_eq!(c.price(140.0).unwrap(), 50.57);
        assert_eq!(c.price(0.0).unwrap(), 25.0);
        let e = c.price(140.5).unwrap_err().to_string();
        assert!(e.contains("140.5") && e.contains("hour 0"), "{e}");
        let cl = c.clear(100.0).unwrap();
        assert_eq!(cl.dispatch_mw, vec![50.0, 20.0, 20.0, 10.0]);
        assert!((cl.cost - (35.0 * 50.0 + 30.0 * 20.0 + 25.0 * 20.0 + 505.7)).abs() < 1e-9);
    }

    #[test]
    fn minimum_outputs_and_fixed_units() {
        let offers = vec![
            Offer {
                bid: 10.0,
                q_min: 5.0,
                q_max: 5.0,
            },
            Offer {
                bid: 40.0,
                q_min: 10.0,
                q_max: 30.0,
            },
            Offer {
                bid: 20.0,
                q_min: 0.0,
                q_max: 10.0,
            },
        ];
        let c = PriceCurve::new(offers, 3);
        assert_eq!(c.range_mw(), (15.0, 45.0));
        assert_eq!(c.price_bounds(), (20.0, 40.0));
        assert_eq!(c.price(15.0).unwrap(), 20.0);
        assert_eq!(c.price(24.0).unwrap(), 20.0);
        assert_eq!(c.price(26.0).unwrap(), 40.0);
        assert!(c.price(14.0).is_err());
    }

    #[test]
    fn merit_order_equals_the_lp_dual_off_the_steps() {
        let mut u = core_math::rng::SplitMix64::new(9);
        for case in 0..60 {
            let n = 1 + (case % 6);
            let offers: Vec<Offer> = (0..n)
                .map(|_| {
                    let q_min = if u.uniform() < 0.3 {
                        5.0 * u.uniform()
                    } else {
                        0.0
                    };
                    Offer {
                        bid: (10.0 + 100.0 * u.uniform()).round(),
                        q_min,
                        q_max: q_min + 1.0 + 40.0 * u.uniform(),
                    }
                })
                .collect();
            let c = PriceCurve::new(offers.clone(), 0);
            let (lo, hi) = c.range_mw();
            let load = lo + (hi - lo) * (0.02 + 0.96 * u.uniform());
            // off the steps only: on a step the dual is not unique
            if c.full_at.iter().any(|f| (f - load).abs() < 1e-3) {
                continue;
            }
            let lp = clear_lp(&offers, load).unwrap();
            let mo = c.clear(load).unwrap();
            assert!(
                (lp.price - mo.price).abs() < 1e-4 * mo.price.max(1.0),
                "case {case}: LP {} vs merit {} at {load} of {offers:?}",
                lp.price,
                mo.price
            );
            assert!((lp.cost - mo.cost).abs() < 1e-5 * mo.cost.max(1.0));
        }
    }
}
