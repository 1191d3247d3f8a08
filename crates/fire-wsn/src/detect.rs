//! Detection and alarm handling: fixed per-parameter thresholds (the paper's app), our multi-criteria
//! rules, and the events (alarm, pre-alarm, supervisory, trouble) with acknowledge, silence
//! and reset.
//!
//! # Rules ([`Rules`], the default)
//! Every rule is a *score*: 1 means "alarm", [`Rules::pre_alarm`] (0.5) "pre-alarm". Deltas
//! are against a per-node baseline: an exponential mean with time constant
//! [`Rules::baseline_tau_s`] (10 min), frozen while any score is at least 0.25 (for at most 15 min), so a
//! burning lamp's steady flame, smoke and CO and the day's temperature swing become part of the
//! baseline and a fire does not.
//!
//! | kind | score | source |
//! |---|---|---|
//! | `heat` | T / 58 °C | EN 54-5 class A1: static response 54-65 °C |
//! | `rate_of_rise` | min(slope / 10 K/min, ΔT / 6 K) | EN 54-5 class R (rate-of-rise), slope by least squares over 30 s |
//! | `smoke_co` | Δsmoke·ΔCO / 20 (%/m·ppm) | Gottuk et al. 2002: smoke × CO rise |
//! | `heat_co` | min(ΔT / 4 K, ΔCO / 15 ppm) | Cestari et al. 2005: temperature rise + CO |
//! | `flame_heat` | min(Δflame / 60, ΔT / 4 K) | a flame sensor confirmed by heat (a lamp's flame is steady and cool) |
//! | `flame` | Δflame / 100, only where the baseline flame is below 30 | a flame where the sensor normally sees none (not near a lamp) |
//! | `smoke` | smoke / 12 %/m | single-criterion safety net (photoelectric alarm level ≈ 4 %/ft) |
//! | `co` | CO / 150 ppm | single-criterion safety net |
//!
//! A rule alarms after [`Rules::confirm`] consecutive samples (2) at score ≥ 1.
//!
//! # Events
//! One event per (node, kind) while it is not cleared: a condition that persists raises
//! nothing new (no floods). Every event latches until reset; a reset re-arms the rule, so a
//! condition still present raises a new event. Priority: alarm > pre-alarm > supervisory >
//! trouble (NFPA 72: alarm > supervisory > trouble).
use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::frame::{Agent, Control, Record};

/// Measured levels at a sensor (a reading's values, a baseline, or the simulator's truth).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Levels {
    /// °C.
    pub temperature_c: f64,
    /// %.
    pub humidity_pct: f64,
    /// ppm.
    pub co_ppm: f64,
    /// %/m.
    pub smoke_pct_m: f64,
    /// 0-254.
    pub flame: f64,
}

/// What an event is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// Fixed heat.
    Heat,
    /// Rate-of-rise heat.
    RateOfRise,
    /// Smoke × CO rise.
    SmokeCo,
    /// Heat rise + CO rise.
    HeatCo,
    /// Flame confirmed by heat.
    FlameHeat,
    /// A flame where the sensor normally sees none.
    Flame,
    /// Dense smoke alone.
    Smoke,
    /// High CO alone.
    Co,
    /// Fixed thresholds: temperature over its threshold.
    ThresholdTemperature,
    /// Fixed thresholds: CO over its threshold.
    ThresholdCo,
    /// Fixed thresholds: smoke over its threshold.
    ThresholdSmoke,
    /// Fixed thresholds: flame over its threshold.
    ThresholdFlame,
    /// An operator's manual alarm.
    Manual,
    /// A rule at half its alarm level.
    PreAlarm,
    /// An extinguishing agent was released (the suppression system is off normal).
    Extinguishing,
    /// A sensor reports its fault code.
    SensorFault,
    /// A battery at or below the low level.
    LowBattery,
    /// A node silent for longer than the supervision time.
    NodeLost,
    /// A gateway silent for longer than its timeout.
    GatewayLost,
    /// A control frame to an output (speakers, an extinguishing release) was not executed.
    OutputFault,
    /// The daily link test through a gateway to its nodes was not acknowledged.
    LinkFault,
    /// A node's detection is disabled by an operator ([`Point::Node`]).
    Disabled,
    /// An output is disabled by an operator ([`Point::Speakers`], [`Point::Release`]).
    OutputDisabled,
    /// A zone in test mode (walk test): its alarms and troubles are logged and reset at once
    /// (the event's `gateway` field names the zone).
    WalkTest,
}

impl Kind {
    /// The event class.
    pub fn class(self) -> Class {
        use Kind::*;
        match self {
            Heat | RateOfRise | SmokeCo | HeatCo | FlameHeat | Flame | Smoke | Co
            | ThresholdTemperature | ThresholdCo | ThresholdSmoke | ThresholdFlame | Manual => {
                Class::Alarm
            }
            PreAlarm => Class::PreAlarm,
            Extinguishing => Class::Supervisory,
            SensorFault | LowBattery | NodeLost | GatewayLost | OutputFault | LinkFault => {
                Class::Trouble
            }
            Disabled | OutputDisabled => Class::Disablement,
            WalkTest => Class::Test,
        }
    }

    /// The snake_case name.
    pub fn name(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default()
    }
}

/// Event classes, highest priority first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// Fire alarm.
    Alarm,
    /// Early warning.
    PreAlarm,
    /// Off-normal suppression system.
    Supervisory,
    /// A fault of the monitoring system itself.
    Trouble,
    /// A point or output an operator disabled (EN 54-2's disablement condition).
    Disablement,
    /// A zone under test (EN 54-2's test condition).
    Test,
}

/// What an operator can disable: a node's detection, the speakers, a node's extinguishing
/// release.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Point {
    /// A node: it raises no alarm, pre-alarm or trouble while disabled (its readings are
    /// still stored and its baseline kept).
    Node {
        /// Address.
        node: u16,
    },
    /// Every speaker: no speaker control frame is sent while disabled.
    Speakers,
    /// The extinguishing release at a node: refused while disabled.
    Release {
        /// Address.
        node: u16,
    },
}

impl Point {
    fn key(self) -> Key {
        match self {
            Point::Node { node } => (Some(node), None, Kind::Disabled),
            Point::Speakers => (None, None, Kind::OutputDisabled),
            Point::Release { node } => (Some(node), None, Kind::OutputDisabled),
        }
    }

    /// The point a disablement event stands for.
    pub fn of(e: &Event) -> Option<Point> {
        match (e.kind, e.node) {
            (Kind::Disabled, Some(node)) => Some(Point::Node { node }),
            (Kind::OutputDisabled, None) => Some(Point::Speakers),
            (Kind::OutputDisabled, Some(node)) => Some(Point::Release { node }),
            _ => None,
        }
    }
}

impl std::fmt::Display for Point {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Point::Node { node } => write!(f, "node {node}"),
            Point::Speakers => f.write_str("the speakers"),
            Point::Release { node } => write!(f, "the release at node {node}"),
        }
    }
}

/// Where an event is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventState {
    /// Raised, nobody has acknowledged it.
    Active,
    /// An operator has seen it.
    Acknowledged,
    /// Acknowledged and the speaker silenced for it.
    Silenced,
    /// Reset: no longer active.
    Cleared,
}

/// One alarm, pre-alarm, supervisory or trouble event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Identifier (what `ack`, `silence` and `reset` take).
    pub id: i64,
    /// The node (`None` for gateway and manual events).
    pub node: Option<u16>,
    /// The gateway, for gateway events.
    pub gateway: Option<String>,
    /// What.
    pub kind: Kind,
    /// Its class.
    pub class: Class,
    /// Its state.
    pub state: EventState,
    /// When it was raised, seconds (the server's clock).
    pub raised_at: f64,
    /// Last change, seconds.
    pub updated_at: f64,
    /// Values that raised it.
    pub detail: String,
    /// The extinguishing agent recommended (alarms only): dry powder in mural zones.
    pub recommendation: Option<Agent>,
}

