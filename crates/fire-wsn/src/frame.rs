//! The serial protocol between the gateway and the ZigBee coordinator (paper Tables 1-4), and a
//! streaming decoder that resynchronises after garbage.
//!
//! # Frame layout (byte by byte)
//!
//! ```text
//! 0x7E | ADDR_hi ADDR_lo | FUNC | LEN | DATA[LEN] | CHECK | 0x7F
//!        '---------------- body, byte-stuffed ----------------'
//! ```
//! - `0x7E` start, `0x7F` end (paper Table 1: start and end codes; their values are ours).
//! - `ADDR`: the node's 16-bit network address, big endian; `0xFFFF` = every node.
//! - `FUNC`: the function code ([`Frame::func`]).
//! - `LEN`: the number of `DATA` bytes (0-255). Not in the paper's tables: it makes a frame
//!   checkable on its own and bounds it, as in TI ZNP and Digi XBee API framing.
//! - `CHECK` = `0xFF − (ADDR_hi + ADDR_lo + FUNC + LEN + ΣDATA) mod 256` (Digi XBee API's
//!   checksum; TI ZNP uses the XOR of the bytes instead). A sum, unlike a XOR, also catches two
//!   flips of the same bit in different bytes when they do not cancel arithmetically.
//! - Stuffing: a body byte equal to `0x7D`, `0x7E` or `0x7F` is sent as `0x7D, b ^ 0x20`
//!   (XBee API mode 2's escape; XBee also escapes XON/XOFF for software flow control, which this
//!   link does not use). A start or end byte therefore never occurs inside a frame, so a decoder
//!   finds the next frame after any garbage.
//!
//! # Function codes and data
//!
//! | FUNC | frame | direction | DATA |
//! |---|---|---|---|
//! | `0x01` | [`Frame::Query`] (Table 1) | gateway → node(s) | none |
//! | `0x81` | [`Frame::Response`] (Tables 2-3) | coordinator → gateway | status, part, records |
//! | `0x10` | speaker (Table 4) | gateway → node(s) | `0` off / `1` on |
//! | `0x11` | extinguish | gateway → node | `1` water / `2` dry powder |
//! | `0x12` | thresholds | gateway → node(s) | temperature (u16, °C code), CO (u16), smoke (u16), flame (u8) |
//! | `0x13` | sampling interval | gateway → node(s) | seconds (u16, 1-3600) |
//! | `0x14` | link test | gateway → node(s) | none (the node acknowledges and does nothing) |
//! | `0x90` | [`Frame::ControlAck`] | coordinator → gateway | status, the acknowledged FUNC |
//!
//! A response carries the execution status (paper text: the response has an execution status;
//! Table 4's layout belongs to it) and a part byte (bit 7: more parts follow; bits 0-6: part
//! index), then up to [`RECORDS_PER_FRAME`] records of [`RECORD_LEN`] bytes ([`Record`]).
//! Multi-byte fields are big endian.
#[cfg(feature = "net")]
use bytes::BytesMut;
use bytes::{Buf, BufMut};
use serde::{Deserialize, Serialize};

/// Start of frame.
pub const START: u8 = 0x7E;
/// End of frame.
pub const END: u8 = 0x7F;
/// Escape: the next byte is XORed with [`ESCAPE_XOR`].
pub const ESCAPE: u8 = 0x7D;
/// What an escaped byte is XORed with.
pub const ESCAPE_XOR: u8 = 0x20;
/// Every node (broadcast address).
pub const BROADCAST: u16 = 0xFFFF;
/// Bytes of one node record in a response.
pub const RECORD_LEN: usize = 10;
/// Records in one response frame: (255 − status − part) / 10.
pub const RECORDS_PER_FRAME: usize = 25;
/// Unstuffed body bytes: address, function, length, 255 data bytes, checksum.
pub const MAX_BODY: usize = 2 + 1 + 1 + 255 + 1;

/// Function codes.
pub mod func {
    /// Query (Table 1).
    pub const QUERY: u8 = 0x01;
    /// Response to a query (Tables 2-3).
    pub const RESPONSE: u8 = 0x81;
    /// Alarm speaker on/off (Table 4).
    pub const SPEAKER: u8 = 0x10;
    /// Release an extinguishing agent.
    pub const EXTINGUISH: u8 = 0x11;
    /// Node-side thresholds.
    pub const THRESHOLDS: u8 = 0x12;
    /// Sampling interval.
    pub const INTERVAL: u8 = 0x13;
    /// Link test (ours: the daily self-test of the path to the nodes).
    pub const TEST: u8 = 0x14;
    /// Acknowledgement of a control frame.
    pub const CONTROL_ACK: u8 = 0x90;
}

