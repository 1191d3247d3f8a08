//! Server throughput and alarm latency on loopback, 1,000 simulated nodes.
//!
//! - `ingest/batch-1000`: one gateway line of 1,000 readings (one poll of a 1,000-node site),
//!   sent and awaited until its acknowledgement (committed to SQLite, WAL, synchronous FULL);
//! - `ingest/pipelined-10x1000`: ten such lines in flight, until the last acknowledgement
//!   (a gateway replaying its spool);
//! - `alarm/reading-to-watcher`: a reading that confirms a fire, from the gateway's write to
//!   a watching client's receipt of the alarm event.
//!
//! - `mqtt/4-sites-x-1000`: four sites' 1,000-reading batches published to a real Mosquitto,
//!   until the server's four acks come back through it (skipped without `/usr/sbin/mosquitto`).
//!
//! The alarm latency's percentiles (p50, p99 over 1,000 alarms) are written to
//! `target/criterion/fire-wsn-extra.json`, which `cargo xtask bench` adds to the table.
#![allow(missing_docs)]
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fire_wsn::client::Client;
use fire_wsn::frame::Record;
use fire_wsn::proto::{self, Command, Down, Hello, Reading, Up};
use fire_wsn::server::{Server, ServerConfig, Tokens};
use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};

struct Gw {
    rd: tokio::io::Lines<BufReader<OwnedReadHalf>>,
    wr: OwnedWriteHalf,
    seq: u64,
}

impl Gw {
    async fn connect(addr: &str) -> Gw {
        Self::named(addr, "bench").await
    }

    async fn named(addr: &str, name: &str) -> Gw {
        let s = TcpStream::connect(addr).await.unwrap();
        s.set_nodelay(true).unwrap();
        let (rd, mut wr) = s.into_split();
        let hello = Up::Hello {
            hello: Hello::Gateway,
            token: "g".into(),
            gateway: Some(name.into()),
            user: None,
        };
        wr.write_all(proto::line(&hello).as_bytes()).await.unwrap();
        let mut rd = BufReader::new(rd).lines();
        rd.next_line().await.unwrap().unwrap();
        Gw { rd, wr, seq: 0 }
    }

    fn batch(&mut self, records: &[Record], t: f64) -> String {
        let readings = records
            .iter()
            .map(|r| {
                self.seq += 1;
                Reading {
                    seq: self.seq,
                    t,
                    record: *r,
                }
            })
            .collect();
        proto::line(&Up::Readings { readings, epoch: 0 })
    }

    async fn until_ack(&mut self, seq: u64) {
        while let Some(l) = self.rd.next_line().await.unwrap() {
            if let Ok(Down::Ack { seq: s, .. }) = serde_json::from_str(&l)
                && s >= seq
            {
                return;
            }
        }
        panic!("connection closed");
    }
}