/// Fixed thresholds: one threshold per parameter, an alarm when any is exceeded, on the
/// reading as it is (the method of the paper's app, sec. 5, which prints no values).
///
/// Where each default comes from:
/// - temperature 57 °C: inside EN 54-5 class A1's static response range (54-65 °C);
/// - smoke 5 %/m (≈ 0.22 dB/m): the upper end of point smoke detectors' response
///   thresholds (EN 54-7 detectors respond at about 0.05-0.2 dB/m);
/// - CO 50 ppm: the lowest alarm level of domestic CO alarms (EN 50291); no fire standard
///   sets one;
/// - flame 100 of 254: none (the sensor's scale has no standard level).
///
/// Near butter lamps the defaults alarm on the lamps: commission them instead
/// ([`Thresholds::commissioned`]), as an installer sets fixed thresholds from a logged day of
/// the building's own readings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Thresholds {
    /// °C (default 57).
    pub temperature_c: f64,
    /// ppm (default 50).
    pub co_ppm: f64,
    /// %/m (default 5).
    pub smoke_pct_m: f64,
    /// 0-254 (default 100).
    pub flame: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            temperature_c: 57.0,
            co_ppm: 50.0,
            smoke_pct_m: 5.0,
            flame: 100.0,
        }
    }
}

/// Our multi-criteria rules (defaults in the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rules {
    /// Fixed heat, °C (58).
    pub heat_c: f64,
    /// Rate of rise, K/min (10).
    pub rise_k_per_min: f64,
    /// Rise above baseline the rate-of-rise rule also needs, K (6).
    pub rise_k: f64,
    /// Window of the slope, seconds (30).
    pub slope_window_s: f64,
    /// Δsmoke·ΔCO, %/m·ppm (20).
    pub smoke_co: f64,
    /// ΔT of heat + CO, K (4).
    pub heat_co_k: f64,
    /// ΔCO of heat + CO, ppm (15).
    pub heat_co_ppm: f64,
    /// Flame rise (60).
    pub flame_rise: f64,
    /// ΔT confirming a flame, K (4).
    pub flame_heat_k: f64,
    /// Flame rise that alarms alone where the sensor normally sees no flame (100).
    pub flame_alone: f64,
    /// Baseline flame below which the sensor "normally sees no flame" (30; a lamp's is ≈ 140).
    pub flame_dark: f64,
    /// Smoke alone, %/m (12).
    pub smoke_pct_m: f64,
    /// CO alone, ppm (150).
    pub co_ppm: f64,
    /// Pre-alarm score (0.5).
    pub pre_alarm: f64,
    /// Consecutive samples to confirm (2).
    pub confirm: u32,
    /// Baseline time constant, seconds (600).
    pub baseline_tau_s: f64,
}

impl Default for Rules {
    fn default() -> Self {
        Self {
            heat_c: 58.0,
            rise_k_per_min: 10.0,
            rise_k: 6.0,
            slope_window_s: 30.0,
            smoke_co: 20.0,
            heat_co_k: 4.0,
            heat_co_ppm: 15.0,
            flame_rise: 60.0,
            flame_heat_k: 4.0,
            flame_alone: 100.0,
            flame_dark: 30.0,
            smoke_pct_m: 12.0,
            co_ppm: 150.0,
            pre_alarm: 0.5,
            confirm: 2,
            baseline_tau_s: 600.0,
        }
    }
}

/// Values and their rise over the baseline; `NaN` where a sensor is faulty (no rule fires
/// on it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deltas {
    /// The values.
    pub now: Levels,
    /// Rise of temperature, K.
    pub d_temperature: f64,
    /// Rise of CO, ppm.
    pub d_co: f64,
    /// Rise of smoke, %/m.
    pub d_smoke: f64,
    /// Rise of flame.
    pub d_flame: f64,
    /// Temperature slope, K/min.
    pub slope_k_per_min: f64,
}

impl Deltas {
    /// `now` against `base`, with a slope.
    pub fn between(now: &Levels, base: &Levels, slope_k_per_min: f64) -> Self {
        Self {
            now: *now,
            d_temperature: now.temperature_c - base.temperature_c,
            d_co: now.co_ppm - base.co_ppm,
            d_smoke: now.smoke_pct_m - base.smoke_pct_m,
            d_flame: now.flame - base.flame,
            slope_k_per_min,
        }
    }
}

/// core-math's `positive` over named values; the first failure names `{prefix}{name}`.
fn all_positive(prefix: &str, values: &[(&str, f64)]) -> Result<(), Error> {
    for &(name, v) in values {
        core_math::validate::positive(v).map_err(|reason| Error::InvalidParameter {
            name: format!("{prefix}{name}"),
            value: v,
            reason,
        })?;
    }
    Ok(())
}

fn score(x: f64) -> f64 {
    if x.is_nan() { 0.0 } else { x }
}

impl Rules {
    /// Checks every value: positive and finite, pre-alarm in (0, 1), confirm 1-10.
    pub fn validated(self) -> Result<Self, Error> {
        let pos = [
            ("heat_c", self.heat_c),
            ("rise_k_per_min", self.rise_k_per_min),
            ("rise_k", self.rise_k),
            ("slope_window_s", self.slope_window_s),
            ("smoke_co", self.smoke_co),
            ("heat_co_k", self.heat_co_k),
            ("heat_co_ppm", self.heat_co_ppm),
            ("flame_rise", self.flame_rise),
            ("flame_heat_k", self.flame_heat_k),
            ("flame_alone", self.flame_alone),
            ("flame_dark", self.flame_dark),
            ("smoke_pct_m", self.smoke_pct_m),
            ("co_ppm", self.co_ppm),
            ("baseline_tau_s", self.baseline_tau_s),
        ];
        all_positive("rules.", &pos)?;
        if !(self.pre_alarm > 0.0 && self.pre_alarm < 1.0) {
            return Err(Error::InvalidParameter {
                name: "rules.pre_alarm".into(),
                value: self.pre_alarm,
                reason: "must be in (0, 1)",
            });
        }
        if !(1..=10).contains(&self.confirm) {
            return Err(Error::InvalidParameter {
                name: "rules.confirm".into(),
                value: f64::from(self.confirm),
                reason: "must be 1-10",
            });
        }
        Ok(self)
    }

    /// Every rule's score.
    pub fn scores(&self, d: &Deltas) -> [(Kind, f64); 8] {
        let pos = |x: f64| x.max(0.0);
        let dark = d.now.flame - d.d_flame < self.flame_dark;
        [
            (Kind::Heat, d.now.temperature_c / self.heat_c),
            (
                Kind::RateOfRise,
                (d.slope_k_per_min / self.rise_k_per_min).min(d.d_temperature / self.rise_k),
            ),
            (Kind::SmokeCo, pos(d.d_smoke) * pos(d.d_co) / self.smoke_co),
            (
                Kind::HeatCo,
                (d.d_temperature / self.heat_co_k).min(d.d_co / self.heat_co_ppm),
            ),
            (
                Kind::FlameHeat,
                (d.d_flame / self.flame_rise).min(d.d_temperature / self.flame_heat_k),
            ),
            (
                Kind::Flame,
                if dark {
                    d.d_flame / self.flame_alone
                } else {
                    0.0
                },
            ),
            (Kind::Smoke, d.now.smoke_pct_m / self.smoke_pct_m),
            (Kind::Co, d.now.co_ppm / self.co_ppm),
        ]
        .map(|(k, s)| (k, score(s)))
    }

    /// The first rule at alarm level.
    pub fn alarm_kind(&self, d: &Deltas) -> Option<Kind> {
        self.scores(d)
            .into_iter()
            .find(|(_, s)| *s >= 1.0)
            .map(|(k, _)| k)
    }
}

impl Thresholds {
    /// Checks every threshold is positive and finite.
    pub fn validated(self) -> Result<Self, Error> {
        all_positive(
            "thresholds.",
            &[
                ("temperature_c", self.temperature_c),
                ("co_ppm", self.co_ppm),
                ("smoke_pct_m", self.smoke_pct_m),
                ("flame", self.flame),
            ],
        )?;
        Ok(self)
    }

