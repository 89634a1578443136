//! The kinematics and config commands end to end: output shapes, round trips through the
//! binary, and bad input (a clear one-line message and exit status 2, never a panic).

use std::path::PathBuf;
use std::process::{Command, Output};

mod support;
use support::hilgate;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "failed: {}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("one JSON object on stdout")
}

/// Asserts exit status 2 and a one-line error naming `needle`, with no panic.
fn assert_bad_input(o: &Output, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(needle), "`{needle}` not in: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
}

fn temp_config(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hilgate-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn default_with(replace: &str, by: &str) -> String {
    let text = hilgate_config::DEFAULT_TOML;
    assert!(text.contains(replace));
    text.replacen(replace, by, 1)
}

#[test]
fn ik_json_has_the_documented_shape() {
    let v = json(&hilgate(&[
        "kinematics",
        "ik",
        "--pose",
        "30,-30,0",
        "--json",
    ]));
    for key in [
        "R_mm", "r_mm", "R3_mm", "r3_mm", "L1_mm", "L2_mm", "L3_mm", "pitch_mm",
    ] {
        assert!(v["geometry"][key].is_f64(), "geometry.{key} missing: {v}");
    }
    assert_eq!(v["slider_mm"].as_array().unwrap().len(), 4);
    assert_eq!(v["motor_rad"].as_array().unwrap().len(), 4);
    let j = v["jacobian"].as_array().unwrap();
    assert_eq!(j.len(), 4);
    assert!(j.iter().all(|row| row.as_array().unwrap().len() == 3));
    assert!(v["condition"].as_f64().unwrap() >= 1.0);
    // z4 = -y (eq. 8) and theta = 2 pi z / p (eq. 9), in the printed units.
    assert!((v["slider_mm"][3].as_f64().unwrap() + 30.0).abs() < 1e-12);
    let theta4 = v["motor_rad"][3].as_f64().unwrap();
    assert!((theta4 - 2.0 * std::f64::consts::PI * -30.0 / 4.0).abs() < 1e-9);
}

#[test]
fn ik_then_fk_through_the_binary_round_trips() {
    let ik = json(&hilgate(&[
        "kinematics",
        "ik",
        "--pose=-12.5,20,3",
        "--json",
    ]));
    let s: Vec<String> = (0..3)
        .map(|i| format!("{:.12}", ik["slider_mm"][i].as_f64().unwrap()))
        .collect();
    let fk = json(&hilgate(&[
        "kinematics",
        "fk",
        "--sliders",
        &s.join(","),
        "--json",
    ]));
    let pose = &fk["pose"];
    assert!((pose["y_mm"].as_f64().unwrap() + 12.5).abs() < 1e-6, "{fk}");
    assert!((pose["z_mm"].as_f64().unwrap() - 20.0).abs() < 1e-6, "{fk}");
    assert!(
        (pose["beta_deg"].as_f64().unwrap() - 3.0).abs() < 1e-6,
        "{fk}"
    );
}

#[test]
fn human_readable_output_by_default() {
    let o = hilgate(&["kinematics", "ik", "--pose", "0,0,0"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("condition number"), "{out}");
    assert_eq!(
        out.lines()
            .filter(|l| l.trim_start().starts_with(char::is_numeric))
            .count(),
        4
    );
}

#[test]
fn pose_outside_the_workspace_names_chain_and_margin() {
    let o = hilgate(&["kinematics", "ik", "--pose", "400,0,0"]);
    assert_bad_input(&o, "chain 1");
    assert!(stderr(&o).contains("exceeds leg length"), "{}", stderr(&o));
    assert_eq!(stderr(&o).lines().count(), 1);
}

#[test]
fn malformed_pose_is_bad_input() {
    assert_bad_input(
        &hilgate(&["kinematics", "ik", "--pose", "30,-30"]),
        "3 needed",
    );
    assert_bad_input(
        &hilgate(&["kinematics", "ik", "--pose", "30,x,0"]),
        "`x` is not a finite number",
    );
    assert_bad_input(
        &hilgate(&["kinematics", "ik", "--pose", "30,inf,0"]),
        "not a finite number",
    );
    assert_bad_input(&hilgate(&["kinematics", "ik"]), "--pose");
}

#[test]
fn unreachable_sliders_are_bad_input() {
    assert_bad_input(
        &hilgate(&["kinematics", "fk", "--sliders", "0,900,0"]),
        "no pose",
    );
}

#[test]
fn config_with_unknown_key_is_bad_input() {
    let path = temp_config(
        "unknown.toml",
        &default_with("seed = 1", "seed = 1\nsed = 2"),
    );
    let o = hilgate(&["config", "check", path.to_str().unwrap()]);
    assert_bad_input(&o, "unknown field `sed`");
    let o = hilgate(&[
        "kinematics",
        "ik",
        "--pose",
        "0,0,0",
        "--config",
        path.to_str().unwrap(),
    ]);
    assert_bad_input(&o, "sed");
}

#[test]
fn config_with_negative_length_is_bad_input() {
    let path = temp_config(
        "negative.toml",
        &default_with("L1_mm = 300.0", "L1_mm = -5.0"),
    );
    assert_bad_input(
        &hilgate(&["config", "check", path.to_str().unwrap()]),
        "geometry.L1_mm",
    );
}

#[test]
fn config_with_leg_too_short_is_bad_input() {
    let path = temp_config(
        "short.toml",
        &default_with("L2_mm = 300.0", "L2_mm = 140.0"),
    );
    let o = hilgate(&["config", "check", path.to_str().unwrap()]);
    assert_bad_input(&o, "geometry.L2_mm: leg 2 is too short for its offset");
}

#[test]
fn missing_config_file_is_bad_input() {
    assert_bad_input(
        &hilgate(&["config", "check", "/nonexistent/hilgate.toml"]),
        "cannot read",
    );
}

#[test]
fn config_check_prints_the_resolved_configuration() {
    let o = hilgate(&["config", "check"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("valid"));
    let reparsed: hilgate_config::Config = toml::from_str(
        &out.lines()
            .filter(|l| !l.starts_with('#'))
            .collect::<Vec<_>>()
            .join("\n"),
    )
    .expect("the printed configuration parses again");
    assert_eq!(reparsed, hilgate_config::load_default().unwrap());
}

/// A closed stdout (`hilgate ... | head`) drops the output: no panic, the command succeeds.
/// The pipe's read end is closed before hilgate starts, so every write fails with EPIPE.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let o = Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .args(["config", "check"])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("run hilgate");
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "panic: {err}");
    assert!(o.status.success(), "{err}");
}
