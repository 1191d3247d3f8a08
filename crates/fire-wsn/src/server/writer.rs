//! A site's database thread: the detection engine, the live view, commands, group commits.
//!
//! **Invariant:** nothing leaves the thread before the batch that decided it is committed.
//! A batch's jobs change the engine and the live view in memory and collect their database
//! writes ([`Write`]) and their outputs ([`After`]: acknowledgements, replies, events to
//! watchers, control frames to gateways). The writes are applied in one transaction; a failed
//! commit is retried with the same writes (the engine has already moved on, so dropping them
//! would lose an alarm for good) until it succeeds, and only then do the outputs go out, each
//! exactly once.
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet, VecDeque};
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc as smpsc;
use std::time::Duration;

use tokio::sync::{broadcast, oneshot};

use super::config::{Credentials, PlanNode};
use super::jobs::{Acked, Job, Outbox, Published};
use crate::Error;
use crate::clock::Clock;
use crate::detect::{Engine, EngineConfig, Event, EventState, Point};
use crate::frame::{Agent, BROADCAST, Control, Record};
use crate::proto::{
    self, Command, Down, LoggedCommand, NodeView, Reading, Role, Snapshot, node_state,
};
use crate::store::{Faults, Mark, Store, Write};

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

/// Messages a site's live stream holds for its slowest watcher (eight polls of a thousand
/// nodes); a watcher further behind is dropped.
const STREAM: usize = 8192;

/// How long a gateway may execute a command after the server sent it, milliseconds (the
/// gateways' clocks must be within this of the server's).
const COMMAND_TTL_MS: u64 = 30_000;

/// Commands sent to gateways and not yet answered that are remembered (with the gateways
/// that may answer them); the oldest are forgotten past this.
const AWAITED: usize = 10_000;

/// The first wait before a failed commit is tried again; it doubles up to [`RETRY_MAX`].
const RETRY_FIRST: Duration = Duration::from_millis(10);
/// The longest wait between two tries of a commit.
const RETRY_MAX: Duration = Duration::from_millis(500);
/// Tries of a failing commit once the server is stopping (it then gives up with the error;
/// nothing of that batch was acknowledged, so the gateways send it again to the next server).
const STOP_TRIES: u32 = 20;

pub(crate) struct Writer {
    engine: Engine,
    clock: Clock,
    out: broadcast::Sender<Arc<Published>>,
    gateways: HashMap<String, (u64, Outbox)>,
    /// Clients' commands waiting for their gateway.
    pending: HashMap<i64, Pending>,
    /// Each command id sent to gateways: which gateways may answer it, and what it was (a
    /// failed one is an output fault).
    awaited: BTreeMap<i64, (HashSet<String>, u16, Control)>,
    sounding: bool,
    site: String,
    live: BTreeMap<u16, Live>,
    plan: Vec<PlanNode>,
    /// Each gateway's journal epoch and contiguous mark in it.
    marks: HashMap<String, (u64, Mark)>,
    /// The last command id given.
    last_command: i64,
    /// The nodes each gateway of the site is provisioned for (those with a list).
    provisioned: BTreeMap<String, BTreeSet<u16>>,
    /// The gateway each provisioned node belongs to.
    provisioned_to: HashMap<u16, String>,
    /// The gateway each node not provisioned was bound to when it first reported.
    bound: HashMap<u16, String>,
    /// The gateways' secrets, to sign commands with.
    creds: Credentials,
    /// Set when the server stops (a failing commit then gives up after [`STOP_TRIES`]).
    stop: Arc<std::sync::atomic::AtomicBool>,
    /// When each attached gateway's next link test is due.
    link_tests: HashMap<String, f64>,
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
    Ack(oneshot::Sender<Acked>, Acked),
    Reply(oneshot::Sender<Down>, Down),
    Status(oneshot::Sender<Vec<Event>>),
    Snapshot(oneshot::Sender<Snapshot>, Snapshot),
    Event(Event),
    Reading(String, Reading),
    Send(String, Outbox, String),
}

