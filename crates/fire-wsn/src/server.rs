//! The server (the control unit): one TCP listener for gateways and clients, SQLite storage,
//! detection, supervision, commands.
//!
//! # Design
//! One thread owns the database and the [`Engine`]; connections hand it jobs. It takes every
//! job waiting, runs them in one transaction (group commit) and only after the commit answers:
//! a gateway's batch is acknowledged ([`Down::Ack`]) once it is on disk, events and readings go
//! out to watchers once stored. A gateway that loses its connection resends everything not
//! acknowledged; the readings table's key (gateway, sequence number) stores each reading once.
//!
//! Tokens decide roles: viewers read, operators also command; every refused hello and command
//! is logged in the `commands` table. A malformed or over-long line ends its connection only.
//!
//! # Sites
//! One server can watch many sites (buildings). Each site has its own database, detection
//! engine and database thread, so sites share nothing but the process: node addresses repeat
//! from site to site, and a slow or broken site does not hold up the others. The TCP listener
//! serves the server's own site ([`ServerConfig::site`]); sites heard over MQTT
//! ([`crate::mqtt`]) are opened on their first message, their databases beside the own site's
//! (`fire.db` → `fire-<site>.db`). The web dashboard ([`crate::web`]) shows any of them.
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc as smpsc;

use serde::{Deserialize, Serialize};
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio_stream::StreamExt;
use tokio_util::codec::{FramedRead, LinesCodec};

use crate::Error;
use crate::clock::Clock;
use crate::detect::{Engine, EngineConfig, Event, EventState};
use crate::frame::{Agent, BROADCAST, Control, Record};
use crate::proto::{
    self, Command, Down, Hello, MAX_LINE, NodeView, Reading, Role, Snapshot, Up, node_state,
};
use crate::store::Store;

/// The role tokens. A role without a token cannot connect.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tokens {
    /// Gateways' token.
    pub gateway: Option<String>,
    /// Operators' token.
    pub operator: Option<String>,
    /// Viewers' token.
    pub viewer: Option<String>,
}

impl Tokens {
    /// The role of `token` (empty tokens match nothing).
    pub fn role(&self, token: &str) -> Option<Role> {
        let is = |t: &Option<String>| t.as_deref().is_some_and(|t| !t.is_empty() && t == token);
        if is(&self.gateway) {
            Some(Role::Gateway)
        } else if is(&self.operator) {
            Some(Role::Operator)
        } else if is(&self.viewer) {
            Some(Role::Viewer)
        } else {
            None
        }
    }

    fn validated(self) -> Result<Self, Error> {
        let all = [&self.gateway, &self.operator, &self.viewer];
        if all.iter().all(|t| t.is_none()) {
            return Err(Error::Config(
                "no tokens: give at least a gateway token (and an operator token to command)"
                    .into(),
            ));
        }
        let given: Vec<&String> = all.iter().filter_map(|t| t.as_ref()).collect();
        if given.iter().any(|t| t.is_empty()) {
            return Err(Error::Config("empty token".into()));
        }
        for (i, a) in given.iter().enumerate() {
            if given[..i].contains(a) {
                return Err(Error::Config(format!(
                    "two roles share the token `{a}`: each role needs its own"
                )));
            }
        }
        Ok(self)
    }
}

/// The server's configuration file (TOML): detection, supervision, mural zones, tokens.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FileConfig {
    /// Detection and supervision.
    pub engine: EngineConfig,
    /// Tokens (command-line flags override them).
    pub tokens: Tokens,
    /// Floor-plan positions for the dashboard (`[[plan]]` tables).
    pub plan: Vec<PlanNode>,
}

/// A node's place on a site's floor plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanNode {
    /// The site (default: the server's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub site: Option<String>,
    /// Address.
    pub node: u16,
    /// Name shown (default: none).
    #[serde(default)]
    pub name: String,
    /// Position east, metres.
    pub x: f64,
    /// Position north, metres.
    pub y: f64,
}

/// Whether `name` can name a site: 1-64 of `A-Z a-z 0-9 _ -` (it becomes part of MQTT topics
/// and of a file name).
pub fn valid_site(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

impl FileConfig {
    /// Reads a TOML file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, Error> {
        let s = std::fs::read_to_string(path).map_err(Error::io(path.display().to_string()))?;
        toml::from_str(&s).map_err(|e| Error::Config(format!("{}: {e}", path.display())))
    }
}

/// What a server needs.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Listen address (`127.0.0.1:0` for any free port).
    pub listen: String,
    /// Database file.
    pub db: PathBuf,
    /// Detection and supervision.
    pub engine: EngineConfig,
    /// Tokens.
    pub tokens: Tokens,
    /// The clock (events and supervision).
    pub clock: Clock,
    /// How long a client waits for a gateway to execute a command, real seconds (10).
    pub command_timeout_s: f64,
    /// The server's own site, the one its TCP listener serves (default `site`).
    pub site: String,
    /// Where the web dashboard listens (default: no dashboard).
    pub http: Option<String>,
    /// The MQTT broker to take sites from (default: none).
    pub mqtt: Option<crate::mqtt::MqttConfig>,
    /// Floor-plan positions (default: none; the dashboard then lists nodes only).
    pub plan: Vec<PlanNode>,
}

