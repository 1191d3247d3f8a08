//! Many sites through an MQTT broker (Mosquitto on one machine, a clustered broker beyond it):
//! gateways publish, one server subscribes.
//!
//! # Topics
//! | topic | from → to | QoS, retained | payload |
//! |---|---|---|---|
//! | `site/<site>/gateway/<gw>/up` | gateway → server | 1 | one [`Up`](crate::proto::Up) line: readings, ping, command result |
//! | `site/<site>/gateway/<gw>/down` | server → gateway | 1 | one [`Down`] line: ack, command |
//! | `site/<site>/gateway/<gw>/status` | gateway → all | 1, retained | `online`; `offline` (also the last will) |
//! | `site/<site>/node/<addr>/reading` | server → all | 0, retained | the node's latest [`Reading`](crate::proto::Reading) |
//! | `site/<site>/events` | server → all | 1 | each new or changed [`Event`](crate::detect::Event) |
//!
//! # Guarantee
//! The same as over TCP: a reading leaves the gateway's spool only when the server's `ack` for
//! it arrives on `down`, and the server sends that ack only after the reading is committed.
//! Both sides keep persistent sessions (`clean_session = false`) and the server acknowledges a
//! broker's PUBLISH only after the commit (manual acks, in arrival order), so a broker that
//! keeps its sessions redelivers; and whatever a broker loses (a restart without persistence),
//! the gateway replays from its last ack on every new connection. Replays are stored once
//! (key gateway + sequence number).
//!
//! Who may publish where is the broker's business: give each gateway its own user and an ACL
//! that lets it write only `site/<its site>/gateway/<its name>/#` (see `docs/fire-wsn.md`).
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;

use rumqttc::{AsyncClient, Event, LastWill, MqttOptions, Packet, Publish, QoS};
use tokio::sync::{mpsc, oneshot, watch};

use crate::Error;
use crate::proto::{self, Down, MAX_LINE};
use crate::server::{
    Committed, Job, OUTBOX, Published, Shared, ack_lines, gateway_job, valid_site,
};

/// How to reach the broker.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MqttConfig {
    /// `host:port` (Mosquitto's default port is 1883).
    pub broker: String,
    /// The MQTT client id (unique per broker; the session is kept under it).
    pub client_id: String,
    /// User name and password, if the broker wants them.
    pub credentials: Option<(String, String)>,
    /// Keep-alive, seconds (default 5: a dead gateway is `offline` within 1.5× that).
    pub keep_alive_s: u64,
    /// TLS to the broker, verified against this CA certificate (PEM); needs the `mqtt-tls`
    /// feature (default: plain TCP).
    pub ca: Option<std::path::PathBuf>,
}

impl MqttConfig {
    /// A broker address and a client id, no credentials, 5 s keep-alive.
    pub fn new(broker: impl Into<String>, client_id: impl Into<String>) -> Self {
        Self {
            broker: broker.into(),
            client_id: client_id.into(),
            credentials: None,
            keep_alive_s: 5,
            ca: None,
        }
    }

    fn options(&self) -> Result<MqttOptions, Error> {
        let bad = || Error::Config(format!("MQTT broker `{}`: expected HOST:PORT", self.broker));
        let (host, port) = self.broker.rsplit_once(':').ok_or_else(bad)?;
        let port: u16 = port.parse().map_err(|_| bad())?;
        if host.is_empty() || self.client_id.is_empty() {
            return Err(bad());
        }
        let mut o = MqttOptions::new(&self.client_id, host, port);
        o.set_keep_alive(Duration::from_secs(self.keep_alive_s.max(1)));
        o.set_clean_session(false);
        o.set_max_packet_size(MAX_LINE + 1024, MAX_LINE + 1024);
        o.set_inflight(100);
        if let Some((u, p)) = &self.credentials {
            o.set_credentials(u, p);
        }
        if let Some(ca) = &self.ca {
            tls(&mut o, ca)?;
        }
        Ok(o)
    }