/// Execution status of a response or control acknowledgement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Every addressed node answered / executed.
    Ok,
    /// Some addressed nodes did not answer.
    Partial,
    /// The coordinator does not know the function.
    UnknownFunction,
    /// A value out of range.
    BadValue,
    /// The addressed node is unreachable.
    Unreachable,
}

impl Status {
    fn code(self) -> u8 {
        match self {
            Status::Ok => 0,
            Status::Partial => 1,
            Status::UnknownFunction => 2,
            Status::BadValue => 3,
            Status::Unreachable => 4,
        }
    }
    fn from_code(c: u8) -> Option<Self> {
        Some(match c {
            0 => Status::Ok,
            1 => Status::Partial,
            2 => Status::UnknownFunction,
            3 => Status::BadValue,
            4 => Status::Unreachable,
            _ => return None,
        })
    }
}

/// Extinguishing agent (paper sec. 5: water or dry powder).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Agent {
    /// Water (timber, class A fires; destroys murals).
    Water,
    /// Dry powder (safe for murals and relics).
    Powder,
}

/// Node-side alarm thresholds sent by a thresholds frame, in the record's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NodeThresholds {
    /// Temperature, °C.
    pub temperature_c: f64,
    /// CO, ppm.
    pub co_ppm: f64,
    /// Smoke obscuration, %/m.
    pub smoke_pct_m: f64,
    /// Flame intensity, 0-254.
    pub flame: u8,
}

/// A control command for node(s) (paper Table 4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "control")]
pub enum Control {
    /// Alarm speaker on or off.
    Speaker {
        /// On.
        on: bool,
    },
    /// Release an agent.
    Extinguish {
        /// Which.
        agent: Agent,
    },
    /// Thresholds.
    Thresholds(NodeThresholds),
    /// Sampling interval, seconds (1-3600).
    Interval {
        /// Seconds.
        seconds: u16,
    },
    /// A link test: acknowledged, no effect (the server's daily self-test of each gateway's
    /// path to its nodes).
    Test,
}

impl Control {
    /// The function code.
    pub fn func(&self) -> u8 {
        match self {
            Control::Speaker { .. } => func::SPEAKER,
            Control::Extinguish { .. } => func::EXTINGUISH,
            Control::Thresholds(_) => func::THRESHOLDS,
            Control::Interval { .. } => func::INTERVAL,
            Control::Test => func::TEST,
        }
    }
}

/// One node's record in a response (paper Table 3 plus address and battery).
///
/// Encoding (10 bytes, big endian):
/// - address, 2 bytes (the paper's records are positional; an address survives dead nodes);
/// - temperature and humidity together in 2 bytes (paper: "2 Byte 温湿度"): the top 10 bits
///   are `round((T + 40 °C) × 4)` (0.25 °C steps, −40 to 215.5 °C, 1023 = fault), the low
///   6 bits `round(RH × 62 / 100)` (1.6 % steps, 63 = fault);
/// - CO, 2 bytes, 0.1 ppm steps (0-6553.4 ppm, `0xFFFF` = fault);
/// - smoke obscuration, 2 bytes, 0.01 %/m steps (`0xFFFF` = fault);
/// - flame intensity, 1 byte, 0-254 (255 = fault);
/// - battery, 1 byte, percent (255 = mains powered or unknown). Not in the paper: a fire
///   system must report a low battery.
///
/// Values beyond a field's range saturate at its largest valid code.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Network address.
    pub node: u16,
    /// °C (`None`: sensor fault).
    pub temperature_c: Option<f64>,
    /// Relative humidity, %.
    pub humidity_pct: Option<f64>,
    /// CO, ppm.
    pub co_ppm: Option<f64>,
    /// Smoke obscuration, %/m.
    pub smoke_pct_m: Option<f64>,
    /// Flame intensity 0-254.
    pub flame: Option<u8>,
    /// Battery, percent (`None`: mains or unknown).
    pub battery_pct: Option<u8>,
}

