//! The reliability requirements: alarm latency, no nuisance alarms from the lamps,
//! supervision, crash recovery without loss, tokens, and isolation of bad connections.
use std::time::Duration;

use fire_wsn::client::Client;
use fire_wsn::demo::{self, DemoOptions};
use fire_wsn::detect::{Class, Engine, EngineConfig, Event, Kind, Method, Rules, Thresholds};
use fire_wsn::frame::{Agent, BROADCAST, Frame};
use fire_wsn::proto::{Command, Down, Up};
use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
use fire_wsn::store::Store;
use tokio::io::AsyncWriteExt;

use crate::site::{self, OPERATOR, Site, VIEWER, rt, wait_for};

fn run_virtual(c: &mut Coordinator, e: &mut Engine, from: f64, to: f64) -> Vec<Event> {
    fire_wsn::sim::virtual_run(c, e, from, to, 2.0)
}

fn world(kind: ScenarioKind, origin: Option<&str>, seed: u64) -> (Coordinator, Engine) {
    fire_wsn::sim::virtual_world(kind, origin, seed, Method::default()).unwrap()
}

/// Both fires, at four origins (plain shelf, lamp altar, mural, the deepest node), five seeds:
/// the origin's first alarm comes within 10 s of the fire becoming detectable.
#[test]
fn every_fire_alarms_within_10_s_of_becoming_detectable() {
    let origins = [
        "scripture hall, shelf 1",
        "assembly hall, lamp altar",
        "assembly hall, west mural",
        "guest rooms, north",
    ];
    let mut worst: f64 = 0.0;
    for kind in [ScenarioKind::Flaming, ScenarioKind::Smouldering] {
        for o in origins {
            for seed in 1..=5 {
                let (mut c, mut e) = world(kind, Some(o), seed);
                let env = c.environment().clone();
                let detectable = env.detectable_at(&Rules::default()).unwrap();
                let ev = run_virtual(&mut c, &mut e, 0.0, detectable + 60.0);
                let first = ev
                    .iter()
                    .find(|x| x.class == Class::Alarm && x.node == Some(env.scenario.origin))
                    .unwrap_or_else(|| panic!("{kind:?} at {o} (seed {seed}): no alarm"));
                let latency = first.raised_at - detectable;
                assert!(
                    (-2.0..=10.0).contains(&latency),
                    "{kind:?} at {o} (seed {seed}): latency {latency} s ({:?})",
                    first.kind
                );
                // nothing before the fire started
                assert!(
                    !ev.iter()
                        .any(|x| x.class == Class::Alarm && x.raised_at < env.scenario.start_s),
                    "{kind:?} at {o}: alarm before the fire"
                );
                worst = worst.max(latency);
            }
        }
    }
    println!("worst virtual-time alarm latency: {worst:.1} s");
}

/// 24 simulated hours of butter lamps and offerings at every lamp node: no alarm and no
/// pre-alarm by the default rules; the default fixed thresholds alarm at every lamp node.
#[test]
fn a_day_of_butter_lamps_raises_no_alarm() {
    let (mut c, mut e) = world(ScenarioKind::ButterLamps, None, 3);
    let ev = run_virtual(&mut c, &mut e, 0.0, 86_400.0);
    let fire: Vec<&Event> = ev
        .iter()
        .filter(|x| matches!(x.class, Class::Alarm | Class::PreAlarm))
        .collect();
    assert!(fire.is_empty(), "{fire:#?}");
    let b = Building::monastery();
    let lamps = b.nodes.iter().filter(|n| n.near_lamp).count();
    let (mut c, _) = world(ScenarioKind::ButterLamps, None, 3);
    let mut paper = Engine::new(EngineConfig {
        detection: Method::Fixed(Thresholds::default()),
        ..EngineConfig::default()
    })
    .unwrap();
    let ev = run_virtual(&mut c, &mut paper, 0.0, 600.0);
    let flame_nodes: std::collections::HashSet<Option<u16>> = ev
        .iter()
        .filter(|x| x.kind == Kind::ThresholdFlame)
        .map(|x| x.node)
        .collect();
    assert_eq!(
        flame_nodes.len(),
        lamps,
        "the default fixed flame threshold at every lamp"
    );
}

