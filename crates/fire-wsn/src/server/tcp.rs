//! The TCP front end: a hello, then a gateway's or a client's lines.
//!
//! Before the hello a peer is a stranger and is given little: a line of at most
//! [`HELLO_LINE`] bytes, [`HELLO_TIMEOUT`] to send it, one of [`CONNECTIONS_PER_PEER`](super::CONNECTIONS_PER_PEER)
//! connections from its address and of [`CONNECTIONS`](super::CONNECTIONS) in all (past either the connection is
//! closed at once). A failed hello is answered only after a back-off that doubles with the
//! address's recent failures ([`Shared::hello_failed`]), and it is logged in batches, so a
//! flood of wrong secrets neither grows the database by a row per attempt nor reaches the
//! thread that commits alarms more than once a second.
//!
//! Every connection's output goes through a queue of [`OUTBOX`] lines: a watcher that stops
//! reading is told it lagged and dropped, so it costs at most that much memory.
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio_stream::StreamExt;
use tokio_util::codec::{FramedRead, LinesCodec};

use super::config::UNKNOWN_GATEWAY;
use super::hub::{Shared, Site};
use super::jobs::{Acked, Job, OUTBOX, Outbox, Published, ack_lines, gateway_job};
use super::users::Who;
use crate::proto::{self, Down, Hello, MAX_LINE, Role, Up};
use crate::tls::BoxIo;

/// A connection's lines in.
type Lines = FramedRead<tokio::io::ReadHalf<BoxIo>, LinesCodec>;

/// The longest line before the hello, bytes.
pub const HELLO_LINE: usize = 4 << 10;
/// The longest line a client (not a gateway) may send after its hello, bytes.
const CLIENT_LINE: usize = 64 << 10;
/// How long a new connection has to say hello.
pub const HELLO_TIMEOUT: Duration = Duration::from_secs(5);
/// Batches of readings a gateway connection may have waiting for their commit (each at most
/// `MAX_LINE` bytes); past it the server reads no more from it until one commits.
pub const IN_FLIGHT: usize = 16;
/// How long a connection's output may take to drain when it closes.
const DRAIN: Duration = Duration::from_secs(2);

/// Accepts until `stop`: each connection within the caps gets its own task.
pub(crate) async fn serve(
    listener: TcpListener,
    tls: Option<tokio_rustls::TlsAcceptor>,
    sh: Arc<Shared>,
    own: Arc<Site>,
    mut stop: watch::Receiver<bool>,
) {
    let mut conn_id = 0u64;
    loop {
        tokio::select! {
            acc = listener.accept() => {
                let (s, peer) = match acc {
                    Ok(x) => x,
                    Err(e) => {
                        // out of file descriptors and the like: wait, do not spin
                        tracing::warn!("accept: {e}");
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    }
                };
                let Some(slot) = sh.connections.admit(peer.ip()) else {
                    tracing::debug!(%peer, "connection refused: over the connection caps");
                    continue; // dropping the stream closes it
                };
                conn_id += 1;
                let (sh, own, tls) = (sh.clone(), own.clone(), tls.clone());
                let id = conn_id;
                tokio::spawn(async move {
                    if let Some(io) = handshake(s, peer, tls).await {
                        connection(io, peer, sh, own, id).await;
                    }
                    drop(slot);
                });
            }
            _ = stop.changed() => break,
        }
    }
}

/// The TLS handshake (within [`HELLO_TIMEOUT`]), or the plain stream.
async fn handshake(
    s: TcpStream,
    peer: SocketAddr,
    tls: Option<tokio_rustls::TlsAcceptor>,
) -> Option<BoxIo> {
    if let Err(e) = s.set_nodelay(true) {
        tracing::debug!(%peer, "nodelay: {e}");
    }
    let Some(tls) = tls else {
        return Some(Box::new(s));
    };
    match tokio::time::timeout(HELLO_TIMEOUT, tls.accept(s)).await {
        Ok(Ok(t)) => Some(Box::new(t)),
        Ok(Err(e)) => {
            tracing::warn!(%peer, "TLS handshake failed: {e}");
            None
        }
        Err(_) => {
            tracing::warn!(%peer, "TLS handshake timed out");
            None
        }
    }
}

/// What the hello established.
enum Peer {
    Gateway { name: String, site: Arc<Site> },
    Client(Who, Role),
}

/// Why a connection got no further than its hello.
#[derive(Debug)]
enum HelloFailed {
    /// No hello, or not one (not logged as a refusal, no back-off).
    Malformed(String),
    /// A hello the server refuses (logged; the address backs off).
    Refused(String),
}

impl std::fmt::Display for HelloFailed {
    /// The error line answered to the peer.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HelloFailed::Malformed(why) => f.write_str(why),
            HelloFailed::Refused(why) => write!(f, "refused: {why}"),
        }
    }
}

