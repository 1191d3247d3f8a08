//! A simulated off-the-shelf coordinator (XBee or ZNP) in front of the simulated building:
//! what a real module would put on its serial line for the nodes' reports, the host's AT
//! commands and data requests, and its own resets.
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

use super::wire::{CoordinatorKind, WireDecoder};
use super::xbee::{self, Api, NodeInfo};
use super::znp::{self, Mt, ZNP_CLUSTER, ZNP_ENDPOINT};
use crate::clock::Clock;
use crate::frame::{BROADCAST, Frame, Status};
use crate::sim::Coordinator;
use crate::tree::Role;

/// The Digi OUI: a simulated node's 64-bit address is this | its network address.
pub const SIM_OUI: u64 = 0x0013_A200_0000_0000;
/// What the simulated XBee coordinator answers to `NI`.
pub const SIM_NI: &str = "FIRE-WSN COORD";
/// What the simulated ZNP answers to `SYS_PING` (SYS, AF, ZDO, SAPI, UTIL, APP, ZOAD).
pub const SIM_CAPABILITIES: u16 = 0x0659;

/// How the simulated coordinator behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Random bytes of line noise before every burst the coordinator sends (default 0).
    pub garbage: usize,
    /// How often every node reports on its own over XBee and ZNP, simulated seconds
    /// (default 2; the paper's coordinator answers queries instead).
    pub report_s: f64,
    /// The coordinator resets (watchdog) at this simulated time (default: never).
    pub reset_at: Option<f64>,
    /// The module was already brought up by an earlier host (default false): no power-up
    /// frames, and over ZNP the gateway's endpoint is registered, so the nodes' messages go
    /// out from the start (`fire-wsn sim` on stdout, with no host to register it).
    pub running: bool,
    /// Keep reporting after the input closes (default false: stop then), as `fire-wsn sim …
    /// < /dev/null` does to print what the module would send.
    pub outlive_input: bool,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            garbage: 0,
            report_s: 2.0,
            reset_at: None,
            running: false,
            outlive_input: false,
        }
    }
}

struct Emulator {
    kind: CoordinatorKind,
    xbee: xbee::Decoder,
    znp: znp::Decoder,
    /// ZNP: the endpoint the host registered (lost at a reset).
    registered: Option<u8>,
    sequence: u8,
}

impl Emulator {
    /// The module's frames after a power-up or reset (`reason`: 0 power-up, 1 external, 2
    /// watchdog).
    fn reset(&mut self, reason: u8, out: &mut Vec<u8>) {
        match self.kind {
            CoordinatorKind::Xbee => {
                if reason != 0 {
                    Api::ModemStatus {
                        status: xbee::modem::WATCHDOG_RESET,
                    }
                    .encode_into(out);
                }
                Api::ModemStatus {
                    status: xbee::modem::COORDINATOR_STARTED,
                }
                .encode_into(out);
            }
            CoordinatorKind::Znp => {
                self.registered = None;
                Mt::SysResetInd {
                    reason,
                    version: [2, 1, 2, 7, 1],
                }
                .encode_into(out);
                Mt::ZdoStateChangeInd {
                    state: znp::DEV_ZB_COORD,
                }
                .encode_into(out);
            }
            CoordinatorKind::Paper => {}
        }
    }

    /// A node's own frame as the module hands it to the host (nothing over ZNP before the
    /// endpoint is registered: the module has no one to give it to).
    fn node_says(&mut self, node: u16, f: &Frame, out: &mut Vec<u8>) {
        self.sequence = self.sequence.wrapping_add(1);
        match self.kind {
            CoordinatorKind::Xbee => Api::ReceivePacket {
                src64: SIM_OUI | u64::from(node),
                src16: node,
                options: 0x01,
                data: f.body(),
            }
            .encode_into(out),
            CoordinatorKind::Znp if self.registered.is_some() => Mt::AfIncomingMsg {
                group: 0,
                cluster: ZNP_CLUSTER,
                src: node,
                src_endpoint: ZNP_ENDPOINT,
                dst_endpoint: ZNP_ENDPOINT,
                broadcast: false,
                link_quality: 0xB4,
                security: false,
                timestamp: 0,
                sequence: self.sequence,
                data: f.body(),
            }
            .encode_into(out),
            _ => {}
        }
    }

    /// Every record of the coordinator's answer, each from its node.
    fn reports(&mut self, answers: &[Frame], out: &mut Vec<u8>) {
        for r in answers.iter().flat_map(Frame::records) {
            let f = Frame::Response {
                addr: r.node,
                status: Status::Ok,
                part: 0,
                more: false,
                records: vec![*r],
            };
            self.node_says(r.node, &f, out);
        }
    }

