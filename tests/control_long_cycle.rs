//! A 50 ms cycle, the paced vcan run's (tests/vcan/paced_two_process.sh): the law's `h`
//! retuned to `h T = 10` holds the circle at half speed where the 2 ms default (`h = 600`,
//! `h T = 30`) is past the loop's stability edge, and a TPDO missing one cycle in five costs
//! nothing (the observer predicts that cycle instead of correcting with the stale angle).
//! Lockstep over the in-memory bus; docs/control.md section 6b has the sweep. `hilgate run`
//! warns of a switching gain past the edge.

mod support;

use hilgate_config::DEFAULT_TOML;
use serde_json::Value;

/// The paced run's configuration at 50 ms: its following-error limit (2 mm plus the
/// reference's travel in one cycle, 157 mm/s at half speed) and `h`; `extra` appended.
fn config(h: &str, extra: &str) -> String {
    let base = support::with_keys(
        DEFAULT_TOML,
        &[
            ("cycle_us", "50000"),
            ("h", h),
            ("max_following_error_mm", "5.9"),
            ("vision_calibration_s", "0.0"),
        ],
    );
    format!("{base}{extra}")
}

/// A fresh scratch folder `name` with `config` written to `config.toml` in it.
fn scratch_config(name: &str, config: &str) -> std::path::PathBuf {
    let dir = support::scratch("long-cycle", name);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("config.toml"), config).unwrap();
    dir
}

/// 5 s of the circle at half speed; the summary.
fn run(config: &str, name: &str) -> Value {
    let dir = scratch_config(name, config);
    let cfg = dir.join("config.toml");
    let (cfg, out) = (cfg.to_str().unwrap(), dir.to_str().unwrap());
    let o = support::hilgate(&[
        "run",
        "--json",
        "--no-mcap",
        "--no-plots",
        "--config",
        cfg,
        "--out",
        out,
        "--name",
        "run",
        "--duration-s",
        "5",
        "--speed-scale",
        "0.5",
        "--steady-after-s",
        "1",
    ]);
    let s: Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{name}: {e}: {}", String::from_utf8_lossy(&o.stderr)));
    let _ = std::fs::remove_dir_all(&dir);
    s
}

fn y_max_mm(s: &Value) -> f64 {
    s["y"]["max_abs"].as_f64().unwrap()
}

#[test]
fn at_50_ms_h_200_holds_the_circle_and_the_2_ms_gain_does_not() {
    let tuned = run(&config("200.0", ""), "h200");
    assert_eq!(tuned["outcome"], "completed", "{tuned}");
    assert_eq!(tuned["cycle_us"], 50000);
    assert!(y_max_mm(&tuned) < 2.5, "{tuned}");
    let default = run(&config("600.0", ""), "h600");
    assert_eq!(default["outcome"], "faulted", "{default}");
    let fault = default["fault"].as_str().unwrap();
    assert!(fault.contains("following error"), "{fault}");
}

#[test]
fn at_50_ms_a_tpdo_missing_one_cycle_in_five_costs_nothing() {
    let drop = "\n[[simulation.fault]]\nkind = \"late_tpdo\"\nat_s = 1.0\nnode = 1\nevery = 5\n";
    let clean = run(&config("200.0", ""), "clean");
    let lossy = run(&config("200.0", drop), "lossy");
    assert_eq!(lossy["outcome"], "completed", "{lossy}");
    let missed = lossy["missed_tpdos"].as_u64().unwrap();
    assert!(missed >= 15, "{missed} missed TPDOs");
    assert_eq!(clean["missed_tpdos"], 0);
    // A stale angle taken as measured put chain 1 7 mm off at the first miss.
    assert!(
        (y_max_mm(&lossy) - y_max_mm(&clean)).abs() < 0.1,
        "y max {} mm against {} mm without loss",
        y_max_mm(&lossy),
        y_max_mm(&clean)
    );
}

#[test]
fn run_warns_of_a_switching_gain_past_the_edge_for_the_cycle() {
    let warns = |h: &str| {
        let dir = scratch_config(&format!("warn-{h}"), &config(h, ""));
        let cfg = dir.join("config.toml");
        let o = support::hilgate(&["run", "--dry-run", "--config", cfg.to_str().unwrap()]);
        let _ = std::fs::remove_dir_all(&dir);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let err = warns("600.0");
    assert!(err.contains("h T = 30.0"), "{err}");
    assert!(err.contains("set controller.h to about 200"), "{err}");
    assert!(!warns("200.0").contains("h T ="));
    // The default, 600 /s at 2 ms: h T = 1.2, no warning.
    let o = support::hilgate(&["run", "--dry-run"]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("h T ="));
}