impl ServerConfig {
    /// A configuration with defaults: improved detection, 180 s supervision, system clock.
    pub fn new(listen: impl Into<String>, db: impl Into<PathBuf>, tokens: Tokens) -> Self {
        Self {
            listen: listen.into(),
            db: db.into(),
            engine: EngineConfig::default(),
            tokens,
            clock: Clock::system(),
            command_timeout_s: 10.0,
            site: "site".into(),
            http: None,
            mqtt: None,
            plan: Vec::new(),
        }
    }
}

/// A batch's outcome: committed, with the gateway's contiguous mark (every reading up to it is
/// stored) and whether readings above it are missing; or why nothing was committed.
pub(crate) type Committed = Result<(u64, bool), String>;

/// The lines that answer a committed batch: the ack of the contiguous mark, and a resend
/// request if readings are missing above it (lost on the way, e.g. by a broker).
pub(crate) fn ack_lines((seq, gap): (u64, bool)) -> impl Iterator<Item = String> {
    let resend = gap.then(|| proto::line(&Down::Resend { after: seq }));
    std::iter::once(proto::line(&Down::Ack { seq })).chain(resend)
}

/// The job of a gateway's line and, for readings, the receiver of their commit (one mapping
/// for every transport); a line a gateway may not send comes back as `Err`.
pub(crate) fn gateway_job(
    gateway: &str,
    up: Up,
) -> Result<(Job, Option<oneshot::Receiver<Committed>>), Up> {
    match up {
        Up::Readings { readings } => {
            let (reply, commit) = oneshot::channel();
            let gateway = gateway.to_string();
            let job = Job::Readings {
                gateway,
                readings,
                reply,
            };
            Ok((job, Some(commit)))
        }
        Up::Ping => Ok((Job::Ping(gateway.to_string()), None)),
        Up::CommandResult { id, ok, detail } => Ok((Job::Result { id, ok, detail }, None)),
        other => Err(other),
    }
}

pub(crate) enum Job {
    Readings {
        gateway: String,
        readings: Vec<Reading>,
        reply: oneshot::Sender<Committed>,
    },
    Ping(String),
    Attach {
        gateway: String,
        conn: u64,
        tx: mpsc::UnboundedSender<String>,
    },
    Detach {
        gateway: String,
        conn: u64,
    },
    Result {
        id: i64,
        ok: bool,
        detail: String,
    },
    Command {
        role: Role,
        peer: String,
        command: Command,
        reply: oneshot::Sender<Down>,
    },
    Refused {
        peer: String,
        what: String,
        why: String,
    },
    Status(oneshot::Sender<Vec<Event>>),
    Snapshot {
        operator: bool,
        reply: oneshot::Sender<Snapshot>,
    },
    History {
        node: u16,
        reply: oneshot::Sender<Vec<proto::HistoryPoint>>,
    },
    Tick,
    Stop,
}

/// A message to a site's watchers, once serialised: its line (TCP watchers, the dashboard's
/// stream) and the message itself (the MQTT relay).
pub(crate) struct Published {
    pub(crate) line: String,
    pub(crate) down: Down,
}

/// One site: its database thread's job queue and its live stream (lines of [`Down`]).
pub(crate) struct Site {
    pub(crate) name: String,
    pub(crate) jobs: smpsc::Sender<Job>,
    pub(crate) out: broadcast::Sender<Arc<Published>>,
    writer: std::sync::Mutex<Option<std::thread::JoinHandle<Result<(), Error>>>>,
}

impl Site {
    /// Sends a job that answers on a oneshot; `None` if the site is stopping.
    pub(crate) async fn ask<T>(&self, job: impl FnOnce(oneshot::Sender<T>) -> Job) -> Option<T> {
        let (tx, rx) = oneshot::channel();
        self.jobs.send(job(tx)).ok()?;
        rx.await.ok()
    }
}

/// What every listener (TCP, HTTP, MQTT) shares.
pub(crate) struct Shared {
    pub(crate) tokens: Tokens,
    pub(crate) timeout_s: f64,
    pub(crate) own_site: String,
    sites: std::sync::Mutex<BTreeMap<String, Arc<Site>>>,
    engine: EngineConfig,
    clock: Clock,
    db: PathBuf,
    plan: Vec<PlanNode>,
}

impl Shared {
    /// The database of `site`.
    fn db_of(&self, site: &str) -> PathBuf {
        if site == self.own_site {
            return self.db.clone();
        }
        let stem = self
            .db
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("fire");
        let ext = self.db.extension().and_then(|s| s.to_str()).unwrap_or("db");
        self.db.with_file_name(format!("{stem}-{site}.{ext}"))
    }