    /// A paper frame sent over the radio to `dest` (BROADCAST: every node): the nodes'
    /// answers go to `out`; whether a unicast reached its node; the radio time.
    fn radio(
        &mut self,
        coord: &mut Coordinator,
        dest: u16,
        payload: &[u8],
        t: f64,
        out: &mut Vec<u8>,
    ) -> (bool, f64) {
        let Ok(frame) = Frame::parse_body(payload) else {
            return (true, 0.0); // the node discards it
        };
        match frame {
            Frame::Query { .. } => {
                let (answers, s) = coord.handle(&Frame::Query { addr: dest }, t);
                self.reports(&answers, out);
                (!answers.iter().all(|f| f.records().is_empty()), s)
            }
            Frame::Control { control, .. } => {
                let targets: Vec<u16> = if dest == BROADCAST {
                    coord
                        .environment()
                        .building
                        .nodes
                        .iter()
                        .map(|n| n.addr)
                        .collect()
                } else {
                    vec![dest]
                };
                let mut reached = false;
                let mut slowest: f64 = 0.0;
                for a in targets {
                    let (acks, s) = coord.handle(&Frame::Control { addr: a, control }, t);
                    slowest = slowest.max(s);
                    if let Some(Frame::ControlAck { status, func, .. }) = acks.first()
                        && *status != Status::Unreachable
                    {
                        reached = true;
                        let ack = Frame::ControlAck {
                            addr: a,
                            status: Status::Ok,
                            func: *func,
                        };
                        self.node_says(a, &ack, out);
                    }
                }
                (reached, slowest)
            }
            _ => (true, 0.0),
        }
    }

    /// One host frame; the radio time its answers took.
    fn xbee_frame(&mut self, coord: &mut Coordinator, api: Api, t: f64, out: &mut Vec<u8>) -> f64 {
        match api {
            Api::AtCommand { id, command, .. } => {
                let answer = |status: u8, data: Vec<u8>, out: &mut Vec<u8>| {
                    if id != 0 {
                        Api::AtResponse {
                            id,
                            command,
                            status,
                            data,
                        }
                        .encode_into(out);
                    }
                };
                match &command {
                    b"AI" => answer(0, vec![0x00], out),
                    b"NI" => answer(0, SIM_NI.as_bytes().to_vec(), out),
                    b"ND" => {
                        let b = &coord.environment().building;
                        for n in &b.nodes {
                            let parent = match n.role {
                                Role::EndDevice => b
                                    .tree
                                    .node(n.addr)
                                    .and_then(|t| t.parent)
                                    .unwrap_or(xbee::UNKNOWN16),
                                _ => xbee::UNKNOWN16,
                            };
                            let info = NodeInfo {
                                addr16: n.addr,
                                addr64: SIM_OUI | u64::from(n.addr),
                                name: n.name.clone(),
                                parent,
                                device_type: if n.role == Role::EndDevice { 2 } else { 1 },
                                profile: 0xC105,
                                manufacturer: 0x101E,
                            };
                            answer(0, info.encode(), out);
                        }
                        answer(0, vec![], out);
                    }
                    _ => answer(2, vec![], out), // invalid command
                }
                0.0
            }
            Api::TransmitRequest {
                id,
                dest64,
                dest16,
                data,
                ..
            } => {
                let dest = if dest64 == xbee::BROADCAST64 || dest16 == BROADCAST {
                    BROADCAST
                } else if dest16 != xbee::UNKNOWN16 {
                    dest16
                } else {
                    (dest64 & 0xFFFF) as u16
                };
                let mut answers = Vec::new();
                let (reached, s) = self.radio(coord, dest, &data, t, &mut answers);
                if id != 0 {
                    Api::TransmitStatus {
                        id,
                        dest16: if dest == BROADCAST {
                            xbee::UNKNOWN16
                        } else {
                            dest
                        },
                        retries: if reached { 0 } else { 3 },
                        delivery: if reached || dest == BROADCAST {
                            xbee::delivery::SUCCESS
                        } else {
                            xbee::delivery::NETWORK_ACK_FAILURE
                        },
                        discovery: 0,
                    }
                    .encode_into(out);
                }
                out.extend(answers);
                s
            }
            _ => 0.0,
        }
    }

