//! Writes a sample run log with every record kind for the python reader check
//! (tests/mcap_read.py): to the path in HILGATE_MCAP_SAMPLE if set, else to a temp dir.
//!
//!     HILGATE_MCAP_SAMPLE=target/sample.mcap cargo test -p hilgate-runlog --test sample
//!     target/venv/bin/python3 tests/mcap_read.py target/sample.mcap

mod common;

use std::path::PathBuf;

use common::*;

#[test]
fn write_the_sample_run_log() {
    let dir = tempdir();
    let path = std::env::var_os("HILGATE_MCAP_SAMPLE")
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.path().join("sample.mcap"));
    let stats = write_sample(&path);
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
