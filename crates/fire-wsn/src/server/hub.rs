//! What every front end (TCP, HTTP, MQTT) shares: the sites, their job queues and live
//! streams, and the mapping of a gateway's lines to jobs. Imports no transport.
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc as smpsc;
use std::time::{Duration, Instant};

use tokio::sync::{broadcast, oneshot};

use super::config::{Credentials, PlanNode, ServerConfig};
use super::jobs::{Job, Published};
use super::users::{Sessions, Users, Who};
use super::writer::Writer;
use crate::Error;
use crate::clock::Clock;
use crate::detect::EngineConfig;
use crate::proto::{Command, Down, Role};
use crate::store::Faults;
use crate::sync::lock;

/// One site: its database thread's job queue and its live stream (lines of [`Down`]).
pub(crate) struct Site {
    pub(crate) name: String,
    pub(crate) jobs: smpsc::Sender<Job>,
    pub(crate) out: broadcast::Sender<Arc<Published>>,
    writer: std::sync::Mutex<Option<std::thread::JoinHandle<Result<(), Error>>>>,
    /// Tells the database thread the server is stopping.
    stopping: Arc<std::sync::atomic::AtomicBool>,
}

impl Site {
    /// Sends a job that answers on a oneshot; `None` if the site is stopping.
    pub(crate) async fn ask<T>(&self, job: impl FnOnce(oneshot::Sender<T>) -> Job) -> Option<T> {
        let (tx, rx) = oneshot::channel();
        self.jobs.send(job(tx)).ok()?;
        rx.await.ok()
    }
}

/// Connections open at once, in all.
pub const CONNECTIONS: usize = 1024;
/// Connections open at once from one address.
pub const CONNECTIONS_PER_PEER: usize = 64;
/// Refusals waiting to be logged, by (site, peer address, what, why): their count.
type Refusals = BTreeMap<(String, String, String, String), u64>;
/// Distinct refusals kept between two flushes; past it they are counted under one key.
const REFUSALS: usize = 4096;
/// Addresses whose failed hellos are remembered; past it the oldest are forgotten.
const FAILURES: usize = 16_384;
/// A failure older than this no longer counts towards the back-off.
const FAILURE_MEMORY: Duration = Duration::from_secs(60);
/// The back-off of an address's first failed hello; it doubles with each failure.
const BACKOFF_FIRST: Duration = Duration::from_millis(100);
/// The longest back-off.
const BACKOFF_MAX: Duration = Duration::from_secs(5);

/// Password checks at once.
const VERIFYING: usize = 2;

/// What every listener (TCP, HTTP, MQTT) shares.
pub(crate) struct Shared {
    pub(crate) creds: Credentials,
    pub(crate) users: Users,
    #[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
    pub(crate) sessions: Sessions,
    /// Password checks running at once (each costs tens of milliseconds of a core).
    verifying: tokio::sync::Semaphore,
    pub(crate) connections: Arc<Connections>,
    refusals: std::sync::Mutex<Refusals>,
    failures: std::sync::Mutex<HashMap<IpAddr, (u32, Instant)>>,
    pub(crate) timeout_s: f64,
    pub(crate) own_site: String,
    sites: std::sync::Mutex<BTreeMap<String, Arc<Site>>>,
    /// The sites that may be opened: the own site and those configured.
    pub(crate) allowed: BTreeSet<String>,
    pub(crate) engine: EngineConfig,
    pub(crate) clock: Clock,
    pub(crate) db: PathBuf,
    pub(crate) plan: Vec<PlanNode>,
    pub(crate) faults: Faults,
    /// Whether the dashboard is served over TLS (its cookie is then `Secure`).
    #[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
    pub(crate) https: bool,
}

impl Shared {
    pub(crate) fn new(
        cfg: &ServerConfig,
        creds: Credentials,
        users: Users,
        allowed: BTreeSet<String>,
    ) -> Self {
        Self {
            creds,
            users,
            sessions: Sessions::default(),
            verifying: tokio::sync::Semaphore::new(VERIFYING),
            connections: Arc::default(),
            refusals: Default::default(),
            failures: Default::default(),
            timeout_s: cfg.command_timeout_s,
            own_site: cfg.site.clone(),
            sites: Default::default(),
            allowed,
            engine: cfg.engine.clone(),
            clock: cfg.clock,
            db: cfg.db.clone(),
            plan: cfg.plan.clone(),
            faults: cfg.faults.clone(),
            https: cfg.tls.is_some(),
        }
    }

    /// Who `user` is, if `password` is theirs; a role token when `user` is `None` and
    /// `password` is one. Password checks run off the async threads, [`VERIFYING`] at a time.
    pub(crate) async fn authenticate(
        self: &Arc<Self>,
        user: Option<&str>,
        password: &str,
    ) -> Option<Who> {
        let Some(user) = user else {
            return self.creds.client(password);
        };
        let _permit = self.verifying.acquire().await.ok()?;
        let (sh, user, password) = (self.clone(), user.to_string(), password.to_string());
        tokio::task::spawn_blocking(move || sh.users.authenticate(&user, &password))
            .await
            .ok()
            .flatten()
    }

    /// Notes a refused hello, login or publication of `peer` on `site`, to be logged with the next flush
    /// ([`Shared::flush_refusals`], once a second): one row per (peer, what, why) and second,
    /// however many attempts.
    pub(crate) fn refusal(&self, site: &str, peer: &str, what: &str, why: &str) {
        tracing::warn!(%site, peer, what, why, "refused");
        let mut r = lock(&self.refusals);
        let mut key = (
            site.to_string(),
            peer.to_string(),
            what.to_string(),
            why.to_string(),
        );
        if r.len() >= REFUSALS && !r.contains_key(&key) {
            key = (
                site.to_string(),
                "many".into(),
                what.into(),
                "over the refusal log's cap".into(),
            );
        }
        *r.entry(key).or_insert(0) += 1;
    }

