//! Assumptions as sweeps: one scenario field stepped over a range, the hour solved exactly at
//! every value, so a reader sees for which values a result holds rather than at the one value
//! a scenario file happens to carry.
//!
//! A field is named by its path in the scenario (as in the TOML or JSON): `retail_price`,
//! `taxis.charge_kw`, `generators[3].bid`, `taxis.sample.count`, `other_load_mw[18]`. A
//! per-hour field without an index (`other_load_mw`, given as 24 values) is set at the hour
//! solved; one given as a single value is replaced. `demand_mw` names `other_load_mw` (the
//! system demand D of the paper). The scenario is rebuilt and validated at every value, so a
//! value outside a field's domain is the same typed error a scenario file would give.
//!
//! ```
//! use ev_aggregator::{scenario::Scenario, sweep::{Range, sweep}};
//! let s = Scenario::from_toml(include_str!("../scenarios/case3.toml"))?;
//! let rows = sweep(&s, "demand_mw", Range::new(84.0, 86.0, 1.0)?, 18)?;
//! assert_eq!(rows.len(), 3);
//! assert!(rows.iter().all(|r| r.profit_dr >= r.profit_no_dr));
//! # Ok::<(), ev_aggregator::Error>(())
//! ```
use serde::Serialize;
use serde_json::Value;

use crate::Error;
use crate::bilevel::{HourProblem, Method};
use crate::scenario::{HOURS, Scenario};

/// A range `from..=to` in steps of `step`, checked by [`Range::new`] or parsed from
/// `FROM:TO:STEP` by [`str::parse`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    from: f64,
    to: f64,
    step: f64,
}

/// At most this many values in one sweep.
pub const MAX_VALUES: usize = 100_000;

impl Range {
    /// Finite bounds with `from <= to`, `step > 0`, at most [`MAX_VALUES`] values.
    pub fn new(from: f64, to: f64, step: f64) -> Result<Self, Error> {
        crate::error::finite("sweep from", from)?;
        crate::error::finite("sweep to", to)?;
        crate::error::positive("sweep step", step)?;
        if to < from {
            return Err(Error::InvalidValue {
                field: "sweep to".into(),
                value: to,
                reason: "is below from: the range is empty",
            });
        }
        let n = ((to - from) / step + 1e-9).floor() + 1.0;
        if n > MAX_VALUES as f64 {
            return Err(Error::InvalidValue {
                field: "sweep step".into(),
                value: step,
                reason: "gives more than 100000 values",
            });
        }
        Ok(Self { from, to, step })
    }

    /// The values, `from + i·step` up to `to` (to within 1e-9 steps, so `0:1:0.1` ends at 1).
    pub fn values(&self) -> Vec<f64> {
        let n = ((self.to - self.from) / self.step + 1e-9).floor() as usize + 1;
        (0..n)
            .map(|i| (self.from + i as f64 * self.step).min(self.to))
            .collect()
    }
}

impl std::str::FromStr for Range {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        let parts: Vec<&str> = s.split(':').collect();
        if parts.len() != 3 {
            return Err(Error::Scenario(format!(
                "sweep range `{s}`: need FROM:TO:STEP"
            )));
        }
        let num = |t: &str, what: &str| {
            t.trim().parse::<f64>().map_err(|_| {
                Error::Scenario(format!("sweep range `{s}`: {what} `{t}` is not a number"))
            })
        };
        Self::new(
            num(parts[0], "from")?,
            num(parts[1], "to")?,
            num(parts[2], "step")?,
        )
    }
}

/// One value of a sweep: the hour's outcome without and with demand response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Row {
    /// The field's value.
    pub value: f64,
    /// Price without demand response, USD/MWh.
    pub price_no_dr: f64,
    /// Price with it.
    pub price_dr: f64,
    /// The incentive offered, USD/MWh (0 when none pays).
    pub incentive_usd_per_mwh: f64,
    /// Profit without demand response, USD.
    pub profit_no_dr: f64,
    /// Profit with it.
    pub profit_dr: f64,
}