/// A quantised field: code = round((value + offset)·scale), saturated at `max`; `fault` is
/// the sensor-fault code.
struct Field {
    offset: f64,
    scale: f64,
    max: u32,
    fault: u32,
}

impl Field {
    fn code(&self, v: Option<f64>) -> u32 {
        match v {
            Some(x) if x.is_finite() => ((x + self.offset) * self.scale)
                .round()
                .clamp(0.0, f64::from(self.max)) as u32,
            _ => self.fault,
        }
    }
    /// The value of a code (`None` for the fault code and anything above `max`).
    fn value(&self, c: u32) -> Option<f64> {
        (c <= self.max).then(|| f64::from(c) / self.scale - self.offset)
    }
}

/// Temperature: 10 bits of 0.25 °C from −40 °C.
const TEMPERATURE: Field = Field {
    offset: 40.0,
    scale: 4.0,
    max: 1022,
    fault: 1023,
};
/// Relative humidity: 6 bits of 100/62 %.
const HUMIDITY: Field = Field {
    offset: 0.0,
    scale: 0.62,
    max: 62,
    fault: 63,
};
/// CO: 16 bits of 0.1 ppm.
const CO: Field = Field {
    offset: 0.0,
    scale: 10.0,
    max: 65534,
    fault: 65535,
};
/// Smoke obscuration: 16 bits of 0.01 %/m.
const SMOKE: Field = Field {
    offset: 0.0,
    scale: 100.0,
    max: 65534,
    fault: 65535,
};

/// Temperature code (10 bits) of °C.
pub fn temperature_code(t: Option<f64>) -> u16 {
    TEMPERATURE.code(t) as u16
}

impl Record {
    /// The 10 bytes.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let th = (u32::from(temperature_code(self.temperature_c)) << 6)
            | HUMIDITY.code(self.humidity_pct);
        out.extend_from_slice(&self.node.to_be_bytes());
        out.extend_from_slice(&(th as u16).to_be_bytes());
        out.extend_from_slice(&(CO.code(self.co_ppm) as u16).to_be_bytes());
        out.extend_from_slice(&(SMOKE.code(self.smoke_pct_m) as u16).to_be_bytes());
        out.push(self.flame.map_or(255, |f| f.min(254)));
        out.push(self.battery_pct.map_or(255, |b| b.min(100)));
    }

    /// Parses 10 bytes.
    pub fn decode(b: &[u8; RECORD_LEN]) -> Self {
        let u16_at = |i: usize| u32::from(u16::from_be_bytes([b[i], b[i + 1]]));
        let th = u16_at(2);
        Record {
            node: u16::from_be_bytes([b[0], b[1]]),
            temperature_c: TEMPERATURE.value(th >> 6),
            humidity_pct: HUMIDITY.value(th & 63),
            co_ppm: CO.value(u16_at(4)),
            smoke_pct_m: SMOKE.value(u16_at(6)),
            flame: (b[8] != 255).then_some(b[8]),
            battery_pct: (b[9] <= 100).then_some(b[9]),
        }
    }

    /// The record after one encode/decode (the values the server sees).
    pub fn quantised(&self) -> Self {
        let mut v = Vec::with_capacity(RECORD_LEN);
        self.encode(&mut v);
        let mut a = [0u8; RECORD_LEN];
        a.copy_from_slice(&v);
        Record::decode(&a)
    }
}

/// One frame (serialised as JSON with a `frame` tag, for fixtures and tools).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "frame")]
pub enum Frame {
    /// Read the sensors of `addr` ([`BROADCAST`]: of every node).
    Query {
        /// Addressed node(s).
        addr: u16,
    },
    /// Records in answer to a query (a long answer spans several parts).
    Response {
        /// The queried address.
        addr: u16,
        /// Execution status.
        status: Status,
        /// Part index (0-127).
        part: u8,
        /// More parts follow.
        more: bool,
        /// Up to [`RECORDS_PER_FRAME`] records.
        records: Vec<Record>,
    },
    /// A command for node(s).
    Control {
        /// Addressed node(s).
        addr: u16,
        /// What to do.
        control: Control,
    },
    /// The coordinator's answer to a control frame.
    ControlAck {
        /// Addressed node(s).
        addr: u16,
        /// Execution status.
        status: Status,
        /// The acknowledged function code.
        func: u8,
    },
}