/// Reads and checks the hello.
async fn hello(
    lines: &mut Lines,
    sh: &Arc<Shared>,
    own: &Arc<Site>,
    peer: &SocketAddr,
) -> Result<Peer, HelloFailed> {
    let bad = |why: String| Err(HelloFailed::Malformed(why));
    let line = match tokio::time::timeout(HELLO_TIMEOUT, lines.next()).await {
        Ok(Some(Ok(l))) => l,
        Ok(Some(Err(e))) => return bad(format!("bad hello: {e}")),
        Ok(None) => return bad("no hello".into()),
        Err(_) => return bad(format!("no hello within {} s", HELLO_TIMEOUT.as_secs())),
    };
    let (hello, token, gateway, user) = match serde_json::from_str::<Up>(&line) {
        Ok(Up::Hello {
            hello,
            token,
            gateway,
            user,
        }) => (hello, token, gateway, user),
        Ok(_) => return bad("the first line must be a hello".into()),
        Err(e) => return bad(format!("bad hello: {e}")),
    };
    let refuse = |why: String| {
        sh.refusal(&own.name, &peer.ip().to_string(), "hello", &why);
        Err(HelloFailed::Refused(why))
    };
    match hello {
        Hello::Gateway => {
            let Some(name) = gateway.filter(|g| !g.is_empty()) else {
                return refuse("a gateway hello needs a `gateway` name".into());
            };
            match sh.creds.gateway(&name, &token, &own.name) {
                Some(site) => match sh.site(&site) {
                    Ok(site) => Ok(Peer::Gateway { name, site }),
                    Err(e) => refuse(format!("gateway {name}: {e}")),
                },
                None => refuse(format!("gateway {name}: {UNKNOWN_GATEWAY}")),
            }
        }
        Hello::Client => match sh.authenticate(user.as_deref(), &token).await {
            Some(who) => match who.role_at(&own.name) {
                Some(r) => Ok(Peer::Client(who, r)),
                None => refuse(format!("no role at site {}", own.name)),
            },
            None if user.is_some() => refuse("unknown user or wrong password".into()),
            None if sh.creds.tokens.role(&token) == Some(Role::Gateway) => {
                refuse("the token's role Gateway does not match the hello".into())
            }
            None => refuse("unknown token".into()),
        },
    }
}

async fn connection(stream: BoxIo, peer: SocketAddr, sh: Arc<Shared>, own: Arc<Site>, conn: u64) {
    let (rd, mut wr) = tokio::io::split(stream);
    let mut lines = FramedRead::new(rd, LinesCodec::new_with_max_length(HELLO_LINE));
    let (tx, mut rx) = mpsc::channel::<String>(OUTBOX);
    let write_task = tokio::spawn(async move {
        while let Some(l) = rx.recv().await {
            if wr.write_all(l.as_bytes()).await.is_err() {
                break;
            }
        }
        // the peer may be gone already
        let _ = wr.shutdown().await;
    });
    let who = match hello(&mut lines, &sh, &own, &peer).await {
        Ok(p) => p,
        Err(why) => {
            if let HelloFailed::Refused(_) = why {
                tokio::time::sleep(sh.hello_failed(peer.ip())).await;
            }
            fail(&tx, why.to_string()).await;
            return close(tx, write_task).await;
        }
    };
    sh.hello_succeeded(peer.ip());
    let (role, limit) = match &who {
        Peer::Gateway { .. } => (Role::Gateway, MAX_LINE),
        Peer::Client(_, r) => (*r, CLIENT_LINE),
    };
    // past the hello, the line limit of the role (the buffered bytes carry over)
    *lines.decoder_mut() = LinesCodec::new_with_max_length(limit);
    say(&tx, &Down::Welcome { role }).await;
    match who {
        Peer::Gateway { name, site } => gateway(lines, tx.clone(), &site, name, conn).await,
        Peer::Client(who, role) => {
            let label = who.label(&peer.to_string());
            client(lines, tx.clone(), &sh, &own, role, label).await
        }
    }
    close(tx, write_task).await;
}

/// Queues an error line, the last before the connection closes.
async fn fail(tx: &Outbox, error: String) {
    say(tx, &Down::Error { error }).await;
}

/// The message of a line read, or why it is not one.
fn parse(item: Result<String, tokio_util::codec::LinesCodecError>) -> Result<Up, String> {
    let line = item.map_err(|e| e.to_string())?;
    proto::parse_up(&line).map_err(|e| e.to_string())
}

/// Queues a line (waiting while the queue is full; nothing if the connection is closing).
async fn say(tx: &Outbox, d: &Down) {
    if tx.send(proto::line(d)).await.is_err() {
        tracing::debug!("line not sent: the connection is closing");
    }
}

