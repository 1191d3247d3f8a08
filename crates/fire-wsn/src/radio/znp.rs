//! TI Z-Stack ZNP over UART: the Monitor and Test (MT) API, as in TI's *Z-Stack Monitor and
//! Test API* (SWRA198), §2 "Physical interface" / "General frame format", and the *CC2530 ZNP
//! Interface Specification* (SWRA312).
//!
//! ```text
//! SOF 0xFE | LEN | CMD0 | CMD1 | DATA[LEN] | FCS
//! ```
//! - `LEN`: the number of data bytes, at most [`MAX_DATA`];
//! - `CMD0`: bits 7-5 the type (1 `SREQ`, 2 `AREQ`, 3 `SRSP`), bits 4-0 the subsystem (1 `SYS`,
//!   4 `AF`, 5 `ZDO`); `CMD1`: the command ID;
//! - `FCS`: the XOR of `LEN`, `CMD0`, `CMD1` and the data.
//!
//! There is no escaping: `0xFE` may occur inside a frame. The decoder therefore keeps the
//! bytes of a frame whose length is impossible or whose FCS fails and looks for the next start
//! of frame *inside* them, so a frame that began in the middle of garbage is still found.
//! Multi-byte fields are little endian.
use super::wire::{Fields, WireDecoder, WireError};

/// Start of frame.
pub const SOF: u8 = 0xFE;
/// Largest data field (SWRA198 §2.1.1: 250 bytes).
pub const MAX_DATA: usize = 250;
/// Bytes around the data: SOF, LEN, CMD0, CMD1, FCS.
const OVERHEAD: usize = 5;

/// `CMD0` values (type | subsystem) and `CMD1` IDs of the commands used here.
pub mod cmd {
    /// `SREQ` to `SYS`.
    pub const SREQ_SYS: u8 = 0x21;
    /// `SRSP` from `SYS`.
    pub const SRSP_SYS: u8 = 0x61;
    /// `AREQ` to/from `SYS`.
    pub const AREQ_SYS: u8 = 0x41;
    /// `SREQ` to `AF`.
    pub const SREQ_AF: u8 = 0x24;
    /// `SRSP` from `AF`.
    pub const SRSP_AF: u8 = 0x64;
    /// `AREQ` from `AF`.
    pub const AREQ_AF: u8 = 0x44;
    /// `AREQ` from `ZDO`.
    pub const AREQ_ZDO: u8 = 0x45;
    /// `SYS_PING` (`SREQ`/`SRSP`).
    pub const SYS_PING: u8 = 0x01;
    /// `SYS_RESET_REQ` (`AREQ`).
    pub const SYS_RESET_REQ: u8 = 0x00;
    /// `SYS_RESET_IND` (`AREQ`).
    pub const SYS_RESET_IND: u8 = 0x80;
    /// `AF_REGISTER` (`SREQ`/`SRSP`).
    pub const AF_REGISTER: u8 = 0x00;
    /// `AF_DATA_REQUEST` (`SREQ`/`SRSP`).
    pub const AF_DATA_REQUEST: u8 = 0x01;
    /// `AF_DATA_CONFIRM` (`AREQ`).
    pub const AF_DATA_CONFIRM: u8 = 0x80;
    /// `AF_INCOMING_MSG` (`AREQ`).
    pub const AF_INCOMING_MSG: u8 = 0x81;
    /// `ZDO_STATE_CHANGE_IND` (`AREQ`).
    pub const ZDO_STATE_CHANGE_IND: u8 = 0xC0;
}

/// Status codes (SWRA198, "Status values").
pub mod status {
    /// Success.
    pub const SUCCESS: u8 = 0x00;
    /// Invalid parameter.
    pub const INVALID_PARAMETER: u8 = 0x02;
    /// The endpoint is not registered (`afStatus_INVALID_PARAMETER` is what Z-Stack answers
    /// for an unknown source endpoint).
    pub const NOT_REGISTERED: u8 = INVALID_PARAMETER;
    /// APS: no acknowledgement from the destination.
    pub const APS_NO_ACK: u8 = 0xB7;
    /// NWK: no route.
    pub const NWK_NO_ROUTE: u8 = 0xCD;
    /// MAC: no acknowledgement.
    pub const MAC_NO_ACK: u8 = 0xE9;
}

