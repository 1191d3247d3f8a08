//! fire-wsn: the paper reports no numbers (a laboratory demonstration), so the reproduction
//! measures what its users need: time to alarm, nuisance alarms from butter lamps, supervision,
//! and the whole chain on loopback, for the paper's thresholds beside our rules.
use std::fmt::Write as _;
use std::path::Path;

use fire_wsn::demo::{self, DemoOptions, virtual_run};
use fire_wsn::detect::{Class, Engine, Event, Kind, Method, Rules, Thresholds};
use fire_wsn::sim::{Coordinator, ScenarioKind};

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
    demo::virtual_world(kind, origin, seed, method).map_err(|e| e.to_string())
}

fn stats(v: &[f64]) -> String {
    if v.is_empty() {
        return "never".into();
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    format!(
        "{:.1} / {:.1} / {:.1}",
        s[0],
        s[s.len() / 2],
        s[s.len() - 1]
    )
}

fn alarms(ev: &[Event]) -> usize {
    ev.iter().filter(|e| e.class == Class::Alarm).count()
}

/// Runs the experiments and returns the Markdown report.
pub fn run(out: &Path) -> Result<String, String> {
    let paper = Method::Paper(Thresholds::default());
    let ours = Method::Improved(Rules::default());
    let mut md = String::from("# fire-wsn: reproduction\n\n");
    md.push_str(
        "Written by `cargo xtask reproduce fire-wsn`. The paper's evaluation is a laboratory \
         demonstration without figures (sec. 5: the app shows the readings, alarms when a \
         parameter passes its threshold, and the speaker follows the button), so there is no \
         table to match; these are the measurements its users need, on the simulated default \
         building (`Building::monastery()`: 19 nodes, depth 3, butter lamps at 5 nodes, murals \
         at 8) polled every 2 s. The paper's method is `Method::Paper` (thresholds T 57 °C, \
         CO 50 ppm, smoke 5 %/m, flame 100); ours is `Method::Improved` (docs/fire-wsn.md).\n\n",
    );

    // A: time to alarm
    md.push_str(
        "## Time to the first alarm at the fire's node\n\nVirtual time (detection only, no \
         network), 4 origins (a shelf, the lamp altar, a mural, the deepest node) × 5 noise \
         seeds. Seconds after ignition, min / median / max; for ours also after the moment the \
         fire became detectable (the noise-free values meet a rule). A nuisance alarm that latched \
         before ignition (the paper's flame threshold at the lamp altar) is not counted as the \
         fire's alarm: the time is to the first alarm raised after ignition.\n\n\
         | fire | paper: after ignition (s) | ours: after ignition (s) | ours: after detectable (s) |\n|---|---|---|---|\n",
    );
    for kind in [ScenarioKind::Flaming, ScenarioKind::Smouldering] {
        let mut p = Vec::new();
        let mut o = Vec::new();
        let mut od = Vec::new();
        let mut before = [0usize; 2];
        for origin in ORIGINS {
            for seed in SEEDS {
                for (m, (method, sink)) in [(paper, &mut p), (ours, &mut o)].into_iter().enumerate()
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
        writeln!(
            md,
            "| {} | {} ({} of 20 alarmed; {} with a nuisance alarm before ignition) | {} ({} of 20; {} before) | {} |",
            kind.name(),
            stats(&p),
            p.len(),
            before[0],
            stats(&o),
            o.len(),
            before[1],
            stats(&od)
        )
        .ok();
    }

    // B: nuisance
    md.push_str(
        "\n## Nuisance alarms in 24 simulated hours\n\nEvery node, 2 s polls (43,200 polls × 19 \
         nodes), seed 3.\n\n| scenario | paper: alarms | paper: nodes alarmed | ours: alarms | ours: pre-alarms |\n|---|---|---|---|---|\n",
    );
    for kind in [ScenarioKind::Normal, ScenarioKind::ButterLamps] {
        let (mut c, mut e) = world(kind, None, 3, paper)?;
        let pe = virtual_run(&mut c, &mut e, 0.0, 86_400.0, 2.0);
        let nodes: std::collections::HashSet<Option<u16>> = pe
            .iter()
            .filter(|x| x.class == Class::Alarm)
            .map(|x| x.node)
            .collect();
        let (mut c, mut e) = world(kind, None, 3, ours)?;
        let oe = virtual_run(&mut c, &mut e, 0.0, 86_400.0, 2.0);
        writeln!(
            md,
            "| {} | {} | {} | {} | {} |",
            kind.name(),
            alarms(&pe),
            nodes.len(),
            alarms(&oe),
            oe.iter().filter(|x| x.class == Class::PreAlarm).count()
        )
        .ok();
    }
    md.push_str(
        "\nThe paper's alarms are one per (node, parameter) and latch until reset, so the count \
         is the number of distinct alarms an operator would have to clear, not the number of \
         threshold crossings.\n",
    );

    // C: supervision
    md.push_str(
        "\n## Supervision (ours; the paper has none)\n\n| scenario | trouble | nodes | seconds after the fault |\n|---|---|---|---|\n",
    );
    for (kind, k) in [
        (ScenarioKind::NodeDeath, Kind::NodeLost),
        (ScenarioKind::LinkLoss, Kind::NodeLost),
        (ScenarioKind::SensorFault, Kind::SensorFault),
    ] {
        let (mut c, mut e) = world(kind, None, 1, ours)?;
        let s = c.environment().scenario;
        let ev = virtual_run(&mut c, &mut e, 0.0, 600.0, 2.0);
        let t: Vec<&Event> = ev.iter().filter(|x| x.kind == k).collect();
        let after: Vec<f64> = t.iter().map(|x| x.raised_at - s.start_s).collect();
        writeln!(
            md,
            "| {} | {} | {} | {} |",
            kind.name(),
            k.name(),
            t.len(),
            stats(&after)
        )
        .ok();
    }

    // D: end to end
    md.push_str(
        "\n## The whole chain on loopback\n\n`fire-wsn demo --scenario NAME --duration 600 \
         --speed 100`: the coordinator behind an in-process serial link (8 bytes of line noise \
         before every answer), the gateway's spool, TCP, the server's SQLite; simulated clock at \
         100× real time, so 1 ms of real transport is 0.1 simulated s.\n\n\
         | scenario | first alarm at the origin | latency from detectable (s) | troubles | readings produced / acknowledged / stored |\n|---|---|---|---|---|\n",
    );
    let rt = tokio_runtime()?;
    for kind in ScenarioKind::ALL {
        let mut o = DemoOptions::new(kind);
        o.duration_s = 600.0;
        o.speed = 100.0;
        o.garbage = 8;
        let r = rt.block_on(demo::run(o)).map_err(|e| e.to_string())?;
        let first = r.alarms.iter().find(|a| a.node == Some(r.origin));
        let troubles: Vec<String> = r
            .troubles
            .iter()
            .map(|t| {
                format!(
                    "{} @{} +{:.0} s",
                    t.kind,
                    t.node.map_or("-".into(), |n| n.to_string()),
                    t.after_start_s
                )
            })
            .collect();
        writeln!(
            md,
            "| {} | {} | {} | {} | {} / {} / {} |",
            kind.name(),
            first.map_or("none".into(), |a| a.kind.clone()),
            first
                .and_then(|a| a.latency_s)
                .map_or("-".into(), |l| format!("{l:.2}")),
            if troubles.is_empty() {
                "none".into()
            } else {
                troubles.join(", ")
            },
            r.gateway.readings_produced,
            r.gateway.readings_acknowledged,
            r.readings
        )
        .ok();
    }
    std::fs::write(out.join("fire-wsn.md"), &md).map_err(|e| e.to_string())?;
    Ok(md)
}

fn tokio_runtime() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())
}
