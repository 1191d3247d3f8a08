//! Scenarios: generators, other load, retail price, the taxi fleet and the private EVs, read
//! from TOML or JSON (unknown fields are errors), with a seeded sampler for the paper's fleet
//! distributions (Table 1).
//!
//! Units: power kW (EVs) and MW (market), energy kWh, prices USD/MWh, SOC a fraction of the
//! battery, one period = one hour. The horizon is [`HOURS`] hours; a per-hour quantity is given
//! either once (the same every hour) or as 24 values.
use core_math::rng::{Normal, SplitMix64};
use serde::{Deserialize, Serialize};

use crate::error::{Error, finite, in_range, non_negative, positive};

/// Hours in the horizon.
pub const HOURS: usize = 24;

/// A per-hour quantity: one value for every hour, or one per hour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Hourly {
    /// The same every hour.
    Constant(f64),
    /// One value per hour (exactly [`HOURS`]).
    PerHour(Vec<f64>),
}

impl Hourly {
    /// The largest hour's value.
    pub fn peak(&self) -> f64 {
        (0..HOURS)
            .map(|h| self.at(h))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Every hour's value times `k`.
    pub fn scaled(&self, k: f64) -> Hourly {
        match self {
            Hourly::Constant(v) => Hourly::Constant(v * k),
            Hourly::PerHour(v) => Hourly::PerHour(v.iter().map(|x| x * k).collect()),
        }
    }

    /// The value at `hour` (validated to exist by [`Scenario::validate`]).
    pub fn at(&self, hour: usize) -> f64 {
        match self {
            Hourly::Constant(v) => *v,
            Hourly::PerHour(v) => v[hour % v.len()],
        }
    }
    fn check(&self, field: &str, nonneg: bool) -> Result<(), Error> {
        let vals: Vec<f64> = match self {
            Hourly::Constant(v) => vec![*v],
            Hourly::PerHour(v) => {
                if v.len() != HOURS {
                    return Err(Error::Scenario(format!(
                        "{field}: {} values, need 1 or {HOURS}",
                        v.len()
                    )));
                }
                v.clone()
            }
        };
        for (h, v) in vals.iter().enumerate() {
            let f = format!("{field}[{h}]");
            if nonneg {
                non_negative(f, *v)?;
            } else {
                finite(f, *v)?;
            }
        }
        Ok(())
    }
}

/// A generator's offer in the real-time market: a first block of `q_max_mw` at `bid`, then
/// optional further `segments` at rising prices (a step supply curve, as ISO offers are).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Generator {
    /// Name for reports.
    pub name: String,
    /// Bid `c_i` of the first block, USD/MWh.
    pub bid: Hourly,
    /// Minimum output, MW (default 0; per hour allowed), within the first block.
    #[serde(default = "zero_hourly")]
    pub q_min_mw: Hourly,
    /// The first block's capacity, MW (per hour allowed: wind, outages); the generator's,
    /// when it has no segments.
    pub q_max_mw: Hourly,
    /// Further blocks above the first, each at a price no lower than the one before (at
    /// every hour).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<Segment>,
}

/// One further block of a generator's step offer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Its price, USD/MWh.
    pub price: Hourly,
    /// Its size, MW (> 0).
    pub mw: f64,
}

fn zero_hourly() -> Hourly {
    Hourly::Constant(0.0)
}

impl Generator {
    /// The generator's capacity at `hour`: the first block and every segment, MW.
    pub fn capacity_mw(&self, hour: usize) -> f64 {
        self.q_max_mw.at(hour) + self.segments.iter().map(|s| s.mw).sum::<f64>()
    }
}

/// One electric taxi.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Taxi {
    /// State of charge at the start, fraction of the battery.
    pub soc: f64,
    /// Scale on the fleet's revenue profile (a driver's productivity; default 1).
    #[serde(default = "one")]
    pub productivity: f64,
}

fn one() -> f64 {
    1.0
}

