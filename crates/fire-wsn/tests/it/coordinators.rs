//! The gateway against each simulated coordinator (XBee API mode 2, Z-Stack ZNP, the paper's
//! framing) over a real pseudo-terminal: readings, alarms and commands end to end; a
//! coordinator reset mid-run; commands retried over a lossy radio.
use std::time::Duration;

use fire_wsn::clock::Clock;
use fire_wsn::detect::Class;
use fire_wsn::frame::Agent;
use fire_wsn::gateway::{Gateway, GatewayConfig, GatewayStats, serial_stream};
use fire_wsn::proto::Command;
use fire_wsn::radio::CoordinatorKind;
use fire_wsn::radio::emulate::SimOptions;
use fire_wsn::server::Server;
use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
use fire_wsn::store::Store;
use serialport::{SerialPort, TTYPort};

use crate::site::{GATEWAY, OPERATOR, rt, scratch, server_config, wait_for};

struct Run {
    server: Server,
    gateway: Gateway,
    sim: tokio::task::JoinHandle<std::io::Result<Coordinator>>,
    dir: std::path::PathBuf,
}

/// A server, the simulated coordinator of `kind` on the master end of a pseudo-terminal, and
/// the gateway on its slave end.
async fn start(
    name: &str,
    kind: CoordinatorKind,
    scenario: ScenarioKind,
    radio: Radio,
    opts: SimOptions,
    speed: f64,
    engine: impl FnOnce(&mut fire_wsn::detect::EngineConfig),
) -> Run {
    let dir = scratch(name);
    let b = Building::monastery();
    let s = Scenario::new(scenario, &b);
    let clock = Clock::simulated(speed);
    let mut cfg = server_config(&dir, clock);
    engine(&mut cfg.engine);
    let server = Server::start(cfg).await.unwrap();
    let (master, slave) = TTYPort::pair().expect("a pseudo-terminal pair");
    let slave_name = slave.name().unwrap_or_default();
    println!("{kind}: coordinator on the pty master, gateway on {slave_name}");
    let coordinator_side = serial_stream(Box::new(master), "pty master").unwrap();
    let gateway_side = serial_stream(Box::new(slave), &slave_name).unwrap();
    let coord = Coordinator::new(Environment::new(b, s), radio);
    let sim = tokio::spawn(fire_wsn::radio::emulate::serve(
        kind,
        coord,
        clock,
        coordinator_side,
        opts,
    ));
    let gateway = Gateway::start(
        GatewayConfig {
            name: "site".into(),
            clock,
            coordinator: kind,
            plaintext: true,
            ..GatewayConfig::new(server.local_addr().to_string(), GATEWAY, dir.join("spool"))
        },
        gateway_side,
    )
    .unwrap();
    Run {
        server,
        gateway,
        sim,
        dir,
    }
}

impl Run {
    async fn stop(self) -> (GatewayStats, Coordinator, std::path::PathBuf) {
        let st = self.gateway.stop(Duration::from_secs(10)).await;
        self.server.shutdown().await.unwrap();
        // the coordinator ends when its line breaks; it holds the nodes' state
        let coord = tokio::time::timeout(Duration::from_secs(10), self.sim)
            .await
            .expect("the simulated coordinator stops with the line")
            .unwrap()
            .unwrap();
        (st, coord, self.dir)
    }
}

fn command_done(db: &std::path::Path, what: &str) -> bool {
    Store::open_read_only(db)
        .and_then(|s| s.commands())
        .is_ok_and(|cmds| cmds.iter().any(|c| c.1.contains(what) && c.2 == "done"))
}

