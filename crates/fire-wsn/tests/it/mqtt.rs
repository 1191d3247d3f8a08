//! Many sites through a real Mosquitto on loopback: one server, three simulated monasteries
//! (the same node addresses at every site), a broker killed and restarted mid-run.
//! `.ci/run` installs Debian's `mosquitto` and sets `FIRE_WSN_REQUIRE_MQTT=1`; elsewhere a
//! missing broker skips the test with a message.
use std::time::Duration;

use fire_wsn::clock::Clock;
use fire_wsn::detect::Class;
use fire_wsn::gateway::{Gateway, GatewayConfig};
use fire_wsn::mqtt::MqttConfig;
use fire_wsn::server::{Server, ServerConfig};
use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
use fire_wsn::store::Store;

use crate::mosquitto::{self, Broker};
#[cfg(feature = "mqtt-tls")]
use crate::site::certificates;
use crate::site::{GATEWAY, engine_for, scratch, tokens, wait_for};

fn broker_or_skip() -> Option<std::path::PathBuf> {
    let b = mosquitto::binary();
    if b.is_none() {
        assert!(
            std::env::var_os("FIRE_WSN_REQUIRE_MQTT").is_none(),
            "FIRE_WSN_REQUIRE_MQTT is set but /usr/sbin/mosquitto is missing"
        );
        eprintln!("skipped: no /usr/sbin/mosquitto (apt-get install mosquitto)");
    }
    b
}

/// A gateway named `gw1` at `site` publishing through `m`, polling a simulated monastery.
fn gateway(
    m: MqttConfig,
    site: &str,
    kind: ScenarioKind,
    clock: Clock,
    dir: &std::path::Path,
) -> (
    Gateway,
    tokio::task::JoinHandle<std::io::Result<Coordinator>>,
) {
    let b = Building::monastery();
    let coord = Coordinator::new(
        Environment::new(b.clone(), Scenario::new(kind, &b)),
        Radio::default(),
    );
    let (ours, theirs) = tokio::io::duplex(1 << 16);
    let sim = tokio::spawn(fire_wsn::sim::serve(coord, clock, theirs, 0));
    let g = Gateway::start(
        GatewayConfig {
            name: "gw1".into(),
            site: site.into(),
            clock,
            mqtt: Some(m),
            ..GatewayConfig::new("", GATEWAY, dir.join(format!("spool-{site}")))
        },
        ours,
    )
    .unwrap();
    (g, sim)
}

fn stored(dir: &std::path::Path, site: &str) -> Vec<u64> {
    Store::open_read_only(&dir.join(format!("fire-{site}.db")))
        .and_then(|s| s.sequences("gw1"))
        .unwrap_or_default()
}