/// `s` with the field at `path` set to `value` at `hour` (see the module docs), validated.
pub fn with_field(s: &Scenario, path: &str, value: f64, hour: usize) -> Result<Scenario, Error> {
    let renamed;
    let path = match path.strip_prefix("demand_mw") {
        Some(rest) if rest.is_empty() || rest.starts_with('[') => {
            renamed = format!("other_load_mw{rest}");
            renamed.as_str()
        }
        _ => path,
    };
    let mut root = serde_json::to_value(s).map_err(|e| Error::Scenario(e.to_string()))?;
    let number = serde_json::Number::from_f64(value).ok_or_else(|| Error::InvalidValue {
        field: path.to_string(),
        value,
        reason: "must be finite",
    })?;
    let mut at = &mut root;
    let mut walked = String::new();
    for part in path.split('.') {
        let (key, indices) = split_indices(part, path)?;
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(key);
        at = at
            .as_object_mut()
            .and_then(|o| o.get_mut(key))
            .ok_or_else(|| {
                Error::Scenario(format!("sweep: no field `{walked}` in the scenario"))
            })?;
        for i in indices {
            walked.push_str(&format!("[{i}]"));
            let arr = at.as_array_mut().ok_or_else(|| {
                Error::Scenario(format!(
                    "sweep: `{walked}` indexes a field that is not a list"
                ))
            })?;
            let len = arr.len();
            at = arr.get_mut(i).ok_or_else(|| {
                Error::Scenario(format!(
                    "sweep: `{walked}` is past the list's {len} entries"
                ))
            })?;
        }
    }
    // a per-hour field given as 24 values: the hour solved
    if let Value::Array(a) = at {
        if a.len() == HOURS && a.iter().all(Value::is_number) {
            at = &mut a[hour];
        } else {
            return Err(Error::Scenario(format!(
                "sweep: `{walked}` is a list; name one entry (`{walked}[i]`)"
            )));
        }
    }
    if !at.is_number() {
        return Err(Error::Scenario(format!(
            "sweep: `{walked}` is not a number (found {at})"
        )));
    }
    // integer fields (counts, seeds) take whole values only
    *at = if at.is_u64() || at.is_i64() {
        if value.fract() != 0.0 || value < 0.0 {
            return Err(Error::InvalidValue {
                field: walked,
                value,
                reason: "must be a whole number >= 0",
            });
        }
        Value::from(value as u64)
    } else {
        Value::Number(number)
    };
    let out: Scenario = serde_json::from_value(root).map_err(|e| Error::Scenario(e.to_string()))?;
    out.validate()?;
    Ok(out)
}

/// `key[i][j]` → (`key`, [i, j]).
fn split_indices<'a>(part: &'a str, path: &str) -> Result<(&'a str, Vec<usize>), Error> {
    let bad = || Error::Scenario(format!("sweep: field path `{path}` is malformed"));
    let (key, mut rest) = match part.find('[') {
        Some(i) => (&part[..i], &part[i..]),
        None => (part, ""),
    };
    if key.is_empty() {
        return Err(bad());
    }
    let mut idx = Vec::new();
    while !rest.is_empty() {
        let close = rest.find(']').ok_or_else(bad)?;
        if !rest.starts_with('[') {
            return Err(bad());
        }
        idx.push(rest[1..close].trim().parse().map_err(|_| bad())?);
        rest = &rest[close + 1..];
    }
    Ok((key, idx))
}

/// The hour solved exactly ([`Method::Enumerate`]) at every value of `range` for the field at
/// `path`; the first value the scenario cannot take (or the market cannot serve) is an error
/// naming it.
pub fn sweep(s: &Scenario, path: &str, range: Range, hour: usize) -> Result<Vec<Row>, Error> {
    if hour >= HOURS {
        return Err(Error::Hour { hour, hours: HOURS });
    }
    range
        .values()
        .into_iter()
        .map(|value| {
            let si = with_field(s, path, value, hour)?;
            let r = HourProblem::of(&si, hour)?.solve(Method::Enumerate)?;
            Ok(Row {
                value,
                price_no_dr: r.price_no_dr,
                price_dr: r.price_dr,
                incentive_usd_per_mwh: r.incentive_usd_per_mwh,
                profit_no_dr: r.profit_no_dr,
                profit_dr: r.profit_dr,
            })
        })
        .collect()
}

