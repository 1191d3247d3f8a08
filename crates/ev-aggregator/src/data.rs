//! Real data formats: hourly prices and loads from the CSV exports analysts use (PJM Data
//! Miner 2's hourly LMPs and metered load, the ENTSO-E Transparency Platform's day-ahead
//! prices), EV charging sessions in the ACN-Data JSON schema, and a scenario built from them
//! ([`build`]).
//!
//! Every reader checks its header against the layout it documents (an unknown column is an
//! error naming it), keeps instants as UTC [`Timestamp`]s and turns them into the model's 24
//! local hours with the market's own time zone ([`Series::day`]): a missing or duplicated
//! hour, or a daylight-saving day (23 or 25 hours, which the 24-hour model cannot hold), is an
//! [`Error::Data`] naming the row and the field. The layouts, field by field, are in
//! `testdata/ev-aggregator/formats/README.md` beside a small synthetic sample of each.
use jiff::civil::{Date, DateTime};
use jiff::tz::TimeZone;
use jiff::{SignedDuration, Timestamp};
use serde_json::Value;

use crate::Error;
use crate::scenario::{HOURS, Hourly, PrivateEv, PrivateFleet, Scenario};
use core_math::text::split_csv;

/// One hour's value and the file row it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HourValue {
    /// The hour's start.
    pub start: Timestamp,
    /// The value (USD/MWh, EUR/MWh or MW, as the reader says).
    pub value: f64,
    /// The row (1-based line, the header being 1).
    pub row: usize,
}

/// An hourly series read from a market export.
#[derive(Debug, Clone)]
pub struct Series {
    /// The reader, for errors (`PJM LMP`, `PJM load`, `ENTSO-E prices`).
    pub source_name: &'static str,
    /// The column the values come from (e.g. `total_lmp_da`).
    pub field: String,
    /// The market's time zone, in which the model's hours are counted.
    pub time_zone: TimeZone,
    /// The hours, in file order.
    pub values: Vec<HourValue>,
}

fn data_err(source_name: &'static str, row: usize, field: &str, reason: String) -> Error {
    Error::Data {
        source_name,
        row,
        field: field.to_string(),
        reason,
    }
}

/// The local day `date` in `tz`: its first instant and its length in hours.
fn local_day(date: Date, tz: &TimeZone) -> Result<(Timestamp, i64), jiff::Error> {
    let start = date.to_zoned_datetime(tz.clone())?;
    let end = date.tomorrow()?.to_zoned_datetime(tz.clone())?;
    Ok((
        start.timestamp(),
        start.duration_until(&end).as_secs() / 3600,
    ))
}

impl Series {
    /// The 24 values of the local day `date` (hour 0 = midnight in [`Series::time_zone`]).
    pub fn day(&self, date: Date) -> Result<[f64; HOURS], Error> {
        let err = |row, reason| data_err(self.source_name, row, &self.field, reason);
        let (start, hours) =
            local_day(date, &self.time_zone).map_err(|e| err(1, format!("{date}: {e}")))?;
        if hours != HOURS as i64 {
            return Err(err(
                1,
                format!(
                    "{date} has {hours} hours in {} (a daylight-saving change): the model's day \
                     has {HOURS}",
                    self.time_zone.iana_name().unwrap_or("the file's time zone")
                ),
            ));
        }
        let mut out: [Option<(f64, usize)>; HOURS] = [None; HOURS];
        for v in &self.values {
            let secs = v.start.duration_since(start).as_secs();
            if !(0..HOURS as i64 * 3600).contains(&secs) {
                continue;
            }
            if secs % 3600 != 0 {
                return Err(err(v.row, format!("{} does not start an hour", v.start)));
            }
            let h = (secs / 3600) as usize;
            if let Some((_, first)) = out[h] {
                return Err(err(
                    v.row,
                    format!("hour {h} of {date} again (first at row {first})"),
                ));
            }
            out[h] = Some((v.value, v.row));
        }
        let mut day = [0.0; HOURS];
        for h in 0..HOURS {
            match out[h] {
                Some((v, _)) => day[h] = v,
                None => {
                    // the row where the gap shows: the next hour present, else the last row
                    let row = out[h..]
                        .iter()
                        .flatten()
                        .map(|&(_, r)| r)
                        .next()
                        .or(self.values.last().map(|v| v.row))
                        .unwrap_or(1);
                    return Err(err(row, format!("no value for hour {h} of {date}")));
                }
            }
        }
        Ok(day)
    }
}