    /// These thresholds, each raised to `margin` times the highest value of its parameter in
    /// `log` (a commissioning record of normal operation: lamps, offerings, the day's
    /// warmth) where that is higher: fixed thresholds as a careful installer sets them,
    /// knowing what the building reads without a fire. A `margin` that is not finite and
    /// at least 1 is an error.
    pub fn commissioned<'a>(
        self,
        log: impl IntoIterator<Item = &'a Record>,
        margin: f64,
    ) -> Result<Self, Error> {
        if !(margin.is_finite() && margin >= 1.0) {
            return Err(Error::InvalidParameter {
                name: "margin".into(),
                value: margin,
                reason: "must be finite and at least 1",
            });
        }
        let mut t = self;
        for r in log {
            let up = |th: &mut f64, v: Option<f64>| {
                if let Some(v) = v.filter(|v| v.is_finite()) {
                    *th = th.max(margin * v);
                }
            };
            up(&mut t.temperature_c, r.temperature_c);
            up(&mut t.co_ppm, r.co_ppm);
            up(&mut t.smoke_pct_m, r.smoke_pct_m);
            up(&mut t.flame, r.flame.map(f64::from));
        }
        t.validated()
    }

    /// Every parameter's value over its threshold.
    pub fn scores(&self, v: &Levels) -> [(Kind, f64); 4] {
        [
            (
                Kind::ThresholdTemperature,
                v.temperature_c / self.temperature_c,
            ),
            (Kind::ThresholdCo, v.co_ppm / self.co_ppm),
            (Kind::ThresholdSmoke, v.smoke_pct_m / self.smoke_pct_m),
            (Kind::ThresholdFlame, v.flame / self.flame),
        ]
        .map(|(k, s)| (k, score(s)))
    }
}

/// Which detection method the server runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "method")]
pub enum Method {
    /// Fixed thresholds (alarms on every value over its threshold; no pre-alarm): the
    /// paper's app's method, which it gives no values for. `method = "paper"` is accepted
    /// for it too.
    #[serde(alias = "paper")]
    Fixed(Thresholds),
    /// Our multi-criteria rules (the default).
    Improved(Rules),
}

impl Default for Method {
    fn default() -> Self {
        Method::Improved(Rules::default())
    }
}

/// A zone: nodes an installer groups (a hall, a storeroom), shown together and disabled
/// together; a mural zone's nodes never get water (`[[engine.zone]]` in the configuration).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    /// Its name (1-64 of `A-Z a-z 0-9 _ -`).
    pub name: String,
    /// Its nodes (at least one; a node is in at most one zone).
    pub nodes: Vec<u16>,
    /// It protects murals or relics: water is refused at its nodes (default false).
    #[serde(default)]
    pub mural: bool,
}

/// The engine's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngineConfig {
    /// Detection method (default: improved rules).
    pub detection: Method,
    /// A node silent this long raises a trouble, seconds (default 180; NFPA 72 asks ≤ 200).
    pub supervision_s: f64,
    /// A gateway silent this long raises a trouble, seconds (default 60).
    pub gateway_timeout_s: f64,
    /// Battery trouble at or below, percent (default 15).
    pub low_battery_pct: u8,
    /// A silenced trouble or supervisory event that is not cleared sounds again after this
    /// long, seconds (default 86,400: NFPA 72's trouble re-sound, "every 24 hours or less").
    pub resound_s: f64,
    /// The server tests each gateway's path to its nodes this often, seconds (default 86,400:
    /// a daily self-test; a link test control frame that every node must acknowledge).
    pub link_test_s: f64,
    /// Nodes protecting murals or relics: dry powder is recommended and water refused (the
    /// nodes of mural zones are added).
    pub mural_nodes: HashSet<u16>,
    /// Zones (`[[engine.zone]]`; default none).
    #[serde(rename = "zone")]
    pub zones: Vec<Zone>,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            detection: Method::default(),
            supervision_s: 180.0,
            gateway_timeout_s: 60.0,
            low_battery_pct: 15,
            resound_s: 86_400.0,
            link_test_s: 86_400.0,
            mural_nodes: HashSet::new(),
            zones: Vec::new(),
        }
    }
}

impl core_math::validate::ParamGuard for EngineConfig {
    type Checked = Engine;
    type Error = Error;
    /// Every value in range ([`EngineConfig::validated`]): the engine that runs it.
    fn check(self) -> Result<Engine, Error> {
        Engine::new(self)
    }
}

impl EngineConfig {
    /// Checks every value.
    pub fn validated(self) -> Result<Self, Error> {
        match self.detection {
            Method::Fixed(t) => {
                t.validated()?;
            }
            Method::Improved(r) => {
                r.validated()?;
            }
        }
        all_positive(
            "",
            &[
                ("supervision_s", self.supervision_s),
                ("gateway_timeout_s", self.gateway_timeout_s),
                ("resound_s", self.resound_s),
                ("link_test_s", self.link_test_s),
            ],
        )?;
        if self.low_battery_pct > 100 {
            return Err(Error::InvalidParameter {
                name: "low_battery_pct".into(),
                value: f64::from(self.low_battery_pct),
                reason: "must be 0-100",
            });
        }
        let mut of_node: BTreeMap<u16, &str> = BTreeMap::new();
        for (k, z) in self.zones.iter().enumerate() {
            if !crate::valid_name(&z.name) {
                return Err(Error::InvalidName {
                    what: "zone",
                    name: z.name.clone(),
                    rule: crate::NAME_RULE,
                });
            }
            if self.zones[..k].iter().any(|o| o.name == z.name) {
                return Err(Error::Duplicate {
                    what: "zone",
                    name: z.name.clone(),
                    detail: String::new(),
                });
            }
            if z.nodes.is_empty() {
                return Err(Error::Unknown {
                    what: "node",
                    name: "(none listed)".into(),
                    by: format!("zone `{}`", z.name),
                });
            }
            for &n in &z.nodes {
                if let Some(other) = of_node.insert(n, &z.name) {
                    return Err(Error::Duplicate {
                        what: "node",
                        name: n.to_string(),
                        detail: format!(": in zone `{other}` and zone `{}`", z.name),
                    });
                }
            }
        }
        let mural: Vec<u16> = self
            .zones
            .iter()
            .filter(|z| z.mural)
            .flat_map(|z| z.nodes.iter().copied())
            .collect();
        let mut cfg = self;
        cfg.mural_nodes.extend(mural);
        Ok(cfg)
    }
}

/// The baseline stops following the values while any score is at least this,
const BASELINE_FREEZE: f64 = 0.25;
/// but for at most this long (a frozen baseline must not lock itself: a slow daily
/// temperature swing would otherwise keep a rule above the freeze level for ever).
const BASELINE_MAX_FREEZE_S: f64 = 900.0;

#[derive(Debug, Clone, Default)]
struct Track {
    baseline: Option<Levels>,
    frozen_since: Option<f64>,
    last_t: f64,
    temps: VecDeque<(f64, f64)>,
    streak: BTreeMap<Kind, u32>,
}

/// The per-node detector: readings in, conditions that reached alarm level out.
#[derive(Debug, Clone)]
pub struct Detector {
    method: Method,
    tracks: HashMap<u16, Track>,
}

fn values(r: &Record) -> Levels {
    Levels {
        temperature_c: r.temperature_c.unwrap_or(f64::NAN),
        humidity_pct: r.humidity_pct.unwrap_or(f64::NAN),
        co_ppm: r.co_ppm.unwrap_or(f64::NAN),
        smoke_pct_m: r.smoke_pct_m.unwrap_or(f64::NAN),
        flame: r.flame.map_or(f64::NAN, f64::from),
    }
}

/// Least-squares slope of (t, y), per minute; NaN with fewer than 3 points.
fn slope_per_min(pts: &VecDeque<(f64, f64)>) -> f64 {
    let n = pts.len() as f64;
    if pts.len() < 3 {
        return f64::NAN;
    }
    let (mt, my) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), (t, y)| (a + t / n, b + y / n));
    let (sxy, sxx) = pts.iter().fold((0.0, 0.0), |(a, b), (t, y)| {
        (a + (t - mt) * (y - my), b + (t - mt) * (t - mt))
    });
    if sxx > 0.0 {
        60.0 * sxy / sxx
    } else {
        f64::NAN
    }
}

