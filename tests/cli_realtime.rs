//! The real-time set-up (`[realtime]`, `hilgate run --rt-*`, `--require-rt`) and
//! `hilgate bench latency` (docs/realtime.md).

use serde_json::Value;

mod support;
use support::{hilgate, scratch};

#[test]
fn bench_latency_reports_ordered_measured_percentiles_as_json() {
    let o = hilgate(&[
        "bench",
        "latency",
        "--cycles",
        "300",
        "--period-us",
        "500",
        "--json",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let v: Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(v["cycles"], 300, "{v}");
    assert_eq!(v["period_us"], 500, "{v}");
    assert_eq!(v["primitive"], "nanosleep", "{v}");
    let p = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    let (p50, p99, p999, max) = (p("p50_us"), p("p99_us"), p("p999_us"), p("max_us"));
    assert!(
        0.0 <= p50 && p50 <= p99 && p99 <= p999 && p999 <= max,
        "{v}"
    );
    assert!(max > 0.0, "a wake-up is never exactly on time: {v}");
    assert!(v["realtime"]["priority"]["status"].is_string(), "{v}");
    let counted: u64 = v["histogram"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b[1].as_u64().unwrap())
        .sum();
    assert_eq!(counted, 300, "{v}");
}

#[test]
fn bench_latency_text_mode_has_the_table_and_the_histogram() {
    let o = hilgate(&[
        "bench",
        "latency",
        "--cycles",
        "50",
        "--period-us",
        "200",
        "--primitive",
        "ppoll",
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("p99.9"), "{out}");
    assert!(out.contains("Ppoll"), "{out}");
    assert!(out.contains(" us ") && out.contains('#'), "{out}");
}

#[test]
fn bad_bench_latency_arguments_name_the_flag_and_exit_2() {
    for (args, says) in [
        (&["--cycles", "0"][..], "--cycles 0"),
        (&["--period-us", "5"][..], "--period-us 5"),
        (&["--priority", "120"][..], "--priority 120"),
        (&["--cpu", "5000"][..], "--cpu 5000"),
        (&["--primitive", "spin"][..], "--primitive `spin`"),
    ] {
        let mut argv = vec!["bench", "latency"];
        argv.extend_from_slice(args);
        let o = hilgate(&argv);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn a_refused_cpu_warns_how_to_grant_it_and_require_rt_refuses_to_run() {
    let out = scratch("realtime", "refused");
    let base = [
        "run",
        "--realtime",
        "--no-mcap",
        "--duration-s",
        "0.2",
        "--rt-cpu",
        "1000",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ];
    let mut strict = base.to_vec();
    strict.extend(["--name", "strict", "--require-rt"]);
    let o = hilgate(&strict);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--require-rt"), "{err}");
    assert!(err.contains("pinning to CPU 1000 refused (EINVAL"), "{err}");
    assert!(err.contains("CPUAffinity="), "{err}");
    assert!(!out.join("strict/summary.json").exists(), "no run was made");

    let mut lenient = base.to_vec();
    lenient.extend(["--name", "lenient"]);
    let o = hilgate(&lenient);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("hilgate: warning: pinning to CPU 1000 refused"),
        "{err}"
    );
    assert!(err.contains("errno=EINVAL"), "{err}");
    let v: Value = serde_json::from_slice(&o.stdout).expect("the summary");
    let rt = &v["realtime"];
    assert_eq!(rt["cpu"]["asked"], 1000, "{v}");
    assert_eq!(rt["cpu"]["status"], "refused", "{v}");
    assert_eq!(rt["cpu"]["errno"], 22, "{v}");
    // Sessions and CI run as root here: SCHED_FIFO and mlockall are granted.
    assert_eq!(rt["priority"]["asked"], 80, "{v}");
    assert_eq!(rt["priority"]["status"], "granted", "{v}");
    assert_eq!(rt["mlockall"]["status"], "granted", "{v}");
    assert_eq!(v["simulator_realtime"]["priority"]["asked"], 70, "{v}");
    // The loop's timing: percentiles of what it measured, with the histograms.
    let t = &v["timing"];
    assert!(t["cycles"].as_u64().unwrap() > 0, "{v}");
    for figure in ["wake_latency_us", "compute_us", "sync_to_last_rpdo_us"] {
        let f = &t[figure];
        let q = |k: &str| f[k].as_f64().unwrap_or_else(|| panic!("{figure}.{k}: {v}"));
        assert!(
            q("p50") <= q("p99") && q("p99") <= q("p999") && q("p999") <= q("max"),
            "{figure}: {f}"
        );
        let counted: u64 = f["histogram"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b[1].as_u64().unwrap())
            .sum();
        assert_eq!(counted, f["samples"].as_u64().unwrap(), "{figure}: {f}");
    }
    assert!(
        t["sync_to_last_rpdo_source"]
            .as_str()
            .unwrap()
            .contains("send calls")
    );
    let txt = std::fs::read_to_string(out.join("lenient/summary.txt")).unwrap();
    assert!(
        txt.contains("real time: SCHED_FIFO 80 granted, CPU 1000 REFUSED (EINVAL"),
        "{txt}"
    );
    assert!(
        txt.contains("wake-up latency histogram (us: cycles)"),
        "{txt}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_lockstep_run_has_no_realtime_report() {
    let out = scratch("realtime", "lockstep");
    let o = hilgate(&[
        "run",
        "--no-mcap",
        "--duration-s",
        "0.2",
        "--json",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "l",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["realtime"].is_null(), "{v}");
    assert!(v["timing"].is_null(), "lockstep measures no timing: {v}");
    let _ = std::fs::remove_dir_all(&out);
}