/// Over each coordinator: every node's readings reach the server, a fire raises its alarm,
/// the automatic speaker command reaches the nodes and is acknowledged by them, and powder
/// released at a mural node is executed there; no frame error.
#[test]
fn the_gateway_runs_over_each_coordinator_on_a_pseudo_terminal() {
    rt().block_on(async {
        for kind in CoordinatorKind::ALL {
            let run = start(
                &format!("coordinator-{kind}"),
                kind,
                ScenarioKind::Flaming,
                Radio::default(),
                SimOptions::default(),
                20.0,
                |_| {},
            )
            .await;
            let addr = run.server.local_addr().to_string();
            let db = run.dir.join("fire.db");
            let mut op = fire_wsn::client::Client::connect(&addr, OPERATOR)
                .await
                .unwrap();
            let alarmed = || {
                Store::open_read_only(&db)
                    .and_then(|s| s.events())
                    .is_ok_and(|ev| ev.iter().any(|e| e.class == Class::Alarm))
            };
            assert!(wait_for(alarmed, 30.0).await, "{kind}: no alarm");
            assert!(
                wait_for(|| command_done(&db, "\"on\":true"), 10.0).await,
                "{kind}: speaker on not executed: {:#?}",
                Store::open_read_only(&db).unwrap().commands().unwrap()
            );
            let mural = Building::monastery()
                .nodes
                .iter()
                .find(|n| n.mural)
                .unwrap()
                .addr;
            op.command(Command::Extinguish {
                agent: Agent::Powder,
                node: mural,
            })
            .await
            .unwrap();
            assert!(
                wait_for(|| command_done(&db, "powder"), 10.0).await,
                "{kind}: powder not executed"
            );
            let (st, coord, dir) = run.stop().await;
            println!("{kind}: {st:?}");
            assert_eq!(coord.released(mural), Some(Agent::Powder), "{kind}");
            assert_eq!(st.frame_errors, 0, "{kind}");
            assert_eq!(st.spoofed, 0, "{kind}");
            let nodes = Building::monastery().nodes.len();
            assert!(
                st.readings_acknowledged >= 5 * nodes as u64,
                "{kind}: {} readings",
                st.readings_acknowledged
            );
            let store = Store::open_read_only(&dir.join("fire.db")).unwrap();
            let seen = store.last_seen().unwrap();
            assert_eq!(seen.len(), nodes, "{kind}: nodes heard from");
        }
    });
}

/// The coordinator resets (watchdog) mid-run: the gateway brings it up again (ZNP:
/// re-registers its endpoint, without which the module forwards nothing) and no reporting
/// round after the reset is lost.
#[test]
fn a_coordinator_reset_mid_run_loses_no_reading() {
    rt().block_on(async {
        for kind in [CoordinatorKind::Xbee, CoordinatorKind::Znp] {
            let opts = SimOptions {
                reset_at: Some(20.0),
                ..SimOptions::default()
            };
            let run = start(
                &format!("reset-{kind}"),
                kind,
                ScenarioKind::Normal,
                Radio::default(),
                opts,
                20.0,
                |_| {},
            )
            .await;
            // 60 simulated seconds: reports at 0, 2, …, 58
            tokio::time::sleep(Duration::from_secs(3)).await;
            let (st, _, _) = run.stop().await;
            println!("{kind}: {st:?}");
            assert!(st.coordinator_resets >= 1, "{kind}: reset not seen");
            let nodes = Building::monastery().nodes.len() as u64;
            let expected = 30 * nodes;
            assert!(
                st.readings_produced >= expected * 95 / 100,
                "{kind}: {} readings of about {expected}",
                st.readings_produced
            );
        }
    });
}

