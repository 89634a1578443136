//! A paced run (`hilgate run --realtime`: the gateway on its real-time thread) logs the frames
//! it moves on `/can/frames` and its calls on `/gateway/calls`, through the real-time thread's
//! trace queue: every SYNC, RPDO and heartbeat it sends and every frame it receives; and its
//! log replays bit for bit. Nothing here is timed: a loaded machine may fault the run (late
//! TPDOs), and the frames up to the fault are logged, and replayed, all the same.

use std::process::Command;

#[test]
fn a_paced_run_logs_its_frames_on_can_frames() {
    let out = std::env::temp_dir().join(format!("hilgate-rt-frames-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .args([
            "run",
            "--realtime",
            "--duration-s",
            "0.2",
            "--json",
            "--name",
            "rt",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run hilgate");
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "one JSON object ({e}): {}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    let syncs = s["syncs"].as_u64().expect("syncs");
    assert!(syncs > 0, "{s}");
    let info = runlog::info(out.join("rt").join("run.mcap")).expect("run.mcap reads");
    let count = |topic: &str| {
        info.topics
            .iter()
            .find(|t| t.topic == topic)
            .map_or(0, |t| t.message_count)
    };
    // What was granted and the timing are known only at the end: the `run_end` metadata.
    let end = info
        .metadata
        .iter()
        .find(|m| m.name == runlog::META_RUN_END)
        .expect("a run_end metadata record");
    let granted: serde_json::Value =
        serde_json::from_str(&end.entries["realtime_granted"]).expect("JSON");
    assert_eq!(granted, s["realtime"], "the summary's realtime report");
    let timing: serde_json::Value = serde_json::from_str(&end.entries["timing"]).expect("JSON");
    assert_eq!(timing, s["timing"], "the summary's timing");
    // Each cycle sends a SYNC and four RPDOs; start-up adds NMT, SDO and the boot-ups.
    let frames = count("/can/frames");
    assert!(
        frames >= 5 * syncs,
        "{frames} frames on /can/frames for {syncs} SYNCs"
    );
    // The real-time run replays exactly: its trace holds every input with its `now`.
    let r = Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .args(["replay", "--json"])
        .arg(out.join("rt").join("run.mcap"))
        .output()
        .expect("run hilgate replay");
    let v: serde_json::Value = serde_json::from_slice(&r.stdout)
        .unwrap_or_else(|e| panic!("replay JSON ({e}): {}", String::from_utf8_lossy(&r.stderr)));
    assert_eq!(v["pacing"], "realtime", "{v}");
    assert_eq!(v["comparison"]["identical"], true, "{v}");
    assert_eq!(r.status.code(), Some(0));
    let _ = std::fs::remove_dir_all(&out);
}