/// The taxi sampler: `count` taxis, SOC uniform on `[soc_min, soc_max]`, productivity uniform
/// on `[productivity_min, productivity_max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaxiSample {
    /// Number of taxis.
    pub count: usize,
    /// Seed.
    pub seed: u64,
    /// Lowest SOC (default 0.2).
    #[serde(default = "soc_lo")]
    pub soc_min: f64,
    /// Highest SOC (default 0.8).
    #[serde(default = "soc_hi")]
    pub soc_max: f64,
    /// Lowest productivity (default 1).
    #[serde(default = "one")]
    pub productivity_min: f64,
    /// Highest productivity (default 1).
    #[serde(default = "one")]
    pub productivity_max: f64,
}

fn soc_lo() -> f64 {
    0.2
}
fn soc_hi() -> f64 {
    0.8
}

/// The taxi fleet: shared vehicle parameters, the revenue profile, and the taxis (sampled,
/// listed, or both).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaxiFleet {
    /// Battery, kWh.
    pub battery_kwh: f64,
    /// Charging power, kW.
    pub charge_kw: f64,
    /// Energy used driving one period, kWh.
    pub drive_kwh: f64,
    /// Lowest SOC allowed (a taxi at it must charge).
    pub soc_floor: f64,
    /// Revenue of one taxi in service for each hour, USD (scaled by each taxi's productivity).
    pub revenue_usd: Hourly,
    /// Sampled taxis.
    #[serde(default)]
    pub sample: Option<TaxiSample>,
    /// Listed taxis.
    #[serde(default)]
    pub list: Vec<Taxi>,
}

/// One private EV.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrivateEv {
    /// Battery, kWh.
    pub battery_kwh: f64,
    /// State of charge on arrival, fraction.
    pub soc: f64,
    /// Charging power, kW.
    pub charge_kw: f64,
    /// Class 1 (must charge now, never responds) or 2 (responds to incentives).
    pub class: u8,
    /// Class 2: the bill reduction `B` it asks for (fraction); ignored for class 1.
    #[serde(default)]
    pub bill_reduction: f64,
}

/// A share of class-2 EVs and the bill reduction they ask for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Class2Share {
    /// Share of the class-2 EVs.
    pub share: f64,
    /// Expected bill reduction `B`.
    pub bill_reduction: f64,
}

/// The private-EV sampler: `count` EVs from Table 1's distributions (battery uniform 6-30 kWh;
/// SOC truncated normal 75 ± 25 % on 25-95 %; power truncated normal 3.54 ± 1.48 kW on
/// 2-10 kW), classes in exact proportions (rounded), assigned in a seeded random order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrivateSample {
    /// Number of EVs.
    pub count: usize,
    /// Seed.
    pub seed: u64,
    /// Share of class 1.
    pub class1_share: f64,
    /// Class-2 shares (summing to 1) and their bill reductions.
    pub class2: Vec<Class2Share>,
}

/// The private EVs: sampled, listed, or both.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrivateFleet {
    /// Sampled EVs.
    #[serde(default)]
    pub sample: Option<PrivateSample>,
    /// Listed EVs.
    #[serde(default)]
    pub list: Vec<PrivateEv>,
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name for reports.
    pub name: String,
    /// Retail price `p` the aggregator charges, USD/MWh.
    pub retail_price: f64,
    /// The hour a one-hour solve uses when none is asked for (default 0).
    #[serde(default)]
    pub hour: usize,
    /// Generators.
    pub generators: Vec<Generator>,
    /// Other real-time load `D_t`, MW.
    pub other_load_mw: Hourly,
    /// Taxis.
    pub taxis: TaxiFleet,
    /// Private EVs.
    #[serde(default)]
    pub private_evs: PrivateFleet,
}

