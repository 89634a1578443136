//! Shared test helpers: a synthetic run with every record kind, and an MCAP reader built on
//! the mcap crate (not on this crate's own reading code).

#![allow(dead_code, unreachable_pub)]

use std::collections::BTreeMap;
use std::path::Path;

use runlog::{
    Call, CallRecord, ChainRecord, CycleTiming, Direction, DriveMode, FrameRecord, Level,
    LogConfig, LogProducer, PoseRecord, PoseSource, Record, RunLogger, RunMetadata, RunStats,
    TimeBase,
};

pub const CONFIG_TOML: &str = "[simulation]\nseed = 7\n\n[cycle]\nperiod_us = 2000\n";

pub fn metadata() -> RunMetadata {
    RunMetadata {
        config_toml: CONFIG_TOML.into(),
        controller: "asmc".into(),
        seed: Some(7),
        git_describe: Some("v0.1.0-3-gabcdef0".into()),
        hilgate_version: String::new(),
        time_base: TimeBase::Sync,
        extra: BTreeMap::from([("mode".into(), "lockstep".into())]),
    }
}

/// A test directory that is removed on drop.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("runlog-test-")
        .tempdir()
        .unwrap()
}

/// The records of control cycle `k` (t = 2 ms k): SYNC, 4 RPDOs, 4 TPDOs, a vision frame,
/// 3 poses, 4 chains and the cycle record (17 records); every 50th cycle also an event.
pub fn cycle_records(k: u64) -> Vec<Record> {
    let t = 2000 * k;
    let f = |dir, id: u32, data: &[u8]| {
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Record::Frame(FrameRecord {
            t_us: t,
            dir,
            id,
            extended: false,
            rtr: false,
            len: data.len() as u8,
            data: d,
            bus: None,
            not_sent: None,
        })
    };
    let mut v = vec![f(Direction::Tx, 0x080, &[])];
    for n in 1..=4u32 {
        v.push(f(
            Direction::Tx,
            0x200 + n,
            &[0x0F, 0, n as u8, (k & 0xFF) as u8, 0, 0],
        ));
    }
    for n in 1..=4u32 {
        v.push(f(Direction::Rx, 0x180 + n, &[0x37, 0x16, 1, 2, 3, 4, 5, 6]));
    }
    v.push(f(Direction::Rx, 0x18A, &[1, 2, 3, 4, 5, 6]));
    let s = k as f64 * 1e-3;
    for (i, which) in PoseSource::ALL.into_iter().enumerate() {
        v.push(Record::Pose(PoseRecord {
            t_us: t,
            which,
            y_mm: 30.0 * s.sin() + i as f64 * 0.01,
            z_mm: -30.0 + s.cos(),
            beta_deg: 0.5 * s,
        }));
    }
    for chain in 1..=4u8 {
        v.push(Record::Chain(chain_record(t, chain, s)));
    }
    v.push(Record::Cycle(CycleTiming {
        t_us: t,
        cycle: k,
        wake_latency_ns: Some((k % 7) as i64 * 1000 - 3000),
        compute_wake_latency_ns: if k.is_multiple_of(2) {
            Some(2000)
        } else {
            None
        },
        compute_ns: Some(40_000 + k % 100),
        sync_to_tx_ns: Some(90_000),
        overrun: Some(k.is_multiple_of(97)),
        missed_tpdos: (k % 16) as u8,
        queue_dropped: 12345, // replaced by push
    }));
    if k.is_multiple_of(50) {
        v.push(Record::event(
            t,
            Level::Info,
            100,
            &format!("cycle {k} reached"),
        ));
    }
    // The cycle's SYNC timer: after the cycle's 10 frames and those of the cycles before.
    v.push(Record::Call(CallRecord {
        t_us: t,
        call: Call::Timeout,
        frames_before: 10 * (k + 1),
    }));
    v
}

pub fn chain_record(t_us: u64, chain: u8, s: f64) -> ChainRecord {
    ChainRecord {
        t_us,
        chain,
        theta_d_rad: s,
        theta_rad: s - 1e-4,
        theta_dot_rad_s: 1.0,
        theta_ddot_rad_s2: 0.0,
        u: 0.38 * f64::from(chain),
        s: 1e-3,
        dhat: -0.5,
        switching: 0.25,
        force_n: 10.0 * f64::from(chain),
        target: 1000 * i32::from(chain),
        mode: if chain == 4 {
            DriveMode::Cst
        } else {
            DriveMode::Csv
        },
        following_error_rad: 1e-4,
        identification: None,
    }
}

/// Writes a finished log of `cycles` cycles with `config`.
pub fn write_log(path: &Path, cycles: u64, config: &LogConfig) -> RunStats {
    let (mut p, logger) = RunLogger::create_with(path, &metadata(), config).unwrap();
    for k in 0..cycles {
        for r in cycle_records(k) {
            assert!(push_wait(&mut p, r), "the writer thread stopped");
        }
    }
    logger.finish().unwrap()
}

/// Pushes, retrying while the queue is full (each refused push counts as a drop, as it
/// would on the RT thread); `false` if the writer has gone away.
pub fn push_wait(p: &mut LogProducer, r: Record) -> bool {
    loop {
        let before = p.dropped();
        if p.push(r) {
            return true;
        }
        assert_eq!(p.dropped(), before + 1);
        if p.is_abandoned() {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_micros(100));
    }
}

