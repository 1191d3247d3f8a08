//! The simulated building: a ZigBee tree of sensing nodes, sensor models driven by scenarios,
//! a radio with per-hop latency, loss and retries, and the coordinator that answers the
//! gateway's frames.
//!
//! Every model is deterministic given the scenario's seed. Sensor values are "truth" (a
//! noise-free function of time, [`Environment::truth`]) plus noise; a scenario's fire becomes
//! *detectable* at the first moment the truth meets an alarm rule
//! ([`Environment::detectable_at`]): alarm latency is measured from there.
use std::collections::HashMap;
use std::str::FromStr;

use core_math::rng::{Normal, SplitMix64};
use serde::{Deserialize, Serialize};
#[cfg(feature = "net")]
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
#[cfg(feature = "net")]
use tokio_stream::StreamExt;
#[cfg(feature = "net")]
use tokio_util::codec::FramedRead;

use crate::Error;
#[cfg(feature = "net")]
use crate::clock::Clock;
use crate::detect::{Deltas, Rules};
#[cfg(feature = "net")]
use crate::frame::FrameCodec;
use crate::frame::{Agent, BROADCAST, Control, Frame, NodeThresholds, Record, Status};
use crate::tree::{Role, Tree, TreeParams};

/// A sensing node of the building.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimNode {
    /// Network address.
    pub addr: u16,
    /// Router or end device.
    pub role: Role,
    /// Where it hangs, for people.
    pub name: String,
    /// Near butter lamps (steady flame, a little smoke and CO day and night).
    pub near_lamp: bool,
    /// Protects murals or relics (no water).
    pub mural: bool,
    /// Floor-plan position, metres.
    pub x: f64,
    /// Floor-plan position, metres.
    pub y: f64,
}

/// The building: its tree and its sensing nodes (the coordinator senses nothing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Building {
    /// Addressing and routing.
    pub tree: Tree,
    /// Sensing nodes, in joining order.
    pub nodes: Vec<SimNode>,
}

impl Building {
    /// The embedded default: a small monastery. Coordinator in the office; routers in the
    /// assembly hall (lamps, murals), the scripture hall and the gate house; a sub-router in the
    /// chapel behind the assembly hall; 19 sensing nodes, depth up to 3 (Cm 10, Rm 4, Lm 3: Cskip 51, 11, 1).
    pub fn monastery() -> Self {
        let mut tree = Tree::new(TreeParams {
            cm: 10,
            rm: 4,
            lm: 3,
        })
        .expect("valid tree parameters");
        let mut nodes = Vec::new();
        let mut add = |tree: &mut Tree,
                       parent: u16,
                       role: Role,
                       name: &str,
                       lamp: bool,
                       mural: bool,
                       x: f64,
                       y: f64| {
            let addr = tree.join(parent, role).expect("the default tree has room");
            nodes.push(SimNode {
                addr,
                role,
                name: name.to_string(),
                near_lamp: lamp,
                mural,
                x,
                y,
            });
            addr
        };
        let hall = add(
            &mut tree,
            0,
            Role::Router,
            "assembly hall, centre",
            false,
            true,
            10.0,
            10.0,
        );
        let scripture = add(
            &mut tree,
            0,
            Role::Router,
            "scripture hall",
            false,
            false,
            30.0,
            10.0,
        );
        let gate = add(
            &mut tree,
            0,
            Role::Router,
            "gate house",
            false,
            false,
            20.0,
            30.0,
        );
        let chapel = add(
            &mut tree,
            hall,
            Role::Router,
            "lamp chapel",
            true,
            true,
            10.0,
            2.0,
        );
        let hall_ends = [
            ("assembly hall, lamp altar", true, true, 8.0, 6.0),
            ("assembly hall, west mural", false, true, 2.0, 10.0),
            ("assembly hall, east mural", false, true, 18.0, 10.0),
        ];
        for (n, l, m, x, y) in hall_ends {
            add(&mut tree, hall, Role::EndDevice, n, l, m, x, y);
        }
        for (i, (x, y)) in [(6.0, 1.0), (14.0, 1.0), (10.0, 4.0)].iter().enumerate() {
            add(
                &mut tree,
                chapel,
                Role::EndDevice,
                &format!("lamp chapel, rack {}", i + 1),
                true,
                true,
                *x,
                *y,
            );
        }
        for (i, (x, y)) in [(26.0, 6.0), (34.0, 6.0), (26.0, 14.0), (34.0, 14.0)]
            .iter()
            .enumerate()
        {
            add(
                &mut tree,
                scripture,
                Role::EndDevice,
                &format!("scripture hall, shelf {}", i + 1),
                false,
                false,
                *x,
                *y,
            );
        }
        for (n, x, y) in [
            ("gate house, kitchen", 16.0, 32.0),
            ("gate house, store", 24.0, 32.0),
        ] {
            add(&mut tree, gate, Role::EndDevice, n, false, false, x, y);
        }
        // a second router under the gate house (the guest rooms), one level deeper
        let guest = add(
            &mut tree,
            gate,
            Role::Router,
            "guest rooms",
            false,
            false,
            30.0,
            30.0,
        );
        for (n, y) in [("guest rooms, north", 26.0), ("guest rooms, south", 34.0)] {
            add(&mut tree, guest, Role::EndDevice, n, false, false, 30.0, y);
        }
        Building { tree, nodes }
    }

