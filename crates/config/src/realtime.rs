//! `[realtime]`: how the gateway's real-time thread is set up on a paced run (docs/realtime.md).
//! Lockstep runs have no real-time thread and ignore the section.

use serde::{Deserialize, Serialize};

use crate::validate::Checker;

/// The largest stack prefault (KiB); the RT thread's stack is made this much larger.
pub const MAX_PREFAULT_STACK_KIB: u32 = 65_536;
/// The largest heap prefault (KiB): glibc's largest dynamic mmap threshold is 32 MiB, above
/// which a freed block goes back to the OS at once (docs/realtime.md).
pub const MAX_PREFAULT_HEAP_KIB: u32 = 32_768;
/// The highest CPU index accepted (the kernel's default `CONFIG_NR_CPUS` bound).
pub const MAX_CPU: usize = 1023;

/// The real-time thread's scheduling, placement and memory.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    /// SCHED_FIFO priority 1..=99; 0 leaves the thread at SCHED_OTHER.
    #[serde(default = "default_priority")]
    pub priority: u8,
    /// Pin the thread to this CPU (0-based); absent: not pinned.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` before the loop.
    #[serde(default = "default_mlockall")]
    pub mlockall: bool,
    /// Stack touched before the loop (KiB); 0: none.
    #[serde(default = "default_prefault_stack_kib")]
    pub prefault_stack_kib: u32,
    /// Heap allocated, touched and freed before the loop (KiB); 0: none.
    #[serde(default = "default_prefault_heap_kib")]
    pub prefault_heap_kib: u32,
    /// The in-process simulator's thread on a paced in-process run (`hilgate run
    /// --realtime`): SCHED_FIFO priority 1..=99 below the gateway's, 0: SCHED_OTHER. It
    /// answers every SYNC within the cycle, so it must not wait behind ordinary threads (the
    /// log writer, a build); it sleeps between frames, so the gateway's thread still preempts
    /// it. Ignored with `--bus` (no simulator in the process).
    #[serde(default = "default_simulator_priority")]
    pub simulator_priority: u8,
    /// Pin the simulator's thread to this CPU; absent: not pinned.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simulator_cpu: Option<usize>,
}

fn default_priority() -> u8 {
    80
}
fn default_mlockall() -> bool {
    true
}
fn default_simulator_priority() -> u8 {
    70
}
fn default_prefault_stack_kib() -> u32 {
    512
}
fn default_prefault_heap_kib() -> u32 {
    4096
}

/// The values of `config/default.toml`, also used when a file has no `[realtime]`.
impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            priority: default_priority(),
            cpu: None,
            mlockall: default_mlockall(),
            prefault_stack_kib: default_prefault_stack_kib(),
            prefault_heap_kib: default_prefault_heap_kib(),
            simulator_priority: default_simulator_priority(),
            simulator_cpu: None,
        }
    }
}

pub(crate) fn check_realtime(c: &mut Checker, r: &RealtimeConfig) {
    if r.priority > 99 {
        c.push(
            "realtime.priority",
            format!(
                "{} is outside the allowed range 0 ..= 99 (1..=99: SCHED_FIFO, 0: SCHED_OTHER)",
                r.priority
            ),
        );
    }
    if let Some(cpu) = r.cpu {
        c.int_range("realtime.cpu", cpu as u64, 0, MAX_CPU as u64);
    }
    if r.simulator_priority > 99 {
        c.push(
            "realtime.simulator_priority",
            format!(
                "{} is outside the allowed range 0 ..= 99 (1..=99: SCHED_FIFO, 0: SCHED_OTHER)",
                r.simulator_priority
            ),
        );
    } else if r.priority > 0 && r.simulator_priority >= r.priority {
        c.push(
            "realtime.simulator_priority",
            format!(
                "{} is not below realtime.priority {}: the gateway's thread must preempt the \
                 simulator's (set it lower, e.g. {})",
                r.simulator_priority,
                r.priority,
                r.priority.saturating_sub(10).max(1)
            ),
        );
    }
    if let Some(cpu) = r.simulator_cpu {
        c.int_range("realtime.simulator_cpu", cpu as u64, 0, MAX_CPU as u64);
    }
    c.int_range(
        "realtime.prefault_stack_kib",
        u64::from(r.prefault_stack_kib),
        0,
        u64::from(MAX_PREFAULT_STACK_KIB),
    );
    c.int_range(
        "realtime.prefault_heap_kib",
        u64::from(r.prefault_heap_kib),
        0,
        u64::from(MAX_PREFAULT_HEAP_KIB),
    );
}

#[cfg(test)]
mod tests {
    use crate::from_toml_str;

    fn with_realtime(section: &str) -> String {
        format!("{}\n[realtime]\n{section}\n", without_realtime())
    }

    fn without_realtime() -> String {
        let text = crate::DEFAULT_TOML;
        let start = text.find("[realtime]").expect("the default has [realtime]");
        let end = text[start + 1..]
            .find("\n[")
            .map_or(text.len(), |e| start + 1 + e);
        format!("{}{}", &text[..start], &text[end..])
    }

    #[test]
    fn a_config_without_realtime_gets_the_defaults() {
        let c = from_toml_str(&without_realtime(), "test").unwrap();
        assert_eq!(c.realtime, super::RealtimeConfig::default());
        let d = crate::load_default().unwrap();
        assert_eq!(d.realtime, super::RealtimeConfig::default());
    }

    #[test]
    fn out_of_range_realtime_keys_are_named_with_their_range() {
        let text = with_realtime(
            "priority = 120\ncpu = 5000\nprefault_stack_kib = 100000\nprefault_heap_kib = 40000",
        );
        let e = from_toml_str(&text, "test").unwrap_err();
        let msgs: Vec<String> = e.issues().iter().map(ToString::to_string).collect();
        assert_eq!(
            msgs,
            [
                "realtime.priority: 120 is outside the allowed range 0 ..= 99 (1..=99: SCHED_FIFO, 0: SCHED_OTHER)",
                "realtime.cpu: 5000 is outside the allowed range 0 ..= 1023",
                "realtime.prefault_stack_kib: 100000 is outside the allowed range 0 ..= 65536",
                "realtime.prefault_heap_kib: 40000 is outside the allowed range 0 ..= 32768",
            ]
        );
    }

    #[test]
    fn the_simulator_runs_below_the_gateway() {
        let e = from_toml_str(
            &with_realtime("priority = 80\nsimulator_priority = 80"),
            "test",
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("realtime.simulator_priority: 80 is not below"),
            "{e}"
        );
        let c = from_toml_str(
            &with_realtime("priority = 0\nsimulator_priority = 0"),
            "test",
        );
        assert!(c.is_ok(), "both SCHED_OTHER is allowed");
    }

    #[test]
    fn an_unknown_realtime_key_is_refused() {
        let e = from_toml_str(&with_realtime("priorty = 80"), "test").unwrap_err();
        assert!(e.to_string().contains("priorty"), "{e}");
    }
}