/// A CSV row: its row number (the 1-based line; the header is row 1) and its fields.
type Row = (usize, Vec<String>);

/// A CSV export: its header (a byte-order mark dropped) and its non-empty rows, each split and
/// of the header's width.
fn csv_table(text: &str, source_name: &'static str) -> Result<(Vec<String>, Vec<Row>), Error> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| data_err(source_name, 1, "header", "the file is empty".into()))?;
    let header = split_csv(header.trim_start_matches('\u{feff}'));
    let rows = lines
        .map(|(i, line)| {
            let f = split_csv(line);
            if f.len() == header.len() {
                Ok((i + 1, f))
            } else {
                Err(data_err(
                    source_name,
                    i + 1,
                    "row",
                    format!("{} fields, the header has {}", f.len(), header.len()),
                ))
            }
        })
        .collect::<Result<_, _>>()?;
    Ok((header, rows))
}

/// PJM's time stamps: `6/3/2019 4:00:00 AM` (Data Miner 2's CSV export) or
/// `2019-06-03T04:00:00` (its API).
fn pjm_datetime(s: &str) -> Option<DateTime> {
    DateTime::strptime("%m/%d/%Y %I:%M:%S %p", s)
        .or_else(|_| s.parse::<DateTime>())
        .ok()
}

/// The columns of PJM's hourly LMP feeds (`da_hrl_lmps`, `rt_hrl_lmps`).
pub const PJM_LMP_COLUMNS: [&str; 19] = [
    "datetime_beginning_utc",
    "datetime_beginning_ept",
    "pnode_id",
    "pnode_name",
    "voltage",
    "equipment",
    "type",
    "zone",
    "system_energy_price_da",
    "total_lmp_da",
    "congestion_price_da",
    "marginal_loss_price_da",
    "system_energy_price_rt",
    "total_lmp_rt",
    "congestion_price_rt",
    "marginal_loss_price_rt",
    "row_is_current",
    "version_nbr",
    "datetime_ending_utc",
];

/// The columns of PJM's metered hourly load feed (`hrl_load_metered`).
pub const PJM_LOAD_COLUMNS: [&str; 10] = [
    "datetime_beginning_utc",
    "datetime_beginning_ept",
    "datetime_ending_utc",
    "datetime_ending_ept",
    "nerc_region",
    "mkt_region",
    "zone",
    "load_area",
    "mw",
    "is_verified",
];

