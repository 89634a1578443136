//! Bodies of the fuzz targets, shared by the libFuzzer entry points (feature `libfuzzer`)
//! and the stable replay binaries.
//!
//! Input layout: a sequence of records `[id_lo, id_hi | flags, len, data...]`. Bits 0-2 of
//! the second byte extend the 11-bit identifier, bit 6 makes the frame a remote frame and
//! bit 7 an extended one; `len` is taken modulo 9 and the data is zero-padded if the input
//! runs out. Each service's decoder is one line in [`decode_frame`].

use std::fmt::Debug;
use std::path::Path;

use canopen::cia402::{
    Controlword, Device, DeviceConfig, Mode, Sequencer, SequencerConfig, Statusword,
};
use canopen::emcy::EmcyConsumer;
use canopen::frame::{CanId, Frame};
use canopen::heartbeat::HeartbeatConsumer;
use canopen::nmt::{NmtMaster, NmtSlave};
use canopen::od::DataType;
use canopen::pdo::{CompiledMapping, MappingEntry, PdoCobId};
use canopen::sync::{SyncConsumer, SyncConsumerConfig};
use canopen::wire::emcy::EmcyRepr;
use canopen::wire::heartbeat::HeartbeatRepr;
use canopen::wire::nmt::NmtRepr;
use canopen::wire::sdo::{BlockSegment, ClientRepr, ServerRepr};
use canopen::wire::sync::SyncRepr;
use canopen::{Duration, Instant, NodeId};

/// A successful parse, emitted, parses again to a repr that emits the same frame.
fn canonical<R, E: Debug>(
    parsed: Result<R, E>,
    emit: impl Fn(&R) -> Frame,
    parse: impl Fn(&Frame) -> Result<R, E>,
) {
    if let Ok(repr) = parsed {
        let once = emit(&repr);
        let again = parse(&once).expect("an emitted frame parses");
        assert_eq!(emit(&again), once);
    }
}

/// Split the next frame off `data`.
pub fn next_frame(data: &[u8]) -> Option<(Frame, &[u8])> {
    let (&lo, rest) = data.split_first()?;
    let (&hi, rest) = rest.split_first().unwrap_or((&0, &[]));
    let (&len, rest) = rest.split_first().unwrap_or((&0, &[]));
    let raw = u16::from(lo) | (u16::from(hi & 0x07) << 8);
    let id = if hi & 0x80 != 0 {
        CanId::Extended(u32::from(raw) | (u32::from(hi & 0x38) << 8))
    } else {
        CanId::Standard(raw)
    };
    let len = usize::from(len % 9);
    let take = len.min(rest.len());
    let mut buf = [0u8; 8];
    buf[..take].copy_from_slice(&rest[..take]);
    let frame = if hi & 0x40 != 0 {
        Frame::remote(id, len as u8)
    } else {
        Frame::new(id, &buf[..len]).expect("at most 8 bytes")
    };
    Some((frame, &rest[take..]))
}

/// A successful parse must survive emit and parse again unchanged.
fn round_trip<R: PartialEq + Debug, E: Debug>(
    parsed: Result<R, E>,
    emit: impl Fn(&R) -> Frame,
    parse: impl Fn(&Frame) -> Result<R, E>,
) {
    if let Ok(repr) = parsed {
        let again = parse(&emit(&repr)).expect("an emitted frame parses");
        assert_eq!(again, repr);
    }
}

/// The mapping of the gateway's drive TPDO: statusword, velocity actual, torque actual.
fn drive_tpdo() -> CompiledMapping {
    CompiledMapping::from_typed([
        (MappingEntry::new(0x6041, 0, 16), DataType::Unsigned16),
        (MappingEntry::new(0x606C, 0, 32), DataType::Integer32),
        (MappingEntry::new(0x6077, 0, 16), DataType::Integer16),
    ])
    .expect("a valid mapping")
}

/// Run every wire decoder on one frame.
pub fn decode_frame(frame: &Frame, tpdo: &CompiledMapping) {
    round_trip(NmtRepr::parse(frame), NmtRepr::emit, NmtRepr::parse);
    round_trip(
        HeartbeatRepr::parse(frame),
        HeartbeatRepr::emit,
        HeartbeatRepr::parse,
    );
    round_trip(SyncRepr::parse(frame), SyncRepr::emit, SyncRepr::parse);
    round_trip(EmcyRepr::parse(frame), EmcyRepr::emit, EmcyRepr::parse);
    // SDO reprs keep the padding of a short segment as received and emit it as zeros, so
    // the property is one step later: emitting what an emitted frame parses to is stable.
    let id = frame.id();
    canonical(ClientRepr::parse(frame), |r| r.emit_with_cob_id(id), ClientRepr::parse);
    canonical(ServerRepr::parse(frame), |r| r.emit_with_cob_id(id), ServerRepr::parse);
    canonical(BlockSegment::parse(frame), |r| r.emit_with_cob_id(id), BlockSegment::parse);
    let _ = tpdo.decode_raw(frame.data(), &mut [0u64; 3]);
    let _ =
        PdoCobId::from_raw(u32::from_le_bytes(frame.padded()[..4].try_into().unwrap())).can_id();
}

