//! What the coordinator protocols share: which one a coordinator speaks, the decoders' error
//! and contract, field reading.
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Which serial protocol the coordinator speaks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoordinatorKind {
    /// The paper's framing ([`crate::frame`]): custom coordinator firmware that polls the
    /// nodes itself and answers a query with every node's record.
    #[default]
    Paper,
    /// A Digi XBee Zigbee module in API mode 2 ([`super::xbee`]).
    Xbee,
    /// A TI Z-Stack network processor ([`super::znp`]).
    Znp,
}

impl CoordinatorKind {
    /// Every kind.
    pub const ALL: [CoordinatorKind; 3] = [
        CoordinatorKind::Paper,
        CoordinatorKind::Xbee,
        CoordinatorKind::Znp,
    ];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            CoordinatorKind::Paper => "paper",
            CoordinatorKind::Xbee => "xbee",
            CoordinatorKind::Znp => "znp",
        }
    }
}

impl fmt::Display for CoordinatorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for CoordinatorKind {
    type Err = crate::Error;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| crate::Error::Unknown {
                what: "coordinator",
                name: s.to_string(),
                by: "--coordinator (xbee, znp or paper)".into(),
            })
    }
}

/// Why bytes on a coordinator's serial line did not make a frame. The decoder reports it and
/// carries on with the next frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The checksum (XBee) or frame check sequence (ZNP) does not match.
    #[error("checksum {got:#04x}, expected {expected:#04x}")]
    Checksum {
        /// Computed from the frame.
        expected: u8,
        /// Received.
        got: u8,
    },
    /// A declared length beyond the protocol's largest frame.
    #[error("declared length {len} exceeds {max}")]
    TooLong {
        /// Declared.
        len: usize,
        /// The largest this decoder accepts.
        max: usize,
    },
    /// A zero-length frame (XBee: no frame type).
    #[error("empty frame")]
    Empty,
    /// A start delimiter before the frame was complete: the partial frame is dropped.
    #[error("start delimiter inside a frame ({0} bytes dropped)")]
    Truncated(usize),
    /// An escape followed by a byte that is never escaped.
    #[error("bad escape sequence 0x7d {0:#04x}")]
    BadEscape(u8),
    /// A known frame whose fields do not fit its layout.
    #[error("{frame}: {why}")]
    BadData {
        /// The frame (`Transmit Status`, `AF_INCOMING_MSG`).
        frame: &'static str,
        /// What is wrong.
        why: String,
    },
}

/// What a frame needs from the bytes after a fixed-size field: `n` bytes or a
/// [`WireError::BadData`].
pub(crate) struct Fields<'a> {
    frame: &'static str,
    rest: &'a [u8],
}

impl<'a> Fields<'a> {
    pub(crate) fn new(frame: &'static str, rest: &'a [u8]) -> Self {
        Self { frame, rest }
    }
    pub(crate) fn bytes(&mut self, n: usize) -> Result<&'a [u8], WireError> {
        if self.rest.len() < n {
            return Err(WireError::BadData {
                frame: self.frame,
                why: format!("{} bytes where {n} more were expected", self.rest.len()),
            });
        }
        let (a, b) = self.rest.split_at(n);
        self.rest = b;
        Ok(a)
    }
    pub(crate) fn u8(&mut self) -> Result<u8, WireError> {
        Ok(self.bytes(1)?[0])
    }
    pub(crate) fn be16(&mut self) -> Result<u16, WireError> {
        let b = self.bytes(2)?;
        Ok(u16::from_be_bytes([b[0], b[1]]))
    }
    pub(crate) fn le16(&mut self) -> Result<u16, WireError> {
        let b = self.bytes(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    pub(crate) fn be64(&mut self) -> Result<u64, WireError> {
        let mut a = [0u8; 8];
        a.copy_from_slice(self.bytes(8)?);
        Ok(u64::from_be_bytes(a))
    }
    pub(crate) fn rest(&mut self) -> &'a [u8] {
        std::mem::take(&mut self.rest)
    }
    /// No byte remains, or a [`WireError::BadData`].
    pub(crate) fn expect_end(&self) -> Result<(), WireError> {
        if self.rest.is_empty() {
            Ok(())
        } else {
            Err(WireError::BadData {
                frame: self.frame,
                why: format!("{} unexpected trailing bytes", self.rest.len()),
            })
        }
    }
}

/// A streaming decoder of one protocol: bytes in, frames and errors out.
pub trait WireDecoder: Default {
    /// The frames it decodes.
    type Frame;
    /// Feeds bytes; the frames and errors they complete, in order.
    fn feed(&mut self, bytes: &[u8]) -> Vec<Result<Self::Frame, WireError>>;
    /// Bytes held for a frame not yet complete (bounded by the protocol's largest frame).
    fn pending(&self) -> usize;
    /// Gives up on the frame being assembled (the line has been quiet too long for it to be
    /// one frame); the frames and errors that yields. By default it yields nothing: where a
    /// start delimiter never occurs inside a frame, a held partial frame blocks no other.
    fn expire(&mut self) -> Vec<Result<Self::Frame, WireError>> {
        Vec::new()
    }
    /// Bytes skipped outside frames so far.
    fn skipped(&self) -> u64;
}

/// A [`WireDecoder`] as a `tokio-util` decoder: items are `Result<Frame, WireError>`, so a
/// bad frame is reported and the stream goes on; only I/O errors end it.
#[cfg(feature = "net")]
#[derive(Default)]
pub struct WireCodec<D: WireDecoder> {
    decoder: D,
    ready: std::collections::VecDeque<Result<D::Frame, WireError>>,
}

#[cfg(feature = "net")]
impl<D: WireDecoder> tokio_util::codec::Decoder for WireCodec<D> {
    type Item = Result<D::Frame, WireError>;
    type Error = std::io::Error;

    fn decode(&mut self, src: &mut bytes::BytesMut) -> Result<Option<Self::Item>, Self::Error> {
        if !src.is_empty() {
            let bytes = src.split();
            self.ready.extend(self.decoder.feed(&bytes));
        }
        Ok(self.ready.pop_front())
    }
}
