//! Client and server together over the virtual link of [`sdo_harness::Pair`]: every protocol
//! and size, queued requests, a seeded lossy link (property test), and random frames thrown at
//! both state machines (property test).

mod sdo_harness;

use std::collections::BTreeMap;

use canopen::sdo::{
    ClientConfig, ClientEvent, RequestId, RequestOptions, SdoClient, SdoError, SdoServer,
    ServerConfig,
};
use canopen::{AbortCode, CanId, Duration, Frame, Instant};
use proptest::prelude::*;
use sdo_harness::*;

const CAP: usize = 2048;
const OBJ: (u16, u8) = (0x2000, 1);

fn od_with(value: &[u8]) -> MapOd {
    MapOd::default()
        .with(OBJ.0, OBJ.1, Access::Rw, value)
        .with(0x2001, 0, Access::Ro, &[1, 2, 3])
}

fn options(block: bool) -> RequestOptions {
    RequestOptions::new().with_block(block)
}

/// Upload or download `value` over `pair`; the final event.
fn transfer(pair: &mut Pair<CAP>, upload: bool, block: bool, value: &[u8]) -> ClientEvent<CAP> {
    let id = if upload {
        pair.client
            .upload_with(pair.now, OBJ.0, OBJ.1, options(block))
            .unwrap()
    } else {
        pair.client
            .download_with(pair.now, OBJ.0, OBJ.1, value, options(block))
            .unwrap()
    };
    pair.drive();
    assert!(pair.client.is_idle(), "{:?}", pair.client);
    assert!(pair.server.is_idle(), "{:?}", pair.server);
    assert_eq!(pair.client_events.len(), 1, "{:?}", pair.client_events);
    let event = pair.client_events.pop().unwrap();
    assert_eq!(event.id(), id);
    event
}

#[test]
fn every_protocol_and_size_round_trips() {
    let sizes = [
        0, 1, 2, 3, 4, 5, 6, 7, 8, 13, 14, 15, 100, 888, 889, 890, 1024, 2000, CAP,
    ];
    for &len in &sizes {
        for block in [false, true] {
            let value = pattern(len, len as u8);
            let mut up = Pair::<CAP>::new(od_with(&value));
            match transfer(&mut up, true, block, &value) {
                ClientEvent::Uploaded { data, .. } => {
                    assert_eq!(&data[..], &value[..], "{len} {block}")
                }
                other => panic!("upload {len} block {block}: {other:?}"),
            }
            let mut down = Pair::<CAP>::new(od_with(&[]));
            assert!(
                matches!(
                    transfer(&mut down, false, block, &value),
                    ClientEvent::Downloaded { .. }
                ),
                "download {len} block {block}"
            );
            assert_eq!(
                down.od.value(OBJ.0, OBJ.1),
                &value[..],
                "download {len} block {block}"
            );
            assert_eq!(down.od.writes, 1);
        }
    }
}

#[test]
fn frame_counts_match_the_protocols() {
    // 1 KiB segmented upload: initiate + 147 request/segment pairs.
    let value = pattern(1024, 0);
    let mut pair = Pair::<CAP>::new(od_with(&value));
    transfer(&mut pair, true, false, &value);
    assert_eq!(pair.log.len(), 2 + 2 * 1024usize.div_ceil(7));
    // 1 KiB block upload: initiate x2, start, 147 segments in two sub-blocks (127 + 20),
    // two acks, end request and response.
    let mut pair = Pair::<CAP>::new(od_with(&value));
    transfer(&mut pair, true, true, &value);
    assert_eq!(pair.log.len(), 3 + 147 + 2 + 2);
    // Expedited: two frames.
    let mut pair = Pair::<CAP>::new(od_with(&[1, 2]));
    transfer(&mut pair, true, false, &[]);
    assert_eq!(pair.log.len(), 2);
}