/// One message as the mcap crate reads it.
#[derive(Debug, Clone)]
pub struct Msg {
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub sequence: u32,
    pub json: serde_json::Value,
}

/// Every message of a complete file, in file order, via mcap::MessageStream.
pub fn read_messages(path: &Path) -> Vec<Msg> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap();
            Msg {
                topic: m.channel.topic.clone(),
                schema_name: schema.name.clone(),
                schema_encoding: schema.encoding.clone(),
                message_encoding: m.channel.message_encoding.clone(),
                log_time: m.log_time,
                publish_time: m.publish_time,
                sequence: m.sequence,
                json: serde_json::from_slice(&m.data).expect("message is JSON"),
            }
        })
        .collect()
}

/// Messages per topic.
pub fn counts(msgs: &[Msg]) -> BTreeMap<String, u64> {
    let mut c = BTreeMap::new();
    for m in msgs {
        *c.entry(m.topic.clone()).or_default() += 1;
    }
    c
}

/// The summary of a complete file.
pub fn summary(path: &Path) -> mcap::Summary {
    let bytes = std::fs::read(path).unwrap();
    mcap::Summary::read(&bytes).unwrap().expect("a summary")
}

/// For each chunk of a complete file (from its chunk index): (start offset, end offset,
/// messages in it).
pub fn chunks(path: &Path) -> Vec<(u64, u64, u64)> {
    let bytes = std::fs::read(path).unwrap();
    let s = mcap::Summary::read(&bytes).unwrap().unwrap();
    s.chunk_indexes
        .iter()
        .map(|ci| {
            let n = s.stream_chunk(&bytes, ci).unwrap().count() as u64;
            (
                ci.chunk_start_offset,
                ci.chunk_start_offset + ci.chunk_length,
                n,
            )
        })
        .collect()
}

/// A copy of `src` cut to `len` bytes.
pub fn cut(src: &Path, dst: &Path, len: u64) {
    let bytes = std::fs::read(src).unwrap();
    std::fs::write(dst, &bytes[..len as usize]).unwrap();
}

/// The sample run log (docs/mcap.md, "Reading"): 250 cycles of every record kind in several
/// chunks, then the edge cases a reader must take: null for a non-finite number, a cut
/// UTF-8 text, an error event, an extended RTR frame. Also validated against its schemas by
/// tests/mcap_schemas.rs.
pub fn write_sample(path: &Path) -> RunStats {
    // Small chunks, so the sample has several.
    let config = LogConfig {
        chunk_size: 32 << 10,
        ..LogConfig::default()
    };
    let (mut p, logger) = RunLogger::create_with(path, &metadata(), &config).unwrap();
    for k in 0..250 {
        for r in cycle_records(k) {
            assert!(push_wait(&mut p, r));
        }
    }
    // The edge cases a reader must take: null for a non-finite number, a cut UTF-8 text,
    // an error event, an extended RTR frame.
    let nan = PoseRecord {
        t_us: 500_000,
        which: PoseSource::Measured,
        y_mm: f64::NAN,
        z_mm: 1.0,
        beta_deg: 0.0,
    };
    assert!(push_wait(&mut p, Record::Pose(nan)));
    let long = "vision node lost the marker — ".repeat(6);
    assert!(push_wait(
        &mut p,
        Record::event(500_000, Level::Error, 301, &long)
    ));
    let rtr = runlog::FrameRecord {
        t_us: 500_000,
        dir: runlog::Direction::Tx,
        id: 0x1ABC_DEF0,
        extended: true,
        rtr: true,
        len: 2,
        data: [0; 8],
        bus: None,
        not_sent: None,
    };
    assert!(push_wait(&mut p, Record::Frame(rtr)));
    // The optional fields and call kinds of multi-bus and real-time runs: a frame on bus 1
    // the bus refused (ENOBUFS), one refused with no errno, a bus error frame, a link going
    // down and up, a stop.
    for not_sent in [
        runlog::NotSent { errno: Some(105) },
        runlog::NotSent { errno: None },
    ] {
        let refused = runlog::FrameRecord {
            bus: Some(1),
            not_sent: Some(not_sent),
            ..rtr
        };
        assert!(push_wait(&mut p, Record::Frame(refused)));
    }
    let iface = runlog::IfaceLabel::new("can1");
    for (i, call) in [
        Call::Bus(runlog::BusCall {
            iface,
            bus: None,
            event: runlog::BusCallEvent::ErrorFrame {
                class: 0x0004,
                data: [0, 0x08, 0, 0, 0, 0, 0x60, 0],
            },
        }),
        Call::Bus(runlog::BusCall {
            iface,
            bus: Some(1),
            event: runlog::BusCallEvent::LinkDown,
        }),
        Call::Bus(runlog::BusCall {
            iface,
            bus: None,
            event: runlog::BusCallEvent::LinkUp,
        }),
        Call::Stop,
    ]
    .into_iter()
    .enumerate()
    {
        let record = CallRecord {
            t_us: 500_000 + i as u64,
            call,
            frames_before: 2510,
        };
        assert!(push_wait(&mut p, Record::Call(record)));
    }
    let stats = logger.finish().unwrap();
    assert!(stats.chunks > 3);
    stats
}