/// The application endpoint the paper's frames use over ZNP (a manufacturer-specific
/// cluster of the Home Automation profile).
pub const ZNP_ENDPOINT: u8 = 1;
/// Profile (Zigbee Home Automation).
pub const ZNP_PROFILE: u16 = 0x0104;
/// Device ID (IAS Zone).
pub const ZNP_DEVICE: u16 = 0x0402;
/// Cluster carrying the paper's frames (manufacturer-specific range 0xFC00-0xFFFF).
pub const ZNP_CLUSTER: u16 = 0xFC00;
/// Radius of a ZNP data request (hops).
pub const ZNP_RADIUS: u8 = 30;

/// `ZDO_STATE_CHANGE_IND` state: started as the coordinator (`DEV_ZB_COORD`).
pub const DEV_ZB_COORD: u8 = 0x09;
/// `AF_DATA_REQUEST` option: request an APS acknowledgement (`AF_ACK_REQUEST`).
pub const AF_ACK_REQUEST: u8 = 0x10;

/// One MT frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Mt {
    /// `SYS_PING` request.
    SysPing,
    /// `SYS_PING` response: the capabilities bit map (which subsystems the build has).
    SysPingRsp {
        /// Capabilities.
        capabilities: u16,
    },
    /// `SYS_RESET_REQ`: 0 target reset, 1 serial bootloader.
    SysResetReq {
        /// Reset type.
        kind: u8,
    },
    /// `SYS_RESET_IND`: the device has reset (every registration is lost).
    SysResetInd {
        /// 0 power-up, 1 external, 2 watchdog.
        reason: u8,
        /// Transport revision, product, major, minor, hardware revision.
        version: [u8; 5],
    },
    /// `AF_REGISTER`: an application endpoint.
    AfRegister {
        /// Endpoint (1-240).
        endpoint: u8,
        /// Application profile.
        profile: u16,
        /// Device ID.
        device: u16,
        /// Device version.
        version: u8,
        /// Latency requirement (0: none).
        latency: u8,
        /// Input clusters.
        inputs: Vec<u16>,
        /// Output clusters.
        outputs: Vec<u16>,
    },
    /// `AF_REGISTER` response.
    AfRegisterRsp {
        /// Status.
        status: u8,
    },
    /// `AF_DATA_REQUEST`: send `data` over the radio.
    AfDataRequest {
        /// Destination network address (`0xFFFF`: every device).
        dst: u16,
        /// Destination endpoint.
        dst_endpoint: u8,
        /// Source endpoint (registered).
        src_endpoint: u8,
        /// Cluster.
        cluster: u16,
        /// Transaction ID: correlates the `AF_DATA_CONFIRM`.
        transaction: u8,
        /// Options ([`AF_ACK_REQUEST`]).
        options: u8,
        /// Radius (hops).
        radius: u8,
        /// Payload (at most 128 bytes for `AF_DATA_REQUEST`).
        data: Vec<u8>,
    },
    /// `AF_DATA_REQUEST` response: whether the request was queued.
    AfDataRequestRsp {
        /// Status.
        status: u8,
    },
    /// `AF_DATA_CONFIRM`: the fate of a data request.
    AfDataConfirm {
        /// Status ([`status`]).
        status: u8,
        /// Endpoint.
        endpoint: u8,
        /// The request's transaction ID.
        transaction: u8,
    },
    /// `AF_INCOMING_MSG`: data received.
    AfIncomingMsg {
        /// Group (0 if none).
        group: u16,
        /// Cluster.
        cluster: u16,
        /// The sender's network address.
        src: u16,
        /// The sender's endpoint.
        src_endpoint: u8,
        /// Our endpoint.
        dst_endpoint: u8,
        /// Sent as a broadcast.
        broadcast: bool,
        /// Link quality.
        link_quality: u8,
        /// Security used.
        security: bool,
        /// Timestamp (MAC ticks).
        timestamp: u32,
        /// Transaction sequence number.
        sequence: u8,
        /// Payload.
        data: Vec<u8>,
    },
    /// `ZDO_STATE_CHANGE_IND`: the device's network state ([`DEV_ZB_COORD`]).
    ZdoStateChangeInd {
        /// State.
        state: u8,
    },
    /// A command not used here.
    Other {
        /// `CMD0`.
        cmd0: u8,
        /// `CMD1`.
        cmd1: u8,
        /// Data.
        data: Vec<u8>,
    },
}