/// A gateway's lines: readings (acknowledged in order after their commit), pings, results.
async fn gateway(mut lines: Lines, tx: Outbox, site: &Site, name: String, conn: u64) {
    tracing::info!(site = %site.name, gateway = %name, "gateway connected");
    let attach = Job::Attach {
        gateway: name.clone(),
        conn,
        tx: tx.clone(),
    };
    if site.jobs.send(attach).is_err() {
        return;
    }
    // acknowledgements in order, without blocking the reader; past IN_FLIGHT batches waiting
    // for their commit the reader waits, so a gateway queues at most that many jobs
    let (ack_tx, mut ack_rx) = mpsc::channel::<oneshot::Receiver<Acked>>(IN_FLIGHT);
    let acker_out = tx.clone();
    let acker = tokio::spawn(async move {
        while let Some(r) = ack_rx.recv().await {
            let Ok(mark) = r.await else { break };
            for l in ack_lines(mark) {
                if acker_out.send(l).await.is_err() {
                    return;
                }
            }
        }
    });
    while let Some(item) = lines.next().await {
        let msg = match parse(item) {
            Ok(m) => m,
            Err(e) => {
                tracing::warn!(site = %site.name, gateway = %name, "bad line: {e}");
                fail(&tx, format!("bad line: {e}")).await;
                break;
            }
        };
        match gateway_job(&name, msg) {
            Ok((job, commit)) => {
                if site.jobs.send(job).is_err() {
                    break;
                }
                // readings are acknowledged in order, after their commit
                if let Some(rx) = commit
                    && ack_tx.send(rx).await.is_err()
                {
                    break;
                }
            }
            Err(other) => {
                let what = serde_json::to_string(&other).unwrap_or_default();
                tracing::warn!(site = %site.name, gateway = %name, %what, "not a gateway line");
                fail(&tx, format!("a gateway cannot send {what}")).await;
                break;
            }
        }
    }
    tracing::info!(site = %site.name, gateway = %name, "gateway disconnected");
    if site
        .jobs
        .send(Job::Detach {
            gateway: name,
            conn,
        })
        .is_err()
    {
        tracing::debug!(site = %site.name, "detach: the site is stopping");
    }
    drop(ack_tx);
    if acker.await.is_err() {
        tracing::error!(site = %site.name, "the acknowledging task failed");
    }
}

/// A client's lines: watch, status, commands.
async fn client(
    mut lines: Lines,
    tx: Outbox,
    sh: &Shared,
    site: &Arc<Site>,
    role: Role,
    peer: String,
) {
    let (lag_tx, mut lagged) = mpsc::channel::<String>(1);
    let mut watching: Option<tokio::task::JoinHandle<()>> = None;
    loop {
        let item = tokio::select! {
            item = lines.next() => item,
            Some(why) = lagged.recv() => {
                tracing::warn!(site = %site.name, %peer, "watcher dropped: {why}");
                // the queue may be full: the line goes if there is room, the connection anyway
                let _ = tx.try_send(proto::line(&Down::Error { error: why }));
                break;
            }
        };
        let Some(item) = item else { break };
        let msg = match parse(item) {
            Ok(m) => m,
            Err(e) => {
                fail(&tx, format!("bad line: {e}")).await;
                break;
            }
        };
        match msg {
            Up::Watch => {
                if watching.is_none() {
                    watching = Some(tokio::spawn(watch_site(
                        site.out.subscribe(),
                        tx.clone(),
                        lag_tx.clone(),
                    )));
                }
            }
            Up::Status => match site.ask(Job::Status).await {
                Some(events) => say(&tx, &Down::Status { events }).await,
                None => break,
            },
            Up::Command { command } => {
                let d = sh.command(site, role, &peer, command).await;
                say(&tx, &d).await;
            }
            m => {
                let what = serde_json::to_string(&m).unwrap_or_default();
                fail(&tx, format!("a {role:?} connection cannot send {what}")).await;
                break;
            }
        }
    }
    if let Some(w) = watching {
        w.abort();
    }
}

/// Forwards a site's stream to one watcher's queue; tells `lagged` why it stopped when the
/// watcher falls [`OUTBOX`] lines behind (or the site's stream ran past it).
async fn watch_site(
    mut sub: broadcast::Receiver<Arc<Published>>,
    out: Outbox,
    lagged: mpsc::Sender<String>,
) {
    use mpsc::error::TrySendError;
    let why = loop {
        match sub.recv().await {
            // the last place in the queue is kept for the lag notice
            Ok(_) if out.capacity() <= 1 => {
                break format!("lagged: {OUTBOX} lines not read; dropped");
            }
            Ok(m) => match out.try_send(m.line.clone()) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    break format!("lagged: {OUTBOX} lines not read; dropped");
                }
                Err(TrySendError::Closed(_)) => return,
            },
            Err(broadcast::error::RecvError::Lagged(n)) => {
                break format!("lagged: {n} messages missed; dropped");
            }
            Err(broadcast::error::RecvError::Closed) => return,
        }
    };
    // the connection may have ended meanwhile
    let _ = lagged.send(why).await;
}

/// Ends a connection: lets its queued lines go out for at most [`DRAIN`] (a peer that does not
/// read cannot hold the task), then closes it.
async fn close(tx: Outbox, mut write_task: tokio::task::JoinHandle<()>) {
    drop(tx);
    if tokio::time::timeout(DRAIN, &mut write_task).await.is_err() {
        write_task.abort();
    }
}