/// Why bytes did not make a frame. The decoder reports it and carries on with the next frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The checksum byte does not match the body.
    #[error("checksum {got:#04x}, expected {expected:#04x}")]
    Checksum {
        /// Computed from the body.
        expected: u8,
        /// Received.
        got: u8,
    },
    /// The length byte disagrees with the body.
    #[error("length byte {declared}, but {actual} data bytes")]
    Length {
        /// LEN.
        declared: usize,
        /// Data bytes received.
        actual: usize,
    },
    /// Fewer than the 5 fixed body bytes.
    #[error("frame of {0} body bytes is shorter than the 5 fixed ones")]
    Short(usize),
    /// More body bytes than any frame has; the decoder skips to the next start byte.
    #[error("frame longer than {MAX_BODY} body bytes")]
    TooLong,
    /// A start byte before the end byte: the partial frame is dropped.
    #[error("start byte inside a frame ({0} body bytes dropped)")]
    Truncated(usize),
    /// An escape followed by a start or end byte, or by a byte that needs no escaping.
    #[error("bad escape sequence 0x7d {0:#04x}")]
    BadEscape(u8),
    /// A function code no frame has.
    #[error("unknown function code {0:#04x}")]
    UnknownFunction(u8),
    /// A known function with data of the wrong shape or value.
    #[error("function {func:#04x}: {why}")]
    BadData {
        /// Function code.
        func: u8,
        /// What is wrong.
        why: String,
    },
}

fn checksum(body: &[u8]) -> u8 {
    0xFF - body.iter().fold(0u8, |s, &b| s.wrapping_add(b))
}

fn needs_escape(b: u8) -> bool {
    matches!(b, ESCAPE | START | END)
}

impl Frame {
    /// The function code.
    pub fn func(&self) -> u8 {
        match self {
            Frame::Query { .. } => func::QUERY,
            Frame::Response { .. } => func::RESPONSE,
            Frame::Control { control, .. } => control.func(),
            Frame::ControlAck { .. } => func::CONTROL_ACK,
        }
    }

    /// The address field.
    pub fn addr(&self) -> u16 {
        match self {
            Frame::Query { addr }
            | Frame::Response { addr, .. }
            | Frame::Control { addr, .. }
            | Frame::ControlAck { addr, .. } => *addr,
        }
    }

    fn data(&self) -> Vec<u8> {
        let mut d = Vec::new();
        match self {
            Frame::Query { .. } => {}
            Frame::Response {
                status,
                part,
                more,
                records,
                ..
            } => {
                d.push(status.code());
                d.push((part & 0x7F) | if *more { 0x80 } else { 0 });
                for r in records.iter().take(RECORDS_PER_FRAME) {
                    r.encode(&mut d);
                }
            }
            Frame::Control { control, .. } => match control {
                Control::Speaker { on } => d.push(u8::from(*on)),
                Control::Extinguish { agent } => d.push(match agent {
                    Agent::Water => 1,
                    Agent::Powder => 2,
                }),
                Control::Thresholds(t) => {
                    d.extend_from_slice(&temperature_code(Some(t.temperature_c)).to_be_bytes());
                    d.extend_from_slice(&(CO.code(Some(t.co_ppm)) as u16).to_be_bytes());
                    d.extend_from_slice(&(SMOKE.code(Some(t.smoke_pct_m)) as u16).to_be_bytes());
                    d.push(t.flame.min(254));
                }
                Control::Interval { seconds } => d.extend_from_slice(&seconds.to_be_bytes()),
                Control::Test => {}
            },
            Frame::ControlAck { status, func, .. } => {
                d.push(status.code());
                d.push(*func);
            }
        }
        d
    }

    /// Appends the frame's bytes (start, stuffed body, end) to `out`. A response with more
    /// than [`RECORDS_PER_FRAME`] records is cut there: split long answers with
    /// [`Frame::responses`].
    pub fn encode_into(&self, out: &mut impl BufMut) {
        out.put_u8(START);
        for b in self.body() {
            if needs_escape(b) {
                out.put_u8(ESCAPE);
                out.put_u8(b ^ ESCAPE_XOR);
            } else {
                out.put_u8(b);
            }
        }
        out.put_u8(END);
    }

