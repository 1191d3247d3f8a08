//! The gateway (the paper's STM32): polls the coordinator over a serial line, spools every
//! reading to disk, forwards them to the server over TCP, replays what the server has not
//! acknowledged after an outage, and executes the server's commands as control frames.
//!
//! Two tasks: the *link* task owns the serial line (a query every poll interval, commands in
//! between, each awaiting its answer with a timeout); the *upstream* task owns the server
//! connection (reconnecting with a back-off, sending the journal from the last acknowledged
//! reading on, pinging each poll). They share the [`Journal`].
//!
//! # Safety policy
//! The gateway is the last software between a command and the valves, so it enforces the
//! site's safety policy itself, whoever sent the command: water is never released at a mural
//! node ([`GatewayConfig::mural_nodes`]), nor broadcast where a mural node is configured. A
//! refused command never reaches the coordinator; the refusal goes back to the server as the
//! command's result. It executes only commands signed by the server with its own secret
//! ([`proto::command_mac`]), before their expiry, once ([`Replays`]): over a broker, whoever
//! may publish on its `down` topic still cannot command it.
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Serialize;
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::sync::{Notify, mpsc, watch};
use tokio_stream::StreamExt;
use tokio_util::codec::{FramedRead, LinesCodec};

use crate::Error;
use crate::clock::Clock;
use crate::frame::{BROADCAST, Control, Record, Status};
use crate::journal::Journal;
use crate::proto::{self, Down, Hello, MAX_LINE, Up};
use crate::radio::CoordinatorKind;
use crate::radio::host::{Event, Host};
use crate::sync::lock;

/// What a gateway needs.
#[derive(Debug, Clone)]
pub struct GatewayConfig {
    /// The server's address.
    pub server: String,
    /// The gateway token.
    pub token: String,
    /// The gateway's (site's) name.
    pub name: String,
    /// Spool directory.
    pub spool: PathBuf,
    /// Poll interval, clock seconds (default 2).
    pub poll_s: f64,
    /// The clock.
    pub clock: Clock,
    /// How long to wait for a control frame's acknowledgement, per attempt, real seconds
    /// (default 2). A poll's answer is awaited until the next poll.
    pub answer_timeout_s: f64,
    /// Readings per line to the server (default 1000).
    pub batch: usize,
    /// Send through this MQTT broker instead of a TCP connection to `server` (default: TCP).
    #[cfg(feature = "mqtt")]
    pub mqtt: Option<crate::mqtt::MqttConfig>,
    /// The site, in MQTT topics (default `site`).
    pub site: String,
    /// The coordinator's serial protocol (default: the paper's).
    pub coordinator: CoordinatorKind,
    /// Nodes in mural zones: water is refused there (default: none).
    pub mural_nodes: std::collections::BTreeSet<u16>,
    /// Connect to the server over TLS, verifying its certificate against this CA (PEM)
    /// (default: none).
    pub ca: Option<PathBuf>,
    /// Connect to the server over plain TCP (default: false; then [`GatewayConfig::ca`] is
    /// required for a TCP server). For tests and a trusted network: the secret crosses it in
    /// the clear.
    pub plaintext: bool,
}

impl GatewayConfig {
    /// Defaults: 2 s polls, 2 s answer timeout, batches of 1000, the system clock.
    pub fn new(server: impl Into<String>, token: impl Into<String>, spool: PathBuf) -> Self {
        Self {
            server: server.into(),
            token: token.into(),
            name: "gateway".into(),
            spool,
            poll_s: 2.0,
            clock: Clock::system(),
            answer_timeout_s: 2.0,
            batch: 1000,
            #[cfg(feature = "mqtt")]
            mqtt: None,
            site: "site".into(),
            coordinator: CoordinatorKind::Paper,
            mural_nodes: Default::default(),
            ca: None,
            plaintext: false,
        }
    }

