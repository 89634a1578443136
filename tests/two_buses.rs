//! Two CAN buses (`[[canopen.bus]]`): a lockstep run over two in-memory buses, drives split
//! 2 + 2, gives the one-bus run's summary to the last bit (the same frames, routed), its log
//! says which bus each frame was on and replays identical; a 1 ms cycle that one 1 Mbit/s bus
//! cannot carry is refused there and runs on two.

mod support;

use hilgate_config::DEFAULT_TOML;
use runlog::{Direction, Record, RecordKind, RecordReader};
use support::{hilgate, scratch, two_buses};

/// Runs `hilgate run` in lockstep with `config` for 1.5 s of the circle; the summary (JSON)
/// without its run folder, and the log's path.
fn run(dir: &std::path::Path, name: &str, config: &str) -> (serde_json::Value, std::path::PathBuf) {
    std::fs::create_dir_all(dir).unwrap();
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, config).unwrap();
    let o = hilgate(&[
        "run",
        "--config",
        file.to_str().unwrap(),
        "--duration-s",
        "1.5",
        "--steady-after-s",
        "0.5",
        "--no-plots",
        "--json",
        "--name",
        name,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        o.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut s: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    s.as_object_mut().unwrap().remove("run_folder");
    (s, dir.join(name).join("run.mcap"))
}

/// Every `/can/frames` record: direction, identifier, data, bus.
fn frames(log: &std::path::Path) -> Vec<(Direction, u32, Vec<u8>, Option<u8>)> {
    let mut r = RecordReader::open(log)
        .expect("run.mcap opens")
        .only(&[RecordKind::Frame]);
    let mut out = Vec::new();
    while let Some(rec) = r.next_record().expect("run.mcap reads") {
        if let Record::Frame(f) = rec.record {
            out.push((f.dir, f.id, f.payload().to_vec(), f.bus));
        }
    }
    out
}

#[test]
fn a_lockstep_run_over_two_buses_gives_the_one_bus_summary_and_logs_each_frames_bus() {
    let dir = scratch("two-buses", "split");
    let (one, one_log) = run(&dir, "one", DEFAULT_TOML);
    for vision in ["b", "a"] {
        let (two, two_log) = run(
            &dir,
            &format!("two-{vision}"),
            &two_buses(DEFAULT_TOML, vision),
        );
        assert_eq!(one["outcome"], "completed", "{one}");
        assert_eq!(two, one, "vision on {vision}: the summaries differ");

        let a = frames(&one_log);
        let b = frames(&two_log);
        assert_eq!(a.len(), b.len(), "as many frames");
        let strip = |v: &[(Direction, u32, Vec<u8>, Option<u8>)]| {
            v.iter()
                .map(|(d, i, x, _)| (*d, *i, x.clone()))
                .collect::<Vec<_>>()
        };
        assert_eq!(strip(&a), strip(&b), "the same frames in the same order");
        assert!(a.iter().all(|f| f.3.is_none()), "one bus: no bus field");
        let vision_bus = if vision == "a" { 0 } else { 1 };
        for (dir, id, data, bus) in &b {
            // An NMT command goes to the bus of the node it addresses.
            let node = match *id {
                0x000 => data.get(1).copied().unwrap_or(0),
                _ => (id & 0x7F) as u8,
            };
            let want = match node {
                1 | 2 => Some(0),
                3 | 4 => Some(1),
                10 => Some(vision_bus),
                _ => None, // SYNC, NMT to all and the gateway's heartbeat: on both
            };
            assert_eq!(*bus, want, "{dir:?} 0x{id:03X} {data:02X?}");
        }
        assert!(b.iter().any(|f| f.0 == Direction::Rx && f.3 == Some(0)));
        assert!(b.iter().any(|f| f.0 == Direction::Rx && f.3 == Some(1)));

        // The two-bus log replays bit for bit.
        let r = hilgate(&["replay", "--json", two_log.to_str().unwrap()]);
        let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap_or_else(|e| {
            panic!("replay JSON ({e}): {}", String::from_utf8_lossy(&r.stderr))
        });
        assert_eq!(v["comparison"]["identical"], true, "{v}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_1_ms_cycle_is_refused_on_one_bus_and_runs_on_two() {
    let dir = scratch("two-buses", "1ms");
    std::fs::create_dir_all(&dir).unwrap();
    let fast = DEFAULT_TOML.replacen("cycle_us = 2000", "cycle_us = 1000", 1);
    let one = dir.join("one.toml");
    std::fs::write(&one, &fast).unwrap();
    let o = hilgate(&["config", "check", one.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("canopen.bus_load_budget_pct: the cyclic traffic needs 144.5 % of the bus"),
        "{err}"
    );
    let o = hilgate(&[
        "run",
        "--config",
        one.to_str().unwrap(),
        "--duration-s",
        "0.5",
    ]);
    assert_eq!(o.status.code(), Some(2), "refused before it runs");

    let two_text = two_buses(&fast, "b");
    let two = dir.join("two.toml");
    std::fs::write(&two, &two_text).unwrap();
    let o = hilgate(&["config", "check", two.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("# cyclic bus load on bus `a` (vcan0) 74.7 % of 1000000 bit/s at 1000 us"),
        "{out}"
    );
    assert!(
        out.contains("# cyclic bus load on bus `b` (vcan1) 75.4 % of 1000000 bit/s at 1000 us"),
        "{out}"
    );
    let (s, _) = run(&dir, "fast", &two_text);
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["cycle_us"], 1000, "{s}");
    assert_eq!(s["missed_tpdos"], 0, "{s}");
    assert!(s["syncs"].as_u64().unwrap() > 1500, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_paced_run_over_two_in_memory_buses_logs_frames_of_both_and_replays_identical() {
    // Nothing here is timed: a loaded machine may fault the paced run (late TPDOs); what it
    // logged up to there is on both buses and replays all the same.
    let dir = scratch("two-buses", "paced");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("two.toml");
    std::fs::write(&file, two_buses(DEFAULT_TOML, "b")).unwrap();
    let o = hilgate(&[
        "run",
        "--realtime",
        "--config",
        file.to_str().unwrap(),
        "--duration-s",
        "0.2",
        "--no-plots",
        "--json",
        "--name",
        "paced",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "one JSON object ({e}): {}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    assert!(s["outcome"].is_string(), "{s}");
    // The SYNC skew over the buses is measured: one per SYNC broadcast, at most the widest.
    let skew = &s["sync_skew"];
    assert_eq!(skew["syncs"], s["syncs"], "{s}");
    assert!(
        skew["late"].as_u64().unwrap() <= skew["syncs"].as_u64().unwrap(),
        "{s}"
    );
    assert_eq!(skew["limit_us"], 200, "{s}");
    let log = dir.join("paced").join("run.mcap");
    let f = frames(&log);
    for bus in [0, 1] {
        assert!(
            f.iter().any(|x| x.0 == Direction::Rx && x.3 == Some(bus)),
            "frames received on bus {bus}"
        );
    }
    // Every frame the gateway sent to all (NMT to all, and the SYNCs if it got that far)
    // has no bus.
    assert!(
        f.iter().any(|x| x.0 == Direction::Tx
            && x.1 == 0x000
            && x.2.get(1) == Some(&0)
            && x.3.is_none()),
        "NMT to all on both"
    );
    let r = hilgate(&["replay", "--json", log.to_str().unwrap()]);
    let v: serde_json::Value = serde_json::from_slice(&r.stdout)
        .unwrap_or_else(|e| panic!("replay JSON ({e}): {}", String::from_utf8_lossy(&r.stderr)));
    assert_eq!(v["comparison"]["identical"], true, "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bus_flags_that_do_not_fit_the_configured_buses_are_refused_before_any_bus_opens() {
    let dir = scratch("two-buses", "flags");
    std::fs::create_dir_all(&dir).unwrap();
    let two = dir.join("two.toml");
    std::fs::write(&two, two_buses(DEFAULT_TOML, "b")).unwrap();
    let cases: [(&[&str], &str); 3] = [
        (
            &["run", "--bus"],
            "the configuration has no [[canopen.bus]]",
        ),
        (
            &["run", "--bus", "vcan0", "--bus", "vcan1"],
            "--bus given 2 time(s): the configuration has 1 bus(es)",
        ),
        (
            &["run", "--config", two.to_str().unwrap(), "--bus", "vcan0"],
            "--bus given 1 time(s): the configuration has 2 bus(es)",
        ),
    ];
    for (args, want) in cases {
        let o = hilgate(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
