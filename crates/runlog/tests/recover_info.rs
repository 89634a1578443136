//! `recover` and `info` on complete, cut and killed files.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use runlog::{LogConfig, RunLogger};

/// A finished log with small chunks (many of them).
fn many_chunks(path: &Path) -> runlog::RunStats {
    let config = LogConfig {
        chunk_size: 16 << 10,
        ..LogConfig::default()
    };
    let stats = write_log(path, 400, &config);
    assert!(stats.chunks > 20, "{} chunks", stats.chunks);
    stats
}

/// Messages in the chunks that lie entirely before `cut`, from the original's chunk index.
fn expected_before(chunks: &[(u64, u64, u64)], cut: u64) -> u64 {
    chunks
        .iter()
        .filter(|(_, end, _)| *end <= cut)
        .map(|(_, _, n)| n)
        .sum()
}

#[test]
fn recover_keeps_every_whole_chunk_before_a_cut_at_half() {
    let dir = tempdir();
    let full = dir.path().join("full.mcap");
    let stats = many_chunks(&full);
    let chunks = chunks(&full);
    assert_eq!(chunks.iter().map(|c| c.2).sum::<u64>(), stats.messages);

    let half = stats.bytes / 2;
    let cut_path = dir.path().join("cut.mcap");
    cut(&full, &cut_path, half);
    let expected = expected_before(&chunks, half);
    assert!(expected > 0 && expected < stats.messages);

    let out = dir.path().join("recovered.mcap");
    let r = runlog::recover(&cut_path, &out).unwrap();
    assert_eq!(r.messages, expected);
    assert_eq!(
        r.chunks,
        chunks.iter().filter(|c| c.1 <= half).count() as u64
    );
    assert_eq!(r.channels, runlog::TOPICS.len() as u64);
    assert_eq!(r.metadata, 2, "config and run; run_stats is at the end");
    assert_eq!(r.input_bytes, half);
    let t = r.truncated.as_ref().expect("the cut is reported");
    assert!(t.valid_up_to <= half);
    assert!(t.reason.contains("ends inside"), "{}", t.reason);

    // The output is a valid MCAP with a summary, read by the mcap crate.
    let s = summary(&out);
    assert_eq!(s.stats.as_ref().unwrap().message_count, expected);
    assert_eq!(s.channels.len(), runlog::TOPICS.len());
    let msgs = read_messages(&out);
    assert_eq!(msgs.len() as u64, expected);
    // The same messages as the original's first ones, in order.
    let orig = read_messages(&full);
    for (a, b) in msgs.iter().zip(&orig) {
        assert_eq!(
            (&a.topic, a.log_time, a.sequence, &a.json),
            (&b.topic, b.log_time, b.sequence, &b.json)
        );
    }
    let info = runlog::info(&out).unwrap();
    assert!(info.truncated.is_none() && info.from_summary);
    assert_eq!(info.message_count, expected);
}

#[test]
fn recover_at_many_cut_points() {
    let dir = tempdir();
    let full = dir.path().join("full.mcap");
    let stats = many_chunks(&full);
    let chunks = chunks(&full);
    let out = dir.path().join("out.mcap");
    let cut_path = dir.path().join("cut.mcap");
    // Inside the header, just after the metadata, at and around chunk ends, inside the
    // summary, the whole file.
    let mut cuts = vec![12, 300, stats.bytes - 10, stats.bytes];
    for &(start, end, _) in chunks.iter().step_by(chunks.len() / 8) {
        cuts.extend([start, start + 1, end - 1, end, end + 1]);
    }
    for len in cuts {
        cut(&full, &cut_path, len);
        let r = runlog::recover(&cut_path, &out).unwrap_or_else(|e| panic!("cut at {len}: {e}"));
        let want = if len == stats.bytes {
            stats.messages
        } else {
            expected_before(&chunks, len)
        };
        assert_eq!(r.messages, want, "cut at {len}");
        assert_eq!(read_messages(&out).len() as u64, want, "cut at {len}");
        // info on the cut file says the same.
        let info = runlog::info(&cut_path).unwrap();
        assert_eq!(info.message_count, want, "info, cut at {len}");
        assert_eq!(info.truncated.is_none(), len == stats.bytes, "cut at {len}");
    }
}

