//! The decoder never panics, stays bounded, and finds every intact frame after garbage.
use fire_wsn::frame::{
    Agent, BROADCAST, Control, Decoder, END, Frame, FrameCodec, MAX_BODY, NodeThresholds, Record,
    START, Status,
};
use proptest::prelude::*;
use tokio_stream::StreamExt;
use tokio_util::codec::FramedRead;

fn record() -> impl Strategy<Value = Record> {
    (
        any::<u16>(),
        proptest::option::weighted(0.9, -40.0..215.0f64),
        proptest::option::weighted(0.9, 0.0..100.0f64),
        proptest::option::weighted(0.9, 0.0..6553.0f64),
        proptest::option::weighted(0.9, 0.0..655.0f64),
        proptest::option::weighted(0.9, 0u8..=254),
        proptest::option::weighted(0.9, 0u8..=100),
    )
        .prop_map(|(node, t, h, co, s, f, b)| Record {
            node,
            temperature_c: t,
            humidity_pct: h,
            co_ppm: co,
            smoke_pct_m: s,
            flame: f,
            battery_pct: b,
        })
}

fn frame() -> impl Strategy<Value = Frame> {
    prop_oneof![
        any::<u16>().prop_map(|addr| Frame::Query { addr }),
        (
            any::<u16>(),
            proptest::collection::vec(record(), 0..=25),
            any::<bool>(),
            0u8..128
        )
            .prop_map(|(addr, records, more, part)| Frame::Response {
                addr,
                status: Status::Partial,
                part,
                more,
                records: records.iter().map(Record::quantised).collect(),
            }),
        (any::<u16>(), any::<bool>()).prop_map(|(addr, on)| Frame::Control {
            addr,
            control: Control::Speaker { on }
        }),
        any::<u16>().prop_map(|addr| Frame::Control {
            addr,
            control: Control::Extinguish {
                agent: Agent::Powder
            }
        }),
        (any::<u16>(), 1u16..=3600).prop_map(|(addr, seconds)| Frame::Control {
            addr,
            control: Control::Interval { seconds }
        }),
        any::<u16>().prop_map(|addr| Frame::Control {
            addr,
            control: Control::Test
        }),
        (any::<u16>(), 0u8..=254).prop_map(|(addr, flame)| Frame::Control {
            addr,
            control: Control::Thresholds(NodeThresholds {
                temperature_c: 57.0,
                co_ppm: 50.0,
                smoke_pct_m: 5.0,
                flame,
            })
        }),
        (any::<u16>(), any::<u8>()).prop_map(|(addr, func)| Frame::ControlAck {
            addr,
            status: Status::Ok,
            func
        }),
    ]
}

/// Bytes with the delimiters and the escape over-represented.
fn noisy_bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(
        prop_oneof![
            6 => any::<u8>(),
            1 => Just(START),
            1 => Just(END),
            1 => Just(0x7D),
        ],
        0..max,
    )
}

#[derive(Debug, Clone)]
pub enum Mutation {
    Flip(usize, u8),
    Drop(usize),
    Insert(usize, u8),
    Truncate(usize),
}

/// Up to three flips, drops, insertions or truncations.
pub fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    proptest::collection::vec(
        prop_oneof![
            (any::<usize>(), 1u8..=255).prop_map(|(i, b)| Mutation::Flip(i, b)),
            any::<usize>().prop_map(Mutation::Drop),
            (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
            any::<usize>().prop_map(Mutation::Truncate),
        ],
        0..4,
    )
}

/// `v` with the mutations applied.
pub fn mutate(mut v: Vec<u8>, ms: &[Mutation]) -> Vec<u8> {
    for m in ms {
        if v.is_empty() {
            break;
        }
        let n = v.len();
        match *m {
            Mutation::Flip(i, b) => v[i % n] ^= b,
            Mutation::Drop(i) => {
                v.remove(i % n);
            }
            Mutation::Insert(i, b) => v.insert(i % (n + 1), b),
            Mutation::Truncate(i) => v.truncate(i % n),
        }
    }
    v
}

fn check_invariants(bytes: &[u8]) -> Vec<Frame> {
    let mut d = Decoder::new();
    let mut frames = Vec::new();
    for &b in bytes {
        if let Some(Ok(f)) = d.push(b) {
            // whatever decodes re-encodes to a frame that decodes to itself
            let again: Vec<_> = Decoder::new().feed(&f.encode()).collect();
            assert_eq!(again, vec![Ok(f.clone())]);
            frames.push(f);
        }
        assert!(d.pending() <= MAX_BODY);
    }
    frames
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 50_000, ..ProptestConfig::default() })]

    /// Random bytes: no panic, bounded state.
    #[test]
    fn random_bytes_never_panic(bytes in noisy_bytes(600)) {
        check_invariants(&bytes);
    }

    /// A stream of valid frames, mutated: no panic, and every frame whose bytes were not
    /// touched (the last one, after the damage) still decodes.
    #[test]
    fn mutated_streams_resynchronise(
        frames in proptest::collection::vec(frame(), 1..4),
        ms in mutations(),
        junk in noisy_bytes(40),
        last in frame(),
    ) {
        let mut bytes: Vec<u8> = frames.iter().flat_map(Frame::encode).collect();
        bytes = mutate(bytes, &ms);
        bytes.extend(junk);
        bytes.extend(last.encode());
        let got = check_invariants(&bytes);
        prop_assert_eq!(got.last(), Some(&last));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 5_000, ..ProptestConfig::default() })]

    /// Clean streams decode to exactly the frames sent, however the bytes are chunked.
    #[test]
    fn the_codec_decodes_clean_streams_across_chunks(
        frames in proptest::collection::vec(frame(), 1..6),
        chunk in 1usize..64,
    ) {
        let bytes: Vec<u8> = frames.iter().flat_map(Frame::encode).collect();
        let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
        let got: Vec<Frame> = rt.block_on(async {
            let (mut a, b) = tokio::io::duplex(64);
            let writer = tokio::spawn(async move {
                use tokio::io::AsyncWriteExt;
                for c in bytes.chunks(chunk) {
                    a.write_all(c).await.unwrap();
                }
            });
            let mut rd = FramedRead::new(b, FrameCodec::new());
            let mut out = Vec::new();
            while out.len() < frames.len() {
                match rd.next().await {
                    Some(Ok(Ok(f))) => out.push(f),
                    other => panic!("{other:?}"),
                }
            }
            writer.await.unwrap();
            out
        });
        prop_assert_eq!(got, frames);
    }
}

#[test]
fn a_broadcast_query_is_seven_bytes() {
    assert_eq!(
        Frame::Query { addr: BROADCAST }.encode(),
        vec![START, 0xFF, 0xFF, 0x01, 0x00, 0xFF - 0xFF, END]
    );
}