fn mix(a: f64, b: f64, w: f64) -> f64 {
    match (a.is_finite(), b.is_finite()) {
        (true, true) => a + w * (b - a),
        (false, _) => b,
        (true, false) => a,
    }
}

impl Detector {
    /// A detector with no history.
    pub fn new(method: Method) -> Self {
        Self {
            method,
            tracks: HashMap::new(),
        }
    }

    /// Forgets the confirmation streak of (node, kind): a reset re-arms the rule.
    pub fn rearm(&mut self, node: u16, kind: Kind) {
        if let Some(t) = self.tracks.get_mut(&node) {
            t.streak.remove(&kind);
        }
    }

    /// Re-arms every rule of `node`.
    pub fn rearm_all(&mut self, node: u16) {
        if let Some(t) = self.tracks.get_mut(&node) {
            t.streak.clear();
        }
    }

    /// One reading at `t`: the (kind, detail) of every rule confirmed at alarm level, and a
    /// pre-alarm if the highest score is at pre-alarm level (improved rules only).
    pub fn observe(&mut self, r: &Record, t: f64) -> Vec<(Kind, String)> {
        let v = values(r);
        let tr = self.tracks.entry(r.node).or_default();
        if t < tr.last_t {
            // an old reading replayed after an outage: stored, not re-detected
            return Vec::new();
        }
        let dt = t - tr.last_t;
        tr.last_t = t;
        let base = *tr.baseline.get_or_insert(v);
        let (scores, pre, confirm): (Vec<(Kind, f64)>, Option<f64>, u32) = match &self.method {
            Method::Fixed(th) => (th.scores(&v).to_vec(), None, 1),
            Method::Improved(rules) => {
                if v.temperature_c.is_finite() {
                    tr.temps.push_back((t, v.temperature_c));
                }
                while tr
                    .temps
                    .front()
                    .is_some_and(|(s, _)| *s < t - rules.slope_window_s)
                {
                    tr.temps.pop_front();
                }
                let d = Deltas::between(&v, &base, slope_per_min(&tr.temps));
                let s = rules.scores(&d);
                let top = s.iter().map(|x| x.1).fold(0.0, f64::max);
                let frozen = if top >= BASELINE_FREEZE {
                    let since = *tr.frozen_since.get_or_insert(t);
                    t - since < BASELINE_MAX_FREEZE_S
                } else {
                    tr.frozen_since = None;
                    false
                };
                if !frozen {
                    let w = (dt / rules.baseline_tau_s).clamp(0.0, 1.0);
                    let b = tr.baseline.as_mut().expect("set above");
                    b.temperature_c = mix(b.temperature_c, v.temperature_c, w);
                    b.humidity_pct = mix(b.humidity_pct, v.humidity_pct, w);
                    b.co_ppm = mix(b.co_ppm, v.co_ppm, w);
                    b.smoke_pct_m = mix(b.smoke_pct_m, v.smoke_pct_m, w);
                    b.flame = mix(b.flame, v.flame, w);
                }
                (s.to_vec(), Some(rules.pre_alarm), rules.confirm)
            }
        };
        let mut out = Vec::new();
        let detail = |k: Kind, s: f64| {
            format!(
                "{} score {:.2}: T {:.1} °C, CO {:.1} ppm, smoke {:.2} %/m, flame {:.0}",
                k.name(),
                s,
                v.temperature_c,
                v.co_ppm,
                v.smoke_pct_m,
                v.flame
            )
        };
        let mut top = (Kind::PreAlarm, 0.0);
        for (k, s) in scores {
            if s > top.1 {
                top = (k, s);
            }
            let streak = tr.streak.entry(k).or_insert(0);
            *streak = if s >= 1.0 { *streak + 1 } else { 0 };
            if *streak >= confirm {
                out.push((k, detail(k, s)));
            }
        }
        if let Some(level) = pre {
            let streak = tr.streak.entry(Kind::PreAlarm).or_insert(0);
            *streak = if top.1 >= level { *streak + 1 } else { 0 };
            if *streak >= confirm {
                out.push((Kind::PreAlarm, detail(top.0, top.1)));
            }
        }
        out
    }
}

/// The event book: at most one uncleared event per (node, gateway, kind).
#[derive(Debug, Clone, Default)]
pub struct Book {
    open: BTreeMap<i64, Event>,
    next_id: i64,
}

type Key = (Option<u16>, Option<String>, Kind);

impl Book {
    /// Events not yet cleared, by id.
    pub fn open(&self) -> impl Iterator<Item = &Event> {
        self.open.values()
    }

    /// The open event with this key.
    fn find(&self, key: &Key) -> Option<&Event> {
        self.open
            .values()
            .find(|e| (e.node, e.gateway.as_ref(), e.kind) == (key.0, key.1.as_ref(), key.2))
    }

    /// Restores events after a restart; ids continue after `max_id`.
    pub fn restore(&mut self, events: Vec<Event>, max_id: i64) {
        for e in events {
            if e.state != EventState::Cleared {
                self.open.insert(e.id, e);
            }
        }
        self.next_id = self.next_id.max(max_id);
    }

    /// Raises an event unless one with the key is open; the new event.
    pub fn raise(
        &mut self,
        key: Key,
        t: f64,
        detail: String,
        recommendation: Option<Agent>,
    ) -> Option<Event> {
        if self.find(&key).is_some() {
            return None;
        }
        self.next_id += 1;
        let e = Event {
            id: self.next_id,
            node: key.0,
            gateway: key.1,
            kind: key.2,
            class: key.2.class(),
            state: EventState::Active,
            raised_at: t,
            updated_at: t,
            detail,
            recommendation: recommendation.filter(|_| key.2.class() == Class::Alarm),
        };
        self.open.insert(e.id, e.clone());
        Some(e)
    }

    /// Moves event `id` to `to` (acknowledge, silence or reset); the changed event.
    pub fn transition(&mut self, id: i64, to: EventState, t: f64) -> Result<Event, Error> {
        let e = self.open.get_mut(&id).ok_or(Error::NoOpenEvent { id })?;
        // a disablement ends only by enabling its point
        let allowed = !(matches!(e.class, Class::Disablement | Class::Test)
            && to == EventState::Cleared)
            && matches!(
                (e.state, to),
                (EventState::Active, EventState::Acknowledged)
                    | (
                        EventState::Active | EventState::Acknowledged,
                        EventState::Silenced
                    )
                    | (_, EventState::Cleared)
            );
        if !allowed {
            return Err(Error::Transition {
                id,
                from: e.state,
                to,
            });
        }
        e.state = to;
        e.updated_at = t;
        let e = e.clone();
        if to == EventState::Cleared {
            self.open.remove(&id);
        }
        Ok(e)
    }

    /// Whether an alarm is open and not silenced (the speaker should sound).
    pub fn sounding(&self) -> bool {
        self.open
            .values()
            .any(|e| e.class == Class::Alarm && e.state != EventState::Silenced)
    }

    /// Ends a disablement or a test, or resets a walk test's event: the event cleared.
    fn clear(&mut self, id: i64, t: f64) -> Option<Event> {
        let mut e = self.open.remove(&id)?;
        e.state = EventState::Cleared;
        e.updated_at = t;
        Some(e)
    }

    /// Whether a trouble or supervisory event is open and not silenced (the control unit's
    /// trouble signal should sound).
    pub fn trouble_sounding(&self) -> bool {
        self.open.values().any(|e| {
            matches!(e.class, Class::Trouble | Class::Supervisory)
                && e.state != EventState::Silenced
        })
    }

