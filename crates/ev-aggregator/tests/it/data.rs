//! The data readers on the shipped samples (`testdata/ev-aggregator/formats/`) and on the
//! bad inputs the issue names: missing and duplicated hours, daylight-saving days, unknown
//! columns; then a scenario built from them end to end.
use ev_aggregator::Error;
use ev_aggregator::bilevel::{HourProblem, Method};
use ev_aggregator::data::{
    Import, build, private_evs_at, read_acn_sessions, read_entsoe_prices, read_pjm_lmp,
    read_pjm_load,
};
use ev_aggregator::scenario::Scenario;
use jiff::civil::date;

fn sample(name: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../testdata/ev-aggregator/formats")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn case3() -> Scenario {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/case3.toml");
    Scenario::from_path(&p).unwrap()
}

/// The row and field of a data error, and its message.
fn where_(e: Error) -> (usize, String, String) {
    let msg = e.to_string();
    match e {
        Error::Data { row, field, .. } => (row, field, msg),
        other => panic!("not a data error: {other}"),
    }
}

/// The file's value for `pnode` at EPT hour `h` of 2019-06-03, found by plain string search
/// (independent of the reader): the current row's `total_lmp_da`.
fn lmp_by_hand(text: &str, pnode: &str, h: u32) -> f64 {
    let hour12 = if h.is_multiple_of(12) { 12 } else { h % 12 };
    let ampm = if h < 12 { "AM" } else { "PM" };
    let ept = format!(",6/3/2019 {hour12}:00:00 {ampm},");
    let line = text
        .lines()
        .find(|l| l.contains(&ept) && l.contains(&format!(",{pnode},")) && l.contains(",True,"))
        .unwrap();
    line.split(',').nth(9).unwrap().parse().unwrap()
}

#[test]
fn pjm_lmps_by_node_with_superseded_rows_skipped() {
    let text = sample("pjm_da_hrl_lmps.csv");
    let s = read_pjm_lmp(&text, Some("PSEG")).unwrap();
    assert_eq!(s.values.len(), 24, "the superseded row is skipped");
    assert_eq!(s.field, "total_lmp_da");
    let day = s.day(date(2019, 6, 3)).unwrap();
    for h in [0, 7, 18, 23] {
        assert_eq!(day[h], lmp_by_hand(&text, "PSEG", h as u32), "hour {h}");
    }
    let hub = read_pjm_lmp(&text, Some("WESTERN HUB")).unwrap();
    assert_ne!(hub.day(date(2019, 6, 3)).unwrap(), day);
    // two nodes and none named; a node not in the file
    let (row, field, msg) = where_(read_pjm_lmp(&text, None).unwrap_err());
    assert!(
        row == 1 && field == "pnode_name" && msg.contains("WESTERN HUB"),
        "{msg}"
    );
    let (_, _, msg) = where_(read_pjm_lmp(&text, Some("AEP")).unwrap_err());
    assert!(msg.contains("`AEP` is not in the file"), "{msg}");
    // another day is not in the file: hour 0 is missing
    let (_, _, msg) = where_(s.day(date(2019, 6, 4)).unwrap_err());
    assert!(msg.contains("no value for hour 0 of 2019-06-04"), "{msg}");
}

#[test]
fn pjm_bad_files_name_the_row_and_field() {
    let text = sample("pjm_da_hrl_lmps.csv");
    let lines: Vec<&str> = text.lines().collect();
    let pseg = |keep: &dyn Fn(usize, &str) -> bool| {
        let t: Vec<&str> = lines
            .iter()
            .enumerate()
            .filter(|(i, l)| keep(*i, l))
            .map(|(_, l)| *l)
            .collect();
        t.join("\n")
    };
    // hour 5 removed (file line 7): the gap shows at the next hour's row, now line 7
    let t = pseg(&|i, _| i != 6);
    let (row, field, msg) = where_(
        read_pjm_lmp(&t, Some("PSEG"))
            .unwrap()
            .day(date(2019, 6, 3))
            .unwrap_err(),
    );
    assert!(
        row == 7 && field == "total_lmp_da" && msg.contains("hour 5"),
        "{msg}"
    );
    // hour 3 twice (line 5 repeated after line 5)
    let mut dup: Vec<&str> = lines.clone();
    dup.insert(5, lines[4]);
    let (row, _, msg) = where_(
        read_pjm_lmp(&dup.join("\n"), Some("PSEG"))
            .unwrap()
            .day(date(2019, 6, 3))
            .unwrap_err(),
    );
    assert!(
        row == 6 && msg.contains("hour 3") && msg.contains("row 5"),
        "{msg}"
    );
    // an unknown column
    let t = text.replacen("version_nbr", "version_number", 1);
    let (row, field, msg) = where_(read_pjm_lmp(&t, Some("PSEG")).unwrap_err());
    assert!(
        row == 1 && field == "version_number" && msg.contains("unknown column"),
        "{msg}"
    );
    // the EPT column disagreeing with the UTC one
    let t = text.replacen("6/3/2019 12:00:00 AM", "6/3/2019 1:00:00 AM", 1);
    let (row, field, _) = where_(read_pjm_lmp(&t, Some("PSEG")).unwrap_err());
    assert!(row == 2 && field == "datetime_beginning_ept");
    // a price that is not a number; a short row
    let t = text.replacen(",22.66,", ",n/a,", 1);
    let (row, field, _) = where_(read_pjm_lmp(&t, Some("PSEG")).unwrap_err());
    assert!(row == 2 && field == "total_lmp_da");
    let t = pseg(&|i, l| if i == 3 { false } else { !l.is_empty() }) + "\n6/3/2019,x";
    let (_, field, _) = where_(read_pjm_lmp(&t, Some("PSEG")).unwrap_err());
    assert_eq!(field, "row");
}

