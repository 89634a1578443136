//! `hilgate replay`: a lockstep run replayed bit for bit, the differences another gain or
//! controller makes on the same inputs, a tampered log failing the check, bad input, and
//! playback onto an in-memory bus at the recorded timing.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use canbus::{Bus, MemoryBus, MonotonicClock};
use canopen::{CanId, Frame, Instant};
use hilgate::replay::{FrameSelection, PlaybackOptions, TracedFrame, play};
use runlog::{Direction, Record, RecordKind, RecordReader};
use serde_json::Value;

mod support;
use support::hilgate;

fn dir(name: &str) -> PathBuf {
    let d = support::scratch("replay", name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// One short lockstep run (bio, circle) shared by the tests: its folder.
fn recorded() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let out = dir("run");
        let o = hilgate(&[
            "run",
            "--duration-s",
            "0.4",
            "--json",
            "--out",
            out.to_str().unwrap(),
            "--name",
            "bio",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out.join("bio")
    })
}

fn replay_json(args: &[&str]) -> (Option<i32>, Value) {
    let o = hilgate(args);
    let v = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "{args:?}: no JSON ({e}): {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    });
    (o.status.code(), v)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_lockstep_run_replays_bit_for_bit_and_so_does_the_replays_own_log() {
    let mcap = recorded().join("run.mcap");
    let out = dir("own").join("replayed.mcap");
    let (code, v) = replay_json(&["replay", s(&mcap), "--json", "--out", s(&out)]);
    assert_eq!(code, Some(0), "{v}");
    let c = &v["comparison"];
    assert_eq!(c["identical"], true, "{v}");
    assert_eq!(c["differing_frames"], 0);
    assert_eq!(c["recorded_frames"], c["replayed_frames"]);
    let cycles = c["cycles"].as_u64().unwrap();
    assert!(cycles > 200, "{v}");
    // Every cycle with the drives enabled carries four commands.
    assert!(c["commands"].as_u64().unwrap() >= 4 * (cycles - 10), "{v}");
    assert_eq!(v["changed"], false);
    assert_eq!(v["replay_outcome"], "completed");
    // The replay's log has every input again: replaying it gives the same frames.
    let (code, w) = replay_json(&["replay", s(&out), "--json"]);
    assert_eq!(code, Some(0), "{w}");
    assert_eq!(w["comparison"]["identical"], true);
    assert_eq!(
        w["comparison"]["recorded_frames"],
        v["comparison"]["replayed_frames"]
    );
    // Text report.
    let o = hilgate(&["replay", s(&mcap)]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("identical bit for bit"), "{text}");
}

#[test]
fn other_gains_on_the_same_inputs_are_reported_as_differences() {
    let run = recorded();
    let toml = std::fs::read_to_string(run.join("config.toml")).unwrap();
    let k1 = toml
        .lines()
        .find(|l| l.starts_with("k1 = "))
        .expect("k1 in the configuration");
    let changed = toml.replace(k1, "k1 = 150.0");
    assert_ne!(changed, toml);
    let cfg = dir("gains").join("k1.toml");
    std::fs::write(&cfg, changed).unwrap();
    let mcap = run.join("run.mcap");
    let (code, v) = replay_json(&["replay", s(&mcap), "--config", s(&cfg), "--json"]);
    assert_eq!(code, Some(0), "informational: {v}");
    let c = &v["comparison"];
    assert_eq!(v["changed"], true);
    assert_eq!(c["identical"], false, "{v}");
    assert!(c["differing_commands"].as_u64().unwrap() > 100, "{v}");
    let m = &c["first_mismatch"];
    let (r, p) = (&m["recorded_command"], &m["replayed_command"]);
    assert_eq!(r["chain"], p["chain"], "{m}");
    assert_ne!(r["target"], p["target"], "{m}");
    // Half the position gain: chains 1-3 command other speeds, by a sensible amount (more
    // than an increment, less than the slider speed limit).
    for chain in &c["chains"].as_array().unwrap()[..3] {
        let max = chain["max_abs_diff_si"].as_f64().unwrap();
        let rms = chain["rms_diff_si"].as_f64().unwrap();
        assert_eq!(chain["si_unit"], "rad/s");
        assert!(max > 1e-3 && max < 100.0, "{chain}");
        assert!(rms > 0.0 && rms <= max, "{chain}");
        assert!(chain["differing"].as_u64().unwrap() > 0, "{chain}");
    }
}

#[test]
fn the_smc_law_on_a_bio_run_commands_otherwise() {
    let mcap = recorded().join("run.mcap");
    let (code, v) = replay_json(&["replay", s(&mcap), "--controller", "smc", "--json"]);
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["recorded_controller"], "bio");
    assert_eq!(v["controller"], "smc");
    assert_eq!(v["comparison"]["identical"], false, "{v}");
    assert!(v["comparison"]["differing_commands"].as_u64().unwrap() > 0);
    // The same controller as recorded is the plain check.
    let (code, v) = replay_json(&["replay", s(&mcap), "--controller", "bio", "--json"]);
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["changed"], false);
    assert_eq!(v["comparison"]["identical"], true);
}