/// One PJM feed: its `value_cols` (the first present is read), rows of one `key_col` value.
fn read_pjm(
    text: &str,
    source_name: &'static str,
    known: &[&str],
    value_cols: &[&str],
    key_col: &str,
    key: Option<&str>,
) -> Result<Series, Error> {
    let err = |row, field: &str, reason| data_err(source_name, row, field, reason);
    let (header, rows) = csv_table(text, source_name)?;
    for h in &header {
        if !known.contains(&h.as_str()) {
            return Err(err(
                1,
                h,
                format!("unknown column (known: {})", known.join(", ")),
            ));
        }
    }
    let col = |name: &str| header.iter().position(|h| h == name);
    let need = |name: &str| col(name).ok_or_else(|| err(1, name, "column missing".into()));
    let utc = need("datetime_beginning_utc")?;
    let ept = need("datetime_beginning_ept")?;
    let kc = need(key_col)?;
    let (vc, field) = value_cols
        .iter()
        .find_map(|c| col(c).map(|i| (i, *c)))
        .ok_or_else(|| {
            err(
                1,
                value_cols[0],
                format!("none of {} present", value_cols.join(", ")),
            )
        })?;
    let current = col("row_is_current");
    let eastern = TimeZone::get("America/New_York")
        .map_err(|e| err(1, "datetime_beginning_ept", e.to_string()))?;
    let mut values = Vec::new();
    let mut keys: Vec<String> = Vec::new();
    for (row, f) in rows {
        if let Some(c) = current
            && matches!(f[c].to_ascii_lowercase().as_str(), "false" | "0")
        {
            continue; // a superseded version of the row
        }
        if !keys.contains(&f[kc]) {
            keys.push(f[kc].clone());
        }
        if key.is_some_and(|k| k != f[kc]) {
            continue;
        }
        let at = |c: usize| {
            pjm_datetime(&f[c]).ok_or_else(|| {
                err(
                    row,
                    &header[c],
                    format!("`{}` is not a PJM date and time", f[c]),
                )
            })
        };
        let start = at(utc)?
            .to_zoned_datetime(TimeZone::UTC)
            .map_err(|e| err(row, &header[utc], e.to_string()))?
            .timestamp();
        let local = at(ept)?;
        if eastern.to_datetime(start) != local {
            return Err(err(
                row,
                &header[ept],
                format!(
                    "`{}` is not `{}` (UTC) in Eastern Prevailing Time",
                    f[ept], f[utc]
                ),
            ));
        }
        let value: f64 = f[vc]
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| err(row, field, format!("`{}` is not a number", f[vc])))?;
        values.push(HourValue { start, value, row });
    }
    if key.is_none() && keys.len() > 1 {
        return Err(err(
            1,
            key_col,
            format!("several in the file ({}): name one", keys.join(", ")),
        ));
    }
    if let Some(k) = key
        && !keys.iter().any(|x| x == k)
    {
        return Err(err(
            1,
            key_col,
            format!("`{k}` is not in the file ({})", keys.join(", ")),
        ));
    }
    Ok(Series {
        source_name,
        field: field.to_string(),
        time_zone: eastern,
        values,
    })
}

/// PJM hourly LMPs (Data Miner 2 `da_hrl_lmps` or `rt_hrl_lmps`, CSV): `total_lmp_da` (or
/// `total_lmp_rt`) in USD/MWh for the pricing node `pnode` (`pnode_name`; may be left out when
/// the file holds one node). Rows with `row_is_current` false (superseded) are skipped; the
/// EPT time stamp must be the UTC one in America/New_York.
pub fn read_pjm_lmp(text: &str, pnode: Option<&str>) -> Result<Series, Error> {
    read_pjm(
        text,
        "PJM LMP",
        &PJM_LMP_COLUMNS,
        &["total_lmp_da", "total_lmp_rt"],
        "pnode_name",
        pnode,
    )
}

/// PJM metered hourly load (Data Miner 2 `hrl_load_metered`, CSV): `mw` for the load area
/// `area` (`load_area`; may be left out when the file holds one).
pub fn read_pjm_load(text: &str, area: Option<&str>) -> Result<Series, Error> {
    read_pjm(
        text,
        "PJM load",
        &PJM_LOAD_COLUMNS,
        &["mw"],
        "load_area",
        area,
    )
}

/// `dd.mm.yyyy HH:MM`.
fn entsoe_datetime(s: &str) -> Option<DateTime> {
    DateTime::strptime("%d.%m.%Y %H:%M", s.trim()).ok()
}