fn fcs(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0, |x, &b| x ^ b)
}

impl Mt {
    /// `CMD0`, `CMD1`.
    pub fn command(&self) -> (u8, u8) {
        use cmd::*;
        match self {
            Mt::SysPing => (SREQ_SYS, SYS_PING),
            Mt::SysPingRsp { .. } => (SRSP_SYS, SYS_PING),
            Mt::SysResetReq { .. } => (AREQ_SYS, SYS_RESET_REQ),
            Mt::SysResetInd { .. } => (AREQ_SYS, SYS_RESET_IND),
            Mt::AfRegister { .. } => (SREQ_AF, AF_REGISTER),
            Mt::AfRegisterRsp { .. } => (SRSP_AF, AF_REGISTER),
            Mt::AfDataRequest { .. } => (SREQ_AF, AF_DATA_REQUEST),
            Mt::AfDataRequestRsp { .. } => (SRSP_AF, AF_DATA_REQUEST),
            Mt::AfDataConfirm { .. } => (AREQ_AF, AF_DATA_CONFIRM),
            Mt::AfIncomingMsg { .. } => (AREQ_AF, AF_INCOMING_MSG),
            Mt::ZdoStateChangeInd { .. } => (AREQ_ZDO, ZDO_STATE_CHANGE_IND),
            Mt::Other { cmd0, cmd1, .. } => (*cmd0, *cmd1),
        }
    }

    /// The data field.
    pub fn data(&self) -> Vec<u8> {
        let mut d = Vec::new();
        match self {
            Mt::SysPing => {}
            Mt::SysPingRsp { capabilities } => d.extend_from_slice(&capabilities.to_le_bytes()),
            Mt::SysResetReq { kind } => d.push(*kind),
            Mt::SysResetInd { reason, version } => {
                d.push(*reason);
                d.extend_from_slice(version);
            }
            Mt::AfRegister {
                endpoint,
                profile,
                device,
                version,
                latency,
                inputs,
                outputs,
            } => {
                d.push(*endpoint);
                d.extend_from_slice(&profile.to_le_bytes());
                d.extend_from_slice(&device.to_le_bytes());
                d.extend_from_slice(&[*version, *latency]);
                for list in [inputs, outputs] {
                    d.push(list.len() as u8);
                    for c in list.iter() {
                        d.extend_from_slice(&c.to_le_bytes());
                    }
                }
            }
            Mt::AfRegisterRsp { status }
            | Mt::AfDataRequestRsp { status }
            | Mt::ZdoStateChangeInd { state: status } => d.push(*status),
            Mt::AfDataRequest {
                dst,
                dst_endpoint,
                src_endpoint,
                cluster,
                transaction,
                options,
                radius,
                data,
            } => {
                d.extend_from_slice(&dst.to_le_bytes());
                d.extend_from_slice(&[*dst_endpoint, *src_endpoint]);
                d.extend_from_slice(&cluster.to_le_bytes());
                d.extend_from_slice(&[*transaction, *options, *radius, data.len() as u8]);
                d.extend_from_slice(data);
            }
            Mt::AfDataConfirm {
                status,
                endpoint,
                transaction,
            } => d.extend_from_slice(&[*status, *endpoint, *transaction]),
            Mt::AfIncomingMsg {
                group,
                cluster,
                src,
                src_endpoint,
                dst_endpoint,
                broadcast,
                link_quality,
                security,
                timestamp,
                sequence,
                data,
            } => {
                d.extend_from_slice(&group.to_le_bytes());
                d.extend_from_slice(&cluster.to_le_bytes());
                d.extend_from_slice(&src.to_le_bytes());
                d.extend_from_slice(&[
                    *src_endpoint,
                    *dst_endpoint,
                    u8::from(*broadcast),
                    *link_quality,
                    u8::from(*security),
                ]);
                d.extend_from_slice(&timestamp.to_le_bytes());
                d.extend_from_slice(&[*sequence, data.len() as u8]);
                d.extend_from_slice(data);
            }
            Mt::Other { data, .. } => d.extend_from_slice(data),
        }
        d
    }

