//! `hilgate doctor`: on this host (no CAN in the kernel: every bus fails with what to
//! install; exit 1; the JSON's shape), and its checks against a CAN card's answers in
//! iproute2's layout (tests/fixtures/doctor/, composed, not captured from a card: its README): all good, bitrate mismatch, bus-off,
//! restart-ms 0, each with its message and its fix.

use std::process::Command;

use hilgate::doctor::iface::{self, BusSpec, InterfaceFacts, TxTimestamps};
use hilgate::doctor::machine::{self, MachineFacts};
use hilgate::doctor::{Check, Status};

const BIN: &str = env!("CARGO_BIN_EXE_hilgate");

fn fixture(name: &str) -> String {
    let path = format!(
        "{}/tests/fixtures/doctor/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// can0 of the default configuration (one bus at 1 Mbit/s, 4 drives in CSV/CST).
fn spec() -> BusSpec {
    let config = hilgate_config::load_default().unwrap();
    iface::bus_specs(&config, &[], "can0").remove(0)
}

fn facts(answer: &str) -> InterfaceFacts {
    InterfaceFacts {
        interface: "can0".into(),
        can_in_kernel: true,
        exists: true,
        arphrd: Some(iface::ARPHRD_CAN),
        link: Ok(iface::parse_ip_link(&fixture(answer)).unwrap()),
        tx_timestamps: iface::parse_ethtool_ts(&fixture("ethtool-T-pcan.txt")),
    }
}

fn find<'a>(checks: &'a [Check], name: &str) -> &'a Check {
    checks
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no check `{name}` in {checks:#?}"))
}

const SET: &str = "ip link set can0 type can bitrate 1000000 restart-ms 100";

#[test]
fn the_default_configuration_queues_at_most_six_frames_at_once() {
    // SYNC + 4 RPDOs + heartbeat in a cycle; NMT + 5 SDO requests at start-up.
    assert_eq!(spec().frames_per_cycle, 6);
    assert_eq!(spec().bitrate_bps, 1_000_000);
}

#[test]
fn a_good_card_passes_every_interface_check() {
    let checks = iface::check(&spec(), &facts("pcan-usb-good.json"), false);
    assert_eq!(checks.len(), 8, "{checks:#?}");
    for c in &checks {
        assert_eq!(c.status, Status::Pass, "{c:?}");
        assert!(c.fix.is_empty(), "{c:?}");
    }
    assert!(
        find(&checks, "can0 controller state")
            .detail
            .contains("ERROR-ACTIVE")
    );
    assert!(
        find(&checks, "can0 tx timestamps")
            .detail
            .contains("software")
    );
}

#[test]
fn a_bitrate_mismatch_fails_with_both_rates_and_the_ip_link_line() {
    let checks = iface::check(&spec(), &facts("pcan-usb-bitrate-500k.json"), false);
    let c = find(&checks, "can0 bitrate");
    assert_eq!(c.status, Status::Fail);
    assert!(c.detail.contains("500000 bit/s"), "{}", c.detail);
    assert!(
        c.detail.contains("configured for 1000000 bit/s"),
        "{}",
        c.detail
    );
    assert!(c.fix.contains(SET), "{}", c.fix);
    assert!(c.fix.starts_with("ip link set can0 down"), "{}", c.fix);
    let failed: Vec<_> = checks.iter().filter(|c| c.status != Status::Pass).collect();
    assert_eq!(failed.len(), 1, "{failed:#?}");
}

#[test]
fn bus_off_fails_with_the_counters_and_the_restart_command() {
    let checks = iface::check(&spec(), &facts("pcan-usb-bus-off.json"), false);
    let c = find(&checks, "can0 controller state");
    assert_eq!(c.status, Status::Fail);
    assert!(c.detail.starts_with("BUS-OFF"), "{}", c.detail);
    assert!(c.detail.contains("tx errors 248"), "{}", c.detail);
    assert!(c.detail.contains("bus-off events 1"), "{}", c.detail);
    assert!(
        c.fix.contains("ip link set can0 type can restart"),
        "{}",
        c.fix
    );
    // The same answer has restart-ms 0, and the link is down (UP without LOWER_UP is up).
    assert_eq!(find(&checks, "can0 restart-ms").status, Status::Fail);
}

#[test]
fn restart_ms_0_fails_with_the_line_that_sets_it_and_a_queue_shorter_than_a_cycle_fails() {
    let checks = iface::check(&spec(), &facts("pcan-usb-restart-0.json"), false);
    let c = find(&checks, "can0 restart-ms");
    assert_eq!(c.status, Status::Fail);
    assert!(c.detail.contains("restart-ms is 0"), "{}", c.detail);
    assert!(c.fix.contains(SET), "{}", c.fix);
    // The driver's default queue of 10 holds the 6 frames queued at once.
    assert_eq!(find(&checks, "can0 txqueuelen").status, Status::Pass);
    let mut short = facts("pcan-usb-restart-0.json");
    if let Ok(l) = &mut short.link {
        l.txqlen = Some(4);
    }
    let checks2 = iface::check(&spec(), &short, false);
    let q = find(&checks2, "can0 txqueuelen");
    assert_eq!(q.status, Status::Fail);
    assert!(q.detail.starts_with("4 frames"), "{}", q.detail);
    assert!(q.detail.contains("up to 6"), "{}", q.detail);
    assert_eq!(q.fix, "ip link set can0 txqueuelen 100");
    assert_eq!(find(&checks, "can0 bitrate").status, Status::Pass);
}

#[test]
fn vcan_fails_as_not_a_card_unless_allowed_then_skips_what_it_cannot_have() {
    let mut f = facts("vcan0.json");
    f.interface = "vcan0".into();
    f.tx_timestamps = TxTimestamps::Unknown("`ethtool` not runnable".into());
    let mut s = spec();
    s.interface = "vcan0".into();
    let refused = iface::check(&s, &f, false);
    let c = find(&refused, "vcan0 is CAN");
    assert_eq!(c.status, Status::Fail);
    assert!(c.detail.contains("virtual CAN"), "{}", c.detail);
    assert!(c.fix.contains("--allow-vcan"), "{}", c.fix);
    let allowed = iface::check(&s, &f, true);
    assert_eq!(find(&allowed, "vcan0 is CAN").status, Status::Pass);
    assert_eq!(find(&allowed, "vcan0 up").status, Status::Pass);
    for what in ["bitrate", "restart-ms", "controller state"] {
        let c = find(&allowed, &format!("vcan0 {what}"));
        assert_eq!(c.status, Status::Skip, "{c:?}");
        assert!(c.detail.contains("vcan has no controller"), "{c:?}");
    }
    assert_eq!(find(&allowed, "vcan0 txqueuelen").status, Status::Pass);
    let ts = find(&allowed, "vcan0 tx timestamps");
    assert_eq!(ts.status, Status::Skip);
    assert_eq!(ts.fix, "apt install ethtool");
}

#[test]
fn a_missing_interface_without_can_in_the_kernel_says_what_to_install() {
    let f = InterfaceFacts {
        interface: "can0".into(),
        can_in_kernel: false,
        exists: false,
        arphrd: None,
        link: Err("no such interface".into()),
        tx_timestamps: TxTimestamps::Unknown("no such interface".into()),
    };
    let checks = iface::check(&spec(), &f, false);
    let c = find(&checks, "can0 exists");
    assert_eq!(c.status, Status::Fail);
    assert!(
        c.detail.starts_with("no CAN support in this kernel"),
        "{}",
        c.detail
    );
    assert!(c.fix.starts_with("modprobe can-raw vcan"), "{}", c.fix);
    assert!(c.fix.contains("linux-modules"), "{}", c.fix);
    assert!(checks[1..].iter().all(|c| c.status == Status::Skip));
}

fn machine_facts() -> MachineFacts {
    MachineFacts {
        rtprio: Ok(Some(0)),
        memlock: Ok(Some(8192 * 1024)),
        cap_eff: Some(0),
        vm_size_kib: Some(60_000),
        sys_kernel_realtime: None,
        kernel_version: Some("#1 SMP PREEMPT_DYNAMIC Debian 6.1.119-1".into()),
        isolated: Some(String::new()),
        nohz_full: None,
        governor_cpu: 3,
        governor: Some("schedutil".into()),
        clocksource: Some("hpet".into()),
        available_clocksource: Some("tsc hpet acpi_pm".into()),
        rt_runtime_us: Some(950_000),
        rt_period_us: Some(1_000_000),
    }
}

#[test]
fn an_unprivileged_user_on_a_stock_kernel_gets_each_fix() {
    let rt = hilgate_config::RealtimeConfig {
        cpu: Some(3),
        ..Default::default()
    };
    let checks = machine::check(&rt, &machine_facts());
    let c = find(&checks, "rt priority");
    assert_eq!(c.status, Status::Fail);
    assert!(c.detail.contains("RLIMIT_RTPRIO is 0"), "{}", c.detail);
    assert!(c.fix.contains("LimitRTPRIO=99"), "{}", c.fix);
    let c = find(&checks, "memlock");
    assert_eq!(c.status, Status::Fail);
    assert!(c.fix.contains("LimitMEMLOCK=infinity"), "{}", c.fix);
    let c = find(&checks, "preempt-rt kernel");
    assert_eq!(c.status, Status::Warn);
    assert!(c.fix.contains("linux-image-rt-amd64"), "{}", c.fix);
    let c = find(&checks, "rt cpu isolated");
    assert_eq!(c.status, Status::Warn);
    assert!(c.fix.contains("isolcpus=3 nohz_full=3"), "{}", c.fix);
    let c = find(&checks, "cpu governor");
    assert_eq!(c.status, Status::Warn);
    assert_eq!(
        c.fix,
        "echo performance > /sys/devices/system/cpu/cpu3/cpufreq/scaling_governor"
    );
    let c = find(&checks, "clock source");
    assert_eq!(c.status, Status::Warn);
    assert!(c.fix.starts_with("echo tsc >"), "{}", c.fix);
    assert_eq!(find(&checks, "rt throttling").status, Status::Pass);
}

#[test]
fn the_service_s_privileges_on_an_rt_kernel_with_an_isolated_core_pass() {
    let rt = hilgate_config::RealtimeConfig {
        cpu: Some(3),
        ..Default::default()
    };
    let mut f = machine_facts();
    f.cap_eff = Some((1 << machine::CAP_SYS_NICE) | (1 << machine::CAP_IPC_LOCK));
    f.sys_kernel_realtime = Some("1".into());
    f.kernel_version = Some("#1 SMP PREEMPT_RT Debian 6.1.119-1".into());
    f.isolated = Some("2-3".into());
    f.nohz_full = Some("2-3".into());
    f.governor = Some("performance".into());
    f.clocksource = Some("tsc".into());
    for c in machine::check(&rt, &f) {
        assert_eq!(c.status, Status::Pass, "{c:?}");
    }
    // Limits instead of capabilities do as well.
    f.cap_eff = Some(0);
    f.rtprio = Ok(Some(99));
    f.memlock = Ok(None);
    let checks = machine::check(&rt, &f);
    assert_eq!(find(&checks, "rt priority").status, Status::Pass);
    assert_eq!(find(&checks, "memlock").status, Status::Pass);
}

#[test]
fn limits_and_cpu_lists_parse_as_the_kernel_writes_them() {
    let limits = "Limit                     Soft Limit           Hard Limit           Units     \n\
                  Max locked memory         8388608              8388608              bytes     \n\
                  Max realtime priority     0                    0                              \n\
                  Max realtime timeout      unlimited            unlimited            us        \n";
    assert_eq!(
        machine::limit(limits, "Max locked memory"),
        Ok(Some(8_388_608))
    );
    assert_eq!(machine::limit(limits, "Max realtime priority"), Ok(Some(0)));
    assert_eq!(machine::limit(limits, "Max realtime timeout"), Ok(None));
    assert!(machine::limit(limits, "Max nice priority").is_err());
    assert!(machine::cpu_in_list("0-1,3", 3));
    assert!(machine::cpu_in_list("0-1,3", 1));
    assert!(!machine::cpu_in_list("0-1,3", 2));
    assert!(!machine::cpu_in_list("", 0));
}

#[test]
fn on_this_host_every_bus_fails_for_want_of_can_and_the_exit_status_is_1() {
    if std::path::Path::new("/proc/net/can").exists() {
        eprintln!("this host has CAN: the no-CAN case is covered by the recorded answers");
        return;
    }
    let out = Command::new(BIN)
        .args(["doctor", "--json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let obj = v.as_object().unwrap();
    assert_eq!(obj.len(), 1);
    let checks = v["checks"].as_array().unwrap();
    assert!(checks.len() >= 15, "{checks:#?}");
    for c in checks {
        let o = c.as_object().unwrap();
        assert_eq!(o.len(), 4, "{c}");
        for k in ["name", "detail", "fix"] {
            assert!(o[k].is_string(), "{c}");
        }
        assert!(
            ["pass", "warn", "fail", "skip"].contains(&o["status"].as_str().unwrap()),
            "{c}"
        );
    }
    let exists = checks.iter().find(|c| c["name"] == "can0 exists").unwrap();
    assert_eq!(exists["status"], "fail");
    assert!(
        exists["detail"]
            .as_str()
            .unwrap()
            .contains("no CAN support in this kernel")
    );
    assert!(
        exists["fix"]
            .as_str()
            .unwrap()
            .starts_with("modprobe can-raw vcan")
    );
    // The text form says the same, the error line names the count.
    let out = Command::new(BIN).args(["doctor"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.starts_with("fail  can0 exists: no CAN support"),
        "{text}"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("check(s) failed"));
    // Two buses given for a one-bus configuration, or an unreadable file: bad input.
    let out = Command::new(BIN)
        .args(["doctor", "--bus", "can0", "--bus", "can1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = Command::new(BIN)
        .args(["doctor", "--config", "/nonexistent/hilgate.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}