    /// A large site of `n` sensing nodes (Cm 20, Rm 6, Lm 5, routers filled breadth first),
    /// for load tests. Every fifth node is near a lamp.
    pub fn large(n: usize) -> Result<Self, Error> {
        let mut tree = Tree::new(TreeParams {
            cm: 20,
            rm: 6,
            lm: 5,
        })?;
        let mut nodes = Vec::with_capacity(n);
        let mut parents = std::collections::VecDeque::from([0u16]);
        while nodes.len() < n {
            let Some(&p) = parents.front() else {
                return Err(Error::InvalidParameter {
                    name: "nodes".into(),
                    value: n as f64,
                    reason: "do not fit the tree",
                });
            };
            let (role, addr) = match tree.join(p, Role::Router) {
                Ok(a) => (Role::Router, a),
                Err(_) => match tree.join(p, Role::EndDevice) {
                    Ok(a) => (Role::EndDevice, a),
                    Err(_) => {
                        parents.pop_front();
                        continue;
                    }
                },
            };
            if role == Role::Router {
                parents.push_back(addr);
            }
            let i = nodes.len();
            nodes.push(SimNode {
                addr,
                role,
                name: format!("node {i}"),
                near_lamp: i % 5 == 0,
                mural: i % 7 == 0,
                x: (i % 40) as f64,
                y: (i / 40) as f64,
            });
        }
        Ok(Building { tree, nodes })
    }

    /// The nodes protecting murals or relics (for [`crate::detect::EngineConfig::mural_nodes`]).
    pub fn mural_nodes(&self) -> impl Iterator<Item = u16> + '_ {
        self.nodes.iter().filter(|n| n.mural).map(|n| n.addr)
    }

    /// The index of a sensing node.
    pub fn index(&self, addr: u16) -> Option<usize> {
        self.nodes.iter().position(|n| n.addr == addr)
    }
}

/// The scenarios of the demo and the tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioKind {
    /// A normal day: daily temperature and humidity swing, lamps burning.
    Normal,
    /// Butter-lamp nuisance: lamps burning plus offerings every 40 min near each lamp node
    /// (more flame, a puff of smoke and CO, a little warmth, for 3 minutes).
    ButterLamps,
    /// A smouldering fire: CO and smoke first, little heat.
    Smouldering,
    /// A flaming fire: flame and fast heat rise (30 K/min), smoke, CO.
    Flaming,
    /// The origin's temperature/humidity sensor fails (fault codes).
    SensorFault,
    /// The origin node dies (stops answering).
    NodeDeath,
    /// The origin router loses its radio link for 300 s: it and its subtree go silent.
    LinkLoss,
}