    /// An open site.
    pub(crate) fn existing(&self, name: &str) -> Option<Arc<Site>> {
        lock(&self.sites).get(name).cloned()
    }

    /// Every open site, by name.
    pub(crate) fn all(&self) -> Vec<Arc<Site>> {
        lock(&self.sites).values().cloned().collect()
    }

    /// The site called `name`, opened (database, events restored, thread started) on first use.
    pub(crate) fn site(&self, name: &str) -> Result<Arc<Site>, Error> {
        let mut sites = lock(&self.sites);
        if let Some(s) = sites.get(name) {
            return Ok(s.clone());
        }
        if !valid_site(name) {
            return Err(Error::Config(format!(
                "site name `{name}`: use 1-64 of A-Z a-z 0-9 _ -"
            )));
        }
        let mut engine = Engine::new(self.engine.clone())?;
        let store = Store::open(&self.db_of(name))?;
        let (events, max_id) = store.open_events()?;
        engine.restore(events, max_id, store.last_seen()?);
        let mut live: BTreeMap<u16, Live> = BTreeMap::new();
        for (gateway, r) in store.recent(HISTORY_RESTORE)? {
            live.entry(r.record.node)
                .or_insert_with(|| Live::new(gateway))
                .push(r.t, r.record);
        }
        let (out, _) = broadcast::channel(1 << 16);
        let (jobs, rx) = smpsc::channel();
        let sounding = engine.book().sounding();
        let writer = Writer {
            engine,
            clock: self.clock,
            out: out.clone(),
            gateways: HashMap::new(),
            pending: HashMap::new(),
            sounding,
            site: name.to_string(),
            live,
            marks: HashMap::new(),
            plan: self
                .plan
                .iter()
                .filter(|p| p.site.as_deref().unwrap_or(&self.own_site) == name)
                .cloned()
                .collect(),
        };
        let writer = std::thread::Builder::new()
            .name(format!("fire-wsn-db-{name}"))
            .spawn(move || writer.run(store, rx))
            .map_err(Error::io("database thread"))?;
        let site = Arc::new(Site {
            name: name.to_string(),
            jobs,
            out,
            writer: std::sync::Mutex::new(Some(writer)),
        });
        sites.insert(name.to_string(), site.clone());
        Ok(site)
    }

    /// A client's command on `site`: the result (refusals included), after the gateway's
    /// answer for commands it executes (at most the command timeout).
    pub(crate) async fn command(
        &self,
        site: &Site,
        role: Role,
        peer: &str,
        command: Command,
    ) -> Down {
        let peer = peer.to_string();
        let job = |reply| Job::Command {
            role,
            peer,
            command,
            reply,
        };
        let wait = std::time::Duration::from_secs_f64(self.timeout_s);
        match tokio::time::timeout(wait, site.ask(job)).await {
            Ok(Some(d)) => d,
            _ => Down::Result {
                ok: false,
                id: None,
                detail: "no answer from the gateway in time".into(),
            },
        }
    }

    /// Logs a refused hello or command on `site`.
    pub(crate) fn refused(&self, site: &Site, peer: &str, what: String, why: String) {
        let _ = site.jobs.send(Job::Refused {
            peer: peer.to_string(),
            what,
            why,
        });
    }

    /// Stops every site's thread after its transaction and waits for them.
    fn stop_all(&self) -> Result<(), Error> {
        let sites = std::mem::take(&mut *lock(&self.sites));
        for s in sites.values() {
            let _ = s.jobs.send(Job::Stop);
        }
        let mut res = Ok(());
        for s in sites.values() {
            if let Some(w) = lock(&s.writer).take() {
                match w.join() {
                    Ok(Ok(())) => {}
                    Ok(Err(e)) => res = Err(e),
                    Err(_) => res = Err(Error::Protocol("database thread panicked".into())),
                }
            }
        }
        res
    }
}

fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Readings of history kept per node for the dashboard's charts: one per
/// [`HISTORY_STEP_S`], the last [`HISTORY_POINTS`].
pub const HISTORY_POINTS: usize = 4320;
/// Gateway-clock seconds between two kept history points (12 h of history at 10 s).
pub const HISTORY_STEP_S: f64 = 10.0;
/// Readings per gateway read back from the database at start to refill the history.
const HISTORY_RESTORE: u64 = 200_000;

/// A node's latest reading and its history.
struct Live {
    gateway: String,
    t: f64,
    record: Option<Record>,
    history: VecDeque<proto::HistoryPoint>,
}

impl Live {
    fn new(gateway: String) -> Self {
        Self {
            gateway,
            t: f64::NEG_INFINITY,
            record: None,
            history: VecDeque::new(),
        }
    }

    fn push(&mut self, t: f64, r: Record) {
        if t >= self.t {
            self.t = t;
            self.record = Some(r);
        }
        match self.history.back() {
            Some(last) if t < last.t + HISTORY_STEP_S => {}
            _ => {
                self.history.push_back(proto::HistoryPoint::of(t, &r));
                if self.history.len() > HISTORY_POINTS {
                    self.history.pop_front();
                }
            }
        }
    }
}

