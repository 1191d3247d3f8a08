//! The threat model's attacks and faults (docs/fire-wsn.md, "Security model"): each row of its
//! table that is defended has a test here.
use std::time::{Duration, Instant};

use fire_wsn::client::Client;
use fire_wsn::clock::Clock;
use fire_wsn::detect::{Class, EventState};
use fire_wsn::frame::{Agent, Control, Record};
use fire_wsn::gateway::{Gateway, GatewayConfig};
use fire_wsn::proto::{self, Down, Hello, Reading, Up};
use fire_wsn::server::{GatewayIdentity, HELLO_LINE, Server, ServerConfig, Tokens};
use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
use fire_wsn::store::{Faults, Store};
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;

use crate::site::{self, OPERATOR, Site, rt, scratch, wait_for};

/// A raw protocol connection: lines out, lines in.
struct Raw {
    rd: BufReader<tokio::net::tcp::OwnedReadHalf>,
    wr: tokio::net::tcp::OwnedWriteHalf,
}

impl Raw {
    async fn connect(addr: &str) -> Raw {
        let (rd, wr) = TcpStream::connect(addr).await.unwrap().into_split();
        Raw {
            rd: BufReader::new(rd),
            wr,
        }
    }

    async fn send(&mut self, up: &Up) {
        self.wr.write_all(proto::line(up).as_bytes()).await.unwrap();
    }

    /// The next line within 10 s (`None`: closed).
    async fn recv(&mut self) -> Option<Down> {
        let mut l = String::new();
        let n = tokio::time::timeout(Duration::from_secs(10), self.rd.read_line(&mut l))
            .await
            .expect("a line in time")
            .ok()?;
        (n > 0).then(|| serde_json::from_str(&l).unwrap())
    }

    /// A gateway's hello; the answer.
    async fn gateway(addr: &str, name: &str, secret: &str) -> (Raw, Option<Down>) {
        let mut r = Raw::connect(addr).await;
        r.send(&Up::Hello {
            hello: Hello::Gateway,
            token: secret.into(),
            gateway: Some(name.into()),
            user: None,
        })
        .await;
        let answer = r.recv().await;
        (r, answer)
    }
}

fn record(node: u16, temperature_c: f64) -> Record {
    Record {
        node,
        temperature_c: Some(temperature_c),
        humidity_pct: Some(40.0),
        co_ppm: Some(1.0),
        smoke_pct_m: Some(0.0),
        flame: Some(0),
        battery_pct: Some(90),
    }
}

fn readings(epoch: u64, first: u64, t: f64, nodes: &[u16]) -> Up {
    let readings = nodes
        .iter()
        .zip(first..)
        .map(|(&n, seq)| Reading {
            seq,
            t,
            record: record(n, 20.0),
        })
        .collect();
    Up::Readings { readings, epoch }
}

const EAST: &str = "east-secret-0123456789";
const WEST: &str = "west-secret-9876543210";

/// Two gateways with their own secrets, east provisioned for nodes 1 and 2, west for none.
fn identities() -> Vec<GatewayIdentity> {
    vec![
        GatewayIdentity {
            name: "east".into(),
            secret: Some(EAST.into()),
            nodes: Some(vec![1, 2]),
            ..GatewayIdentity::default()
        },
        GatewayIdentity {
            name: "west".into(),
            secret: Some(WEST.into()),
            ..GatewayIdentity::default()
        },
    ]
}