/// The sweep as a self-contained SVG line chart: prices and the incentive (USD/MWh, left
/// axis) and the profits (USD, right axis) against the field's value.
pub fn svg(param: &str, rows: &[Row]) -> String {
    let (w, h, l, r, t, b) = (760.0, 420.0, 70.0, 80.0, 30.0, 50.0);
    let xs: Vec<f64> = rows.iter().map(|r| r.value).collect();
    let span = |v: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        if !lo.is_finite() {
            (0.0, 1.0)
        } else if hi - lo < 1e-12 {
            (lo - 1.0, hi + 1.0)
        } else {
            (lo, hi)
        }
    };
    let (x0, x1) = span(&mut xs.iter().copied());
    let (p0, p1) = span(
        &mut rows
            .iter()
            .flat_map(|r| [r.price_no_dr, r.price_dr, r.incentive_usd_per_mwh]),
    );
    let (q0, q1) = span(&mut rows.iter().flat_map(|r| [r.profit_no_dr, r.profit_dr]));
    let px = |x: f64| l + (x - x0) / (x1 - x0) * (w - l - r);
    let py = |y: f64, lo: f64, hi: f64| h - b - (y - lo) / (hi - lo) * (h - t - b);
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
         font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" \
         fill=\"white\"/>\n"
    );
    let series: [Line; 5] = [
        ("price without DR (USD/MWh)", "#1f77b4", false, |r| {
            r.price_no_dr
        }),
        ("price with DR (USD/MWh)", "#2ca02c", false, |r| r.price_dr),
        ("incentive (USD/MWh)", "#ff7f0e", false, |r| {
            r.incentive_usd_per_mwh
        }),
        ("profit without DR (USD, right)", "#9467bd", true, |r| {
            r.profit_no_dr
        }),
        ("profit with DR (USD, right)", "#d62728", true, |r| {
            r.profit_dr
        }),
    ];
    for (k, (name, colour, right, f)) in series.iter().enumerate() {
        let (lo, hi) = if *right { (q0, q1) } else { (p0, p1) };
        let pts: Vec<String> = rows
            .iter()
            .map(|row| format!("{:.1},{:.1}", px(row.value), py(f(row), lo, hi)))
            .collect();
        let dash = if *right {
            " stroke-dasharray=\"5,3\""
        } else {
            ""
        };
        out += &format!(
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"{dash} points=\"{}\"/>\n",
            pts.join(" ")
        );
        let ly = t + 14.0 * k as f64 + 4.0;
        out += &format!(
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{colour}\" stroke-width=\"2\"{dash}/>\
             <text x=\"{}\" y=\"{}\">{}</text>\n",
            l + 10.0,
            l + 30.0,
            l + 35.0,
            ly + 4.0,
            name
        );
    }
    let axis = format!(
        "<line x1=\"{l}\" y1=\"{0}\" x2=\"{1}\" y2=\"{0}\" stroke=\"black\"/>\
         <line x1=\"{l}\" y1=\"{t}\" x2=\"{l}\" y2=\"{0}\" stroke=\"black\"/>\
         <line x1=\"{1}\" y1=\"{t}\" x2=\"{1}\" y2=\"{0}\" stroke=\"black\"/>\n",
        h - b,
        w - r
    );
    out += &axis;
    for i in 0..=4 {
        let f = f64::from(i) / 4.0;
        let (xv, pv, qv) = (x0 + f * (x1 - x0), p0 + f * (p1 - p0), q0 + f * (q1 - q0));
        out += &format!(
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>\
             <text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\
             <text x=\"{}\" y=\"{:.1}\">{}</text>\n",
            px(xv),
            h - b + 16.0,
            tick(xv),
            l - 6.0,
            py(pv, p0, p1) + 4.0,
            tick(pv),
            w - r + 6.0,
            py(qv, q0, q1) + 4.0,
            tick(qv)
        );
    }
    out += &format!(
        "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n</svg>\n",
        (l + w - r) / 2.0,
        h - 12.0,
        escape(param)
    );
    out
}

/// A chart line: legend, colour, on the right (profit) axis, the value it draws.
type Line = (&'static str, &'static str, bool, fn(&Row) -> f64);