/// A running server.
pub struct Server {
    addr: SocketAddr,
    http: Option<SocketAddr>,
    stop: watch::Sender<bool>,
    shared: Arc<Shared>,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server").field("addr", &self.addr).finish()
    }
}

struct Writer {
    engine: Engine,
    clock: Clock,
    out: broadcast::Sender<Arc<Published>>,
    gateways: HashMap<String, (u64, mpsc::UnboundedSender<String>)>,
    pending: HashMap<i64, Pending>,
    sounding: bool,
    site: String,
    live: BTreeMap<u16, Live>,
    plan: Vec<PlanNode>,
    marks: HashMap<String, crate::store::Mark>,
}

/// A command waiting for its gateway: who to answer, and the release it would confirm.
type Pending = (oneshot::Sender<Down>, Option<(u16, Agent)>);

enum Outcome {
    Reply(Down),
    Pending(i64, Option<(u16, Agent)>),
    Refuse(String),
}

/// After the commit: replies and broadcasts.
enum After {
    Ack(oneshot::Sender<Committed>, (u64, bool)),
    Reply(oneshot::Sender<Down>, Down),
    Status(oneshot::Sender<Vec<Event>>),
    Snapshot(oneshot::Sender<Snapshot>, Snapshot),
    Event(Event),
    Reading(String, Reading),
    Send(mpsc::UnboundedSender<String>, String),
}

impl Writer {
    fn publish(&self, down: Down) {
        let line = proto::line(&down);
        let _ = self.out.send(Arc::new(Published { line, down }));
    }

    #[allow(clippy::too_many_arguments)]
    fn send_control(
        &mut self,
        c: &rusqlite::Connection,
        to: Option<&str>,
        addr: u16,
        control: Control,
        role: &str,
        peer: &str,
        after: &mut Vec<After>,
    ) -> Result<Option<i64>, Error> {
        let targets: Vec<(String, mpsc::UnboundedSender<String>)> = self
            .gateways
            .iter()
            .filter(|(g, _)| to.is_none_or(|t| t == g.as_str()))
            .map(|(g, (_, tx))| (g.clone(), tx.clone()))
            .collect();
        let text = serde_json::to_string(&control).unwrap_or_default();
        if targets.is_empty() {
            Store::log_command(
                c,
                self.clock.now(),
                role,
                peer,
                &text,
                "failed",
                "no gateway",
            )?;
            return Ok(None);
        }
        let id = Store::log_command(c, self.clock.now(), role, peer, &text, "sent", "")?;
        for (_, tx) in targets {
            after.push(After::Send(
                tx,
                proto::line(&Down::Command { id, addr, control }),
            ));
        }
        Ok(Some(id))
    }