    /// The unstuffed body: address, function, length, data, checksum. Over an off-the-shelf
    /// coordinator ([`crate::radio`]) this is the radio payload; [`Frame::parse_body`]
    /// reads it back.
    pub fn body(&self) -> Vec<u8> {
        let data = self.data();
        let mut body = Vec::with_capacity(5 + data.len());
        body.extend_from_slice(&self.addr().to_be_bytes());
        body.push(self.func());
        body.push(data.len() as u8);
        body.extend_from_slice(&data);
        body.push(checksum(&body));
        body
    }

    /// A response's records (none for other frames).
    pub fn records(&self) -> &[Record] {
        match self {
            Frame::Response { records, .. } => records,
            _ => &[],
        }
    }

    /// The frame's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut v = Vec::new();
        self.encode_into(&mut v);
        v
    }

    /// A query's answer as response frames of at most [`RECORDS_PER_FRAME`] records (one
    /// empty frame when there are none).
    pub fn responses(addr: u16, status: Status, records: &[Record]) -> Vec<Frame> {
        let chunks: Vec<&[Record]> = if records.is_empty() {
            vec![&[][..]]
        } else {
            records.chunks(RECORDS_PER_FRAME).collect()
        };
        let n = chunks.len();
        chunks
            .into_iter()
            .enumerate()
            .map(|(i, c)| Frame::Response {
                addr,
                status,
                part: (i % 128) as u8,
                more: i + 1 < n,
                records: c.to_vec(),
            })
            .collect()
    }

    /// Parses an unstuffed body (address … checksum).
    pub fn parse_body(body: &[u8]) -> Result<Frame, FrameError> {
        if body.len() < 5 {
            return Err(FrameError::Short(body.len()));
        }
        let (head, check) = body.split_at(body.len() - 1);
        let expected = checksum(head);
        if expected != check[0] {
            return Err(FrameError::Checksum {
                expected,
                got: check[0],
            });
        }
        let addr = u16::from_be_bytes([head[0], head[1]]);
        let f = head[2];
        let declared = head[3] as usize;
        let data = &head[4..];
        if declared != data.len() {
            return Err(FrameError::Length {
                declared,
                actual: data.len(),
            });
        }
        let bad = |why: &str| FrameError::BadData {
            func: f,
            why: why.to_string(),
        };
        let want = |n: usize| {
            if data.len() == n {
                Ok(())
            } else {
                Err(bad(&format!("{} data bytes, expected {n}", data.len())))
            }
        };
        let status = |c: u8| Status::from_code(c).ok_or_else(|| bad(&format!("status {c}")));
        Ok(match f {
            func::QUERY => {
                want(0)?;
                Frame::Query { addr }
            }
            func::RESPONSE => {
                if data.len() < 2 || (data.len() - 2) % RECORD_LEN != 0 {
                    return Err(bad(&format!(
                        "{} data bytes: not status + part + {RECORD_LEN}-byte records",
                        data.len()
                    )));
                }
                let records = data[2..]
                    .chunks_exact(RECORD_LEN)
                    .map(|c| {
                        let mut a = [0u8; RECORD_LEN];
                        a.copy_from_slice(c);
                        Record::decode(&a)
                    })
                    .collect();
                Frame::Response {
                    addr,
                    status: status(data[0])?,
                    part: data[1] & 0x7F,
                    more: data[1] & 0x80 != 0,
                    records,
                }
            }
            func::SPEAKER => {
                want(1)?;
                let on = match data[0] {
                    0 => false,
                    1 => true,
                    v => return Err(bad(&format!("speaker {v}, expected 0 or 1"))),
                };
                Frame::Control {
                    addr,
                    control: Control::Speaker { on },
                }
            }
            func::EXTINGUISH => {
                want(1)?;
                let agent = match data[0] {
                    1 => Agent::Water,
                    2 => Agent::Powder,
                    v => return Err(bad(&format!("agent {v}, expected 1 or 2"))),
                };
                Frame::Control {
                    addr,
                    control: Control::Extinguish { agent },
                }
            }
            func::THRESHOLDS => {
                want(7)?;
                let mut d = data;
                let t = u32::from(d.get_u16());
                let co = u32::from(d.get_u16());
                let smoke = u32::from(d.get_u16());
                let flame = d.get_u8();
                let (Some(temperature_c), Some(co_ppm), Some(smoke_pct_m)) =
                    (TEMPERATURE.value(t), CO.value(co), SMOKE.value(smoke))
                else {
                    return Err(bad("a threshold carries the fault code"));
                };
                Frame::Control {
                    addr,
                    control: Control::Thresholds(NodeThresholds {
                        temperature_c,
                        co_ppm,
                        smoke_pct_m,
                        flame,
                    }),
                }
            }
            func::INTERVAL => {
                want(2)?;
                let seconds = u16::from_be_bytes([data[0], data[1]]);
                if !(1..=3600).contains(&seconds) {
                    return Err(bad(&format!("interval {seconds} s outside 1-3600")));
                }
                Frame::Control {
                    addr,
                    control: Control::Interval { seconds },
                }
            }
            func::TEST => {
                want(0)?;
                Frame::Control {
                    addr,
                    control: Control::Test,
                }
            }
            func::CONTROL_ACK => {
                want(2)?;
                Frame::ControlAck {
                    addr,
                    status: status(data[0])?,
                    func: data[1],
                }
            }
            other => return Err(FrameError::UnknownFunction(other)),
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Skipping bytes until a start byte.
    Hunt,
    /// Inside a frame.
    Body,
    /// Inside a frame, after an escape byte.
    Escaped,
    /// Too long: skipping until the next start byte.
    Overflow,
}

/// The streaming decoder: bytes in, frames or errors out; it never panics and holds at most
/// [`MAX_BODY`] bytes.
///
/// Bytes outside frames are skipped (counted in [`Decoder::skipped`]); a start byte always
/// begins a new frame, so one lost end byte costs only that frame.
///
/// ```
/// use fire_wsn::frame::{Decoder, Frame};
/// let mut bytes = vec![0x13, 0x7F, 0x00]; // garbage
/// bytes.extend(Frame::Query { addr: 0x7E7D }.encode());
/// let mut d = Decoder::new();
/// let out: Vec<_> = d.feed(&bytes).collect();
/// assert_eq!(out, vec![Ok(Frame::Query { addr: 0x7E7D })]);
/// assert_eq!(d.skipped(), 3);
/// ```
#[derive(Debug, Clone)]
pub struct Decoder {
    state: State,
    body: Vec<u8>,
    skipped: u64,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// A decoder hunting for a start byte.
    pub fn new() -> Self {
        Self {
            state: State::Hunt,
            body: Vec::with_capacity(MAX_BODY),
            skipped: 0,
        }
    }

    /// Bytes skipped outside frames so far.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Bytes of the frame being assembled.
    pub fn pending(&self) -> usize {
        self.body.len()
    }

    /// One byte in; a frame or an error when one completes.
    pub fn push(&mut self, b: u8) -> Option<Result<Frame, FrameError>> {
        if b == START {
            let dropped = self.body.len();
            let was = self.state;
            self.state = State::Body;
            self.body.clear();
            return match was {
                State::Body if dropped > 0 => Some(Err(FrameError::Truncated(dropped))),
                State::Escaped => Some(Err(FrameError::BadEscape(START))),
                _ => None,
            };
        }
        match self.state {
            State::Hunt | State::Overflow => {
                self.skipped += 1;
                None
            }
            State::Escaped if b == END => {
                self.state = State::Hunt;
                self.body.clear();
                Some(Err(FrameError::BadEscape(END)))
            }
            State::Escaped => {
                let v = b ^ ESCAPE_XOR;
                if !needs_escape(v) {
                    self.state = State::Hunt;
                    self.body.clear();
                    return Some(Err(FrameError::BadEscape(b)));
                }
                self.state = State::Body;
                self.append(v)
            }
            State::Body if b == END => {
                self.state = State::Hunt;
                let r = Frame::parse_body(&self.body);
                self.body.clear();
                Some(r)
            }
            State::Body if b == ESCAPE => {
                self.state = State::Escaped;
                None
            }
            State::Body => self.append(b),
        }
    }

    fn append(&mut self, v: u8) -> Option<Result<Frame, FrameError>> {
        if self.body.len() == MAX_BODY {
            self.state = State::Overflow;
            self.body.clear();
            return Some(Err(FrameError::TooLong));
        }
        self.body.push(v);
        None
    }

    /// Feeds bytes; the frames and errors they complete.
    pub fn feed<'a>(
        &'a mut self,
        bytes: &'a [u8],
    ) -> impl Iterator<Item = Result<Frame, FrameError>> + 'a {
        bytes.iter().filter_map(move |&b| self.push(b))
    }
}

