//! `hilgate run` end to end on the embedded default (in-process hil-sim, lockstep): the JSON
//! summary, the run folder with its MCAP log, the safety reaction of a law that cannot track,
//! and bad input.

use std::process::{Command, Output};

mod support;
use support::hilgate;

fn out_dir(name: &str) -> std::path::PathBuf {
    support::scratch("run", name)
}

#[test]
fn a_short_circle_writes_the_summary_and_the_log() {
    let out = out_dir("circle");
    let o = hilgate(&[
        "run",
        "--duration-s",
        "2",
        "--json",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "c",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(s["controller"], "bio");
    assert_eq!(s["cycle_us"], 2000);
    assert_eq!(s["outcome"], "completed", "{s}");
    assert!(s["steady_after_s"].is_f64());
    for axis in ["y", "z", "beta"] {
        for k in ["max_abs", "rms", "steady_max_abs", "steady_rms"] {
            assert!(
                s[axis][k].as_f64().is_some_and(f64::is_finite),
                "{axis}.{k}: {s}"
            );
        }
    }
    // Two seconds of a circle that starts with its approach. Measured (simulator truth): max
    // |e| y 0.218 mm, z 0.0203 mm, beta 0.0114 deg; in the steady part (from 2 s) y 0.0210 mm,
    // z 0.0196 mm, beta 0.00084 deg. Bounds: 2x each.
    for (axis, max_abs, steady_max_abs) in [
        ("y", 0.44, 0.042),
        ("z", 0.041, 0.040),
        ("beta", 0.023, 0.0017),
    ] {
        let got = s[axis]["max_abs"].as_f64().unwrap();
        assert!(got < max_abs, "{axis} max |e| {got}: {s}");
        let got = s[axis]["steady_max_abs"].as_f64().unwrap();
        assert!(
            got > 0.0 && got < steady_max_abs,
            "{axis} steady max |e| {got}: {s}"
        );
    }
    let chains = s["chains"].as_array().unwrap();
    assert_eq!(chains.len(), 4);
    for c in chains {
        // Measured 85.9, 59.6, 70.5, 0.046 (chains 1-4): the steady window is not empty.
        assert!(c["chattering_index"].as_f64().unwrap() > 0.0, "{c}");
        assert!(c["peak_command"].as_f64().unwrap() > 0.0, "{c}");
    }
    let folder = std::path::PathBuf::from(s["run_folder"].as_str().unwrap());
    for f in ["summary.json", "summary.txt", "config.toml", "run.mcap"] {
        assert!(
            folder.join(f).is_file(),
            "{f} missing in {}",
            folder.display()
        );
    }
    let info = hilgate(&[
        "mcap",
        "info",
        folder.join("run.mcap").to_str().unwrap(),
        "--json",
    ]);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    let text = String::from_utf8_lossy(&info.stdout);
    for topic in [
        "/can/frames",
        "/pose/desired",
        "/pose/actual",
        "/chain/1",
        "/chain/4",
        "/cycle",
        "/events",
    ] {
        assert!(text.contains(topic), "{topic} not in {text}");
    }
}

#[test]
fn a_law_that_cannot_track_is_stopped_by_the_following_error_limit() {
    let out = out_dir("paper");
    let o = hilgate(&[
        "run",
        "--controller",
        "paper",
        "--duration-s",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--no-mcap",
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("following error"), "{err}");
}

#[test]
fn bad_run_options_are_bad_input() {
    for (args, needle) in [
        (vec!["run", "--controller", "fuzzy"], "--controller"),
        (
            vec!["run", "--trajectory", "/nonexistent/path.toml"],
            "--trajectory",
        ),
        (vec!["run", "--duration-s", "-1"], "--duration-s"),
        (
            vec!["run", "--lockstep", "--realtime"],
            "cannot be used with",
        ),
    ] {
        let o = hilgate(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// Two lockstep runs give the same summary, to the last bit, and the summary has something in
/// it to compare: `--steady-after-s 0.5` opens a steady window inside the 1 s of motion (the
/// default 2 s would leave it empty and every chattering index 0 against 0).
#[test]
fn lockstep_runs_are_bit_identical() {
    let run = |dir: &str| {
        hilgate(&[
            "run",
            "--duration-s",
            "1",
            "--steady-after-s",
            "0.5",
            "--json",
            "--no-mcap",
            "--out",
            out_dir(dir).to_str().unwrap(),
            "--name",
            "x",
        ])
    };
    let (a, b) = (run("a"), run("b"));
    let strip = |o: &Output| {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v.as_object_mut().unwrap().remove("run_folder");
        v
    };
    let (a, b) = (strip(&a), strip(&b));
    assert_eq!(a, b);
    // Measured: chattering indices 1699, 687, 41.2 and 1.69 for chains 1-4; steady max |e_y|
    // 0.197 mm. Non-zero is the claim here (equality above is the bit-for-bit one).
    for c in a["chains"].as_array().unwrap() {
        let ci = c["chattering_index"].as_f64().unwrap();
        assert!(ci > 0.0 && ci.is_finite(), "chain {}: {ci}", c["chain"]);
    }
    for axis in ["y", "z", "beta"] {
        let m = a[axis]["steady_max_abs"].as_f64().unwrap();
        assert!(m > 0.0, "{axis}: an empty steady window: {a}");
    }
}

/// The exit-status policy (src/cli/mod.rs): a CAN interface the user named that cannot be
/// opened is bad input (2), for a run and for the commissioning tools alike.
#[test]
fn a_missing_interface_is_bad_input() {
    let out = out_dir("no-iface");
    for args in [
        vec![
            "run",
            "--bus",
            "hgnosuch0",
            "--duration-s",
            "1",
            "--no-mcap",
            "--out",
            out.to_str().unwrap(),
        ],
        vec!["can", "scan", "--bus", "hgnosuch0"],
    ] {
        let o = hilgate(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("hgnosuch0"),
            "{args:?}: names the interface: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// The exit-status policy: a log that cannot be written is a failure at run time (1), not bad
/// input. `run.mcap` is taken by a directory, so the log cannot be created.
#[test]
fn a_failed_log_write_is_a_run_time_failure() {
    let out = out_dir("log-fails");
    std::fs::create_dir_all(out.join("x").join("run.mcap")).unwrap();
    let o = hilgate(&[
        "run",
        "--duration-s",
        "0.2",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "x",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("run.mcap"), "names the log: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

/// SIGINT (and SIGTERM) mid-run: a controlled stop. The drives ramp down on the path and are
/// disabled, the run counts as stopped (exit 0), and the summary and a finished MCAP log are
/// written. Lockstep on the 335 s Table 1 path, so the signal always lands mid-motion.
#[test]
fn a_signal_stops_the_run_in_a_controlled_way_and_finishes_the_logs() {
    for signal in ["INT", "TERM"] {
        let out = out_dir(&format!("signal-{signal}"));
        let child = Command::new(env!("CARGO_BIN_EXE_hilgate"))
            .args(["run", "--trajectory", "table1", "--json", "--name", "sig"])
            .arg("--out")
            .arg(&out)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("start hilgate");
        // Wait until the motion is logged: the MCAP grows past its first chunks (a chunk is
        // closed every 1 MiB or 1 s), however fast this machine runs the lockstep.
        let mcap = out.join("sig").join("run.mcap");
        let t0 = std::time::Instant::now();
        while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 3 << 20 {
            assert!(t0.elapsed().as_secs() < 300, "the run never got going");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let killed = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .expect("kill");
        assert!(killed.success());
        let o = child.wait_with_output().expect("hilgate ends");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "SIG{signal}: {err}");
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
        assert_eq!(s["outcome"], "stopped", "SIG{signal}: {s}");
        let motion = s["motion_s"].as_f64().unwrap();
        assert!(
            motion > 0.0 && motion < 300.0,
            "SIG{signal}: {motion} s of motion"
        );
        let folder = out.join("sig");
        assert!(folder.join("summary.json").is_file());
        let info = hilgate(&["mcap", "info", folder.join("run.mcap").to_str().unwrap()]);
        let text = String::from_utf8_lossy(&info.stdout);
        assert!(info.status.success(), "{text}");
        assert!(text.contains("complete"), "{text}");
        assert!(
            text.contains("run_stats"),
            "the log was not finished: {text}"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}
