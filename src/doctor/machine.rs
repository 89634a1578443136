//! The host: real-time privileges and memory locking for the gateway's thread, the kernel's
//! preemption model, isolation, frequency governor and clock source of the real-time core,
//! RT throttling ([`MachineFacts`], gathered by [`gather`] from /proc and /sys; the checks
//! are a pure function of them, [`check`]). What each means: docs/realtime.md and
//! docs/deploy.md.

use hilgate_config::RealtimeConfig;
use serde::{Deserialize, Serialize};

use super::report::Check;

/// CAP_IPC_LOCK's bit in CapEff (`<linux/capability.h>`).
pub const CAP_IPC_LOCK: u32 = 14;
/// CAP_SYS_NICE's bit in CapEff.
pub const CAP_SYS_NICE: u32 = 23;

/// A resource limit: `None` is unlimited.
pub type Limit = Option<u64>;

/// Everything the machine checks look at.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MachineFacts {
    /// Soft RLIMIT_RTPRIO (`Max realtime priority` of /proc/self/limits); `Err` unreadable.
    pub rtprio: Result<Limit, String>,
    /// Soft RLIMIT_MEMLOCK in bytes.
    pub memlock: Result<Limit, String>,
    /// CapEff of /proc/self/status.
    pub cap_eff: Option<u64>,
    /// VmSize of /proc/self/status (KiB): what mlockall(MCL_CURRENT) locks, about.
    pub vm_size_kib: Option<u64>,
    /// /sys/kernel/realtime (`1` on PREEMPT_RT).
    pub sys_kernel_realtime: Option<String>,
    /// /proc/sys/kernel/version (what `uname -v` prints).
    pub kernel_version: Option<String>,
    /// /sys/devices/system/cpu/isolated and nohz_full (CPU lists).
    pub isolated: Option<String>,
    pub nohz_full: Option<String>,
    /// The CPU the governor was read for, and its scaling_governor.
    pub governor_cpu: usize,
    pub governor: Option<String>,
    /// current_clocksource and available_clocksource.
    pub clocksource: Option<String>,
    pub available_clocksource: Option<String>,
    /// /proc/sys/kernel/sched_rt_runtime_us and sched_rt_period_us.
    pub rt_runtime_us: Option<i64>,
    pub rt_period_us: Option<i64>,
}

fn read(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
}

/// Gathers the facts, the governor of `cpu` (cpu0 without one).
#[must_use]
pub fn gather(cpu: Option<usize>) -> MachineFacts {
    let limits = std::fs::read_to_string("/proc/self/limits").map_err(|e| e.to_string());
    let status = read("/proc/self/status").unwrap_or_default();
    let governor_cpu = cpu.unwrap_or(0);
    MachineFacts {
        rtprio: limits
            .as_deref()
            .map_err(Clone::clone)
            .and_then(|l| limit(l, "Max realtime priority")),
        memlock: limits
            .as_deref()
            .map_err(Clone::clone)
            .and_then(|l| limit(l, "Max locked memory")),
        cap_eff: status_field(&status, "CapEff").and_then(|v| u64::from_str_radix(&v, 16).ok()),
        vm_size_kib: status_field(&status, "VmSize")
            .and_then(|v| v.split_whitespace().next().and_then(|n| n.parse().ok())),
        sys_kernel_realtime: read("/sys/kernel/realtime"),
        kernel_version: read("/proc/sys/kernel/version"),
        isolated: read("/sys/devices/system/cpu/isolated"),
        nohz_full: read("/sys/devices/system/cpu/nohz_full"),
        governor_cpu,
        governor: read(&format!(
            "/sys/devices/system/cpu/cpu{governor_cpu}/cpufreq/scaling_governor"
        )),
        clocksource: read("/sys/devices/system/clocksource/clocksource0/current_clocksource"),
        available_clocksource: read(
            "/sys/devices/system/clocksource/clocksource0/available_clocksource",
        ),
        rt_runtime_us: read("/proc/sys/kernel/sched_rt_runtime_us").and_then(|v| v.parse().ok()),
        rt_period_us: read("/proc/sys/kernel/sched_rt_period_us").and_then(|v| v.parse().ok()),
    }
}

/// The soft limit of row `row` of /proc/self/limits (`unlimited`: `None`).
///
/// # Errors
/// The row is missing or unreadable.
pub fn limit(limits: &str, row: &str) -> Result<Limit, String> {
    let line = limits
        .lines()
        .find(|l| l.starts_with(row))
        .ok_or_else(|| format!("no `{row}` in /proc/self/limits"))?;
    let soft = line[row.len()..]
        .split_whitespace()
        .next()
        .ok_or_else(|| format!("`{row}` has no value"))?;
    if soft == "unlimited" {
        return Ok(None);
    }
    soft.parse()
        .map(Some)
        .map_err(|_| format!("`{row}`: `{soft}` is not a number"))
}