/// The decoder and encoder as a `tokio-util` codec. Items are `Result<Frame, FrameError>`:
/// a bad frame is reported and the stream goes on (an `Err` of the codec itself would end a
/// `FramedRead`); only I/O errors end it.
#[cfg(feature = "net")]
#[derive(Debug, Clone, Default)]
pub struct FrameCodec {
    decoder: Decoder,
}

#[cfg(feature = "net")]
impl FrameCodec {
    /// A fresh codec.
    pub fn new() -> Self {
        Self::default()
    }
    /// The decoder's state (skipped byte count).
    pub fn decoder(&self) -> &Decoder {
        &self.decoder
    }
}

#[cfg(feature = "net")]
impl tokio_util::codec::Decoder for FrameCodec {
    type Item = Result<Frame, FrameError>;
    type Error = std::io::Error;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<Self::Item>, Self::Error> {
        while src.has_remaining() {
            let b = src.get_u8();
            if let Some(r) = self.decoder.push(b) {
                return Ok(Some(r));
            }
        }
        Ok(None)
    }
}

#[cfg(feature = "net")]
impl tokio_util::codec::Encoder<Frame> for FrameCodec {
    type Error = std::io::Error;

    fn encode(&mut self, item: Frame, dst: &mut BytesMut) -> Result<(), Self::Error> {
        item.encode_into(dst);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(node: u16) -> Record {
        Record {
            node,
            temperature_c: Some(21.25),
            humidity_pct: Some(45.0),
            co_ppm: Some(3.4),
            smoke_pct_m: Some(0.12),
            flame: Some(7),
            battery_pct: Some(88),
        }
    }

    #[test]
    fn query_is_the_papers_six_bytes_plus_length() {
        // 7E | 00 05 | 01 | 00 | FF−(0+5+1+0)=F9 | 7F
        assert_eq!(
            Frame::Query { addr: 5 }.encode(),
            vec![0x7E, 0x00, 0x05, 0x01, 0x00, 0xF9, 0x7F]
        );
    }

    #[test]
    fn delimiters_inside_the_body_are_escaped() {
        // address 0x7E7F and a checksum landing on 0x7D all escaped
        let f = Frame::Query { addr: 0x7E7F };
        let b = f.encode();
        assert_eq!(&b[..5], &[0x7E, 0x7D, 0x5E, 0x7D, 0x5F]);
        assert!(b[1..b.len() - 1].iter().all(|&x| x != START && x != END));
        assert_eq!(Decoder::new().feed(&b).collect::<Vec<_>>(), vec![Ok(f)]);
    }

    #[test]
    fn record_round_trip_within_quantisation() {
        let r = record(0x1234);
        let q = r.quantised();
        assert_eq!(q.node, 0x1234);
        assert!((q.temperature_c.unwrap() - 21.25).abs() <= 0.125);
        assert!((q.humidity_pct.unwrap() - 45.0).abs() <= 100.0 / 62.0 / 2.0);
        assert!((q.co_ppm.unwrap() - 3.4).abs() <= 0.05 + 1e-9);
        assert!((q.smoke_pct_m.unwrap() - 0.12).abs() <= 0.005 + 1e-9);
        assert_eq!((q.flame, q.battery_pct), (Some(7), Some(88)));
        // quantised values are fixed points
        assert_eq!(q.quantised(), q);
    }

    #[test]
    fn faults_and_saturation() {
        let r = Record {
            temperature_c: None,
            humidity_pct: Some(f64::NAN),
            co_ppm: Some(1e9),
            smoke_pct_m: Some(-5.0),
            flame: None,
            battery_pct: None,
            ..record(1)
        }
        .quantised();
        assert_eq!(r.temperature_c, None);
        assert_eq!(r.humidity_pct, None);
        assert_eq!(r.co_ppm, Some(6553.4));
        assert_eq!(r.smoke_pct_m, Some(0.0));
        assert_eq!((r.flame, r.battery_pct), (None, None));
        let hot = Record {
            temperature_c: Some(900.0),
            ..record(1)
        };
        assert_eq!(hot.quantised().temperature_c, Some(215.5));
    }

    #[test]
    fn long_answers_split_into_parts() {
        let recs: Vec<Record> = (0..60).map(record).collect();
        let frames = Frame::responses(BROADCAST, Status::Ok, &recs);
        assert_eq!(frames.len(), 3);
        let mut d = Decoder::new();
        let mut got = Vec::new();
        for f in &frames {
            let b = f.encode();
            assert!(b.len() <= 2 * MAX_BODY + 2);
            for r in d.feed(&b) {
                match r.unwrap() {
                    Frame::Response { records, more, .. } => {
                        got.extend(records);
                        if !more {
                            break;
                        }
                    }
                    other => panic!("{other:?}"),
                }
            }
        }
        assert_eq!(got, recs.iter().map(Record::quantised).collect::<Vec<_>>());
    }

    #[test]
    fn every_error_is_reported_and_the_next_frame_still_decodes() {
        let good = Frame::Control {
            addr: 3,
            control: Control::Speaker { on: true },
        };
        let mut bad_sum = good.encode();
        let n = bad_sum.len();
        bad_sum[n - 2] ^= 0x01;
        let cases: Vec<(Vec<u8>, FrameError)> = vec![
            (
                bad_sum,
                FrameError::Checksum {
                    expected: 0xFF - (3 + 0x10 + 1 + 1),
                    got: (0xFF - (3 + 0x10 + 1 + 1)) ^ 1,
                },
            ),
            (vec![START, 1, 2, END], FrameError::Short(2)),
            (vec![START, 1, 2, 3], FrameError::Truncated(3)),
            (vec![START, ESCAPE, 0x01], FrameError::BadEscape(0x01)),
            (vec![START, ESCAPE, END], FrameError::BadEscape(END)),
            (
                {
                    let body = [0u8, 1, 0x55, 0];
                    let mut v = vec![START];
                    v.extend_from_slice(&body);
                    v.push(checksum(&body));
                    v.push(END);
                    v
                },
                FrameError::UnknownFunction(0x55),
            ),
            (
                {
                    let body = [0u8, 1, func::SPEAKER, 1, 7];
                    let mut v = vec![START];
                    v.extend_from_slice(&body);
                    v.push(checksum(&body));
                    v.push(END);
                    v
                },
                FrameError::BadData {
                    func: func::SPEAKER,
                    why: "speaker 7, expected 0 or 1".into(),
                },
            ),
            (
                {
                    let body = [0u8, 1, func::QUERY, 3];
                    let mut v = vec![START];
                    v.extend_from_slice(&body);
                    v.push(checksum(&body));
                    v.push(END);
                    v
                },
                FrameError::Length {
                    declared: 3,
                    actual: 0,
                },
            ),
            (
                {
                    let mut v = vec![START];
                    v.extend(std::iter::repeat_n(1u8, MAX_BODY + 10));
                    v.push(END);
                    v
                },
                FrameError::TooLong,
            ),
        ];
        for (bytes, err) in cases {
            let mut d = Decoder::new();
            let mut all = bytes.clone();
            all.extend(good.encode());
            let out: Vec<_> = d.feed(&all).collect();
            assert_eq!(
                out,
                vec![Err(err.clone()), Ok(good.clone())],
                "{bytes:02x?}"
            );
        }
    }

    #[test]
    fn control_frames_round_trip() {
        let controls = [
            Control::Speaker { on: false },
            Control::Extinguish {
                agent: Agent::Powder,
            },
            Control::Extinguish {
                agent: Agent::Water,
            },
            Control::Thresholds(NodeThresholds {
                temperature_c: 57.0,
                co_ppm: 50.0,
                smoke_pct_m: 5.0,
                flame: 100,
            }),
            Control::Interval { seconds: 2 },
            Control::Test,
        ];
        for c in controls {
            let f = Frame::Control {
                addr: BROADCAST,
                control: c,
            };
            assert_eq!(
                Decoder::new().feed(&f.encode()).collect::<Vec<_>>(),
                vec![Ok(f)]
            );
        }
        let ack = Frame::ControlAck {
            addr: 9,
            status: Status::Unreachable,
            func: func::EXTINGUISH,
        };
        assert_eq!(
            Decoder::new().feed(&ack.encode()).collect::<Vec<_>>(),
            vec![Ok(ack)]
        );
    }
}
