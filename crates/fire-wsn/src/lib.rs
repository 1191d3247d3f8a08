//! Fire monitoring for heritage buildings (after "ZigBee and Android based fire monitoring
//! system for ancient buildings"): sensor nodes on a ZigBee tree, a gateway on the
//! coordinator's serial line, a server that detects, supervises and stores, and clients.
//!
//! The central design choice: **nothing is acknowledged before it is durable, and every
//! decision is a pure function of time-stamped readings.** The gateway writes each reading to
//! its spool before sending it and drops it only when the server has committed it
//! ([`journal`], [`gateway`]); the server commits readings and the events they raise in one
//! transaction before acknowledging ([`server`], [`store`]); detection, supervision and the
//! alarm book are clock-free ([`detect::Engine`]), so a day of butter lamps runs in a test in
//! seconds and the same code runs behind the TCP listener.
//!
//! - [`frame`]: the serial frames (paper Tables 1-4) and the resynchronising decoder;
//! - [`radio`]: the same frames over stock coordinators, Digi XBee (API mode 2) and TI
//!   Z-Stack ZNP, with their decoders and a simulated module of each;
//! - [`tree`]: ZigBee Cskip addressing and tree routing;
//! - [`sim`]: the simulated building, sensors, scenarios, radio, coordinator;
//! - [`detect`]: fixed thresholds, multi-criteria rules, events and supervision;
//! - [`proto`]: the server's JSON-lines protocol; [`client`]: a client of it;
//! - [`server::web`]: the operators' dashboard; [`mqtt`]: many sites through a broker; [`tls`]: TLS
//!   on the server's listener and in its peers;
//! - [`demo`]: everything on loopback with one simulated clock.
//!
//! ```
//! use fire_wsn::detect::{Engine, EngineConfig, Kind};
//! use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
//!
//! // a flaming fire in the default building, polled every 2 s, in simulated time
//! let b = Building::monastery();
//! let s = Scenario::new(ScenarioKind::Flaming, &b);
//! let mut coord = Coordinator::new(Environment::new(b.clone(), s), Radio::default());
//! let mut engine = Engine::new(EngineConfig::default()).unwrap();
//! let i = b.index(s.origin).unwrap();
//! let mut first = None;
//! for k in 0..100 {
//!     let t = 2.0 * k as f64;
//!     let r = coord.sample(i, t);
//!     for e in engine.observe(&r, t, t) {
//!         if e.class == fire_wsn::detect::Class::Alarm && first.is_none() {
//!             first = Some((t, e.kind));
//!         }
//!     }
//! }
//! let (t, _kind) = first.unwrap();
//! assert!(t > s.start_s && t < s.start_s + 20.0);
//! ```
//!
//! ## Features
//!
//! With no feature the crate is [`frame`], [`detect`], [`tree`] and [`sim`]'s building: the
//! frames and the detection without tokio, SQLite, axum or MQTT.
//!
//! - `net`: what the gateway, the server and the client share: tokio, [`proto`], [`tls`],
//!   [`clock`], [`journal`], the frame codec, [`sim::serve`] and [`radio::emulate::serve`].
//! - `gateway`: [`gateway`] (implies `net`).
//! - `server`: [`server`], [`store`] (SQLite) and [`client`] (implies `net`); with `gateway`
//!   also [`demo`].
//! - `web`: the server's dashboard, [`server::web`] (axum; implies `server`).
//! - `mqtt`: many sites through a broker (rumqttc): [`mqtt`], the gateway's uplink with
//!   `gateway`, the server's subscriber with `server`.
//! - `mqtt-tls`: MQTT over TLS to the broker (rustls with ring; `--mqtt-ca FILE`).
//! - `serial` (default): a real serial port for the gateway (`serialport` without libudev;
//!   implies `gateway`).
//! - `cli` (default): the `fire-wsn` command-line tool (clap): `gateway`, `server`, `web` and
//!   `mqtt`.
#![deny(missing_docs)]
#![cfg_attr(docsrs, feature(doc_cfg))]

#[cfg(feature = "server")]
pub mod client;
#[cfg(feature = "net")]
pub mod clock;
#[cfg(all(feature = "server", feature = "gateway"))]
pub mod demo;
pub mod detect;
mod error;
pub mod frame;
#[cfg(feature = "gateway")]
pub mod gateway;
#[cfg(feature = "net")]
pub mod journal;
#[cfg(all(feature = "mqtt", any(feature = "gateway", feature = "server")))]
pub mod mqtt;
#[cfg(feature = "net")]
pub mod proto;
pub mod radio;
#[cfg(feature = "server")]
pub mod server;
pub mod sim;
#[cfg(feature = "server")]
pub mod store;
#[cfg(any(feature = "gateway", feature = "server"))]
mod sync;
#[cfg(feature = "net")]
pub mod tls;
pub mod tree;

pub use error::{Error, NAME_RULE};

/// Whether `name` follows [`NAME_RULE`] (sites, gateways, users, zones).
pub(crate) fn valid_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}
