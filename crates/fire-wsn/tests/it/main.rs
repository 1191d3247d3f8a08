//! fire-wsn integration tests: the decoder under random and mutated input, the reliability
//! requirements (alarm latency, no nuisance alarms, supervision, crash recovery, security), the
//! attacks and faults of the threat model (`attacks`) and
//! the command-line tool; the dashboard in a browser; many sites through a real broker.
mod attacks;
mod browser;
#[cfg(feature = "serial")]
mod coordinators;
mod frames;
#[path = "../common/mosquitto.rs"]
mod mosquitto;
mod mqtt;
mod radio;
mod reliability;
mod site;
mod tool;