impl ScenarioKind {
    /// Every scenario.
    pub const ALL: [ScenarioKind; 7] = [
        ScenarioKind::Normal,
        ScenarioKind::ButterLamps,
        ScenarioKind::Smouldering,
        ScenarioKind::Flaming,
        ScenarioKind::SensorFault,
        ScenarioKind::NodeDeath,
        ScenarioKind::LinkLoss,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            ScenarioKind::Normal => "normal",
            ScenarioKind::ButterLamps => "butter-lamps",
            ScenarioKind::Smouldering => "smouldering",
            ScenarioKind::Flaming => "flaming",
            ScenarioKind::SensorFault => "sensor-fault",
            ScenarioKind::NodeDeath => "node-death",
            ScenarioKind::LinkLoss => "link-loss",
        }
    }

    /// A fire scenario.
    pub fn is_fire(self) -> bool {
        matches!(self, ScenarioKind::Smouldering | ScenarioKind::Flaming)
    }
}

impl FromStr for ScenarioKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| Error::Unknown {
                what: "scenario",
                name: s.to_string(),
                by: format!("scenarios ({})", Self::ALL.map(|k| k.name()).join(", ")),
            })
    }
}

/// A scenario on a building.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// What happens.
    pub kind: ScenarioKind,
    /// Where (the fire's, fault's, death's node; the link-loss router).
    pub origin: u16,
    /// When it starts, simulated seconds.
    pub start_s: f64,
    /// How long a link loss lasts, seconds.
    pub link_loss_s: f64,
    /// Noise seed.
    pub seed: u64,
}

impl Scenario {
    /// The scenario with its default origin in `b` (the scripture hall's first shelf for
    /// fires and faults, the lamp chapel router for link loss), starting at 60 s.
    pub fn new(kind: ScenarioKind, b: &Building) -> Self {
        let pick = |name: &str, fallback: usize| {
            b.nodes
                .iter()
                .find(|n| n.name == name)
                .or(b.nodes.get(fallback.min(b.nodes.len().saturating_sub(1))))
                .map_or(0, |n| n.addr)
        };
        let origin = match kind {
            ScenarioKind::LinkLoss => pick("lamp chapel", 0),
            _ => pick("scripture hall, shelf 1", 0),
        };
        Scenario {
            kind,
            origin,
            start_s: 60.0,
            link_loss_s: 300.0,
            seed: 7,
        }
    }
}

/// The true levels at a sensor: detection's [`Levels`](crate::detect::Levels) (the simulator
/// produces what detection measures; detection knows nothing of the simulator).
pub type Truth = crate::detect::Levels;

/// The sensor world of one scenario on one building.
#[derive(Debug, Clone)]
pub struct Environment {
    /// The building.
    pub building: Building,
    /// The scenario.
    pub scenario: Scenario,
    neighbours: Vec<bool>,
}

const DAY_S: f64 = 86_400.0;
/// Offerings near lamps: period and duration, seconds.
const OFFERING_PERIOD_S: f64 = 2_400.0;
const OFFERING_S: f64 = 180.0;
/// Fire effects reach the origin's tree neighbours this much later, this much weaker.
const NEIGHBOUR_DELAY_S: f64 = 20.0;
const NEIGHBOUR_SCALE: f64 = 0.3;

impl Environment {
    /// The world of `scenario` in `building`.
    pub fn new(building: Building, scenario: Scenario) -> Self {
        let parent = |a: u16| building.tree.node(a).and_then(|n| n.parent);
        let o = scenario.origin;
        let neighbours = building
            .nodes
            .iter()
            .map(|n| {
                n.addr != o
                    && (parent(n.addr) == parent(o)
                        || parent(n.addr) == Some(o)
                        || parent(o) == Some(n.addr))
            })
            .collect();
        Self {
            building,
            scenario,
            neighbours,
        }
    }

    fn fire(&self, u: f64) -> Truth {
        let zero = Truth {
            temperature_c: 0.0,
            humidity_pct: 0.0,
            co_ppm: 0.0,
            smoke_pct_m: 0.0,
            flame: 0.0,
        };
        if u <= 0.0 {
            return zero;
        }
        match self.scenario.kind {
            ScenarioKind::Flaming => Truth {
                temperature_c: (0.5 * u).min(400.0),
                humidity_pct: -(0.2 * u).min(30.0),
                co_ppm: (0.5 * u).min(500.0),
                smoke_pct_m: (0.05 * u).min(30.0),
                flame: (46.0 * u).min(230.0),
            },
            ScenarioKind::Smouldering => Truth {
                temperature_c: (0.01 * u).min(30.0),
                humidity_pct: 0.0,
                co_ppm: (0.25 * u).min(400.0),
                smoke_pct_m: (0.012 * u).min(20.0),
                flame: 0.0,
            },
            _ => zero,
        }
    }

