//! The server's line protocol: one JSON object per line, over TCP (the paper's GPRS link and
//! the Android client's socket, which read lines too).
//!
//! Every connection starts with a hello ([`Up::Hello`]); the token decides the role
//! ([`Role`]). Then:
//! - a gateway sends [`Up::Readings`] (each reading numbered by the gateway's journal) and
//!   [`Up::Ping`]; the server answers [`Down::Ack`] with the gateway's contiguous mark (every
//!   reading up to it is committed to the database) after each batch's commit, and
//!   [`Down::Resend`] when readings above the mark are missing; it sends [`Down::Command`] frames to
//!   execute and gets [`Up::CommandResult`] back;
//! - a client sends [`Up::Watch`] (then receives [`Down::Reading`] and [`Down::Event`] as they
//!   happen), [`Up::Status`] (the open events) or [`Up::Command`]; commands are answered by
//!   [`Down::Result`].
//!
//! A line longer than [`MAX_LINE`] bytes or one that does not parse ends that connection (with a
//! [`Down::Error`] line first); other connections are unaffected.
use serde::{Deserialize, Serialize};

use crate::detect::Event;
use crate::frame::{Agent, Control, Record};

/// The longest line either side accepts, bytes.
pub const MAX_LINE: usize = 4 << 20;

/// A connection's role, decided by its token.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Sends readings, executes commands.
    Gateway,
    /// Reads and commands.
    Operator,
    /// Reads only.
    Viewer,
}

/// A reading as the gateway journals and sends it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reading {
    /// The gateway's sequence number (strictly increasing per gateway).
    pub seq: u64,
    /// When the gateway polled it, seconds.
    pub t: f64,
    /// The node's record.
    pub record: Record,
}

/// An operator's command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "cmd")]
pub enum Command {
    /// Manual alarm: speaker on everywhere (`on`), or silence every alarm and stop the speaker.
    Alarm {
        /// On or off.
        on: bool,
    },
    /// Acknowledge an event.
    Ack {
        /// Event id.
        id: i64,
    },
    /// Silence an event (acknowledges it; the speaker stops when no alarm is left sounding).
    Silence {
        /// Event id.
        id: i64,
    },
    /// Reset an event.
    Reset {
        /// Event id.
        id: i64,
    },
    /// Release an agent at a node (water is refused in mural zones).
    Extinguish {
        /// Agent.
        agent: Agent,
        /// Node address.
        node: u16,
    },
    /// Disable a point (a node's detection, the speakers, a node's release) until enabled.
    Disable {
        /// What.
        point: crate::detect::Point,
        /// Why (required; logged with who asked).
        reason: String,
    },
    /// Enable a disabled point again.
    Enable {
        /// What.
        point: crate::detect::Point,
    },
    /// Disable every node of a zone (each its own disablement, naming the zone).
    DisableZone {
        /// The zone's name.
        zone: String,
        /// Why (required).
        reason: String,
    },
    /// Enable every disabled node of a zone.
    EnableZone {
        /// The zone's name.
        zone: String,
    },
    /// Put a zone in test mode (walk test) or end it: while on, every alarm and trouble of its
    /// nodes is logged and reset at once, and drives no output.
    Test {
        /// The zone's name.
        zone: String,
        /// Start (true) or end.
        on: bool,
        /// Why (required to start).
        #[serde(default)]
        reason: String,
    },
}

/// What hello says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hello {
    /// A gateway.
    Gateway,
    /// A client (operator or viewer by token).
    Client,
}

