//! The XBee and ZNP decoders never panic, stay bounded, and find every intact frame after
//! garbage: the same 100,000 inputs per decoder as the paper's framing gets (`frames.rs`).
use fire_wsn::radio::WireDecoder;
use fire_wsn::radio::xbee::{self, Api};
use fire_wsn::radio::znp::{self, Mt};
use proptest::prelude::*;

use crate::frames::{mutate, mutations};

fn bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(any::<u8>(), 0..max)
}

fn api() -> impl Strategy<Value = Api> {
    prop_oneof![
        (any::<u8>(), any::<[u8; 2]>(), bytes(20)).prop_map(|(id, command, parameter)| {
            Api::AtCommand {
                id,
                command,
                parameter,
            }
        }),
        (any::<u8>(), any::<[u8; 2]>(), any::<u8>(), bytes(40)).prop_map(
            |(id, command, status, data)| Api::AtResponse {
                id,
                command,
                status,
                data
            }
        ),
        (
            any::<u8>(),
            any::<u64>(),
            any::<u16>(),
            any::<u8>(),
            bytes(84)
        )
            .prop_map(|(id, dest64, dest16, radius, data)| Api::TransmitRequest {
                id,
                dest64,
                dest16,
                radius,
                options: 0,
                data
            }),
        (any::<u8>(), any::<u16>(), any::<u8>(), any::<u8>()).prop_map(
            |(id, dest16, retries, delivery)| Api::TransmitStatus {
                id,
                dest16,
                retries,
                delivery,
                discovery: 0
            }
        ),
        (any::<u64>(), any::<u16>(), any::<u8>(), bytes(84)).prop_map(
            |(src64, src16, options, data)| Api::ReceivePacket {
                src64,
                src16,
                options,
                data
            }
        ),
        any::<u8>().prop_map(|status| Api::ModemStatus { status }),
        bytes(30).prop_map(|data| Api::Other {
            frame_type: 0xA1,
            data
        }),
    ]
}

fn mt() -> impl Strategy<Value = Mt> {
    prop_oneof![
        Just(Mt::SysPing),
        any::<u16>().prop_map(|capabilities| Mt::SysPingRsp { capabilities }),
        any::<u8>().prop_map(|kind| Mt::SysResetReq { kind }),
        (any::<u8>(), any::<[u8; 5]>())
            .prop_map(|(reason, version)| Mt::SysResetInd { reason, version }),
        (
            1u8..=240,
            any::<u16>(),
            proptest::collection::vec(any::<u16>(), 0..8)
        )
            .prop_map(|(endpoint, profile, inputs)| Mt::AfRegister {
                endpoint,
                profile,
                device: 0x0402,
                version: 0,
                latency: 0,
                outputs: inputs.clone(),
                inputs,
            }),
        (any::<u16>(), any::<u8>(), bytes(128)).prop_map(|(dst, transaction, data)| {
            Mt::AfDataRequest {
                dst,
                dst_endpoint: 1,
                src_endpoint: 1,
                cluster: 0xFC00,
                transaction,
                options: znp::AF_ACK_REQUEST,
                radius: 30,
                data,
            }
        }),
        any::<u8>().prop_map(|status| Mt::AfDataRequestRsp { status }),
        (any::<u8>(), any::<u8>()).prop_map(|(status, transaction)| Mt::AfDataConfirm {
            status,
            endpoint: 1,
            transaction
        }),
        (any::<u16>(), any::<u32>(), any::<u8>(), bytes(100)).prop_map(
            |(src, timestamp, sequence, data)| Mt::AfIncomingMsg {
                group: 0,
                cluster: 0xFC00,
                src,
                src_endpoint: 1,
                dst_endpoint: 1,
                broadcast: false,
                link_quality: 0x80,
                security: false,
                timestamp,
                sequence,
                data,
            }
        ),
        any::<u8>().prop_map(|state| Mt::ZdoStateChangeInd { state }),
    ]
}