/// One group commit: the writes to apply and what follows once they are committed.
#[derive(Default)]
struct Batch {
    writes: Vec<Write>,
    after: Vec<After>,
}

impl Batch {
    fn event(&mut self, e: Event) {
        self.writes.push(Write::Event(e.clone()));
        self.after.push(After::Event(e));
    }
}

impl Writer {
    /// Opens `db` for site `name`: restores the open events, each node's last report and the
    /// dashboard's history; the writer and its store (the store fails commits as `faults`
    /// says).
    pub(crate) fn open(
        name: &str,
        engine: EngineConfig,
        clock: Clock,
        db: &Path,
        plan: Vec<PlanNode>,
        creds: Credentials,
        faults: Faults,
    ) -> Result<(Writer, Store, broadcast::Sender<Arc<Published>>), Error> {
        let mut engine = Engine::new(engine)?;
        let mut store = Store::open(db)?;
        store.set_faults(faults);
        let (events, max_id) = store.open_events()?;
        engine.restore(events, max_id, store.last_seen()?);
        let mut live: BTreeMap<u16, Live> = BTreeMap::new();
        for (gateway, r) in store.recent(HISTORY_RESTORE)? {
            live.entry(r.record.node)
                .or_insert_with(|| Live::new(gateway))
                .push(r.t, r.record);
        }
        let (out, _) = broadcast::channel(STREAM);
        let provisioned = creds.provisioned(name);
        let sounding = engine.book().sounding();
        let writer = Writer {
            engine,
            clock,
            out: out.clone(),
            gateways: HashMap::new(),
            pending: HashMap::new(),
            awaited: BTreeMap::new(),
            sounding,
            site: name.to_string(),
            live,
            marks: HashMap::new(),
            plan,
            last_command: store.max_command_id()?,
            provisioned_to: provisioned
                .iter()
                .flat_map(|(g, nodes)| nodes.iter().map(move |n| (*n, g.clone())))
                .collect(),
            provisioned,
            bound: store.bindings()?.into_iter().collect(),
            creds,
            stop: Arc::default(),
            link_tests: HashMap::new(),
        };
        Ok((writer, store, out))
    }

    /// The flag that tells this thread the server is stopping.
    pub(crate) fn stop_flag(&self) -> Arc<std::sync::atomic::AtomicBool> {
        self.stop.clone()
    }

    fn publish(&self, down: Down) {
        let line = proto::line(&down);
        // no receiver (nobody watching) is not an error
        let _ = self.out.send(Arc::new(Published { line, down }));
    }

    /// Logs a command with a new id (written with the batch); the id.
    fn log(
        &mut self,
        b: &mut Batch,
        role: &str,
        peer: &str,
        command: &str,
        status: &str,
        detail: &str,
    ) -> i64 {
        self.last_command += 1;
        b.writes.push(Write::Command(LoggedCommand {
            id: self.last_command,
            t: self.clock.now(),
            role: role.into(),
            peer: peer.into(),
            command: command.into(),
            status: status.into(),
            detail: detail.into(),
        }));
        self.last_command
    }

    #[allow(clippy::too_many_arguments)]
    fn send_control(
        &mut self,
        b: &mut Batch,
        to: Option<&str>,
        addr: u16,
        control: Control,
        role: &str,
        peer: &str,
    ) -> Option<i64> {
        let targets: Vec<(String, Outbox)> = self
            .gateways
            .iter()
            .filter(|(g, _)| to.is_none_or(|t| t == g.as_str()))
            .map(|(g, (_, tx))| (g.clone(), tx.clone()))
            .collect();
        let text = serde_json::to_string(&control).unwrap_or_default();
        if targets.is_empty() {
            self.log(b, role, peer, &text, "failed", "no gateway");
            return None;
        }
        let id = self.log(b, role, peer, &text, "sent", "");
        let expires_ms = proto::unix_ms() + COMMAND_TTL_MS;
        let mut answering = HashSet::new();
        for (g, tx) in targets {
            let Some(secret) = self.creds.secret_of(&g) else {
                tracing::error!(site = %self.site, gateway = %g, "no secret to sign a command with");
                continue;
            };
            let mac = proto::command_mac(secret, &g, id, addr, &control, expires_ms);
            let line = proto::line(&Down::Command {
                id,
                addr,
                control,
                expires_ms,
                mac,
            });
            answering.insert(g.clone());
            b.after.push(After::Send(g, tx, line));
        }
        self.awaited.insert(id, (answering, addr, control));
        while self.awaited.len() > AWAITED {
            self.awaited.pop_first();
        }
        Some(id)
    }

