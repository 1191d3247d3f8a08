//! Digi XBee API mode 2 (`AP = 2`, escaped), as in Digi's *XBee/XBee-PRO Zigbee RF Module
//! User Guide* (document 90000976) and *Digi XBee 3 Zigbee RF Module User Guide* (90001539),
//! chapter "API operation" / "Frame descriptions".
//!
//! ```text
//! 0x7E | LEN_hi LEN_lo | FRAME TYPE | FRAME DATA … | CHECKSUM
//!        '----------------- escaped ------------------------'
//! ```
//! - `LEN`: bytes from the frame type to the end of the frame data (the checksum excluded);
//! - `CHECKSUM` = `0xFF − (Σ frame type … frame data) mod 256`, over unescaped bytes;
//! - every byte after the start delimiter equal to `0x7E`, `0x7D`, `0x11` or `0x13` is sent as
//!   `0x7D, b ^ 0x20`, so a start delimiter never occurs inside a frame and the decoder finds
//!   the next frame after any garbage.
//!
//! Frames used ([`Api`]): `0x08` AT Command, `0x88` AT Command Response, `0x10` Transmit
//! Request, `0x8B` Transmit Status, `0x90` Receive Packet, `0x8A` Modem Status; any other
//! frame type decodes as [`Api::Other`] (the gateway ignores it). Multi-byte fields are big
//! endian.
use super::wire::{Fields, WireDecoder, WireError};

/// Start delimiter.
pub const START: u8 = 0x7E;
/// Escape: the next byte is XORed with `0x20`.
pub const ESCAPE: u8 = 0x7D;
/// 64-bit broadcast address (Transmit Request).
pub const BROADCAST64: u64 = 0xFFFF;
/// 64-bit address "unknown" (Transmit Request with a known 16-bit address; Receive Packet).
pub const UNKNOWN64: u64 = 0xFFFF_FFFF_FFFF_FFFF;
/// 16-bit address "unknown or broadcast".
pub const UNKNOWN16: u16 = 0xFFFE;
/// Largest frame (type + data) this decoder accepts: a fragmented Zigbee payload (255 bytes)
/// plus the longest header, with margin.
pub const MAX_FRAME: usize = 300;

/// Transmit Status delivery codes (user guide, "Transmit Status - 0x8B").
pub mod delivery {
    /// Success.
    pub const SUCCESS: u8 = 0x00;
    /// MAC ACK failure.
    pub const MAC_ACK_FAILURE: u8 = 0x01;
    /// Network ACK failure.
    pub const NETWORK_ACK_FAILURE: u8 = 0x21;
    /// Not joined to a network.
    pub const NOT_JOINED: u8 = 0x22;
    /// Address not found.
    pub const ADDRESS_NOT_FOUND: u8 = 0x24;
    /// Route not found.
    pub const ROUTE_NOT_FOUND: u8 = 0x25;
}

/// Modem Status codes (user guide, "Modem Status - 0x8A").
pub mod modem {
    /// Hardware reset.
    pub const HARDWARE_RESET: u8 = 0x00;
    /// Watchdog timer reset.
    pub const WATCHDOG_RESET: u8 = 0x01;
    /// Joined a network.
    pub const JOINED: u8 = 0x02;
    /// Coordinator started.
    pub const COORDINATOR_STARTED: u8 = 0x06;
}

/// Frame types.
pub mod frame_type {
    /// AT Command.
    pub const AT_COMMAND: u8 = 0x08;
    /// Transmit Request.
    pub const TRANSMIT_REQUEST: u8 = 0x10;
    /// AT Command Response.
    pub const AT_RESPONSE: u8 = 0x88;
    /// Modem Status.
    pub const MODEM_STATUS: u8 = 0x8A;
    /// Transmit Status.
    pub const TRANSMIT_STATUS: u8 = 0x8B;
    /// Receive Packet.
    pub const RECEIVE_PACKET: u8 = 0x90;
}