    /// Noise-free values of node `i` at `t` (with the scenario's fire if `with_fire`).
    pub fn truth(&self, i: usize, t: f64, with_fire: bool) -> Truth {
        let n = &self.building.nodes[i];
        let phase = 2.0 * std::f64::consts::PI * (t / DAY_S - 0.35);
        let offset = f64::from(n.addr % 7) * 0.3 - 0.9;
        let mut v = Truth {
            temperature_c: 12.0 + 4.0 * phase.sin() + offset,
            humidity_pct: 45.0 - 8.0 * phase.sin(),
            co_ppm: 0.8,
            smoke_pct_m: 0.03,
            flame: 3.0,
        };
        if n.near_lamp {
            v.temperature_c += 1.5;
            v.co_ppm += 3.0;
            v.smoke_pct_m += 0.4;
            v.flame = 140.0;
            if self.scenario.kind == ScenarioKind::ButterLamps {
                let k = (t + f64::from(n.addr) * 97.0).rem_euclid(OFFERING_PERIOD_S);
                if k < OFFERING_S {
                    let e = (std::f64::consts::PI * k / OFFERING_S).sin().powi(2);
                    v.flame += 60.0 * e;
                    v.smoke_pct_m += 1.0 * e;
                    v.co_ppm += 6.0 * e;
                    v.temperature_c += 1.0 * e;
                }
            }
        }
        if with_fire {
            let u = t - self.scenario.start_s;
            let f = if n.addr == self.scenario.origin {
                self.fire(u)
            } else if self.neighbours[i] {
                let g = self.fire(u - NEIGHBOUR_DELAY_S);
                Truth {
                    temperature_c: g.temperature_c * NEIGHBOUR_SCALE,
                    humidity_pct: g.humidity_pct * NEIGHBOUR_SCALE,
                    co_ppm: g.co_ppm * NEIGHBOUR_SCALE,
                    smoke_pct_m: g.smoke_pct_m * NEIGHBOUR_SCALE,
                    flame: 0.0,
                }
            } else {
                self.fire(-1.0)
            };
            v.temperature_c += f.temperature_c;
            v.humidity_pct = (v.humidity_pct + f.humidity_pct).max(2.0);
            v.co_ppm += f.co_ppm;
            v.smoke_pct_m += f.smoke_pct_m;
            v.flame = v.flame.max(f.flame);
        }
        v
    }

    /// The first moment (0.1 s steps, up to an hour after the start) at which the origin's
    /// noise-free values meet an alarm rule of `rules`, with the fire-free values as the
    /// baseline and the temperature slope over the rules' window. `None` for scenarios
    /// without fire or if never.
    pub fn detectable_at(&self, rules: &Rules) -> Option<f64> {
        if !self.scenario.kind.is_fire() {
            return None;
        }
        let i = self.building.index(self.scenario.origin)?;
        let t0 = self.scenario.start_s;
        (0..36_000).map(|k| t0 + 0.1 * f64::from(k)).find(|&t| {
            let now = self.truth(i, t, true);
            let base = self.truth(i, t, false);
            let back = self.truth(i, t - rules.slope_window_s, true);
            let d = Deltas::between(
                &now,
                &base,
                (now.temperature_c - back.temperature_c) * 60.0 / rules.slope_window_s,
            );
            rules.alarm_kind(&d).is_some()
        })
    }
}

/// Radio parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Radio {
    /// Probability that one transmission over one hop is lost.
    pub hop_loss: f64,
    /// MAC retries per hop (802.15.4: 3).
    pub retries: u32,
    /// Latency of one hop attempt, seconds: uniform in this range (a quiet channel: 3-6 ms).
    pub hop_latency_s: (f64, f64),
}