/// 2019-11-03 in Eastern time has 25 hours (1 AM twice): the model's day cannot hold it.
#[test]
fn a_daylight_saving_day_is_refused() {
    let mut t = String::from(
        "datetime_beginning_utc,datetime_beginning_ept,nerc_region,mkt_region,zone,load_area,mw,is_verified\n",
    );
    for k in 0..25 {
        let utc = jiff::Timestamp::from_second(1_572_753_600 + 3600 * k).unwrap(); // 04:00 UTC
        let ept = utc.to_zoned_datetime(jiff::tz::TimeZone::get("America/New_York").unwrap());
        let f = |d: jiff::civil::DateTime| d.strftime("%-m/%-d/%Y %-I:%M:%S %p").to_string();
        t += &format!(
            "{},{},RFC,MIDATL,PS,PS,{},TRUE\n",
            f(utc.to_zoned_datetime(jiff::tz::TimeZone::UTC).datetime()),
            f(ept.datetime()),
            5000 + k
        );
    }
    let s = read_pjm_load(&t, None).unwrap();
    assert_eq!(s.values.len(), 25);
    let (_, field, msg) = where_(s.day(date(2019, 11, 3)).unwrap_err());
    assert!(field == "mw" && msg.contains("25 hours"), "{msg}");
    // the day before is whole
    let p = read_pjm_load(&sample("pjm_hrl_load_metered.csv"), None).unwrap();
    assert!(p.day(date(2019, 6, 3)).unwrap().iter().all(|&v| v > 4000.0));
}

#[test]
fn entsoe_prices_hourly_quarters_and_the_autumn_change() {
    let text = sample("entsoe_day_ahead_prices.csv");
    let s = read_entsoe_prices(&text, "Europe/Brussels").unwrap();
    assert_eq!(
        s.values.len(),
        24 + 25,
        "the repeated 02:00 is two instants"
    );
    let day = s.day(date(2019, 6, 3)).unwrap();
    assert_eq!(day[0], 28.0);
    let (_, _, msg) = where_(s.day(date(2019, 10, 27)).unwrap_err());
    assert!(msg.contains("25 hours"), "{msg}");
    // the two 02:00 rows are an hour apart, summer time first
    let two: Vec<_> = s.values[24 + 2..24 + 4].to_vec();
    assert_eq!(two[1].start.duration_since(two[0].start).as_secs(), 3600);
    // quarters averaged into hours
    let mut q = String::from("\"MTU (CET/CEST)\",\"Area\",\"Day-ahead Price [EUR/MWh]\"\n");
    for h in 0..24 {
        for (m, p) in [(0, 10.0), (15, 20.0), (30, 30.0), (45, 40.0 + h as f64)] {
            let (h2, m2) = if m == 45 { (h + 1, 0) } else { (h, m + 15) };
            let end = if h2 == 24 {
                "04.06.2019 00:00".to_string()
            } else {
                format!("03.06.2019 {h2:02}:{m2:02}")
            };
            q += &format!("\"03.06.2019 {h:02}:{m:02} - {end}\",\"BZN|BE\",\"{p}\"\n");
        }
    }
    let d = read_entsoe_prices(&q, "Europe/Brussels")
        .unwrap()
        .day(date(2019, 6, 3))
        .unwrap();
    assert_eq!(d[0], 25.0);
    assert_eq!(d[23], (10.0 + 20.0 + 30.0 + 63.0) / 4.0);
    // a missing value, an unknown column, a bad interval, an unknown zone
    let t = text.replacen("\"28\"", "\"n/e\"", 1);
    let (row, _, msg) = where_(read_entsoe_prices(&t, "Europe/Brussels").unwrap_err());
    assert!(row == 2 && msg.contains("n/e"), "{msg}");
    let t = text.replacen("\"Day-ahead Price (EUR/MWh)\"", "\"Price\"", 1);
    let (row, field, _) = where_(read_entsoe_prices(&t, "Europe/Brussels").unwrap_err());
    assert!(row == 1 && field == "Price");
    let t = text.replacen("03.06.2019 00:00 - ", "03.06.2019 00:00 to ", 1);
    let (row, field, _) = where_(read_entsoe_prices(&t, "Europe/Brussels").unwrap_err());
    assert!(row == 2 && field == "MTU (CET/CEST)");
    assert!(read_entsoe_prices(&text, "Europe/Atlantis").is_err());
}

