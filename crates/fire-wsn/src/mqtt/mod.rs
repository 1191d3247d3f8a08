//! Many sites through an MQTT broker (Mosquitto on one machine, a clustered broker beyond it):
//! gateways publish, one server subscribes.
//!
//! # Topics
//! | topic | from → to | QoS, retained | payload |
//! |---|---|---|---|
//! | `site/<site>/gateway/<gw>/up` | gateway → server | 1 | one [`Up`](crate::proto::Up) line: readings, ping, command result |
//! | `site/<site>/gateway/<gw>/down` | server → gateway | 1 | one [`Down`](crate::proto::Down) line: ack, command |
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
//! Whoever may still publish on a gateway's `down` topic cannot command it: commands carry
//! the server's signature ([`crate::proto::command_mac`]).
//!
//! This module holds what both sides share (the broker's address, topics, TLS) and the
//! gateway's uplink; the server's subscriber is a front end of the server
//! (`server/broker.rs`), so the gateway imports nothing of the server.

mod config;
#[cfg(feature = "gateway")]
mod uplink;

#[cfg(feature = "server")]
pub(crate) use config::parse_topic;
pub use config::{MqttConfig, events_topic, gateway_topic, node_topic};
#[cfg(feature = "gateway")]
pub(crate) use uplink::Uplink;
