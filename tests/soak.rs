//! `hilgate soak` through the binary: a short soak passes and accounts for every fault it
//! injects; a soak whose configuration hides a fault from the gateway fails naming the run; a
//! seed gives the same faults and outcomes; bad arguments exit 2 naming the flag.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hilgate-soak-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn soak(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .arg("soak")
        .args(args)
        .output()
        .expect("hilgate soak runs")
}

fn report(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "the report is JSON ({e}):\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// Every fault kind the soak draws from (docs/soak.md, "Faults").
const KINDS: usize = hilgate::soak::SoakFaultKind::ALL.len();

/// CI's soak: 30 s of wall time (the last run ends a few seconds later), in a debug build.
#[test]
fn a_short_soak_passes_and_accounts_for_every_fault() {
    let dir = folder("ci");
    let out = soak(&[
        "--duration-s",
        "30",
        "--seed",
        "13",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let r = report(&out);
    assert!(
        out.status.success(),
        "{}\n{}",
        serde_json::to_string_pretty(&r).unwrap(),
        String::from_utf8_lossy(&out.stderr)
    );
    let runs = r["run_list"].as_array().expect("run_list");
    assert!(runs.len() >= 3, "{} runs", runs.len());
    assert_eq!(r["runs"].as_u64(), Some(runs.len() as u64));
    assert_eq!(r["failed_runs"].as_u64(), Some(0));
    for run in runs {
        assert_eq!(run["failures"].as_array().map(Vec::len), Some(0), "{run}");
        let outcome = run["outcome"].as_str().unwrap();
        assert!(matches!(outcome, "faulted" | "completed"), "{run}");
        if outcome == "faulted" {
            assert!(run["fault_text"].is_string(), "{run}");
            assert!(run["reaction_syncs"].is_u64(), "{run}");
        }
    }
    // One line per kind drawn, their counts adding up to the runs.
    let kinds = r["kinds"].as_array().expect("kinds");
    let counted: u64 = kinds.iter().map(|k| k["runs"].as_u64().unwrap()).sum();
    assert_eq!(counted, runs.len() as u64);
    // Each round draws every kind once before any twice.
    let distinct: std::collections::BTreeSet<_> =
        runs.iter().map(|x| x["kind"].as_str().unwrap()).collect();
    assert_eq!(distinct.len(), runs.len().min(KINDS));
    let m = &r["memory"];
    for key in ["first_rss_kib", "last_rss_kib", "max_rss_kib", "hwm_kib"] {
        assert!(m[key].as_u64().is_some_and(|v| v > 0), "{key}: {m}");
    }
    assert!(m["slope_kib_per_100_runs"].is_f64(), "{m}");
    // Passing runs leave no folder behind.
    let left = std::fs::read_dir(&dir).map(|d| d.count()).unwrap_or(0);
    assert_eq!(left, 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A heartbeat consumer time longer than the run: the gateway cannot see a drive's heartbeat
/// stop, the run completes, and the soak must say the outcome is not the fault's.
#[test]
fn a_soak_fails_naming_the_run_when_the_gateway_misses_the_fault() {
    let dir = folder("blind");
    let config = dir.with_extension("toml");
    let text = hilgate_config::DEFAULT_TOML.replace(
        "heartbeat_consumer_timeout_ms = 300",
        "heartbeat_consumer_timeout_ms = 20000",
    );
    assert_ne!(text, hilgate_config::DEFAULT_TOML);
    std::fs::write(&config, text).unwrap();
    let out = soak(&[
        "--duration-s",
        "60",
        "--max-runs",
        "1",
        "--seed",
        "4",
        "--faults",
        "heartbeat_stop",
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("soak with seed 4 failed: 1 of 1 run(s): run 1 (heartbeat_stop)"),
        "{stderr}"
    );
    assert!(stdout.contains("FAILED run 1"), "{stdout}");
    assert!(
        stdout.contains("outcome completed, expected faulted (heartbeat of node"),
        "{stdout}"
    );
    // The failed run's folder is kept, its log readable.
    let kept = dir.join("run-00001-heartbeat_stop");
    assert!(kept.join("run.mcap").is_file(), "{}", kept.display());
    assert!(kept.join("summary.json").is_file());
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&config);
}

#[test]
fn one_seed_gives_the_same_faults_and_outcomes() {
    let run = |name: &str| {
        let dir = folder(name);
        let out = soak(&[
            "--duration-s",
            "300",
            "--max-runs",
            "3",
            "--seed",
            "21",
            "--json",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let _ = std::fs::remove_dir_all(&dir);
        report(&out)
    };
    let (a, b) = (run("det-a"), run("det-b"));
    assert_eq!(a["runs"].as_u64(), Some(3));
    assert_eq!(a["run_list"], b["run_list"]);
    assert_eq!(a["kinds"], b["kinds"]);
    assert_eq!(a["simulated_s"], b["simulated_s"]);
    // Another seed, other faults.
    let dir = folder("det-c");
    let c = report(&soak(&[
        "--duration-s",
        "300",
        "--max-runs",
        "1",
        "--seed",
        "22",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let _ = std::fs::remove_dir_all(&dir);
    assert_ne!(c["run_list"][0]["seed"], a["run_list"][0]["seed"]);
}

#[test]
fn bad_arguments_exit_2_naming_the_flag() {
    let cases: &[(&[&str], &str)] = &[
        (&["--duration-s", "0", "--seed", "1"], "--duration-s"),
        (&["--duration-s", "-5", "--seed", "1"], "--duration-s"),
        (&["--duration-s", "nan", "--seed", "1"], "--duration-s"),
        (&["--duration-s", "ten", "--seed", "1"], "--duration-s"),
        (&["--duration-s", "5"], "--seed"),
        (&["--duration-s", "5", "--seed", "x"], "--seed"),
        (
            &[
                "--duration-s",
                "5",
                "--seed",
                "1",
                "--faults",
                "drive_fault,nope",
            ],
            "--faults",
        ),
        (
            &["--duration-s", "5", "--seed", "1", "--motion-s", "0.1"],
            "--motion-s",
        ),
        (
            &["--duration-s", "5", "--seed", "1", "--max-runs", "0"],
            "--max-runs",
        ),
        (
            &[
                "--duration-s",
                "5",
                "--seed",
                "1",
                "--config",
                "/nonexistent/soak.toml",
            ],
            "/nonexistent/soak.toml",
        ),
    ];
    for (args, flag) in cases {
        let out = soak(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?}");
    }
}