/// ENTSO-E Transparency Platform day-ahead prices (Market → Energy Prices, "Export data" as
/// CSV): an interval column (`MTU (CET/CEST)`, older exports `MTU (CET)` or
/// `Time (CET/CEST)`), `dd.mm.yyyy HH:MM - dd.mm.yyyy HH:MM` with an optional zone label, and
/// a `Day-ahead Price (EUR/MWh)` (or `[EUR/MWh]`) column; `Area`, `Sequence`, `Currency`
/// and `BZN|…` columns are allowed and ignored. Intervals of 60 or 15 minutes (four quarters
/// averaged into an hour); times are civil times in `zone` (the bidding zone's, e.g.
/// `Europe/Brussels` for CET/CEST), an autumn hour given twice being summer time first. A
/// missing value (`n/e`, `-`, empty) is an error naming the row.
pub fn read_entsoe_prices(text: &str, zone: &str) -> Result<Series, Error> {
    const NAME: &str = "ENTSO-E prices";
    let err = |row, field: &str, reason| data_err(NAME, row, field, reason);
    let tz = TimeZone::get(zone).map_err(|e| err(1, "zone", format!("`{zone}`: {e}")))?;
    let (header, rows) = csv_table(text, NAME)?;
    let (mut mtu, mut price) = (None, None);
    for (i, h) in header.iter().enumerate() {
        if h.starts_with("MTU") || h.starts_with("Time") {
            mtu = Some(i);
        } else if h.starts_with("Day-ahead Price") {
            price = Some(i);
        } else if !(["Area", "Sequence", "Currency"].contains(&h.as_str()) || h.starts_with("BZN|"))
        {
            return Err(err(
                1,
                h,
                "unknown column (known: MTU …, Day-ahead Price …, Area, Sequence, Currency, BZN|…)"
                    .into(),
            ));
        }
    }
    let mtu = mtu.ok_or_else(|| err(1, "MTU (CET/CEST)", "column missing".into()))?;
    let price =
        price.ok_or_else(|| err(1, "Day-ahead Price (EUR/MWh)", "column missing".into()))?;
    let field = header[price].clone();
    // per hour start: (start, sum, intervals, first row, interval minutes), in file order,
    // and where each hour start sits in it
    let mut hours: Vec<(Timestamp, f64, u32, usize, i64)> = Vec::new();
    let mut index: std::collections::HashMap<i64, usize> = std::collections::HashMap::new();
    // the ambiguous civil times seen so far (autumn only)
    let mut seen: Vec<DateTime> = Vec::new();
    for (row, f) in rows {
        let interval = f[mtu].split('(').next().unwrap_or("").trim();
        let bad = || {
            err(
                row,
                &header[mtu],
                format!("`{}` is not `dd.mm.yyyy HH:MM - dd.mm.yyyy HH:MM`", f[mtu]),
            )
        };
        let (a, b) = interval.split_once(" - ").ok_or_else(bad)?;
        let (a, b) = (
            entsoe_datetime(a).ok_or_else(bad)?,
            entsoe_datetime(b).ok_or_else(bad)?,
        );
        let label = f[mtu]
            .rsplit_once('(')
            .map(|(_, l)| l.trim_end_matches(')'));
        let amb = tz.to_ambiguous_timestamp(a);
        let ambiguous = amb.is_ambiguous();
        let start = if ambiguous {
            // summer time the first time (or labelled CEST), winter time the second
            let later = label == Some("CET") || (label != Some("CEST") && seen.contains(&a));
            if later { amb.later() } else { amb.earlier() }
        } else {
            amb.unambiguous()
        }
        .map_err(|e| err(row, &header[mtu], format!("`{}`: {e}", f[mtu])))?;
        if ambiguous {
            seen.push(a);
        }
        let value: f64 = match f[price].as_str() {
            "" | "-" | "n/e" | "N/A" => {
                return Err(err(row, &field, format!("no value (`{}`)", f[price])));
            }
            v => v
                .parse()
                .ok()
                .filter(|x: &f64| x.is_finite())
                .ok_or_else(|| err(row, &field, format!("`{v}` is not a number")))?,
        };
        let secs_in_hour = start.as_second().rem_euclid(3600);
        let hour_start = Timestamp::from_second(start.as_second() - secs_in_hour)
            .map_err(|e| err(row, &header[mtu], e.to_string()))?;
        let length = (b.duration_since(a)).as_secs() / 60;
        if length != 60 && length != 15 {
            return Err(err(
                row,
                &header[mtu],
                format!("an interval of {length} minutes (60 or 15 accepted)"),
            ));
        }
        match index.get(&hour_start.as_second()).map(|&k| &mut hours[k]) {
            Some(h) if length == 15 && h.4 == 15 => {
                h.1 += value;
                h.2 += 1;
            }
            Some(h) => {
                return Err(err(
                    row,
                    &header[mtu],
                    format!("`{}` again (first at row {})", f[mtu], h.3),
                ));
            }
            None => {
                index.insert(hour_start.as_second(), hours.len());
                hours.push((hour_start, value, 1, row, length));
            }
        }
    }
    let mut values = Vec::new();
    for (start, sum, n, row, length) in hours {
        if length == 15 && n != 4 {
            return Err(err(
                row,
                &header[mtu],
                format!("{n} of the hour's 4 quarters given"),
            ));
        }
        values.push(HourValue {
            start,
            value: sum / f64::from(n),
            row,
        });
    }
    Ok(Series {
        source_name: NAME,
        field,
        time_zone: tz,
        values,
    })
}

