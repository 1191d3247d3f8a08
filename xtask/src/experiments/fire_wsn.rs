//! fire-wsn: the paper reports no numbers (a laboratory demonstration), so the reproduction
//! measures what its users need: time to alarm, nuisance alarms from butter lamps, supervision,
//! and the whole chain on loopback, for fixed thresholds (the paper's app's method) beside our
//! rules.
use std::path::Path;

use fire_wsn::detect::{Class, Engine, Event, Kind, Method, Rules, Thresholds};
use fire_wsn::frame::Record;
use fire_wsn::sim::{Coordinator, ScenarioKind, virtual_run, virtual_world};

use crate::report::{Cell, Report, Table, group, int, noted, num, of, text};
use crate::reproduce::Scope;

const ORIGINS: [&str; 4] = [
    "scripture hall, shelf 1",
    "assembly hall, lamp altar",
    "assembly hall, west mural",
    "guest rooms, north",
];
const SEEDS: std::ops::RangeInclusive<u64> = 1..=5;

fn world(
    kind: ScenarioKind,
    origin: Option<&str>,
    seed: u64,
    method: Method,
) -> Result<(Coordinator, Engine), String> {
    virtual_world(kind, origin, seed, method).map_err(|e| e.to_string())
}

/// min / median / max, or "never".
fn stats(v: &[f64]) -> Cell {
    if v.is_empty() {
        return text("never");
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    group([s[0], s[s.len() / 2], s[s.len() - 1]].map(|x| num(x, 1)))
}

fn alarms(ev: &[Event]) -> usize {
    ev.iter().filter(|e| e.class == Class::Alarm).count()
}

/// The commissioning day: its seed (no fire run and no scored day uses it), the margin over
/// its highest readings, and the sampling period. Fixed before any fire was scored with the
/// commissioned thresholds.
const COMMISSIONING_SEED: u64 = 11;
const COMMISSIONING_MARGIN: f64 = 1.2;
const COMMISSIONING_EVERY_S: f64 = 10.0;

/// Every node's readings through a simulated day of butter lamps and offerings (what an
/// installer logs before setting fixed thresholds).
fn commissioning_log() -> Result<Vec<Record>, String> {
    let (mut c, _) = world(
        ScenarioKind::ButterLamps,
        None,
        COMMISSIONING_SEED,
        Method::default(),
    )?;
    let n = c.environment().building.nodes.len();
    let mut log = Vec::new();
    let mut t = 0.0;
    while t < 86_400.0 {
        for i in 0..n {
            log.push(c.sample(i, t));
        }
        t += COMMISSIONING_EVERY_S;
    }
    Ok(log)
}

/// Runs the experiments.
pub fn run(_out: &Path, scope: Scope) -> Result<Report, String> {
    let defaults = Thresholds::default();
    let th = defaults
        .commissioned(&commissioning_log()?, COMMISSIONING_MARGIN)
        .map_err(|e| e.to_string())?;
    let fixed = Method::Fixed(th);
    let ours = Method::Improved(Rules::default());
    let mut r = Report::new("fire-wsn", "fire-wsn: reproduction");
    r.text(
        "Written by `cargo xtask reproduce fire-wsn`. The paper's evaluation is a laboratory \
         demonstration without figures (sec. 5: the app shows the readings, alarms when a \
         parameter passes its threshold, and the speaker follows the button), so there is no \
         table to match; these are the measurements its users need, on the simulated default \
         building (`Building::monastery()`: 19 nodes, depth 3, butter lamps at 5 nodes, murals \
         at 8) polled every 2 s. Ours is `Method::Improved` (docs/fire-wsn.md).",
    );
    r.text(format!(
        "The paper prints no thresholds, so its method is scored as **fixed thresholds** \
         (`Method::Fixed`) set as a careful installer would: the defaults from the standards \
         (T 57 °C, EN 54-5 class A1; smoke 5 %/m, point smoke detectors' response range; CO \
         50 ppm, EN 50291's lowest level; flame 100, no source), each raised to {m} × the \
         highest reading of a commissioning day where that is higher (`Thresholds::commissioned`: \
         24 simulated hours of butter lamps and offerings, seed {seed}, every node every {every} \
         s; rule and seed fixed before any fire was scored with them): T {t:.1} °C, CO {co:.1} \
         ppm, smoke {sm:.2} %/m, flame {fl:.0}{beyond}. The defaults alone alarm on the lamps \
         (the nuisance table).",
        m = COMMISSIONING_MARGIN,
        seed = COMMISSIONING_SEED,
        every = COMMISSIONING_EVERY_S,
        t = th.temperature_c,
        co = th.co_ppm,
        sm = th.smoke_pct_m,
        fl = th.flame,
        beyond = if th.flame > 254.0 {
            " (above the sensor's 254: one site-wide flame threshold that ignores the lamps \
             can never fire, so these fixed thresholds find a fire by heat, smoke or CO only)"
        } else {
            ""
        },
    ));
    time_to_alarm(&mut r, fixed, ours)?;
    nuisance(&mut r, Method::Fixed(defaults), fixed, ours)?;
    supervision(&mut r, ours)?;
    // D: end to end
    r.heading("The whole chain on loopback");
    if scope.full {
        loopback(&mut r)?;
    } else {
        r.text(
            "`fire-wsn demo` per scenario (the coordinator behind a serial link with line noise, the \
             gateway's spool, TCP, the server's SQLite) runs with `cargo xtask reproduce --full fire-wsn`; \
             this run leaves it out (it builds the server).",
        );
    }
    Ok(r)
}

/// Time to the first alarm at the fire's node, fixed thresholds against ours.
fn time_to_alarm(r: &mut Report, fixed: Method, ours: Method) -> Result<(), String> {
    // A: time to alarm
    r.heading("Time to the first alarm at the fire's node");
    r.text(
        "Virtual time (detection only, no \
         network), 4 origins (a shelf, the lamp altar, a mural, the deepest node) × 5 noise \
         seeds. Seconds after ignition, min / median / max; for ours also after the moment the \
         fire became detectable (the noise-free values meet a rule). A nuisance alarm that latched \
         before ignition is not counted as the fire's alarm: the time is to the first alarm \
         raised after ignition.",
    );
    let mut t = Table::new(
        "time-to-alarm",
        [
            "fire",
            "fixed: after ignition (s)",
            "fixed: alarmed",
            "fixed: nuisance alarm before ignition",
            "ours: after ignition (s)",
            "ours: alarmed",
            "ours: nuisance alarm before ignition",
            "ours: after detectable (s)",
        ],
    );
    let runs = ORIGINS.len() * SEEDS.count();
    for kind in [ScenarioKind::Flaming, ScenarioKind::Smouldering] {
        let mut p = Vec::new();
        let mut o = Vec::new();
        let mut od = Vec::new();
        let mut before = [0usize; 2];
        for origin in ORIGINS {
            for seed in SEEDS {
                for (m, (method, sink)) in [(fixed, &mut p), (ours, &mut o)].into_iter().enumerate()
                {
                    let (mut c, mut e) = world(kind, Some(origin), seed, method)?;
                    let s = c.environment().scenario;
                    let ev = virtual_run(&mut c, &mut e, 0.0, s.start_s + 900.0, 2.0);
                    let at_origin =
                        |x: &&Event| x.class == Class::Alarm && x.node == Some(s.origin);
                    if ev.iter().filter(at_origin).any(|x| x.raised_at < s.start_s) {
                        before[m] += 1;
                    }
                    if let Some(a) = ev
                        .iter()
                        .filter(at_origin)
                        .find(|x| x.raised_at >= s.start_s)
                    {
                        sink.push(a.raised_at - s.start_s);
                        if matches!(method, Method::Improved(_)) {
                            let d = c
                                .environment()
                                .detectable_at(&Rules::default())
                                .ok_or("a fire that never becomes detectable")?;
                            od.push(a.raised_at - d);
                        }
                    }
                }
            }
        }
        t.row([
            text(kind.name()),
            stats(&p),
            of(p.len(), runs),
            of(before[0], runs),
            stats(&o),
            of(o.len(), runs),
            of(before[1], runs),
            stats(&od),
        ]);
    }
    r.table(t);
    Ok(())
}

/// Nuisance alarms in a simulated day, with and without butter lamps.
fn nuisance(r: &mut Report, defaults: Method, fixed: Method, ours: Method) -> Result<(), String> {
    // B: nuisance
    r.heading("Nuisance alarms in 24 simulated hours");
    r.text("Every node, 2 s polls (43,200 polls × 19 nodes), seed 3.");
    let mut t = Table::new(
        "nuisance",
        [
            "scenario",
            "fixed, defaults: alarms",
            "fixed, defaults: nodes alarmed",
            "fixed, commissioned: alarms",
            "fixed, commissioned: nodes alarmed",
            "ours: alarms",
            "ours: pre-alarms",
        ],
    );
    for kind in [ScenarioKind::Normal, ScenarioKind::ButterLamps] {
        let mut row = vec![text(kind.name())];
        for method in [defaults, fixed] {
            let (mut c, mut e) = world(kind, None, 3, method)?;
            let ev = virtual_run(&mut c, &mut e, 0.0, 86_400.0, 2.0);
            let nodes: std::collections::HashSet<Option<u16>> = ev
                .iter()
                .filter(|x| x.class == Class::Alarm)
                .map(|x| x.node)
                .collect();
            row.push(int(alarms(&ev)));
            row.push(int(nodes.len()));
        }
        let (mut c, mut e) = world(kind, None, 3, ours)?;
        let oe = virtual_run(&mut c, &mut e, 0.0, 86_400.0, 2.0);
        row.push(int(alarms(&oe)));
        row.push(int(oe
            .iter()
            .filter(|x| x.class == Class::PreAlarm)
            .count()));
        t.row(row);
    }
    r.table(t);
    r.text(
        "Fixed thresholds' alarms are one per (node, parameter) and latch until reset, so the \
         count is the number of distinct alarms an operator would have to clear, not the number \
         of threshold crossings.",
    );
    Ok(())
}

/// Supervision: how soon a dead node, a cut link and a failed sensor are troubles.
fn supervision(r: &mut Report, ours: Method) -> Result<(), String> {
    // C: supervision
    r.heading("Supervision (ours; the paper has none)");
    let mut t = Table::new(
        "supervision",
        ["scenario", "trouble", "nodes", "seconds after the fault"],
    );
    for (kind, k) in [
        (ScenarioKind::NodeDeath, Kind::NodeLost),
        (ScenarioKind::LinkLoss, Kind::NodeLost),
        (ScenarioKind::SensorFault, Kind::SensorFault),
    ] {
        let (mut c, mut e) = world(kind, None, 1, ours)?;
        let s = c.environment().scenario;
        let ev = virtual_run(&mut c, &mut e, 0.0, 600.0, 2.0);
        let troubles: Vec<&Event> = ev.iter().filter(|x| x.kind == k).collect();
        let after: Vec<f64> = troubles.iter().map(|x| x.raised_at - s.start_s).collect();
        t.row([
            text(kind.name()),
            text(k.name()),
            int(troubles.len()),
            stats(&after),
        ]);
    }
    r.table(t);
    Ok(())
}

/// The demo of every scenario through the `fire-wsn` tool (`--full`): the server, gateway and
/// SQLite stay out of xtask's own build.
fn loopback(r: &mut Report) -> Result<(), String> {
    use crate::util::{cargo, json_output, run_cmd, target_dir};
    r.text(
        "`fire-wsn demo --scenario NAME --duration 600 --speed 100 --garbage 8 --json`: the \
         coordinator behind an in-process serial link (8 bytes of line noise before every answer), \
         the gateway's spool, TCP, the server's SQLite; simulated clock at 100× real time, so 1 ms \
         of real transport is 0.1 simulated s.",
    );
    run_cmd(cargo().args(["build", "-p", "fire-wsn", "--bin", "fire-wsn"]))?;
    let exe = target_dir().join("debug/fire-wsn");
    let mut t = Table::new(
        "loopback",
        [
            "scenario",
            "first alarm at the origin",
            "latency from detectable (s)",
            "troubles",
            "readings produced / acknowledged / stored",
        ],
    );
    for kind in ScenarioKind::ALL {
        let mut demo = std::process::Command::new(&exe);
        demo.args(["demo", "--scenario", kind.name(), "--duration", "600"])
            .args(["--speed", "100", "--garbage", "8", "--json"]);
        let d = json_output(
            &demo,
            &format!("fire-wsn demo --scenario {}", kind.name()),
            std::time::Duration::from_secs(300),
        )?;
        let origin = d["origin"].as_u64();
        let first = d["alarms"]
            .as_array()
            .and_then(|a| a.iter().find(|a| a["node"].as_u64() == origin));
        let troubles: Vec<Cell> = d["troubles"]
            .as_array()
            .map(|v| {
                v.iter()
                    .map(|t| {
                        noted(
                            num(t["after_start_s"].as_f64().unwrap_or(f64::NAN), 0),
                            format!(
                                "{} at node {}",
                                t["kind"].as_str().unwrap_or("?"),
                                t["node"].as_u64().map_or("-".into(), |n| n.to_string())
                            ),
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        let count = |v: &serde_json::Value| int(v.as_u64().unwrap_or(0) as usize);
        t.row([
            text(kind.name()),
            first.map_or(text("none"), |a| text(a["kind"].as_str().unwrap_or("?"))),
            first
                .and_then(|a| a["latency_s"].as_f64())
                .map_or(Cell::Missing, |l| num(l, 2)),
            if troubles.is_empty() {
                text("none")
            } else {
                Cell::Group(troubles)
            },
            group([
                count(&d["gateway"]["readings_produced"]),
                count(&d["gateway"]["readings_acknowledged"]),
                count(&d["readings"]),
            ]),
        ]);
    }
    r.table(t);
    r.text("A trouble is shown as the seconds after the fault's start (kind at node).");
    Ok(())
}
