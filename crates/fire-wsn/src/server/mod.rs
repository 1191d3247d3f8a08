//! The server (the control unit): one TCP listener for gateways and clients, SQLite storage,
//! detection, supervision, commands.
//!
//! # Design
//! One thread owns the database and the [`Engine`](crate::detect::Engine); connections hand it jobs. It takes every
//! job waiting, runs them in one transaction (group commit) and only after the commit answers:
//! a gateway's batch is acknowledged ([`Down::Ack`](crate::proto::Down::Ack)) once it is on disk, events and readings go
//! out to watchers once stored. A gateway that loses its connection resends everything not
//! acknowledged; the readings table's key (gateway, sequence number) stores each reading once.
//!
//! Each gateway has its own identity ([`GatewayIdentity`]: name, site, secret, nodes); client
//! tokens decide roles: viewers read, operators also command. Refused hellos and commands are
//! logged (hellos batched, per peer, so a flood of wrong secrets costs no row per attempt) and
//! a peer that keeps failing is made to wait. A malformed or over-long line ends its
//! connection only; before the hello, a line may hold at most [`HELLO_LINE`] bytes.
//!
//! # Rooms
//! `hub` (sites, caps, back-off, what the front ends share; no transport), `jobs` (what the
//! front ends and a site's database thread exchange), `writer` (that thread), `config`,
//! `users` (people and sessions); the front ends `tcp`, [`web`] (the dashboard) and `broker`
//! (MQTT), which depend only on the hub and the jobs.
//!
//! # Sites
//! One server can watch many sites (buildings). Each site has its own database, detection
//! engine and database thread, so sites share nothing but the process: node addresses repeat
//! from site to site, and a slow or broken site does not hold up the others. The TCP listener
//! serves the server's own site ([`ServerConfig::site`]) to clients, and each gateway's site
//! to it; other sites must be configured ([`ServerConfig::sites`]) and are opened on their
//! first message, their databases beside the own site's (`fire.db` → `fire-<site>.db`). A
//! site that is not configured is never opened. The web dashboard ([`web`]) shows any
//! of them.
use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::sync::Arc;

use tokio::net::TcpListener;
use tokio::sync::watch;

use crate::Error;

#[cfg(feature = "mqtt")]
mod broker;
mod config;
mod hub;
mod jobs;
mod tcp;
mod users;
#[cfg(feature = "web")]
pub mod web;
mod writer;

pub use config::{
    FileConfig, GatewayIdentity, PlanNode, ServerConfig, SiteEntry, Tokens, valid_site,
};
use hub::Shared;
pub use hub::{CONNECTIONS, CONNECTIONS_PER_PEER};
use jobs::Job;
pub use tcp::{HELLO_LINE, HELLO_TIMEOUT, IN_FLIGHT};
pub use users::{SESSION_IDLE, SESSION_TTL, SiteRole, User, hash_password};
pub use writer::{HISTORY_POINTS, HISTORY_STEP_S};

use config::Credentials;
use core_math::validate::ParamGuard;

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

impl ParamGuard for ServerConfig {
    type Checked = CheckedServer;
    type Error = Error;
    /// Everything that can be checked before a socket or a database is opened: the command
    /// timeout, the site names, TLS (certificate and key read and parsed) or plaintext, the
    /// tokens and gateway identities (secrets resolved from the file or the environment), the
    /// users, the detection engine's settings.
    fn check(self) -> Result<CheckedServer, Error> {
        let cfg = self;
        if !(cfg.command_timeout_s.is_finite() && cfg.command_timeout_s > 0.0) {
            return Err(Error::InvalidParameter {
                name: "command_timeout_s".into(),
                value: cfg.command_timeout_s,
                reason: "must be finite and > 0",
            });
        }
        let mut allowed: BTreeSet<String> = cfg.sites.iter().cloned().collect();
        allowed.insert(cfg.site.clone());
        if let Some(bad) = allowed.iter().find(|s| !valid_site(s)) {
            return Err(Error::InvalidName {
                what: "site",
                name: bad.clone(),
                rule: crate::NAME_RULE,
            });
        }
        let tls = match (&cfg.tls, cfg.plaintext) {
            (Some(files), false) => Some(crate::tls::acceptor(files)?),
            (None, true) => None,
            (Some(_), true) => {
                return Err(Error::Inconsistent(
                    "TLS files and plaintext both given: choose one",
                ));
            }
            (None, false) => {
                return Err(Error::Inconsistent(
                    "no TLS certificate: give tls_cert and tls_key, or plaintext = true for a \
                     trusted network",
                ));
            }
        };
        let creds = Credentials::new(cfg.tokens.clone(), &cfg.gateways, &cfg.site, &allowed)?;
        cfg.engine.clone().validated()?;
        #[cfg(not(feature = "web"))]
        if let Some(h) = &cfg.http {
            return Err(Error::Unsupported {
                what: format!("a dashboard on {h}"),
                feature: "web",
            });
        }
        let users = users::Users::new(&cfg.users, &allowed)?;
        Ok(CheckedServer {
            cfg,
            tls,
            creds,
            users,
            allowed,
        })
    }
}