/// Lines to the server.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Up {
    /// The first line.
    Hello {
        /// Who connects.
        hello: Hello,
        /// Its token.
        token: String,
        /// A gateway's name (its site), required for gateways.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        gateway: Option<String>,
        /// A client's user name; `token` is then the user's password.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        user: Option<String>,
    },
    /// Readings from the gateway's journal, in sequence order.
    Readings {
        /// The batch.
        readings: Vec<Reading>,
        /// The journal's epoch (see [`crate::journal`]): sequence numbers count within it.
        #[serde(default)]
        epoch: u64,
    },
    /// The gateway is alive (sent every poll).
    Ping,
    /// A command's outcome at the gateway.
    CommandResult {
        /// The command's id.
        id: i64,
        /// Executed by every addressed node.
        ok: bool,
        /// What happened.
        detail: String,
    },
    /// Stream readings and events to this connection.
    Watch,
    /// Ask for the open events.
    Status,
    /// A command.
    Command {
        /// What to do.
        command: Command,
    },
}

/// Lines from the server.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Down {
    /// Hello accepted.
    Welcome {
        /// The role the token gave.
        role: Role,
    },
    /// The connection is being closed for this reason.
    Error {
        /// Why.
        error: String,
    },
    /// Every reading of `epoch` up to `seq` is committed.
    Ack {
        /// Highest committed sequence number.
        seq: u64,
        /// The journal epoch it counts in.
        #[serde(default)]
        epoch: u64,
    },
    /// Readings of `epoch` above `after` are missing (the ack stays at `after`): send them
    /// again.
    Resend {
        /// The gateway's contiguous mark.
        after: u64,
        /// The journal epoch it counts in.
        #[serde(default)]
        epoch: u64,
    },
    /// A control frame for the gateway to send, signed by the server ([`command_mac`]); the
    /// gateway executes it only with a valid signature, before it expires, once.
    Command {
        /// Command id (answer with it).
        id: i64,
        /// Node address (`0xFFFF`: all).
        addr: u16,
        /// What to send.
        control: Control,
        /// Until when it may be executed, milliseconds since 1970 (UTC).
        #[serde(default)]
        expires_ms: u64,
        /// [`command_mac`] of the command with the gateway's secret, hexadecimal.
        #[serde(default)]
        mac: String,
    },
    /// A reading, to watchers.
    Reading {
        /// The gateway.
        gateway: String,
        /// The reading.
        reading: Reading,
    },
    /// A new or changed event, to watchers.
    Event {
        /// The event.
        event: Event,
    },
    /// The open events.
    Status {
        /// Highest priority first.
        events: Vec<Event>,
    },
    /// A command's outcome.
    Result {
        /// Done.
        ok: bool,
        /// The command's id (if it was logged).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<i64>,
        /// What happened or why it was refused.
        detail: String,
    },
}

/// A node's state as operators see it (the highest open event on it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeState {
    /// An open fire alarm (or a manual alarm, which covers every node).
    Alarm,
    /// An open pre-alarm.
    PreAlarm,
    /// An open supervisory event (agent released).
    Supervisory,
    /// Not heard for the supervision time, or its gateway lost.
    Offline,
    /// Another trouble (sensor fault, low battery).
    Trouble,
    /// Its detection disabled by an operator.
    Disabled,
    /// Nothing open.
    Normal,
}

/// One node in a [`Snapshot`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeView {
    /// Address.
    pub node: u16,
    /// The gateway it reports through (empty until it reported).
    pub gateway: String,
    /// Its name on the floor plan (empty if none is configured).
    pub name: String,
    /// Floor-plan position, metres (if configured).
    pub pos: Option<[f64; 2]>,
    /// State.
    pub state: NodeState,
    /// When its latest reading was taken (gateway clock, seconds).
    pub t: Option<f64>,
    /// Its latest reading.
    pub record: Option<Record>,
    /// How it belongs to its gateway: provisioned (in the gateway's node list) or bound when
    /// it first reported through it (an operator should confirm that binding).
    #[serde(default)]
    pub binding: Binding,
}

/// How a node belongs to its gateway.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Binding {
    /// Not heard from yet.
    #[default]
    None,
    /// In its gateway's configured node list.
    Provisioned,
    /// Bound to the first gateway that reported it.
    FirstReport,
}