fn bench(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let dir = std::env::temp_dir().join(format!("fire-wsn-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let tokens = Tokens {
        gateway: Some("g".into()),
        operator: Some("o".into()),
        viewer: None,
    };
    let server = rt
        .block_on(Server::start(ServerConfig {
            plaintext: true,
            ..ServerConfig::new("127.0.0.1:0", dir.join("bench.db"), tokens)
        }))
        .unwrap();
    let addr = server.local_addr().to_string();
    // one poll of a 1,000-node site, as the coordinator reports it
    let b = Building::large(1000).unwrap();
    let s = Scenario::new(ScenarioKind::Normal, &b);
    let mut coord = Coordinator::new(Environment::new(b, s), Radio::default());
    let records: Vec<Record> = (0..1000).map(|i| coord.sample(i, 10.0)).collect();
    let mut gw = rt.block_on(Gw::connect(&addr));
    let now = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64()
    };

    let mut g = c.benchmark_group("ingest");
    g.throughput(Throughput::Elements(1000));
    g.bench_function("batch-1000", |bch| {
        bch.iter(|| {
            let line = gw.batch(&records, now());
            let top = gw.seq;
            rt.block_on(async {
                gw.wr.write_all(line.as_bytes()).await.unwrap();
                gw.until_ack(top).await;
            });
        })
    });
    g.throughput(Throughput::Elements(10_000));
    g.bench_function("pipelined-10x1000", |bch| {
        bch.iter(|| {
            let lines: Vec<String> = (0..10).map(|_| gw.batch(&records, now())).collect();
            let top = gw.seq;
            rt.block_on(async {
                for l in &lines {
                    gw.wr.write_all(l.as_bytes()).await.unwrap();
                }
                gw.until_ack(top).await;
            });
        })
    });
    g.finish();

    // alarm latency: a hot node, two readings (the rule confirms on the second), the event at
    // a watcher; then the operator resets it so the next round raises a new one
    let mut watcher = rt.block_on(Client::connect(&addr, "o")).unwrap();
    rt.block_on(watcher.send(&Up::Watch)).unwrap();
    let mut operator = rt.block_on(Client::connect(&addr, "o")).unwrap();
    let hot = Record {
        node: 60_000,
        temperature_c: Some(90.0),
        ..records[0]
    };
    // reading times strictly increase (the detector ignores readings older than its last)
    let mut t = now() + 1e6;
    let mut one_alarm = |gw: &mut Gw| -> Duration {
        t += 2.0;
        let first = gw.batch(&[hot], t);
        let second = gw.batch(&[hot], t + 1.0);
        rt.block_on(async {
            gw.wr.write_all(first.as_bytes()).await.unwrap();
            let start = Instant::now();
            gw.wr.write_all(second.as_bytes()).await.unwrap();
            let id = loop {
                if let Some(Down::Event { event }) = watcher.recv().await.unwrap()
                    && event.node == Some(hot.node)
                    && event.class == fire_wsn::detect::Class::Alarm
                    && event.state == fire_wsn::detect::EventState::Active
                {
                    break event.id;
                }
            };
            let took = start.elapsed();
            operator.command(Command::Reset { id }).await.unwrap();
            took
        })
    };
    let mut samples: Vec<f64> = (0..1000)
        .map(|_| one_alarm(&mut gw).as_secs_f64() * 1e3)
        .collect();
    samples.sort_by(f64::total_cmp);
    let (p50, p99, max) = (
        quantile(&samples, 0.5),
        quantile(&samples, 0.99),
        samples[samples.len() - 1],
    );
    println!("alarm latency over 1000 alarms: p50 {p50:.2} ms, p99 {p99:.2} ms, max {max:.2} ms");
    let mut notes = vec![
        serde_json::json!({"what": "alarm latency p50 (reading written → watcher has the event), 1000 alarms, idle", "value": format!("{p50:.2} ms")}),
        serde_json::json!({"what": "alarm latency p99, idle", "value": format!("{p99:.2} ms")}),
        serde_json::json!({"what": "alarm latency max, idle", "value": format!("{max:.2} ms")}),
    ];
    // the same under ingest load: another gateway's 1,000-node site sending a poll's batch
    // every 100 ms (10,000 readings/s, twenty times a 1,000-node site polled every 2 s), each
    // awaited until acknowledged
    let load_records: Vec<Record> = records
        .iter()
        .enumerate()
        .map(|(i, r)| Record {
            node: 20_000 + i as u16,
            ..*r
        })
        .collect();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let loaded = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let load = {
        let (addr, stop, loaded) = (addr.clone(), stop.clone(), loaded.clone());
        rt.spawn(async move {
            let mut lg = Gw::named(&addr, "load").await;
            let mut tick = tokio::time::interval(Duration::from_millis(100));
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                tick.tick().await;
                let line = lg.batch(&load_records, now());
                let top = lg.seq;
                lg.wr.write_all(line.as_bytes()).await.unwrap();
                lg.until_ack(top).await;
                loaded.fetch_add(1000, std::sync::atomic::Ordering::Relaxed);
            }
        })
    };
    let started = Instant::now();
    let mut under: Vec<f64> = (0..300)
        .map(|_| one_alarm(&mut gw).as_secs_f64() * 1e3)
        .collect();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    rt.block_on(load).unwrap();
    let rate =
        loaded.load(std::sync::atomic::Ordering::Relaxed) as f64 / started.elapsed().as_secs_f64();
    under.sort_by(f64::total_cmp);
    let (l50, l99) = (quantile(&under, 0.5), quantile(&under, 0.99));
    println!(
        "alarm latency under ingest load ({rate:.0} readings/s stored): p50 {l50:.2} ms, p99 {l99:.2} ms"
    );
    notes.push(serde_json::json!({"what": format!("alarm latency p50 under ingest load ({rate:.0} readings/s from a second 1,000-node gateway), 300 alarms"), "value": format!("{l50:.2} ms")}));
    notes.push(serde_json::json!({"what": "alarm latency p99 under ingest load", "value": format!("{l99:.2} ms")}));
    mqtt(c, &rt, &dir, &records, &mut notes);
    let extra = serde_json::json!({ "notes": notes });
    // cargo runs benches in the package's folder; the workspace's target is two levels up
    let target = std::env::var("CARGO_TARGET_DIR").unwrap_or_else(|_| "../../target".into());
    let out = std::path::Path::new(&target).join("criterion");
    let _ = std::fs::create_dir_all(&out);
    let _ = std::fs::write(
        out.join("fire-wsn-extra.json"),
        serde_json::to_string_pretty(&extra).unwrap(),
    );
    let mut g = c.benchmark_group("alarm");
    g.sample_size(30);
    g.bench_function("reading-to-watcher", |bch| {
        bch.iter_custom(|n| (0..n).map(|_| one_alarm(&mut gw)).sum())
    });
    g.finish();
    rt.block_on(server.shutdown()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// Milliseconds at quantile `q` of sorted samples.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Through a real Mosquitto (skipped without one): four sites' gateways publishing 1,000-reading
/// batches until the server's acks come back through the broker, and the alarm latency from a
/// gateway's publish to a subscriber of `site/<site>/events`.
fn mqtt(
    c: &mut Criterion,
    rt: &tokio::runtime::Runtime,
    dir: &std::path::Path,
    records: &[Record],
    notes: &mut Vec<serde_json::Value>,
) {
    use fire_wsn::mqtt::{MqttConfig, gateway_topic};
    use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};
    let Some(bin) = mosquitto::binary() else {
        println!("no /usr/sbin/mosquitto: MQTT benchmarks skipped");
        return;
    };
    let broker = mosquitto::Broker::start(&bin, &dir.join("broker"));
    let tokens = Tokens {
        gateway: Some("g".into()),
        operator: Some("o".into()),
        viewer: None,
    };
    let server = rt
        .block_on(Server::start(ServerConfig {
            site: "own".into(),
            mqtt: Some(MqttConfig::new(&broker.addr, "bench-server")),
            sites: ["a", "b", "c", "d"].map(String::from).to_vec(),
            plaintext: true,
            ..ServerConfig::new("127.0.0.1:0", dir.join("mqtt.db"), tokens)
        }))
        .unwrap();
    let port: u16 = broker.addr.rsplit(':').next().unwrap().parse().unwrap();
    let mut o = MqttOptions::new("bench-gateways", "127.0.0.1", port);
    o.set_max_packet_size(8 << 20, 8 << 20);
    o.set_inflight(100);
    let (client, mut el) = AsyncClient::new(o, 1024);
    let mut n = rumqttc::NetworkOptions::new();
    n.set_tcp_nodelay(true);
    el.set_network_options(n);
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<(String, bytes::Bytes)>();
    rt.spawn(async move {
        loop {
            match el.poll().await {
                Ok(Event::Incoming(Packet::Publish(p))) => {
                    let _ = tx.send((p.topic, p.payload));
                }
                Ok(_) => {}
                Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
            }
        }
    });
    rt.block_on(async {
        client
            .subscribe("site/+/gateway/+/down", QoS::AtLeastOnce)
            .await
            .unwrap();
        client
            .subscribe("site/+/events", QoS::AtLeastOnce)
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;
    });
    let sites = ["a", "b", "c", "d"];
    let mut seq = [0u64; 4];
    let mut publish = |k: usize, rs: &[Record], t: f64| -> u64 {
        let readings = rs
            .iter()
            .map(|r| {
                seq[k] += 1;
                Reading {
                    seq: seq[k],
                    t,
                    record: *r,
                }
            })
            .collect();
        let line = proto::line(&Up::Readings { readings, epoch: 0 });
        let topic = gateway_topic(sites[k], "gw", "up");
        rt.block_on(client.publish(topic, QoS::AtLeastOnce, false, line))
            .unwrap();
        seq[k]
    };
    let mut acked = [0u64; 4];
    let mut until_acked =
        |want: &[u64; 4], rx: &mut tokio::sync::mpsc::UnboundedReceiver<(String, bytes::Bytes)>| {
            rt.block_on(async {
                while acked.iter().zip(want).any(|(a, w)| a < w) {
                    let (topic, body) = rx.recv().await.unwrap();
                    if let Some(k) = sites
                        .iter()
                        .position(|s| topic == gateway_topic(s, "gw", "down"))
                        && let Ok(Down::Ack { seq, .. }) = serde_json::from_slice(&body)
                    {
                        acked[k] = acked[k].max(seq);
                    }
                }
            })
        };
    let mut t = 1e6;
    let mut g = c.benchmark_group("mqtt");
    g.throughput(Throughput::Elements(4000));
    g.bench_function("4-sites-x-1000", |bch| {
        bch.iter(|| {
            t += 2.0;
            let want: [u64; 4] = std::array::from_fn(|k| publish(k, records, t));
            until_acked(&want, &mut rx);
        })
    });
    g.finish();
    // alarm latency: a fresh node per round at site a (no reset needed), two hot readings
    let mut lat = Vec::new();
    for i in 0..300u16 {
        let hot = Record {
            node: 50_000 + i,
            temperature_c: Some(90.0),
            ..records[0]
        };
        t += 2.0;
        publish(0, &[hot], t);
        let start = Instant::now();
        publish(0, &[hot], t + 1.0);
        rt.block_on(async {
            loop {
                let (topic, body) = rx.recv().await.unwrap();
                if topic == "site/a/events"
                    && let Ok(e) = serde_json::from_slice::<fire_wsn::detect::Event>(&body)
                    && e.node == Some(hot.node)
                    && e.class == fire_wsn::detect::Class::Alarm
                {
                    break;
                }
            }
        });
        lat.push(start.elapsed().as_secs_f64() * 1e3);
    }
    lat.sort_by(f64::total_cmp);
    let (p50, p99) = (quantile(&lat, 0.5), quantile(&lat, 0.99));
    println!("MQTT alarm latency over 300 alarms: p50 {p50:.2} ms, p99 {p99:.2} ms");
    notes.push(serde_json::json!({"what": "MQTT alarm latency p50 (gateway publish → subscriber of site/<site>/events), 300 alarms", "value": format!("{p50:.2} ms")}));
    notes.push(
        serde_json::json!({"what": "MQTT alarm latency p99", "value": format!("{p99:.2} ms")}),
    );
    rt.block_on(server.shutdown()).unwrap();
    drop(broker);
}

#[path = "../tests/common/mosquitto.rs"]
mod mosquitto;

criterion_group!(benches, bench);
criterion_main!(benches);