    /// Appends the frame to `out`. A data field longer than [`MAX_DATA`] is cut there (no
    /// frame built here has one).
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let mut d = self.data();
        d.truncate(MAX_DATA);
        let (c0, c1) = self.command();
        let start = out.len();
        out.extend_from_slice(&[SOF, d.len() as u8, c0, c1]);
        out.extend_from_slice(&d);
        let f = fcs(&out[start + 1..]);
        out.push(f);
    }

    /// The frame's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut v = Vec::new();
        self.encode_into(&mut v);
        v
    }

    /// Parses `CMD0`, `CMD1` and the data (FCS already checked).
    pub fn parse(c0: u8, c1: u8, data: &[u8]) -> Result<Mt, WireError> {
        use cmd::*;
        let name = match (c0, c1) {
            (SREQ_SYS, SYS_PING) => "SYS_PING",
            (SRSP_SYS, SYS_PING) => "SYS_PING response",
            (AREQ_SYS, SYS_RESET_REQ) => "SYS_RESET_REQ",
            (AREQ_SYS, SYS_RESET_IND) => "SYS_RESET_IND",
            (SREQ_AF, AF_REGISTER) => "AF_REGISTER",
            (SRSP_AF, AF_REGISTER) => "AF_REGISTER response",
            (SREQ_AF, AF_DATA_REQUEST) => "AF_DATA_REQUEST",
            (SRSP_AF, AF_DATA_REQUEST) => "AF_DATA_REQUEST response",
            (AREQ_AF, AF_DATA_CONFIRM) => "AF_DATA_CONFIRM",
            (AREQ_AF, AF_INCOMING_MSG) => "AF_INCOMING_MSG",
            (AREQ_ZDO, ZDO_STATE_CHANGE_IND) => "ZDO_STATE_CHANGE_IND",
            _ => {
                return Ok(Mt::Other {
                    cmd0: c0,
                    cmd1: c1,
                    data: data.to_vec(),
                });
            }
        };
        let mut f = Fields::new(name, data);
        let m = match (c0, c1) {
            (SREQ_SYS, SYS_PING) => Mt::SysPing,
            (SRSP_SYS, SYS_PING) => Mt::SysPingRsp {
                capabilities: f.le16()?,
            },
            (AREQ_SYS, SYS_RESET_REQ) => Mt::SysResetReq { kind: f.u8()? },
            (AREQ_SYS, SYS_RESET_IND) => {
                let reason = f.u8()?;
                let mut version = [0u8; 5];
                version.copy_from_slice(f.bytes(5)?);
                Mt::SysResetInd { reason, version }
            }
            (SREQ_AF, AF_REGISTER) => {
                let endpoint = f.u8()?;
                let profile = f.le16()?;
                let device = f.le16()?;
                let version = f.u8()?;
                let latency = f.u8()?;
                let list = |f: &mut Fields<'_>| -> Result<Vec<u16>, WireError> {
                    let n = f.u8()?;
                    (0..n).map(|_| f.le16()).collect()
                };
                let inputs = list(&mut f)?;
                let outputs = list(&mut f)?;
                Mt::AfRegister {
                    endpoint,
                    profile,
                    device,
                    version,
                    latency,
                    inputs,
                    outputs,
                }
            }
            (SRSP_AF, AF_REGISTER) => Mt::AfRegisterRsp { status: f.u8()? },
            (SREQ_AF, AF_DATA_REQUEST) => {
                let dst = f.le16()?;
                let dst_endpoint = f.u8()?;
                let src_endpoint = f.u8()?;
                let cluster = f.le16()?;
                let transaction = f.u8()?;
                let options = f.u8()?;
                let radius = f.u8()?;
                let len = f.u8()?;
                Mt::AfDataRequest {
                    dst,
                    dst_endpoint,
                    src_endpoint,
                    cluster,
                    transaction,
                    options,
                    radius,
                    data: f.bytes(usize::from(len))?.to_vec(),
                }
            }
            (SRSP_AF, AF_DATA_REQUEST) => Mt::AfDataRequestRsp { status: f.u8()? },
            (AREQ_AF, AF_DATA_CONFIRM) => Mt::AfDataConfirm {
                status: f.u8()?,
                endpoint: f.u8()?,
                transaction: f.u8()?,
            },
            (AREQ_AF, AF_INCOMING_MSG) => {
                let group = f.le16()?;
                let cluster = f.le16()?;
                let src = f.le16()?;
                let src_endpoint = f.u8()?;
                let dst_endpoint = f.u8()?;
                let broadcast = f.u8()? != 0;
                let link_quality = f.u8()?;
                let security = f.u8()? != 0;
                let t = f.bytes(4)?;
                let timestamp = u32::from_le_bytes([t[0], t[1], t[2], t[3]]);
                let sequence = f.u8()?;
                let len = f.u8()?;
                Mt::AfIncomingMsg {
                    group,
                    cluster,
                    src,
                    src_endpoint,
                    dst_endpoint,
                    broadcast,
                    link_quality,
                    security,
                    timestamp,
                    sequence,
                    data: f.bytes(usize::from(len))?.to_vec(),
                }
            }
            (AREQ_ZDO, ZDO_STATE_CHANGE_IND) => Mt::ZdoStateChangeInd { state: f.u8()? },
            _ => unreachable!("named above"),
        };
        f.expect_end()?;
        Ok(m)
    }
}