#[test]
fn queued_requests_complete_in_order() {
    let mut pair = Pair::<CAP>::new(od_with(&pattern(30, 1)));
    let now = pair.now;
    let a = pair.client.upload(now, OBJ.0, OBJ.1).unwrap();
    let b = pair
        .client
        .download_with(now, OBJ.0, OBJ.1, &pattern(100, 2), RequestOptions::block())
        .unwrap();
    let c = pair
        .client
        .upload_with(now, OBJ.0, OBJ.1, RequestOptions::block())
        .unwrap();
    let d = pair.client.download(now, 0x2001, 0, &[9]).unwrap();
    pair.drive();
    let ids: Vec<RequestId> = pair.client_events.iter().map(|e| e.id()).collect();
    assert_eq!(ids, vec![a, b, c, d]);
    assert!(
        matches!(&pair.client_events[0], ClientEvent::Uploaded { data, .. } if data[..] == pattern(30, 1)[..])
    );
    assert!(matches!(
        pair.client_events[1],
        ClientEvent::Downloaded { .. }
    ));
    assert!(
        matches!(&pair.client_events[2], ClientEvent::Uploaded { data, .. } if data[..] == pattern(100, 2)[..])
    );
    assert!(matches!(
        pair.client_events[3],
        ClientEvent::Failed {
            error: SdoError::RemoteAbort {
                code: AbortCode::ReadOnly,
                ..
            },
            ..
        }
    ));
}

#[test]
fn lost_abort_inside_a_block_download_sub_block_is_recovered() {
    let value = pattern(20, 4);
    let mut pair = Pair::<CAP>::new(od_with(&[]));
    // 0 initiate, 1 response, 2..=4 segments: lose the last segment (the server never ends the
    // sub-block) and then the client's timeout abort (5).
    pair.drop = vec![4, 5];
    let event = transfer(&mut pair, false, true, &value);
    assert!(matches!(event, ClientEvent::Downloaded { .. }), "{event:?}");
    assert_eq!(pair.od.value(OBJ.0, OBJ.1), &value[..]);
    let frames = pair.delivered();
    // The server read the retried initiate (6) as the sub-block's last segment and
    // acknowledged it; the client aborted once more and repeated the initiate.
    assert_eq!(
        frames[4],
        (
            Dir::ToServer,
            mux(0xC6, OBJ.0, OBJ.1, 20u32.to_le_bytes()).to_vec()
        )
    );
    assert_eq!(
        frames[5],
        (Dir::ToClient, vec![0xA2, 2, 127, 0, 0, 0, 0, 0])
    );
    assert_eq!(
        frames[6],
        (
            Dir::ToServer,
            abort(OBJ.0, OBJ.1, AbortCode::InvalidCommand).to_vec()
        )
    );
    assert_eq!(frames[7].1[0], 0xC6);
}

#[test]
fn two_block_receivers_do_not_livelock() {
    // Junk makes the server start a block download (0xC0) while the client receives a block
    // upload: each side reads the other's acknowledges as out-of-sequence last segments and
    // acknowledges them. Only progress re-arms the timeouts, so this ends.
    let mut pair = Pair::<CAP>::new(od_with(&[]));
    let id = pair
        .client
        .upload_with(pair.now, OBJ.0, OBJ.1, RequestOptions::block())
        .unwrap();
    for _ in 0..3 {
        pair.step();
    }
    let junk = Frame::from_array(CanId::std(0x605), [0xC0, 0, 0, 0, 0, 0, 0, 0]);
    pair.server.handle_frame(pair.now, &junk, &mut pair.od);
    pair.drive();
    assert_eq!(pair.client_events.len(), 1);
    assert_eq!(pair.client_events[0].id(), id);
    assert!(pair.now < Instant::from_millis(5000), "{:?}", pair.now);
}

/// Whether `event` is an acceptable end of a transfer of `value` over a lossy link, and
/// whether it succeeded.
fn check_lossy_outcome(event: &ClientEvent<CAP>, upload: bool, value: &[u8], od: &MapOd) -> bool {
    match event {
        ClientEvent::Uploaded { data, .. } => {
            assert!(upload);
            assert_eq!(&data[..], value);
            true
        }
        ClientEvent::Downloaded { .. } => {
            assert!(!upload);
            assert_eq!(od.value(OBJ.0, OBJ.1), value);
            true
        }
        ClientEvent::Failed {
            error: SdoError::Timeout { attempts, .. },
            ..
        } => {
            assert_eq!(*attempts, 3);
            false
        }
        // The server timed out on the last attempt (a lost frame left it waiting).
        ClientEvent::Failed {
            error:
                SdoError::RemoteAbort {
                    code: AbortCode::Timeout,
                    ..
                },
            ..
        } => false,
        other => panic!("unexpected outcome over a lossy link: {other:?}"),
    }
}

