//! Everything on loopback in one process: the simulated building behind its coordinator, a
//! gateway on an in-process serial link, the server with a fresh database, all on one
//! simulated clock running `speed` times faster than real time.
use std::path::PathBuf;
use std::time::Duration;

use serde::Serialize;

use crate::Error;
use crate::clock::Clock;
use crate::detect::{Class, EngineConfig, Method, Rules};
use crate::gateway::{Gateway, GatewayConfig, GatewayStats};
use crate::radio::CoordinatorKind;
use crate::radio::emulate::SimOptions;
use crate::server::{PlanNode, Server, ServerConfig, Tokens};
use crate::sim::{Building, Coordinator, Environment, Radio, RadioStats, Scenario, ScenarioKind};
use crate::store::Store;

/// What to run.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// The scenario (on the default building, default origin, starting at 60 s).
    pub scenario: ScenarioKind,
    /// Simulated seconds to run (default 600).
    pub duration_s: f64,
    /// Simulated seconds per real second (default 50).
    pub speed: f64,
    /// Gateway poll interval, simulated seconds (default 2).
    pub poll_s: f64,
    /// Random bytes of line noise before every coordinator answer (default 0).
    pub garbage: usize,
    /// The coordinator's serial protocol (default: the paper's; over XBee and ZNP the nodes
    /// report every `poll_s` on their own).
    pub coordinator: CoordinatorKind,
    /// Where the database and spool go (default: a fresh temporary directory, removed after).
    pub dir: Option<PathBuf>,
    /// Detection and supervision (default: improved rules; the building's mural nodes are
    /// added).
    pub engine: EngineConfig,
    /// Serve the dashboard here (default: no dashboard), with the building's floor plan.
    pub http: Option<String>,
}

/// The demo's tokens.
pub const TOKENS: [&str; 3] = ["demo-gateway", "demo-operator", "demo-viewer"];

impl DemoOptions {
    /// Defaults for a scenario.
    pub fn new(scenario: ScenarioKind) -> Self {
        Self {
            scenario,
            duration_s: 600.0,
            speed: 50.0,
            poll_s: 2.0,
            garbage: 0,
            coordinator: CoordinatorKind::Paper,
            dir: None,
            engine: EngineConfig::default(),
            http: None,
        }
    }
}

/// An alarm as the demo reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DemoAlarm {
    /// Node.
    pub node: Option<u16>,
    /// Rule.
    pub kind: String,
    /// Raised at, simulated seconds.
    pub raised_at: f64,
    /// From the moment the fire became detectable (fire scenarios).
    pub latency_s: Option<f64>,
}

/// A trouble or supervisory event as the demo reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DemoTrouble {
    /// Node (`None`: a gateway).
    pub node: Option<u16>,
    /// What.
    pub kind: String,
    /// Raised at, simulated seconds.
    pub raised_at: f64,
    /// After the scenario's start, seconds.
    pub after_start_s: f64,
}

/// What happened.
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    /// Scenario name.
    pub scenario: String,
    /// Its origin node.
    pub origin: u16,
    /// Its start, simulated seconds.
    pub start_s: f64,
    /// Simulated seconds run.
    pub duration_s: f64,
    /// When the fire became detectable (fire scenarios).
    pub detectable_at: Option<f64>,
    /// Alarms, in order.
    pub alarms: Vec<DemoAlarm>,
    /// Pre-alarms, in order.
    pub pre_alarms: Vec<DemoAlarm>,
    /// Troubles and supervisory events, in order.
    pub troubles: Vec<DemoTrouble>,
    /// Readings in the database.
    pub readings: u64,
    /// The gateway's counters.
    pub gateway: GatewayStats,
    /// The radio's counters.
    pub radio: RadioStats,
}

/// A running demo: the building, its gateway and the server.
#[derive(Debug)]
pub struct World {
    server: Server,
    gateway: Gateway,
    sim: tokio::task::JoinHandle<std::io::Result<Coordinator>>,
    clock: Clock,
    dir: PathBuf,
    temporary: bool,
    scenario: Scenario,
    opts: DemoOptions,
    detectable_at: Option<f64>,
}

