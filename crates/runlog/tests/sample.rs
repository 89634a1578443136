//! Writes a sample run log with every record kind for the python reader check
//! (tests/mcap_read.py): to the path in HILGATE_MCAP_SAMPLE if set, else to a temp dir.
//!
//!     HILGATE_MCAP_SAMPLE=target/sample.mcap cargo test -p hilgate-runlog --test sample
//!     target/venv/bin/python3 tests/mcap_read.py target/sample.mcap

mod common;

use std::path::PathBuf;

use common::*;
use runlog::{Level, LogConfig, PoseRecord, PoseSource, Record, RunLogger};

#[test]
fn write_the_sample_run_log() {
    let dir = tempdir();
    let path = std::env::var_os("HILGATE_MCAP_SAMPLE")
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.path().join("sample.mcap"));
    // Small chunks, so the sample has several.
    let config = LogConfig {
        chunk_size: 32 << 10,
        ..LogConfig::default()
    };
    let (mut p, logger) = RunLogger::create_with(&path, &metadata(), &config).unwrap();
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
    let stats = logger.finish().unwrap();
    assert!(stats.chunks > 3);
    let info = runlog::info(&path).unwrap();
    assert!(info.truncated.is_none());
    assert_eq!(info.message_count, stats.messages);
    assert!(
        info.topics
            .iter()
            .filter(|t| ![runlog::TF, runlog::SCENE]
                .map(|i| runlog::TOPICS[i].topic)
                .contains(&t.topic.as_str()))
            .all(|t| t.message_count > 0),
        "every record topic has messages (the scene's are a tap's, none here)"
    );
    eprintln!(
        "sample: {} ({} messages, {} bytes)",
        path.display(),
        stats.messages,
        stats.bytes
    );
}