/// A radio that loses 30 % of every hop's transmissions, with no MAC retry: control frames
/// fail to be delivered (XBee Transmit Status 0x21, ZNP `AF_DATA_CONFIRM` 0xE9) and are sent
/// again; a command reported done was executed at its node, one reported failed names the
/// delivery failure and its attempts and is an output fault.
#[test]
fn undelivered_commands_are_retried() {
    rt().block_on(async {
        for kind in [CoordinatorKind::Xbee, CoordinatorKind::Znp] {
            let radio = Radio {
                hop_loss: 0.3,
                retries: 0,
                ..Radio::default()
            };
            let run = start(
                &format!("retry-{kind}"),
                kind,
                ScenarioKind::Normal,
                radio,
                SimOptions::default(),
                20.0,
                |_| {},
            )
            .await;
            let addr = run.server.local_addr().to_string();
            let db = run.dir.join("fire.db");
            let b = Building::monastery();
            // twelve nodes, one at a time
            let targets: Vec<u16> = b.nodes.iter().map(|n| n.addr).take(12).collect();
            // the server commands only nodes it has heard from
            let heard = || {
                Store::open_read_only(&db)
                    .and_then(|s| s.last_seen())
                    .is_ok_and(|seen| targets.iter().all(|t| seen.iter().any(|s| s.0 == *t)))
            };
            assert!(wait_for(heard, 30.0).await, "{kind}: targets never heard");
            let mut op = fire_wsn::client::Client::connect(&addr, OPERATOR)
                .await
                .unwrap();
            // the answer is the gateway's result: done, or the delivery failure
            let mut executed = Vec::new();
            for &node in &targets {
                let r = op
                    .command(Command::Extinguish {
                        agent: Agent::Powder,
                        node,
                    })
                    .await;
                match r {
                    Ok(_) => executed.push(node),
                    Err(e) => {
                        let e = e.to_string();
                        assert!(
                            e.contains("after 3 attempts") || e.contains("no answer"),
                            "{kind}: {e}"
                        );
                    }
                }
            }
            let (st, coord, dir) = run.stop().await;
            println!("{kind}: {st:?}");
            assert!(st.retries > 0, "{kind}: no retry");
            // each command not executed is an output fault (a latching trouble) at its node
            let events = Store::open_read_only(&dir.join("fire.db"))
                .unwrap()
                .events()
                .unwrap();
            for &node in targets.iter().filter(|n| !executed.contains(n)) {
                assert!(
                    events
                        .iter()
                        .any(|e| e.kind == fire_wsn::detect::Kind::OutputFault
                            && e.node == Some(node)
                            && e.detail.contains("extinguish powder not executed")),
                    "{kind}: no output fault for {node}"
                );
            }
            // done means released there; failed means it never arrived
            for &node in &targets {
                let released = coord.released(node) == Some(Agent::Powder);
                assert_eq!(released, executed.contains(&node), "{kind}: node {node}");
            }
            let done = executed.len();
            println!("{kind}: {done} of {} commands executed", targets.len());
            assert!(done > targets.len() / 2, "{kind}: {done} executed");
        }
    });
}

/// The daily link test, every 20 simulated seconds here: through each coordinator every node
/// acknowledges it in a normal building (the command is done, no trouble); with a node dead it
/// fails and is a `link_fault` trouble of the gateway.
#[test]
fn the_link_test_finds_a_dead_node() {
    use fire_wsn::detect::Kind;
    rt().block_on(async {
        for kind in CoordinatorKind::ALL {
            for scenario in [ScenarioKind::Normal, ScenarioKind::NodeDeath] {
                let run = start(
                    &format!("link-test-{kind}-{}", scenario.name()),
                    kind,
                    scenario,
                    Radio::default(),
                    SimOptions::default(),
                    40.0,
                    |e| e.link_test_s = 20.0,
                )
                .await;
                let db = run.dir.join("fire.db");
                // the node dies at 60 s: wait for two tests after it
                let tested = || {
                    Store::open_read_only(&db)
                        .and_then(|s| s.commands())
                        .is_ok_and(|c| {
                            c.iter()
                                .filter(|c| c.1.contains("\"test\"") && c.2 != "sent")
                                .count()
                                >= 5
                        })
                };
                assert!(
                    wait_for(tested, 30.0).await,
                    "{kind} {scenario:?}: no link tests"
                );
                let (_, _, dir) = run.stop().await;
                let store = Store::open_read_only(&dir.join("fire.db")).unwrap();
                let cmds = store.commands().unwrap();
                let tests: Vec<_> = cmds.iter().filter(|c| c.1.contains("\"test\"")).collect();
                let faults: Vec<_> = store
                    .events()
                    .unwrap()
                    .into_iter()
                    .filter(|e| e.kind == Kind::LinkFault)
                    .collect();
                println!("{kind} {scenario:?}: {tests:?}; {faults:?}");
                match scenario {
                    ScenarioKind::Normal => {
                        assert!(tests.iter().all(|c| c.2 == "done"), "{kind}: {tests:#?}");
                        assert!(faults.is_empty(), "{kind}: {faults:#?}");
                    }
                    _ => {
                        assert!(tests.iter().any(|c| c.2 == "failed"), "{kind}: {tests:#?}");
                        assert_eq!(faults.len(), 1, "{kind}: {faults:#?}");
                        assert_eq!(faults[0].gateway.as_deref(), Some("site"));
                    }
                }
            }
        }
    });
}