/// The streaming MT decoder: it never panics and holds at most one frame's bytes
/// ([`MAX_DATA`] + 5).
///
/// ```
/// use fire_wsn::radio::WireDecoder;
/// use fire_wsn::radio::znp::{Decoder, Mt};
/// // a SYS_PING after two bytes of noise, one of them a false start of frame
/// let mut d = Decoder::default();
/// let out = d.feed(&[0x00, 0xFE, 0xFE, 0x00, 0x21, 0x01, 0x20]);
/// assert_eq!(out.len(), 2); // the false start declares 254 bytes (> 250), then the ping
/// assert_eq!(out[1], Ok(Mt::SysPing));
/// ```
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    buf: Vec<u8>,
    skipped: u64,
}

impl Decoder {
    /// Decodes what `buf` holds; pushes results.
    fn drain(&mut self, out: &mut Vec<Result<Mt, WireError>>) {
        loop {
            match self.buf.iter().position(|&b| b == SOF) {
                Some(0) => {}
                Some(i) => {
                    self.skipped += i as u64;
                    self.buf.drain(..i);
                }
                None => {
                    self.skipped += self.buf.len() as u64;
                    self.buf.clear();
                    return;
                }
            }
            let Some(&len) = self.buf.get(1) else { return };
            let len = usize::from(len);
            if len > MAX_DATA {
                out.push(Err(WireError::TooLong { len, max: MAX_DATA }));
                self.buf.remove(0);
                continue;
            }
            let n = len + OVERHEAD;
            if self.buf.len() < n {
                return;
            }
            let expected = fcs(&self.buf[1..n - 1]);
            let got = self.buf[n - 1];
            if expected != got {
                out.push(Err(WireError::Checksum { expected, got }));
                // the next frame may start inside this one
                self.buf.remove(0);
                continue;
            }
            out.push(Mt::parse(self.buf[2], self.buf[3], &self.buf[4..n - 1]));
            self.buf.drain(..n);
        }
    }
}