/// One point of a node's history (what the dashboard's charts draw): 32 bytes, so 12 h at
/// one point per 10 s is 138 kB per node.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HistoryPoint {
    /// When the reading was taken (gateway clock, seconds).
    pub t: f64,
    /// °C (`None`: sensor fault).
    pub temperature_c: Option<f32>,
    /// ppm.
    pub co_ppm: Option<f32>,
    /// %/m.
    pub smoke_pct_m: Option<f32>,
}

impl HistoryPoint {
    /// The charted values of a reading taken at `t`.
    pub fn of(t: f64, r: &Record) -> Self {
        let f = |v: Option<f64>| v.map(|x| x as f32);
        Self {
            t,
            temperature_c: f(r.temperature_c),
            co_ppm: f(r.co_ppm),
            smoke_pct_m: f(r.smoke_pct_m),
        }
    }
}

/// A logged command (what operators see of refused ones).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoggedCommand {
    /// Id.
    pub id: i64,
    /// When, server clock seconds.
    pub t: f64,
    /// Role of the sender (`none`: unknown token).
    pub role: String,
    /// Peer address.
    pub peer: String,
    /// The command as sent.
    pub command: String,
    /// `refused`, `sent`, `done`, `failed`.
    pub status: String,
    /// Why.
    pub detail: String,
}

/// A site at a glance: what the dashboard loads, then keeps current from the live stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// The site.
    pub site: String,
    /// The server's clock, seconds.
    pub now: f64,
    /// Nodes by address (configured on the plan or heard from).
    pub nodes: Vec<NodeView>,
    /// Open events, highest priority first.
    pub events: Vec<Event>,
    /// The latest refused commands, newest first (operators only; empty for viewers).
    pub refused: Vec<LoggedCommand>,
    /// Gateways connected now.
    pub gateways: Vec<String>,
    /// Zones with the state of their worst node.
    #[serde(default)]
    pub zones: Vec<ZoneView>,
}

/// One zone in a [`Snapshot`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZoneView {
    /// Name.
    pub name: String,
    /// A mural zone (no water).
    pub mural: bool,
    /// Its nodes.
    pub nodes: Vec<u16>,
    /// The worst state among its nodes (`disabled` when every node is).
    pub state: NodeState,
}

/// Whether `name` can name a site: 1-64 of `A-Z a-z 0-9 _ -` (it becomes part of MQTT topics
/// and of a file name).
pub fn valid_site(name: &str) -> bool {
    crate::valid_name(name)
}

/// The state of `node` (reporting through `gateway`) given the open events.
pub fn node_state<'a>(
    node: u16,
    gateway: &str,
    open: impl IntoIterator<Item = &'a Event>,
) -> NodeState {
    use crate::detect::{Class, Kind};
    let mut best = NodeState::Normal;
    for e in open {
        let mine = e.node == Some(node);
        let s = match (e.class, e.kind) {
            (Class::Alarm, Kind::Manual) => NodeState::Alarm,
            (_, Kind::GatewayLost)
                if !gateway.is_empty() && e.gateway.as_deref() == Some(gateway) =>
            {
                NodeState::Offline
            }
            _ if !mine => continue,
            (Class::Alarm, _) => NodeState::Alarm,
            (Class::PreAlarm, _) => NodeState::PreAlarm,
            (Class::Supervisory, _) => NodeState::Supervisory,
            (Class::Trouble, Kind::NodeLost) => NodeState::Offline,
            (Class::Trouble, _) => NodeState::Trouble,
            (Class::Disablement, Kind::Disabled) => NodeState::Disabled,
            (Class::Disablement | Class::Test, _) => continue,
        };
        best = best.min(s);
    }
    best
}