fn status_field(status: &str, key: &str) -> Option<String> {
    status
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))
        .map(|v| v.trim().to_string())
}

/// Whether CPU `cpu` is in the kernel CPU list `list` (`0-3,5`).
#[must_use]
pub fn cpu_in_list(list: &str, cpu: usize) -> bool {
    list.split(',')
        .filter(|p| !p.trim().is_empty())
        .any(|part| {
            let part = part.trim();
            match part.split_once('-') {
                Some((a, b)) => match (a.parse::<usize>(), b.parse::<usize>()) {
                    (Ok(a), Ok(b)) => (a..=b).contains(&cpu),
                    _ => false,
                },
                None => part.parse::<usize>() == Ok(cpu),
            }
        })
}

fn has_cap(facts: &MachineFacts, bit: u32) -> bool {
    facts.cap_eff.is_some_and(|c| c & (1u64 << bit) != 0)
}

/// The machine checks for the `[realtime]` set-up `rt`, in order: real-time priority,
/// memory locking, PREEMPT_RT, the core's isolation, its governor, the clock source, RT
/// throttling.
#[must_use]
pub fn check(rt: &RealtimeConfig, facts: &MachineFacts) -> Vec<Check> {
    let unit = "deploy/hilgate.service";
    let mut out = Vec::new();
    // Real-time priority.
    let name = "rt priority";
    out.push(if rt.priority == 0 {
        Check::skip(
            name,
            "[realtime] priority = 0: the gateway's thread stays SCHED_OTHER",
            "",
        )
    } else if has_cap(facts, CAP_SYS_NICE) {
        Check::pass(
            name,
            format!(
                "CAP_SYS_NICE: SCHED_FIFO {} is allowed",
                rt.priority
            ),
        )
    } else {
        match &facts.rtprio {
            Ok(None) => Check::pass(name, "RLIMIT_RTPRIO unlimited"),
            Ok(Some(l)) if *l >= u64::from(rt.priority) => Check::pass(
                name,
                format!("RLIMIT_RTPRIO {l} allows SCHED_FIFO {}", rt.priority),
            ),
            Ok(Some(l)) => Check::fail(
                name,
                format!(
                    "RLIMIT_RTPRIO is {l} and no CAP_SYS_NICE: SCHED_FIFO {} ([realtime] priority) \
                     will be refused",
                    rt.priority
                ),
                format!(
                    "run as the service ({unit}: LimitRTPRIO=99, AmbientCapabilities=CAP_SYS_NICE), \
                     or add `hilgate - rtprio 99` to /etc/security/limits.d/hilgate.conf and log in again"
                ),
            ),
            Err(why) => Check::skip(name, format!("RLIMIT_RTPRIO unreadable: {why}"), ""),
        }
    });
    // Memory locking.
    let name = "memlock";
    let need_kib = facts.vm_size_kib.unwrap_or(0)
        + u64::from(rt.prefault_heap_kib)
        + u64::from(rt.prefault_stack_kib);
    out.push(if !rt.mlockall {
        Check::skip(name, "[realtime] mlockall = false", "")
    } else if has_cap(facts, CAP_IPC_LOCK) {
        Check::pass(name, "CAP_IPC_LOCK: mlockall is not limited")
    } else {
        match &facts.memlock {
            Ok(None) => Check::pass(name, "RLIMIT_MEMLOCK unlimited"),
            Ok(Some(bytes)) if bytes / 1024 >= need_kib.saturating_mul(4) => Check::pass(
                name,
                format!(
                    "RLIMIT_MEMLOCK {} KiB, over four times the {need_kib} KiB mapped now",
                    bytes / 1024
                ),
            ),
            Ok(Some(bytes)) => Check::fail(
                name,
                format!(
                    "RLIMIT_MEMLOCK is {} KiB and no CAP_IPC_LOCK: mlockall(MCL_CURRENT | \
                     MCL_FUTURE) locks every mapping (about {need_kib} KiB now, with the prefaults, \
                     and the run's log buffers later) and will be refused",
                    bytes / 1024
                ),
                format!(
                    "run as the service ({unit}: LimitMEMLOCK=infinity, AmbientCapabilities=CAP_IPC_LOCK), \
                     or add `hilgate - memlock unlimited` to /etc/security/limits.d/hilgate.conf"
                ),
            ),
            Err(why) => Check::skip(name, format!("RLIMIT_MEMLOCK unreadable: {why}"), ""),
        }
    });
    // PREEMPT_RT.
    let name = "preempt-rt kernel";
    let version = facts.kernel_version.as_deref().unwrap_or("");
    out.push(
        if facts.sys_kernel_realtime.as_deref() == Some("1") || version.contains("PREEMPT_RT") {
            Check::pass(name, format!("PREEMPT_RT ({version})"))
        } else {
            Check::warn(
                name,
                format!(
                    "not a PREEMPT_RT kernel (`uname -v`: {version}): wake-up latencies of \
                     milliseconds are possible under load"
                ),
                "apt install linux-image-rt-amd64 && reboot",
            )
        },
    );
    // Isolation of the real-time core.
    let name = "rt cpu isolated";
    out.push(match rt.cpu {
        None => Check::warn(
            name,
            "[realtime] cpu is not set: the gateway's thread is not pinned",
            "set `cpu = N` in [realtime] (an isolated core), or pass --rt-cpu N",
        ),
        Some(cpu) => {
            let isolated = facts
                .isolated
                .as_deref()
                .is_some_and(|l| cpu_in_list(l, cpu));
            let nohz = facts
                .nohz_full
                .as_deref()
                .is_some_and(|l| cpu_in_list(l, cpu));
            let fix = format!(
                "add `isolcpus={cpu} nohz_full={cpu} rcu_nocbs={cpu}` to GRUB_CMDLINE_LINUX in \
                 /etc/default/grub, then update-grub && reboot"
            );
            match (isolated, nohz) {
                (true, true) => Check::pass(name, format!("cpu {cpu} in isolcpus and nohz_full")),
                (true, false) => Check::warn(
                    name,
                    format!(
                        "cpu {cpu} is isolated but not nohz_full: the tick still interrupts it"
                    ),
                    fix,
                ),
                (false, _) => Check::warn(
                    name,
                    format!(
                        "cpu {cpu} ([realtime] cpu) is not isolated (isolated: `{}`): other tasks \
                         share it",
                        facts.isolated.as_deref().unwrap_or("")
                    ),
                    fix,
                ),
            }
        }
    });
    // Frequency governor.
    let name = "cpu governor";
    let cpu = facts.governor_cpu;
    out.push(match facts.governor.as_deref() {
        None => Check::skip(
            name,
            format!(
                "cpu {cpu} has no cpufreq (/sys/devices/system/cpu/cpu{cpu}/cpufreq absent: a VM, \
                 or the firmware controls the frequency)"
            ),
            "",
        ),
        Some("performance") => Check::pass(name, format!("cpu {cpu}: performance")),
        Some(g) => Check::warn(
            name,
            format!("cpu {cpu}: {g}: frequency changes add wake-up latency"),
            format!("echo performance > /sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_governor"),
        ),
    });
    // Clock source.
    let name = "clock source";
    out.push(match facts.clocksource.as_deref() {
        Some("tsc") => Check::pass(name, "tsc"),
        Some(other) => {
            let tsc = facts
                .available_clocksource
                .as_deref()
                .is_some_and(|a| a.split_whitespace().any(|s| s == "tsc"));
            Check::warn(
                name,
                format!("{other}: reading the clock is slower than with tsc"),
                if tsc {
                    "echo tsc > /sys/devices/system/clocksource/clocksource0/current_clocksource"
                } else {
                    "add `tsc=reliable` to the kernel command line if the TSC is invariant \
                     (grep constant_tsc /proc/cpuinfo)"
                },
            )
        }
        None => Check::skip(name, "current_clocksource unreadable", ""),
    });
    // RT throttling.
    let name = "rt throttling";
    out.push(match (facts.rt_runtime_us, facts.rt_period_us) {
        (Some(-1), _) => Check::warn(
            name,
            "sched_rt_runtime_us = -1: a runaway real-time thread can hang its core",
            "sysctl -w kernel.sched_rt_runtime_us=950000",
        ),
        (Some(r), Some(p)) if p > 0 && r * 100 >= p * 90 => Check::pass(
            name,
            format!(
                "{r} of {p} us: real-time threads get {:.0} % of each period (the gateway sleeps \
                 between cycles)",
                100.0 * r as f64 / p as f64
            ),
        ),
        (Some(r), Some(p)) => Check::warn(
            name,
            format!("{r} of {p} us: real-time threads are throttled below 90 % of each period"),
            "sysctl -w kernel.sched_rt_runtime_us=950000",
        ),
        _ => Check::skip(name, "sched_rt_runtime_us unreadable", ""),
    });
    out
}