/// One API frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Api {
    /// `0x08`: read or set a parameter of the local module (`NI`, `ND`, `AI`, …).
    AtCommand {
        /// Correlates the response (0: no response).
        id: u8,
        /// Two ASCII letters.
        command: [u8; 2],
        /// Empty to read.
        parameter: Vec<u8>,
    },
    /// `0x88`: the answer to an AT command (node discovery answers once per node, then once
    /// with no data).
    AtResponse {
        /// The command's frame ID.
        id: u8,
        /// The command.
        command: [u8; 2],
        /// 0 OK, 1 error, 2 invalid command, 3 invalid parameter.
        status: u8,
        /// The value read (or a discovered node, [`NodeInfo`]).
        data: Vec<u8>,
    },
    /// `0x10`: send `data` over the radio.
    TransmitRequest {
        /// Correlates the Transmit Status (0: none).
        id: u8,
        /// Destination, [`BROADCAST64`] for every node, [`UNKNOWN64`] when only `dest16` is
        /// known.
        dest64: u64,
        /// Destination network address, [`UNKNOWN16`] if unknown or broadcast.
        dest16: u16,
        /// Broadcast radius (0: the maximum).
        radius: u8,
        /// Transmit options.
        options: u8,
        /// RF payload.
        data: Vec<u8>,
    },
    /// `0x8B`: the fate of a Transmit Request.
    TransmitStatus {
        /// The request's frame ID.
        id: u8,
        /// The destination's network address (as delivered).
        dest16: u16,
        /// Transmit retries.
        retries: u8,
        /// [`delivery`] code.
        delivery: u8,
        /// Discovery status.
        discovery: u8,
    },
    /// `0x90`: RF data received.
    ReceivePacket {
        /// The sender's 64-bit address.
        src64: u64,
        /// The sender's network address.
        src16: u16,
        /// Receive options (0x01 acknowledged, 0x02 broadcast, 0x40 from an end device).
        options: u8,
        /// RF payload.
        data: Vec<u8>,
    },
    /// `0x8A`: a module event ([`modem`]).
    ModemStatus {
        /// The code.
        status: u8,
    },
    /// A frame type not used here.
    Other {
        /// Its type.
        frame_type: u8,
        /// Its data.
        data: Vec<u8>,
    },
}

/// A node found by `ND` (Zigbee node discovery answer: `MY`, `SH`, `SL`, `NI`, parent, device
/// type, status, profile, manufacturer).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// Network address.
    pub addr16: u16,
    /// 64-bit address (`SH` `SL`).
    pub addr64: u64,
    /// Node identifier string.
    pub name: String,
    /// Parent's network address (`0xFFFE` for the coordinator and routers).
    pub parent: u16,
    /// 0 coordinator, 1 router, 2 end device.
    pub device_type: u8,
    /// Profile ID.
    pub profile: u16,
    /// Manufacturer ID.
    pub manufacturer: u16,
}

impl NodeInfo {
    /// The `ND` response data.
    pub fn encode(&self) -> Vec<u8> {
        let mut d = Vec::with_capacity(20 + self.name.len());
        d.extend_from_slice(&self.addr16.to_be_bytes());
        d.extend_from_slice(&self.addr64.to_be_bytes());
        d.extend_from_slice(self.name.as_bytes());
        d.push(0);
        d.extend_from_slice(&self.parent.to_be_bytes());
        d.push(self.device_type);
        d.push(0);
        d.extend_from_slice(&self.profile.to_be_bytes());
        d.extend_from_slice(&self.manufacturer.to_be_bytes());
        d
    }

    /// Parses `ND` response data (optional trailing `DD` and RSSI are ignored).
    pub fn decode(data: &[u8]) -> Result<Self, WireError> {
        let mut f = Fields::new("ND response", data);
        let addr16 = f.be16()?;
        let addr64 = f.be64()?;
        let rest = f.rest();
        let Some(nul) = rest.iter().position(|&b| b == 0) else {
            return Err(WireError::BadData {
                frame: "ND response",
                why: "node identifier without its terminating 0".into(),
            });
        };
        let name = String::from_utf8_lossy(&rest[..nul]).into_owned();
        let mut f = Fields::new("ND response", &rest[nul + 1..]);
        let parent = f.be16()?;
        let device_type = f.u8()?;
        let _status = f.u8()?;
        let profile = f.be16()?;
        let manufacturer = f.be16()?;
        Ok(NodeInfo {
            addr16,
            addr64,
            name,
            parent,
            device_type,
            profile,
            manufacturer,
        })
    }
}