    /// Whether the safety policy lets `control` go to `addr`; why not.
    pub fn allows(&self, addr: u16, control: &Control) -> Result<(), Refusal> {
        match control {
            Control::Extinguish {
                agent: crate::frame::Agent::Water,
            } if self.mural_nodes.contains(&addr) => Err(Refusal::WaterOnMural { node: addr }),
            Control::Extinguish {
                agent: crate::frame::Agent::Water,
            } if addr == BROADCAST && !self.mural_nodes.is_empty() => Err(Refusal::WaterEverywhere),
            _ => Ok(()),
        }
    }
}

/// Why the gateway refuses a command from the server (it is never sent to the coordinator;
/// the server is told why).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Refusal {
    /// The command carries no signature.
    #[error("unsigned command")]
    Unsigned,
    /// Its signature is not the server's for this gateway, id, address, control and expiry.
    #[error("bad signature")]
    BadSignature,
    /// Its expiry has passed.
    #[error("expired {ago_ms} ms ago")]
    Expired {
        /// How long ago, ms.
        ago_ms: u64,
    },
    /// Its expiry lies more than [`MAX_AHEAD_MS`] ahead of the gateway's clock.
    #[error("expiry too far ahead (clock off?)")]
    TooFarAhead {
        /// How far, ms.
        ahead_ms: u64,
    },
    /// The same command again before its expiry.
    #[error("command {id} replayed")]
    Replayed {
        /// The command.
        id: i64,
    },
    /// Water at a node that guards a mural.
    #[error("water at node {node}, a mural zone")]
    WaterOnMural {
        /// The node.
        node: u16,
    },
    /// Water broadcast to every node while some guard murals.
    #[error("water to every node, mural zones among them")]
    WaterEverywhere,
}

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct GatewayStats {
    /// Polls sent.
    pub polls: u64,
    /// Polls the coordinator did not answer in time.
    pub poll_timeouts: u64,
    /// Readings produced (polled and spooled).
    pub readings_produced: u64,
    /// Readings the server acknowledged.
    pub readings_acknowledged: u64,
    /// Readings sent again after a reconnection.
    pub readings_resent: u64,
    /// Connections to the server made after the first.
    pub reconnects: u64,
    /// Frames that did not decode.
    pub frame_errors: u64,
    /// Control frames sent again after a failed delivery or no answer (XBee, ZNP).
    pub retries: u64,
    /// Times the coordinator reset and was brought up again (XBee, ZNP).
    pub coordinator_resets: u64,
    /// Frames dropped because they named another node than the radio sender (XBee, ZNP).
    pub spoofed: u64,
    /// Commands executed.
    pub commands: u64,
    /// Commands refused by the safety policy (never sent to the coordinator).
    pub commands_refused: u64,
}