    /// Troubles and supervisory events silenced, and disablements acknowledged or silenced,
    /// at least `after` seconds before `t` and not cleared: active again (their signal
    /// re-sounds, the disablement is a daily reminder); the changed events.
    fn resound(&mut self, t: f64, after: f64) -> Vec<Event> {
        let mut out = Vec::new();
        for e in self.open.values_mut() {
            let quiet = match e.class {
                Class::Trouble | Class::Supervisory => e.state == EventState::Silenced,
                Class::Disablement => e.state != EventState::Active,
                _ => false,
            };
            if quiet && t - e.updated_at >= after {
                e.state = EventState::Active;
                e.updated_at = t;
                out.push(e.clone());
            }
        }
        out
    }
}

/// Detection, supervision and the event book together: the control unit's logic, pure and
/// clock-free (every call takes the time), so tests run days of simulated time in seconds.
#[derive(Debug, Clone)]
pub struct Engine {
    cfg: EngineConfig,
    detector: Detector,
    book: Book,
    // ordered maps: supervision raises its troubles in address order, run after run
    last_seen: BTreeMap<u16, f64>,
    gateways: BTreeMap<String, f64>,
    /// Disabled points and their events.
    disabled: BTreeMap<Point, i64>,
    /// Zones in test mode and their events.
    testing: BTreeMap<String, i64>,
}