/// The signature of a command to `gateway`: HMAC-SHA256 with the gateway's secret over the
/// gateway's name, the command id, the address, the control frame and the expiry, in
/// lower-case hexadecimal. Binding the name keeps a command for one gateway from being
/// replayed to another that shares its secret.
pub fn command_mac(
    secret: &str,
    gateway: &str,
    id: i64,
    addr: u16,
    control: &Control,
    expires_ms: u64,
) -> String {
    use hmac::{Hmac, Mac};
    let mut m = <Hmac<sha2::Sha256> as Mac>::new_from_slice(secret.as_bytes())
        .expect("HMAC takes keys of any length");
    let control = serde_json::to_string(control).unwrap_or_default();
    m.update(
        format!("fire-wsn command\n{gateway}\n{id}\n{addr}\n{control}\n{expires_ms}").as_bytes(),
    );
    hex(&m.finalize().into_bytes())
}

/// Lower-case hexadecimal of `bytes`.
pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Milliseconds since 1970 (UTC) now, by the system clock.
pub fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

/// Parses a line to the server. A gateway's readings, the bulk of the traffic, are parsed
/// straight into their vector (serde's internally tagged enums buffer the whole object first:
/// 3× slower on a 1,000-reading line).
pub fn parse_up(line: &str) -> Result<Up, serde_json::Error> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Batch {
        #[serde(rename = "type")]
        _type: Tag,
        readings: Vec<Reading>,
        #[serde(default)]
        epoch: u64,
    }
    #[derive(Deserialize)]
    #[serde(rename_all = "snake_case")]
    enum Tag {
        Readings,
    }
    if line.trim_start().starts_with(r#"{"type":"readings""#)
        && let Ok(b) = serde_json::from_str::<Batch>(line)
    {
        return Ok(Up::Readings {
            readings: b.readings,
            epoch: b.epoch,
        });
    }
    serde_json::from_str(line)
}

/// One line: JSON and a newline.
pub fn line<T: Serialize>(v: &T) -> String {
    let mut s = serde_json::to_string(v).unwrap_or_else(|e| {
        serde_json::json!({"type": "error", "error": e.to_string()}).to_string()
    });
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vector is Python's `hmac.new(secret, message, hashlib.sha256).hexdigest()` over the
    /// same message, computed once outside Rust.
    #[test]
    fn a_command_mac_is_hmac_sha256_of_the_documented_message() {
        let control = Control::Extinguish {
            agent: crate::frame::Agent::Powder,
        };
        assert_eq!(
            serde_json::to_string(&control).unwrap(),
            r#"{"control":"extinguish","agent":"powder"}"#
        );
        let mac = command_mac(
            "a-secret-of-the-gateway",
            "gw1",
            42,
            3,
            &control,
            1_800_000_000_000,
        );
        assert_eq!(
            mac,
            "1b57487312bc59e519238ac9f98bd3946c184653fad05eab6dc3da32ce5e2cad"
        );
    }

    #[test]
    fn the_fast_path_parses_what_the_enum_parses() {
        let r = Reading {
            seq: 7,
            t: 1.5,
            record: Record {
                node: 3,
                temperature_c: Some(20.0),
                humidity_pct: None,
                co_ppm: Some(1.0),
                smoke_pct_m: Some(0.1),
                flame: Some(4),
                battery_pct: None,
            },
        };
        let up = Up::Readings {
            readings: vec![r, Reading { seq: 8, ..r }],
            epoch: 1_766_000_000_000_000_000,
        };
        let l = line(&up);
        assert!(l.starts_with(r#"{"type":"readings""#));
        assert_eq!(parse_up(&l).unwrap(), up);
        assert_eq!(serde_json::from_str::<Up>(&l).unwrap(), up);
        // other lines, and malformed readings lines, go through the enum (and its errors)
        assert_eq!(parse_up(&line(&Up::Ping)).unwrap(), Up::Ping);
        assert!(parse_up(r#"{"type":"readings","readings":[{"seq":1}]}"#).is_err());
        let extra = r#"{"type":"readings","readings":[],"x":1}"#;
        assert_eq!(parse_up(extra).ok(), serde_json::from_str::<Up>(extra).ok());
    }
}
