//! The gateway's side of each coordinator protocol: what to send to start, to ask for
//! readings and to command a node, and what the coordinator's frames mean to the gateway.
use std::collections::{BTreeMap, BTreeSet};

use super::wire::{CoordinatorKind, WireDecoder};
use super::xbee::{self, Api};
use super::znp::{self, Mt, ZNP_CLUSTER, ZNP_DEVICE, ZNP_ENDPOINT, ZNP_PROFILE, ZNP_RADIUS};
use crate::frame::{self, BROADCAST, Control, Frame, Record, Status};

/// What a coordinator's frame means to the gateway.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Event {
    /// Readings (paper: part of a query's answer, `last` on its final part; otherwise one
    /// node's report).
    Records {
        /// The records.
        records: Vec<Record>,
        /// The paper's last part of an answer.
        last: bool,
    },
    /// A control frame's acknowledgement (by the paper coordinator, or by the node itself).
    Ack {
        /// Who acknowledges.
        addr: u16,
        /// The acknowledged function.
        func: u8,
        /// Its status.
        status: Status,
    },
    /// The fate of a radio transmission of a control frame (`token` from [`Host::control`]).
    Delivery {
        /// The transmission.
        token: u8,
        /// The coordinator's status code (0: delivered).
        code: u8,
    },
    /// The coordinator reset; its startup frames were queued again.
    Reset,
    /// A frame claiming to be from another node than the radio sender: dropped.
    Spoofed,
    /// Nothing the gateway acts on.
    Nothing,
}

/// What the gateway knows of the network and what it expects from the coordinator.
#[derive(Debug, Default)]
pub(crate) struct Host {
    kind: CoordinatorKind,
    paper: frame::Decoder,
    xbee: xbee::Decoder,
    znp: znp::Decoder,
    /// Nodes heard from or discovered, with their 64-bit address when known.
    nodes: BTreeMap<u16, u64>,
    /// Next frame ID / transaction number (1-255; 0 means "no answer" to an XBee).
    next_id: u8,
    /// ZNP: the data requests whose `SRSP` is awaited, oldest first (their tokens; `None` for a
    /// broadcast, which no command waits on).
    awaiting_srsp: std::collections::VecDeque<Option<u8>>,
}

impl Host {
    pub(crate) fn new(kind: CoordinatorKind) -> Self {
        Self {
            kind,
            next_id: 1,
            ..Self::default()
        }
    }

    /// Whether readings come as the answer to each poll (the paper) rather than as the
    /// nodes' own reports.
    pub(crate) fn polled(&self) -> bool {
        self.kind == CoordinatorKind::Paper
    }

    /// Whether a control frame is retried when its delivery fails or goes unanswered.
    pub(crate) fn retries(&self) -> bool {
        self.kind != CoordinatorKind::Paper
    }

    /// Nodes known to the gateway (heard from or discovered).
    pub(crate) fn known(&self) -> BTreeSet<u16> {
        self.nodes.keys().copied().collect()
    }

    fn id(&mut self) -> u8 {
        let id = self.next_id;
        self.next_id = self.next_id.checked_add(1).unwrap_or(1);
        id
    }

    /// Frames that bring the coordinator up (again, after a reset), then a query.
    pub(crate) fn startup(&mut self, out: &mut Vec<u8>) {
        match self.kind {
            CoordinatorKind::Paper => {}
            CoordinatorKind::Xbee => {
                for cmd in [*b"AI", *b"NI", *b"ND"] {
                    let id = self.id();
                    Api::AtCommand {
                        id,
                        command: cmd,
                        parameter: vec![],
                    }
                    .encode_into(out);
                }
                self.query(out);
            }
            CoordinatorKind::Znp => {
                Mt::SysPing.encode_into(out);
                Mt::AfRegister {
                    endpoint: ZNP_ENDPOINT,
                    profile: ZNP_PROFILE,
                    device: ZNP_DEVICE,
                    version: 0,
                    latency: 0,
                    inputs: vec![ZNP_CLUSTER],
                    outputs: vec![ZNP_CLUSTER],
                }
                .encode_into(out);
                self.query(out);
            }
        }
    }

    /// A query for every node's reading.
    pub(crate) fn query(&mut self, out: &mut Vec<u8>) {
        self.send(BROADCAST, &Frame::Query { addr: BROADCAST }, out);
    }

    /// A control frame; the token its delivery report will carry.
    pub(crate) fn control(&mut self, addr: u16, control: Control, out: &mut Vec<u8>) -> u8 {
        self.send(addr, &Frame::Control { addr, control }, out)
    }