/// A [`ServerConfig`] that passed [`ParamGuard::check`] (only it makes one): what
/// [`Server::start_checked`] runs. `fire-wsn server --check` stops here.
pub struct CheckedServer {
    cfg: ServerConfig,
    tls: Option<tokio_rustls::TlsAcceptor>,
    creds: Credentials,
    users: users::Users,
    allowed: BTreeSet<String>,
}

impl CheckedServer {
    /// The configuration.
    pub fn config(&self) -> &ServerConfig {
        &self.cfg
    }
}

impl std::fmt::Debug for CheckedServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CheckedServer")
            .field("site", &self.cfg.site)
            .field("sites", &self.allowed)
            .finish_non_exhaustive()
    }
}

impl Server {
    /// Checks `cfg` ([`ParamGuard::check`]), opens the own site's database, restores open
    /// events, binds (TCP, and HTTP and MQTT if configured) and starts serving.
    pub async fn start(cfg: ServerConfig) -> Result<Server, Error> {
        Self::start_checked(cfg.check()?).await
    }

    /// [`Server::start`] for a configuration already checked.
    pub async fn start_checked(checked: CheckedServer) -> Result<Server, Error> {
        let CheckedServer {
            cfg,
            tls,
            creds,
            users,
            allowed,
        } = checked;
        let shared = Arc::new(Shared::new(&cfg, creds, users, allowed));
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
                if let Err(s) = shared.stop_all() {
                    tracing::error!("stopping after a failed start: {s}");
                }
                return Err(e);
            }
        };
        if shared.creds.tokens.gateway.is_some() {
            tracing::warn!(
                "a shared gateway token is configured: any gateway that has it may use any \
                 name without an identity of its own; give each gateway a [[gateway]] identity"
            );
        }
        tracing::info!(
            %addr,
            site = %cfg.site,
            sites = ?shared.allowed,
            gateways = cfg.gateways.len(),
            http = ?http.as_ref().map(|(_, a)| *a),
            "server started"
        );
        let (stop, stopped) = watch::channel(false);
        let clock = cfg.clock;
        let ticking = shared.clone();
        let mut stopped2 = stopped.clone();
        tokio::spawn(async move {
            loop {
                tokio::select! {
                    _ = clock.sleep(1.0) => {
                        for s in ticking.all() {
                            if s.jobs.send(Job::Tick).is_err() {
                                tracing::error!(site = %s.name, "tick not sent: database thread gone");
                            }
                        }
                        ticking.flush_refusals();
                    }
                    _ = stopped2.changed() => break,
                }
            }
        });
        if tls.is_none() {
            tracing::warn!(%addr, "plain TCP: secrets and commands cross the network in the clear");
        }
        tokio::spawn(tcp::serve(
            listener,
            tls.clone(),
            shared.clone(),
            own,
            stopped.clone(),
        ));
        let http_addr = http.as_ref().map(|(_, a)| *a);
        #[cfg(feature = "web")]
        if let Some((l, _)) = http {
            tokio::spawn(web::serve(l, tls, shared.clone(), stopped.clone()));
        }
        #[cfg(feature = "mqtt")]
        if let Some(m) = &cfg.mqtt {
            tracing::info!(broker = %m.broker, "sites from the MQTT broker");
            broker::serve(m.clone(), shared.clone(), stopped.clone())?;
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
        // the receivers are the server's own tasks: none gone means none to tell
        let _ = self.stop.send(true);
        self.shared.flush_refusals();
        let sh = self.shared.clone();
        tokio::task::spawn_blocking(move || sh.stop_all())
            .await
            .map_err(|_| Error::Panicked("shutdown task"))?
    }
}