#[test]
fn a_dead_node_is_a_latching_trouble_within_200_s() {
    let (mut c, mut e) = world(ScenarioKind::NodeDeath, None, 1);
    let origin = c.environment().scenario.origin;
    let ev = run_virtual(&mut c, &mut e, 0.0, 600.0);
    let lost: Vec<&Event> = ev.iter().filter(|x| x.kind == Kind::NodeLost).collect();
    assert_eq!(lost.len(), 1, "{lost:?}");
    assert_eq!(lost[0].node, Some(origin));
    let after = lost[0].raised_at - 60.0;
    assert!(after <= 200.0, "trouble {after} s after the death");
    assert!(ev.iter().all(|x| x.class != Class::Alarm));
}

#[test]
fn a_link_loss_is_a_trouble_for_the_whole_subtree_and_readings_resume() {
    let (mut c, mut e) = world(ScenarioKind::LinkLoss, None, 1);
    let env = c.environment().clone();
    let subtree: Vec<u16> = env
        .building
        .nodes
        .iter()
        .filter(|n| {
            env.building
                .tree
                .path_to_root(n.addr)
                .contains(&env.scenario.origin)
        })
        .map(|n| n.addr)
        .collect();
    let ev = run_virtual(&mut c, &mut e, 0.0, 420.0);
    let mut lost: Vec<u16> = ev
        .iter()
        .filter(|x| x.kind == Kind::NodeLost)
        .filter_map(|x| x.node)
        .collect();
    lost.sort_unstable();
    let mut want = subtree.clone();
    want.sort_unstable();
    assert_eq!(lost, want);
    assert!(ev.iter().all(|x| x.class != Class::Alarm));
    // back after the loss: every node answers again
    let (frames, _) = c.handle(&Frame::Query { addr: BROADCAST }, 400.0);
    let n: usize = frames.iter().map(|f| f.records().len()).sum();
    assert_eq!(n, env.building.nodes.len());
}

#[test]
fn a_sensor_fault_is_a_trouble_not_an_alarm() {
    let (mut c, mut e) = world(ScenarioKind::SensorFault, None, 1);
    let origin = c.environment().scenario.origin;
    let ev = run_virtual(&mut c, &mut e, 0.0, 300.0);
    let faults: Vec<&Event> = ev.iter().filter(|x| x.kind == Kind::SensorFault).collect();
    assert_eq!(faults.len(), 1);
    assert_eq!(faults[0].node, Some(origin));
    assert!(faults[0].raised_at >= 60.0 && faults[0].raised_at <= 64.0);
    assert!(ev.iter().all(|x| x.class != Class::Alarm));
}

/// Through the whole chain on loopback (gateway, TCP, server, SQLite): both fires alarm at
/// the control unit within 10 s of detectability, a dead node is a trouble within 200 s, a
/// normal day raises nothing, and everything produced is stored.
#[test]
fn end_to_end_scenarios_on_loopback() {
    let rt = rt();
    for (kind, duration) in [
        (ScenarioKind::Flaming, 120.0),
        (ScenarioKind::Smouldering, 220.0),
        (ScenarioKind::NodeDeath, 300.0),
        (ScenarioKind::Normal, 200.0),
    ] {
        let mut o = DemoOptions::new(kind);
        o.duration_s = duration;
        o.speed = 40.0;
        o.garbage = 8; // line noise on the serial link
        let r = rt.block_on(demo::run(o)).unwrap();
        assert_eq!(
            r.readings, r.gateway.readings_produced,
            "{kind:?}: all stored"
        );
        assert_eq!(r.gateway.readings_acknowledged, r.gateway.readings_produced);
        match kind {
            ScenarioKind::Flaming | ScenarioKind::Smouldering => {
                let first = r
                    .alarms
                    .iter()
                    .find(|a| a.node == Some(r.origin))
                    .unwrap_or_else(|| panic!("{kind:?}: no alarm at the origin"));
                let l = first.latency_s.unwrap();
                assert!((-2.0..=10.0).contains(&l), "{kind:?}: latency {l} s");
                println!("{kind:?}: end-to-end latency {l:.2} s ({})", first.kind);
            }
            ScenarioKind::NodeDeath => {
                let t = r.troubles.iter().find(|t| t.kind == "node_lost").unwrap();
                assert_eq!(t.node, Some(r.origin));
                assert!(t.after_start_s <= 200.0, "{}", t.after_start_s);
                assert!(r.alarms.is_empty());
            }
            _ => {
                assert!(r.alarms.is_empty() && r.troubles.is_empty(), "{r:#?}");
                assert!(r.pre_alarms.is_empty(), "{:?}", r.pre_alarms);
            }
        }
    }
}