/// Target `wire_decoders`: every decoder on every frame of the input.
pub fn wire_decoders(mut data: &[u8]) {
    let tpdo = drive_tpdo();
    while let Some((frame, rest)) = next_frame(data) {
        decode_frame(&frame, &tpdo);
        data = rest;
    }
}

/// Target `state_machines`: the frames of the input, 1 ms apart, into every receiving state
/// machine; each frame's first data byte pair also drives a virtual drive's controlword and
/// a sequencer's statusword. Outputs are drained after every input.
pub fn state_machines(mut data: &[u8]) {
    let node = NodeId::new(5).expect("valid node");
    let mut slave = NmtSlave::new(node, Duration::from_millis(10));
    let mut master = NmtMaster::<4>::new();
    let mut hb = HeartbeatConsumer::<4>::new();
    let mut sync = SyncConsumer::new(SyncConsumerConfig {
        period: Some(Duration::from_millis(2)),
        window: Some(Duration::from_micros(500)),
        overflow: 10,
        ..Default::default()
    })
    .expect("valid config");
    let mut emcy = EmcyConsumer::new();
    let mut drive = Device::new(DeviceConfig::default());
    let mut seq = Sequencer::new(SequencerConfig::default());
    let mut now = Instant::ZERO;
    slave.boot(now).expect("fresh slave");
    drive.power_on(now);
    seq.enable(now, Mode::CyclicSynchronousVelocity);
    for id in 1..=4 {
        let n = NodeId::new(id).expect("valid node");
        master.track(n).expect("room");
        hb.monitor(n, Duration::from_millis(5)).expect("room");
        hb.expect_boot(now, n, Duration::from_millis(20))
            .expect("monitored");
    }
    while let Some((frame, rest)) = next_frame(data) {
        data = rest;
        now += Duration::from_millis(1);
        slave.handle_frame(now, &frame);
        master.handle_frame(now, &frame);
        hb.handle_frame(now, &frame);
        sync.handle_frame(now, &frame);
        emcy.handle_frame(now, &frame);
        let word = u16::from_le_bytes([frame.padded()[0], frame.padded()[1]]);
        drive.write_controlword(now, Controlword(word));
        let _ = drive.request_mode(now, Mode::from_raw(frame.padded()[2] as i8));
        seq.update(
            now,
            Statusword(word),
            Mode::from_raw(frame.padded()[3] as i8),
        );
        for_each_output(
            &mut slave,
            &mut master,
            &mut hb,
            &mut sync,
            &mut emcy,
            &mut drive,
            &mut seq,
            now,
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn for_each_output(
    slave: &mut NmtSlave,
    master: &mut NmtMaster<4>,
    hb: &mut HeartbeatConsumer<4>,
    sync: &mut SyncConsumer,
    emcy: &mut EmcyConsumer,
    drive: &mut Device,
    seq: &mut Sequencer,
    now: Instant,
) {
    slave.handle_timeout(now);
    hb.handle_timeout(now);
    sync.handle_timeout(now);
    drive.handle_timeout(now);
    seq.handle_timeout(now);
    while let Some(f) = slave.poll_transmit() {
        master.handle_frame(now, &f);
    }
    while master.poll_transmit().is_some() {}
    while slave.poll_event().is_some() {}
    while master.poll_event().is_some() {}
    while hb.poll_event().is_some() {}
    while sync.poll_event().is_some() {}
    while emcy.poll_event().is_some() {}
    while drive.poll_event().is_some() {}
    while seq.poll_event().is_some() {}
    assert_eq!(drive.statusword().state(), Some(drive.state()));
}

/// Replay every file named on the command line (directories: every file inside) through
/// `target`; the stable stand-in for a fuzzer run.
pub fn replay_args(target: fn(&[u8])) {
    let mut count = 0usize;
    for arg in std::env::args_os().skip(1) {
        count += replay_path(Path::new(&arg), target);
    }
    println!("replayed {count} inputs");
}

fn replay_path(path: &Path, target: fn(&[u8])) -> usize {
    if path.is_dir() {
        let mut entries: Vec<_> = std::fs::read_dir(path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .filter_map(Result::ok)
            .map(|e| e.path())
            .collect();
        entries.sort();
        entries.iter().map(|p| replay_path(p, target)).sum()
    } else {
        let data = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        target(&data);
        1
    }
}

/// A seeded corpus: one record per golden frame of each service (NMT, SYNC, heartbeat, EMCY,
/// SDO client and server frames of every kind, an RPDO), each input a few of them in a row,
/// then `mutations` copies with seeded byte flips. Same seed, same corpus.
pub fn seeded_corpus(seed: u64, mutations: usize) -> Vec<Vec<u8>> {
    const GOLDEN: &[(u16, &[u8])] = &[
        (0x000, &[0x01, 0x00]),
        (0x000, &[0x81, 0x05]),
        (0x080, &[]),
        (0x080, &[0x07]),
        (0x705, &[0x00]),
        (0x705, &[0x7F]),
        (0x085, &[0x10, 0x23, 0x03, 0, 0, 0, 0, 0]),
        (0x605, &[0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0]),
        (0x605, &[0x2B, 0x17, 0x10, 0x00, 0x64, 0, 0, 0]),
        (0x605, &[0x21, 0x08, 0x10, 0x00, 0x0A, 0, 0, 0]),
        (0x605, &[0x00, b'h', b'i', b'l', b'g', b'a', b't', b'e']),
        (0x605, &[0x60, 0, 0, 0, 0, 0, 0, 0]),
        (0x605, &[0xC6, 0x00, 0x20, 0x01, 0x10, 0, 0, 0]),
        (0x605, &[0xA4, 0x00, 0x20, 0x01, 0x7F, 0x00, 0, 0]),
        (0x605, &[0x80, 0x18, 0x10, 0x01, 0x00, 0x00, 0x02, 0x06]),
        (0x585, &[0x43, 0x18, 0x10, 0x01, 0x1C, 0x0A, 0, 0]),
        (0x585, &[0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0]),
        (0x585, &[0x41, 0x08, 0x10, 0x00, 0x0A, 0, 0, 0]),
        (0x585, &[0xA2, 0x7F, 0x10, 0, 0, 0, 0, 0]),
        (0x585, &[0x81, 1, 2, 3, 4, 5, 6, 7]),
        (0x205, &[0x0F, 0x00, 0x10, 0x27, 0x00, 0x00]),
    ];
    let record = |id: u16, data: &[u8]| {
        let mut r = vec![id as u8, (id >> 8) as u8, data.len() as u8];
        r.extend_from_slice(data);
        r
    };
    let mut x = seed | 1;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut corpus: Vec<Vec<u8>> = GOLDEN.iter().map(|&(id, d)| record(id, d)).collect();
    for w in GOLDEN.windows(4) {
        corpus.push(w.iter().flat_map(|&(id, d)| record(id, d)).collect());
    }
    let base = corpus.len();
    for i in 0..mutations {
        let mut input = corpus[i % base].clone();
        for _ in 0..1 + next() % 4 {
            let at = (next() as usize) % input.len();
            input[at] ^= 1 << (next() % 8);
        }
        corpus.push(input);
    }
    corpus
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_targets_run_over_the_seeded_corpus() {
        let corpus = seeded_corpus(0x5EED_CA11, 4000);
        assert!(corpus.len() > 4000);
        assert_eq!(corpus, seeded_corpus(0x5EED_CA11, 4000), "the corpus is seeded");
        for input in &corpus {
            wire_decoders(input);
            state_machines(input);
        }
    }

    #[test]
    fn golden_sdo_frames_parse_and_round_trip() {
        let corpus = seeded_corpus(1, 0);
        let (upload, _) = next_frame(&corpus[7]).unwrap();
        let repr = ClientRepr::parse(&upload).expect("an initiate upload request parses");
        assert_eq!(ClientRepr::parse(&repr.emit_with_cob_id(upload.id())), Ok(repr));
        let (response, _) = next_frame(&corpus[15]).unwrap();
        assert!(ServerRepr::parse(&response).is_ok(), "an expedited upload response parses");
    }

    #[test]
    fn targets_accept_any_bytes() {
        let mut x: u32 = 0x1234_5678;
        let mut buf = vec![0u8; 4096];
        for b in buf.iter_mut() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            *b = x as u8;
        }
        for len in [0, 1, 2, 3, 11, 100, 4096] {
            wire_decoders(&buf[..len]);
            state_machines(&buf[..len]);
        }
        // The golden frames of each service are reached by the record layout.
        let nmt = [0x00, 0x00, 2, 0x01, 0x05];
        let (f, rest) = next_frame(&nmt).unwrap();
        assert_eq!(f.to_string(), "000#0105");
        assert!(rest.is_empty());
    }
}