/// A running gateway.
#[derive(Debug)]
pub struct Gateway {
    stats: Arc<Mutex<GatewayStats>>,
    journal: Arc<Mutex<Journal>>,
    stop: watch::Sender<bool>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Gateway {
    /// Opens the spool and starts both tasks on `link` (the coordinator's byte stream).
    pub fn start<S>(cfg: GatewayConfig, link: S) -> Result<Gateway, Error>
    where
        S: AsyncRead + AsyncWrite + Send + 'static,
    {
        if !(cfg.poll_s.is_finite() && cfg.poll_s > 0.0) {
            return Err(Error::InvalidParameter {
                name: "poll_s".into(),
                value: cfg.poll_s,
                reason: "must be finite and > 0",
            });
        }
        if cfg.name.is_empty() || cfg.token.is_empty() {
            return Err(Error::Inconsistent("a gateway needs a name and a token"));
        }
        #[cfg(feature = "mqtt")]
        let route = match &cfg.mqtt {
            Some(m) => Some(Route::Mqtt(crate::mqtt::Uplink::start(
                m, &cfg.site, &cfg.name,
            )?)),
            None => None,
        };
        #[cfg(not(feature = "mqtt"))]
        let route = None;
        let route = match route {
            Some(r) => r,
            None => Route::Tcp(match (&cfg.ca, cfg.plaintext) {
                (Some(ca), false) => Some(crate::tls::connector(ca)?),
                (None, true) => None,
                (Some(_), true) => {
                    return Err(Error::Inconsistent(
                        "a CA and plaintext both given: choose one",
                    ));
                }
                (None, false) => {
                    return Err(Error::Inconsistent(
                        "no CA to verify the server with: give one, or plaintext for a \
                         trusted network",
                    ));
                }
            }),
        };
        let journal = Arc::new(Mutex::new(Journal::open(&cfg.spool)?));
        let stats = Arc::new(Mutex::new(GatewayStats::default()));
        let (stop, stopped) = watch::channel(false);
        let fresh = Arc::new(Notify::new());
        let (cmd_tx, cmd_rx) = mpsc::unbounded_channel();
        let (res_tx, res_rx) = mpsc::unbounded_channel();
        let link_task = tokio::spawn(link_loop(
            cfg.clone(),
            link,
            journal.clone(),
            stats.clone(),
            fresh.clone(),
            cmd_rx,
            res_tx,
            stopped.clone(),
        ));
        let up_task = tokio::spawn(upstream_loop(
            cfg,
            route,
            journal.clone(),
            stats.clone(),
            fresh,
            cmd_tx,
            res_rx,
            stopped,
        ));
        Ok(Gateway {
            stats,
            journal,
            stop,
            tasks: vec![link_task, up_task],
        })
    }

    /// The counters now.
    pub fn stats(&self) -> GatewayStats {
        *lock(&self.stats)
    }

    /// Readings spooled and not yet acknowledged.
    pub fn pending(&self) -> usize {
        lock(&self.journal).pending().len()
    }

    /// Stops polling; keeps sending until everything is acknowledged or `drain` (real time)
    /// runs out; stops. The final counters.
    pub async fn stop(self, drain: Duration) -> GatewayStats {
        let _ = self.stop.send(true);
        let until = tokio::time::Instant::now() + drain;
        while !lock(&self.journal).pending().is_empty() && tokio::time::Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        for t in &self.tasks {
            t.abort();
        }
        for t in self.tasks {
            let _ = t.await;
        }
        *lock(&self.stats)
    }
}

type Cmd = (i64, u16, Control);

/// Attempts of a control frame over a coordinator that reports delivery (XBee, ZNP).
pub const CONTROL_ATTEMPTS: u32 = 3;

/// A control frame on its way: sent, perhaps delivered, awaiting its acknowledgements.
struct InFlight {
    id: i64,
    addr: u16,
    control: Control,
    token: u8,
    attempts: u32,
    deadline: tokio::time::Instant,
    /// Nodes whose own acknowledgement is awaited (XBee, ZNP); empty for the paper
    /// coordinator, which answers for every node.
    expect: std::collections::BTreeSet<u16>,
    /// How many nodes were asked to acknowledge.
    asked: usize,
    /// The worst status acknowledged so far.
    status: Option<Status>,
    /// Why the last attempt failed.
    failure: Option<String>,
}

impl InFlight {
    /// The result once every expected acknowledgement is in, or `None`.
    fn ack(&mut self, from: u16, func: u8, status: Status) -> Option<(bool, String)> {
        if func != self.control.func() {
            return None;
        }
        if self.expect.is_empty() {
            return (from == self.addr).then(|| outcome(Some(status)));
        }
        if !self.expect.remove(&from) {
            return None;
        }
        if status != Status::Ok || self.status.is_none() {
            self.status = Some(status);
        }
        self.expect.is_empty().then(|| outcome(self.status))
    }
}

fn outcome(status: Option<Status>) -> (bool, String) {
    match status {
        Some(Status::Ok) => (true, "executed".to_string()),
        Some(s) => (false, format!("coordinator status {s:?}")),
        None => (false, "no answer from the coordinator".to_string()),
    }
}

/// Spools `batch` (read at clock time `t`) and wakes the upstream task.
fn spool(
    journal: &Mutex<Journal>,
    stats: &Mutex<GatewayStats>,
    fresh: &Notify,
    t: f64,
    batch: &mut Vec<Record>,
) {
    if !batch.is_empty() && lock(journal).append(t, batch).is_ok() {
        lock(stats).readings_produced += batch.len() as u64;
        fresh.notify_one();
    }
    batch.clear();
}

/// The serial line: startup frames, polls (the paper) or the nodes' own reports (XBee, ZNP),
/// and one control frame at a time, retried while undelivered.
#[allow(clippy::too_many_arguments)]
async fn link_loop<S>(
    cfg: GatewayConfig,
    link: S,
    journal: Arc<Mutex<Journal>>,
    stats: Arc<Mutex<GatewayStats>>,
    fresh: Arc<Notify>,
    mut cmds: mpsc::UnboundedReceiver<Cmd>,
    results: mpsc::UnboundedSender<Up>,
    mut stopped: watch::Receiver<bool>,
) where
    S: AsyncRead + AsyncWrite,
{
    use tokio::io::AsyncReadExt;
    let (mut rd, mut wr) = tokio::io::split(link);
    let mut host = Host::new(cfg.coordinator);
    let timeout = Duration::from_secs_f64(cfg.answer_timeout_s);
    let clock = cfg.clock;
    let mut out = Vec::new();
    host.startup(&mut out);
    let mut next_poll = clock.now();
    // readings not yet spooled, the clock time of the first, whether the answer is complete
    let mut batch: Vec<Record> = Vec::new();
    let mut batch_t = clock.now();
    let mut answered = true;
    let mut inflight: Option<InFlight> = None;
    let mut buf = vec![0u8; 4096];
    let far = || tokio::time::Instant::now() + Duration::from_secs(3600);
    loop {
        if !out.is_empty() {
            if wr.write_all(&out).await.is_err() {
                return;
            }
            out.clear();
        }
        // the paper's answer is complete, or the nodes' reports have had a tenth of a poll
        let flush_due = !batch.is_empty()
            && (if host.polled() {
                answered
            } else {
                clock.now() >= batch_t + cfg.poll_s / 10.0
            });
        if flush_due {
            spool(&journal, &stats, &fresh, batch_t, &mut batch);
        }
        let poll_wait = clock.real(next_poll - clock.now());
        let flush_wait = if batch.is_empty() || host.polled() {
            Duration::from_secs(3600)
        } else {
            clock.real(batch_t + cfg.poll_s / 10.0 - clock.now())
        };
        let deadline = inflight.as_ref().map_or_else(far, |f| f.deadline);
        let mut events = Vec::new();
        // a partial ZNP frame held through 50 ms of quiet is a false start: give it up
        let quiet = if host.holds_partial() {
            Duration::from_millis(50)
        } else {
            Duration::from_secs(3600)
        };
        tokio::select! {
            _ = stopped.changed() => return,
            n = rd.read(&mut buf) => {
                match n {
                    Ok(0) | Err(_) => return,
                    Ok(n) => events = host.feed(&buf[..n], &mut out),
                }
            }
            _ = tokio::time::sleep(quiet) => events = host.expire(&mut out),
            Some((id, addr, control)) = cmds.recv(), if inflight.is_none() => {
                let expect = if host.polled() {
                    Default::default()
                } else if addr == BROADCAST {
                    host.known()
                } else {
                    [addr].into()
                };
                let token = host.control(addr, control, &mut out);
                inflight = Some(InFlight {
                    id, addr, control, token, attempts: 1,
                    deadline: tokio::time::Instant::now() + timeout,
                    asked: expect.len(), expect, status: None, failure: None,
                });
            }
            _ = tokio::time::sleep_until(deadline), if inflight.is_some() => {
                let f = inflight.as_mut().expect("in flight");
                let undelivered = f.status.is_none();
                if host.retries() && undelivered && f.attempts < CONTROL_ATTEMPTS {
                    f.attempts += 1;
                    f.token = host.control(f.addr, f.control, &mut out);
                    f.deadline = tokio::time::Instant::now() + timeout;
                    lock(&stats).retries += 1;
                } else {
                    let f = inflight.take().expect("in flight");
                    lock(&stats).commands += 1;
                    let (ok, detail) = match (f.status, f.failure) {
                        (Some(s), _) if !f.expect.is_empty() => (
                            false,
                            format!(
                                "{} of {} nodes acknowledged (worst status {s:?}); no answer \
                                 from {:04x?}",
                                f.asked - f.expect.len(),
                                f.asked,
                                f.expect
                            ),
                        ),
                        (s @ Some(_), _) => outcome(s),
                        (None, Some(why)) => (false, format!("{why} after {} attempts", f.attempts)),
                        (None, None) if f.expect.is_empty() && !host.polled() => (
                            false,
                            "no node known to acknowledge a broadcast".to_string(),
                        ),
                        (None, None) => outcome(None),
                    };
                    let _ = results.send(Up::CommandResult { id: f.id, ok, detail });
                }
            }
            _ = tokio::time::sleep(flush_wait) => {}
            _ = tokio::time::sleep(poll_wait) => {
                next_poll += cfg.poll_s;
                if host.polled() {
                    if !answered {
                        lock(&stats).poll_timeouts += 1;
                        spool(&journal, &stats, &fresh, batch_t, &mut batch);
                    }
                    host.query(&mut out);
                    lock(&stats).polls += 1;
                    batch_t = clock.now();
                    answered = false;
                }
            }
        }
        for ev in events {
            match ev {
                Err(_) => lock(&stats).frame_errors += 1,
                Ok(Event::Records { records, last }) => {
                    if batch.is_empty() && !host.polled() {
                        batch_t = clock.now();
                    }
                    batch.extend(records);
                    answered |= last;
                }
                Ok(Event::Ack { addr, func, status }) => {
                    if let Some((ok, detail)) =
                        inflight.as_mut().and_then(|f| f.ack(addr, func, status))
                    {
                        let f = inflight.take().expect("in flight");
                        lock(&stats).commands += 1;
                        let _ = results.send(Up::CommandResult {
                            id: f.id,
                            ok,
                            detail,
                        });
                    }
                }
                Ok(Event::Delivery { token, code }) => {
                    if let Some(f) = inflight.as_mut().filter(|f| f.token == token && code != 0) {
                        f.failure = Some(format!(
                            "delivery failed: {}",
                            crate::radio::host::delivery_name(cfg.coordinator, code)
                        ));
                        f.deadline = tokio::time::Instant::now(); // retry now
                    }
                }
                Ok(Event::Reset) => lock(&stats).coordinator_resets += 1,
                Ok(Event::Spoofed) => lock(&stats).spoofed += 1,
                Ok(Event::Nothing) => {}
            }
        }
    }
}

/// A connection to the server over TCP (TLS verified by `tls` when given; the secret goes
/// only to a server whose certificate verifies): hello, welcome, then lines both ways through
/// the returned channels (the receiver ends when the connection does).
async fn tcp_session(
    cfg: &GatewayConfig,
    tls: Option<&tokio_rustls::TlsConnector>,
) -> Option<(
    mpsc::UnboundedSender<String>,
    mpsc::UnboundedReceiver<String>,
)> {
    let conn = crate::tls::connect(&cfg.server, tls);
    let stream = match tokio::time::timeout(Duration::from_secs(5), conn).await {
        Ok(Ok(s)) => s,
        Ok(Err(e)) => {
            tracing::warn!(gateway = %cfg.name, server = %cfg.server, "{e}");
            return None;
        }
        Err(_) => {
            tracing::warn!(gateway = %cfg.name, server = %cfg.server, "connect timed out");
            return None;
        }
    };
    let (rd, mut wr) = tokio::io::split(stream);
    let mut lines = FramedRead::new(rd, LinesCodec::new_with_max_length(MAX_LINE));
    let hello = Up::Hello {
        hello: Hello::Gateway,
        token: cfg.token.clone(),
        gateway: Some(cfg.name.clone()),
        user: None,
    };
    wr.write_all(proto::line(&hello).as_bytes()).await.ok()?;
    match lines.next().await {
        Some(Ok(l)) if matches!(serde_json::from_str(&l), Ok(Down::Welcome { .. })) => {}
        _ => {
            // refused or gone: try again later
            tokio::time::sleep(Duration::from_secs(1)).await;
            return None;
        }
    }
    let (out_tx, mut out_rx) = mpsc::unbounded_channel::<String>();
    let (in_tx, in_rx) = mpsc::unbounded_channel::<String>();
    tokio::spawn(async move {
        while let Some(l) = out_rx.recv().await {
            if wr.write_all(l.as_bytes()).await.is_err() {
                break;
            }
        }
    });
    tokio::spawn(async move {
        while let Some(Ok(l)) = lines.next().await {
            if in_tx.send(l).is_err() {
                break;
            }
        }
    });
    Some((out_tx, in_rx))
}

/// Where a gateway's lines go.
enum Route {
    /// A TCP connection to the server (over TLS with a connector).
    Tcp(Option<tokio_rustls::TlsConnector>),
    /// The MQTT broker.
    #[cfg(feature = "mqtt")]
    Mqtt(crate::mqtt::Uplink),
}

#[allow(clippy::too_many_arguments)]
async fn upstream_loop(
    cfg: GatewayConfig,
    mut route: Route,
    journal: Arc<Mutex<Journal>>,
    stats: Arc<Mutex<GatewayStats>>,
    fresh: Arc<Notify>,
    cmds: mpsc::UnboundedSender<Cmd>,
    mut results: mpsc::UnboundedReceiver<Up>,
    stopped: watch::Receiver<bool>,
) {
    let mut high_water = 0u64; // highest sequence number ever sent
    let mut commands = Replays::default();
    let mut first = true;
    let mut backoff = Duration::from_millis(50);
    loop {
        let session = match &mut route {
            #[cfg(feature = "mqtt")]
            Route::Mqtt(u) => u.session().await,
            Route::Tcp(tls) => tcp_session(&cfg, tls.as_ref()).await,
        };
        let Some((out, mut inbound)) = session else {
            if !matches!(route, Route::Tcp(_)) {
                return; // the MQTT client is gone
            }
            tokio::time::sleep(backoff).await;
            backoff = (backoff * 2).min(Duration::from_secs(2));
            continue;
        };
        backoff = Duration::from_millis(50);
        if !first {
            lock(&stats).reconnects += 1;
        }
        first = false;
        // everything not acknowledged goes again on a new connection
        let mut sent = lock(&journal).acked();
        let mut rewound: Option<u64> = None;
        let mut ping =
            tokio::time::interval(cfg.clock.real(cfg.poll_s).max(Duration::from_millis(10)));
        'conn: loop {
            // send what is pending beyond `sent`
            loop {
                let batch: Vec<proto::Reading> = lock(&journal)
                    .pending()
                    .iter()
                    .filter(|r| r.seq > sent)
                    .take(cfg.batch)
                    .copied()
                    .collect();
                let Some(last) = batch.last().map(|r| r.seq) else {
                    break;
                };
                let again = batch.iter().filter(|r| r.seq <= high_water).count() as u64;
                let epoch = lock(&journal).epoch();
                if out
                    .send(proto::line(&Up::Readings {
                        readings: batch,
                        epoch,
                    }))
                    .is_err()
                {
                    break 'conn;
                }
                lock(&stats).readings_resent += again;
                sent = last;
                high_water = high_water.max(last);
            }
            tokio::select! {
                _ = fresh.notified() => {}
                _ = ping.tick() => {
                    if out.send(proto::line(&Up::Ping)).is_err() {
                        break 'conn;
                    }
                }
                Some(r) = results.recv() => {
                    if out.send(proto::line(&r)).is_err() {
                        break 'conn;
                    }
                }
                l = inbound.recv() => {
                    let Some(l) = l else { break 'conn };
                    match serde_json::from_str::<Down>(l.trim_end()) {
                        Ok(Down::Ack { epoch, .. } | Down::Resend { epoch, .. })
                            if epoch != lock(&journal).epoch() =>
                        {
                            // an answer about an earlier epoch's readings: nothing pending
                        }
                        Ok(Down::Ack { seq, .. }) => {
                            let n = match lock(&journal).ack(seq) {
                                Ok(n) => n,
                                Err(e) => {
                                    // kept pending: sent again, stored once
                                    tracing::error!(gateway = %cfg.name, "journal: {e}");
                                    0
                                }
                            };
                            lock(&stats).readings_acknowledged += n as u64;
                            if rewound.is_some_and(|r| seq > r) {
                                rewound = None;
                            }
                        }
                        Ok(Down::Resend { after, .. }) => {
                            // once per gap: later batches in flight report the same gap
                            if sent > after && rewound != Some(after) {
                                sent = after;
                                rewound = Some(after);
                            }
                        }
                        Ok(Down::Command {
                            id,
                            addr,
                            control,
                            expires_ms,
                            mac,
                        }) => {
                            let signed = Signed { id, addr, control, expires_ms, mac };
                            let check = commands
                                .check(&cfg, &signed, proto::unix_ms())
                                .and_then(|()| cfg.allows(addr, &control));
                            match check {
                                Ok(()) => {
                                    if cmds.send((id, addr, control)).is_err() {
                                        return; // the link task is gone
                                    }
                                }
                                Err(why) => {
                                    tracing::warn!(gateway = %cfg.name, id, "command refused: {why}");
                                    lock(&stats).commands_refused += 1;
                                    let detail = format!("refused by the gateway: {why}");
                                    let r = Up::CommandResult { id, ok: false, detail };
                                    if out.send(proto::line(&r)).is_err() {
                                        break 'conn;
                                    }
                                }
                            }
                        }
                        _ => break 'conn,
                    }
                }
            }
            if *stopped.borrow() && lock(&journal).pending().is_empty() {
                return;
            }
        }
    }
}

/// A command as it arrived, with its signature.
pub struct Signed {
    /// Command id.
    pub id: i64,
    /// Node address.
    pub addr: u16,
    /// The control frame.
    pub control: Control,
    /// Expiry, milliseconds since 1970.
    pub expires_ms: u64,
    /// The server's signature.
    pub mac: String,
}

/// How far ahead of the gateway's clock a command's expiry may lie, milliseconds (the
/// server signs for 30 s; more means a clock far off or a forged expiry).
pub const MAX_AHEAD_MS: u64 = 5 * 60_000;

/// The commands executed and not yet expired: a replay of one is refused.
#[derive(Debug, Default)]
pub struct Replays {
    seen: std::collections::BTreeMap<i64, u64>,
}

impl Replays {
    /// Whether a command may be executed at `now_ms`: signed by the server with this
    /// gateway's secret ([`proto::command_mac`]), not expired, not seen before. Remembers it.
    pub fn check(&mut self, cfg: &GatewayConfig, c: &Signed, now_ms: u64) -> Result<(), Refusal> {
        use subtle::ConstantTimeEq;
        if c.mac.is_empty() {
            return Err(Refusal::Unsigned);
        }
        let want = proto::command_mac(
            &cfg.token,
            &cfg.name,
            c.id,
            c.addr,
            &c.control,
            c.expires_ms,
        );
        if !bool::from(want.as_bytes().ct_eq(c.mac.as_bytes())) {
            return Err(Refusal::BadSignature);
        }
        if c.expires_ms < now_ms {
            return Err(Refusal::Expired {
                ago_ms: now_ms - c.expires_ms,
            });
        }
        if c.expires_ms > now_ms + MAX_AHEAD_MS {
            return Err(Refusal::TooFarAhead {
                ahead_ms: c.expires_ms - now_ms,
            });
        }
        self.seen.retain(|_, exp| *exp >= now_ms);
        if self.seen.insert(c.id, c.expires_ms).is_some() {
            return Err(Refusal::Replayed { id: c.id });
        }
        Ok(())
    }
}

#[cfg(feature = "serial")]
fn serial_error(path: &str, e: serialport::Error) -> Error {
    Error::Device {
        what: format!("serial port {path}"),
        reason: e.to_string(),
    }
}

/// A real serial port as an async byte stream (two threads bridge the blocking port).
#[cfg(feature = "serial")]
pub fn open_serial(path: &str, baud: u32) -> Result<tokio::io::DuplexStream, Error> {
    let port = serialport::new(path, baud)
        .timeout(Duration::from_millis(50))
        .open()
        .map_err(|e| serial_error(path, e))?;
    serial_stream(port, path)
}

/// An open serial port (a device, or one end of a pseudo-terminal pair from
/// `serialport::TTYPort::pair`) as an async byte stream; `what` names it in errors. Must be
/// called inside a tokio runtime.
#[cfg(feature = "serial")]
pub fn serial_stream(
    port: Box<dyn serialport::SerialPort>,
    what: &str,
) -> Result<tokio::io::DuplexStream, Error> {
    use std::io::{Read, Write};
    use std::sync::atomic::{AtomicBool, Ordering};
    let mut reader = port.try_clone().map_err(|e| serial_error(what, e))?;
    let mut writer = port;
    let (ours, theirs) = tokio::io::duplex(1 << 16);
    let (mut trd, mut twr) = tokio::io::split(theirs);
    let rt = tokio::runtime::Handle::current();
    let rt2 = rt.clone();
    // set when the async side is gone: the reader stops at its next timeout, closing the port
    let closed = Arc::new(AtomicBool::new(false));
    let closed2 = closed.clone();
    std::thread::spawn(move || {
        let mut buf = [0u8; 512];
        while !closed.load(Ordering::Relaxed) {
            match reader.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    if rt.block_on(twr.write_all(&buf[..n])).is_err() {
                        break;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(_) => break,
            }
        }
        // the line is gone: an end of stream for the async side
        let _ = rt.block_on(twr.shutdown());
    });
    std::thread::spawn(move || {
        use tokio::io::AsyncReadExt;
        let mut buf = [0u8; 512];
        while let Ok(n) = rt2.block_on(trd.read(&mut buf)) {
            if n == 0 || writer.write_all(&buf[..n]).is_err() {
                break;
            }
        }
        closed2.store(true, Ordering::Relaxed);
    });
    Ok(ours)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Agent;

    #[test]
    fn only_signed_fresh_commands_run_and_only_once() {
        let cfg = GatewayConfig {
            name: "gw1".into(),
            ..GatewayConfig::new("", "a-secret-of-the-gateway", PathBuf::new())
        };
        let control = Control::Extinguish {
            agent: Agent::Powder,
        };
        let now = 1_800_000_000_000;
        let mac = |id, addr, exp| proto::command_mac(&cfg.token, "gw1", id, addr, &control, exp);
        let cmd = |id, addr, exp, mac: &str| Signed {
            id,
            addr,
            control,
            expires_ms: exp,
            mac: mac.into(),
        };
        let good = mac(7, 3, now + 30_000);
        let mut r = Replays::default();
        assert_eq!(r.check(&cfg, &cmd(7, 3, now + 30_000, &good), now), Ok(()));
        let e = r
            .check(&cfg, &cmd(7, 3, now + 30_000, &good), now)
            .unwrap_err();
        assert_eq!(e, Refusal::Replayed { id: 7 });
        assert_eq!(e.to_string(), "command 7 replayed");
        // another address, id or expiry under the same signature
        for (id, addr, exp) in [
            (7, 4, now + 30_000),
            (8, 3, now + 30_000),
            (7, 3, now + 60_000),
        ] {
            let c = cmd(id, addr, exp, &good);
            assert_eq!(r.check(&cfg, &c, now).unwrap_err(), Refusal::BadSignature);
        }
        assert_eq!(
            r.check(&cfg, &cmd(9, 3, now, ""), now).unwrap_err(),
            Refusal::Unsigned
        );
        let old = mac(9, 3, now - 1);
        assert_eq!(
            r.check(&cfg, &cmd(9, 3, now - 1, &old), now).unwrap_err(),
            Refusal::Expired { ago_ms: 1 }
        );
        let ahead = now + MAX_AHEAD_MS + 1;
        let e = r
            .check(&cfg, &cmd(10, 3, ahead, &mac(10, 3, ahead)), now)
            .unwrap_err();
        assert_eq!(
            e,
            Refusal::TooFarAhead {
                ahead_ms: MAX_AHEAD_MS + 1
            }
        );
        // once expired, an id is forgotten (the memory stays bounded)
        let later = now + 31_000;
        let fresh = mac(11, 3, later + 30_000);
        assert_eq!(
            r.check(&cfg, &cmd(11, 3, later + 30_000, &fresh), later),
            Ok(())
        );
        assert_eq!(r.seen.keys().copied().collect::<Vec<_>>(), vec![11]);
    }
}