impl Engine {
    /// An engine with validated configuration.
    pub fn new(cfg: EngineConfig) -> Result<Self, Error> {
        let cfg = cfg.validated()?;
        Ok(Self {
            detector: Detector::new(cfg.detection),
            cfg,
            book: Book::default(),
            last_seen: BTreeMap::new(),
            gateways: BTreeMap::new(),
            disabled: BTreeMap::new(),
            testing: BTreeMap::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EngineConfig {
        &self.cfg
    }

    /// The event book.
    pub fn book(&self) -> &Book {
        &self.book
    }

    /// Restores open events and the nodes' last readings after a restart (at `now`: a node
    /// last heard before the restart is supervised from then).
    pub fn restore(&mut self, events: Vec<Event>, max_id: i64, last_seen: Vec<(u16, f64)>) {
        for e in events.iter().filter(|e| e.state != EventState::Cleared) {
            if let Some(p) = Point::of(e) {
                self.disabled.insert(p, e.id);
            }
            if let (Kind::WalkTest, Some(z)) = (e.kind, &e.gateway) {
                self.testing.insert(z.clone(), e.id);
            }
        }
        self.book.restore(events, max_id);
        for (n, t) in last_seen {
            self.last_seen.insert(n, t);
        }
    }

    fn recommend(&self, node: u16) -> Agent {
        if self.cfg.mural_nodes.contains(&node) {
            Agent::Powder
        } else {
            Agent::Water
        }
    }

    /// Whether water is allowed at `node` (not a mural zone).
    pub fn water_allowed(&self, node: u16) -> bool {
        !self.cfg.mural_nodes.contains(&node)
    }

    /// One reading taken at `t` and received at `now`: the events it raises (dated `now`).
    pub fn observe(&mut self, r: &Record, t: f64, now: f64) -> Vec<Event> {
        let seen = self.last_seen.entry(r.node).or_insert(t);
        *seen = seen.max(t);
        let mut raised = Vec::new();
        let hits = self.detector.observe(r, t);
        if self.is_disabled(Point::Node { node: r.node }) {
            return raised; // the baseline follows; nothing is raised
        }
        for (kind, detail) in hits {
            let rec = Some(self.recommend(r.node));
            raised.extend(
                self.book
                    .raise((Some(r.node), None, kind), now, detail, rec),
            );
        }
        let fault = [
            ("temperature", r.temperature_c.is_none()),
            ("humidity", r.humidity_pct.is_none()),
            ("co", r.co_ppm.is_none()),
            ("smoke", r.smoke_pct_m.is_none()),
            ("flame", r.flame.is_none()),
        ];
        // the names are only gathered for a faulty record (every reading passes here)
        if fault.iter().any(|(_, bad)| *bad) {
            let faulty: Vec<&str> = fault
                .iter()
                .filter_map(|(n, bad)| bad.then_some(*n))
                .collect();
            let d = format!("fault code from: {}", faulty.join(", "));
            raised.extend(
                self.book
                    .raise((Some(r.node), None, Kind::SensorFault), now, d, None),
            );
        }
        if let Some(b) = r.battery_pct.filter(|b| *b <= self.cfg.low_battery_pct) {
            raised.extend(self.book.raise(
                (Some(r.node), None, Kind::LowBattery),
                now,
                format!("battery {b} %"),
                None,
            ));
        }
        // every reading passes here: the zone is looked up only while a test runs
        if !self.testing.is_empty()
            && let Some(zone) = self.zone_of(r.node).map(|z| z.name.clone())
            && self.testing.contains_key(&zone)
        {
            // walk test: logged, reset at once (nothing stays open, so nothing sounds), and
            // re-armed for the next device tested
            for e in &mut raised {
                if let Some(done) = self.book.clear(e.id, now) {
                    *e = done;
                    e.detail = format!("walk test of zone {zone}: {}", e.detail);
                }
                self.detector.rearm(r.node, e.kind);
            }
        }
        raised
    }

    /// Puts `zone` in test mode (walk test) for `reason`: the test condition's event. While
    /// it lasts every alarm and trouble of the zone's nodes is logged and reset at once, so
    /// it drives no output.
    pub fn start_test(&mut self, zone: &str, reason: String, now: f64) -> Result<Event, Error> {
        if self.zone(zone).is_none() {
            return Err(Error::Unknown {
                what: "zone",
                name: zone.to_string(),
                by: "test".into(),
            });
        }
        if self.testing.contains_key(zone) {
            return Err(Error::Duplicate {
                what: "walk test of zone",
                name: zone.to_string(),
                detail: String::new(),
            });
        }
        let e = self
            .book
            .raise(
                (None, Some(zone.to_string()), Kind::WalkTest),
                now,
                reason,
                None,
            )
            .ok_or(Error::Inconsistent("a walk test event is already open"))?;
        self.testing.insert(zone.to_string(), e.id);
        Ok(e)
    }

    /// Ends `zone`'s test mode: its event, cleared.
    pub fn end_test(&mut self, zone: &str, now: f64) -> Result<Event, Error> {
        let id = self.testing.remove(zone).ok_or_else(|| Error::Unknown {
            what: "walk test of zone",
            name: zone.to_string(),
            by: "end of test".into(),
        })?;
        self.book.clear(id, now).ok_or(Error::NoOpenEvent { id })
    }

    /// A sign of life from a gateway.
    pub fn gateway_seen(&mut self, gateway: &str, now: f64) {
        self.gateways.insert(gateway.to_string(), now);
    }

    /// Supervision at `now`: troubles for nodes and gateways silent too long, and silenced
    /// troubles that re-sound ([`EngineConfig::resound_s`]).
    pub fn supervise(&mut self, now: f64) -> Vec<Event> {
        let mut out = self.book.resound(now, self.cfg.resound_s);
        let lost: Vec<(u16, f64)> = self
            .last_seen
            .iter()
            .filter(|(n, t)| {
                now - **t > self.cfg.supervision_s
                    && !self.disabled.contains_key(&Point::Node { node: **n })
            })
            .map(|(n, t)| (*n, *t))
            .collect();
        for (n, t) in lost {
            let d = format!("silent since {t:.1} s ({:.0} s)", now - t);
            out.extend(
                self.book
                    .raise((Some(n), None, Kind::NodeLost), now, d, None),
            );
        }
        let gone: Vec<(String, f64)> = self
            .gateways
            .iter()
            .filter(|(_, t)| now - **t > self.cfg.gateway_timeout_s)
            .map(|(g, t)| (g.clone(), *t))
            .collect();
        for (g, t) in gone {
            let d = format!("gateway silent since {t:.1} s");
            out.extend(
                self.book
                    .raise((None, Some(g), Kind::GatewayLost), now, d, None),
            );
        }
        out
    }

    /// Acknowledges, silences or resets event `id`.
    pub fn transition(&mut self, id: i64, to: EventState, now: f64) -> Result<Event, Error> {
        let e = self.book.transition(id, to, now)?;
        if let (EventState::Cleared, Some(n)) = (to, e.node) {
            self.detector.rearm(n, e.kind);
            self.detector.rearm(n, Kind::PreAlarm);
        }
        Ok(e)
    }

    /// An operator's manual alarm (`on`) or the silencing of every open alarm (`off`).
    pub fn manual(&mut self, on: bool, now: f64) -> Vec<Event> {
        if on {
            return self
                .book
                .raise((None, None, Kind::Manual), now, "manual alarm".into(), None)
                .into_iter()
                .collect();
        }
        let ids: Vec<i64> = self
            .book
            .open()
            .filter(|e| e.class == Class::Alarm && e.state != EventState::Silenced)
            .map(|e| e.id)
            .collect();
        ids.into_iter()
            .filter_map(|id| self.book.transition(id, EventState::Silenced, now).ok())
            .collect()
    }

    /// A control frame that was not executed (`node`: its node, `None` for a broadcast
    /// through `gateway`): the latching trouble, one per output until reset
    /// ([`Kind::LinkFault`] for a link test, [`Kind::OutputFault`] otherwise).
    pub fn output_failed(
        &mut self,
        node: Option<u16>,
        gateway: &str,
        control: &Control,
        what: String,
        now: f64,
    ) -> Option<Event> {
        let gw = node.is_none().then(|| gateway.to_string());
        let kind = match control {
            Control::Test => Kind::LinkFault,
            _ => Kind::OutputFault,
        };
        self.book.raise((node, gw, kind), now, what, None)
    }

    /// The zone of `node`, if any.
    pub fn zone_of(&self, node: u16) -> Option<&Zone> {
        self.cfg.zones.iter().find(|z| z.nodes.contains(&node))
    }

    /// The zone named `name`.
    pub fn zone(&self, name: &str) -> Option<&Zone> {
        self.cfg.zones.iter().find(|z| z.name == name)
    }

    /// Whether `point` is disabled.
    pub fn is_disabled(&self, point: Point) -> bool {
        self.disabled.contains_key(&point)
    }

    /// Disables `point` for `reason` (who and why, for the audit): the disablement event,
    /// shown as its own condition and active again daily until the point is enabled.
    pub fn disable(&mut self, point: Point, reason: String, now: f64) -> Result<Event, Error> {
        if reason.trim().is_empty() {
            return Err(Error::Inconsistent("a disablement needs a reason"));
        }
        if self.disabled.contains_key(&point) {
            return Err(Error::Duplicate {
                what: "disablement of",
                name: point.to_string(),
                detail: String::new(),
            });
        }
        let e = self
            .book
            .raise(point.key(), now, reason, None)
            .ok_or(Error::Inconsistent("a disablement event is already open"))?;
        self.disabled.insert(point, e.id);
        Ok(e)
    }

    /// Enables `point` again: its disablement event, cleared. A node's rules are re-armed, so
    /// a condition present now raises its event.
    pub fn enable(&mut self, point: Point, now: f64) -> Result<Event, Error> {
        let id = self.disabled.remove(&point).ok_or_else(|| Error::Unknown {
            what: "disablement of",
            name: point.to_string(),
            by: "enable".into(),
        })?;
        if let Point::Node { node } = point {
            self.detector.rearm_all(node);
        }
        self.book.clear(id, now).ok_or(Error::NoOpenEvent { id })
    }

    /// An agent released at `node`: the latching supervisory event.
    pub fn released(&mut self, node: u16, agent: Agent, now: f64) -> Option<Event> {
        self.book.raise(
            (Some(node), None, Kind::Extinguishing),
            now,
            format!("{agent:?} released"),
            None,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(node: u16, t: f64, co: f64, smoke: f64, flame: u8) -> Record {
        Record {
            node,
            temperature_c: Some(t),
            humidity_pct: Some(40.0),
            co_ppm: Some(co),
            smoke_pct_m: Some(smoke),
            flame: Some(flame),
            battery_pct: Some(90),
        }
    }

    #[test]
    fn slope_is_exact_on_a_line() {
        let pts: VecDeque<(f64, f64)> = (0..10)
            .map(|i| (f64::from(i), 2.0 + 0.5 * f64::from(i)))
            .collect();
        assert!((slope_per_min(&pts) - 30.0).abs() < 1e-9);
        assert!(slope_per_min(&VecDeque::from([(0.0, 1.0), (1.0, 2.0)])).is_nan());
    }

    #[test]
    fn each_rule_alarms_on_its_own_pattern_after_confirmation() {
        let rules = Rules::default();
        type Pattern = Box<dyn Fn(f64) -> Record>;
        let cases: Vec<(Kind, Pattern)> = vec![
            (
                Kind::Heat,
                Box::new(|u| rec(1, if u > 0.0 { 60.0 } else { 20.0 }, 1.0, 0.0, 0)),
            ),
            (
                Kind::RateOfRise,
                Box::new(|u| rec(1, 20.0 + 0.25 * u.max(0.0), 1.0, 0.0, 0)),
            ),
            (
                Kind::SmokeCo,
                Box::new(|u| {
                    let k = if u > 0.0 { 1.0 } else { 0.0 };
                    rec(1, 20.0, 1.0 + 10.0 * k, 2.5 * k, 0)
                }),
            ),
            (
                Kind::FlameHeat,
                Box::new(|u| {
                    let k = if u > 0.0 { 1.0 } else { 0.0 };
                    rec(1, 20.0 + 4.5 * k, 1.0, 0.0, (5.0 + 100.0 * k) as u8)
                }),
            ),
            (
                Kind::Flame,
                Box::new(|u| rec(1, 20.0, 1.0, 0.0, if u > 0.0 { 120 } else { 4 })),
            ),
            (
                Kind::Co,
                Box::new(|u| rec(1, 20.0, if u > 0.0 { 160.0 } else { 1.0 }, 0.0, 0)),
            ),
            (
                Kind::Smoke,
                Box::new(|u| rec(1, 20.0, 1.0, if u > 0.0 { 13.0 } else { 0.0 }, 0)),
            ),
        ];
        for (kind, f) in cases {
            let mut d = Detector::new(Method::Improved(rules));
            let mut first = None;
            for i in -50..60 {
                let t = 2.0 * f64::from(i);
                for (k, _) in d.observe(&f(t), t) {
                    if k == kind && first.is_none() {
                        first = Some(t);
                    }
                }
            }
            let first = first.unwrap_or_else(|| panic!("{kind:?} never alarmed"));
            assert!((0.0..=60.0).contains(&first), "{kind:?} at {first}");
            // one sample is never enough
            assert!(first >= 2.0, "{kind:?} alarmed on the first sample");
        }
    }

    #[test]
    fn a_steady_lamp_is_learnt_and_a_puff_is_ignored() {
        let mut d = Detector::new(Method::Improved(Rules::default()));
        let mut kinds = HashSet::new();
        for i in 0..3600 {
            let t = 2.0 * f64::from(i);
            // lamp: flame 140 ± 25, smoke 0.43, CO 3.8; a puff between 2000 and 2180 s
            let puff = if (2000.0..2180.0).contains(&t) {
                1.0
            } else {
                0.0
            };
            let flicker = ((i * 7919) % 51) as f64 - 25.0;
            let r = rec(
                9,
                15.0 + puff,
                3.8 + 6.0 * puff,
                0.43 + puff,
                (140.0 + 60.0 * puff + flicker) as u8,
            );
            kinds.extend(d.observe(&r, t).into_iter().map(|(k, _)| k));
        }
        assert!(kinds.is_empty(), "{kinds:?}");
        // the default fixed thresholds alarm on the steady flame
        let mut p = Detector::new(Method::Fixed(Thresholds::default()));
        let hits = p.observe(&rec(9, 15.0, 3.8, 0.43, 140), 0.0);
        assert_eq!(hits[0].0, Kind::ThresholdFlame);
    }

    #[test]
    fn commissioning_raises_each_threshold_above_the_logged_day() {
        let log = [rec(1, 21.0, 8.0, 0.5, 150), rec(2, 30.0, 2.0, 6.0, 20)];
        let t = Thresholds::default().commissioned(&log, 1.2).unwrap();
        // flame 1.2 × 150, smoke 1.2 × 6; temperature and CO keep their defaults (57 > 36,
        // 50 > 9.6)
        assert_eq!(
            t,
            Thresholds {
                temperature_c: 57.0,
                co_ppm: 50.0,
                smoke_pct_m: 1.2 * 6.0,
                flame: 1.2 * 150.0,
            }
        );
        // a fault (None) is not a reading
        let mut faulty = rec(3, 21.0, 1.0, 0.1, 10);
        faulty.flame = None;
        assert_eq!(
            Thresholds::default()
                .commissioned(&[faulty], 1.2)
                .unwrap()
                .flame,
            100.0
        );
        for bad in [0.9, f64::NAN, f64::INFINITY] {
            assert!(
                Thresholds::default().commissioned(&log, bad).is_err(),
                "{bad}"
            );
        }
        // commissioned on the lamp, the threshold no longer alarms on it
        let mut p = Detector::new(Method::Fixed(t));
        assert!(p.observe(&rec(9, 15.0, 3.8, 0.43, 140), 0.0).is_empty());
    }

    #[test]
    fn one_event_per_key_until_reset_then_rearmed() {
        let mut e = Engine::new(EngineConfig {
            mural_nodes: [1].into(),
            ..EngineConfig::default()
        })
        .unwrap();
        let mut raised = Vec::new();
        for i in 0..20 {
            let t = 2.0 * f64::from(i);
            raised.extend(e.observe(&rec(1, 70.0, 1.0, 0.0, 0), t, t));
        }
        let heat: Vec<&Event> = raised.iter().filter(|x| x.kind == Kind::Heat).collect();
        assert_eq!(heat.len(), 1, "no flood");
        assert_eq!(heat[0].recommendation, Some(Agent::Powder), "mural zone");
        assert_eq!(heat[0].raised_at, 2.0);
        let id = heat[0].id;
        assert!(e.book().sounding());
        e.transition(id, EventState::Acknowledged, 41.0).unwrap();
        assert!(matches!(
            e.transition(id, EventState::Acknowledged, 41.0),
            Err(Error::Transition {
                from: EventState::Acknowledged,
                to: EventState::Acknowledged,
                ..
            })
        ));
        e.transition(id, EventState::Silenced, 42.0).unwrap();
        assert!(!e.book().sounding() || e.book().open().any(|x| x.kind != Kind::Heat));
        e.transition(id, EventState::Cleared, 43.0).unwrap();
        assert!(matches!(
            e.transition(id, EventState::Cleared, 43.0),
            Err(Error::NoOpenEvent { id: i }) if i == id
        ));
        // still hot: re-raised after confirmation, with a new id
        let again: Vec<Event> = (22..25)
            .flat_map(|i| {
                e.observe(
                    &rec(1, 70.0, 1.0, 0.0, 0),
                    2.0 * f64::from(i),
                    2.0 * f64::from(i),
                )
            })
            .filter(|x| x.kind == Kind::Heat)
            .collect();
        assert_eq!(again.len(), 1);
        assert!(again[0].id > id);
    }

    #[test]
    fn supervision_latches_lost_nodes_and_gateways() {
        let mut e = Engine::new(EngineConfig::default()).unwrap();
        e.observe(&rec(5, 20.0, 1.0, 0.0, 0), 0.0, 0.0);
        e.gateway_seen("gw", 0.0);
        assert!(e.supervise(59.0).is_empty());
        let g = e.supervise(61.0);
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].kind, Kind::GatewayLost);
        assert!(e.supervise(170.0).is_empty());
        let n = e.supervise(181.0);
        assert_eq!(
            (n.len(), n[0].kind, n[0].node),
            (1, Kind::NodeLost, Some(5))
        );
        // back again: the trouble stays until reset
        e.observe(&rec(5, 20.0, 1.0, 0.0, 0), 190.0, 190.0);
        assert!(e.book().open().any(|x| x.kind == Kind::NodeLost));
        assert!(e.supervise(191.0).is_empty());
    }

    #[test]
    fn faults_and_batteries_are_troubles() {
        let mut e = Engine::new(EngineConfig::default()).unwrap();
        let mut r = rec(3, 20.0, 1.0, 0.0, 0);
        r.temperature_c = None;
        r.battery_pct = Some(10);
        let ev = e.observe(&r, 0.0, 0.0);
        let kinds: Vec<Kind> = ev.iter().map(|x| x.kind).collect();
        assert_eq!(kinds, vec![Kind::SensorFault, Kind::LowBattery]);
        assert!(ev.iter().all(|x| x.class == Class::Trouble));
    }

    /// NFPA 72: a silenced trouble re-sounds every 24 h until the fault is cleared; a low
    /// battery keeps coming back; an alarm does not re-sound by itself.
    #[test]
    fn silenced_troubles_resound_after_a_day_until_cleared() {
        let mut e = Engine::new(EngineConfig::default()).unwrap();
        let mut r = rec(3, 20.0, 1.0, 0.0, 0);
        r.battery_pct = Some(10);
        let low = e.observe(&r, 0.0, 0.0)[0].clone();
        assert_eq!(low.kind, Kind::LowBattery);
        assert!(e.book().trouble_sounding());
        e.transition(low.id, EventState::Silenced, 100.0).unwrap();
        assert!(!e.book().trouble_sounding());
        // nothing before 24 h after the silence
        e.observe(&r, 86_000.0, 86_000.0);
        assert!(e.supervise(86_499.0).iter().all(|x| x.id != low.id));
        let back = e.supervise(86_500.0);
        let again = back.iter().find(|x| x.id == low.id).expect("re-sounded");
        assert_eq!(
            (again.state, again.updated_at),
            (EventState::Active, 86_500.0)
        );
        assert!(e.book().trouble_sounding());
        // silenced again: the next re-sound is a day after that
        e.transition(low.id, EventState::Silenced, 86_600.0)
            .unwrap();
        assert!(
            e.supervise(86_600.0 + 86_399.0)
                .iter()
                .all(|x| x.id != low.id)
        );
        // reset while the battery is still low: a new trouble at the next reading
        e.transition(low.id, EventState::Cleared, 90_000.0).unwrap();
        let new = e.observe(&r, 90_002.0, 90_002.0);
        assert!(
            new.iter()
                .any(|x| x.kind == Kind::LowBattery && x.id > low.id)
        );
        // a silenced alarm stays silenced
        let mut e = Engine::new(EngineConfig::default()).unwrap();
        for i in 0..3 {
            let t = 2.0 * f64::from(i);
            e.observe(&rec(1, 70.0, 1.0, 0.0, 0), t, t);
        }
        let heat = e.book().open().find(|x| x.kind == Kind::Heat).unwrap().id;
        e.transition(heat, EventState::Silenced, 10.0).unwrap();
        e.observe(&rec(1, 70.0, 1.0, 0.0, 0), 200_000.0, 200_000.0);
        e.supervise(200_000.0);
        assert_eq!(
            e.book().open().find(|x| x.id == heat).unwrap().state,
            EventState::Silenced
        );
    }

    /// EN 54-2 disablement: a disabled node raises nothing (no alarm, no trouble, no
    /// supervision), its condition is its own event, a daily reminder until enabled, a reset
    /// cannot end it; enabled, the node's rules are re-armed.
    #[test]
    fn a_disabled_node_raises_nothing_until_enabled() {
        let mut e = Engine::new(EngineConfig::default()).unwrap();
        let p = Point::Node { node: 1 };
        assert!(
            e.disable(p, " ".into(), 0.0).is_err(),
            "a reason is required"
        );
        let d = e
            .disable(p, "detector cleaning (by ana)".into(), 0.0)
            .unwrap();
        assert_eq!(
            (d.class, d.kind, d.node),
            (Class::Disablement, Kind::Disabled, Some(1))
        );
        assert!(e.disable(p, "again".into(), 1.0).is_err());
        assert!(matches!(
            e.transition(d.id, EventState::Cleared, 1.0),
            Err(Error::Transition { .. })
        ));
        let mut raised = Vec::new();
        let mut hot = rec(1, 70.0, 1.0, 0.0, 0);
        hot.battery_pct = Some(5);
        for i in 0..10 {
            let t = 2.0 * f64::from(i);
            raised.extend(e.observe(&hot, t, t));
        }
        raised.extend(e.supervise(1_000.0)); // silent for 980 s: no node_lost either
        assert!(raised.is_empty(), "{raised:?}");
        // the daily reminder
        e.transition(d.id, EventState::Acknowledged, 5.0).unwrap();
        let r = e.supervise(86_405.0);
        assert!(
            r.iter()
                .any(|x| x.id == d.id && x.state == EventState::Active),
            "{r:?}"
        );
        // enabled: the heat still present alarms again after confirmation
        let cleared = e.enable(p, 86_406.0).unwrap();
        assert_eq!((cleared.id, cleared.state), (d.id, EventState::Cleared));
        assert!(e.enable(p, 86_407.0).is_err());
        let after: Vec<Kind> = (0..3)
            .flat_map(|i| {
                let t = 86_408.0 + 2.0 * f64::from(i);
                e.observe(&hot, t, t)
            })
            .map(|x| x.kind)
            .collect();
        assert!(after.contains(&Kind::Heat), "{after:?}");
        assert!(after.contains(&Kind::LowBattery), "{after:?}");
        // restored after a restart from its open event
        let mut e2 = Engine::new(EngineConfig::default()).unwrap();
        let s = e2
            .disable(Point::Speakers, "works (by bo)".into(), 0.0)
            .unwrap();
        let mut e3 = Engine::new(EngineConfig::default()).unwrap();
        e3.restore(vec![s.clone()], s.id, vec![]);
        assert!(e3.is_disabled(Point::Speakers));
        assert_eq!(Point::of(&s), Some(Point::Speakers));
    }

    #[test]
    fn zones_are_validated_and_mural_zones_refuse_water() {
        let zone = |name: &str, nodes: &[u16], mural| Zone {
            name: name.into(),
            nodes: nodes.to_vec(),
            mural,
        };
        let with = |zones| {
            Engine::new(EngineConfig {
                zones,
                ..EngineConfig::default()
            })
        };
        let e = with(vec![
            zone("hall", &[1, 2], true),
            zone("store", &[3], false),
        ])
        .unwrap();
        assert!(!e.water_allowed(2) && e.water_allowed(3));
        assert_eq!(e.zone_of(2).map(|z| z.name.as_str()), Some("hall"));
        assert!(e.zone_of(9).is_none());
        for (zones, what) in [
            (vec![zone("a b", &[1], false)], "zone name `a b`"),
            (
                vec![zone("a", &[1], false), zone("a", &[2], false)],
                "zone `a` is configured twice",
            ),
            (vec![zone("a", &[], false)], "zone `a`: no node"),
            (
                vec![zone("a", &[1], false), zone("b", &[1], false)],
                "node `1` is configured twice: in zone `a` and zone `b`",
            ),
        ] {
            let err = with(zones).unwrap_err().to_string();
            assert!(err.contains(what), "{err}");
        }
    }

    /// EN 54-2 test condition: a zone's walk test logs each alarm and trouble and resets it
    /// at once (nothing stays open, nothing sounds), each device fires again when tested
    /// again, other zones are untouched; a reset cannot end the test, ending it restores
    /// normal alarms.
    #[test]
    fn a_walk_test_logs_and_resets_and_sounds_nothing() {
        let mut e = Engine::new(EngineConfig {
            zones: vec![Zone {
                name: "hall".into(),
                nodes: vec![1],
                mural: false,
            }],
            ..EngineConfig::default()
        })
        .unwrap();
        assert!(e.start_test("nowhere", "x".into(), 0.0).is_err());
        let t = e
            .start_test("hall", "annual test (by ana)".into(), 0.0)
            .unwrap();
        assert_eq!((t.class, t.gateway.as_deref()), (Class::Test, Some("hall")));
        assert!(e.start_test("hall", "again".into(), 0.0).is_err());
        assert!(e.transition(t.id, EventState::Cleared, 1.0).is_err());
        let hot = rec(1, 70.0, 1.0, 0.0, 0);
        let mut logged = Vec::new();
        for i in 0..3 {
            let t = 2.0 * f64::from(i);
            logged.extend(e.observe(&hot, t, t));
        }
        let heat: Vec<&Event> = logged.iter().filter(|x| x.kind == Kind::Heat).collect();
        assert_eq!(heat.len(), 1, "{logged:?}");
        assert_eq!(heat[0].state, EventState::Cleared);
        assert!(heat[0].detail.starts_with("walk test of zone hall: "));
        assert!(!e.book().sounding());
        assert!(e.book().open().all(|x| x.kind == Kind::WalkTest));
        // tested again (cool, then hot): logged again
        for i in 3..6 {
            let t = 2.0 * f64::from(i);
            e.observe(&rec(1, 20.0, 1.0, 0.0, 0), t, t);
        }
        let again: Vec<Event> = (6..9)
            .flat_map(|i| {
                let t = 2.0 * f64::from(i);
                e.observe(&hot, t, t)
            })
            .collect();
        assert!(
            again
                .iter()
                .any(|x| x.kind == Kind::Heat && x.state == EventState::Cleared)
        );
        // a node outside the zone alarms as usual
        let out: Vec<Event> = (0..3)
            .flat_map(|i| {
                let t = 20.0 + 2.0 * f64::from(i);
                e.observe(&rec(2, 70.0, 1.0, 0.0, 0), t, t)
            })
            .collect();
        assert!(
            out.iter()
                .any(|x| x.kind == Kind::Heat && x.state == EventState::Active)
        );
        // ended: the zone alarms for real
        assert_eq!(e.end_test("hall", 30.0).unwrap().state, EventState::Cleared);
        assert!(e.end_test("hall", 30.0).is_err());
        let real: Vec<Event> = (0..3)
            .flat_map(|i| {
                let t = 40.0 + 2.0 * f64::from(i);
                e.observe(
                    &rec(1, 20.0 + 50.0 * f64::from(i.min(1)), 1.0, 0.0, 0),
                    t,
                    t,
                )
            })
            .collect();
        assert!(
            real.iter()
                .any(|x| x.kind == Kind::Heat && x.state == EventState::Active),
            "{real:?}"
        );
    }

    #[test]
    fn a_failed_output_is_one_latching_trouble() {
        let mut e = Engine::new(EngineConfig::default()).unwrap();
        let powder = Control::Extinguish {
            agent: Agent::Powder,
        };
        let f = e
            .output_failed(Some(7), "gw", &powder, "no answer".into(), 5.0)
            .unwrap();
        assert_eq!(
            (f.class, f.kind, f.node, f.gateway.as_deref()),
            (Class::Trouble, Kind::OutputFault, Some(7), None)
        );
        assert!(
            e.output_failed(Some(7), "gw", &powder, "again".into(), 6.0)
                .is_none()
        );
        let speaker = Control::Speaker { on: true };
        let b = e
            .output_failed(None, "gw", &speaker, "partial".into(), 7.0)
            .unwrap();
        assert_eq!((b.node, b.gateway.as_deref()), (None, Some("gw")));
        let l = e
            .output_failed(None, "gw", &Control::Test, "partial".into(), 8.0)
            .unwrap();
        assert_eq!(
            (l.kind, l.gateway.as_deref()),
            (Kind::LinkFault, Some("gw"))
        );
    }

    #[test]
    fn bad_configuration_names_the_value() {
        let bad = EngineConfig {
            supervision_s: -1.0,
            ..EngineConfig::default()
        };
        assert!(
            Engine::new(bad)
                .unwrap_err()
                .to_string()
                .contains("supervision_s = -1")
        );
        let bad = EngineConfig {
            detection: Method::Improved(Rules {
                confirm: 0,
                ..Rules::default()
            }),
            ..EngineConfig::default()
        };
        assert!(
            Engine::new(bad)
                .unwrap_err()
                .to_string()
                .contains("confirm")
        );
    }
}