/// The recording's frames, calls and metadata written anew, with one byte of the `n`-th
/// recorded RPDO of chain 1 changed.
fn tampered(src: &Path, dst: &Path, n: usize) {
    let mut records = Vec::new();
    let mut rpdo = 0;
    let mut reader = RecordReader::open(src)
        .unwrap()
        .only(&[RecordKind::Frame, RecordKind::Call]);
    for m in reader.by_ref() {
        let mut record = m.unwrap().record;
        if let Record::Frame(f) = &mut record
            && f.dir == Direction::Tx
            && f.id == 0x201
        {
            if rpdo == n {
                f.data[2] ^= 0x01;
            }
            rpdo += 1;
        }
        records.push(record);
    }
    let contents = reader.finish();
    let run = contents.metadata("run").unwrap();
    let meta = runlog::RunMetadata {
        config_toml: contents.metadata("config").unwrap()["toml"].clone(),
        controller: run["controller"].clone(),
        time_base: runlog::TimeBase::Sync,
        extra: run
            .iter()
            .filter(|(k, _)| ["pacing", "duration_s", "trajectory"].contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
        ..Default::default()
    };
    let (mut p, logger) = runlog::RunLogger::create(dst, &meta).unwrap();
    for r in records {
        assert!(p.push(r), "the log queue holds a short run");
    }
    drop(p);
    logger.finish().unwrap();
}

#[test]
fn a_log_whose_commands_the_gateway_would_not_send_fails_the_check() {
    let d = dir("tampered");
    let bad = d.join("tampered.mcap");
    tampered(&recorded().join("run.mcap"), &bad, 100);
    let (code, v) = replay_json(&["replay", s(&bad), "--json"]);
    assert_eq!(code, Some(1), "{v}");
    let c = &v["comparison"];
    assert_eq!(c["identical"], false);
    assert_eq!(c["differing_frames"], 1, "exactly the changed frame: {v}");
    let m = &c["first_mismatch"];
    assert_eq!(m["recorded_command"]["chain"], 1);
    let (r, p) = (
        m["recorded_command"]["target"].as_i64().unwrap(),
        m["replayed_command"]["target"].as_i64().unwrap(),
    );
    assert_eq!((r - p).abs(), 1, "one bit of the lowest target byte: {m}");
    // Untouched, the same rewrite replays identically (the rewrite itself loses nothing).
    let same = d.join("same.mcap");
    tampered(&recorded().join("run.mcap"), &same, usize::MAX);
    let (code, v) = replay_json(&["replay", s(&same), "--json"]);
    assert_eq!(code, Some(0), "{v}");
}

#[test]
fn a_recovered_log_of_a_killed_run_replays_up_to_its_end() {
    let d = dir("recovered");
    let full = recorded().join("run.mcap");
    let bytes = std::fs::read(&full).unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).unwrap();
    let o = hilgate(&["replay", s(&cut)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("hilgate mcap recover"), "{err}");
    let fixed = d.join("fixed.mcap");
    let o = hilgate(&["mcap", "recover", s(&cut), s(&fixed)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (code, v) = replay_json(&["replay", s(&fixed), "--json"]);
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["log_finished"], false);
    let c = &v["comparison"];
    assert_eq!(c["identical"], true, "{v}");
    assert!(c["recorded_frames"].as_u64().unwrap() > 100, "{v}");
}

#[test]
fn bad_input_is_one_line_and_exit_status_2() {
    let d = dir("bad");
    let mcap = recorded().join("run.mcap");
    let not_mcap = recorded().join("config.toml");
    let no_config = d.join("noconfig.mcap");
    let (p, logger) = runlog::RunLogger::create(&no_config, &runlog::RunMetadata::default())
        .expect("create a log");
    drop(p);
    logger.finish().unwrap();
    // A /can/frames record whose identifier does not fit 11 bits: no CAN frame.
    let bad_frame = d.join("badframe.mcap");
    let (mut p, logger) = runlog::RunLogger::create(&bad_frame, &runlog::RunMetadata::default())
        .expect("create a log");
    assert!(p.push(Record::Frame(runlog::FrameRecord {
        t_us: 2000,
        dir: Direction::Rx,
        id: 0x800,
        extended: false,
        rtr: false,
        len: 0,
        data: [0; 8],
        bus: None,
        not_sent: None,
    })));
    drop(p);
    logger.finish().unwrap();
    let missing = d.join("missing.mcap");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["replay", s(&missing)], "missing.mcap"),
        (
            vec!["replay", s(&bad_frame)],
            "record at t_us 2000 is no CAN frame: identifier 0x800 does not fit",
        ),
        (vec!["replay", s(&not_mcap)], "not an MCAP file"),
        (vec!["replay", s(&no_config)], "no `config` metadata"),
        (
            vec!["replay", s(&mcap), "--controller", "fuzzy"],
            "--controller",
        ),
        (
            vec!["replay", s(&mcap), "--to", "vcan0", "--speed", "0"],
            "--speed",
        ),
        (
            vec!["replay", s(&mcap), "--to", "vcan0", "--speed", "-2"],
            "--speed",
        ),
        (
            vec!["replay", s(&mcap), "--to", "vcan0", "--speed", "fast"],
            "--speed",
        ),
        (
            vec!["replay", s(&mcap), "--to", "vcan0", "--frames", "some"],
            "--frames `some` is no frame selection: use tx",
        ),
        (vec!["replay", s(&mcap), "--speed", "2"], "--to"),
        (
            vec!["replay", s(&mcap), "--to", "vcan0", "--controller", "smc"],
            "cannot be used with",
        ),
        (
            vec!["replay", s(&mcap), "--config", s(&missing)],
            "missing.mcap",
        ),
    ];
    for (args, needle) in cases {
        let o = hilgate(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        if !err.contains("Usage") {
            assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        }
    }
}

fn frame(t_us: u64, dir: Direction, id: u16, data: &[u8]) -> TracedFrame {
    TracedFrame {
        at: Instant::from_micros(t_us),
        dir,
        frame: Frame::new(CanId::std(id), data).unwrap(),
        bus: None,
        not_sent: None,
    }
}

#[test]
fn playback_keeps_order_bytes_and_the_recorded_timing_scaled() {
    // A made-up recording: SYNC, RPDOs and TPDOs with uneven gaps, recorded from t = 1 s.
    let mut frames = Vec::new();
    let mut t = 1_000_000;
    for k in 0..20u8 {
        frames.push(frame(t, Direction::Tx, 0x080, &[]));
        frames.push(frame(t + 150, Direction::Rx, 0x181, &[k, 1, 2, 3]));
        frames.push(frame(t + 400, Direction::Tx, 0x201, &[0x0F, 0, k, 0xFF]));
        t += 2000 + 500 * u64::from(k % 3);
    }
    for (selection, speed) in [(FrameSelection::Tx, 2.0), (FrameSelection::All, 4.0)] {
        let hub = MemoryBus::realtime(MonotonicClock::new());
        let mut player = hub.endpoint();
        let mut listener = hub.endpoint();
        let before = hub.now();
        let options = PlaybackOptions {
            speed,
            frames: selection,
        };
        let stats = play(&frames, &mut player, &options).unwrap();
        let want: Vec<&TracedFrame> = frames
            .iter()
            .filter(|f| selection == FrameSelection::All || f.dir == Direction::Tx)
            .collect();
        let mut got = Vec::new();
        while let Some(r) = listener.try_recv().unwrap() {
            got.push(r);
        }
        assert_eq!(stats.frames as usize, want.len());
        assert_eq!(got.len(), want.len(), "{selection:?}");
        let t0 = want[0].at;
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(g.frame, w.frame, "order and bytes");
            // Never before its scaled recorded instant.
            let due = w.at.saturating_duration_since(t0).as_micros() as f64 / speed;
            let sent = g.at.saturating_duration_since(before).as_micros() as f64;
            assert!(
                sent + 1.0 >= due,
                "{selection:?}: sent at {sent} us, due {due} us"
            );
        }
        let span = want
            .last()
            .unwrap()
            .at
            .saturating_duration_since(t0)
            .as_micros();
        assert_eq!(stats.recorded_span_us, span);
        assert!(stats.played_span_us as f64 + 1.0 >= span as f64 / speed);
        eprintln!(
            "playback {selection:?} x{speed}: {} frames, recorded {} us, played {} us, worst lateness {} us",
            stats.frames, span, stats.played_span_us, stats.worst_late_us
        );
    }
}