fn tick(v: f64) -> String {
    if v.abs() >= 100.0 || v == v.round() {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case3() -> Scenario {
        Scenario::from_toml(include_str!("../scenarios/case3.toml")).unwrap()
    }

    #[test]
    fn ranges_and_their_errors() {
        assert_eq!(Range::new(1.0, 3.0, 1.0).unwrap().values(), [1.0, 2.0, 3.0]);
        let v = "0:1:0.1".parse::<Range>().unwrap().values();
        assert_eq!(v.len(), 11);
        assert_eq!(*v.last().unwrap(), 1.0);
        assert_eq!(Range::new(2.0, 2.0, 0.5).unwrap().values(), [2.0]);
        for bad in [
            "3:1:1",
            "1:3:0",
            "1:3:-1",
            "1:3",
            "a:3:1",
            "1:3:nan",
            "0:1e9:1e-3",
        ] {
            let e = bad.parse::<Range>().unwrap_err().to_string();
            assert!(e.contains("sweep"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_field_is_set_where_its_path_says() {
        let s = case3();
        let t = with_field(&s, "demand_mw", 100.0, 18).unwrap();
        assert_eq!(t.other_load_mw.at(18), 100.0);
        assert_eq!(t.other_load_mw.at(17), s.other_load_mw.at(17));
        let t = with_field(&s, "other_load_mw[3]", 60.0, 18).unwrap();
        assert_eq!(t.other_load_mw.at(3), 60.0);
        assert_eq!(t.other_load_mw.at(18), s.other_load_mw.at(18));
        let t = with_field(&s, "generators[3].bid", 44.0, 18).unwrap();
        assert_eq!(t.generators[3].bid.at(5), 44.0);
        let t = with_field(&s, "taxis.sample.count", 10.0, 18).unwrap();
        assert_eq!(t.taxis.sample.unwrap().count, 10);
        let t = with_field(&s, "retail_price", 61.5, 18).unwrap();
        assert_eq!(t.retail_price, 61.5);
        // errors name the field
        for (path, v, needle) in [
            ("bogus", 1.0, "no field `bogus`"),
            ("taxis.bogus", 1.0, "no field `taxis.bogus`"),
            ("generators[9].bid", 1.0, "generators[9]"),
            ("generators", 1.0, "`generators` is a list"),
            ("name", 1.0, "`name` is not a number"),
            ("taxis.sample.count", 2.5, "whole number"),
            ("taxis.soc_floor", 1.5, "taxis.soc_floor"),
            ("generators[0.bid", 1.0, "malformed"),
        ] {
            let e = with_field(&s, path, v, 18).unwrap_err().to_string();
            assert!(e.contains(needle), "{path}: {e}");
        }
    }

    /// Each row is the hour solved at that value: against a scenario edited by hand.
    #[test]
    fn a_sweep_row_is_the_hour_solved_at_its_value() {
        let s = case3();
        let rows = sweep(&s, "demand_mw", Range::new(84.0, 100.0, 8.0).unwrap(), 18).unwrap();
        assert_eq!(rows.len(), 3);
        for row in &rows {
            let mut t = s.clone();
            let mut v: Vec<f64> = (0..HOURS).map(|h| s.other_load_mw.at(h)).collect();
            v[18] = row.value;
            t.other_load_mw = crate::scenario::Hourly::PerHour(v);
            let r = HourProblem::of(&t, 18)
                .unwrap()
                .solve(Method::Enumerate)
                .unwrap();
            assert_eq!(row.profit_dr, r.profit_dr);
            assert_eq!(row.price_no_dr, r.price_no_dr);
            assert_eq!(row.incentive_usd_per_mwh, r.incentive_usd_per_mwh);
        }
        // the market cannot serve 200 MW (140 MW of generators): an error naming the load
        let e = sweep(&s, "demand_mw", Range::new(130.0, 200.0, 70.0).unwrap(), 18)
            .unwrap_err()
            .to_string();
        assert!(e.contains("hour 18") && e.contains("load"), "{e}");
        let svg = svg("demand_mw", &rows);
        assert!(svg.starts_with("<svg") && svg.matches("<polyline").count() == 5);
    }
}
