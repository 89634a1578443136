//! `hilgate campaign` end to end: a short campaign (2 repetitions, short dwells) writes the
//! table and the JSON with 13 points per controller, whose figures agree with an independent
//! computation from the runs' MCAP logs; bad input exits 2 with a clear message.

use std::path::{Path, PathBuf};

use serde_json::Value;

mod support;
use support::hilgate;

fn out_dir(name: &str) -> PathBuf {
    support::scratch("campaign", name)
}

/// The default configuration with a 0.4 s dwell (the experiment's layout, shorter).
fn short_dwell_config(dir: &Path) -> PathBuf {
    let default =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/default.toml"))
            .unwrap();
    let marker = "[trajectory.table1]\ndwell_s = 1.0\n";
    assert!(default.contains(marker), "config/default.toml changed");
    let text = default.replace(marker, "[trajectory.table1]\ndwell_s = 0.4\n");
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("short.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `(t_us, [y_mm, z_mm, beta_deg])` of one topic of a run log, in time order.
fn poses(messages: &[(String, Value)], topic: &str) -> Vec<(u64, [f64; 3])> {
    let mut v: Vec<(u64, [f64; 3])> = messages
        .iter()
        .filter(|(t, _)| t == topic)
        .map(|(_, j)| {
            (
                j["t_us"].as_u64().unwrap(),
                [
                    j["y_mm"].as_f64().unwrap(),
                    j["z_mm"].as_f64().unwrap(),
                    j["beta_deg"].as_f64().unwrap(),
                ],
            )
        })
        .collect();
    v.sort_by_key(|(t, _)| *t);
    v
}

fn read_log(path: &Path) -> Vec<(String, Value)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let json = serde_json::from_slice(&m.data).unwrap();
            (m.channel.topic.clone(), json)
        })
        .filter(|(t, _)| t.starts_with("/pose/"))
        .collect()
}

fn pose_of(v: &Value) -> [f64; 3] {
    [
        v["y_mm"].as_f64().unwrap(),
        v["z_mm"].as_f64().unwrap(),
        v["beta_deg"].as_f64().unwrap(),
    ]
}

fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

/// Recomputes one controller's table from its run log: the windows of campaign.json are
/// checked against the logged reference (inside a dwell at the point, starting `settle` after
/// it), the vision samples are taken from `/pose/measured` (each frame logged once) and
/// averaged by capture time `t - latency`.
fn check_against_log(c: &Value, latency_us: u64, settle_us: u64, cycle_us: u64) {
    let folder = PathBuf::from(c["run_folder"].as_str().unwrap());
    let log = read_log(&folder.join("run.mcap"));
    let desired = poses(&log, "/pose/desired");
    let t0 = desired[0].0;
    let measured = poses(&log, "/pose/measured");
    assert!(
        measured.windows(2).all(|w| w[0].1 != w[1].1),
        "a vision frame logged twice"
    );
    let points = c["points"].as_array().unwrap();
    assert_eq!(points.len(), 13);
    let mut errors = Vec::new();
    for p in points {
        let d = pose_of(&p["desired"]);
        let mut means = Vec::new();
        for w in p["dwells"].as_array().unwrap() {
            let (from, to) = (w["from_us"].as_u64().unwrap(), w["to_us"].as_u64().unwrap());
            // The logged reference at trajectory time t is the one for t + cycle.
            for (t, q) in desired.iter().filter(|(t, _)| {
                let t = t - t0;
                t + cycle_us >= from && t + cycle_us < to
            }) {
                assert!(close(*q, d, 1e-7), "{}: {q:?} at {t} us", p["point"]);
            }
            let before = from - settle_us - 5 * cycle_us;
            let q = desired
                .iter()
                .rfind(|(t, _)| t - t0 + cycle_us <= before)
                .unwrap()
                .1;
            assert!(
                !close(q, d, 1e-7),
                "{}: at rest already at {before} us",
                p["point"]
            );
            let inside: Vec<[f64; 3]> = measured
                .iter()
                .filter(|(t, _)| {
                    let capture = (t - t0).saturating_sub(latency_us);
                    t - t0 >= latency_us && capture >= from && capture < to
                })
                .map(|(_, q)| *q)
                .collect();
            assert_eq!(inside.len() as u64, w["samples"].as_u64().unwrap());
            assert!(!inside.is_empty());
            let n = inside.len() as f64;
            let mean = [0, 1, 2].map(|k| inside.iter().map(|q| q[k]).sum::<f64>() / n);
            assert!(close(mean, pose_of(&w["measured"]), 1e-9), "{mean:?} {w}");
            means.push(mean);
        }
        assert_eq!(means.len(), 2);
        let m = [0, 1, 2].map(|k| means.iter().map(|q| q[k]).sum::<f64>() / 2.0);
        assert!(close(m, pose_of(&p["measured"]), 1e-9), "{m:?} {p}");
        let e = [m[0] - d[0], m[1] - d[1], m[2] - d[2]];
        let yz = e[0].hypot(e[1]);
        assert!((yz - p["error"]["yz_mm"].as_f64().unwrap()).abs() < 1e-9);
        assert!((e[2] - p["error"]["beta_deg"].as_f64().unwrap()).abs() < 1e-9);
        let spread_y = (means[0][0] - means[1][0]).abs() / 2f64.sqrt();
        assert!((spread_y - p["spread"]["y_mm"].as_f64().unwrap()).abs() < 1e-9);
        errors.push((yz, e[2].abs()));
    }
    let max_yz = errors.iter().map(|e| e.0).fold(0.0, f64::max);
    let max_beta = errors.iter().map(|e| e.1).fold(0.0, f64::max);
    assert!((max_yz - c["max"]["yz_mm"].as_f64().unwrap()).abs() < 1e-9);
    assert!((max_beta - c["max"]["beta_deg"].as_f64().unwrap()).abs() < 1e-9);
}