/// One EV charging session of the ACN-Data schema.
#[derive(Debug, Clone, PartialEq)]
pub struct Session {
    /// `sessionID`.
    pub session_id: String,
    /// `stationID`.
    pub station_id: String,
    /// `connectionTime`.
    pub connection: Timestamp,
    /// `disconnectTime`.
    pub disconnect: Timestamp,
    /// `doneChargingTime` (null when the EV never finished).
    pub done_charging: Option<Timestamp>,
    /// `kWhDelivered`.
    pub kwh_delivered: f64,
    /// The last `userInputs` entry's `kWhRequested`, when the driver gave one.
    pub kwh_requested: Option<f64>,
    /// `timezone`: the site's (IANA name).
    pub time_zone: TimeZone,
}

/// The fields of an ACN-Data session.
pub const ACN_FIELDS: [&str; 13] = [
    "_id",
    "clusterID",
    "connectionTime",
    "disconnectTime",
    "doneChargingTime",
    "kWhDelivered",
    "sessionID",
    "siteID",
    "spaceID",
    "stationID",
    "timezone",
    "userID",
    "userInputs",
];

/// The ACN-Data reader's name in its errors.
const ACN: &str = "ACN-Data sessions";

/// ACN-Data sessions (the `sessions` API's JSON: `{"_items": [...], "_meta": …, "_links": …}`,
/// or the bare list): times in RFC 2822 (`Wed, 02 Jan 2019 14:57:25 GMT`). The row of an error
/// is the session's index in `_items` (from 0). Checked: known fields only, the times in
/// order (connection < disconnect, the end of charging between them), `kWhDelivered` finite
/// and ≥ 0, `timezone` a known IANA zone.
pub fn read_acn_sessions(text: &str) -> Result<Vec<Session>, Error> {
    let err = |row, field: &str, reason| data_err(ACN, row, field, reason);
    let v: Value = serde_json::from_str(text).map_err(|e| err(0, "JSON", e.to_string()))?;
    let items = match &v {
        Value::Array(a) => a,
        Value::Object(o) => {
            if let Some(k) = o
                .keys()
                .find(|k| !["_items", "_meta", "_links"].contains(&k.as_str()))
            {
                return Err(err(
                    0,
                    k,
                    "unknown key (known: _items, _meta, _links)".into(),
                ));
            }
            o.get("_items")
                .and_then(Value::as_array)
                .ok_or_else(|| err(0, "_items", "missing or not a list".into()))?
        }
        _ => return Err(err(0, "JSON", "neither a list nor an object".into())),
    };
    let mut out = Vec::with_capacity(items.len());
    for (row, item) in items.iter().enumerate() {
        let o = item
            .as_object()
            .ok_or_else(|| err(row, "session", "not an object".into()))?;
        if let Some(k) = o.keys().find(|k| !ACN_FIELDS.contains(&k.as_str())) {
            return Err(err(row, k, "unknown field".into()));
        }
        let text_of = |k: &str| -> Result<Option<&str>, Error> {
            match o.get(k) {
                None | Some(Value::Null) => Ok(None),
                Some(Value::String(s)) => Ok(Some(s)),
                Some(x) => Err(err(row, k, format!("{x} is not a string"))),
            }
        };
        let time = |k: &str| -> Result<Option<Timestamp>, Error> {
            text_of(k)?
                .map(|s| {
                    jiff::fmt::rfc2822::parse(s)
                        .map(|z| z.timestamp())
                        .map_err(|e| err(row, k, format!("`{s}`: {e}")))
                })
                .transpose()
        };
        let need = |k: &str| err(row, k, "missing".into());
        let connection = time("connectionTime")?.ok_or_else(|| need("connectionTime"))?;
        let disconnect = time("disconnectTime")?.ok_or_else(|| need("disconnectTime"))?;
        let done_charging = time("doneChargingTime")?;
        if disconnect <= connection {
            return Err(err(
                row,
                "disconnectTime",
                format!("{disconnect} is not after connectionTime {connection}"),
            ));
        }
        if let Some(d) = done_charging
            && !(connection..=disconnect).contains(&d)
        {
            return Err(err(
                row,
                "doneChargingTime",
                format!("{d} is outside the connection {connection} - {disconnect}"),
            ));
        }
        let kwh_delivered = o
            .get("kWhDelivered")
            .and_then(Value::as_f64)
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| {
                err(
                    row,
                    "kWhDelivered",
                    format!("{:?} is not a number >= 0", o.get("kWhDelivered")),
                )
            })?;
        let zone = text_of("timezone")?.ok_or_else(|| need("timezone"))?;
        let time_zone =
            TimeZone::get(zone).map_err(|e| err(row, "timezone", format!("`{zone}`: {e}")))?;
        let kwh_requested = match o.get("userInputs") {
            Some(Value::Array(a)) => a
                .last()
                .and_then(|u| u.get("kWhRequested"))
                .and_then(Value::as_f64),
            None | Some(Value::Null) => None,
            Some(x) => return Err(err(row, "userInputs", format!("{x} is not a list"))),
        };
        out.push(Session {
            session_id: text_of("sessionID")?
                .ok_or_else(|| need("sessionID"))?
                .to_string(),
            station_id: text_of("stationID")?.unwrap_or_default().to_string(),
            connection,
            disconnect,
            done_charging,
            kwh_delivered,
            kwh_requested,
            time_zone,
        });
    }
    Ok(out)
}

