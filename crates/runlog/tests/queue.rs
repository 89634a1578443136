//! A full real-time queue drops and counts, and never blocks.

mod common;

use std::time::Duration;

use common::*;
use runlog::{CycleTiming, LogConfig, Record, RunLogger};

fn cycle(k: u64) -> Record {
    Record::Cycle(CycleTiming {
        t_us: 2000 * k,
        cycle: k,
        wake_latency_ns: None,
        compute_wake_latency_ns: None,
        compute_ns: None,
        sync_to_tx_ns: None,
        overrun: None,
        missed_tpdos: 0,
        queue_dropped: u64::MAX, // replaced by push
    })
}

#[test]
fn a_full_queue_drops_counts_and_never_blocks() {
    let dir = tempdir();
    let path = dir.path().join("drops.mcap");
    let config = LogConfig {
        queue_capacity: 4,
        ..LogConfig::default()
    };
    let (mut p, logger) = RunLogger::create_with(&path, &metadata(), &config).unwrap();
    assert_eq!(p.capacity(), 4);
    let n = 200_000u64;
    let mut ok = 0u64;
    let mut drops_seen = Vec::new(); // queue_dropped each accepted cycle record must carry
    for k in 0..n {
        let before = p.dropped();
        if p.push(cycle(k)) {
            ok += 1;
            drops_seen.push((k, before));
        } else {
            assert_eq!(p.dropped(), before + 1);
        }
    }
    let dropped = p.dropped();
    // 200 000 pushes into 4 slots against a writer that serialises JSON: it cannot keep up.
    assert!(dropped > 0, "expected drops");
    assert_eq!(ok + dropped, n);

    let stats = logger.finish().unwrap();
    assert_eq!(stats.dropped, dropped);
    assert_eq!(stats.records, ok);

    let msgs = read_messages(&path);
    assert_eq!(msgs.len() as u64, ok);
    for (m, (k, before)) in msgs.iter().zip(&drops_seen) {
        assert_eq!(m.json["cycle"], *k);
        assert_eq!(m.json["queue_dropped"], *before, "cycle {k}");
    }
    let info = runlog::info(&path).unwrap();
    assert_eq!(
        info.metadata("run_stats").unwrap()["queue_dropped"],
        dropped.to_string()
    );
}

#[test]
fn pushing_after_the_writer_stopped_only_counts_drops() {
    let dir = tempdir();
    let path = dir.path().join("after.mcap");
    let config = LogConfig {
        queue_capacity: 8,
        ..LogConfig::default()
    };
    let (mut p, logger) = RunLogger::create_with(&path, &metadata(), &config).unwrap();
    logger.finish().unwrap();
    assert!(p.is_abandoned());
    let accepted = (0..100).filter(|&k| p.push(cycle(k))).count();
    assert_eq!(accepted, 8, "the ring fills and then drops");
    assert_eq!(p.dropped(), 92);
    // The file is complete and unaffected.
    let info = runlog::info(&path).unwrap();
    assert!(info.truncated.is_none());
    assert_eq!(info.message_count, 0);
}

#[test]
fn a_slow_drain_loses_nothing_when_the_queue_has_room() {
    let dir = tempdir();
    let path = dir.path().join("room.mcap");
    let (mut p, logger) = RunLogger::create(&path, &metadata()).unwrap();
    // 500 cycles of a 2 ms loop at full speed: 8.5k records fit the default 64k queue.
    for k in 0..500 {
        for r in cycle_records(k) {
            assert!(p.push(r));
        }
    }
    std::thread::sleep(Duration::from_millis(10));
    let stats = logger.finish().unwrap();
    assert_eq!(stats.dropped, 0);
    assert_eq!(p.dropped(), 0);
}