    /// A client and its event loop, with Nagle's algorithm off: small messages (acks, alarms)
    /// go out at once instead of waiting for the peer's delayed ACK (measured alarm latency
    /// through Mosquitto, p50: 88 ms with Nagle, 1.2 ms without).
    fn client(&self, opts: MqttOptions, cap: usize) -> (AsyncClient, rumqttc::EventLoop) {
        let (c, mut el) = AsyncClient::new(opts, cap);
        let mut n = rumqttc::NetworkOptions::new();
        n.set_tcp_nodelay(true);
        el.set_network_options(n);
        (c, el)
    }
}

/// TLS to the broker, its certificate checked against `ca` (PEM) and the broker's host name.
#[cfg(feature = "mqtt-tls")]
fn tls(o: &mut MqttOptions, ca: &std::path::Path) -> Result<(), Error> {
    let pem =
        std::fs::read(ca).map_err(Error::io(format!("MQTT CA certificate {}", ca.display())))?;
    // one process-wide crypto provider; a second install (another client) is a no-op. ring
    // rather than aws-lc-rs (which rustls 0.23.48 prefers for its post-quantum key exchange):
    // a much lighter build, and brokers such as Mosquitto 2.0 negotiate X25519 anyway
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
    o.set_transport(rumqttc::Transport::tls_with_config(
        rumqttc::TlsConfiguration::Simple {
            ca: pem,
            alpn: None,
            client_auth: None,
        },
    ));
    Ok(())
}

#[cfg(not(feature = "mqtt-tls"))]
fn tls(_: &mut MqttOptions, ca: &std::path::Path) -> Result<(), Error> {
    Err(Error::Config(format!(
        "MQTT over TLS (CA {}): this build has no TLS (feature `mqtt-tls`)",
        ca.display()
    )))
}

/// `site/<site>/gateway/<gw>/<leaf>`.
pub fn gateway_topic(site: &str, gateway: &str, leaf: &str) -> String {
    format!("site/{site}/gateway/{gateway}/{leaf}")
}

/// `site/<site>/node/<addr>/reading`.
pub fn node_topic(site: &str, node: u16) -> String {
    format!("site/{site}/node/{node}/reading")
}

/// `site/<site>/events`.
pub fn events_topic(site: &str) -> String {
    format!("site/{site}/events")
}

/// (site, gateway, leaf) of a gateway topic.
fn parse_topic(t: &str) -> Option<(&str, &str, &str)> {
    let mut p = t.split('/');
    match (p.next(), p.next(), p.next(), p.next(), p.next(), p.next()) {
        (Some("site"), Some(s), Some("gateway"), Some(g), Some(leaf), None) => Some((s, g, leaf)),
        _ => None,
    }
}

/// One broker message waiting for its commit before the server acknowledges it.
type Waiting = (Option<oneshot::Receiver<Committed>>, Publish, String);