/// The sessions charging during `hour` of the local `date` (each in its site's time zone), as
/// private EVs: the session's energy as the battery (`battery_kwh = kWhDelivered`), its mean
/// power from connection to the end of charging (`doneChargingTime`, else `disconnectTime`)
/// as `charge_kw`, and the energy it had by the hour's start as `soc`; an EV connected during
/// the hour is counted from the hour's start. Classes and bill reductions follow the
/// template's `private_evs.sample` mix (its seed), as the sampler assigns them.
pub fn private_evs_at(
    sessions: &[Session],
    date: Date,
    hour: usize,
    mix: &crate::scenario::PrivateSample,
) -> Result<Vec<PrivateEv>, Error> {
    if hour >= HOURS {
        return Err(Error::Hour { hour, hours: HOURS });
    }
    let mut evs = Vec::new();
    for (row, s) in sessions.iter().enumerate() {
        if s.kwh_delivered <= 0.0 {
            continue;
        }
        let h0 = date
            .at(hour as i8, 0, 0, 0)
            .to_zoned_datetime(s.time_zone.clone())
            .map_err(|e| data_err(ACN, row, "timezone", e.to_string()))?
            .timestamp();
        let h1 = h0 + SignedDuration::from_hours(1);
        let end = s.done_charging.unwrap_or(s.disconnect);
        if !(s.connection < h1 && end > h0) {
            continue;
        }
        let hours = end.duration_since(s.connection).as_secs_f64() / 3600.0;
        if hours <= 0.0 {
            continue;
        }
        let kw = s.kwh_delivered / hours;
        let before = (h0.duration_since(s.connection).as_secs_f64() / 3600.0).max(0.0) * kw;
        evs.push(PrivateEv {
            battery_kwh: s.kwh_delivered,
            soc: (before / s.kwh_delivered).clamp(0.0, 1.0),
            charge_kw: kw,
            class: 2,
            bill_reduction: 0.0,
        });
    }
    let mut g = core_math::rng::Normal::new(mix.seed);
    let labels = crate::scenario::class_labels(mix, evs.len(), &mut g);
    for (ev, (class, b)) in evs.iter_mut().zip(labels) {
        ev.class = class;
        ev.bill_reduction = b;
    }
    Ok(evs)
}