fn checksum(bytes: &[u8]) -> u8 {
    0xFF - bytes.iter().fold(0u8, |s, &b| s.wrapping_add(b))
}

fn needs_escape(b: u8) -> bool {
    matches!(b, 0x7E | 0x7D | 0x11 | 0x13)
}

impl Api {
    /// Its frame type.
    pub fn frame_type(&self) -> u8 {
        match self {
            Api::AtCommand { .. } => frame_type::AT_COMMAND,
            Api::AtResponse { .. } => frame_type::AT_RESPONSE,
            Api::TransmitRequest { .. } => frame_type::TRANSMIT_REQUEST,
            Api::TransmitStatus { .. } => frame_type::TRANSMIT_STATUS,
            Api::ReceivePacket { .. } => frame_type::RECEIVE_PACKET,
            Api::ModemStatus { .. } => frame_type::MODEM_STATUS,
            Api::Other { frame_type, .. } => *frame_type,
        }
    }

    /// Frame type and frame data, unescaped.
    pub fn frame_data(&self) -> Vec<u8> {
        let mut d = vec![self.frame_type()];
        match self {
            Api::AtCommand {
                id,
                command,
                parameter,
            } => {
                d.push(*id);
                d.extend_from_slice(command);
                d.extend_from_slice(parameter);
            }
            Api::AtResponse {
                id,
                command,
                status,
                data,
            } => {
                d.push(*id);
                d.extend_from_slice(command);
                d.push(*status);
                d.extend_from_slice(data);
            }
            Api::TransmitRequest {
                id,
                dest64,
                dest16,
                radius,
                options,
                data,
            } => {
                d.push(*id);
                d.extend_from_slice(&dest64.to_be_bytes());
                d.extend_from_slice(&dest16.to_be_bytes());
                d.push(*radius);
                d.push(*options);
                d.extend_from_slice(data);
            }
            Api::TransmitStatus {
                id,
                dest16,
                retries,
                delivery,
                discovery,
            } => {
                d.push(*id);
                d.extend_from_slice(&dest16.to_be_bytes());
                d.extend_from_slice(&[*retries, *delivery, *discovery]);
            }
            Api::ReceivePacket {
                src64,
                src16,
                options,
                data,
            } => {
                d.extend_from_slice(&src64.to_be_bytes());
                d.extend_from_slice(&src16.to_be_bytes());
                d.push(*options);
                d.extend_from_slice(data);
            }
            Api::ModemStatus { status } => d.push(*status),
            Api::Other { data, .. } => d.extend_from_slice(data),
        }
        d
    }

