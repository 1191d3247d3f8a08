//! The broker front end: subscribes to every site's gateways, feeds each site's database
//! thread, acknowledges after commits, relays readings and events (topics and guarantees in
//! [`crate::mqtt`]).
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;

use rumqttc::{AsyncClient, Event, Packet, Publish, QoS};
use tokio::sync::{mpsc, oneshot, watch};

use super::config::valid_site;
use super::hub::Shared;
use super::jobs::{Acked, Job, OUTBOX, Published, ack_lines, gateway_job};
use crate::Error;
use crate::mqtt::{MqttConfig, events_topic, gateway_topic, node_topic, parse_topic};
use crate::proto::{self, Down};

/// One broker message waiting for its commit before the server acknowledges it.
type Waiting = (Option<oneshot::Receiver<Acked>>, Publish, String);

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
    // acknowledgements in arrival order, each after its commit (unbounded, but the broker
    // sends no more than its in-flight window of unacknowledged QoS 1 messages)
    let (wait_tx, mut wait_rx) = mpsc::unbounded_channel::<Waiting>();
    let acker = client.clone();
    tokio::spawn(async move {
        while let Some((commit, p, down)) = wait_rx.recv().await {
            if let Some(rx) = commit {
                match rx.await {
                    Ok(mark) => {
                        for l in ack_lines(mark) {
                            let r = acker.publish(&down, QoS::AtLeastOnce, false, l).await;
                            logged("publish an ack", r);
                        }
                    }
                    // not committed (the writer drops the reply): no acknowledgement; the
                    // broker redelivers on reconnect and the gateway replays
                    Err(_) => continue,
                }
            }
            logged("acknowledge to the broker", acker.ack(&p).await);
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
                        let t = gateway_topic("+", "+", leaf);
                        logged("subscribe", client.try_subscribe(t, QoS::AtLeastOnce));
                    }
                    continue;
                }
                Ok(Event::Incoming(Packet::Publish(p))) => p,
                Ok(_) => continue,
                Err(e) => {
                    tracing::warn!("broker: {e}; reconnecting");
                    tokio::time::sleep(Duration::from_millis(200)).await;
                    continue;
                }
            };
            let Some((s, g, leaf)) = parse_topic(&p.topic) else {
                if wait_tx.send((None, p, String::new())).is_err() {
                    break;
                }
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
                let attach = Job::Attach {
                    gateway: g.clone(),
                    conn,
                    tx,
                };
                if site.jobs.send(attach).is_err() {
                    break; // the site is stopping
                }
                let pc = client.clone();
                let topic = down.clone();
                tokio::spawn(async move {
                    while let Some(l) = rx.recv().await {
                        logged(
                            "publish a command",
                            pc.publish(&topic, QoS::AtLeastOnce, false, l).await,
                        );
                    }
                });
            } else if !online && let Some(c) = attached.remove(&key) {
                let detach = Job::Detach {
                    gateway: g.clone(),
                    conn: c,
                };
                if site.jobs.send(detach).is_err() {
                    break;
                }
            }
            let mut commit = None;
            if leaf == "up" {
                let up = std::str::from_utf8(&p.payload)
                    .ok()
                    .and_then(|l| proto::parse_up(l).ok());
                match up.map(|u| gateway_job(&g, u)) {
                    Some(Ok((job, c))) => {
                        if site.jobs.send(job).is_err() {
                            break;
                        }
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
            if wait_tx.send((commit, p, down)).is_err() {
                break;
            }
        }
        logged("disconnect from the broker", client.disconnect().await);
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
            Err(RecvError::Lagged(n)) => {
                tracing::warn!(%site, n, "broker relay lagged: messages not relayed");
                continue;
            }
            Err(RecvError::Closed) => return,
        };
        match &m.down {
            Down::Reading { reading, .. } => {
                let body = serde_json::to_string(reading).unwrap_or_default();
                let t = node_topic(&site, reading.record.node);
                logged(
                    "relay a reading",
                    client.publish(t, QoS::AtMostOnce, true, body).await,
                );
            }
            Down::Event { event } => {
                let body = serde_json::to_string(event).unwrap_or_default();
                let r = client
                    .publish(events_topic(&site), QoS::AtLeastOnce, false, body)
                    .await;
                logged("relay an event", r);
            }
            _ => {}
        }
    }
}

/// Logs a failed broker call (the client queues and retries on its own; a failure here means
/// its queue is full or it is stopping).
fn logged<T, E: std::fmt::Display>(what: &str, r: Result<T, E>) {
    if let Err(e) = r {
        tracing::warn!("broker: {what}: {e}");
    }
}
