//! The serial protocols of off-the-shelf ZigBee coordinators, which carry the paper's
//! application frames ([`crate::frame`]) as radio payload.
//!
//! - [`xbee`]: Digi XBee API mode 2 (escaped): Transmit Request / Status, Receive Packet, AT
//!   commands and their responses, Modem Status.
//! - [`znp`]: TI Z-Stack ZNP over UART (the Monitor and Test API): `SYS_PING`, `SYS_RESET`,
//!   `AF_REGISTER`, `AF_DATA_REQUEST`/`AF_DATA_CONFIRM`, `AF_INCOMING_MSG`,
//!   `ZDO_STATE_CHANGE_IND`.
//!
//! Each module has a streaming decoder that resynchronises after garbage, bounds what it
//! holds, and reports every bad frame as a [`WireError`] before going on: the same contract as
//! [`crate::frame::Decoder`]. The payload of a radio frame is a paper frame's unstuffed body
//! ([`crate::frame::Frame::body`]): address, function, length, data, checksum.
//!
//! Over these coordinators each node speaks for itself: a node's reading arrives as its own
//! radio frame (XBee Receive Packet, ZNP `AF_INCOMING_MSG`) carrying a one-record
//! [`crate::frame::Frame::Response`] from that node, and a node acknowledges a control frame
//! with its own [`crate::frame::Frame::ControlAck`]. The gateway checks that a record's address
//! is the radio source address ([`crate::gateway`]).
#[cfg(feature = "net")]
pub mod emulate;
#[cfg(feature = "gateway")]
pub(crate) mod host;
mod wire;
pub mod xbee;
pub mod znp;

#[cfg(feature = "net")]
pub use wire::WireCodec;
pub use wire::{CoordinatorKind, WireDecoder, WireError};