/// A gateway with a wrong secret or another gateway's name is refused; a gateway's readings
/// for nodes it does not own and its results for commands it was not sent are refused and
/// logged, and nothing of them is stored.
#[test]
fn gateways_speak_only_for_themselves() {
    let dir = scratch("spoof");
    rt().block_on(async {
        let tokens = Tokens {
            operator: Some(OPERATOR.into()),
            ..Tokens::default()
        };
        let server = Server::start(ServerConfig {
            gateways: identities(),
            clock: Clock::simulated(1.0),
            plaintext: true,
            ..ServerConfig::new("127.0.0.1:0", dir.join("fire.db"), tokens)
        })
        .await
        .unwrap();
        let addr = server.local_addr().to_string();
        // west's secret does not open east, nor does a guess or an unconfigured name
        for (name, secret) in [("east", WEST), ("east", "guess"), ("north", EAST)] {
            let (_, answer) = Raw::gateway(&addr, name, secret).await;
            assert!(
                matches!(&answer, Some(Down::Error { error }) if error.contains("refused")),
                "{name}/{secret}: {answer:?}"
            );
        }
        let (mut east, w) = Raw::gateway(&addr, "east", EAST).await;
        assert!(matches!(w, Some(Down::Welcome { .. })), "{w:?}");
        let (mut west, w) = Raw::gateway(&addr, "west", WEST).await;
        assert!(matches!(w, Some(Down::Welcome { .. })), "{w:?}");
        // west speaks for east's node 1 (and for node 7, which binds to it)
        west.send(&readings(5, 1, 1.0, &[1, 7])).await;
        assert!(matches!(
            west.recv().await,
            Some(Down::Ack { seq: 2, epoch: 5 })
        ));
        // east speaks for its own node 1, and for west's node 7 now bound to west
        east.send(&readings(9, 1, 1.0, &[1, 7])).await;
        assert!(matches!(
            east.recv().await,
            Some(Down::Ack { seq: 2, epoch: 9 })
        ));
        // a result for a command id never sent to west
        west.send(&Up::CommandResult {
            id: 1,
            ok: true,
            detail: "forged".into(),
        })
        .await;
        west.send(&Up::Ping).await;
        drop((east, west));
        tokio::time::sleep(Duration::from_millis(1500)).await; // one refusal flush
        server.shutdown().await.unwrap();
    });
    let store = Store::open_read_only(&dir.join("fire.db")).unwrap();
    assert_eq!(
        store.sequences("west").unwrap(),
        vec![2],
        "only node 7 from west"
    );
    assert_eq!(
        store.sequences("east").unwrap(),
        vec![1],
        "only node 1 from east"
    );
    let refused: Vec<_> = store
        .commands()
        .unwrap()
        .into_iter()
        .filter(|c| c.2 == "refused")
        .collect();
    let has = |s: &str| refused.iter().any(|c| c.3.contains(s));
    assert!(has("west may not speak for nodes {1}"), "{refused:#?}");
    assert!(has("east may not speak for nodes {7}"), "{refused:#?}");
    assert!(has("west was not sent command 1"), "{refused:#?}");
    assert!(has("unknown gateway or wrong secret"), "{refused:#?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Water at a mural node sent straight to the gateway, by a server that skips the server's
/// own check: the gateway refuses it, reports the refusal, and the valve never opens; powder
/// at the same node goes through.
#[test]
fn water_at_a_mural_is_refused_by_the_gateway_itself() {
    let dir = scratch("gateway-policy");
    rt().block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let b = Building::monastery();
        let mural = b.nodes.iter().find(|n| n.mural).unwrap().addr;
        let clock = Clock::simulated(10.0);
        let coord = Coordinator::new(
            Environment::new(b.clone(), Scenario::new(ScenarioKind::Normal, &b)),
            Radio::default(),
        );
        let (ours, theirs) = tokio::io::duplex(1 << 16);
        let sim = tokio::spawn(fire_wsn::sim::serve(coord, clock, theirs, 0));
        let gw = Gateway::start(
            GatewayConfig {
                name: "site".into(),
                clock,
                mural_nodes: b.mural_nodes().collect(),
                plaintext: true,
                ..GatewayConfig::new(addr, "secret", dir.join("spool"))
            },
            ours,
        )
        .unwrap();
        let (s, _) = listener.accept().await.unwrap();
        let (rd, mut wr) = s.into_split();
        let mut rd = BufReader::new(rd);
        let mut line = String::new();
        rd.read_line(&mut line).await.unwrap(); // the hello
        let send = |d: Down| proto::line(&d);
        wr.write_all(
            send(Down::Welcome {
                role: fire_wsn::proto::Role::Gateway,
            })
            .as_bytes(),
        )
        .await
        .unwrap();
        for (id, agent) in [(7, Agent::Water), (8, Agent::Powder)] {
            let control = Control::Extinguish { agent };
            // signed with the gateway's secret: only the safety policy stands in the way
            let expires_ms = proto::unix_ms() + 30_000;
            let mac = proto::command_mac("secret", "site", id, mural, &control, expires_ms);
            let cmd = Down::Command {
                id,
                addr: mural,
                control,
                expires_ms,
                mac,
            };
            wr.write_all(send(cmd).as_bytes()).await.unwrap();
        }
        let mut results = Vec::new();
        while results.len() < 2 {
            line.clear();
            let n = tokio::time::timeout(Duration::from_secs(10), rd.read_line(&mut line))
                .await
                .expect("results in time")
                .unwrap();
            assert!(n > 0, "the gateway closed the connection");
            if let Ok(Up::CommandResult { id, ok, detail }) = proto::parse_up(&line) {
                results.push((id, ok, detail));
            }
        }
        results.sort_by_key(|r| r.0);
        assert!(!results[0].1, "{results:?}");
        assert!(
            results[0].2.contains("refused by the gateway"),
            "{results:?}"
        );
        assert!(results[1].1, "powder executed: {results:?}");
        let st = gw.stop(Duration::from_millis(100)).await;
        assert_eq!(st.commands_refused, 1);
        let coord = sim.await.unwrap().unwrap();
        assert_eq!(coord.released(mural), Some(Agent::Powder), "never water");
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every commit that would store the fire's first alarm fails (six times): the alarm event,
/// the speaker command and the broadcast to watchers all happen once the store recovers, each
/// exactly once.
#[test]
fn a_failed_commit_loses_no_alarm_and_repeats_no_output() {
    let faults = Faults::default();
    faults.fail_alarm_commits(6);
    let speed = 20.0;
    rt().block_on(async {
        let f = faults.clone();
        let site = Site::start_with("commit-fault", ScenarioKind::Flaming, speed, |c| {
            c.faults = f
        })
        .await;
        let clock = Clock::simulated(speed);
        let mut w = Client::connect(&site.addr(), OPERATOR).await.unwrap();
        w.send(&Up::Watch).await.unwrap();
        let mut seen = Vec::new();
        let until = Instant::now() + Duration::from_secs(60);
        let mut recovery = None;
        while Instant::now() < until {
            let Ok(Ok(Some(d))) = tokio::time::timeout(Duration::from_secs(1), w.recv()).await
            else {
                continue;
            };
            if let Down::Event { event } = d {
                if event.class == Class::Alarm && recovery.is_none() {
                    recovery = Some((clock.now() - event.raised_at) / speed);
                }
                seen.push(event);
            }
            // a few seconds past the first alarm: every output has had time to repeat
            if recovery.is_some() && seen.iter().filter(|e| e.class == Class::Alarm).count() > 0 {
                let after = Instant::now() + Duration::from_secs(3);
                while Instant::now() < after {
                    if let Ok(Ok(Some(Down::Event { event }))) =
                        tokio::time::timeout(Duration::from_millis(200), w.recv()).await
                    {
                        seen.push(event);
                    }
                }
                break;
            }
        }
        assert_eq!(faults.remaining(), 0, "every injected failure happened");
        let recovery = recovery.expect("the alarm reached the watcher");
        let mut keys: Vec<(i64, EventState)> = seen.iter().map(|e| (e.id, e.state)).collect();
        let n = keys.len();
        keys.sort_by_key(|k| (k.0, format!("{:?}", k.1)));
        keys.dedup();
        assert_eq!(keys.len(), n, "an event sent twice: {seen:#?}");
        let db = site.dir.join("fire.db");
        let origin = site.gateway.stats();
        let (_, coord, dir) = site.stop().await;
        let b = Building::monastery();
        let any_node = b.nodes[0].addr;
        assert!(coord.speaker(any_node), "the speakers sound");
        let store = Store::open_read_only(&db).unwrap();
        let speaker_on = store
            .commands()
            .unwrap()
            .into_iter()
            .filter(|c| c.0 == "server" && c.1.contains("\"on\":true"))
            .count();
        assert_eq!(speaker_on, 1, "one automatic speaker command");
        let stored_alarms: Vec<_> = store
            .events()
            .unwrap()
            .into_iter()
            .filter(|e| e.class == Class::Alarm)
            .collect();
        assert!(!stored_alarms.is_empty());
        for a in &stored_alarms {
            assert!(
                seen.iter().any(|e| e.id == a.id),
                "stored alarm {} not broadcast",
                a.id
            );
        }
        println!(
            "commit fault: 6 failed commits, the alarm reached the watcher {recovery:.3} s after \
             it was raised; {} readings acknowledged",
            origin.readings_acknowledged
        );
        let _ = std::fs::remove_dir_all(dir);
    });
}

/// The gateway's `acked` file is deleted after everything was acknowledged, then its spool is
/// wiped: each time its numbering starts again at 1 in a new epoch, and the server stores the
/// new readings instead of taking them for replays.
#[test]
fn a_restarted_journal_numbering_is_stored_not_dropped() {
    let dir = scratch("epochs");
    let db = dir.join("fire.db");
    let (server, addr) = site::spawn_server("127.0.0.1:0", &db, &[]);
    let server = KillOnDrop(server);
    let mut produced = 0;
    let mut epochs = Vec::new();
    rt().block_on(async {
        for step in ["first run", "acked deleted", "spool wiped"] {
            match step {
                "acked deleted" => std::fs::remove_file(dir.join("spool/acked")).unwrap(),
                "spool wiped" => std::fs::remove_dir_all(dir.join("spool")).unwrap(),
                _ => {}
            }
            let b = Building::monastery();
            let clock = Clock::simulated(20.0);
            let coord = Coordinator::new(
                Environment::new(b.clone(), Scenario::new(ScenarioKind::Normal, &b)),
                Radio::default(),
            );
            let (ours, theirs) = tokio::io::duplex(1 << 16);
            tokio::spawn(fire_wsn::sim::serve(coord, clock, theirs, 0));
            let gw = Gateway::start(
                GatewayConfig {
                    name: "site".into(),
                    clock,
                    poll_s: 0.5,
                    plaintext: true,
                    ..GatewayConfig::new(addr.clone(), site::GATEWAY, dir.join("spool"))
                },
                ours,
            )
            .unwrap();
            assert!(
                wait_for(|| gw.stats().readings_acknowledged >= 100, 20.0).await,
                "{step}"
            );
            let st = gw.stop(Duration::from_secs(20)).await;
            assert_eq!(
                st.readings_acknowledged, st.readings_produced,
                "{step}: {st:?}"
            );
            produced += st.readings_produced;
            let e: u64 = std::fs::read_to_string(dir.join("spool/epoch"))
                .unwrap()
                .parse()
                .unwrap();
            epochs.push(e);
        }
    });
    drop(server);
    assert!(epochs[0] < epochs[1] && epochs[1] < epochs[2], "{epochs:?}");
    let store = Store::open_read_only(&db).unwrap();
    let seqs = store.sequences("site").unwrap();
    assert_eq!(
        seqs.len() as u64,
        produced,
        "every reading of every epoch stored"
    );
    assert_eq!(
        seqs.iter().filter(|&&s| s == 1).count(),
        3,
        "three numberings from 1"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A line longer than the pre-hello limit is cut off there (the connection gets that error
/// and is closed), however well-formed the rest of it would be.
#[test]
fn a_stranger_may_send_only_a_short_line() {
    rt().block_on(async {
        let site = Site::start("long-hello", ScenarioKind::Normal, 20.0).await;
        // a hello padded just past the limit: a valid line, but too long to read
        let hello = Up::Hello {
            hello: Hello::Client,
            token: "x".repeat(HELLO_LINE),
            gateway: None,
            user: None,
        };
        let mut s = TcpStream::connect(site.addr()).await.unwrap();
        s.write_all(proto::line(&hello).as_bytes()).await.unwrap();
        let mut answer = Vec::new();
        tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut answer))
            .await
            .expect("closed in time")
            .unwrap();
        let answer = String::from_utf8_lossy(&answer);
        assert!(answer.contains("max line length exceeded"), "{answer}");
        site.stop().await;
    });
}

/// A child process killed when dropped (also when a test fails).
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The server's resident memory, KiB.
fn rss_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// A watcher that never reads while 100,000 readings stream past: it is told it lagged and
/// dropped, and the server's memory stays flat (measured on the `fire-wsn server` process).
#[cfg(target_os = "linux")]
#[test]
fn a_watcher_that_never_reads_costs_bounded_memory() {
    let dir = scratch("stalled-watcher");
    let db = dir.join("fire.db");
    let (server, addr) = site::spawn_server("127.0.0.1:0", &db, &[]);
    let server = KillOnDrop(server);
    let pid = server.0.id();
    let rss = rt().block_on(async {
        // the watcher says hello, asks to watch, and never reads again
        let mut stalled = Raw::connect(&addr).await;
        stalled
            .send(&Up::Hello {
                hello: Hello::Client,
                token: site::VIEWER.into(),
                gateway: None,
                user: None,
            })
            .await;
        stalled.send(&Up::Watch).await;
        tokio::time::sleep(Duration::from_millis(200)).await;
        let (mut gw, w) = Raw::gateway(&addr, "site", site::GATEWAY).await;
        assert!(matches!(w, Some(Down::Welcome { .. })), "{w:?}");
        let nodes: Vec<u16> = (1..=1000).collect();
        let mut rss = Vec::new();
        for batch in 0..100u64 {
            gw.send(&readings(1, batch * 1000 + 1, batch as f64 * 2.0, &nodes))
                .await;
            loop {
                match gw.recv().await {
                    Some(Down::Ack { seq, .. }) if seq == (batch + 1) * 1000 => break,
                    Some(_) => {}
                    None => panic!("the server closed the gateway"),
                }
            }
            if (batch + 1) % 20 == 0 {
                rss.push(((batch + 1) * 1000, rss_kib(pid)));
            }
        }
        // the stalled watcher was dropped with a lag notice among the lines it never read
        let mut all = String::new();
        tokio::time::timeout(Duration::from_secs(10), stalled.rd.read_to_string(&mut all))
            .await
            .expect("the stalled watcher's connection was closed")
            .unwrap();
        assert!(all.contains("lagged"), "{} bytes, no lag notice", all.len());
        rss
    });
    drop(server);
    println!("server RSS (readings, KiB) with a watcher that never reads: {rss:?}");
    let growth = rss.last().unwrap().1 as i64 - rss[0].1 as i64;
    assert!(
        growth < 16 << 10,
        "RSS grew {growth} KiB from 20,000 to 100,000 readings"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `p`-th percentile of `xs` (sorted in place), by the nearest rank.
fn percentile(xs: &mut [f64], p: f64) -> f64 {
    xs.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * xs.len() as f64).ceil() as usize;
    xs[rank.clamp(1, xs.len()) - 1]
}

/// 500 unauthenticated connections send garbage and wrong secrets as fast as they can while
/// readings and then a fire travel gateway → server → watcher: the readings' latency p99 and
/// the alarm's latency stay within 100 ms, and the database does not grow by a row per
/// attempt. It loads both cores for seconds, so it runs alone: `cargo xtask ci` runs it after
/// the other tests (`cargo test -p fire-wsn --test it -- --ignored`).
#[test]
#[ignore = "loads the machine: run alone (cargo xtask ci does)"]
fn a_flood_of_strangers_does_not_delay_the_alarm() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let dir = scratch("flood");
    let db = dir.join("fire.db");
    let (server, addr) = site::spawn_server("127.0.0.1:0", &db, &[]);
    let server = KillOnDrop(server);
    let attempts = Arc::new(AtomicU64::new(0));
    let (mut latencies, alarm) = rt().block_on(async {
        let mut watcher = Client::connect(&addr, site::VIEWER).await.unwrap();
        watcher.send(&Up::Watch).await.unwrap();
        let (mut gw, w) = Raw::gateway(&addr, "site", site::GATEWAY).await;
        assert!(matches!(w, Some(Down::Welcome { .. })), "{w:?}");
        let stop = Arc::new(AtomicBool::new(false));
        let mut flood = Vec::new();
        for i in 0..500u32 {
            let (addr, stop, attempts) = (addr.clone(), stop.clone(), attempts.clone());
            flood.push(tokio::spawn(async move {
                while !stop.load(Ordering::Relaxed) {
                    let Ok(mut s) = TcpStream::connect(&addr).await else {
                        tokio::time::sleep(Duration::from_millis(5)).await;
                        continue;
                    };
                    attempts.fetch_add(1, Ordering::Relaxed);
                    let line = if i % 2 == 0 {
                        proto::line(&Up::Hello {
                            hello: Hello::Client,
                            token: format!("guess-{i}"),
                            gateway: None,
                            user: None,
                        })
                    } else {
                        "\u{1}garbage{{{\n".to_string()
                    };
                    let _ = s.write_all(line.as_bytes()).await;
                    let mut sink = Vec::new();
                    let _ = tokio::time::timeout(Duration::from_secs(6), s.read_to_end(&mut sink))
                        .await;
                }
            }));
        }
        tokio::time::sleep(Duration::from_secs(1)).await; // the flood at full strength
        // readings one by one, each timed from its send to the watcher
        let mut sent_at = std::collections::HashMap::new();
        let mut latencies = Vec::new();
        let mut alarm = None;
        let mut fire_sent = None;
        for seq in 1..=300u64 {
            let hot = seq > 298; // the last two are a fire at node 5 (80 °C)
            let r = Reading {
                seq,
                t: seq as f64 * 0.5,
                record: record(5, if hot { 80.0 } else { 20.0 }),
            };
            sent_at.insert(seq, Instant::now());
            if hot {
                fire_sent = Some(Instant::now());
            }
            gw.send(&Up::Readings {
                readings: vec![r],
                epoch: 1,
            })
            .await;
            let until = Instant::now() + Duration::from_millis(20);
            while let Ok(Ok(Some(d))) = tokio::time::timeout_at(until.into(), watcher.recv()).await
            {
                match d {
                    Down::Reading { reading, .. } => {
                        if let Some(t0) = sent_at.remove(&reading.seq) {
                            latencies.push(t0.elapsed().as_secs_f64() * 1e3);
                        }
                    }
                    Down::Event { event } if event.class == Class::Alarm => {
                        alarm = fire_sent.map(|t| t.elapsed().as_secs_f64() * 1e3);
                    }
                    _ => {}
                }
            }
        }
        let until = Instant::now() + Duration::from_secs(2);
        while alarm.is_none() && Instant::now() < until {
            if let Ok(Ok(Some(Down::Event { event }))) =
                tokio::time::timeout(Duration::from_millis(100), watcher.recv()).await
                && event.class == Class::Alarm
            {
                alarm = fire_sent.map(|t| t.elapsed().as_secs_f64() * 1e3);
            }
        }
        stop.store(true, Ordering::Relaxed);
        for f in flood {
            f.abort();
        }
        tokio::time::sleep(Duration::from_millis(1500)).await; // the last refusal flush
        (latencies, alarm)
    });
    drop(server);
    let attempts = attempts.load(Ordering::Relaxed);
    let rows = Store::open_read_only(&db)
        .unwrap()
        .stats()
        .unwrap()
        .commands;
    let n = latencies.len();
    let (p50, p99) = (
        percentile(&mut latencies, 50.0),
        percentile(&mut latencies, 99.0),
    );
    let alarm = alarm.expect("the alarm reached the watcher");
    println!(
        "flood: {attempts} unauthenticated attempts by 500 tasks, {rows} command rows; \
         readings gateway → watcher p50 {p50:.2} ms, p99 {p99:.2} ms ({n} samples); \
         fire alarm {alarm:.2} ms after the reading that confirmed it was sent"
    );
    assert!(n >= 290, "{n} of 300 readings reached the watcher");
    assert!(p99 <= 100.0, "p99 {p99} ms");
    assert!(alarm <= 100.0, "alarm {alarm} ms");
    assert!(attempts > 1000, "the flood ran: {attempts} attempts");
    assert!(rows * 10 < attempts, "{rows} rows for {attempts} attempts");
    let _ = std::fs::remove_dir_all(&dir);
}

/// TLS on the server's listener: a gateway and a client that trust its CA are served; a
/// gateway that trusts another CA, or meets a server that is not the real one (a plain
/// listener on the address), sends neither its secret nor a reading; a plain client is
/// turned away at the handshake.
#[test]
fn over_tls_only_the_real_server_gets_a_secret() {
    let dir = scratch("tls");
    let [ca, cert, key] = site::certificates(&dir, "real");
    let other_ca = {
        let d = dir.join("other");
        std::fs::create_dir_all(&d).unwrap();
        site::certificates(&d, "other")[0].clone()
    };
    rt().block_on(async {
        let clock = Clock::simulated(20.0);
        let server = Server::start(ServerConfig {
            clock,
            http: Some("127.0.0.1:0".into()),
            tls: Some(fire_wsn::tls::TlsFiles { cert, key }),
            ..ServerConfig::new("127.0.0.1:0", dir.join("fire.db"), site::tokens())
        })
        .await
        .unwrap();
        let addr = server.local_addr().to_string();
        let start = |server: String, ca: &std::path::Path, spool: &str| {
            let b = Building::monastery();
            let coord = Coordinator::new(
                Environment::new(b.clone(), Scenario::new(ScenarioKind::Normal, &b)),
                Radio::default(),
            );
            let (ours, theirs) = tokio::io::duplex(1 << 16);
            tokio::spawn(fire_wsn::sim::serve(coord, clock, theirs, 0));
            Gateway::start(
                GatewayConfig {
                    name: "site".into(),
                    clock,
                    ca: Some(ca.to_path_buf()),
                    ..GatewayConfig::new(server, site::GATEWAY, dir.join(spool))
                },
                ours,
            )
            .unwrap()
        };
        let good = start(addr.clone(), &ca, "spool-good");
        let wrong = start(addr.clone(), &other_ca, "spool-wrong");
        // a listener that is not the server: it sees a TLS ClientHello and nothing else
        let fake = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let spoofed = start(fake.local_addr().unwrap().to_string(), &ca, "spool-spoofed");
        let (mut s, _) = fake.accept().await.unwrap();
        let mut seen = vec![0u8; 1 << 16];
        let n = tokio::time::timeout(Duration::from_secs(5), s.read(&mut seen))
            .await
            .unwrap()
            .unwrap();
        drop(s); // the handshake cannot complete: no certificate
        let seen = &seen[..n];
        assert_eq!(seen.first(), Some(&0x16), "a TLS handshake record");
        let secret = site::GATEWAY.as_bytes();
        assert!(
            !seen.windows(secret.len()).any(|w| w == secret),
            "the secret leaked"
        );
        assert!(wait_for(|| good.stats().readings_acknowledged >= 57, 20.0).await);
        // clients: with the CA served, without TLS refused
        let tls = fire_wsn::tls::connector(&ca).unwrap();
        let mut c = Client::connect_with(&addr, OPERATOR, Some(&tls))
            .await
            .unwrap();
        c.send(&Up::Status).await.unwrap();
        assert!(matches!(c.recv().await.unwrap(), Some(Down::Status { .. })));
        assert!(
            Client::connect(&addr, OPERATOR).await.is_err(),
            "plain client served"
        );
        let other = fire_wsn::tls::connector(&other_ca).unwrap();
        let e = Client::connect_with(&addr, OPERATOR, Some(&other))
            .await
            .unwrap_err();
        assert!(e.to_string().contains("TLS"), "{e}");
        // the dashboard is HTTPS with the same certificate: its session cookie is Secure
        let http = server.http_addr().unwrap().to_string();
        let mut io = fire_wsn::tls::connect(&http, Some(&tls)).await.unwrap();
        let body = format!(r#"{{"token":"{OPERATOR}"}}"#);
        let req = format!(
            "POST /api/login HTTP/1.1\r\nHost: {http}\r\nConnection: close\r\n\
             Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        );
        io.write_all(req.as_bytes()).await.unwrap();
        let mut answer = String::new();
        io.read_to_string(&mut answer).await.unwrap();
        assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
        let cookie = answer
            .lines()
            .find(|l| l.to_lowercase().starts_with("set-cookie"))
            .unwrap();
        assert!(cookie.contains("; Secure"), "{cookie}");
        let mut plain = TcpStream::connect(&http).await.unwrap();
        plain
            .write_all(b"GET /api/sites HTTP/1.1\r\nHost: x\r\n\r\n")
            .await
            .unwrap();
        let mut raw = Vec::new();
        let _ = tokio::time::timeout(Duration::from_secs(10), plain.read_to_end(&mut raw)).await;
        let st = raw.starts_with(b"HTTP/");
        assert!(!st, "plain HTTP answered on the HTTPS port");
        for (name, g) in [("wrong CA", wrong), ("spoofed", spoofed)] {
            let st = g.stop(Duration::from_millis(100)).await;
            assert!(st.readings_produced > 0, "{name}");
            assert_eq!(st.readings_acknowledged, 0, "{name}: {st:?}");
        }
        let st = good.stop(Duration::from_secs(20)).await;
        assert_eq!(st.readings_acknowledged, st.readings_produced, "{st:?}");
        server.shutdown().await.unwrap();
    });
    let store = Store::open_read_only(&dir.join("fire.db")).unwrap();
    assert!(!store.sequences("site").unwrap().is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

/// One HTTP/1.1 request on a fresh connection: status, headers (lower-case names), body.
async fn request(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: Option<&str>,
) -> (u16, Vec<(String, String)>, String) {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let mut req = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    let body = body.unwrap_or("");
    if !body.is_empty() {
        req.push_str("Content-Type: application/json\r\n");
    }
    req.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
    s.write_all(req.as_bytes()).await.unwrap();
    let mut raw = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut raw))
        .await
        .unwrap()
        .unwrap();
    let text = String::from_utf8_lossy(&raw).to_string();
    let (head, body) = text.split_once("\r\n\r\n").unwrap();
    let mut lines = head.lines();
    let status = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers = lines
        .filter_map(|l| l.split_once(": "))
        .map(|(k, v)| (k.to_lowercase(), v.to_string()))
        .collect();
    (status, headers, body.to_string())
}

/// Users with Argon2id passwords and a role per site: over TCP and HTTP a viewer, an operator
/// of another site, an unknown user, a wrong password and a revoked session command nothing;
/// the operator's command is logged with their name; a request from another origin is refused.
#[test]
fn people_command_only_where_they_have_a_role() {
    use fire_wsn::proto::Command;
    use fire_wsn::server::{SiteRole, User, hash_password};
    let dir = scratch("people");
    let user = |name: &str, pw: &str, roles: &[(&str, SiteRole)]| User {
        name: name.into(),
        password_hash: hash_password(pw).unwrap(),
        roles: roles.iter().map(|(s, r)| (s.to_string(), *r)).collect(),
    };
    rt().block_on(async {
        let server = Server::start(ServerConfig {
            plaintext: true,
            http: Some("127.0.0.1:0".into()),
            sites: vec!["annex".into()],
            gateways: identities(),
            users: vec![
                user("alice", "alice-pw", &[("hq", SiteRole::Operator)]),
                user(
                    "bob",
                    "bob-pw",
                    &[("hq", SiteRole::Viewer), ("annex", SiteRole::Operator)],
                ),
            ],
            site: "hq".into(),
            ..ServerConfig::new("127.0.0.1:0", dir.join("fire.db"), Tokens::default())
        })
        .await
        .unwrap();
        let addr = server.local_addr().to_string();
        let http = server.http_addr().unwrap().to_string();
        // TCP
        let mut alice = Client::login(&addr, "alice", "alice-pw", None)
            .await
            .unwrap();
        assert_eq!(alice.role(), fire_wsn::proto::Role::Operator);
        alice.command(Command::Alarm { on: true }).await.unwrap();
        let mut bob = Client::login(&addr, "bob", "bob-pw", None).await.unwrap();
        let e = bob.command(Command::Alarm { on: false }).await.unwrap_err();
        assert!(e.to_string().contains("viewer role cannot command"), "{e}");
        for (u, pw) in [("alice", "bob-pw"), ("mallory", "alice-pw")] {
            let e = Client::login(&addr, u, pw, None).await.unwrap_err();
            assert!(
                e.to_string().contains("unknown user or wrong password"),
                "{e}"
            );
        }
        // HTTP: a session per login, roles per site
        let login = |u: &str, pw: &str| format!(r#"{{"user":"{u}","password":"{pw}"}}"#);
        let (st, h, body) = request(
            &http,
            "POST",
            "/api/login",
            &[],
            Some(&login("alice", "alice-pw")),
        )
        .await;
        assert_eq!(st, 200, "{body}");
        let set = &h.iter().find(|(k, _)| k == "set-cookie").unwrap().1;
        assert!(
            set.contains("HttpOnly") && set.contains("SameSite=Strict"),
            "{set}"
        );
        let session = set.split(';').next().unwrap().to_string();
        assert!(
            !session.contains("alice-pw") && session.len() > 64,
            "{session}"
        );
        let cookie = [("Cookie", session.as_str())];
        let off = r#"{"cmd":"alarm","on":false}"#;
        let (st, _, body) =
            request(&http, "POST", "/api/command?site=hq", &cookie, Some(off)).await;
        assert_eq!(st, 200, "{body}");
        let (st, _, body) =
            request(&http, "POST", "/api/command?site=annex", &cookie, Some(off)).await;
        assert_eq!(st, 403, "an operator of another site: {body}");
        let foreign = [
            ("Cookie", session.as_str()),
            ("Origin", "http://evil.example"),
        ];
        let (st, _, body) =
            request(&http, "POST", "/api/command?site=hq", &foreign, Some(off)).await;
        assert_eq!(st, 403, "another origin: {body}");
        let (st, _, body) = request(&http, "GET", "/api/sites", &cookie, None).await;
        assert_eq!((st, body.as_str()), (200, r#"["hq"]"#), "only her sites");
        // the snapshot tells provisioned nodes from those bound at their first report
        let (mut east, _) = Raw::gateway(&addr, "east", EAST).await;
        east.send(&readings(1, 1, 1.0, &[1])).await;
        assert!(matches!(east.recv().await, Some(Down::Ack { .. })));
        let (mut west, _) = Raw::gateway(&addr, "west", WEST).await;
        west.send(&readings(1, 1, 1.0, &[7])).await;
        assert!(matches!(west.recv().await, Some(Down::Ack { .. })));
        let (st, _, body) = request(&http, "GET", "/api/snapshot?site=hq", &cookie, None).await;
        assert_eq!(st, 200, "{body}");
        let snap: serde_json::Value = serde_json::from_str(&body).unwrap();
        let binding = |n: u64| {
            snap["nodes"]
                .as_array()
                .unwrap()
                .iter()
                .find(|v| v["node"] == n)
                .map(|v| v["binding"].clone())
        };
        assert_eq!(binding(1), Some(serde_json::json!("provisioned")), "{snap}");
        assert_eq!(
            binding(7),
            Some(serde_json::json!("first_report")),
            "{snap}"
        );
        let (st, _, _) = request(&http, "POST", "/api/logout", &cookie, Some("{}")).await;
        assert_eq!(st, 200);
        let (st, _, _) = request(&http, "POST", "/api/command?site=hq", &cookie, Some(off)).await;
        assert_eq!(st, 401, "a revoked session");
        let (st, _, _) = request(
            &http,
            "POST",
            "/api/login",
            &[],
            Some(&login("bob", "nope")),
        )
        .await;
        assert_eq!(st, 401);
        let (st, h, _) = request(
            &http,
            "POST",
            "/api/login",
            &[],
            Some(&login("bob", "bob-pw")),
        )
        .await;
        assert_eq!(st, 200);
        let set = &h.iter().find(|(k, _)| k == "set-cookie").unwrap().1;
        let bob_cookie = [("Cookie", set.split(';').next().unwrap())];
        let (st, _, body) = request(
            &http,
            "POST",
            "/api/command?site=hq",
            &bob_cookie,
            Some(off),
        )
        .await;
        assert_eq!(st, 403, "a viewer at hq: {body}");
        let big = format!(r#"{{"user":"{}","password":"x"}}"#, "a".repeat(20 << 10));
        let (st, _, _) = request(&http, "POST", "/api/login", &[], Some(&big)).await;
        assert_eq!(st, 413, "the body limit");
        drop((alice, bob));
        server.shutdown().await.unwrap();
    });
    // the audit log names the person behind each command
    assert!(store_peer_has(&dir, "alice (", "done"));
    assert!(store_peer_has(&dir, "bob (", "refused"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Whether some logged command of `status` has a peer that names `who`.
fn store_peer_has(dir: &std::path::Path, who: &str, status: &str) -> bool {
    let c = rusqlite::Connection::open(dir.join("fire.db")).unwrap();
    c.query_row(
        "SELECT COUNT(*) FROM commands WHERE peer LIKE ?1 AND status = ?2",
        [format!("%{who}%"), status.to_string()],
        |r| r.get::<_, i64>(0),
    )
    .unwrap()
        > 0
}

/// A store that fails every commit does not hold the server up for ever: once it is told to
/// stop, the database thread gives up (nothing of the failed batch was acknowledged) and
/// shutdown returns the store's error.
#[test]
fn a_server_with_a_broken_store_still_shuts_down() {
    let faults = Faults::default();
    rt().block_on(async {
        let f = faults.clone();
        let site =
            Site::start_with("broken-store", ScenarioKind::Normal, 20.0, |c| c.faults = f).await;
        assert!(wait_for(|| site.gateway.stats().readings_acknowledged > 0, 10.0).await);
        faults.fail_next(u32::MAX);
        let acked = site.gateway.stats().readings_acknowledged;
        tokio::time::sleep(Duration::from_secs(2)).await;
        let later = site.gateway.stats();
        assert!(later.readings_produced > 0);
        assert!(
            later.readings_acknowledged <= acked + 19,
            "acknowledged while every commit fails: {acked} → {later:?}"
        );
        let Site {
            server, gateway, ..
        } = site;
        gateway.stop(Duration::from_millis(100)).await;
        let started = Instant::now();
        let r = tokio::time::timeout(Duration::from_secs(30), server.shutdown())
            .await
            .expect("shutdown returned");
        assert!(r.is_err(), "the store's error is reported");
        assert!(r.unwrap_err().to_string().contains("injected"));
        println!("shutdown with a broken store took {:?}", started.elapsed());
    });
}