impl WireDecoder for Decoder {
    type Frame = Mt;
    /// Drops what is held, one byte at a time, decoding every frame found inside it: a false
    /// start of frame in garbage otherwise holds up to 255 following bytes (real frames among
    /// them) until its declared length is complete.
    fn expire(&mut self) -> Vec<Result<Mt, WireError>> {
        let mut out = Vec::new();
        while !self.buf.is_empty() {
            self.buf.remove(0);
            self.skipped += 1;
            self.drain(&mut out);
        }
        out
    }
    fn feed(&mut self, bytes: &[u8]) -> Vec<Result<Mt, WireError>> {
        let mut out = Vec::new();
        for &b in bytes {
            self.buf.push(b);
            self.drain(&mut out);
        }
        out
    }
    fn pending(&self) -> usize {
        self.buf.len()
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

    fn one(bytes: &[u8]) -> Mt {
        let out = Decoder::default().feed(bytes);
        assert_eq!(out.len(), 1, "{out:?}");
        out.into_iter().next().unwrap().unwrap()
    }

    /// SWRA198 §3.8.1.2 `SYS_PING` (no data; `SRSP` with the capabilities, little endian):
    /// the request/response pair as a CC2652P coordinator answers it (capabilities 0x0659:
    /// SYS, AF, ZDO, SAPI, UTIL, APP, ZOAD).
    #[test]
    fn sys_ping_is_the_documented_exchange() {
        assert_eq!(Mt::SysPing.encode(), hex("FE 00 21 01 20"));
        assert_eq!(
            one(&hex("FE 02 61 01 59 06 3D")),
            Mt::SysPingRsp {
                capabilities: 0x0659
            }
        );
    }

    /// The layouts of SWRA198 §3.2 (AF), §3.8 (SYS) and §3.12 (ZDO), field by field (the
    /// document gives layouts, not example bytes); each FCS below was computed outside this
    /// code (a Python XOR over LEN … data).
    #[test]
    fn frames_have_the_documented_layouts() {
        // SYS_RESET_REQ, type 0 (target reset): FE 01 41 00 00 40
        assert_eq!(
            Mt::SysResetReq { kind: 0 }.encode(),
            hex("FE 01 41 00 00 40")
        );
        // SYS_RESET_IND: reason 0 (power-up), transport 2, product 1, version 2.7.1, hw 0
        assert_eq!(
            one(&hex("FE 06 41 80 00 02 01 02 07 01 C0")),
            Mt::SysResetInd {
                reason: 0,
                version: [2, 1, 2, 7, 1]
            }
        );
        // AF_REGISTER endpoint 1, profile 0x0104, device 0x0402, v0, latency 0, one input
        // cluster 0xFC00, no output
        let reg = Mt::AfRegister {
            endpoint: 1,
            profile: 0x0104,
            device: 0x0402,
            version: 0,
            latency: 0,
            inputs: vec![0xFC00],
            outputs: vec![],
        };
        let reg_bytes = hex("FE 0B 24 00 01 04 01 02 04 00 00 01 00 FC 00 D0");
        assert_eq!(reg.encode(), reg_bytes);
        assert_eq!(one(&reg_bytes), reg);
        // AF_DATA_REQUEST to 0x1234, endpoints 1 → 1, cluster 0xFC00, transaction 7, APS ack,
        // radius 30, payload 01 02
        let req = Mt::AfDataRequest {
            dst: 0x1234,
            dst_endpoint: 1,
            src_endpoint: 1,
            cluster: 0xFC00,
            transaction: 7,
            options: AF_ACK_REQUEST,
            radius: 30,
            data: vec![1, 2],
        };
        let req_bytes = hex("FE 0C 24 01 34 12 01 01 00 FC 07 10 1E 02 01 02 FB");
        assert_eq!(req.encode(), req_bytes);
        assert_eq!(one(&req_bytes), req);
        // AF_DATA_CONFIRM success, endpoint 1, transaction 7
        assert_eq!(
            one(&hex("FE 03 44 80 00 01 07 C1")),
            Mt::AfDataConfirm {
                status: 0,
                endpoint: 1,
                transaction: 7
            }
        );
        // ZDO_STATE_CHANGE_IND DEV_ZB_COORD
        assert_eq!(
            one(&hex("FE 01 45 C0 09 8D")),
            Mt::ZdoStateChangeInd {
                state: DEV_ZB_COORD
            }
        );
        // AF_INCOMING_MSG from 0x1234 ep 1 to ep 1, cluster 0xFC00, unicast, LQI 0x80, no
        // security, timestamp 0x01020304, sequence 5, payload AA
        let inc = Mt::AfIncomingMsg {
            group: 0,
            cluster: 0xFC00,
            src: 0x1234,
            src_endpoint: 1,
            dst_endpoint: 1,
            broadcast: false,
            link_quality: 0x80,
            security: false,
            timestamp: 0x0102_0304,
            sequence: 5,
            data: vec![0xAA],
        };
        let inc_bytes = hex("FE 12 44 81 00 00 00 FC 34 12 01 01 00 80 00 04 03 02 01 05 01 AA 27");
        assert_eq!(inc.encode(), inc_bytes);
        assert_eq!(one(&inc_bytes), inc);
    }

    #[test]
    fn every_error_is_reported_and_the_next_frame_still_decodes() {
        let ping = Mt::SysPing.encode();
        let mut bad = Mt::AfDataConfirm {
            status: 0,
            endpoint: 1,
            transaction: 9,
        }
        .encode();
        *bad.last_mut().unwrap() ^= 0x55;
        // a corrupted frame with a good one starting right after its SOF's successor
        let mut input = bad.clone();
        input.extend(&ping);
        let out = Decoder::default().feed(&input);
        assert!(matches!(out[0], Err(WireError::Checksum { .. })), "{out:?}");
        assert_eq!(out.last(), Some(&Ok(Mt::SysPing)));
        // an impossible length
        let mut input = hex("FE FB 00");
        input.extend(&ping);
        let out = Decoder::default().feed(&input);
        assert_eq!(
            out,
            vec![
                Err(WireError::TooLong {
                    len: 251,
                    max: MAX_DATA
                }),
                Ok(Mt::SysPing)
            ]
        );
        // a ping whose first bytes were lost, then a ping: the remnant is skipped
        let mut d = Decoder::default();
        let mut input = ping[2..].to_vec();
        input.extend(&ping);
        assert_eq!(d.feed(&input), vec![Ok(Mt::SysPing)]);
        assert_eq!(d.skipped(), 3);
        // a known command with too little data
        let short = Mt::Other {
            cmd0: cmd::AREQ_AF,
            cmd1: cmd::AF_DATA_CONFIRM,
            data: vec![0, 1],
        }
        .encode();
        assert!(matches!(
            Decoder::default().feed(&short)[..],
            [Err(WireError::BadData {
                frame: "AF_DATA_CONFIRM",
                ..
            })]
        ));
        // a payload length beyond the frame
        let mut inc = hex("FE 12 44 81 00 00 00 FC 34 12 01 01 00 80 00 04 03 02 01 05 01 AA 27");
        inc[21] = 0xAB; // data byte
        inc[20] = 0x02; // len 2 but only one byte
        let f = fcs(&inc[1..inc.len() - 1]);
        *inc.last_mut().unwrap() = f;
        assert!(matches!(
            Decoder::default().feed(&inc)[..],
            [Err(WireError::BadData {
                frame: "AF_INCOMING_MSG",
                ..
            })]
        ));
    }
}