    fn command(
        &mut self,
        b: &mut Batch,
        role: Role,
        peer: &str,
        command: Command,
        reply: oneshot::Sender<Down>,
    ) {
        let text = serde_json::to_string(&command).unwrap_or_default();
        let role_name = format!("{role:?}").to_lowercase();
        match self.decide(b, role, &role_name, peer, &text, command) {
            Outcome::Reply(d) => b.after.push(After::Reply(reply, d)),
            Outcome::Pending(id, released) => {
                self.pending.insert(id, (reply, released));
            }
            Outcome::Refuse(why) => {
                tracing::warn!(site = %self.site, %peer, role = %role_name, command = %text, %why, "command refused");
                let id = self.log(b, &role_name, peer, &text, "refused", &why);
                b.after.push(After::Reply(
                    reply,
                    Down::Result {
                        ok: false,
                        id: Some(id),
                        detail: format!("refused: {why}"),
                    },
                ));
            }
        }
    }

    fn decide(
        &mut self,
        b: &mut Batch,
        role: Role,
        role_name: &str,
        peer: &str,
        text: &str,
        command: Command,
    ) -> Outcome {
        let now = self.clock.now();
        if role != Role::Operator {
            return Outcome::Refuse(format!("the {role_name} role cannot command"));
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
                        b.event(e);
                        self.done(
                            b,
                            role_name,
                            peer,
                            text,
                            format!("event {id} {to:?}").to_lowercase(),
                        )
                    }
                    Err(e) => Outcome::Refuse(e.to_string()),
                }
            }
            Command::Alarm { on } => {
                for e in self.engine.manual(on, now) {
                    b.event(e);
                }
                let cid = self.log(b, role_name, peer, text, "done", "");
                if !on {
                    // the operator stops the speaker even if no alarm was open
                    let off = Control::Speaker { on: false };
                    self.send_control(b, None, BROADCAST, off, "server", "alarm off");
                    self.sounding = false;
                }
                Outcome::Reply(Down::Result {
                    ok: true,
                    id: Some(cid),
                    detail: format!("alarm {}", if on { "on" } else { "off" }),
                })
            }
            Command::Disable { point, reason } => {
                let why = match audited(&reason, &format!("disable {point}"), peer) {
                    Ok(w) => w,
                    Err(o) => return o,
                };
                match self.engine.disable(point, why, now) {
                    Ok(e) => {
                        b.event(e);
                        self.done(b, role_name, peer, text, format!("{point} disabled"))
                    }
                    Err(e) => Outcome::Refuse(e.to_string()),
                }
            }
            Command::Enable { point } => match self.engine.enable(point, now) {
                Ok(e) => {
                    b.event(e);
                    if point == Point::Speakers {
                        // the next batch drives them as the book says
                        self.sounding = false;
                    }
                    self.done(b, role_name, peer, text, format!("{point} enabled"))
                }
                Err(e) => Outcome::Refuse(e.to_string()),
            },
            Command::DisableZone { zone, reason } => {
                let nodes = match self.zone_nodes(&zone) {
                    Ok(n) => n,
                    Err(o) => return o,
                };
                let why = match audited(&reason, &format!("disable zone {zone}"), peer) {
                    Ok(w) => format!("zone {zone}: {w}"),
                    Err(o) => return o,
                };
                let mut n = 0;
                for node in nodes {
                    let p = Point::Node { node };
                    if !self.engine.is_disabled(p)
                        && let Ok(e) = self.engine.disable(p, why.clone(), now)
                    {
                        b.event(e);
                        n += 1;
                    }
                }
                self.done(
                    b,
                    role_name,
                    peer,
                    text,
                    format!("zone {zone}: {n} nodes disabled"),
                )
            }
            Command::EnableZone { zone } => {
                let nodes = match self.zone_nodes(&zone) {
                    Ok(n) => n,
                    Err(o) => return o,
                };
                let mut n = 0;
                for node in nodes {
                    if let Ok(e) = self.engine.enable(Point::Node { node }, now) {
                        b.event(e);
                        n += 1;
                    }
                }
                self.done(
                    b,
                    role_name,
                    peer,
                    text,
                    format!("zone {zone}: {n} nodes enabled"),
                )
            }
            Command::Test { zone, on, reason } => {
                let r = if on {
                    let why = match audited(&reason, &format!("test zone {zone}"), peer) {
                        Ok(w) => w,
                        Err(o) => return o,
                    };
                    self.engine.start_test(&zone, why, now)
                } else {
                    self.engine.end_test(&zone, now)
                };
                match r {
                    Ok(e) => {
                        b.event(e);
                        self.done(
                            b,
                            role_name,
                            peer,
                            text,
                            format!(
                                "walk test of zone {zone} {}",
                                if on { "started" } else { "ended" }
                            ),
                        )
                    }
                    Err(e) => Outcome::Refuse(e.to_string()),
                }
            }
            Command::Extinguish { agent, node } => {
                if self.engine.is_disabled(Point::Release { node }) {
                    return Outcome::Refuse(format!("the release at node {node} is disabled"));
                }
                if agent == Agent::Water && !self.engine.water_allowed(node) {
                    return Outcome::Refuse(format!(
                        "water refused at node {node}: a mural zone (use powder)"
                    ));
                }
                let Some(g) = self.live.get(&node).map(|l| l.gateway.clone()) else {
                    return Outcome::Refuse(format!("node {node} has never reported"));
                };
                let control = Control::Extinguish { agent };
                match self.send_control(b, Some(&g), node, control, role_name, peer) {
                    Some(id) => Outcome::Pending(id, Some((node, agent))),
                    None => Outcome::Reply(Down::Result {
                        ok: false,
                        id: None,
                        detail: format!("gateway {g} of node {node} is not connected"),
                    }),
                }
            }
        }
    }

    /// The nodes of zone `zone`, or the refusal of an unknown zone.
    fn zone_nodes(&self, zone: &str) -> Result<Vec<u16>, Outcome> {
        self.engine
            .zone(zone)
            .map(|z| z.nodes.clone())
            .ok_or_else(|| Outcome::Refuse(format!("no zone `{zone}`")))
    }

    /// A command carried out: logged as done, and its reply.
    fn done(
        &mut self,
        b: &mut Batch,
        role_name: &str,
        peer: &str,
        text: &str,
        detail: String,
    ) -> Outcome {
        let cid = self.log(b, role_name, peer, text, "done", "");
        Outcome::Reply(Down::Result {
            ok: true,
            id: Some(cid),
            detail,
        })
    }

    /// The mark of `gateway` in `epoch`: kept in memory, read from the database the first
    /// time (and when the gateway's epoch changes).
    fn mark(&mut self, store: &Store, gateway: &str, epoch: u64) -> &mut Mark {
        let known = self.marks.get(gateway).is_some_and(|(e, _)| *e == epoch);
        if !known {
            let site = self.site.clone();
            let m = persist(
                &site,
                "read a gateway's mark",
                |_| false,
                || store.read(|c| Store::mark(c, gateway, epoch)),
            )
            .unwrap_or_default();
            if let Some((old, _)) = self.marks.get(gateway) {
                tracing::info!(site = %self.site, %gateway, old, new = epoch, "gateway journal epoch changed");
            }
            self.marks.insert(gateway.to_string(), (epoch, m));
        }
        &mut self.marks.get_mut(gateway).expect("inserted above").1
    }

    fn readings(
        &mut self,
        store: &Store,
        b: &mut Batch,
        gateway: String,
        epoch: u64,
        readings: Vec<Reading>,
        reply: oneshot::Sender<Acked>,
    ) {
        let now = self.clock.now();
        self.engine.gateway_seen(&gateway, now);
        // every sequence number counts towards the mark (a refused reading is not sent again
        // and again); only the gateway's own nodes' readings are stored
        let seqs: Vec<u64> = readings.iter().map(|r| r.seq).collect();
        let (readings, refused): (Vec<Reading>, Vec<Reading>) = readings
            .into_iter()
            .partition(|r| self.may_speak_for(&gateway, r.record.node));
        if !refused.is_empty() {
            let nodes: BTreeSet<u16> = refused.iter().map(|r| r.record.node).collect();
            let why = format!("gateway {gateway} may not speak for nodes {nodes:?}");
            tracing::warn!(site = %self.site, %gateway, n = refused.len(), "readings refused: {why}");
            let what = format!("{} readings", refused.len());
            self.log(b, "gateway", &gateway, &what, "refused", &why);
        }
        if !readings.is_empty() {
            b.writes.push(Write::Readings {
                gateway: gateway.clone(),
                epoch,
                readings: readings.clone(),
            });
        }
        let mark = self.mark(store, &gateway, epoch);
        let before = mark.contiguous;
        mark.add(seqs);
        let acked = Acked {
            epoch,
            seq: mark.contiguous,
            gap: !mark.above.is_empty(),
        };
        if acked.seq != before {
            b.writes.push(Write::Mark {
                gateway: gateway.clone(),
                epoch,
                contiguous: acked.seq,
            });
        }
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
                b.event(e);
            }
        }
        if self.out.receiver_count() > 0 {
            for r in readings {
                b.after.push(After::Reading(gateway.clone(), r));
            }
        }
        b.after.push(After::Ack(reply, acked));
    }

    /// Whether `gateway` may report `node`: the gateway it is provisioned to; or, provisioned
    /// to none, the gateway that first reported it (bound now if none has).
    fn may_speak_for(&mut self, gateway: &str, node: u16) -> bool {
        if let Some(nodes) = self.provisioned.get(gateway) {
            return nodes.contains(&node);
        }
        if let Some(owner) = self.provisioned_to.get(&node) {
            return owner == gateway;
        }
        match self.bound.get(&node) {
            Some(owner) => owner == gateway,
            None => {
                tracing::info!(site = %self.site, %gateway, node, "node bound to its first gateway");
                self.bound.insert(node, gateway.to_string());
                true
            }
        }
    }

    /// A gateway's answer to command `id`: taken only from a gateway the command was sent to.
    fn result(&mut self, b: &mut Batch, gateway: &str, id: i64, ok: bool, detail: String) {
        let now = self.clock.now();
        let Some((addr, control)) = self
            .awaited
            .get_mut(&id)
            .filter(|(g, ..)| g.contains(gateway))
            .map(|(g, addr, control)| {
                g.remove(gateway);
                (*addr, *control)
            })
        else {
            let why = format!("gateway {gateway} was not sent command {id}");
            tracing::warn!(site = %self.site, %gateway, id, "command result refused: {why}");
            let what = format!("command result {id} ({detail})");
            self.log(b, "gateway", gateway, &what, "refused", &why);
            return;
        };
        if self.awaited.get(&id).is_some_and(|(g, ..)| g.is_empty()) {
            self.awaited.remove(&id);
        }
        if !ok {
            // EN 54-2 fault in an output: the speakers or a release did not happen
            let node = (addr != BROADCAST).then_some(addr);
            let what = format!("{} not executed: {detail}", control_name(&control));
            if let Some(e) = self
                .engine
                .output_failed(node, gateway, &control, what, now)
            {
                b.event(e);
            }
        }
        b.writes.push(Write::CommandStatus {
            id,
            status: if ok { "done" } else { "failed" }.into(),
            detail: detail.clone(),
        });
        if let Some((reply, released)) = self.pending.remove(&id) {
            let confirmed = released.filter(|_| ok);
            if let Some(e) = confirmed.and_then(|(n, a)| self.engine.released(n, a, now)) {
                b.event(e);
            }
            b.after.push(After::Reply(
                reply,
                Down::Result {
                    ok,
                    id: Some(id),
                    detail,
                },
            ));
        }
    }

    /// Runs one job into the batch; false for [`Job::Stop`].
    fn job(&mut self, store: &Store, b: &mut Batch, job: Job) -> bool {
        let now = self.clock.now();
        match job {
            Job::Readings {
                gateway,
                epoch,
                readings,
                reply,
            } => self.readings(store, b, gateway, epoch, readings, reply),
            Job::Ping(g) => self.engine.gateway_seen(&g, now),
            Job::Attach { gateway, conn, tx } => {
                self.engine.gateway_seen(&gateway, now);
                let every = self.engine.config().link_test_s;
                self.link_tests
                    .entry(gateway.clone())
                    .or_insert(now + every);
                self.gateways.insert(gateway, (conn, tx));
            }
            Job::Detach { gateway, conn } => {
                if self.gateways.get(&gateway).is_some_and(|(c, _)| *c == conn) {
                    self.gateways.remove(&gateway);
                }
            }
            Job::Result {
                gateway,
                id,
                ok,
                detail,
            } => self.result(b, &gateway, id, ok, detail),
            Job::Command {
                role,
                peer,
                command,
                reply,
            } => self.command(b, role, &peer, command, reply),
            Job::Refused { peer, what, why } => {
                self.log(b, "none", &peer, &what, "refused", &why);
            }
            Job::Status(reply) => b.after.push(After::Status(reply)),
            Job::Snapshot { operator, reply } => {
                let refused = if operator {
                    store.read(|c| Store::refused(c, 50)).unwrap_or_else(|e| {
                        tracing::error!(site = %self.site, "read the refused commands: {e}");
                        Vec::new()
                    })
                } else {
                    Vec::new()
                };
                b.after
                    .push(After::Snapshot(reply, self.snapshot(now, refused)));
            }
            Job::History { node, reply } => {
                let h = self
                    .live
                    .get(&node)
                    .map(|l| l.history.iter().copied().collect());
                // the asker may have given up
                let _ = reply.send(h.unwrap_or_default());
            }
            Job::Tick => {
                for e in self.engine.supervise(now) {
                    b.event(e);
                }
                self.link_test(b, now);
            }
            Job::Stop => return false,
        }
        true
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
            binding: proto::Binding::None,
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
            v.binding = if self.provisioned_to.contains_key(n) {
                proto::Binding::Provisioned
            } else {
                proto::Binding::FirstReport
            };
        }
        for v in nodes.values_mut() {
            v.state = node_state(v.node, &v.gateway, &events);
        }
        let mut gateways: Vec<String> = self.gateways.keys().cloned().collect();
        gateways.sort();
        let zones = self
            .engine
            .config()
            .zones
            .iter()
            .map(|z| {
                let states: Vec<proto::NodeState> = z
                    .nodes
                    .iter()
                    .map(|n| {
                        nodes
                            .get(n)
                            .map_or_else(|| node_state(*n, "", &events), |v| v.state)
                    })
                    .collect();
                let all_off = states.iter().all(|s| *s == proto::NodeState::Disabled);
                let worst = states
                    .iter()
                    .copied()
                    .filter(|s| all_off || *s != proto::NodeState::Disabled)
                    .min()
                    .unwrap_or(proto::NodeState::Normal);
                proto::ZoneView {
                    name: z.name.clone(),
                    mural: z.mural,
                    nodes: z.nodes.clone(),
                    state: worst,
                }
            })
            .collect();
        Snapshot {
            zones,
            site: self.site.clone(),
            now,
            nodes: nodes.into_values().collect(),
            events,
            refused,
            gateways,
        }
    }

    /// The daily self-test: a link test frame through every attached gateway whose test is
    /// due, which every node must acknowledge (a failure is a [`crate::detect::Kind::LinkFault`] trouble).
    fn link_test(&mut self, b: &mut Batch, now: f64) {
        let every = self.engine.config().link_test_s;
        let due: Vec<String> = self
            .link_tests
            .iter()
            .filter(|(g, t)| **t <= now && self.gateways.contains_key(*g))
            .map(|(g, _)| g.clone())
            .collect();
        for g in due {
            self.link_tests.insert(g.clone(), now + every);
            self.send_control(b, Some(&g), BROADCAST, Control::Test, "server", "link test");
        }
    }

    /// Speaker follows the book: on when an alarm sounds, off when the last one is silenced.
    fn speaker(&mut self, b: &mut Batch) {
        if self.engine.is_disabled(Point::Speakers) {
            return;
        }
        let sounding = self.engine.book().sounding();
        if sounding != self.sounding {
            self.sounding = sounding;
            let control = Control::Speaker { on: sounding };
            self.send_control(b, None, BROADCAST, control, "server", "automatic");
        }
    }

    /// Serves jobs until [`Job::Stop`] or until every sender is gone: takes every job waiting
    /// (up to 512), runs them into one batch, commits it (retrying), then delivers its outputs.
    pub(crate) fn run(mut self, mut store: Store, rx: smpsc::Receiver<Job>) -> Result<(), Error> {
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
            let mut b = Batch::default();
            for j in jobs {
                running &= self.job(&store, &mut b, j);
            }
            self.speaker(&mut b);
            if !b.writes.is_empty() {
                // a stop (in this batch, or asked for while the store is failing) bounds the
                // retries: the server can always shut down
                let stop = &self.stop;
                let give_up = |failed| {
                    (!running || stop.load(std::sync::atomic::Ordering::SeqCst))
                        && failed >= STOP_TRIES
                };
                let writes = &b.writes;
                persist(&self.site, "commit", give_up, || store.apply(writes))?;
            }
            self.deliver(b.after);
        }
        Ok(())
    }

    fn deliver(&mut self, after: Vec<After>) {
        for a in after {
            match a {
                After::Ack(tx, seq) => {
                    let _ = tx.send(seq);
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
                After::Send(gateway, tx, line) => {
                    if let Err(e) = tx.try_send(line) {
                        tracing::warn!(site = %self.site, %gateway, "command not sent: {e}");
                    }
                }
            }
        }
    }
}