#[test]
fn info_on_a_complete_file_reads_the_summary() {
    let dir = tempdir();
    let path = dir.path().join("full.mcap");
    let stats = many_chunks(&path);
    let info = runlog::info(&path).unwrap();
    assert!(info.from_summary);
    assert!(info.truncated.is_none());
    assert_eq!(info.message_count, stats.messages);
    assert_eq!(info.chunk_count, stats.chunks);
    assert_eq!(info.file_size, stats.bytes);
    assert_eq!(info.topics.len(), runlog::TOPICS.len());
    for (t, spec) in info.topics.iter().zip(runlog::TOPICS.iter()) {
        assert_eq!(
            (t.topic.as_str(), t.schema_name.as_str()),
            (spec.topic, spec.schema_name)
        );
        assert_eq!(
            (t.schema_encoding.as_str(), t.message_encoding.as_str()),
            ("jsonschema", "json")
        );
    }
    assert_eq!(info.topic("/cycle").unwrap().message_count, 400);
    assert_eq!(info.topic("/can/frames").unwrap().message_count, 4000);
    assert_eq!(info.topic("/events").unwrap().message_count, 8);
    assert_eq!(info.log_time_range_ns, Some((0, 399 * 2_000_000)));
    assert_eq!(info.duration(), Duration::from_millis(798));
    let names: Vec<&str> = info.metadata.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["config", "run", "run_stats"]);
    assert_eq!(info.metadata("run").unwrap()["controller"], "asmc");
    assert_eq!(info.metadata("config").unwrap()["toml"], CONFIG_TOML);

    // The scan of the same data (footer removed) agrees on everything but the flags.
    let cut_path = dir.path().join("nofooter.mcap");
    cut(&path, &cut_path, stats.bytes - 8);
    let scanned = runlog::info(&cut_path).unwrap();
    assert!(!scanned.from_summary);
    assert!(
        scanned
            .truncated
            .as_ref()
            .unwrap()
            .reason
            .contains("summary")
    );
    assert_eq!(scanned.topics, info.topics);
    assert_eq!(scanned.message_count, info.message_count);
    assert_eq!(scanned.chunk_count, info.chunk_count);
    assert_eq!(scanned.log_time_range_ns, info.log_time_range_ns);
    assert_eq!(scanned.metadata, info.metadata);
    assert_eq!(scanned.library, info.library);
}

#[test]
fn info_on_a_file_cut_at_half_counts_the_whole_chunks() {
    let dir = tempdir();
    let path = dir.path().join("full.mcap");
    let stats = many_chunks(&path);
    let chunks = chunks(&path);
    let cut_path = dir.path().join("cut.mcap");
    cut(&path, &cut_path, stats.bytes / 2);
    let info = runlog::info(&cut_path).unwrap();
    assert!(!info.from_summary);
    let t = info.truncated.as_ref().unwrap();
    assert!(t.valid_up_to <= stats.bytes / 2);
    assert_eq!(
        info.message_count,
        expected_before(&chunks, stats.bytes / 2)
    );
    assert_eq!(
        info.chunk_count,
        chunks.iter().filter(|c| c.1 <= stats.bytes / 2).count() as u64
    );
    assert_eq!(info.topics.len(), runlog::TOPICS.len());
}

#[test]
fn bad_input_is_an_error_never_a_panic() {
    let dir = tempdir();
    let missing = dir.path().join("missing.mcap");
    assert!(matches!(
        runlog::info(&missing),
        Err(runlog::ReadError::Open { .. })
    ));
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(
        runlog::info(&empty),
        Err(runlog::ReadError::NotMcap { .. })
    ));
    let text = dir.path().join("text.mcap");
    std::fs::write(&text, b"[simulation]\nseed = 1\n").unwrap();
    let e = runlog::info(&text).unwrap_err();
    assert!(e.to_string().contains("not an MCAP file"), "{e}");
    let short = dir.path().join("short.mcap");
    std::fs::write(&short, b"\x89MCA").unwrap();
    assert!(matches!(
        runlog::info(&short),
        Err(runlog::ReadError::NotMcap { .. })
    ));
    assert!(runlog::info(dir.path()).is_err());

    let out = dir.path().join("out.mcap");
    assert!(matches!(
        runlog::recover(&text, &out),
        Err(runlog::RecoverError::Read(_))
    ));
    assert!(!out.exists(), "no output for bad input");
    assert!(matches!(
        runlog::recover(&missing, &out),
        Err(runlog::RecoverError::Read(_))
    ));

    let good = dir.path().join("good.mcap");
    write_log(&good, 3, &LogConfig::default());
    let same = runlog::recover(&good, &good).unwrap_err();
    assert!(
        matches!(same, runlog::RecoverError::SameFile { .. }),
        "{same}"
    );
    let via_dots = dir.path().join(".").join("good.mcap");
    assert!(matches!(
        runlog::recover(&good, &via_dots),
        Err(runlog::RecoverError::SameFile { .. })
    ));
    let link = dir.path().join("link.mcap");
    std::fs::hard_link(&good, &link).unwrap();
    let e = runlog::recover(&good, &link).unwrap_err();
    assert!(matches!(e, runlog::RecoverError::SameFile { .. }), "{e}");
    let sym = dir.path().join("sym.mcap");
    std::os::unix::fs::symlink(&good, &sym).unwrap();
    let e = runlog::recover(&sym, &good).unwrap_err();
    assert!(matches!(e, runlog::RecoverError::SameFile { .. }), "{e}");
    assert!(
        runlog::info(&good).unwrap().truncated.is_none(),
        "the input is untouched"
    );
    let e = runlog::recover(&good, dir.path().join("no/dir/out.mcap")).unwrap_err();
    assert!(matches!(e, runlog::RecoverError::Create { .. }), "{e}");
}

