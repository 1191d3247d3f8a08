//! fire-wsn integration tests: the decoder under random and mutated input, the reliability
//! requirements (alarm latency, no nuisance alarms, supervision, crash recovery, security) and
//! the command-line tool.
mod browser;
mod frames;
mod reliability;
mod site;
mod tool;