impl World {
    /// Starts the server (fresh database, and the dashboard if asked), the simulated
    /// building and its gateway.
    pub async fn start(opts: DemoOptions) -> Result<World, Error> {
        let building = Building::monastery();
        let scenario = Scenario::new(opts.scenario, &building);
        let env = Environment::new(building.clone(), scenario);
        let rules = match opts.engine.detection {
            Method::Improved(r) => r,
            Method::Fixed(_) => Rules::default(),
        };
        let detectable_at = env.detectable_at(&rules);
        let (dir, temporary) = match &opts.dir {
            Some(d) => (d.clone(), false),
            None => {
                let nanos = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.subsec_nanos());
                let d = std::env::temp_dir().join(format!(
                    "fire-wsn-demo-{}-{}-{nanos}",
                    opts.scenario.name(),
                    std::process::id()
                ));
                (d, true)
            }
        };
        std::fs::create_dir_all(&dir).map_err(Error::io(dir.display().to_string()))?;
        let clock = Clock::simulated(opts.speed);
        let mut engine = opts.engine.clone();
        engine.mural_nodes.extend(building.mural_nodes());
        let tokens = Tokens {
            gateway: Some(TOKENS[0].into()),
            operator: Some(TOKENS[1].into()),
            viewer: Some(TOKENS[2].into()),
        };
        let plan = building
            .nodes
            .iter()
            .map(|n| PlanNode {
                site: None,
                node: n.addr,
                name: n.name.clone(),
                x: n.x,
                y: n.y,
            })
            .collect();
        let server = Server::start(ServerConfig {
            engine,
            clock,
            http: opts.http.clone(),
            plan,
            plaintext: true,
            ..ServerConfig::new("127.0.0.1:0", dir.join("fire.db"), tokens)
        })
        .await?;
        let (ours, theirs) = tokio::io::duplex(1 << 16);
        let coord = Coordinator::new(env, Radio::default());
        let sim = tokio::spawn(crate::radio::emulate::serve(
            opts.coordinator,
            coord,
            clock,
            theirs,
            SimOptions {
                garbage: opts.garbage,
                report_s: opts.poll_s,
                ..SimOptions::default()
            },
        ));
        let gateway = Gateway::start(
            GatewayConfig {
                name: "demo".into(),
                poll_s: opts.poll_s,
                coordinator: opts.coordinator,
                clock,
                plaintext: true,
                ..GatewayConfig::new(
                    server.local_addr().to_string(),
                    TOKENS[0],
                    dir.join("spool"),
                )
            },
            ours,
        )?;
        Ok(World {
            server,
            gateway,
            sim,
            clock,
            dir,
            temporary,
            scenario,
            opts,
            detectable_at,
        })
    }

    /// The server.
    pub fn server(&self) -> &Server {
        &self.server
    }

    /// The simulated clock.
    pub fn clock(&self) -> Clock {
        self.clock
    }

    /// Stops the gateway (after it has delivered what it spooled), the building and the
    /// server; what happened.
    pub async fn finish(self) -> Result<DemoReport, Error> {
        let World {
            server,
            gateway,
            sim,
            dir,
            temporary,
            scenario,
            opts,
            detectable_at,
            ..
        } = self;
        let gw = gateway.stop(Duration::from_secs(10)).await;
        let coord = match sim.await {
            Ok(Ok(c)) => Some(c),
            _ => None,
        };
        server.shutdown().await?;
        let store = Store::open_read_only(&dir.join("fire.db"))?;
        let stats = store.stats()?;
        let events = store.events()?;
        drop(store);
        if temporary {
            let _ = std::fs::remove_dir_all(&dir);
        }
        let as_alarm = |e: &crate::detect::Event| DemoAlarm {
            node: e.node,
            kind: e.kind.name(),
            raised_at: e.raised_at,
            latency_s: detectable_at.map(|d| e.raised_at - d),
        };
        Ok(DemoReport {
            scenario: opts.scenario.name().into(),
            origin: scenario.origin,
            start_s: scenario.start_s,
            duration_s: opts.duration_s,
            detectable_at,
            alarms: events
                .iter()
                .filter(|e| e.class == Class::Alarm)
                .map(as_alarm)
                .collect(),
            pre_alarms: events
                .iter()
                .filter(|e| e.class == Class::PreAlarm)
                .map(as_alarm)
                .collect(),
            troubles: events
                .iter()
                .filter(|e| matches!(e.class, Class::Trouble | Class::Supervisory))
                .map(|e| DemoTrouble {
                    node: e.node,
                    kind: e.kind.name(),
                    raised_at: e.raised_at,
                    after_start_s: e.raised_at - scenario.start_s,
                })
                .collect(),
            readings: stats.readings,
            gateway: gw,
            radio: coord.map(|c| c.stats()).unwrap_or_default(),
        })
    }
}

/// Runs a demo for its duration.
pub async fn run(opts: DemoOptions) -> Result<DemoReport, Error> {
    let duration = opts.duration_s;
    let w = World::start(opts).await?;
    w.clock.sleep(duration).await;
    w.finish().await
}