impl Scenario {
    /// Parses TOML.
    pub fn from_toml(text: &str) -> Result<Self, Error> {
        let s: Scenario = toml::from_str(text).map_err(|e| {
            Error::Scenario(
                e.to_string()
                    .lines()
                    .collect::<Vec<_>>()
                    .join(" ")
                    .trim()
                    .to_string(),
            )
        })?;
        s.validate()?;
        Ok(s)
    }
    /// Parses JSON.
    pub fn from_json(text: &str) -> Result<Self, Error> {
        let s: Scenario = serde_json::from_str(text).map_err(|e| Error::Scenario(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }
    /// Reads a `.toml` or `.json` file (by extension; anything else is tried as TOML).
    pub fn from_path(path: &std::path::Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        if path.extension().is_some_and(|e| e == "json") {
            Self::from_json(&text)
        } else {
            Self::from_toml(&text)
        }
    }

    /// Checks every value's domain; called by the parsers.
    pub fn validate(&self) -> Result<(), Error> {
        positive("retail_price", self.retail_price)?;
        if self.hour >= HOURS {
            return Err(Error::Hour {
                hour: self.hour,
                hours: HOURS,
            });
        }
        if self.generators.is_empty() {
            return Err(Error::Scenario("generators: none given".into()));
        }
        for (i, g) in self.generators.iter().enumerate() {
            let f = |x: &str| format!("generators[{i}].{x}");
            g.bid.check(&f("bid"), false)?;
            g.q_min_mw.check(&f("q_min_mw"), true)?;
            g.q_max_mw.check(&f("q_max_mw"), true)?;
            for h in 0..HOURS {
                if g.q_min_mw.at(h) > g.q_max_mw.at(h) {
                    return Err(Error::InvalidValue {
                        field: format!("{}[{h}]", f("q_min_mw")),
                        value: g.q_min_mw.at(h),
                        reason: "exceeds q_max_mw",
                    });
                }
            }
            for (k, seg) in g.segments.iter().enumerate() {
                let sf = |x: &str| f(&format!("segments[{k}].{x}"));
                seg.price.check(&sf("price"), false)?;
                positive(sf("mw"), seg.mw)?;
                for h in 0..HOURS {
                    let before = match k {
                        0 => g.bid.at(h),
                        _ => g.segments[k - 1].price.at(h),
                    };
                    if seg.price.at(h) < before {
                        return Err(Error::InvalidValue {
                            field: format!("{}[{h}]", sf("price")),
                            value: seg.price.at(h),
                            reason: "is below the block before it: a generator's offer prices must not fall",
                        });
                    }
                }
            }
        }
        self.other_load_mw.check("other_load_mw", true)?;
        let t = &self.taxis;
        positive("taxis.battery_kwh", t.battery_kwh)?;
        positive("taxis.charge_kw", t.charge_kw)?;
        positive("taxis.drive_kwh", t.drive_kwh)?;
        in_range("taxis.soc_floor", t.soc_floor, 0.0, 1.0)?;
        t.revenue_usd.check("taxis.revenue_usd", true)?;
        if let Some(s) = &t.sample {
            in_range("taxis.sample.soc_min", s.soc_min, 0.0, 1.0)?;
            in_range("taxis.sample.soc_max", s.soc_max, s.soc_min, 1.0)?;
            non_negative("taxis.sample.productivity_min", s.productivity_min)?;
            in_range(
                "taxis.sample.productivity_max",
                s.productivity_max,
                s.productivity_min,
                f64::MAX,
            )?;
        }
        for (i, x) in t.list.iter().enumerate() {
            in_range(format!("taxis.list[{i}].soc"), x.soc, 0.0, 1.0)?;
            non_negative(format!("taxis.list[{i}].productivity"), x.productivity)?;
        }
        if let Some(s) = &self.private_evs.sample {
            in_range("private_evs.sample.class1_share", s.class1_share, 0.0, 1.0)?;
            let mut sum = 0.0;
            for (i, c) in s.class2.iter().enumerate() {
                in_range(
                    format!("private_evs.sample.class2[{i}].share"),
                    c.share,
                    0.0,
                    1.0,
                )?;
                in_range(
                    format!("private_evs.sample.class2[{i}].bill_reduction"),
                    c.bill_reduction,
                    0.0,
                    1.0,
                )?;
                sum += c.share;
            }
            if (sum - 1.0).abs() > 1e-9 && !s.class2.is_empty() {
                return Err(Error::InvalidValue {
                    field: "private_evs.sample.class2 (sum of shares)".into(),
                    value: sum,
                    reason: "must be 1",
                });
            }
        }
        for (i, e) in self.private_evs.list.iter().enumerate() {
            let f = |x: &str| format!("private_evs.list[{i}].{x}");
            positive(f("battery_kwh"), e.battery_kwh)?;
            in_range(f("soc"), e.soc, 0.0, 1.0)?;
            positive(f("charge_kw"), e.charge_kw)?;
            in_range(f("bill_reduction"), e.bill_reduction, 0.0, 1.0)?;
            if !(1..=2).contains(&e.class) {
                return Err(Error::InvalidValue {
                    field: f("class"),
                    value: f64::from(e.class),
                    reason: "must be 1 or 2",
                });
            }
        }
        Ok(())
    }

    /// The taxis: the listed ones, then the sampled ones.
    pub fn taxis(&self) -> Vec<Taxi> {
        let mut out = self.taxis.list.clone();
        if let Some(s) = &self.taxis.sample {
            let mut u = SplitMix64::new(s.seed);
            for _ in 0..s.count {
                let soc = s.soc_min + (s.soc_max - s.soc_min) * u.uniform();
                let productivity =
                    s.productivity_min + (s.productivity_max - s.productivity_min) * u.uniform();
                out.push(Taxi { soc, productivity });
            }
        }
        out
    }

    /// The private EVs: the listed ones, then the sampled ones.
    pub fn private_evs(&self) -> Vec<PrivateEv> {
        let mut out = self.private_evs.list.clone();
        if let Some(s) = &self.private_evs.sample {
            out.extend(sample_private(s));
        }
        out
    }
}

/// Table 1's private-EV distributions, shared by the sampler and the mean-value fleet: the
/// battery uniform on [lo, hi] kWh; SOC and charging power truncated normals (mean, sd, lo, hi).
const TABLE1_BATTERY_KWH: (f64, f64) = (6.0, 30.0);
const TABLE1_SOC: (f64, f64, f64, f64) = (0.75, 0.25, 0.25, 0.95);
const TABLE1_POWER_KW: (f64, f64, f64, f64) = (3.54, 1.48, 2.0, 10.0);

/// The mean of N(`mean`, `sd`) truncated to [`lo`, `hi`]: `μ + σ(φ(α) − φ(β))/(Φ(β) − Φ(α))`.
pub(crate) fn truncated_normal_mean(mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
    let phi = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    // Φ(x) = erfc(−x/√2)/2, erfc(z) = Q(1/2, z²) for z ≥ 0
    let cdf = |x: f64| {
        let q = core_math::distributions::gamma_q(0.5, 0.5 * x * x).unwrap_or(0.0);
        if x < 0.0 { 0.5 * q } else { 1.0 - 0.5 * q }
    };
    let (a, b) = ((lo - mean) / sd, (hi - mean) / sd);
    mean + sd * (phi(a) - phi(b)) / (cdf(b) - cdf(a))
}

impl Scenario {
    /// The expected-value problem's scenario: every sampled vehicle at its distribution's mean
    /// (taxis: the SOC and productivity ranges' midpoints; private EVs: battery 18 kWh, SOC and
    /// power the truncated normals' means, classes in the sampler's exact proportions), listed
    /// vehicles as they are. Its solve is the deterministic answer that the value of the
    /// stochastic solution is measured against.
    pub fn mean_fleet(&self) -> Scenario {
        let mut s = self.clone();
        if let Some(t) = s.taxis.sample.take() {
            let taxi = Taxi {
                soc: 0.5 * (t.soc_min + t.soc_max),
                productivity: 0.5 * (t.productivity_min + t.productivity_max),
            };
            s.taxis.list.extend(std::iter::repeat_n(taxi, t.count));
        }
        if let Some(p) = s.private_evs.sample.take() {
            let mut g = Normal::new(p.seed);
            let tn = |(m, sd, lo, hi)| truncated_normal_mean(m, sd, lo, hi);
            let (soc, kw) = (tn(TABLE1_SOC), tn(TABLE1_POWER_KW));
            let (b_lo, b_hi) = TABLE1_BATTERY_KWH;
            s.private_evs
                .list
                .extend(
                    class_labels(&p, p.count, &mut g)
                        .into_iter()
                        .map(|(class, b)| PrivateEv {
                            battery_kwh: 0.5 * (b_lo + b_hi),
                            soc,
                            charge_kw: kw,
                            class,
                            bill_reduction: b,
                        }),
                );
        }
        s
    }
}

/// Truncated normal by rejection (acceptance ≥ 75 % for Table 1's parameters).
fn truncated_normal(g: &mut Normal, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
    loop {
        let x = mean + sd * g.sample();
        if (lo..=hi).contains(&x) {
            return x;
        }
    }
}

/// `count` (class, bill reduction) labels in the sampler's exact proportions, shuffled by `g`
/// (Fisher-Yates).
pub(crate) fn class_labels(s: &PrivateSample, count: usize, g: &mut Normal) -> Vec<(u8, f64)> {
    let n1 = (s.class1_share * count as f64).round() as usize;
    let mut labels: Vec<(u8, f64)> = vec![(1, 0.0); n1.min(count)];
    let n2 = count - labels.len();
    let mut given = 0;
    for (k, c) in s.class2.iter().enumerate() {
        let m = if k + 1 == s.class2.len() {
            n2 - given
        } else {
            ((c.share * n2 as f64).round() as usize).min(n2 - given)
        };
        labels.extend(std::iter::repeat_n((2, c.bill_reduction), m));
        given += m;
    }
    labels.resize(count, (2, 0.0));
    for i in (1..labels.len()).rev() {
        let j = g.uniform_source().below(i as u64 + 1) as usize;
        labels.swap(i, j);
    }
    labels
}

fn sample_private(s: &PrivateSample) -> Vec<PrivateEv> {
    let mut g = Normal::new(s.seed);
    class_labels(s, s.count, &mut g)
        .into_iter()
        .map(|(class, b)| {
            let (b_lo, b_hi) = TABLE1_BATTERY_KWH;
            let battery_kwh = b_lo + (b_hi - b_lo) * g.uniform_source().uniform();
            let (m, sd, lo, hi) = TABLE1_SOC;
            let soc = truncated_normal(&mut g, m, sd, lo, hi);
            let (m, sd, lo, hi) = TABLE1_POWER_KW;
            let charge_kw = truncated_normal(&mut g, m, sd, lo, hi);
            PrivateEv {
                battery_kwh,
                soc,
                charge_kw,
                class,
                bill_reduction: b,
            }
        })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The paper's taxi (60 kWh, 30 kW, 10 kWh a period, floor 20 %) with `revenue_usd`.
    pub(crate) fn paper_fleet(revenue_usd: Hourly) -> TaxiFleet {
        TaxiFleet {
            battery_kwh: 60.0,
            charge_kw: 30.0,
            drive_kwh: 10.0,
            soc_floor: 0.2,
            revenue_usd,
            sample: None,
            list: vec![],
        }
    }

    pub(crate) const MINI: &str = r#"
name = "mini"
retail_price = 50.0
generators = [
  { name = "G1", bid = 35.0, q_max_mw = 50.0 },
  { name = "W", bid = 50.57, q_max_mw = 50.0 },
]
other_load_mw = 40.0
[taxis]
battery_kwh = 60.0
charge_kw = 30.0
drive_kwh = 10.0
soc_floor = 0.2
revenue_usd = 1.0
list = [{ soc = 0.5 }]
"#;

    /// A step offer: blocks at rising prices, each checked by name.
    #[test]
    fn step_offers_parse_and_falling_prices_are_refused() {
        let step = MINI.replace(
            r#"{ name = "W", bid = 50.57, q_max_mw = 50.0 },"#,
            r#"{ name = "W", bid = 40.0, q_max_mw = 10.0, segments = [{ price = 45.0, mw = 5.0 }, { price = [50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 60.0], mw = 35.0 }] },"#,
        );
        let s = Scenario::from_toml(&step).unwrap();
        assert_eq!(s.generators[1].capacity_mw(0), 50.0);
        let o = crate::market::offers(&s.generators, 23);
        assert_eq!(o.len(), 4);
        assert_eq!((o[3].bid, o[3].q_max), (60.0, 35.0));
        for (from, to, field) in [
            (
                "price = 45.0",
                "price = 39.0",
                "generators[1].segments[0].price[0]",
            ),
            (
                "60.0], mw",
                "44.0], mw",
                "generators[1].segments[1].price[23]",
            ),
            ("mw = 5.0", "mw = 0.0", "generators[1].segments[0].mw"),
            ("mw = 5.0", "mw = -5.0", "generators[1].segments[0].mw"),
        ] {
            let e = Scenario::from_toml(&step.replacen(from, to, 1))
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{to}: {e}");
        }
    }

    /// Capacity and minimum output by hour (a wind farm's forecast, an outage).
    #[test]
    fn limits_per_hour() {
        let mut hours = vec!["50.0"; HOURS];
        hours[7] = "12.5";
        let per_hour = MINI.replace(
            r#"{ name = "W", bid = 50.57, q_max_mw = 50.0 },"#,
            &format!(
                r#"{{ name = "W", bid = 50.57, q_min_mw = 2.0, q_max_mw = [{}] }},"#,
                hours.join(", ")
            ),
        );
        let s = Scenario::from_toml(&per_hour).unwrap();
        let at = |h| crate::market::offers(&s.generators, h)[1];
        assert_eq!((at(7).q_min, at(7).q_max), (2.0, 12.5));
        assert_eq!(at(8).q_max, 50.0);
        assert_eq!(s.generators[1].capacity_mw(7), 12.5);
        let e = Scenario::from_toml(&per_hour.replace("q_min_mw = 2.0", "q_min_mw = 20.0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("generators[1].q_min_mw[7]"), "{e}");
    }

    #[test]
    fn parses_and_rejects_bad_values_by_name() {
        let s = Scenario::from_toml(MINI).unwrap();
        assert_eq!(s.generators[1].bid.at(7), 50.57);
        assert_eq!(s.taxis().len(), 1);
        let e = Scenario::from_toml(&MINI.replace("soc = 0.5", "soc = 1.5"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("taxis.list[0].soc") && e.contains("1.5"), "{e}");
        let e =
            Scenario::from_toml(&MINI.replace("q_max_mw = 50.0 },\n]", "q_max_mw = -5.0 },\n]"))
                .unwrap_err()
                .to_string();
        assert!(e.contains("generators[1].q_max_mw"), "{e}");
        let e = Scenario::from_toml(&MINI.replace("retail_price", "colour = 1\nretail_price"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("colour"), "{e}");
        let e = Scenario::from_toml(
            &MINI.replace("other_load_mw = 40.0", "other_load_mw = [1.0, 2.0]"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("other_load_mw") && e.contains("need 1 or 24"),
            "{e}"
        );
    }

    #[test]
    fn private_sampler_follows_table_1() {
        let s = PrivateSample {
            count: 20_000,
            seed: 4,
            class1_share: 0.2,
            class2: vec![
                Class2Share {
                    share: 0.6,
                    bill_reduction: 0.1,
                },
                Class2Share {
                    share: 0.4,
                    bill_reduction: 0.2,
                },
            ],
        };
        let evs = sample_private(&s);
        let n = evs.len() as f64;
        let mean = |f: &dyn Fn(&PrivateEv) -> f64| evs.iter().map(f).sum::<f64>() / n;
        // uniform 6-30: mean 18, sd 24/√12 = 6.93 (Table 1)
        assert!((mean(&|e| e.battery_kwh) - 18.0).abs() < 0.2);
        let sd = (mean(&|e| (e.battery_kwh - 18.0).powi(2))).sqrt();
        assert!((sd - 6.93).abs() < 0.1, "{sd}");
        assert!(evs.iter().all(|e| (0.25..=0.95).contains(&e.soc)));
        assert!(evs.iter().all(|e| (2.0..=10.0).contains(&e.charge_kw)));
        // truncated normal N(75, 25) on [25, 95]: mean μ + σ(φ(α) − φ(β))/(Φ(β) − Φ(α)) with
        // α = −2, β = 0.8: 75 + 25·(0.053991 − 0.289692)/(0.788145 − 0.022750) = 67.30 %
        let soc = mean(&|e| e.soc);
        assert!((soc - 0.6730).abs() < 0.004, "{soc}");
        // the closed form the mean-value fleet uses, against the hand computation above
        assert!((truncated_normal_mean(0.75, 0.25, 0.25, 0.95) - 0.67300).abs() < 2e-5);
        let kw = mean(&|e| e.charge_kw);
        assert!(
            (truncated_normal_mean(3.54, 1.48, 2.0, 10.0) - kw).abs() < 0.02,
            "{kw}"
        );
        let class1 = evs.iter().filter(|e| e.class == 1).count();
        assert_eq!(class1, 4000);
        let b10 = evs
            .iter()
            .filter(|e| e.class == 2 && e.bill_reduction == 0.1)
            .count();
        assert_eq!(b10, 9600);
    }
}
