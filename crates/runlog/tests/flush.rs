//! Chunks reach the disk on the flush interval while the writer keeps running.
//!
//! No assertion on timing precision: with a short interval a chunk of messages must appear
//! (within a generous deadline), with a long one it must not (the chunk size is set far
//! above what the test writes, so only the interval can close a chunk).

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::*;
use runlog::{LogConfig, RunLogger};

fn config(flush_interval: Duration) -> LogConfig {
    LogConfig {
        flush_interval,
        chunk_size: 64 << 20,
        ..LogConfig::default()
    }
}

/// Messages in whole chunks on disk now (the file has no summary yet: a scan).
fn on_disk(path: &Path) -> (u64, u64) {
    let info = runlog::info(path).unwrap();
    assert!(
        info.truncated.is_some(),
        "the writer is still running: no summary yet"
    );
    (info.message_count, info.chunk_count)
}

#[test]
fn the_header_topics_and_metadata_are_on_disk_at_once() {
    let dir = tempdir();
    let path = dir.path().join("start.mcap");
    let (_p, logger) =
        RunLogger::create_with(&path, &metadata(), &config(Duration::from_secs(3600))).unwrap();
    let info = runlog::info(&path).unwrap();
    assert_eq!(info.topics.len(), runlog::TOPICS.len());
    assert_eq!(
        info.metadata
            .iter()
            .map(|m| m.name.as_str())
            .collect::<Vec<_>>(),
        ["config", "run"]
    );
    assert_eq!(info.message_count, 0);
    assert!(info.library.starts_with("hilgate-runlog/"));
    drop(logger);
}

#[test]
fn a_short_flush_interval_puts_chunks_on_disk_while_running() {
    let dir = tempdir();
    let path = dir.path().join("flush.mcap");
    let (mut p, logger) =
        RunLogger::create_with(&path, &metadata(), &config(Duration::from_millis(50))).unwrap();
    let size0 = std::fs::metadata(&path).unwrap().len();
    let per_cycle = cycle_records(1).len() as u64; // cycle 1 has no event
    let mut flushed_chunks = 0;
    for round in 1..=3u64 {
        for r in cycle_records(round) {
            assert!(p.push(r));
        }
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let (messages, chunks) = on_disk(&path);
            if messages == round * per_cycle {
                assert!(chunks > flushed_chunks, "a new chunk holds them");
                flushed_chunks = chunks;
                break;
            }
            assert!(
                Instant::now() < deadline,
                "no flush after 20 s with a 50 ms interval"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(logger.is_running());
    }
    assert!(std::fs::metadata(&path).unwrap().len() > size0);
    let stats = logger.finish().unwrap();
    assert_eq!(stats.records, 3 * per_cycle);
}

#[test]
fn a_long_flush_interval_keeps_the_open_chunk_in_memory() {
    let dir = tempdir();
    let path = dir.path().join("noflush.mcap");
    let (mut p, logger) =
        RunLogger::create_with(&path, &metadata(), &config(Duration::from_secs(3600))).unwrap();
    let size0 = std::fs::metadata(&path).unwrap().len();
    for r in cycle_records(1) {
        assert!(p.push(r));
    }
    // Long enough for the writer to have taken every record (it polls every 1 ms).
    let deadline = Instant::now() + Duration::from_secs(20);
    while p.free_slots() < p.capacity() {
        assert!(Instant::now() < deadline);
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(on_disk(&path).0, 0);
    assert_eq!(
        std::fs::metadata(&path).unwrap().len(),
        size0,
        "nothing written since the start"
    );
    let stats = logger.finish().unwrap();
    assert_eq!(stats.records, cycle_records(1).len() as u64);
}