    fn send(&mut self, addr: u16, f: &Frame, out: &mut Vec<u8>) -> u8 {
        match self.kind {
            CoordinatorKind::Paper => {
                f.encode_into(out);
                0
            }
            CoordinatorKind::Xbee => {
                let id = self.id();
                let (dest64, dest16) = if addr == BROADCAST {
                    (xbee::BROADCAST64, xbee::UNKNOWN16)
                } else {
                    (
                        self.nodes.get(&addr).copied().unwrap_or(xbee::UNKNOWN64),
                        addr,
                    )
                };
                Api::TransmitRequest {
                    id,
                    dest64,
                    dest16,
                    radius: 0,
                    options: 0,
                    data: f.body(),
                }
                .encode_into(out);
                id
            }
            CoordinatorKind::Znp => {
                let id = self.id();
                self.awaiting_srsp
                    .push_back((addr != BROADCAST).then_some(id));
                Mt::AfDataRequest {
                    dst: addr,
                    dst_endpoint: ZNP_ENDPOINT,
                    src_endpoint: ZNP_ENDPOINT,
                    cluster: ZNP_CLUSTER,
                    transaction: id,
                    options: if addr == BROADCAST {
                        0
                    } else {
                        znp::AF_ACK_REQUEST
                    },
                    radius: ZNP_RADIUS,
                    data: f.body(),
                }
                .encode_into(out);
                id
            }
        }
    }

    /// Bytes from the coordinator: what they mean (an `Err` is a frame that did not decode);
    /// frames to send back go to `out` (startup again after a reset).
    pub(crate) fn feed(&mut self, bytes: &[u8], out: &mut Vec<u8>) -> Vec<Result<Event, String>> {
        match self.kind {
            CoordinatorKind::Paper => self
                .paper
                .feed(bytes)
                .map(|r| r.map(paper_event).map_err(|e| e.to_string()))
                .collect(),
            CoordinatorKind::Xbee => {
                let frames = self.xbee.feed(bytes);
                self.interpret(frames, out, Host::xbee_event)
            }
            CoordinatorKind::Znp => {
                let frames = self.znp.feed(bytes);
                self.interpret(frames, out, Host::znp_event)
            }
        }
    }

    /// Decoded frames (or their errors) as events.
    fn interpret<F>(
        &mut self,
        frames: Vec<Result<F, super::wire::WireError>>,
        out: &mut Vec<u8>,
        event: fn(&mut Host, F, &mut Vec<u8>) -> Result<Event, String>,
    ) -> Vec<Result<Event, String>> {
        frames
            .into_iter()
            .map(|r| match r {
                Ok(f) => event(self, f, out),
                Err(e) => Err(e.to_string()),
            })
            .collect()
    }

    /// Whether a partial frame is held that could hold up later frames (ZNP only: elsewhere
    /// a start delimiter always begins a new frame).
    pub(crate) fn holds_partial(&self) -> bool {
        self.kind == CoordinatorKind::Znp && self.znp.pending() > 0
    }

    /// The line has been quiet with a partial frame held: ZNP gives it up and decodes what it
    /// held ([`WireDecoder::expire`]).
    pub(crate) fn expire(&mut self, out: &mut Vec<u8>) -> Vec<Result<Event, String>> {
        if self.kind != CoordinatorKind::Znp {
            return Vec::new();
        }
        let frames = self.znp.expire();
        self.interpret(frames, out, Host::znp_event)
    }

    /// A node's own frame (radio source `src`): its records or its acknowledgement.
    fn node_frame(&mut self, src: u16, payload: &[u8]) -> Result<Event, String> {
        let f = Frame::parse_body(payload).map_err(|e| format!("payload from {src:#06x}: {e}"))?;
        Ok(match f {
            Frame::Response { records, .. } => {
                if records.iter().any(|r| r.node != src) {
                    return Ok(Event::Spoofed);
                }
                self.nodes.entry(src).or_insert(xbee::UNKNOWN64);
                Event::Records {
                    records,
                    last: true,
                }
            }
            Frame::ControlAck { addr, status, func } => {
                if addr != src {
                    return Ok(Event::Spoofed);
                }
                Event::Ack { addr, func, status }
            }
            _ => Event::Nothing,
        })
    }

    fn xbee_event(&mut self, api: Api, out: &mut Vec<u8>) -> Result<Event, String> {
        Ok(match api {
            Api::ReceivePacket {
                src64, src16, data, ..
            } => {
                let ev = self.node_frame(src16, &data)?;
                if src64 != xbee::UNKNOWN64 && !matches!(ev, Event::Spoofed) {
                    self.nodes.insert(src16, src64);
                }
                ev
            }
            Api::TransmitStatus { id, delivery, .. } => Event::Delivery {
                token: id,
                code: delivery,
            },
            Api::AtResponse {
                command: [b'N', b'D'],
                status: 0,
                data,
                ..
            } if !data.is_empty() => {
                let n = xbee::NodeInfo::decode(&data).map_err(|e| e.to_string())?;
                if n.device_type != 0 {
                    self.nodes.insert(n.addr16, n.addr64);
                }
                Event::Nothing
            }
            Api::ModemStatus {
                status: xbee::modem::HARDWARE_RESET | xbee::modem::WATCHDOG_RESET,
            } => {
                self.startup(out);
                Event::Reset
            }
            _ => Event::Nothing,
        })
    }