    /// Appends the frame, escaped (API mode 2), to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let fd = self.frame_data();
        let len = (fd.len() as u16).to_be_bytes();
        let ck = checksum(&fd);
        out.push(START);
        for &b in len.iter().chain(&fd).chain(std::iter::once(&ck)) {
            if needs_escape(b) {
                out.push(ESCAPE);
                out.push(b ^ 0x20);
            } else {
                out.push(b);
            }
        }
    }

    /// The frame's bytes, escaped.
    pub fn encode(&self) -> Vec<u8> {
        let mut v = Vec::new();
        self.encode_into(&mut v);
        v
    }

    /// Parses a frame type and its data (unescaped, checksum already checked).
    pub fn parse(fd: &[u8]) -> Result<Api, WireError> {
        let (&t, rest) = fd.split_first().ok_or(WireError::Empty)?;
        let two = |f: &mut Fields<'_>| -> Result<[u8; 2], WireError> {
            let b = f.bytes(2)?;
            Ok([b[0], b[1]])
        };
        Ok(match t {
            frame_type::AT_COMMAND => {
                let mut f = Fields::new("AT Command", rest);
                Api::AtCommand {
                    id: f.u8()?,
                    command: two(&mut f)?,
                    parameter: f.rest().to_vec(),
                }
            }
            frame_type::AT_RESPONSE => {
                let mut f = Fields::new("AT Command Response", rest);
                Api::AtResponse {
                    id: f.u8()?,
                    command: two(&mut f)?,
                    status: f.u8()?,
                    data: f.rest().to_vec(),
                }
            }
            frame_type::TRANSMIT_REQUEST => {
                let mut f = Fields::new("Transmit Request", rest);
                Api::TransmitRequest {
                    id: f.u8()?,
                    dest64: f.be64()?,
                    dest16: f.be16()?,
                    radius: f.u8()?,
                    options: f.u8()?,
                    data: f.rest().to_vec(),
                }
            }
            frame_type::TRANSMIT_STATUS => {
                let mut f = Fields::new("Transmit Status", rest);
                let s = Api::TransmitStatus {
                    id: f.u8()?,
                    dest16: f.be16()?,
                    retries: f.u8()?,
                    delivery: f.u8()?,
                    discovery: f.u8()?,
                };
                f.expect_end()?;
                s
            }
            frame_type::RECEIVE_PACKET => {
                let mut f = Fields::new("Receive Packet", rest);
                Api::ReceivePacket {
                    src64: f.be64()?,
                    src16: f.be16()?,
                    options: f.u8()?,
                    data: f.rest().to_vec(),
                }
            }
            frame_type::MODEM_STATUS => {
                let mut f = Fields::new("Modem Status", rest);
                let s = Api::ModemStatus { status: f.u8()? };
                f.expect_end()?;
                s
            }
            other => Api::Other {
                frame_type: other,
                data: rest.to_vec(),
            },
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Skipping bytes until a start delimiter.
    Hunt,
    /// Expecting the length's high byte.
    LenHi,
    /// Expecting the length's low byte.
    LenLo(u8),
    /// Frame data, `usize` bytes still to come, then the checksum.
    Data(usize),
    /// Expecting the checksum.
    Checksum,
    /// Too long: skipping until the next start delimiter.
    Overflow,
}

/// The streaming decoder of API mode 2: it never panics and holds at most [`MAX_FRAME`] bytes.
///
/// ```
/// use fire_wsn::radio::WireDecoder;
/// use fire_wsn::radio::xbee::{Api, Decoder};
/// // user guide 90000976, "Modem Status - 0x8A": coordinator started, after line noise
/// let mut d = Decoder::default();
/// let out = d.feed(&[0x13, 0x00, 0x7E, 0x00, 0x02, 0x8A, 0x06, 0x6F]);
/// assert_eq!(out, vec![Ok(Api::ModemStatus { status: 6 })]);
/// assert_eq!(d.skipped(), 2);
/// ```
#[derive(Debug, Clone)]
pub struct Decoder {
    state: State,
    escaped: bool,
    data: Vec<u8>,
    skipped: u64,
}

impl Default for Decoder {
    fn default() -> Self {
        Self {
            state: State::Hunt,
            escaped: false,
            data: Vec::with_capacity(MAX_FRAME),
            skipped: 0,
        }
    }
}

impl Decoder {
    /// One byte in; a frame or an error when one completes.
    pub fn push(&mut self, raw: u8) -> Option<Result<Api, WireError>> {
        if raw == START {
            let was = self.state;
            let held = self.data.len();
            self.state = State::LenHi;
            self.escaped = false;
            self.data.clear();
            return match was {
                State::Hunt | State::Overflow => None,
                _ => Some(Err(WireError::Truncated(held))),
            };
        }
        if matches!(self.state, State::Hunt | State::Overflow) {
            self.skipped += 1;
            return None;
        }
        if raw == ESCAPE && !self.escaped {
            self.escaped = true;
            return None;
        }
        let b = if self.escaped {
            self.escaped = false;
            let v = raw ^ 0x20;
            if !needs_escape(v) {
                self.state = State::Hunt;
                self.data.clear();
                return Some(Err(WireError::BadEscape(raw)));
            }
            v
        } else {
            raw
        };
        match self.state {
            State::LenHi => {
                self.state = State::LenLo(b);
                None
            }
            State::LenLo(hi) => {
                let len = usize::from(u16::from_be_bytes([hi, b]));
                if len == 0 {
                    self.state = State::Hunt;
                    return Some(Err(WireError::Empty));
                }
                if len > MAX_FRAME {
                    self.state = State::Overflow;
                    return Some(Err(WireError::TooLong {
                        len,
                        max: MAX_FRAME,
                    }));
                }
                self.state = State::Data(len);
                None
            }
            State::Data(n) => {
                self.data.push(b);
                self.state = if n == 1 {
                    State::Checksum
                } else {
                    State::Data(n - 1)
                };
                None
            }
            State::Checksum => {
                self.state = State::Hunt;
                let expected = checksum(&self.data);
                let r = if expected == b {
                    Api::parse(&self.data)
                } else {
                    Err(WireError::Checksum { expected, got: b })
                };
                self.data.clear();
                Some(r)
            }
            State::Hunt | State::Overflow => unreachable!("handled above"),
        }
    }
}

impl WireDecoder for Decoder {
    type Frame = Api;
    fn feed(&mut self, bytes: &[u8]) -> Vec<Result<Api, WireError>> {
        bytes.iter().filter_map(|&b| self.push(b)).collect()
    }
    fn pending(&self) -> usize {
        self.data.len()
    }
    fn skipped(&self) -> u64 {
        self.skipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|h| u8::from_str_radix(h, 16).unwrap())
            .collect()
    }

    fn one(bytes: &[u8]) -> Api {
        let out = Decoder::default().feed(bytes);
        assert_eq!(out.len(), 1, "{out:?}");
        out.into_iter().next().unwrap().unwrap()
    }

    /// Digi 90000976, "Zigbee Transmit Request - 0x10": to 0x0013A200400A0127, 16-bit address
    /// unknown, payload "TxData0A"; the guide prints it unescaped (AP = 1) and escaped
    /// (AP = 2: the 0x13 of the address and of the checksum become 7D 33).
    #[test]
    fn transmit_request_is_the_user_guides_example() {
        let escaped = hex(
            "7E 00 16 10 01 00 7D 33 A2 00 40 0A 01 27 FF FE 00 00 54 78 44 61 74 61 30 41 7D 33",
        );
        let f = Api::TransmitRequest {
            id: 1,
            dest64: 0x0013_A200_400A_0127,
            dest16: UNKNOWN16,
            radius: 0,
            options: 0,
            data: b"TxData0A".to_vec(),
        };
        assert_eq!(f.encode(), escaped);
        assert_eq!(one(&escaped), f);
        let unescaped = hex("10 01 00 13 A2 00 40 0A 01 27 FF FE 00 00 54 78 44 61 74 61 30 41");
        assert_eq!(f.frame_data(), unescaped);
        assert_eq!(checksum(&unescaped), 0x13);
    }

    /// Digi 90001539 (XBee 3 Zigbee), "Receive Packet frame - 0x90": from 0x0013A20040522BAA,
    /// network address 0x7D84, acknowledged, "RxData", checksum 0x0D. The guide prints AP = 1;
    /// in mode 2 the 0x7D of the address is escaped. (The older guide 90000976 prints the
    /// length as 0x11; the 18 bytes make it 0x12, as 90001539 has it.)
    #[test]
    fn receive_packet_is_the_user_guides_example() {
        let escaped =
            hex("7E 00 12 90 00 7D 33 A2 00 40 52 2B AA 7D 5D 84 01 52 78 44 61 74 61 0D");
        let f = Api::ReceivePacket {
            src64: 0x0013_A200_4052_2BAA,
            src16: 0x7D84,
            options: 0x01,
            data: b"RxData".to_vec(),
        };
        assert_eq!(one(&escaped), f);
        assert_eq!(f.encode(), escaped);
    }

    /// Digi 90000976, "Zigbee Transmit Status - 0x8B": frame ID 1 to 0x7D84, no retries,
    /// success, address discovery (01), checksum 0x71.
    #[test]
    fn transmit_status_is_the_user_guides_example() {
        let escaped = hex("7E 00 07 8B 01 7D 5D 84 00 00 01 71");
        assert_eq!(
            one(&escaped),
            Api::TransmitStatus {
                id: 1,
                dest16: 0x7D84,
                retries: 0,
                delivery: delivery::SUCCESS,
                discovery: 1
            }
        );
    }

    /// Digi 90000976, "AT Command - 0x08" (NJ, frame ID 0x52, checksum 0x0D) and "AT Command
    /// Response - 0x88" (BD, frame ID 1, OK, checksum 0xF0).
    #[test]
    fn at_command_and_response_are_the_user_guides_examples() {
        let cmd = Api::AtCommand {
            id: 0x52,
            command: *b"NJ",
            parameter: vec![],
        };
        assert_eq!(cmd.encode(), hex("7E 00 04 08 52 4E 4A 0D"));
        assert_eq!(
            one(&hex("7E 00 05 88 01 42 44 00 F0")),
            Api::AtResponse {
                id: 1,
                command: *b"BD",
                status: 0,
                data: vec![]
            }
        );
    }

    #[test]
    fn node_discovery_answers_round_trip() {
        let n = NodeInfo {
            addr16: 0x0011,
            addr64: 0x0013_A200_4000_0011,
            name: "hall-3".into(),
            parent: 0x0001,
            device_type: 2,
            profile: 0xC105,
            manufacturer: 0x101E,
        };
        assert_eq!(NodeInfo::decode(&n.encode()), Ok(n.clone()));
        // with the optional DD and RSSI after it
        let mut longer = n.encode();
        longer.extend_from_slice(&[0, 0, 0, 0, 0x28]);
        assert_eq!(NodeInfo::decode(&longer), Ok(n));
        assert!(NodeInfo::decode(&[0, 1, 2]).is_err());
        assert!(NodeInfo::decode(&[0; 12]).is_err());
    }

    #[test]
    fn every_error_is_reported_and_the_next_frame_still_decodes() {
        let good = Api::ModemStatus { status: 6 }.encode();
        let mut bad_ck = good.clone();
        *bad_ck.last_mut().unwrap() ^= 1;
        let cases: Vec<(Vec<u8>, WireError)> = vec![
            (
                bad_ck,
                WireError::Checksum {
                    expected: 0x6F,
                    got: 0x6E,
                },
            ),
            (hex("7E 00 00"), WireError::Empty),
            (
                hex("7E 01 2D"),
                WireError::TooLong {
                    len: 301,
                    max: MAX_FRAME,
                },
            ),
            (hex("7E 00 02 7D 00"), WireError::BadEscape(0x00)),
            (hex("7E 00 03 8A"), WireError::Truncated(1)),
            (
                Api::TransmitRequest {
                    id: 0,
                    dest64: 0,
                    dest16: 0,
                    radius: 0,
                    options: 0,
                    data: vec![],
                }
                .encode()[..3]
                    .to_vec(),
                WireError::Truncated(0),
            ),
        ];
        for (bytes, err) in cases {
            let mut input = bytes.clone();
            input.extend(&good);
            let out = Decoder::default().feed(&input);
            assert_eq!(
                out,
                vec![Err(err), Ok(Api::ModemStatus { status: 6 })],
                "{bytes:02x?}"
            );
        }
        // a known type too short for its fields
        let short = [0x7E, 0x00, 0x02, 0x8B, 0x01, 0x73];
        assert!(matches!(
            Decoder::default().feed(&short)[..],
            [Err(WireError::BadData {
                frame: "Transmit Status",
                ..
            })]
        ));
        // an unknown type is a frame, not an error
        let route_record = Api::Other {
            frame_type: 0xA1,
            data: vec![1, 2, 3],
        };
        assert_eq!(one(&route_record.encode()), route_record);
    }
}