    /// Logs the refusals noted since the last flush, one job per (site, peer, what, why).
    pub(crate) fn flush_refusals(&self) {
        let batch = std::mem::take(&mut *lock(&self.refusals));
        for ((site, peer, what, why), n) in batch {
            let Some(s) = self.existing(&site) else {
                continue;
            };
            let what = if n == 1 {
                what
            } else {
                format!("{what} ×{n}")
            };
            if s.jobs.send(Job::Refused { peer, what, why }).is_err() {
                tracing::error!(%site, "refusal not logged: the site is stopping");
            }
        }
    }

    /// Counts a failed hello of `ip`; how long to wait before answering it (doubling with
    /// the address's failures in the last minute, at most [`BACKOFF_MAX`]).
    pub(crate) fn hello_failed(&self, ip: IpAddr) -> Duration {
        let now = Instant::now();
        let mut f = lock(&self.failures);
        if f.len() >= FAILURES {
            f.retain(|_, (_, at)| now.duration_since(*at) < FAILURE_MEMORY);
            if f.len() >= FAILURES {
                f.clear();
            }
        }
        let e = f.entry(ip).or_insert((0, now));
        if now.duration_since(e.1) >= FAILURE_MEMORY {
            e.0 = 0;
        }
        e.0 = e.0.saturating_add(1);
        e.1 = now;
        BACKOFF_FIRST
            .saturating_mul(1 << (e.0 - 1).min(16))
            .min(BACKOFF_MAX)
    }

    /// Forgets the failures of `ip` after a good hello.
    pub(crate) fn hello_succeeded(&self, ip: IpAddr) {
        lock(&self.failures).remove(&ip);
    }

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

    /// The site called `name`, opened (database, events restored, thread started) on first use;
    /// refused unless it is the own site or a configured one.
    pub(crate) fn site(&self, name: &str) -> Result<Arc<Site>, Error> {
        let mut sites = lock(&self.sites);
        if let Some(s) = sites.get(name) {
            return Ok(s.clone());
        }
        // `Server::start` validated every allowed name
        if !self.allowed.contains(name) {
            return Err(Error::Unknown {
                what: "configured site",
                name: name.to_string(),
                by: "a gateway or client".into(),
            });
        }
        let plan = self
            .plan
            .iter()
            .filter(|p| p.site.as_deref().unwrap_or(&self.own_site) == name)
            .cloned()
            .collect();
        let db = self.db_of(name);
        let (writer, store, out) = Writer::open(
            name,
            self.engine.clone(),
            self.clock,
            &db,
            plan,
            self.creds.clone(),
            self.faults.clone(),
        )?;
        let (jobs, rx) = smpsc::channel();
        let stopping = writer.stop_flag();
        let writer = std::thread::Builder::new()
            .name(format!("fire-wsn-db-{name}"))
            .spawn(move || writer.run(store, rx))
            .map_err(Error::io("database thread"))?;
        let site = Arc::new(Site {
            name: name.to_string(),
            jobs,
            out,
            writer: std::sync::Mutex::new(Some(writer)),
            stopping,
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
    #[cfg_attr(not(feature = "mqtt"), allow(dead_code))] // read by the MQTT subscriber
    pub(crate) fn refused(&self, site: &Site, peer: &str, what: String, why: String) {
        tracing::warn!(site = %site.name, %peer, %what, %why, "refused");
        let job = Job::Refused {
            peer: peer.to_string(),
            what,
            why,
        };
        if site.jobs.send(job).is_err() {
            tracing::error!(site = %site.name, "refusal not logged: the site is stopping");
        }
    }

    /// Stops every site's thread after its transaction and waits for them.
    pub(crate) fn stop_all(&self) -> Result<(), Error> {
        let sites = std::mem::take(&mut *lock(&self.sites));
        for s in sites.values() {
            s.stopping.store(true, std::sync::atomic::Ordering::SeqCst);
            if s.jobs.send(Job::Stop).is_err() {
                tracing::error!(site = %s.name, "database thread already gone");
            }
        }
        let mut res = Ok(());
        for s in sites.values() {
            if let Some(w) = lock(&s.writer).take() {
                match w.join() {
                    Ok(Ok(())) => {}
                    Ok(Err(e)) => res = Err(e),
                    Err(_) => res = Err(Error::Panicked("database thread")),
                }
            }
        }
        res
    }
}

/// How many TCP connections each address has open.
#[derive(Default)]
pub(crate) struct Connections {
    open: std::sync::Mutex<std::collections::HashMap<IpAddr, usize>>,
}

/// A connection's place within the caps; given back when dropped.
pub(crate) struct Slot {
    ip: IpAddr,
    of: Arc<Connections>,
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut open = lock(&self.of.open);
        if let Some(n) = open.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.ip);
            }
        }
    }
}

impl Connections {
    /// Counts a connection from `ip`, or `None` over either cap.
    pub(crate) fn admit(self: &Arc<Self>, ip: IpAddr) -> Option<Slot> {
        let mut open = lock(&self.open);
        let total: usize = open.values().sum();
        let mine = open.get(&ip).copied().unwrap_or(0);
        if total >= CONNECTIONS || mine >= CONNECTIONS_PER_PEER {
            return None;
        }
        *open.entry(ip).or_insert(0) += 1;
        Some(Slot {
            ip,
            of: self.clone(),
        })
    }
}