#[test]
fn retries_recover_from_occasional_losses() {
    let value = pattern(300, 3);
    let (mut ok, mut retried_ok) = (0, 0);
    for seed in 0..200u64 {
        let upload = seed % 2 == 0;
        let block = seed % 4 < 2;
        let od = if upload {
            od_with(&value)
        } else {
            od_with(&[])
        };
        let mut pair = Pair::<CAP>::new(od).lossy(3, seed);
        let event = transfer(&mut pair, upload, block, &value);
        if check_lossy_outcome(&event, upload, &value, &pair.od) {
            ok += 1;
            if pair.log.iter().any(|l| !l.3) {
                retried_ok += 1;
            }
        }
    }
    assert!(ok >= 190, "only {ok} of 200 transfers recovered");
    assert!(
        retried_ok >= 20,
        "only {retried_ok} transfers lost frames and recovered"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(192), ..ProptestConfig::default() })]

    /// Any value round-trips over a link that drops frames at random, or the request ends in
    /// a timeout; never a wrong value, never a hang, both ends idle afterwards.
    #[test]
    fn lossy_link_round_trips_or_times_out(
        value in prop::collection::vec(any::<u8>(), 0..=2000),
        upload in any::<bool>(),
        block in any::<bool>(),
        loss in 0u32..=60,
        seed in any::<u64>(),
    ) {
        let od = if upload { od_with(&value) } else { od_with(&[]) };
        let mut pair = Pair::<CAP>::new(od).lossy(loss, seed);
        let event = transfer(&mut pair, upload, block, &value);
        check_lossy_outcome(&event, upload, &value, &pair.od);
        if loss == 0 {
            let failed = matches!(event, ClientEvent::Failed { .. });
            prop_assert!(!failed, "lossless link failed: {:?}", event);
        }
    }
}

// ---- random frames ----

/// Command bytes of every SDO command and block segment, so random frames often parse.
const COMMANDS: &[u8] = &[
    0x00, 0x01, 0x02, 0x0F, 0x10, 0x19, 0x20, 0x21, 0x22, 0x23, 0x2B, 0x2F, 0x30, 0x40, 0x41, 0x42,
    0x43, 0x4B, 0x4F, 0x60, 0x70, 0x7F, 0x80, 0x81, 0x82, 0x83, 0xA0, 0xA1, 0xA2, 0xA3, 0xA4, 0xC0,
    0xC1, 0xC2, 0xC5, 0xC6, 0xD9, 0xE0, 0xFF,
];

fn frame_data() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        // A known command byte, the test object's multiplexer, random payload.
        (
            prop::sample::select(COMMANDS),
            prop::array::uniform4(any::<u8>())
        )
            .prop_map(|(c, p)| {
                vec![
                    c,
                    OBJ.0 as u8,
                    (OBJ.0 >> 8) as u8,
                    OBJ.1,
                    p[0],
                    p[1],
                    p[2],
                    p[3],
                ]
            }),
        // A known command byte, anything after it.
        (
            prop::sample::select(COMMANDS),
            prop::array::uniform7(any::<u8>())
        )
            .prop_map(|(c, r)| {
                let mut v = vec![c];
                v.extend_from_slice(&r);
                v
            }),
        // Anything, any length.
        prop::collection::vec(any::<u8>(), 0..=8),
    ]
}

#[derive(Debug, Clone)]
enum Op {
    ToServer(Vec<u8>),
    ToClient(Vec<u8>),
    Advance(u64),
    Upload(bool),
    Download(u16, bool),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => frame_data().prop_map(Op::ToServer),
        4 => frame_data().prop_map(Op::ToClient),
        2 => (0u64..700).prop_map(Op::Advance),
        1 => any::<bool>().prop_map(Op::Upload),
        1 => (0u16..300, any::<bool>()).prop_map(|(len, block)| Op::Download(len, block)),
    ]
}