#[test]
fn three_sites_through_a_broker_that_is_killed_lose_no_acknowledged_reading() {
    let Some(bin) = broker_or_skip() else { return };
    let dir = scratch("mqtt-sites");
    let mut broker = Broker::start(&bin, &dir.join("broker"));
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let clock = Clock::simulated(20.0);
        let b = Building::monastery();
        let server = Server::start(ServerConfig {
            engine: engine_for(&b),
            clock,
            site: "hq".into(),
            mqtt: Some(MqttConfig::new(&broker.addr, "fire-wsn-server-test")),
            http: Some("127.0.0.1:0".into()),
            sites: vec!["lhasa".into(), "shigatse".into(), "gyantse".into()],
            plaintext: true,
            ..ServerConfig::new("127.0.0.1:0", dir.join("fire.db"), tokens())
        })
        .await
        .unwrap();
        let sites = [
            ("lhasa", ScenarioKind::Flaming),
            ("shigatse", ScenarioKind::Normal),
            ("gyantse", ScenarioKind::ButterLamps),
        ];
        let mut gws = Vec::new();
        for (s, k) in sites {
            let m = MqttConfig::new(&broker.addr, format!("gw-{s}"));
            gws.push((s, gateway(m, s, k, clock, &dir)));
        }
        // a publisher on a site the server was not configured for: no site is opened
        let m = MqttConfig::new(&broker.addr, "gw-intruder");
        let (intruder, _) = gateway(m, "intruder", ScenarioKind::Flaming, clock, &dir);
        let all_arrived = || sites.iter().all(|(s, _)| !stored(&dir, s).is_empty());
        assert!(
            wait_for(all_arrived, 20.0).await,
            "every site's readings reach its database"
        );
        // the intruder has polled and published too (its first poll may come after the
        // other sites' readings arrived)
        assert!(
            wait_for(|| intruder.stats().readings_produced > 0, 20.0).await,
            "the intruder's gateway produced no reading: {:?}",
            intruder.stats()
        );
        let st = intruder.stop(Duration::from_millis(100)).await;
        assert!(
            st.readings_produced > 0 && st.readings_acknowledged == 0,
            "{st:?}"
        );
        assert!(
            !dir.join("fire-intruder.db").exists(),
            "no database for an unconfigured site"
        );
        let mut names = server.sites();
        names.sort();
        assert_eq!(names, ["gyantse", "hq", "lhasa", "shigatse"]);
        // the dashboard's API lists them and shows each site's own nodes
        let web = server.http_addr().unwrap().to_string();
        let get = |path: &str| {
            let (w, p) = (web.clone(), path.to_string());
            tokio::task::spawn_blocking(move || {
                crate::browser::http(&w, "GET", &p, None, Some(crate::site::OPERATOR))
            })
        };
        let (st, sites_json) = get("/api/sites").await.unwrap();
        assert_eq!(st, 200);
        assert_eq!(sites_json.as_array().unwrap().len(), 4, "{sites_json}");
        let (st, snap) = get("/api/snapshot?site=shigatse").await.unwrap();
        assert_eq!(st, 200);
        assert_eq!(snap["site"], "shigatse");
        assert_eq!(snap["nodes"].as_array().unwrap().len(), 19);
        assert_eq!(snap["gateways"], serde_json::json!(["gw1"]));

        // what the server has acknowledged before the broker dies is already stored
        let acked_before: Vec<u64> = gws
            .iter()
            .map(|(_, (g, _))| g.stats().readings_acknowledged)
            .collect();
        broker.kill();
        tokio::time::sleep(Duration::from_millis(1500)).await; // the gateways spool meanwhile
        broker.restart();
        let before = stored(&dir, "lhasa").len();
        assert!(
            wait_for(|| stored(&dir, "lhasa").len() > before + 19, 20.0).await,
            "readings flow again after the broker's restart"
        );
        // the fire (at 60 simulated seconds) raises its alarm and the server switches the
        // speakers on through the broker
        let lhasa = &gws[0].1.0;
        assert!(
            wait_for(|| lhasa.stats().commands >= 1, 30.0).await,
            "the speaker command reached lhasa's gateway"
        );
        for (i, (site, (g, sim))) in gws.into_iter().enumerate() {
            let st = g.stop(Duration::from_secs(30)).await;
            let _ = sim.await;
            let seqs = stored(&dir, site);
            assert!(st.readings_acknowledged >= acked_before[i]);
            assert_eq!(
                st.readings_acknowledged, st.readings_produced,
                "{site}: {st:?}"
            );
            let want: Vec<u64> = (1..=st.readings_produced).collect();
            assert_eq!(seqs, want, "{site}: every reading stored exactly once");
            assert!(st.reconnects >= 1, "{site} reconnected: {st:?}");
            if site == "lhasa" {
                // the fire switched the speakers on: a command down through the broker,
                // executed by the gateway
                assert!(st.commands >= 1, "{st:?}");
            }
            eprintln!("{site}: {st:?}");
        }
        server.shutdown().await.unwrap();
        // sites share nothing: only the burning one alarmed (same addresses everywhere)
        for (s, k) in sites {
            let store = Store::open_read_only(&dir.join(format!("fire-{s}.db"))).unwrap();
            let alarms = store
                .events()
                .unwrap()
                .into_iter()
                .filter(|e| e.class == Class::Alarm)
                .count();
            assert_eq!(
                alarms > 0,
                k == ScenarioKind::Flaming,
                "{s}: {alarms} alarms"
            );
        }
    });
    drop(broker);
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(feature = "mqtt-tls")]
#[test]
fn a_site_over_tls_is_stored_and_plain_or_wrongly_trusting_gateways_are_not() {
    let Some(bin) = broker_or_skip() else { return };
    let dir = scratch("mqtt-tls");
    let [ca, cert, key] = certificates(&dir, "good");
    let other_ca = {
        let d = dir.join("other");
        std::fs::create_dir_all(&d).unwrap();
        certificates(&d, "other")[0].clone()
    };
    let tls = format!(
        "cafile {}\ncertfile {}\nkeyfile {}\n",
        ca.display(),
        cert.display(),
        key.display()
    );
    let broker = Broker::start_with(&bin, &dir.join("broker"), &tls);
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let clock = Clock::simulated(20.0);
        let trusted = |id: &str, ca: Option<&std::path::Path>| MqttConfig {
            ca: ca.map(std::path::Path::to_path_buf),
            ..MqttConfig::new(&broker.addr, id)
        };
        let server = Server::start(ServerConfig {
            clock,
            site: "hq".into(),
            mqtt: Some(trusted("server-tls", Some(&ca))),
            sites: vec!["secure".into(), "plain".into(), "wrong".into()],
            plaintext: true,
            ..ServerConfig::new("127.0.0.1:0", dir.join("fire.db"), tokens())
        })
        .await
        .unwrap();
        let start =
            |site: &str, m: MqttConfig| gateway(m, site, ScenarioKind::Normal, clock, &dir).0;
        let good = start("secure", trusted("gw-secure", Some(&ca)));
        let plain = start("plain", trusted("gw-plain", None));
        let wrong = start("wrong", trusted("gw-wrong", Some(&other_ca)));
        assert!(
            wait_for(|| good.stats().readings_acknowledged >= 57, 20.0).await,
            "readings over TLS acknowledged: {:?}",
            good.stats()
        );
        let st = good.stop(Duration::from_secs(30)).await;
        assert_eq!(st.readings_acknowledged, st.readings_produced, "{st:?}");
        assert_eq!(stored(&dir, "secure").len() as u64, st.readings_produced);
        for (site, g) in [("plain", plain), ("wrong", wrong)] {
            let st = g.stop(Duration::from_millis(100)).await;
            assert!(st.readings_produced > 0);
            assert_eq!(st.readings_acknowledged, 0, "{site}: {st:?}");
            assert!(stored(&dir, site).is_empty(), "{site}");
        }
        server.shutdown().await.unwrap();
    });
    drop(broker);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Whoever may publish on a gateway's `down` topic still cannot command it: an unsigned