#[test]
fn acn_sessions_and_the_evs_charging_in_an_hour() {
    let text = sample("acn_sessions.json");
    let sessions = read_acn_sessions(&text).unwrap();
    assert_eq!(sessions.len(), 12);
    assert!(sessions[9].done_charging.is_none());
    assert_eq!(sessions[1].kwh_requested, Some(11.2));
    // at 18:00 PDT: the sessions plugged in before 19:00 whose charging ends after 18:00
    // (arrivals 16.5, 17.1, 17.6, 17.9 (never done: until unplugged at 22.9), 18.2 h)
    let mix = case3().private_evs.sample.unwrap();
    let evs = private_evs_at(&sessions, date(2019, 6, 3), 18, &mix).unwrap();
    assert_eq!(evs.len(), 5);
    // 16:30 arrival, 2.6 h of charging, 12.6 kWh: 4.846 kW, 1.5 h done by 18:00
    let e = &evs[0];
    assert!((e.charge_kw - 12.6 / 2.6).abs() < 1e-9);
    assert!((e.soc - 1.5 / 2.6).abs() < 1e-9);
    assert_eq!(e.battery_kwh, 12.6);
    // an arrival within the hour starts from nothing
    assert_eq!(evs[4].soc, 0.0);
    // classes from the template's mix (20 % class 1 of 5: one)
    assert_eq!(evs.iter().filter(|e| e.class == 1).count(), 1);
    // bad sessions
    let t = text.replacen("\"clusterID\"", "\"cluster\"", 1);
    let (row, field, _) = where_(read_acn_sessions(&t).unwrap_err());
    assert!(row == 0 && field == "cluster");
    let t = text.replacen(
        "\"disconnectTime\": \"Mon, 03 Jun 2019 23:30:00 GMT\"",
        "\"disconnectTime\": \"Mon, 03 Jun 2019 13:30:00 GMT\"",
        1,
    );
    let (row, field, _) = where_(read_acn_sessions(&t).unwrap_err());
    assert!(row == 0 && field == "disconnectTime");
    let t = text.replacen("\"kWhDelivered\": 9.3", "\"kWhDelivered\": -9.3", 1);
    let (row, field, _) = where_(read_acn_sessions(&t).unwrap_err());
    assert!(row == 1 && field == "kWhDelivered");
    let t = text.replacen("Mon, 03 Jun 2019 14:30:00 GMT", "2019-06-03 14:30", 1);
    let (_, field, _) = where_(read_acn_sessions(&t).unwrap_err());
    assert_eq!(field, "connectionTime");
}

/// Prices, load and sessions into case 3's market, then the hour solved by both methods.
#[test]
fn a_scenario_from_the_samples_end_to_end() {
    let prices = read_pjm_lmp(&sample("pjm_da_hrl_lmps.csv"), Some("PSEG")).unwrap();
    let load = read_pjm_load(&sample("pjm_hrl_load_metered.csv"), Some("PS")).unwrap();
    let sessions = read_acn_sessions(&sample("acn_sessions.json")).unwrap();
    let t = case3();
    let s = build(&Import {
        template: &t,
        date: date(2019, 6, 3),
        hour: 18,
        prices: Some(&prices),
        marginal: Some("wind"),
        load: Some(&load),
        peak_mw: Some(88.0),
        sessions: Some(&sessions),
    })
    .unwrap();
    let lmp = prices.day(date(2019, 6, 3)).unwrap();
    let wind = s.generators.iter().find(|g| g.name == "wind").unwrap();
    assert_eq!(wind.bid.at(18), lmp[18]);
    let peak = s.other_load_mw.peak();
    assert!((peak - 88.0).abs() < 1e-9);
    assert_eq!(s.private_evs.list.len(), 5);
    assert!(s.private_evs.sample.is_none());
    // the scenario round-trips through JSON as `import` writes it
    let again = Scenario::from_json(&serde_json::to_string(&s).unwrap()).unwrap();
    assert_eq!(again, s);
    let p = HourProblem::of(&s, 18).unwrap();
    let a = p.solve(Method::Enumerate).unwrap();
    let b = p.solve(Method::KktMilp).unwrap();
    assert!((a.profit_dr - b.profit_dr).abs() < 1e-6 * a.profit_dr.abs().max(1.0));
    assert!(a.profit_dr >= a.profit_no_dr);
    // a generator the template does not have
    let e = build(&Import {
        template: &t,
        date: date(2019, 6, 3),
        hour: 18,
        prices: Some(&prices),
        marginal: Some("hydro"),
        load: None,
        peak_mw: None,
        sessions: None,
    })
    .unwrap_err();
    assert!(e.to_string().contains("hydro"));
}