fn check_outputs(frame: Frame, id: u16) {
    assert_eq!(frame.id(), CanId::std(id));
    assert_eq!(frame.dlc(), 8);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(256), ..ProptestConfig::default() })]

    /// Random frames, requests and clock jumps never panic either state machine, outputs are
    /// always well-formed SDO frames, and every accepted request ends in exactly one event.
    #[test]
    fn random_frames_never_panic(ops in prop::collection::vec(op(), 0..200)) {
        let config = ClientConfig { timeout: Duration::from_millis(200), ..Default::default() };
        let mut client: SdoClient<256, 3> = SdoClient::new(node(), config);
        let mut server: SdoServer<256> =
            SdoServer::new(node(), ServerConfig { block_size: 4, ..Default::default() });
        let mut od = od_with(&pattern(40, 1));
        let mut now = Instant::ZERO;
        let mut pending: BTreeMap<RequestId, ()> = BTreeMap::new();
        for op in ops {
            match op {
                Op::ToServer(data) => {
                    let f = Frame::new(CanId::std(0x605), &data).unwrap();
                    prop_assert!(server.handle_frame(now, &f, &mut od));
                }
                Op::ToClient(data) => {
                    let f = Frame::new(CanId::std(0x585), &data).unwrap();
                    prop_assert!(client.handle_frame(now, &f));
                }
                Op::Advance(d) => {
                    now += Duration::from_millis(d);
                    client.handle_timeout(now);
                    server.handle_timeout(now);
                }
                Op::Upload(block) => {
                    if let Ok(id) = client.upload_with(now, OBJ.0, OBJ.1, options(block)) {
                        pending.insert(id, ());
                    }
                }
                Op::Download(len, block) => {
                    let data = pattern(len as usize, 7);
                    if let Ok(id) = client.download_with(now, OBJ.0, OBJ.1, &data, options(block)) {
                        pending.insert(id, ());
                    }
                }
            }
            prop_assert!(client.outstanding() <= 3);
            while let Some(f) = client.poll_transmit() {
                check_outputs(f, 0x605);
            }
            while let Some(f) = server.poll_transmit() {
                check_outputs(f, 0x585);
            }
            if let Some(t) = client.poll_timeout() {
                prop_assert!(t >= now);
            }
            while let Some(e) = client.poll_event() {
                prop_assert!(pending.remove(&e.id()).is_some(), "event for an unknown request");
            }
            while server.poll_event().is_some() {}
        }
        // Let every remaining request time out: each still gets exactly one event.
        for _ in 0..20 {
            now += Duration::from_secs(1);
            client.handle_timeout(now);
            server.handle_timeout(now);
            while client.poll_transmit().is_some() {}
            while let Some(e) = client.poll_event() {
                prop_assert!(pending.remove(&e.id()).is_some());
            }
        }
        prop_assert!(pending.is_empty(), "requests without an event: {pending:?}");
        prop_assert!(client.is_idle() && server.is_idle());
    }

    /// A working pair with junk frames injected in both directions still settles, and every
    /// request ends in exactly one event.
    #[test]
    fn pair_with_injected_junk_settles(
        value in prop::collection::vec(any::<u8>(), 0..=300),
        upload in any::<bool>(),
        block in any::<bool>(),
        junk in prop::collection::vec((any::<bool>(), frame_data()), 0..8),
    ) {
        let od = if upload { od_with(&value) } else { od_with(&[]) };
        let mut pair = Pair::<CAP>::new(od);
        let id = if upload {
            pair.client.upload_with(pair.now, OBJ.0, OBJ.1, options(block)).unwrap()
        } else {
            pair.client.download_with(pair.now, OBJ.0, OBJ.1, &value, options(block)).unwrap()
        };
        for (to_server, data) in junk {
            for _ in 0..3 {
                pair.step();
            }
            if to_server {
                let f = Frame::new(CanId::std(0x605), &data).unwrap();
                pair.server.handle_frame(pair.now, &f, &mut pair.od);
            } else {
                let f = Frame::new(CanId::std(0x585), &data).unwrap();
                pair.client.handle_frame(pair.now, &f);
            }
        }
        pair.drive();
        prop_assert_eq!(pair.client_events.len(), 1);
        // (Junk can pass for a valid segment, so the value itself is not checked here.)
        prop_assert_eq!(pair.client_events[0].id(), id);
        prop_assert!(pair.client.is_idle() && pair.server.is_idle());
    }
}