/// Bytes with each protocol's delimiters and escapes over-represented.
fn noisy_bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(
        prop_oneof![
            6 => any::<u8>(),
            1 => Just(xbee::START),
            1 => Just(xbee::ESCAPE),
            1 => Just(znp::SOF),
            1 => Just(0x00),
        ],
        0..max,
    )
}

/// Feeds `bytes` one at a time: the frames decoded (each re-encodes to itself) with the
/// decoder's state bounded throughout.
fn xbee_invariants(bytes: &[u8]) -> Vec<Api> {
    let mut d = xbee::Decoder::default();
    let mut out = Vec::new();
    for &b in bytes {
        for f in d.feed(&[b]).into_iter().flatten() {
            assert_eq!(
                xbee::Decoder::default().feed(&f.encode()),
                vec![Ok(f.clone())]
            );
            out.push(f);
        }
        assert!(d.pending() <= xbee::MAX_FRAME);
    }
    out
}

fn znp_invariants(bytes: &[u8]) -> Vec<Mt> {
    let mut d = znp::Decoder::default();
    let mut out = Vec::new();
    for &b in bytes {
        for f in d.feed(&[b]).into_iter().flatten() {
            assert_eq!(
                znp::Decoder::default().feed(&f.encode()),
                vec![Ok(f.clone())]
            );
            out.push(f);
        }
        assert!(d.pending() <= znp::MAX_DATA + 5);
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 50_000, ..ProptestConfig::default() })]

    #[test]
    fn xbee_random_bytes_never_panic(bytes in noisy_bytes(600)) {
        xbee_invariants(&bytes);
    }

    /// Valid frames, damaged, then junk, then one more frame: that one decodes (a frame that
    /// is mutated into an *unknown type* still decodes as `Other`, so only the last is
    /// checked).
    #[test]
    fn xbee_mutated_streams_resynchronise(
        frames in proptest::collection::vec(api(), 1..4),
        ms in mutations(),
        junk in noisy_bytes(40),
        last in api(),
    ) {
        let mut bytes: Vec<u8> = frames.iter().flat_map(Api::encode).collect();
        bytes = mutate(bytes, &ms);
        bytes.extend(junk);
        bytes.extend(last.encode());
        let got = xbee_invariants(&bytes);
        prop_assert_eq!(got.last(), Some(&last));
    }

    #[test]
    fn znp_random_bytes_never_panic(bytes in noisy_bytes(600)) {
        znp_invariants(&bytes);
    }

    /// ZNP has no escaping: a false start of frame in the damage holds the bytes after it
    /// until its declared length is complete or the line goes quiet (`expire`). Then the last
    /// frame decodes, unless a false start's span covers its start *and* has a valid FCS by
    /// chance (1 in 256): that exception is checked byte by byte.
    #[test]
    fn znp_mutated_streams_resynchronise(
        frames in proptest::collection::vec(mt(), 1..4),
        ms in mutations(),
        junk in noisy_bytes(40),
        last in mt(),
    ) {
        let mut bytes: Vec<u8> = frames.iter().flat_map(Mt::encode).collect();
        bytes = mutate(bytes, &ms);
        bytes.extend(junk);
        let at = bytes.len();
        bytes.extend(last.encode());
        let mut got = znp_invariants(&bytes);
        let mut d = znp::Decoder::default();
        let _ = d.feed(&bytes);
        got.extend(d.expire().into_iter().flatten());
        prop_assert_eq!(d.pending(), 0);
        if !got.contains(&last) {
            let xor = |b: &[u8]| b.iter().fold(0u8, |x, &y| x ^ y);
            let swallowed = (0..at).any(|i| {
                let n = bytes.get(i + 1).map_or(usize::MAX, |&l| usize::from(l) + 5);
                bytes[i] == znp::SOF
                    && n <= znp::MAX_DATA + 5
                    && i + n > at
                    && i + n <= bytes.len()
                    && xor(&bytes[i + 1..i + n - 1]) == bytes[i + n - 1]
            });
            prop_assert!(swallowed, "{:02x?}", bytes);
        }
    }
}