    fn znp_frame(&mut self, coord: &mut Coordinator, mt: Mt, t: f64, out: &mut Vec<u8>) -> f64 {
        match mt {
            Mt::SysPing => Mt::SysPingRsp {
                capabilities: SIM_CAPABILITIES,
            }
            .encode_into(out),
            Mt::SysResetReq { .. } => self.reset(1, out),
            Mt::AfRegister { endpoint, .. } => {
                let status = if self.registered == Some(endpoint) {
                    0xB8 // already registered
                } else {
                    self.registered = Some(endpoint);
                    znp::status::SUCCESS
                };
                Mt::AfRegisterRsp { status }.encode_into(out);
            }
            Mt::AfDataRequest {
                dst,
                src_endpoint,
                transaction,
                data,
                ..
            } => {
                if self.registered != Some(src_endpoint) {
                    Mt::AfDataRequestRsp {
                        status: znp::status::NOT_REGISTERED,
                    }
                    .encode_into(out);
                    return 0.0;
                }
                Mt::AfDataRequestRsp {
                    status: znp::status::SUCCESS,
                }
                .encode_into(out);
                let mut answers = Vec::new();
                let (reached, s) = self.radio(coord, dst, &data, t, &mut answers);
                Mt::AfDataConfirm {
                    status: if reached || dst == BROADCAST {
                        znp::status::SUCCESS
                    } else {
                        znp::status::MAC_NO_ACK
                    },
                    endpoint: src_endpoint,
                    transaction,
                }
                .encode_into(out);
                out.extend(answers);
                return s;
            }
            _ => {}
        }
        0.0
    }
}

/// Serves `coord` as a coordinator of `kind` on a byte stream (an in-process duplex, a
/// pseudo-terminal, stdin/stdout): the paper's framing through [`crate::sim::serve`];
/// XBee and ZNP with the nodes reporting every [`SimOptions::report_s`] on their own, the
/// host's frames answered after their simulated radio time, and a reset at
/// [`SimOptions::reset_at`]. It returns when its input closes (or, with
/// [`SimOptions::outlive_input`], when its output breaks).
pub async fn serve<S>(
    kind: CoordinatorKind,
    mut coord: Coordinator,
    clock: Clock,
    io: S,
    opts: SimOptions,
) -> std::io::Result<Coordinator>
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    if kind == CoordinatorKind::Paper {
        return crate::sim::serve(coord, clock, io, opts.garbage).await;
    }
    let (mut rd, mut wr) = tokio::io::split(io);
    let mut em = Emulator {
        kind,
        xbee: Default::default(),
        znp: Default::default(),
        registered: opts.running.then_some(ZNP_ENDPOINT),
        sequence: 0,
    };
    let mut noise = core_math::rng::SplitMix64::new(coord.environment().scenario.seed ^ 0xBAD);
    let mut out = Vec::new();
    if !opts.running {
        em.reset(0, &mut out);
    }
    let mut next_report = clock.now();
    let mut reset_at = opts.reset_at;
    let mut input_open = true;
    let mut buf = vec![0u8; 4096];
    loop {
        if !out.is_empty() {
            let mut burst: Vec<u8> = (0..opts.garbage).map(|_| noise.next_u64() as u8).collect();
            burst.append(&mut out);
            if wr.write_all(&burst).await.is_err() {
                break;
            }
        }
        let report_wait = clock.real(next_report - clock.now());
        let reset_wait = reset_at.map_or(std::time::Duration::from_secs(86_400), |r| {
            clock.real(r - clock.now())
        });
        tokio::select! {
            n = rd.read(&mut buf), if input_open => {
                let n = match n {
                    Ok(0) | Err(_) if opts.outlive_input => {
                        input_open = false;
                        continue;
                    }
                    Ok(0) | Err(_) => break,
                    Ok(n) => n,
                };
                let t = clock.now();
                let mut radio_s: f64 = 0.0;
                match kind {
                    CoordinatorKind::Xbee => {
                        for api in em.xbee.feed(&buf[..n]).into_iter().flatten() {
                            radio_s = radio_s.max(em.xbee_frame(&mut coord, api, t, &mut out));
                        }
                    }
                    _ => {
                        for mt in em.znp.feed(&buf[..n]).into_iter().flatten() {
                            radio_s = radio_s.max(em.znp_frame(&mut coord, mt, t, &mut out));
                        }
                    }
                }
                clock.sleep(radio_s).await;
            }
            _ = tokio::time::sleep(report_wait) => {
                next_report += opts.report_s;
                let (answers, radio_s) = coord.handle(&Frame::Query { addr: BROADCAST }, clock.now());
                clock.sleep(radio_s).await;
                em.reports(&answers, &mut out);
            }
            _ = tokio::time::sleep(reset_wait), if reset_at.is_some() => {
                reset_at = None;
                em.reset(2, &mut out);
            }
        }
    }
    Ok(coord)
}