    fn command(
        &mut self,
        c: &rusqlite::Connection,
        role: Role,
        peer: &str,
        command: Command,
        reply: oneshot::Sender<Down>,
        after: &mut Vec<After>,
    ) -> Result<(), Error> {
        let now = self.clock.now();
        let text = serde_json::to_string(&command).unwrap_or_default();
        let role_name = format!("{role:?}").to_lowercase();
        match self.decide(c, role, &role_name, peer, &text, command, after)? {
            Outcome::Reply(d) => after.push(After::Reply(reply, d)),
            Outcome::Pending(id, released) => {
                self.pending.insert(id, (reply, released));
            }
            Outcome::Refuse(why) => {
                let id = Store::log_command(c, now, &role_name, peer, &text, "refused", &why)?;
                after.push(After::Reply(
                    reply,
                    Down::Result {
                        ok: false,
                        id: Some(id),
                        detail: format!("refused: {why}"),
                    },
                ));
            }
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn decide(
        &mut self,
        c: &rusqlite::Connection,
        role: Role,
        role_name: &str,
        peer: &str,
        text: &str,
        command: Command,
        after: &mut Vec<After>,
    ) -> Result<Outcome, Error> {
        let now = self.clock.now();
        if role != Role::Operator {
            return Ok(Outcome::Refuse(format!(
                "the {role_name} role cannot command"
            )));
        }
        match command {
            Command::Ack { id } | Command::Silence { id } | Command::Reset { id } => {
                let to = match command {
                    Command::Ack { .. } => EventState::Acknowledged,
                    Command::Silence { .. } => EventState::Silenced,
                    _ => EventState::Cleared,
                };
                match self.engine.transition(id, to, now) {
                    Ok(e) => {
                        Store::put_event(c, &e)?;
                        let cid = Store::log_command(c, now, role_name, peer, text, "done", "")?;
                        after.push(After::Event(e));
                        Ok(Outcome::Reply(Down::Result {
                            ok: true,
                            id: Some(cid),
                            detail: format!("event {id} {to:?}").to_lowercase(),
                        }))
                    }
                    Err(e) => Ok(Outcome::Refuse(e.to_string())),
                }
            }
            Command::Alarm { on } => {
                for e in self.engine.manual(on, now) {
                    Store::put_event(c, &e)?;
                    after.push(After::Event(e));
                }
                let cid = Store::log_command(c, now, role_name, peer, text, "done", "")?;
                if !on {
                    // the operator stops the speaker even if no alarm was open
                    let off = Control::Speaker { on: false };
                    self.send_control(c, None, BROADCAST, off, "server", "alarm off", after)?;
                    self.sounding = false;
                }
                Ok(Outcome::Reply(Down::Result {
                    ok: true,
                    id: Some(cid),
                    detail: format!("alarm {}", if on { "on" } else { "off" }),
                }))
            }
            Command::Extinguish { agent, node } => {
                if agent == Agent::Water && !self.engine.water_allowed(node) {
                    return Ok(Outcome::Refuse(format!(
                        "water refused at node {node}: a mural zone (use powder)"
                    )));
                }
                let Some(g) = self.live.get(&node).map(|l| l.gateway.clone()) else {
                    return Ok(Outcome::Refuse(format!("node {node} has never reported")));
                };
                let control = Control::Extinguish { agent };
                Ok(
                    match self.send_control(c, Some(&g), node, control, role_name, peer, after)? {
                        Some(id) => Outcome::Pending(id, Some((node, agent))),
                        None => Outcome::Reply(Down::Result {
                            ok: false,
                            id: None,
                            detail: format!("gateway {g} of node {node} is not connected"),
                        }),
                    },
                )
            }
        }
    }

    fn job(
        &mut self,
        c: &rusqlite::Connection,
        job: Job,
        after: &mut Vec<After>,
    ) -> Result<bool, Error> {
        let now = self.clock.now();
        match job {
            Job::Readings {
                gateway,
                readings,
                reply,
            } => {
                self.engine.gateway_seen(&gateway, now);
                Store::insert_readings(c, &gateway, &readings)?;
                let mark = match self.marks.get_mut(&gateway) {
                    Some(m) => m,
                    None => self
                        .marks
                        .entry(gateway.clone())
                        .or_insert(Store::mark(c, &gateway)?),
                };
                let before = mark.contiguous;
                mark.add(readings.iter().map(|r| r.seq));
                if mark.contiguous != before {
                    Store::set_mark(c, &gateway, mark.contiguous)?;
                }
                let top = (mark.contiguous, !mark.above.is_empty());
                for r in &readings {
                    // the gateway a node reports through now (commands go there)
                    let live = self
                        .live
                        .entry(r.record.node)
                        .or_insert_with(|| Live::new(gateway.clone()));
                    if live.gateway != gateway {
                        live.gateway.clone_from(&gateway);
                    }
                    live.push(r.t, r.record);
                    // events carry the server's clock: alarm latency is measured there
                    for e in self.engine.observe(&r.record, r.t, now) {
                        Store::put_event(c, &e)?;
                        after.push(After::Event(e));
                    }
                }
                if self.out.receiver_count() > 0 {
                    for r in readings {
                        after.push(After::Reading(gateway.clone(), r));
                    }
                }
                after.push(After::Ack(reply, top));
            }
            Job::Ping(g) => self.engine.gateway_seen(&g, now),
            Job::Attach { gateway, conn, tx } => {
                self.engine.gateway_seen(&gateway, now);
                self.gateways.insert(gateway, (conn, tx));
            }
            Job::Detach { gateway, conn } => {
                if self.gateways.get(&gateway).is_some_and(|(c, _)| *c == conn) {
                    self.gateways.remove(&gateway);
                }
            }
            Job::Result { id, ok, detail } => {
                Store::set_command(c, id, if ok { "done" } else { "failed" }, &detail)?;
                if let Some((reply, released)) = self.pending.remove(&id) {
                    let confirmed = released.filter(|_| ok);
                    if let Some(e) = confirmed.and_then(|(n, a)| self.engine.released(n, a, now)) {
                        Store::put_event(c, &e)?;
                        after.push(After::Event(e));
                    }
                    after.push(After::Reply(
                        reply,
                        Down::Result {
                            ok,
                            id: Some(id),
                            detail,
                        },
                    ));
                }
            }
            Job::Command {
                role,
                peer,
                command,
                reply,
            } => self.command(c, role, &peer, command, reply, after)?,
            Job::Refused { peer, what, why } => {
                Store::log_command(c, now, "none", &peer, &what, "refused", &why)?;
            }
            Job::Status(reply) => after.push(After::Status(reply)),
            Job::Snapshot { operator, reply } => {
                let refused = if operator {
                    Store::refused(c, 50)?
                } else {
                    Vec::new()
                };
                after.push(After::Snapshot(reply, self.snapshot(now, refused)));
            }
            Job::History { node, reply } => {
                let h = self
                    .live
                    .get(&node)
                    .map(|l| l.history.iter().copied().collect());
                let _ = reply.send(h.unwrap_or_default());
            }
            Job::Tick => {
                for e in self.engine.supervise(now) {
                    Store::put_event(c, &e)?;
                    after.push(After::Event(e));
                }
            }
            Job::Stop => return Ok(false),
        }
        Ok(true)
    }

    fn snapshot(&self, now: f64, refused: Vec<proto::LoggedCommand>) -> Snapshot {
        let mut events: Vec<Event> = self.engine.book().open().cloned().collect();
        events.sort_by_key(|e| (e.class, e.id));
        let mut nodes: BTreeMap<u16, NodeView> = BTreeMap::new();
        let view = |node: u16| NodeView {
            node,
            gateway: String::new(),
            name: String::new(),
            pos: None,
            state: proto::NodeState::Normal,
            t: None,
            record: None,
        };
        for p in &self.plan {
            let v = nodes.entry(p.node).or_insert_with(|| view(p.node));
            v.name.clone_from(&p.name);
            v.pos = Some([p.x, p.y]);
        }
        for (n, l) in &self.live {
            let v = nodes.entry(*n).or_insert_with(|| view(*n));
            v.gateway.clone_from(&l.gateway);
            v.t = l.record.map(|_| l.t);
            v.record = l.record;
        }
        for v in nodes.values_mut() {
            v.state = node_state(v.node, &v.gateway, &events);
        }
        let mut gateways: Vec<String> = self.gateways.keys().cloned().collect();
        gateways.sort();
        Snapshot {
            site: self.site.clone(),
            now,
            nodes: nodes.into_values().collect(),
            events,
            refused,
            gateways,
        }
    }

    /// Speaker follows the book: on when an alarm sounds, off when the last one is silenced.
    fn speaker(&mut self, c: &rusqlite::Connection, after: &mut Vec<After>) -> Result<(), Error> {
        let sounding = self.engine.book().sounding();
        if sounding != self.sounding {
            self.sounding = sounding;
            let control = Control::Speaker { on: sounding };
            self.send_control(c, None, BROADCAST, control, "server", "automatic", after)?;
        }
        Ok(())
    }

    fn run(mut self, mut store: Store, rx: smpsc::Receiver<Job>) -> Result<(), Error> {
        let mut running = true;
        while running {
            let Ok(first) = rx.recv() else { break };
            let mut jobs = vec![first];
            while jobs.len() < 512 {
                match rx.try_recv() {
                    Ok(j) => jobs.push(j),
                    Err(_) => break,
                }
            }
            let mut after = Vec::new();
            let res = store.transaction(|c| {
                for j in jobs {
                    if !self.job(c, j, &mut after)? {
                        running = false;
                    }
                }
                self.speaker(c, &mut after)
            });
            match res {
                Ok(()) => self.deliver(after),
                Err(e) => {
                    // nothing committed: no acknowledgement, the gateways will resend
                    for a in after {
                        if let After::Ack(tx, _) = a {
                            let _ = tx.send(Err(e.to_string()));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn deliver(&mut self, after: Vec<After>) {
        for a in after {
            match a {
                After::Ack(tx, seq) => {
                    let _ = tx.send(Ok(seq));
                }
                After::Reply(tx, d) => {
                    let _ = tx.send(d);
                }
                After::Status(tx) => {
                    let mut ev: Vec<Event> = self.engine.book().open().cloned().collect();
                    ev.sort_by_key(|e| (e.class, e.id));
                    let _ = tx.send(ev);
                }
                After::Snapshot(tx, snap) => {
                    let _ = tx.send(snap);
                }
                After::Event(event) => self.publish(Down::Event { event }),
                After::Reading(gateway, reading) => {
                    self.publish(Down::Reading { gateway, reading })
                }
                After::Send(tx, line) => {
                    let _ = tx.send(line);
                }
            }
        }
    }
}

impl Server {
    /// Opens the own site's database, restores open events, binds (TCP, and HTTP and MQTT if
    /// configured) and starts serving.
    pub async fn start(cfg: ServerConfig) -> Result<Server, Error> {
        let tokens = cfg.tokens.clone().validated()?;
        let shared = Arc::new(Shared {
            tokens,
            timeout_s: cfg.command_timeout_s,
            own_site: cfg.site.clone(),
            sites: std::sync::Mutex::new(BTreeMap::new()),
            engine: cfg.engine.clone(),
            clock: cfg.clock,
            db: cfg.db.clone(),
            plan: cfg.plan.clone(),
        });
        // validates the site name and the engine's configuration
        let own = shared.site(&cfg.site)?;
        let bind = |addr: String| async move {
            let l = TcpListener::bind(&addr)
                .await
                .map_err(Error::io(format!("listen on {addr}")))?;
            let a = l.local_addr().map_err(Error::io("local address"))?;
            Ok::<_, Error>((l, a))
        };
        let started = async {
            let (listener, addr) = bind(cfg.listen.clone()).await?;
            let http = match &cfg.http {
                Some(h) => Some(bind(h.clone()).await?),
                None => None,
            };
            Ok::<_, Error>((listener, addr, http))
        };
        let (listener, addr, http) = match started.await {
            Ok(x) => x,
            Err(e) => {
                let _ = shared.stop_all();
                return Err(e);
            }
        };
        let (stop, stopped) = watch::channel(false);
        let clock = cfg.clock;
        let ticking = shared.clone();
        let mut stopped2 = stopped.clone();
        tokio::spawn(async move {
            loop {
                tokio::select! {
                    _ = clock.sleep(1.0) => {
                        for s in ticking.all() {
                            let _ = s.jobs.send(Job::Tick);
                        }
                    }
                    _ = stopped2.changed() => break,
                }
            }
        });
        let sh = shared.clone();
        let mut stopped3 = stopped.clone();
        tokio::spawn(async move {
            let mut conn_id = 0u64;
            loop {
                tokio::select! {
                    acc = listener.accept() => {
                        let Ok((s, peer)) = acc else { continue };
                        conn_id += 1;
                        let (sh, own) = (sh.clone(), own.clone());
                        let id = conn_id;
                        tokio::spawn(async move { connection(s, peer, sh, own, id).await });
                    }
                    _ = stopped3.changed() => break,
                }
            }
        });
        let http_addr = http.as_ref().map(|(_, a)| *a);
        if let Some((l, _)) = http {
            tokio::spawn(crate::web::serve(l, shared.clone(), stopped.clone()));
        }
        if let Some(m) = &cfg.mqtt {
            crate::mqtt::serve(m.clone(), shared.clone(), stopped.clone())?;
        }
        Ok(Server {
            addr,
            http: http_addr,
            stop,
            shared,
        })
    }

    /// The bound TCP address.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The dashboard's bound address (if it serves one).
    pub fn http_addr(&self) -> Option<SocketAddr> {
        self.http
    }

    /// The sites open now (the own site first opened, then those heard over MQTT), by name.
    pub fn sites(&self) -> Vec<String> {
        self.shared.all().iter().map(|s| s.name.clone()).collect()
    }

    /// Stops accepting, lets every site's database thread finish its transaction, closes.
    pub async fn shutdown(self) -> Result<(), Error> {
        let _ = self.stop.send(true);
        let sh = self.shared.clone();
        tokio::task::spawn_blocking(move || sh.stop_all())
            .await
            .map_err(|e| Error::Protocol(e.to_string()))?
    }
}

async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    sh: Arc<Shared>,
    site: Arc<Site>,
    conn: u64,
) {
    let _ = stream.set_nodelay(true);
    let peer = peer.to_string();
    let (rd, mut wr) = stream.into_split();
    let mut lines = FramedRead::new(rd, LinesCodec::new_with_max_length(MAX_LINE));
    let (tx, mut rx) = mpsc::unbounded_channel::<String>();
    let write_task = tokio::spawn(async move {
        while let Some(l) = rx.recv().await {
            if wr.write_all(l.as_bytes()).await.is_err() {
                break;
            }
        }
        let _ = wr.shutdown().await;
    });
    let fail = |tx: &mpsc::UnboundedSender<String>, why: String| {
        let _ = tx.send(proto::line(&Down::Error { error: why }));
    };
    let hello = tokio::time::timeout(std::time::Duration::from_secs(10), lines.next()).await;
    let (role, gateway) = match hello {
        Ok(Some(Ok(l))) => match serde_json::from_str::<Up>(&l) {
            Ok(Up::Hello {
                hello,
                token,
                gateway,
            }) => match (sh.tokens.role(&token), hello, gateway) {
                (Some(Role::Gateway), Hello::Gateway, Some(g)) if !g.is_empty() => {
                    (Role::Gateway, g)
                }
                (Some(Role::Gateway), Hello::Gateway, _) => {
                    fail(&tx, "a gateway hello needs a `gateway` name".into());
                    return drop_conn(tx, write_task).await;
                }
                (Some(r @ (Role::Operator | Role::Viewer)), Hello::Client, _) => (r, String::new()),
                (role, _, _) => {
                    let why = match role {
                        None => "unknown token".to_string(),
                        Some(r) => format!("the token's role {r:?} does not match the hello"),
                    };
                    sh.refused(&site, &peer, "hello".into(), why.clone());
                    fail(&tx, format!("refused: {why}"));
                    return drop_conn(tx, write_task).await;
                }
            },
            Ok(_) => {
                fail(&tx, "the first line must be a hello".into());
                return drop_conn(tx, write_task).await;
            }
            Err(e) => {
                fail(&tx, format!("bad hello: {e}"));
                return drop_conn(tx, write_task).await;
            }
        },
        _ => {
            fail(&tx, "no hello".into());
            return drop_conn(tx, write_task).await;
        }
    };
    let _ = tx.send(proto::line(&Down::Welcome { role }));
    if role == Role::Gateway {
        let _ = site.jobs.send(Job::Attach {
            gateway: gateway.clone(),
            conn,
            tx: tx.clone(),
        });
    }
    // acknowledgements in order, without blocking the reader
    let (ack_tx, mut ack_rx) = mpsc::unbounded_channel::<oneshot::Receiver<Committed>>();
    let acker_out = tx.clone();
    let acker = tokio::spawn(async move {
        while let Some(r) = ack_rx.recv().await {
            match r.await {
                Ok(Ok(mark)) => {
                    for l in ack_lines(mark) {
                        let _ = acker_out.send(l);
                    }
                }
                _ => break,
            }
        }
    });
    let mut watching: Option<tokio::task::JoinHandle<()>> = None;
    while let Some(item) = lines.next().await {
        let msg = match item {
            Ok(l) => proto::parse_up(&l).map_err(|e| format!("bad line: {e}")),
            Err(e) => Err(format!("bad line: {e}")),
        };
        let msg = match msg {
            Ok(m) => m,
            Err(why) => {
                fail(&tx, why);
                break;
            }
        };
        let msg = match role {
            Role::Gateway => match gateway_job(&gateway, msg) {
                Ok((job, commit)) => {
                    let sent = site.jobs.send(job).is_ok();
                    // readings are acknowledged in order, after their commit
                    if let Some(rx) = commit
                        && (!sent || ack_tx.send(rx).is_err())
                    {
                        break;
                    }
                    continue;
                }
                Err(other) => other,
            },
            _ => msg,
        };
        match (role, msg) {
            (Role::Operator | Role::Viewer, Up::Watch) => {
                if watching.is_none() {
                    let mut sub = site.out.subscribe();
                    let out = tx.clone();
                    watching = Some(tokio::spawn(async move {
                        loop {
                            match sub.recv().await {
                                Ok(l) => {
                                    if out.send(l.line.clone()).is_err() {
                                        break;
                                    }
                                }
                                Err(broadcast::error::RecvError::Lagged(n)) => {
                                    let _ = out.send(proto::line(&Down::Error {
                                        error: format!("{n} messages dropped: too slow"),
                                    }));
                                }
                                Err(_) => break,
                            }
                        }
                    }));
                }
            }
            (Role::Operator | Role::Viewer, Up::Status) => match site.ask(Job::Status).await {
                Some(events) => {
                    let _ = tx.send(proto::line(&Down::Status { events }));
                }
                None => break,
            },
            (Role::Operator | Role::Viewer, Up::Command { command }) => {
                let d = sh.command(&site, role, &peer, command).await;
                let _ = tx.send(proto::line(&d));
            }
            (r, m) => {
                let what = serde_json::to_string(&m).unwrap_or_default();
                if let Up::Command { .. } = m {
                    sh.refused(&site, &peer, what.clone(), format!("{r:?} connection"));
                }
                fail(&tx, format!("a {r:?} connection cannot send {what}"));
                break;
            }
        }
    }
    if role == Role::Gateway {
        let _ = site.jobs.send(Job::Detach { gateway, conn });
    }
    drop(ack_tx);
    let _ = acker.await;
    if let Some(w) = watching {
        w.abort();
    }
    drop_conn(tx, write_task).await;
}

async fn drop_conn(tx: mpsc::UnboundedSender<String>, write_task: tokio::task::JoinHandle<()>) {
    drop(tx);
    let _ = write_task.await;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::Method;

    #[test]
    fn the_documented_configuration_parses_and_unknown_keys_do_not() {
        let text = r#"
[engine]
supervision_s = 120.0
gateway_timeout_s = 60.0
low_battery_pct = 15
mural_nodes = [1, 2, 3]
[engine.detection]
method = "improved"
confirm = 3
[tokens]
gateway = "g"
operator = "o"
"#;
        let c: FileConfig = toml::from_str(text).unwrap();
        assert_eq!(c.engine.supervision_s, 120.0);
        assert!(c.engine.mural_nodes.contains(&2));
        let Method::Improved(r) = c.engine.detection else {
            panic!("{:?}", c.engine.detection)
        };
        assert_eq!(r.confirm, 3);
        assert_eq!(r.heat_c, 58.0, "unset values keep their defaults");
        assert_eq!(c.tokens.role("o"), Some(Role::Operator));
        let paper: FileConfig =
            toml::from_str("[engine.detection]\nmethod = \"paper\"\nflame = 200.0\n").unwrap();
        assert!(matches!(paper.engine.detection, Method::Paper(t) if t.flame == 200.0));
        for bad in [
            "[engine]\nsupervison_s = 1.0\n",
            "[engine.detection]\nmethod = \"improved\"\nconfrim = 2\n",
            "[tokens]\nadmin = \"x\"\n",
        ] {
            assert!(toml::from_str::<FileConfig>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn tokens_must_be_distinct_and_non_empty() {
        let t = |g: &str, o: &str| Tokens {
            gateway: Some(g.into()),
            operator: Some(o.into()),
            viewer: None,
        };
        assert!(t("a", "a").validated().is_err());
        assert!(t("", "b").validated().is_err());
        assert!(Tokens::default().validated().is_err());
        let ok = t("a", "b").validated().unwrap();
        assert_eq!(ok.role(""), None);
        assert_eq!(ok.role("a"), Some(Role::Gateway));
    }
}