#[test]
fn recovering_a_complete_file_keeps_everything() {
    let dir = tempdir();
    let path = dir.path().join("full.mcap");
    let stats = write_log(&path, 60, &LogConfig::default());
    let out = dir.path().join("copy.mcap");
    let r = runlog::recover(&path, &out).unwrap();
    assert!(r.truncated.is_none());
    assert_eq!(r.messages, stats.messages);
    assert_eq!(r.metadata, 3);
    let (a, b) = (read_messages(&path), read_messages(&out));
    assert_eq!(a.len(), b.len());
    for (a, b) in a.iter().zip(&b) {
        assert_eq!(
            (&a.topic, a.log_time, &a.json),
            (&b.topic, b.log_time, &b.json)
        );
    }
}

/// The child process of `a_killed_run_is_readable_and_recoverable`: logs until killed.
fn child_logs_until_killed(path: &std::ffi::OsStr) -> ! {
    let config = LogConfig {
        flush_interval: Duration::from_millis(20),
        ..LogConfig::default()
    };
    let (mut p, _logger) = RunLogger::create_with(path, &metadata(), &config).unwrap();
    for k in 0.. {
        for r in cycle_records(k) {
            push_wait(&mut p, r);
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    unreachable!()
}

const CHILD_ENV: &str = "RUNLOG_KILL_CHILD_PATH";

#[test]
fn a_killed_run_is_readable_and_recoverable() {
    // The same test binary, re-run with CHILD_ENV set, is the run that gets killed.
    if let Some(path) = std::env::var_os(CHILD_ENV) {
        child_logs_until_killed(&path);
    }
    let dir = tempdir();
    let path = dir.path().join("killed.mcap");
    let child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "a_killed_run_is_readable_and_recoverable",
            "--nocapture",
        ])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Kills the child even if an assertion below fails first.
    struct KillOnDrop(std::process::Child);
    impl Drop for KillOnDrop {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut child = KillOnDrop(child);
    // Wait until a few chunks of messages are on disk, then SIGKILL mid-run.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(info) = runlog::info(&path)
            && info.chunk_count >= 4
            && info.message_count > 0
        {
            break;
        }
        assert!(
            child.0.try_wait().unwrap().is_none(),
            "the child exited early"
        );
        assert!(Instant::now() < deadline, "no chunks on disk after 60 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.0.kill().unwrap(); // SIGKILL
    child.0.wait().unwrap();

    let info = runlog::info(&path).unwrap();
    assert!(info.truncated.is_some());
    assert!(info.message_count > 0);
    assert_eq!(info.topics.len(), runlog::TOPICS.len());
    assert_eq!(
        info.metadata
            .iter()
            .map(|m| m.name.as_str())
            .collect::<Vec<_>>(),
        ["config", "run"]
    );
    let out = dir.path().join("recovered.mcap");
    let r = runlog::recover(&path, &out).unwrap();
    assert_eq!(r.messages, info.message_count);
    let msgs = read_messages(&out);
    assert_eq!(msgs.len() as u64, info.message_count);
    // Whole cycles up to some point (chunks close between records, not inside one).
    let cycles = counts(&msgs).get("/cycle").copied().unwrap_or(0);
    assert!(cycles > 0);
}