/// The server's side: subscribes to every site's gateways, feeds each site's database
/// thread, acknowledges after commits, relays readings and events.
pub(crate) fn serve(
    cfg: MqttConfig,
    sh: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) -> Result<(), Error> {
    let mut opts = cfg.options()?;
    opts.set_manual_acks(true);
    let (client, mut el) = cfg.client(opts, 4096);
    // acknowledgements in arrival order, each after its commit
    let (wait_tx, mut wait_rx) = mpsc::unbounded_channel::<Waiting>();
    let acker = client.clone();
    tokio::spawn(async move {
        while let Some((commit, p, down)) = wait_rx.recv().await {
            if let Some(rx) = commit {
                match rx.await {
                    Ok(Ok(mark)) => {
                        for l in ack_lines(mark) {
                            let _ = acker.publish(&down, QoS::AtLeastOnce, false, l).await;
                        }
                    }
                    // not committed: no acknowledgement; the broker redelivers on reconnect
                    // and the gateway replays
                    _ => continue,
                }
            }
            let _ = acker.ack(&p).await;
        }
    });
    tokio::spawn(async move {
        let mut attached: HashMap<(String, String), u64> = HashMap::new();
        let mut relayed: std::collections::HashSet<String> = Default::default();
        let mut conn = 0u64;
        loop {
            let ev = tokio::select! {
                ev = el.poll() => ev,
                _ = stop.changed() => break,
            };
            let p = match ev {
                Ok(Event::Incoming(Packet::ConnAck(_))) => {
                    for leaf in ["up", "status"] {
                        let _ =
                            client.try_subscribe(gateway_topic("+", "+", leaf), QoS::AtLeastOnce);
                    }
                    continue;
                }
                Ok(Event::Incoming(Packet::Publish(p))) => p,
                Ok(_) => continue,
                Err(_) => {
                    tokio::time::sleep(Duration::from_millis(200)).await;
                    continue;
                }
            };
            let Some((s, g, leaf)) = parse_topic(&p.topic) else {
                let _ = wait_tx.send((None, p, String::new()));
                continue;
            };
            let (s, g, leaf) = (s.to_string(), g.to_string(), leaf.to_string());
            let site = match sh.site(&s) {
                Ok(site) if valid_site(&g) && sh.creds.broker_gateway(&s, &g) => site,
                other => {
                    // not a configured site or gateway: nothing opened, nothing stored
                    let why = match other {
                        Err(e) => e.to_string(),
                        Ok(_) => format!("gateway `{g}` is not configured at site `{s}`"),
                    };
                    tracing::warn!(topic = %p.topic, "broker message refused: {why}");
                    sh.refusal(&sh.own_site, &format!("mqtt {s}/{g}"), "publish", &why);
                    if wait_tx.send((None, p, String::new())).is_err() {
                        break;
                    }
                    continue;
                }
            };
            if relayed.insert(s.clone()) {
                tokio::spawn(relay(client.clone(), s.clone(), site.out.subscribe()));
            }
            let down = gateway_topic(&s, &g, "down");
            let key = (s.clone(), g.clone());
            let online = leaf == "up" || p.payload.as_ref() == b"online";
            if online && !attached.contains_key(&key) {
                conn += 1;
                attached.insert(key.clone(), conn);
                let (tx, mut rx) = mpsc::channel::<String>(OUTBOX);
                let _ = site.jobs.send(Job::Attach {
                    gateway: g.clone(),
                    conn,
                    tx,
                });
                let pc = client.clone();
                let topic = down.clone();
                tokio::spawn(async move {
                    while let Some(l) = rx.recv().await {
                        let _ = pc.publish(&topic, QoS::AtLeastOnce, false, l).await;
                    }
                });
            } else if !online && let Some(c) = attached.remove(&key) {
                let _ = site.jobs.send(Job::Detach {
                    gateway: g.clone(),
                    conn: c,
                });
            }
            let mut commit = None;
            if leaf == "up" {
                let up = std::str::from_utf8(&p.payload)
                    .ok()
                    .and_then(|l| proto::parse_up(l).ok());
                match up.map(|u| gateway_job(&g, u)) {
                    Some(Ok((job, c))) => {
                        let _ = site.jobs.send(job);
                        commit = c;
                    }
                    other => sh.refused(
                        &site,
                        &format!("mqtt {s}/{g}"),
                        format!("{:?}", other.and_then(Result::err)),
                        "not a gateway message".into(),
                    ),
                }
            }
            let _ = wait_tx.send((commit, p, down));
        }
        let _ = client.disconnect().await;
    });
    Ok(())
}

/// Publishes a site's readings (retained, latest per node) and events.
async fn relay(
    client: AsyncClient,
    site: String,
    mut out: tokio::sync::broadcast::Receiver<Arc<Published>>,
) {
    use tokio::sync::broadcast::error::RecvError;
    loop {
        let m = match out.recv().await {
            Ok(m) => m,
            Err(RecvError::Lagged(_)) => continue,
            Err(RecvError::Closed) => return,
        };
        match &m.down {
            Down::Reading { reading, .. } => {
                let body = serde_json::to_string(reading).unwrap_or_default();
                let t = node_topic(&site, reading.record.node);
                let _ = client.publish(t, QoS::AtMostOnce, true, body).await;
            }
            Down::Event { event } => {
                let body = serde_json::to_string(event).unwrap_or_default();
                let _ = client
                    .publish(events_topic(&site), QoS::AtLeastOnce, false, body)
                    .await;
            }
            _ => {}
        }
    }
}

