//! The messages between the front ends and a site's database thread: jobs in, committed
//! outcomes and published lines out. Imports no other part of the server.
use tokio::sync::{mpsc, oneshot};

use crate::detect::Event;
use crate::proto::{self, Command, Down, Reading, Role, Snapshot, Up};

/// Lines queued to one connection (or one gateway's MQTT topic) at most; a watcher that falls
/// this far behind is told it lagged and dropped, so a peer that stops reading costs a bounded
/// amount of memory.
pub(crate) const OUTBOX: usize = 1024;

/// The queue of lines to one connection.
pub(crate) type Outbox = mpsc::Sender<String>;

/// A committed batch of a gateway: its contiguous mark in its journal epoch (every reading up
/// to it is stored) and whether readings above it are missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Acked {
    pub(crate) epoch: u64,
    pub(crate) seq: u64,
    pub(crate) gap: bool,
}

/// The lines that answer a committed batch: the ack of the contiguous mark, and a resend
/// request if readings are missing above it (lost on the way, e.g. by a broker).
pub(crate) fn ack_lines(a: Acked) -> impl Iterator<Item = String> {
    let (seq, epoch) = (a.seq, a.epoch);
    let resend = a
        .gap
        .then(|| proto::line(&Down::Resend { after: seq, epoch }));
    std::iter::once(proto::line(&Down::Ack { seq, epoch })).chain(resend)
}

/// The job of a gateway's line and, for readings, the receiver of their commit (one mapping
/// for every transport); a line a gateway may not send comes back as `Err`.
pub(crate) fn gateway_job(
    gateway: &str,
    up: Up,
) -> Result<(Job, Option<oneshot::Receiver<Acked>>), Up> {
    match up {
        Up::Readings { readings, epoch } => {
            let (reply, commit) = oneshot::channel();
            let gateway = gateway.to_string();
            let job = Job::Readings {
                gateway,
                epoch,
                readings,
                reply,
            };
            Ok((job, Some(commit)))
        }
        Up::Ping => Ok((Job::Ping(gateway.to_string()), None)),
        Up::CommandResult { id, ok, detail } => {
            let gateway = gateway.to_string();
            Ok((
                Job::Result {
                    gateway,
                    id,
                    ok,
                    detail,
                },
                None,
            ))
        }
        other => Err(other),
    }
}

/// What a site's database thread does, in arrival order.
pub(crate) enum Job {
    Readings {
        gateway: String,
        epoch: u64,
        readings: Vec<Reading>,
        /// Answered once the batch is committed; dropped unanswered if it is not (nothing is
        /// acknowledged then, and the gateway sends the readings again).
        reply: oneshot::Sender<Acked>,
    },
    Ping(String),
    Attach {
        gateway: String,
        conn: u64,
        tx: Outbox,
    },
    Detach {
        gateway: String,
        conn: u64,
    },
    Result {
        gateway: String,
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
    #[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
    Snapshot {
        operator: bool,
        reply: oneshot::Sender<Snapshot>,
    },
    #[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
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
    #[cfg_attr(not(feature = "mqtt"), allow(dead_code))] // read by the MQTT subscriber
    pub(crate) down: Down,
}