    fn znp_event(&mut self, mt: Mt, out: &mut Vec<u8>) -> Result<Event, String> {
        Ok(match mt {
            Mt::AfIncomingMsg {
                src,
                cluster: ZNP_CLUSTER,
                data,
                ..
            } => self.node_frame(src, &data)?,
            Mt::AfDataRequestRsp { status } => match self.awaiting_srsp.pop_front().flatten() {
                Some(token) if status != znp::status::SUCCESS => Event::Delivery {
                    token,
                    code: status,
                },
                _ => Event::Nothing,
            },
            Mt::AfDataConfirm {
                status,
                transaction,
                ..
            } => Event::Delivery {
                token: transaction,
                code: status,
            },
            // registration refused (other than "already registered", 0xB8): reset it
            Mt::AfRegisterRsp { status } if status != 0 && status != 0xB8 => {
                Mt::SysResetReq { kind: 0 }.encode_into(out);
                Event::Nothing
            }
            Mt::SysResetInd { .. } => {
                self.awaiting_srsp.clear();
                self.startup(out);
                Event::Reset
            }
            _ => Event::Nothing,
        })
    }
}

fn paper_event(f: Frame) -> Event {
    match f {
        Frame::Response { records, more, .. } => Event::Records {
            records,
            last: !more,
        },
        Frame::ControlAck { addr, status, func } => Event::Ack { addr, func, status },
        _ => Event::Nothing,
    }
}

