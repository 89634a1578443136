//! `--dry-run` of `hilgate run` and `hilgate campaign` (the path checked, nothing moved, no
//! bus opened, nothing written) and `hilgate run --speed-scale` (the same path, slower).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_hilgate");

fn hilgate(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The default configuration with `from` replaced by `to`, written into `dir`.
fn config_with(dir: &Path, from: &str, to: &str) -> PathBuf {
    let default =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/default.toml"))
            .unwrap();
    assert!(
        default.contains(from),
        "config/default.toml changed: {from}"
    );
    let path = dir.join("config.toml");
    std::fs::write(&path, default.replacen(from, to, 1)).unwrap();
    path
}

#[test]
fn a_dry_run_checks_the_path_against_each_limit_and_opens_no_bus_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("runs");
    let o = hilgate(&[
        "run",
        "--dry-run",
        "--trajectory",
        "table1",
        "--bus",
        "nosuchcan9",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.starts_with("dry run: table1 with bio, target bus:nosuchcan9 (not opened)"),
        "{text}"
    );
    for what in [
        "speed",
        "rotation rate",
        "slider acceleration",
        "motor speed",
        "jerk",
        "workspace margin",
        "condition of J",
        "slider speed as run",
    ] {
        assert!(
            text.contains(&format!("  {what} ")),
            "no `{what}` in {text}"
        );
    }
    assert!(text.ends_with("dry run passed\n"), "{text}");
    assert!(!out.exists(), "a dry run wrote {}", out.display());
}

#[test]
fn a_dry_run_refuses_a_path_the_speed_stop_would_end_and_speed_scale_lets_it_pass() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(
        dir.path(),
        "max_slider_speed_mm_s = 400.0",
        "max_slider_speed_mm_s = 60.0",
    );
    let c = config.to_str().unwrap();
    let o = hilgate(&["run", "--dry-run", "--config", c, "--trajectory", "table1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stdout(&o));
    let err = stderr(&o);
    assert!(err.contains("safety.max_slider_speed_mm_s = 60"), "{err}");
    assert!(err.contains("--speed-scale"), "{err}");
    let o = hilgate(&[
        "run",
        "--dry-run",
        "--json",
        "--config",
        c,
        "--trajectory",
        "table1",
        "--speed-scale",
        "0.25",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["speed_scale"], 0.25);
    let planned = v["planned_s"].as_f64().unwrap();
    assert!(
        (v["duration_s"].as_f64().unwrap() - planned / 0.25).abs() < 1e-9,
        "{v}"
    );
    assert!(v["peak_slider_speed_mm_s"].as_f64().unwrap() <= 60.0, "{v}");
}

#[test]
fn a_speed_scale_outside_0_to_1_is_bad_input() {
    for s in ["0", "-0.5", "1.5", "nan"] {
        let o = hilgate(&["run", "--dry-run", "--speed-scale", s]);
        assert_eq!(o.status.code(), Some(2), "{s}: {}", stderr(&o));
        assert!(stderr(&o).contains("--speed-scale"), "{s}: {}", stderr(&o));
    }
}

#[test]
fn a_speed_scaled_run_moves_along_the_same_path_slower() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let run = |name: &str, extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "run",
            "--no-mcap",
            "--json",
            "--duration-s",
            "1",
            "--steady-after-s",
            "0",
            "--out",
            out,
            "--name",
            name,
        ];
        args.extend_from_slice(extra);
        let o = hilgate(&args);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let full = run("full", &[]);
    let slow = run("slow", &["--speed-scale", "0.2"]);
    assert_eq!(full["outcome"], "completed");
    assert_eq!(slow["outcome"], "completed");
    // The resolved configuration records the scale (a replay rebuilds the same trajectory).
    let saved = std::fs::read_to_string(dir.path().join("slow/config.toml")).unwrap();
    assert!(saved.contains("speed_scale = 0.2"), "{saved}");
    let unscaled = std::fs::read_to_string(dir.path().join("full/config.toml")).unwrap();
    assert!(!unscaled.contains("speed_scale"), "{unscaled}");
}

#[test]
fn a_campaign_dry_run_checks_each_controller_s_run_and_opens_no_bus() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("campaign");
    let o = hilgate(&[
        "campaign",
        "--dry-run",
        "--reps",
        "1",
        "--controllers",
        "bio,smc",
        "--bus",
        "nosuchcan9",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.contains("dry run: table1 with bio, target bus:nosuchcan9 (not opened)"),
        "{text}"
    );
    assert!(
        text.contains("dry run: table1 with smc, target bus:nosuchcan9 (not opened)"),
        "{text}"
    );
    assert!(
        text.contains("campaign dry run: 2 controller(s), 1 repetition(s)"),
        "{text}"
    );
    assert!(!out.exists());
    // A settling margin longer than the dwell is found without moving.
    let o = hilgate(&["campaign", "--dry-run", "--reps", "1", "--settle-s", "5"]);
    assert_eq!(o.status.code(), Some(2), "{}", stdout(&o));
}

#[test]
fn a_campaign_on_a_missing_interface_is_bad_input_and_refuses_a_speed_scale() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let o = hilgate(&[
        "campaign",
        "--reps",
        "1",
        "--controllers",
        "bio",
        "--no-mcap",
        "--bus",
        "nosuchcan9",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("nosuchcan9"), "{}", stderr(&o));
    let config = config_with(
        dir.path(),
        "[trajectory]\n",
        "[trajectory]\nspeed_scale = 0.5\n",
    );
    let o = hilgate(&[
        "campaign",
        "--dry-run",
        "--reps",
        "1",
        "--config",
        config.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stdout(&o));
    assert!(stderr(&o).contains("speed_scale"), "{}", stderr(&o));
}