fn close(a: &Value, b: &Value, what: &str) {
    let (x, y) = (a.as_f64().unwrap(), b.as_f64().unwrap());
    assert!(
        (x - y).abs() <= 1e-12 * x.abs().max(1e-9),
        "{what}: run {x} vs report {y}"
    );
}

/// `--report` regenerates the summary (the same figures as the run's own, to the last digits
/// of the mm/deg round trip of the logged truth) and Figs. 4-12 from the log alone; for a
/// Table 1 run also the Table 1 of its dwells.
#[test]
fn report_regenerates_the_summary_the_figures_and_table1() {
    let base = dir("report");
    // A Table 1 run, one repetition with short dwells, and its comparison-free figures.
    let cfg = base.join("t1.toml");
    let text = hilgate_config::DEFAULT_TOML
        .replacen("dwell_s = 1.0", "dwell_s = 0.5", 1)
        .replacen("repetitions = 20", "repetitions = 1", 1);
    std::fs::write(&cfg, text).unwrap();
    let o = hilgate(&[
        "run",
        "--config",
        s(&cfg),
        "--trajectory",
        "table1",
        "--no-plots",
        "--json",
        "--out",
        s(&base),
        "--name",
        "t1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run: Value = serde_json::from_slice(&o.stdout).unwrap();
    let mcap = base.join("t1").join("run.mcap");
    let out = base.join("regenerated");
    let (code, v) = replay_json(&[
        "replay",
        s(&mcap),
        "--report",
        "--report-dir",
        s(&out),
        "--json",
    ]);
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["identical"], true);
    let rep = &v["summary"];
    for axis in ["y", "z", "beta"] {
        for k in ["max_abs", "rms", "steady_max_abs", "steady_rms"] {
            close(&run[axis][k], &rep[axis][k], &format!("{axis}.{k}"));
        }
    }
    for i in 0..4 {
        for k in ["chattering_index", "peak_command", "total_variation_per_s"] {
            close(
                &run["chains"][i][k],
                &rep["chains"][i][k],
                &format!("chain {i} {k}"),
            );
        }
    }
    assert_eq!(run["vision_calibration_mm"], rep["vision_calibration_mm"]);
    assert_eq!(run["syncs"], rep["syncs"]);
    for f in [
        "summary.json",
        "summary.txt",
        "table.md",
        "table.csv",
        "campaign.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert_eq!(v["figures"].as_array().unwrap().len(), 9, "{v}");
    // Table 1: 13 points, each averaged over its one dwell's vision frames, errors small.
    let points = v["table"]["controllers"][0]["points"].as_array().unwrap();
    assert_eq!(points.len(), 13);
    let max = &v["table"]["controllers"][0]["max"];
    // Measured: max yz 0.0385 mm (P2), beta 0.0061 deg (P12). Bounds: 2x.
    assert!(max["yz_mm"].as_f64().unwrap() < 0.077, "{max}");
    assert!(max["beta_deg"].as_f64().unwrap() < 0.0122, "{max}");
}