/// The gateway's side: each broker connection is one session (lines out on `up`, lines in
/// from `down`), as a TCP connection is.
pub(crate) struct Uplink {
    client: AsyncClient,
    up: String,
    sessions: mpsc::Receiver<mpsc::UnboundedReceiver<String>>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Uplink {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl Uplink {
    /// Starts the client of gateway `gateway` at `site` (names as [`valid_site`] wants).
    pub(crate) fn start(cfg: &MqttConfig, site: &str, gateway: &str) -> Result<Uplink, Error> {
        for n in [site, gateway] {
            if !valid_site(n) {
                return Err(Error::Config(format!(
                    "`{n}`: MQTT site and gateway names are 1-64 of A-Z a-z 0-9 _ -"
                )));
            }
        }
        let mut opts = cfg.options()?;
        let status = gateway_topic(site, gateway, "status");
        opts.set_last_will(LastWill::new(&status, "offline", QoS::AtLeastOnce, true));
        let (client, mut el) = cfg.client(opts, 1024);
        let down = gateway_topic(site, gateway, "down");
        let (ses_tx, sessions) = mpsc::channel(4);
        let c = client.clone();
        let task = tokio::spawn(async move {
            let mut current: Option<mpsc::UnboundedSender<String>> = None;
            let mut backoff = Duration::from_millis(50);
            loop {
                match el.poll().await {
                    Ok(Event::Incoming(Packet::ConnAck(_))) => {
                        backoff = Duration::from_millis(50);
                        let _ = c.try_subscribe(&down, QoS::AtLeastOnce);
                        let _ = c.try_publish(&status, QoS::AtLeastOnce, true, "online");
                        let (tx, rx) = mpsc::unbounded_channel();
                        current = Some(tx);
                        if ses_tx.send(rx).await.is_err() {
                            return;
                        }
                    }
                    Ok(Event::Incoming(Packet::Publish(p))) if p.topic == down => {
                        if let (Some(tx), Ok(l)) = (&current, String::from_utf8(p.payload.to_vec()))
                        {
                            let _ = tx.send(l);
                        }
                    }
                    Ok(_) => {}
                    Err(_) => {
                        current = None; // ends the session
                        tokio::time::sleep(backoff).await;
                        backoff = (backoff * 2).min(Duration::from_secs(2));
                    }
                }
            }
        });
        Ok(Uplink {
            client,
            up: gateway_topic(site, gateway, "up"),
            sessions,
            task,
        })
    }

    /// The next broker connection: a sender of lines to publish and the lines received; the
    /// receiver ends when the connection does.
    pub(crate) async fn session(
        &mut self,
    ) -> Option<(
        mpsc::UnboundedSender<String>,
        mpsc::UnboundedReceiver<String>,
    )> {
        let inbound = self.sessions.recv().await?;
        let (tx, mut rx) = mpsc::unbounded_channel::<String>();
        let (c, up) = (self.client.clone(), self.up.clone());
        tokio::spawn(async move {
            while let Some(l) = rx.recv().await {
                if c.publish(&up, QoS::AtLeastOnce, false, l).await.is_err() {
                    break;
                }
            }
        });
        Some((tx, inbound))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_round_trip_and_bad_ones_are_not_gateway_topics() {
        let t = gateway_topic("lhasa", "gw1", "up");
        assert_eq!(t, "site/lhasa/gateway/gw1/up");
        assert_eq!(parse_topic(&t), Some(("lhasa", "gw1", "up")));
        assert_eq!(parse_topic("site/a/node/3/reading"), None);
        assert_eq!(parse_topic("site/a/gateway/g/up/extra"), None);
        assert!(MqttConfig::new("localhost", "x").options().is_err());
        assert!(MqttConfig::new("localhost:99999", "x").options().is_err());
        assert!(MqttConfig::new("localhost:1883", "x").options().is_ok());
    }
}
