//! The deployment kit (deploy/, docs/deploy.md): the service unit passes
//! `systemd-analyze verify`, keeps its promises (a service user, only CAP_SYS_NICE and
//! CAP_IPC_LOCK, no restart, cannot be enabled, the doctor first), the networkd files and
//! the documented `ip link` lines agree with deploy/ipc.toml, and deploy/ipc.toml is valid
//! with its two buses within the bus-load budget at 1 ms.

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_hilgate");

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn read(path: &str) -> String {
    std::fs::read_to_string(repo(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// `Key=value` lines of a unit file (comments and sections dropped).
fn values<'a>(unit: &'a str, key: &str) -> Vec<&'a str> {
    unit.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.strip_prefix(key)?.strip_prefix('='))
        .collect()
}

#[test]
fn the_service_unit_passes_systemd_analyze_verify() {
    // `verify` checks that ExecStart's binary exists and is executable; /usr/local/bin/hilgate
    // is the installed path, not there on a build machine. So a copy with that path replaced
    // by the binary under test is verified: everything else is the file as shipped.
    let analyze = Command::new("systemd-analyze").arg("--version").output();
    if analyze.as_ref().map_or(true, |o| !o.status.success()) {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "systemd-analyze is missing on CI: .ci/setup installs the `systemd` package"
        );
        eprintln!("systemd-analyze not installed: not verified (apt install systemd)");
        return;
    }
    let unit = read("deploy/hilgate.service");
    assert!(
        unit.contains("/usr/local/bin/hilgate run"),
        "the installed path moved"
    );
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("hilgate.service");
    std::fs::write(&copy, unit.replace("/usr/local/bin/hilgate", BIN)).unwrap();
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&copy)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "systemd-analyze verify: {stderr}");
    // verify reports unknown keys and bad values as warnings with exit 0 on some versions.
    let about_unit: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("hilgate.service"))
        .collect();
    assert!(about_unit.is_empty(), "{about_unit:#?}");
}

#[test]
fn the_unit_runs_as_a_service_user_with_two_capabilities_and_never_restarts() {
    let unit = read("deploy/hilgate.service");
    assert_eq!(values(&unit, "User"), ["hilgate"]);
    assert_eq!(
        values(&unit, "AmbientCapabilities"),
        ["CAP_SYS_NICE CAP_IPC_LOCK"]
    );
    assert_eq!(
        values(&unit, "CapabilityBoundingSet"),
        ["CAP_SYS_NICE CAP_IPC_LOCK"]
    );
    assert_eq!(values(&unit, "Restart"), ["no"]);
    assert_eq!(values(&unit, "LimitMEMLOCK"), ["infinity"]);
    assert_eq!(values(&unit, "NoNewPrivileges"), ["yes"]);
    assert!(!values(&unit, "LimitRTPRIO").is_empty());
    assert!(!values(&unit, "CPUAffinity").is_empty());
    assert!(
        values(&unit, "RestrictRealtime").is_empty(),
        "SCHED_FIFO is needed"
    );
    assert!(
        !unit.lines().any(|l| l.trim() == "[Install]"),
        "the unit must not be enableable"
    );
    let pre = values(&unit, "ExecStartPre");
    assert_eq!(pre.len(), 1);
    assert!(
        pre[0].contains("hilgate doctor --config /etc/hilgate/ipc.toml"),
        "{pre:?}"
    );
    let start = values(&unit, "ExecStart");
    assert!(
        start[0].contains("--config /etc/hilgate/ipc.toml"),
        "{start:?}"
    );
    let users = read("deploy/hilgate.sysusers");
    assert!(
        users.lines().any(|l| l.starts_with("u hilgate ")),
        "{users}"
    );
}

#[test]
fn the_ipc_config_is_valid_with_two_buses_split_2_plus_2_at_1_ms() {
    let out = Command::new(BIN)
        .args(["config", "check"])
        .arg(repo("deploy/ipc.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let config = hilgate_config::load_file(&repo("deploy/ipc.toml")).unwrap();
    let co = &config.canopen;
    assert_eq!(co.cycle_us, 1000);
    let names: Vec<&str> = co.bus.iter().map(|b| b.interface()).collect();
    assert_eq!(names, ["can0", "can1"]);
    let on = |bus: &str| {
        co.drive
            .iter()
            .filter(|d| d.bus.as_deref() == Some(bus))
            .count()
    };
    assert_eq!((on("can0"), on("can1")), (2, 2));
    for load in hilgate_config::BusLoad::per_bus(&config) {
        assert!(load.load_pct <= co.bus_load_budget_pct, "{load:?}");
    }
    // One bus could not carry it: the reason for two.
    let mut one = config.clone();
    one.canopen.bus.clear();
    for d in &mut one.canopen.drive {
        d.bus = None;
    }
    one.canopen.vision.bus = None;
    assert!(hilgate_config::BusLoad::of(&one).load_pct > co.bus_load_budget_pct);
    assert_eq!(config.realtime.cpu, Some(1));
}

#[test]
fn the_networkd_files_and_the_ip_link_lines_set_the_configured_bitrate_and_restart() {
    let config = hilgate_config::load_file(&repo("deploy/ipc.toml")).unwrap();
    let guide = read("docs/deploy.md");
    for (i, bus) in config.canopen.bus.iter().enumerate() {
        let iface = bus.interface();
        assert_eq!(bus.bitrate_bps, 1_000_000, "BitRate=1M below");
        let network = read(&format!("deploy/networkd/8{i}-{iface}.network"));
        assert_eq!(values(&network, "Name"), [iface]);
        assert_eq!(values(&network, "BitRate"), ["1M"]);
        assert_eq!(values(&network, "RestartSec"), ["100ms"]);
        let link = read(&format!("deploy/networkd/8{i}-{iface}.link"));
        assert_eq!(values(&link, "TransmitQueueLength"), ["100"]);
        let line = format!(
            "ip link set {iface} type can bitrate {} restart-ms 100",
            bus.bitrate_bps
        );
        assert!(network.contains(&line), "{iface}.network lacks `{line}`");
        assert!(guide.contains(&line), "docs/deploy.md lacks `{line}`");
    }
}

#[test]
fn the_doctor_checks_both_buses_of_the_ipc_config() {
    let out = Command::new(BIN)
        .args(["doctor", "--json", "--config"])
        .arg(repo("deploy/ipc.toml"))
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| c["name"].as_str())
        .collect();
    assert!(names.contains(&"can0 exists"), "{names:?}");
    assert!(names.contains(&"can1 exists"), "{names:?}");
    assert!(names.contains(&"rt cpu isolated"), "{names:?}");
}