/// What [`build`] takes: a template scenario and the data that replace its assumptions.
#[derive(Debug, Clone, Copy)]
pub struct Import<'a> {
    /// The scenario whose generators, fleet and retail price are kept.
    pub template: &'a Scenario,
    /// The local day the data are read for.
    pub date: Date,
    /// The hour a one-hour solve uses.
    pub hour: usize,
    /// Hourly prices: they become the hourly bid of the generator `marginal`.
    pub prices: Option<&'a Series>,
    /// Which generator takes the prices as its bid (default: the template's last).
    pub marginal: Option<&'a str>,
    /// Hourly load: its shape becomes `other_load_mw`, scaled to `peak_mw`.
    pub load: Option<&'a Series>,
    /// The scaled load's peak, MW (default: the template's peak other load).
    pub peak_mw: Option<f64>,
    /// Charging sessions: those charging at `hour` replace the template's private EVs.
    pub sessions: Option<&'a [Session]>,
}

/// The template with its assumptions replaced by data, validated: the prices as the marginal
/// generator's hourly bids (so that, where that unit is marginal, the price without demand
/// response is the market's: the construction of the shipped cases' wind bids), the load's
/// shape scaled to the market's size (a regional load in GW does not fit a 140 MW merit order;
/// its shape over the day is what the data carry), the sessions charging at `hour` as the
/// private EVs.
pub fn build(i: &Import) -> Result<Scenario, Error> {
    let mut s = i.template.clone();
    s.name = format!("{}-{}", s.name, i.date);
    if i.hour >= HOURS {
        return Err(Error::Hour {
            hour: i.hour,
            hours: HOURS,
        });
    }
    s.hour = i.hour;
    if let Some(p) = i.prices {
        let day = p.day(i.date)?;
        let k = match i.marginal {
            Some(name) => s
                .generators
                .iter()
                .position(|g| g.name == name)
                .ok_or_else(|| Error::Scenario(format!("no generator `{name}` in the template")))?,
            None => s.generators.len() - 1,
        };
        s.generators[k].bid = Hourly::PerHour(day.to_vec());
    }
    if let Some(l) = i.load {
        let day = l.day(i.date)?;
        let top = day.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if top <= 0.0 {
            return Err(data_err(
                l.source_name,
                1,
                &l.field,
                format!("the load of {} is never > 0", i.date),
            ));
        }
        let peak = match i.peak_mw {
            Some(p) => {
                crate::error::positive("peak_mw", p)?;
                p
            }
            None => s.other_load_mw.peak(),
        };
        s.other_load_mw = Hourly::PerHour(day.iter().map(|v| v / top * peak).collect());
    }
    if let Some(sessions) = i.sessions {
        let mix = s.private_evs.sample.clone().ok_or_else(|| {
            Error::Scenario(
                "the template has no private_evs.sample: its class mix assigns the sessions' \
                 classes"
                    .into(),
            )
        })?;
        s.private_evs = PrivateFleet {
            sample: None,
            list: private_evs_at(sessions, i.date, i.hour, &mix)?,
        };
    }
    s.validate()?;
    Ok(s)
}