/// A coordinator's delivery code in words.
pub(crate) fn delivery_name(kind: CoordinatorKind, code: u8) -> String {
    let name = match (kind, code) {
        (CoordinatorKind::Xbee, xbee::delivery::MAC_ACK_FAILURE) => "MAC ACK failure",
        (CoordinatorKind::Xbee, xbee::delivery::NETWORK_ACK_FAILURE) => "network ACK failure",
        (CoordinatorKind::Xbee, xbee::delivery::NOT_JOINED) => "not joined",
        (CoordinatorKind::Xbee, xbee::delivery::ADDRESS_NOT_FOUND) => "address not found",
        (CoordinatorKind::Xbee, xbee::delivery::ROUTE_NOT_FOUND) => "route not found",
        (CoordinatorKind::Znp, znp::status::MAC_NO_ACK) => "MAC no ACK",
        (CoordinatorKind::Znp, znp::status::APS_NO_ACK) => "APS no ACK",
        (CoordinatorKind::Znp, znp::status::NWK_NO_ROUTE) => "no route",
        (CoordinatorKind::Znp, znp::status::INVALID_PARAMETER) => "endpoint not registered",
        _ => "status",
    };
    format!("{name} ({code:#04x})")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::radio::WireDecoder;

    fn record(node: u16) -> Record {
        Record {
            node,
            temperature_c: Some(20.0),
            humidity_pct: Some(40.0),
            co_ppm: Some(1.0),
            smoke_pct_m: Some(0.0),
            flame: Some(0),
            battery_pct: None,
        }
        .quantised()
    }

    fn response(node: u16) -> Vec<u8> {
        Frame::Response {
            addr: node,
            status: Status::Ok,
            part: 0,
            more: false,
            records: vec![record(node)],
        }
        .body()
    }

    #[test]
    fn a_record_must_come_from_its_own_node() {
        let mut h = Host::new(CoordinatorKind::Xbee);
        let mut out = Vec::new();
        let from = |src16: u16, data: Vec<u8>| {
            Api::ReceivePacket {
                src64: 0x0013_A200_0000_0000 | u64::from(src16),
                src16,
                options: 1,
                data,
            }
            .encode()
        };
        assert_eq!(
            h.feed(&from(0x0012, response(0x0012)), &mut out),
            vec![Ok(Event::Records {
                records: vec![record(0x0012)],
                last: true
            })]
        );
        // node 0x0013 claims to be 0x0012: dropped
        assert_eq!(
            h.feed(&from(0x0013, response(0x0012)), &mut out),
            vec![Ok(Event::Spoofed)]
        );
        let ack = Frame::ControlAck {
            addr: 0x0012,
            status: Status::Ok,
            func: crate::frame::func::SPEAKER,
        };
        assert_eq!(
            h.feed(&from(0x0013, ack.body()), &mut out),
            vec![Ok(Event::Spoofed)]
        );
        assert_eq!(h.known(), [0x0012].into());
        // over ZNP likewise
        let mut z = Host::new(CoordinatorKind::Znp);
        let msg = |src: u16, data: Vec<u8>| {
            Mt::AfIncomingMsg {
                group: 0,
                cluster: ZNP_CLUSTER,
                src,
                src_endpoint: 1,
                dst_endpoint: 1,
                broadcast: false,
                link_quality: 0,
                security: false,
                timestamp: 0,
                sequence: 0,
                data,
            }
            .encode()
        };
        assert_eq!(
            z.feed(&msg(0x0013, response(0x0012)), &mut out),
            vec![Ok(Event::Spoofed)]
        );
        assert!(matches!(
            z.feed(&msg(0x0012, response(0x0012)), &mut out)[..],
            [Ok(Event::Records { .. })]
        ));
    }

    #[test]
    fn xbee_discovery_gives_each_node_its_64_bit_address() {
        let mut h = Host::new(CoordinatorKind::Xbee);
        let mut out = Vec::new();
        let nd = Api::AtResponse {
            id: 3,
            command: *b"ND",
            status: 0,
            data: xbee::NodeInfo {
                addr16: 0x0021,
                addr64: 0x0013_A200_4000_0021,
                name: "shelf".into(),
                parent: 0x0001,
                device_type: 2,
                profile: 0xC105,
                manufacturer: 0x101E,
            }
            .encode(),
        };
        assert_eq!(h.feed(&nd.encode(), &mut out), vec![Ok(Event::Nothing)]);
        let token = h.control(0x0021, Control::Speaker { on: true }, &mut out);
        let sent = xbee::Decoder::default().feed(&out);
        assert!(
            matches!(&sent[..], [Ok(Api::TransmitRequest { id, dest64: 0x0013_A200_4000_0021, dest16: 0x0021, .. })] if *id == token),
            "{sent:?}"
        );
        // its delivery report
        let status = Api::TransmitStatus {
            id: token,
            dest16: 0x0021,
            retries: 3,
            delivery: xbee::delivery::NETWORK_ACK_FAILURE,
            discovery: 0,
        };
        assert_eq!(
            h.feed(&status.encode(), &mut Vec::new()),
            vec![Ok(Event::Delivery { token, code: 0x21 })]
        );
        // a reset brings the module up again: AI, NI, ND and a query
        let mut again = Vec::new();
        let reset = Api::ModemStatus {
            status: xbee::modem::WATCHDOG_RESET,
        };
        assert_eq!(h.feed(&reset.encode(), &mut again), vec![Ok(Event::Reset)]);
        let frames: Vec<_> = xbee::Decoder::default()
            .feed(&again)
            .into_iter()
            .flatten()
            .collect();
        assert!(
            matches!(
                &frames[2],
                Api::AtCommand {
                    command: [b'N', b'D'],
                    ..
                }
            ),
            "{frames:?}"
        );
        assert_eq!(frames.len(), 4);
    }

    #[test]
    fn znp_answers_are_matched_to_their_requests() {
        let mut h = Host::new(CoordinatorKind::Znp);
        let mut out = Vec::new();
        h.query(&mut out); // a broadcast: its SRSP concerns no command
        let token = h.control(0x0021, Control::Speaker { on: true }, &mut out);
        let srsp = |status| Mt::AfDataRequestRsp { status }.encode();
        assert_eq!(h.feed(&srsp(0), &mut out), vec![Ok(Event::Nothing)]);
        assert_eq!(
            h.feed(&srsp(znp::status::INVALID_PARAMETER), &mut out),
            vec![Ok(Event::Delivery { token, code: 2 })]
        );
        let confirm = Mt::AfDataConfirm {
            status: znp::status::MAC_NO_ACK,
            endpoint: 1,
            transaction: token,
        };
        assert_eq!(
            h.feed(&confirm.encode(), &mut out),
            vec![Ok(Event::Delivery { token, code: 0xE9 })]
        );
        // a reset: register the endpoint again
        let mut again = Vec::new();
        let ind = Mt::SysResetInd {
            reason: 2,
            version: [2, 1, 2, 7, 1],
        };
        assert_eq!(h.feed(&ind.encode(), &mut again), vec![Ok(Event::Reset)]);
        let frames: Vec<_> = znp::Decoder::default()
            .feed(&again)
            .into_iter()
            .flatten()
            .collect();
        assert!(frames.iter().any(|f| matches!(
            f,
            Mt::AfRegister {
                endpoint: ZNP_ENDPOINT,
                ..
            }
        )));
        // a refused registration resets the module
        let mut reset = Vec::new();
        h.feed(&Mt::AfRegisterRsp { status: 1 }.encode(), &mut reset);
        assert_eq!(reset, Mt::SysResetReq { kind: 0 }.encode());
    }
}
