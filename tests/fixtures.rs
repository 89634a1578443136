//! Behaviour fixtures: run logs recorded before a refactor (tests/fixtures/record.sh says
//! which and how) must, after it, replay bit for bit, regenerate the same report summary, and
//! the in-process runs re-made from their arguments must give the same summary, to the last
//! bit of every figure. A change of behaviour shows here first; an intended one re-records.

use std::path::{Path, PathBuf};

use serde_json::Value;

mod support;
use support::{hilgate, scratch};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn json_file(p: &Path) -> Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `summary` without the fields that say where it was written.
fn placeless(mut summary: Value, keys: &[&str]) -> Value {
    let map = summary.as_object_mut().expect("a summary is a JSON object");
    for k in keys {
        map.remove(*k);
    }
    summary
}

/// Every leaf where `a` and `b` differ, as `path: a != b`.
fn differences(a: &Value, b: &Value, path: &str, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for k in x.keys().chain(y.keys().filter(|k| !x.contains_key(*k))) {
                let (va, vb) = (
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                );
                differences(va, vb, &format!("{path}.{k}"), out);
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                differences(va, vb, &format!("{path}[{i}]"), out);
            }
        }
        _ if a != b => out.push(format!("{path}: recorded {a} != now {b}")),
        _ => {}
    }
}

fn assert_same(what: &str, recorded: &Value, now: &Value) {
    let mut diff = Vec::new();
    differences(recorded, now, "", &mut diff);
    assert!(diff.is_empty(), "{what} changed:\n{}", diff.join("\n"));
}

fn run_json(args: &[&str]) -> Value {
    let o = hilgate(args);
    assert!(
        o.status.success(),
        "hilgate {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("hilgate {args:?}: no JSON on stdout ({e})"))
}

/// The recorded log replays bit for bit: the same frames, in the same places, for the same
/// inputs.
fn replays_identical(name: &str) {
    let mcap = fixture(name).join("run.mcap");
    let v = run_json(&["replay", mcap.to_str().unwrap(), "--json"]);
    let c = &v["comparison"];
    assert_eq!(c["identical"], true, "{name}: {v}");
    assert_eq!(c["differing_frames"], 0, "{name}: {v}");
    assert_eq!(c["recorded_frames"], c["replayed_frames"], "{name}: {v}");
    assert!(c["cycles"].as_u64().unwrap_or(0) > 100, "{name}: {v}");
    assert_eq!(v["changed"], false, "{name}: {v}");
}

/// `replay --report` regenerates the recorded report summary.
fn report_summary_identical(name: &str) {
    let dir = fixture(name);
    let out = scratch("fixtures", &format!("{name}-report"));
    run_json(&[
        "replay",
        dir.join("run.mcap").to_str().unwrap(),
        "--report",
        "--report-dir",
        out.to_str().unwrap(),
        "--json",
    ]);
    let keys = ["run_folder", "log_records", "log_dropped"];
    let now = placeless(json_file(&out.join("summary.json")), &keys);
    let recorded = placeless(json_file(&dir.join("report-summary.json")), &keys);
    assert_same(&format!("{name}: the report summary"), &recorded, &now);
    let _ = std::fs::remove_dir_all(&out);
}

/// The in-process run made again from the recorded arguments gives the recorded summary.
fn rerun_identical(name: &str) {
    let dir = fixture(name);
    let args = std::fs::read_to_string(dir.join("args")).expect("the fixture's args");
    let out = scratch("fixtures", &format!("{name}-rerun"));
    let mut argv = vec!["run"];
    argv.extend(args.lines().filter(|l| !l.is_empty()));
    argv.extend([
        "--no-plots",
        "--json",
        "--out",
        out.to_str().unwrap(),
        "--name",
        name,
    ]);
    let now = placeless(run_json(&argv), &["run_folder"]);
    let recorded = placeless(json_file(&dir.join("summary.json")), &["run_folder"]);
    assert_same(
        &format!("{name}: the summary of a fresh run"),
        &recorded,
        &now,
    );
    // The figures are real: a steady part exists and was measured (the circle's is).
    if name == "circle" {
        assert!(now["y"]["steady_max_abs"].as_f64().unwrap() > 0.0, "{now}");
        assert!(
            now["chains"][0]["chattering_index"].as_f64().unwrap() > 0.0,
            "{now}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_circle_fixture_replays_reports_and_reruns_identical() {
    replays_identical("circle");
    report_summary_identical("circle");
    rerun_identical("circle");
}

#[test]
fn the_table1_fixture_replays_and_reruns_identical() {
    replays_identical("table1");
    rerun_identical("table1");
}

#[test]
fn the_two_process_vcan_fixture_replays_and_reports_identical() {
    replays_identical("vcan");
    report_summary_identical("vcan");
    let s = json_file(&fixture("vcan").join("summary.json"));
    assert_eq!(s["target"], "SocketCAN vcan0", "{s}");
}