#[test]
fn a_short_campaign_writes_the_table_and_agrees_with_its_logs() {
    let out = out_dir("short");
    let config = short_dwell_config(&out);
    let folder = out.join("c");
    let o = hilgate(&[
        "campaign",
        "--reps",
        "2",
        "--config",
        config.to_str().unwrap(),
        "--settle-s",
        "0.1",
        "--out",
        folder.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    for f in ["table.md", "table.csv", "campaign.json"] {
        assert!(folder.join(f).is_file(), "{f} missing");
    }
    let file: Value =
        serde_json::from_str(&std::fs::read_to_string(folder.join("campaign.json")).unwrap())
            .unwrap();
    assert_eq!(file["controllers"], r["controllers"]);
    assert_eq!(r["settings"]["reps"], 2);
    assert_eq!(r["settings"]["dwell_s"], 0.4);
    let cs = r["controllers"].as_array().unwrap();
    let names: Vec<&str> = cs
        .iter()
        .map(|c| c["controller"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["bio", "smc"]);
    for c in cs {
        assert_eq!(c["outcome"], "completed");
        let points = c["points"].as_array().unwrap();
        assert_eq!(points.len(), 13);
        for (i, p) in points.iter().enumerate() {
            assert_eq!(p["point"], format!("P{}", i + 1));
            assert_eq!(p["dwells"].as_array().unwrap().len(), 2);
        }
        // Measured (bio and smc alike): max yz 0.0195 mm (P3), y 0.0168 mm, beta 0.0027 deg
        // (P6). Bounds: 2x.
        assert!(c["max"]["yz_mm"].as_f64().unwrap() < 0.039, "{}", c["max"]);
        assert!(
            c["max"]["beta_deg"].as_f64().unwrap() < 0.0055,
            "{}",
            c["max"]
        );
        assert!(c["wall_s"].as_f64().unwrap() > 0.0);
        check_against_log(c, 10_000, 100_000, 2_000);
    }
    assert_eq!(r["paper"]["rows"].as_array().unwrap().len(), 13);
    assert_eq!(r["paper_stated_max_yz_mm"], 1.2);

    let md = std::fs::read_to_string(folder.join("table.md")).unwrap();
    for p in 1..=13 {
        // The measured table, the paper's, the errors and the spread.
        assert_eq!(
            md.lines()
                .filter(|l| l.starts_with(&format!("| P{p} |")))
                .count(),
            4,
            "P{p}"
        );
    }
    assert!(md.contains("| **max** |"));
    assert!(md.contains("SMC y'") && md.contains("bio-inspired SMC beta"));
    assert!(md.contains("20.09"), "the corrections are listed");
    let csv = std::fs::read_to_string(folder.join("table.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 15, "header, 13 points, max");
    let width = lines[0].split(',').count();
    assert!(lines.iter().all(|l| l.split(',').count() == width));
    assert!(lines[0].starts_with("point,yd_mm,zd_mm,betad_deg,smc_y_mm"));
    assert!(lines[14].starts_with("max,"));
    let _ = std::fs::remove_dir_all(&out);
}

fn bad_input(args: &[&str], says: &str) {
    let o = hilgate(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(says), "{args:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn bad_input_exits_2_with_a_clear_message() {
    let out = out_dir("bad");
    let o = out.to_str().unwrap();
    bad_input(&["campaign", "--reps", "0", "--out", o], "--reps 0");
    bad_input(
        &["campaign", "--controllers", "bio,fuzzy", "--out", o],
        "`fuzzy`",
    );
    bad_input(
        &["campaign", "--controllers", "bio,bio", "--out", o],
        "twice",
    );
    bad_input(
        &[
            "campaign",
            "--config",
            "/nonexistent/hilgate.toml",
            "--out",
            o,
        ],
        "/nonexistent/hilgate.toml",
    );
    bad_input(&["campaign", "--settle-s", "1.0", "--out", o], "--settle-s");
    assert!(!out.exists(), "nothing written on bad input");
}