/// command, one signed with another secret and a replay of a valid one are refused (the valve
/// stays shut); the valid one runs once.
#[test]
fn forged_and_replayed_commands_on_the_broker_are_not_executed() {
    use fire_wsn::frame::{Agent, Control};
    use fire_wsn::proto::{self, Down};
    use rumqttc::{AsyncClient, MqttOptions, QoS};
    let Some(bin) = broker_or_skip() else { return };
    let dir = scratch("mqtt-forged");
    let broker = Broker::start(&bin, &dir.join("broker"));
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let clock = Clock::simulated(20.0);
        let m = MqttConfig::new(&broker.addr, "gw-forged");
        let (gw, sim) = gateway(m, "lhasa", ScenarioKind::Normal, clock, &dir);
        let (host, port) = broker.addr.rsplit_once(':').unwrap();
        let mut o = MqttOptions::new("intruder", host, port.parse().unwrap());
        o.set_keep_alive(Duration::from_secs(5));
        let (intruder, mut el) = AsyncClient::new(o, 16);
        // the intruder's event loop: a failed poll (a connection the broker has not accepted
        // yet) is retried, as a real client would, so that its publishes are not dropped
        tokio::spawn(async move {
            loop {
                if let Err(e) = el.poll().await {
                    eprintln!("intruder's MQTT connection: {e}; retrying");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        });
        // the gateway is subscribed once its first readings went out
        assert!(wait_for(|| gw.stats().readings_produced > 0, 10.0).await);
        tokio::time::sleep(Duration::from_millis(500)).await;
        let b = Building::monastery();
        let (target, forged_at) = (b.nodes[3].addr, b.nodes[4].addr);
        let control = Control::Extinguish {
            agent: Agent::Powder,
        };
        let expires_ms = proto::unix_ms() + 30_000;
        let command = |id, addr, mac: String| {
            proto::line(&Down::Command {
                id,
                addr,
                control,
                expires_ms,
                mac,
            })
        };
        let valid = proto::command_mac(GATEWAY, "gw1", 1, target, &control, expires_ms);
        let other = proto::command_mac("not-the-secret", "gw1", 2, forged_at, &control, expires_ms);
        let down = fire_wsn::mqtt::gateway_topic("lhasa", "gw1", "down");
        for line in [
            command(3, forged_at, String::new()),
            command(2, forged_at, other),
            command(1, target, valid.clone()),
            command(1, target, valid),
        ] {
            intruder
                .publish(&down, QoS::AtLeastOnce, false, line)
                .await
                .unwrap();
        }
        assert!(
            wait_for(|| gw.stats().commands_refused >= 3, 10.0).await,
            "{:?}",
            gw.stats()
        );
        let st = gw.stop(Duration::from_millis(100)).await;
        assert_eq!((st.commands, st.commands_refused), (1, 3), "{st:?}");
        let coord = sim.await.unwrap().unwrap();
        assert_eq!(
            coord.released(target),
            Some(Agent::Powder),
            "the signed one ran"
        );
        assert_eq!(coord.released(forged_at), None, "no forged command ran");
    });
    drop(broker);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shipped ACL (`deploy/mosquitto.acl`) with per-gateway broker users: gateway gw1's
/// readings are stored; another gateway's user can neither publish readings on gw1's `up` nor
/// read gw1's `down`; an anonymous client is refused by the broker.
#[test]
fn the_shipped_acl_lets_a_gateway_write_only_its_own_topics() {
    use fire_wsn::proto::{self, Reading, Up};
    use rumqttc::{AsyncClient, MqttOptions, QoS};
    let Some(bin) = broker_or_skip() else { return };
    let dir = scratch("mqtt-acl");
    let passwd = dir.join("passwd");
    for (i, user) in ["fire-server", "lhasa-gw1", "lhasa-gw2"].iter().enumerate() {
        let mut c = std::process::Command::new("mosquitto_passwd");
        if i == 0 {
            c.arg("-c");
        }
        let st = c
            .args(["-b"])
            .arg(&passwd)
            .args([user.to_string(), format!("pw-{user}")])
            .status()
            .expect("mosquitto_passwd");
        assert!(st.success());
    }
    let acl = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/mosquitto.acl");
    let extra = format!(
        "allow_anonymous false\npassword_file {}\nacl_file {}\n",
        passwd.display(),
        acl.display()
    );
    let broker = Broker::start_with(&bin, &dir.join("broker"), &extra);
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let clock = Clock::simulated(20.0);
        let as_user = |id: &str, user: &str| MqttConfig {
            credentials: Some((user.into(), format!("pw-{user}"))),
            ..MqttConfig::new(&broker.addr, id)
        };
        let server = Server::start(ServerConfig {
            clock,
            site: "hq".into(),
            sites: vec!["lhasa".into()],
            mqtt: Some(as_user("server-acl", "fire-server")),
            plaintext: true,
            ..ServerConfig::new("127.0.0.1:0", dir.join("fire.db"), tokens())
        })
        .await
        .unwrap();
        let (gw, _sim) = gateway(
            as_user("gw1-acl", "lhasa-gw1"),
            "lhasa",
            ScenarioKind::Normal,
            clock,
            &dir,
        );
        assert!(
            wait_for(|| gw.stats().readings_acknowledged >= 57, 20.0).await,
            "gw1 through the ACL: {:?}",
            gw.stats()
        );
        // gw2's user on gw1's topics
        let (host, port) = broker.addr.rsplit_once(':').unwrap();
        let mut o = MqttOptions::new("gw2-acl", host, port.parse().unwrap());
        o.set_credentials("lhasa-gw2", "pw-lhasa-gw2");
        let (other, mut el) = AsyncClient::new(o, 16);
        let (seen_tx, mut seen) = tokio::sync::mpsc::unbounded_channel();
        tokio::spawn(async move {
            while let Ok(ev) = el.poll().await {
                if let rumqttc::Event::Incoming(rumqttc::Packet::Publish(p)) = ev {
                    let _ = seen_tx.send(p.topic);
                }
            }
        });
        let down = fire_wsn::mqtt::gateway_topic("lhasa", "gw1", "down");
        other.subscribe(&down, QoS::AtLeastOnce).await.unwrap();
        let forged = Up::Readings {
            readings: vec![Reading {
                seq: 1_000_000_000,
                t: 1.0,
                record: fire_wsn::frame::Record {
                    node: 1,
                    temperature_c: Some(90.0),
                    humidity_pct: None,
                    co_ppm: None,
                    smoke_pct_m: None,
                    flame: None,
                    battery_pct: None,
                },
            }],
            epoch: 0,
        };
        let up = fire_wsn::mqtt::gateway_topic("lhasa", "gw1", "up");
        other
            .publish(&up, QoS::AtLeastOnce, false, proto::line(&forged))
            .await
            .unwrap();
        // an anonymous client is turned away
        let mut a = MqttOptions::new("anonymous-acl", host, port.parse().unwrap());
        a.set_keep_alive(Duration::from_secs(5));
        let (_anon, mut ael) = AsyncClient::new(a, 4);
        let refused = tokio::time::timeout(Duration::from_secs(5), ael.poll()).await;
        assert!(matches!(refused, Ok(Err(_))), "{refused:?}");
        // gw1 keeps being served (its acks arrive on its `down`), gw2 sees none of them
        let before = gw.stats().readings_acknowledged;
        assert!(wait_for(|| gw.stats().readings_acknowledged > before + 19, 20.0).await);
        assert!(seen.try_recv().is_err(), "gw2 read gw1's down topic");
        gw.stop(Duration::from_secs(10)).await;
        server.shutdown().await.unwrap();
    });
    let seqs = stored(&dir, "lhasa");
    assert!(!seqs.is_empty());
    assert!(
        !seqs.contains(&1_000_000_000),
        "the forged reading was stored"
    );
    drop(broker);
    let _ = std::fs::remove_dir_all(&dir);
}