/// `reason (by peer)` for the audit, or the refusal of `what` without a reason.
fn audited(reason: &str, what: &str, peer: &str) -> Result<String, Outcome> {
    match reason.trim() {
        "" => Err(Outcome::Refuse(format!("{what}: give a reason"))),
        r => Ok(format!("{r} (by {peer})")),
    }
}

/// A control in words (`speaker on`, `extinguish powder`).
fn control_name(c: &Control) -> String {
    match c {
        Control::Speaker { on } => format!("speaker {}", if *on { "on" } else { "off" }),
        Control::Extinguish { agent } => format!("extinguish {agent:?}").to_lowercase(),
        Control::Thresholds(_) => "thresholds".into(),
        Control::Interval { seconds } => format!("interval {seconds} s"),
        Control::Test => "link test".into(),
    }
}

/// Runs `f` until it succeeds, waiting [`RETRY_FIRST`] doubling to [`RETRY_MAX`] between tries
/// and logging each failure; gives up with the last error once `give_up(failures)` says so.
fn persist<T>(
    site: &str,
    what: &str,
    give_up: impl Fn(u32) -> bool,
    mut f: impl FnMut() -> Result<T, Error>,
) -> Result<T, Error> {
    let mut wait = RETRY_FIRST;
    let mut failed = 0u32;
    loop {
        match f() {
            Ok(v) => {
                if failed > 0 {
                    tracing::warn!(%site, what, failed, "database recovered");
                }
                return Ok(v);
            }
            Err(e) => {
                failed += 1;
                tracing::error!(%site, what, failed, "database: {e}; trying again");
                if give_up(failed) {
                    return Err(e);
                }
                std::thread::sleep(wait);
                wait = (wait * 2).min(RETRY_MAX);
            }
        }
    }
}