impl Default for Radio {
    fn default() -> Self {
        Self {
            hop_loss: 0.02,
            retries: 3,
            hop_latency_s: (0.003, 0.006),
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct NodeState {
    speaker: bool,
    released: Option<Agent>,
    thresholds: Option<NodeThresholds>,
    interval_s: Option<u16>,
}

/// Counters of the simulated radio.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RadioStats {
    /// Hop transmissions attempted.
    pub attempts: u64,
    /// Hop transmissions lost (then retried).
    pub lost: u64,
    /// Records that did not reach the coordinator.
    pub missing: u64,
}

/// The coordinator and the nodes behind it.
#[derive(Debug, Clone)]
pub struct Coordinator {
    env: Environment,
    radio: Radio,
    rng: SplitMix64,
    noise: Normal,
    state: HashMap<u16, NodeState>,
    stats: RadioStats,
}

impl Coordinator {
    /// The coordinator of `env`'s building.
    pub fn new(env: Environment, radio: Radio) -> Self {
        let seed = env.scenario.seed;
        Self {
            env,
            radio,
            rng: SplitMix64::new(seed),
            noise: Normal::new(seed ^ 0x5EED),
            state: HashMap::new(),
            stats: RadioStats::default(),
        }
    }

    /// The world.
    pub fn environment(&self) -> &Environment {
        &self.env
    }

    /// Radio counters.
    pub fn stats(&self) -> RadioStats {
        self.stats
    }

    /// Whether the speaker of `addr` is on.
    pub fn speaker(&self, addr: u16) -> bool {
        self.state.get(&addr).is_some_and(|s| s.speaker)
    }

    /// The agent released at `addr`, if any.
    pub fn released(&self, addr: u16) -> Option<Agent> {
        self.state.get(&addr).and_then(|s| s.released)
    }

    fn alive(&self, addr: u16, t: f64) -> bool {
        let s = &self.env.scenario;
        let after = t >= s.start_s;
        match s.kind {
            ScenarioKind::NodeDeath => !(after && addr == s.origin),
            ScenarioKind::LinkLoss => {
                let lost = after && t < s.start_s + s.link_loss_s;
                !(lost
                    && self
                        .env
                        .building
                        .tree
                        .path_to_root(addr)
                        .contains(&s.origin))
            }
            _ => true,
        }
    }

    /// Sends one message over the path of `addr`; the latency, or `None` if a hop failed
    /// after its retries.
    fn transmit(&mut self, addr: u16) -> Option<f64> {
        let hops = self
            .env
            .building
            .tree
            .path_to_root(addr)
            .len()
            .saturating_sub(1);
        let (lo, hi) = self.radio.hop_latency_s;
        let mut latency = 0.0;
        for _ in 0..hops {
            let mut ok = false;
            for _ in 0..=self.radio.retries {
                self.stats.attempts += 1;
                latency += lo + (hi - lo) * self.rng.uniform();
                if self.rng.uniform() >= self.radio.hop_loss {
                    ok = true;
                    break;
                }
                self.stats.lost += 1;
            }
            if !ok {
                return None;
            }
        }
        Some(latency)
    }

    /// One reading of node `i` at `t`, as its sensors report it (noise, faults, battery).
    pub fn sample(&mut self, i: usize, t: f64) -> Record {
        let v = self.env.truth(i, t, true);
        let n = &self.env.building.nodes[i];
        let s = &self.env.scenario;
        let fault = s.kind == ScenarioKind::SensorFault && n.addr == s.origin && t >= s.start_s;
        let flicker = if n.near_lamp { 25.0 } else { 1.0 };
        let battery = (n.role == Role::EndDevice)
            .then(|| (100.0 - f64::from(n.addr % 10) - t / DAY_S * 0.5).clamp(0.0, 100.0) as u8);
        let node = n.addr;
        let mut g = |sigma: f64| sigma * self.noise.sample();
        let temperature_c = v.temperature_c + g(0.1);
        let humidity_pct = (v.humidity_pct + g(0.5)).clamp(0.0, 100.0);
        let co_ppm = (v.co_ppm + g(0.3)).max(0.0);
        let smoke_pct_m = (v.smoke_pct_m + g(0.02)).max(0.0);
        let flame = (v.flame + flicker * (2.0 * self.rng.uniform() - 1.0)).clamp(0.0, 254.0);
        Record {
            node,
            temperature_c: (!fault).then_some(temperature_c),
            humidity_pct: (!fault).then_some(humidity_pct),
            co_ppm: Some(co_ppm),
            smoke_pct_m: Some(smoke_pct_m),
            flame: Some(flame.round() as u8),
            battery_pct: battery,
        }
    }

    /// Answers one frame at simulated time `t`: the frames to send back and the radio time
    /// they took (the slowest path).
    pub fn handle(&mut self, frame: &Frame, t: f64) -> (Vec<Frame>, f64) {
        match frame {
            Frame::Query { addr } => {
                let targets: Vec<usize> = if *addr == BROADCAST {
                    (0..self.env.building.nodes.len()).collect()
                } else {
                    self.env.building.index(*addr).into_iter().collect()
                };
                if targets.is_empty() {
                    return (Frame::responses(*addr, Status::Unreachable, &[]), 0.0);
                }
                let mut records = Vec::with_capacity(targets.len());
                let mut slowest: f64 = 0.0;
                for i in targets {
                    let a = self.env.building.nodes[i].addr;
                    // the query goes down and the answer comes back
                    let path = if self.alive(a, t) {
                        self.transmit(a)
                            .and_then(|d| self.transmit(a).map(|u| d + u))
                    } else {
                        None
                    };
                    match path {
                        Some(l) => {
                            slowest = slowest.max(l);
                            records.push(self.sample(i, t));
                        }
                        None => self.stats.missing += 1,
                    }
                }
                let n = if *addr == BROADCAST {
                    self.env.building.nodes.len()
                } else {
                    1
                };
                let status = match records.len() {
                    0 if n == 1 => Status::Unreachable,
                    k if k == n => Status::Ok,
                    _ => Status::Partial,
                };
                (Frame::responses(*addr, status, &records), slowest)
            }
            Frame::Control { addr, control } => {
                let targets: Vec<u16> = if *addr == BROADCAST {
                    self.env.building.nodes.iter().map(|n| n.addr).collect()
                } else {
                    self.env
                        .building
                        .index(*addr)
                        .map(|_| *addr)
                        .into_iter()
                        .collect()
                };
                let mut reached = 0;
                let mut slowest: f64 = 0.0;
                for a in &targets {
                    if !self.alive(*a, t) {
                        continue;
                    }
                    let Some(l) = self.transmit(*a) else { continue };
                    slowest = slowest.max(l);
                    reached += 1;
                    let st = self.state.entry(*a).or_default();
                    match control {
                        Control::Speaker { on } => st.speaker = *on,
                        Control::Extinguish { agent } => st.released = Some(*agent),
                        Control::Thresholds(th) => st.thresholds = Some(*th),
                        Control::Interval { seconds } => st.interval_s = Some(*seconds),
                        Control::Test => {}
                    }
                }
                let status = match reached {
                    0 => Status::Unreachable,
                    k if k == targets.len() => Status::Ok,
                    _ => Status::Partial,
                };
                (
                    vec![Frame::ControlAck {
                        addr: *addr,
                        status,
                        func: control.func(),
                    }],
                    slowest,
                )
            }
            Frame::Response { addr, .. } | Frame::ControlAck { addr, .. } => (
                vec![Frame::ControlAck {
                    addr: *addr,
                    status: Status::UnknownFunction,
                    func: frame.func(),
                }],
                0.0,
            ),
        }
    }
}

/// Serves the coordinator on a byte stream (an in-process duplex, a pseudo-terminal or a
/// socket): frames in, answers out after their simulated radio time. Bad frames are
/// skipped. With `garbage`, every answer is preceded by that many random bytes (line
/// noise, for the decoder's resynchronisation). Returns the coordinator (its nodes' state)
/// when the stream closes or breaks.
#[cfg(feature = "net")]
pub async fn serve<S>(
    mut coord: Coordinator,
    clock: Clock,
    io: S,
    garbage: usize,
) -> std::io::Result<Coordinator>
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    let (rd, mut wr) = tokio::io::split(io);
    let mut frames = FramedRead::new(rd, FrameCodec::new());
    let mut noise = SplitMix64::new(coord.env.scenario.seed ^ 0xBAD);
    while let Some(item) = frames.next().await {
        let Ok(item) = item else { break };
        let Ok(frame) = item else { continue };
        let (answers, radio_s) = coord.handle(&frame, clock.now());
        clock.sleep(radio_s).await;
        let mut out = Vec::new();
        for _ in 0..garbage {
            out.push(noise.next_u64() as u8);
        }
        for f in answers {
            f.encode_into(&mut out);
        }
        if wr.write_all(&out).await.is_err() {
            break;
        }
    }
    Ok(coord)
}

/// A scenario on the default building for [`virtual_run`]: its coordinator (origin by node
/// name, `None` for the scenario's default; noise seed `seed`) and an engine running
/// `detection` with the building's mural nodes.
pub fn virtual_world(
    kind: ScenarioKind,
    origin: Option<&str>,
    seed: u64,
    detection: crate::detect::Method,
) -> Result<(Coordinator, crate::detect::Engine), Error> {
    let b = Building::monastery();
    let mut s = Scenario::new(kind, &b);
    if let Some(name) = origin {
        s.origin = b
            .nodes
            .iter()
            .find(|n| n.name == name)
            .ok_or_else(|| Error::Unknown {
                what: "node named",
                name: name.to_string(),
                by: "the building".into(),
            })?
            .addr;
    }
    s.seed = seed;
    let mut cfg = crate::detect::EngineConfig {
        detection,
        ..crate::detect::EngineConfig::default()
    };
    cfg.mural_nodes.extend(b.mural_nodes());
    let engine = crate::detect::Engine::new(cfg)?;
    Ok((
        Coordinator::new(Environment::new(b, s), Radio::default()),
        engine,
    ))
}

/// Polls every node of `coord`'s building every `poll_s` seconds from `from` to `to` in
/// virtual time (no network, no clock), feeding `engine` and supervising once a second; every
/// event raised. A day of a building runs in about a second.
pub fn virtual_run(
    coord: &mut Coordinator,
    engine: &mut crate::detect::Engine,
    from: f64,
    to: f64,
    poll_s: f64,
) -> Vec<crate::detect::Event> {
    let mut out = Vec::new();
    let mut t = from;
    let mut next_tick = from;
    while t < to {
        let (frames, _) = coord.handle(&Frame::Query { addr: BROADCAST }, t);
        for r in frames.iter().flat_map(Frame::records) {
            out.extend(engine.observe(r, t, t));
        }
        t += poll_s;
        while next_tick < t.min(to) {
            out.extend(engine.supervise(next_tick));
            next_tick += 1.0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Decoder;

    #[test]
    fn the_default_building_is_a_three_level_tree_with_unique_addresses() {
        let b = Building::monastery();
        assert_eq!(b.nodes.len(), 19);
        let depth = b
            .nodes
            .iter()
            .map(|n| b.tree.node(n.addr).unwrap().depth)
            .max();
        assert_eq!(depth, Some(3));
        let mut a: Vec<u16> = b.nodes.iter().map(|n| n.addr).collect();
        a.sort_unstable();
        a.dedup();
        assert_eq!(a.len(), 19);
        assert!(b.nodes.iter().any(|n| n.near_lamp) && b.nodes.iter().any(|n| n.mural));
    }

    #[test]
    fn large_sites_hold_a_thousand_nodes() {
        let b = Building::large(1000).unwrap();
        assert_eq!(b.nodes.len(), 1000);
        assert!(matches!(
            Building::large(40_000),
            Err(Error::InvalidParameter {
                value: 40_000.0,
                ..
            })
        ));
    }

    #[test]
    fn scenario_names_parse() {
        for k in ScenarioKind::ALL {
            assert_eq!(k.name().parse::<ScenarioKind>().unwrap(), k);
        }
        let e = "fire".parse::<ScenarioKind>().unwrap_err();
        assert!(matches!(&e, Error::Unknown { what: "scenario", name, .. } if name == "fire"));
        assert!(e.to_string().contains("smouldering"), "{e}");
    }

    #[test]
    fn a_query_is_answered_by_every_live_node() {
        let b = Building::monastery();
        let s = Scenario::new(ScenarioKind::NodeDeath, &b);
        let mut c = Coordinator::new(Environment::new(b, s), Radio::default());
        let (frames, radio) = c.handle(&Frame::Query { addr: BROADCAST }, 10.0);
        let n: usize = frames.iter().map(|f| f.records().len()).sum();
        assert_eq!(n, 19);
        assert!(radio > 0.0 && radio < 0.2, "{radio}");
        let (frames, _) = c.handle(&Frame::Query { addr: BROADCAST }, 100.0);
        let Frame::Response {
            status, records, ..
        } = &frames[0]
        else {
            panic!()
        };
        assert_eq!(*status, Status::Partial);
        assert!(!records.iter().any(|r| r.node == s.origin));
        // every frame decodes
        let bytes: Vec<u8> = frames.iter().flat_map(Frame::encode).collect();
        assert!(Decoder::new().feed(&bytes).all(|r| r.is_ok()));
    }

    #[test]
    fn a_link_loss_silences_the_subtree_for_its_duration() {
        let b = Building::monastery();
        let s = Scenario::new(ScenarioKind::LinkLoss, &b);
        let subtree: Vec<u16> = b
            .nodes
            .iter()
            .filter(|n| b.tree.path_to_root(n.addr).contains(&s.origin))
            .map(|n| n.addr)
            .collect();
        assert_eq!(subtree.len(), 4);
        let mut c = Coordinator::new(Environment::new(b, s), Radio::default());
        let count = |c: &mut Coordinator, t: f64| -> usize {
            let (f, _) = c.handle(&Frame::Query { addr: BROADCAST }, t);
            f.iter().map(|f| f.records().len()).sum()
        };
        assert_eq!(count(&mut c, 30.0), 19);
        assert_eq!(count(&mut c, 100.0), 15);
        assert_eq!(count(&mut c, 400.0), 19);
    }

    #[test]
    fn controls_reach_the_nodes() {
        let b = Building::monastery();
        let s = Scenario::new(ScenarioKind::Normal, &b);
        let mut c = Coordinator::new(Environment::new(b, s), Radio::default());
        let (a, _) = c.handle(
            &Frame::Control {
                addr: BROADCAST,
                control: Control::Speaker { on: true },
            },
            1.0,
        );
        assert!(matches!(
            a[0],
            Frame::ControlAck {
                status: Status::Ok,
                ..
            }
        ));
        assert!(c.speaker(s.origin));
        c.handle(
            &Frame::Control {
                addr: s.origin,
                control: Control::Extinguish {
                    agent: Agent::Powder,
                },
            },
            2.0,
        );
        assert_eq!(c.released(s.origin), Some(Agent::Powder));
        let (a, _) = c.handle(&Frame::Query { addr: 0x4444 }, 3.0);
        assert!(matches!(
            a[0],
            Frame::Response {
                status: Status::Unreachable,
                ..
            }
        ));
    }

    #[test]
    fn fires_become_detectable_soon_after_they_start() {
        let b = Building::monastery();
        let rules = Rules::default();
        let flaming = Environment::new(b.clone(), Scenario::new(ScenarioKind::Flaming, &b));
        let t = flaming.detectable_at(&rules).unwrap() - 60.0;
        assert!((1.0..15.0).contains(&t), "flaming detectable after {t} s");
        let smoulder = Environment::new(b.clone(), Scenario::new(ScenarioKind::Smouldering, &b));
        let t = smoulder.detectable_at(&rules).unwrap() - 60.0;
        assert!(
            (30.0..300.0).contains(&t),
            "smouldering detectable after {t} s"
        );
        let lamps = Environment::new(b.clone(), Scenario::new(ScenarioKind::ButterLamps, &b));
        assert_eq!(lamps.detectable_at(&rules), None);
    }
}
