//! The broker's address, options and TLS; the topics.
use std::time::Duration;

use rumqttc::{AsyncClient, MqttOptions};

use crate::Error;
use crate::proto::MAX_LINE;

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

    pub(crate) fn options(&self) -> Result<MqttOptions, Error> {
        let bad = || Error::Device {
            what: format!("MQTT broker `{}`", self.broker),
            reason: "expected HOST:PORT and a client id".into(),
        };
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
    pub(crate) fn client(
        &self,
        opts: MqttOptions,
        cap: usize,
    ) -> (AsyncClient, rumqttc::EventLoop) {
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
    Err(Error::Unsupported {
        what: format!("MQTT over TLS (CA {})", ca.display()),
        feature: "mqtt-tls",
    })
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
#[cfg(feature = "server")]
pub(crate) fn parse_topic(t: &str) -> Option<(&str, &str, &str)> {
    let mut p = t.split('/');
    match (p.next(), p.next(), p.next(), p.next(), p.next(), p.next()) {
        (Some("site"), Some(s), Some("gateway"), Some(g), Some(leaf), None) => Some((s, g, leaf)),
        _ => None,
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