/// Viewers and unknown tokens cannot command; every refusal is logged; water is refused in
/// a mural zone and powder released there (a latching supervisory event); a fire sounds the
/// speakers and silencing the alarm stops them.
#[test]
fn tokens_commands_and_speakers() {
    rt().block_on(async {
        let site = Site::start("commands", ScenarioKind::Flaming, 20.0).await;
        let addr = site.addr();
        // wait for the fire alarm
        let mut op = Client::connect(&addr, OPERATOR).await.unwrap();
        let alarm = loop {
            op.send(&Up::Status).await.unwrap();
            if let Some(Down::Status { events }) = op.recv().await.unwrap()
                && let Some(e) = events.iter().find(|e| e.class == Class::Alarm)
            {
                break e.clone();
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        };
        // viewers read but cannot command
        let mut viewer = Client::connect(&addr, VIEWER).await.unwrap();
        let refused = viewer.command(Command::Ack { id: alarm.id }).await;
        assert!(
            refused
                .unwrap_err()
                .to_string()
                .contains("viewer role cannot command")
        );
        // unknown tokens are turned away at hello
        for token in ["guess", ""] {
            let e = Client::connect(&addr, token).await.unwrap_err();
            assert!(e.to_string().contains("unknown token"), "{e}");
        }
        // a gateway token is not a client token
        assert!(Client::connect(&addr, site::GATEWAY).await.is_err());
        // operators command
        op.command(Command::Ack { id: alarm.id }).await.unwrap();
        let mural = Building::monastery()
            .nodes
            .iter()
            .find(|n| n.mural)
            .unwrap()
            .addr;
        let water = op
            .command(Command::Extinguish {
                agent: Agent::Water,
                node: mural,
            })
            .await;
        assert!(water.unwrap_err().to_string().contains("mural zone"));
        op.command(Command::Extinguish {
            agent: Agent::Powder,
            node: mural,
        })
        .await
        .unwrap();
        op.command(Command::Silence { id: alarm.id }).await.unwrap();
        // silence every other alarm too, then the speakers stop
        op.command(Command::Alarm { on: false }).await.unwrap();
        let db = site.dir.join("fire.db");
        // the reply does not wait for the gateways: wait for the speaker-off to be executed
        let off_done = || {
            Store::open_read_only(&db)
                .and_then(|s| s.commands())
                .is_ok_and(|cmds| {
                    cmds.iter()
                        .any(|c| c.1.contains("\"speaker\",\"on\":false") && c.2 == "done")
                })
        };
        assert!(wait_for(off_done, 10.0).await, "speaker off executed");
        let (_, coord, _) = site.stop().await;
        assert_eq!(coord.released(mural), Some(Agent::Powder));
        let store = Store::open_read_only(&db).unwrap();
        let cmds = store.commands().unwrap();
        // the speakers follow the last speaker command executed: off after the silence, or on
        // again if the still-burning fire raised a new alarm since (it resounds)
        let last = cmds
            .iter()
            .rfind(|c| c.1.contains("\"speaker\"") && c.2 == "done")
            .unwrap();
        assert_eq!(
            coord.speaker(mural),
            last.1.contains("\"on\":true"),
            "{cmds:#?}"
        );
        let refused: Vec<_> = cmds.iter().filter(|c| c.2 == "refused").collect();
        // viewer ack, two unknown tokens, gateway token as client, water at a mural
        assert_eq!(refused.len(), 5, "{cmds:#?}");
        // the automatic speaker command went out when the alarm was raised
        assert!(
            cmds.iter()
                .any(|c| c.0 == "server" && c.1.contains("\"on\":true"))
        );
        let ev = store.events().unwrap();
        assert!(
            ev.iter()
                .any(|e| e.kind == Kind::Extinguishing && e.node == Some(mural))
        );
    });
}

/// A malformed line ends its own connection only: the gateway keeps being acknowledged and
/// another watcher keeps receiving readings.
#[test]
fn a_malformed_line_drops_only_its_connection() {
    rt().block_on(async {
        let site = Site::start("malformed", ScenarioKind::Normal, 20.0).await;
        let addr = site.addr();
        let mut good = Client::connect(&addr, VIEWER).await.unwrap();
        good.send(&Up::Watch).await.unwrap();
        for garbage in [&b"{\"type\": \"nonsense\"}\n"[..], b"\xff\xfe not json\n"] {
            let mut bad = Client::connect(&addr, OPERATOR).await.unwrap();
            let mut raw = tokio::net::TcpStream::connect(&addr).await.unwrap();
            raw.write_all(garbage).await.unwrap();
            // the raw connection gets an error line and is closed
            let mut buf = Vec::new();
            let _ = tokio::time::timeout(Duration::from_secs(5), async {
                use tokio::io::AsyncReadExt;
                raw.read_to_end(&mut buf).await
            })
            .await
            .expect("closed");
            assert!(String::from_utf8_lossy(&buf).contains("\"error\""));
            bad.send(&Up::Status).await.unwrap();
            assert!(matches!(
                bad.recv().await.unwrap(),
                Some(Down::Status { .. })
            ));
        }
        let before = site.gateway.stats().readings_acknowledged;
        let mut readings = 0;
        while readings < 40 {
            if let Some(Down::Reading { .. }) = good.recv().await.unwrap() {
                readings += 1;
            }
        }
        assert!(wait_for(|| site.gateway.stats().readings_acknowledged > before, 5.0).await);
        site.stop().await;
    });
}

/// The server is killed with SIGKILL mid-run and restarted: no acknowledged reading is lost,
/// the gateway replays the rest, and every reading produced is stored exactly once.
#[test]
fn a_killed_server_loses_no_acknowledged_reading() {
    let dir = site::scratch("sigkill");
    let db = dir.join("fire.db");
    let spawn = |listen: &str| site::spawn_server(listen, &db, &[]);
    let (mut server, addr) = spawn("127.0.0.1:0");
    rt().block_on(async {
        let b = Building::monastery();
        let s = Scenario::new(ScenarioKind::Normal, &b);
        let clock = fire_wsn::clock::Clock::simulated(20.0);
        let (ours, theirs) = tokio::io::duplex(1 << 16);
        let coord = Coordinator::new(Environment::new(b, s), Radio::default());
        tokio::spawn(fire_wsn::sim::serve(coord, clock, theirs, 0));
        let gw = fire_wsn::gateway::Gateway::start(
            fire_wsn::gateway::GatewayConfig {
                name: "site".into(),
                clock,
                poll_s: 0.5,
                plaintext: true,
                ..fire_wsn::gateway::GatewayConfig::new(addr.clone(), site::GATEWAY, dir.join("spool"))
            },
            ours,
        )
        .unwrap();
        assert!(wait_for(|| gw.stats().readings_acknowledged >= 400, 20.0).await);
        server.kill().unwrap(); // SIGKILL
        server.wait().unwrap();
        let at_kill = gw.stats();
        // the gateway goes on polling and spooling while the server is down
        assert!(wait_for(|| gw.stats().readings_produced >= at_kill.readings_produced + 200, 20.0).await);
        let down = gw.stats();
        let (mut again, _) = spawn(&addr);
        assert!(wait_for(|| gw.pending() == 0 && gw.stats().readings_acknowledged > down.readings_acknowledged, 30.0).await);
        let end = gw.stop(Duration::from_secs(20)).await;
        again.kill().unwrap();
        again.wait().unwrap();
        let store = Store::open_read_only(&db).unwrap();
        let seqs = store.sequences("site").unwrap();
        let want: Vec<u64> = (1..=end.readings_produced).collect();
        assert_eq!(seqs.len(), want.len(), "stored vs produced");
        assert_eq!(seqs, want, "every reading exactly once");
        assert!(end.reconnects >= 1);
        assert_eq!(end.readings_acknowledged, end.readings_produced);
        println!(
            "SIGKILL: {} acknowledged before the kill, {} produced during the outage, {} resent, {} stored",
            at_kill.readings_acknowledged,
            down.readings_produced - at_kill.readings_produced,
            end.readings_resent,
            seqs.len()
        );
    });
}

/// EN 54-2 disablements through the operators' protocol: a disabled node raises no alarm in a
/// fire at it, the speakers stay quiet through a manual alarm while disabled, a release at a disabled output is
/// refused; each is its own event naming who and why, a reset cannot end it, a viewer cannot
/// disable; enabled again, the fire at the node alarms and the speakers sound.
#[test]
fn disablements_are_obeyed_audited_and_ended_only_by_enabling() {
    use fire_wsn::detect::Point;
    rt().block_on(async {
        let site = Site::start("disable", ScenarioKind::Flaming, 20.0).await;
        let addr = site.addr();
        let origin = Scenario::new(ScenarioKind::Flaming, &Building::monastery()).origin;
        let mut op = Client::connect(&addr, OPERATOR).await.unwrap();
        let node = Point::Node { node: origin };
        let mut viewer = Client::connect(&addr, VIEWER).await.unwrap();
        let disable = |point, reason: &str| Command::Disable {
            point,
            reason: reason.into(),
        };
        assert!(viewer.command(disable(node, "no")).await.is_err());
        assert!(
            op.command(disable(node, "  ")).await.is_err(),
            "a reason is required"
        );
        op.command(disable(node, "detector covered for works"))
            .await
            .unwrap();
        op.command(disable(Point::Speakers, "night service"))
            .await
            .unwrap();
        op.command(disable(Point::Release { node: origin }, "agent refill"))
            .await
            .unwrap();
        let refused = op
            .command(Command::Extinguish {
                agent: Agent::Powder,
                node: origin,
            })
            .await;
        assert!(refused.unwrap_err().to_string().contains("disabled"));
        // an alarm while the speakers are disabled: they are not driven
        op.command(Command::Alarm { on: true }).await.unwrap();
        let db = site.dir.join("fire.db");
        let events = || Store::open_read_only(&db).unwrap().events().unwrap();
        // the fire starts at 60 s: 60 simulated seconds of it at the disabled node
        tokio::time::sleep(Duration::from_secs(6)).await;
        let ev = events();
        assert!(
            !ev.iter()
                .any(|e| e.class == Class::Alarm && e.node == Some(origin)),
            "{ev:#?}"
        );
        let dis: Vec<_> = ev
            .iter()
            .filter(|e| e.class == Class::Disablement)
            .collect();
        assert_eq!(dis.len(), 3, "{dis:#?}");
        assert!(
            dis.iter().all(|e| e.detail.contains("(by operator")),
            "{dis:#?}"
        );
        // a reset cannot end a disablement
        let id = dis.iter().find(|e| e.kind == Kind::Disabled).unwrap().id;
        assert!(op.command(Command::Reset { id }).await.is_err());
        let cmds = Store::open_read_only(&db).unwrap().commands().unwrap();
        assert!(
            !cmds
                .iter()
                .any(|c| c.0 == "server" && c.1.contains("\"on\":true")),
            "speakers driven while disabled: {cmds:#?}"
        );
        // enabled: the node alarms, the speakers sound
        op.command(Command::Enable { point: node }).await.unwrap();
        op.command(Command::Enable {
            point: Point::Speakers,
        })
        .await
        .unwrap();
        let alarmed = || {
            events()
                .iter()
                .any(|e| e.class == Class::Alarm && e.node == Some(origin))
        };
        assert!(wait_for(alarmed, 10.0).await, "no alarm after enabling");
        let sounded = || {
            Store::open_read_only(&db)
                .unwrap()
                .commands()
                .unwrap()
                .iter()
                .any(|c| c.0 == "server" && c.1.contains("\"on\":true"))
        };
        assert!(
            wait_for(sounded, 10.0).await,
            "speakers not sounded after enabling"
        );
        site.stop().await;
    });
}

/// Zones: the snapshot shows each zone with its worst node (a fire's alarm), a mural zone
/// refuses water at its nodes, a zone is disabled and enabled at once (each node its own
/// disablement naming the zone), an unknown zone is refused, and a walk test is started and
/// ended by the operator (a reset cannot end it).
#[test]
fn zones_show_their_worst_node_and_disable_together() {
    use fire_wsn::detect::Zone;
    rt().block_on(async {
        let b = Building::monastery();
        let origin = Scenario::new(ScenarioKind::Flaming, &b).origin;
        let others: Vec<u16> = b
            .nodes
            .iter()
            .map(|n| n.addr)
            .filter(|a| *a != origin)
            .collect();
        let site = Site::start_with("zones", ScenarioKind::Flaming, 20.0, |cfg| {
            cfg.http = Some("127.0.0.1:0".into());
            cfg.engine.zones = vec![
                Zone {
                    name: "fire-hall".into(),
                    nodes: vec![origin],
                    mural: true,
                },
                Zone {
                    name: "store".into(),
                    nodes: others[..3].to_vec(),
                    mural: false,
                },
            ];
        })
        .await;
        let addr = site.addr();
        let http_addr = site.server.http_addr().unwrap().to_string();
        let mut op = Client::connect(&addr, OPERATOR).await.unwrap();
        // the mural zone refuses water whatever mural_nodes says
        let water = op
            .command(Command::Extinguish {
                agent: Agent::Water,
                node: origin,
            })
            .await;
        let why = water.unwrap_err().to_string();
        assert!(why.contains("mural zone"), "{why}");
        let zone_state = |name: &str| {
            let (st, snap) =
                crate::browser::http(&http_addr, "GET", "/api/snapshot", None, Some(OPERATOR));
            assert_eq!(st, 200);
            snap["zones"]
                .as_array()
                .unwrap()
                .iter()
                .find(|z| z["name"] == name)
                .map(|z| z["state"].as_str().unwrap().to_string())
                .unwrap()
        };
        let hall_alarm = || zone_state("fire-hall") == "alarm";
        assert!(
            wait_for(hall_alarm, 15.0).await,
            "{}",
            zone_state("fire-hall")
        );
        assert_eq!(zone_state("store"), "normal");
        // a zone disabled and enabled at once
        let refused = op
            .command(Command::DisableZone {
                zone: "nowhere".into(),
                reason: "x".into(),
            })
            .await;
        assert!(refused.unwrap_err().to_string().contains("no zone"));
        op.command(Command::DisableZone {
            zone: "store".into(),
            reason: "roof works".into(),
        })
        .await
        .unwrap();
        assert_eq!(zone_state("store"), "disabled");
        let db = site.dir.join("fire.db");
        let dis: Vec<_> = Store::open_read_only(&db)
            .unwrap()
            .events()
            .unwrap()
            .into_iter()
            .filter(|e| e.kind == Kind::Disabled)
            .collect();
        assert_eq!(dis.len(), 3, "{dis:#?}");
        assert!(
            dis.iter()
                .all(|e| e.detail.starts_with("zone store: roof works (by "))
        );
        op.command(Command::EnableZone {
            zone: "store".into(),
        })
        .await
        .unwrap();
        assert_ne!(zone_state("store"), "disabled");
        // a walk test: its own event, which a reset cannot end, ended by the operator
        let test = |on, reason: &str| Command::Test {
            zone: "store".into(),
            on,
            reason: reason.into(),
        };
        assert!(
            op.command(test(true, "")).await.is_err(),
            "a reason is required"
        );
        op.command(test(true, "annual walk test")).await.unwrap();
        let walk = Store::open_read_only(&db)
            .unwrap()
            .events()
            .unwrap()
            .into_iter()
            .find(|e| e.kind == Kind::WalkTest)
            .unwrap();
        assert_eq!(walk.class, Class::Test);
        assert!(walk.detail.starts_with("annual walk test (by "), "{walk:?}");
        assert!(op.command(Command::Reset { id: walk.id }).await.is_err());
        op.command(test(false, "")).await.unwrap();
        assert!(
            op.command(test(false, "")).await.is_err(),
            "not in test any more"
        );
        site.stop().await;
    });
}
