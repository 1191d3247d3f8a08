//! The gateway's side of the broker: each broker connection is one session (lines out on
//! `up`, lines in from `down`), as a TCP connection is.
use std::time::Duration;

use rumqttc::{AsyncClient, Event, LastWill, Packet, QoS};
use tokio::sync::mpsc;

use super::config::{MqttConfig, gateway_topic};
use crate::Error;
use crate::proto::valid_site;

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
        for (what, n) in [("MQTT site", site), ("MQTT gateway", gateway)] {
            if !valid_site(n) {
                return Err(Error::InvalidName {
                    what,
                    name: n.to_string(),
                    rule: crate::NAME_RULE,
                });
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
                        if let Err(e) = c
                            .try_subscribe(&down, QoS::AtLeastOnce)
                            .and_then(|()| c.try_publish(&status, QoS::AtLeastOnce, true, "online"))
                        {
                            tracing::warn!(topic = %down, "broker: subscribe: {e}");
                        }
                        let (tx, rx) = mpsc::unbounded_channel();
                        current = Some(tx);
                        if ses_tx.send(rx).await.is_err() {
                            return;
                        }
                    }
                    Ok(Event::Incoming(Packet::Publish(p))) if p.topic == down => {
                        if let (Some(tx), Ok(l)) = (&current, String::from_utf8(p.payload.to_vec()))
                            && tx.send(l).is_err()
                        {
                            current = None; // the session's reader is gone
                        }
                    }
                    Ok(_) => {}
                    Err(e) => {
                        tracing::warn!(topic = %down, "broker: {e}; reconnecting");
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
