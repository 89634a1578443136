//! The real-time thread's set-up and its sleep primitive (docs/realtime.md).
//!
//! [`apply`] puts the calling thread in the state `[realtime]` asks for, in this order:
//! SIGINT and SIGTERM blocked on it (the kernel delivers them to another thread, where the
//! supervisor's handler runs: never a signal handler inside the cycle),
//! `mlockall(MCL_CURRENT | MCL_FUTURE)`, CPU affinity (`sched_setaffinity` on this thread),
//! SCHED_FIFO at the priority (`pthread_setschedparam` through `thread-priority`), then the
//! stack and heap prefaults. It never fails: what the OS refused is a [`Grant::Refused`] with
//! its errno and how to grant it, in the [`RtReport`], which the run summary carries and
//! [`RtReport::warn_refused`] turns into warnings (off the cycle). The MCAP metadata, written before
//! this thread exists, has only what was asked (`realtime_asked`).
//!
//! This lives in `harness` beside the real-time shell because it is that shell's process
//! policy (scheduling, memory), not a bus concern: `canbus` keeps the clock, this module keeps
//! how the thread that reads it sleeps.
//!
//! [`AbsoluteSleep`] sleeps to absolute `CLOCK_MONOTONIC` deadlines with
//! `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, on the same clock (and epoch) as
//! [`canbus::MonotonicClock`]: the real-time loop's sleep while SYNC runs;
//! `hilgate bench latency` measures it and the loop's bus wait before SYNC runs.

use std::time::Duration as StdDuration;

use canbus::MonotonicClock;
use canopen::Instant;
use hilgate_config::RealtimeConfig;
use nix::errno::Errno;
use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};
use serde::Serialize;

/// What the real-time thread asks for: `[realtime]` after the CLI overrides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct RtRequest {
    /// SCHED_FIFO 1..=99; 0: SCHED_OTHER (nothing asked).
    pub priority: u8,
    /// Pin to this CPU.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub mlockall: bool,
    /// Stack touched before the loop (KiB).
    pub prefault_stack_kib: u32,
    /// Heap allocated, touched and freed before the loop (KiB).
    pub prefault_heap_kib: u32,
}

impl From<&RealtimeConfig> for RtRequest {
    fn from(c: &RealtimeConfig) -> Self {
        Self {
            priority: c.priority,
            cpu: c.cpu,
            mlockall: c.mlockall,
            prefault_stack_kib: c.prefault_stack_kib,
            prefault_heap_kib: c.prefault_heap_kib,
        }
    }
}

impl RtRequest {
    /// What the in-process simulator's thread asks for (`[realtime] simulator_priority`,
    /// `simulator_cpu`): its scheduling and placement only (mlockall is the process's, and
    /// the gateway's thread asks for it).
    #[must_use]
    pub fn simulator(c: &RealtimeConfig) -> Self {
        Self {
            priority: c.simulator_priority,
            cpu: c.simulator_cpu,
            mlockall: false,
            prefault_stack_kib: 0,
            prefault_heap_kib: 0,
        }
    }

    /// The stack the thread needs for the prefault plus its own work (bytes): std's default
    /// 2 MiB, or the prefault and 1 MiB more.
    #[must_use]
    pub fn stack_size(&self) -> usize {
        (self.prefault_stack_kib as usize * 1024 + (1 << 20)).max(2 << 20)
    }
}

/// What became of one item asked for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Grant {
    /// Not asked for (priority 0, no CPU, mlockall off).
    NotAsked,
    /// In force on the thread.
    Granted,
    /// The OS refused: its errno, and what grants it.
    Refused {
        errno: i32,
        how_to_grant: &'static str,
    },
}

/// One item of the set-up: what was asked, and what became of it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RtItem<T> {
    pub asked: Option<T>,
    #[serde(flatten)]
    pub grant: Grant,
}

impl<T: Copy> RtItem<T> {
    /// The value in force: the asked one when granted.
    pub fn granted(&self) -> Option<T> {
        match self.grant {
            Grant::Granted => self.asked,
            _ => None,
        }
    }
}

/// What the real-time thread asked for and was granted.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RtReport {
    /// SCHED_FIFO priority.
    pub priority: RtItem<u8>,
    /// CPU affinity.
    pub cpu: RtItem<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub mlockall: RtItem<bool>,
    /// Stack touched before the loop (KiB; always done when asked).
    pub prefault_stack_kib: u32,
    /// Heap allocated, touched and freed before the loop (KiB; always done when asked).
    pub prefault_heap_kib: u32,
}

/// How to grant SCHED_FIFO (EPERM).
pub const GRANT_PRIORITY: &str = "run as root, or `setcap cap_sys_nice,cap_ipc_lock+ep $(command -v hilgate)`, \
or raise the limit: `ulimit -r 99`, an /etc/security/limits.d/hilgate.conf line `@hilgate - rtprio 99`, \
or in the systemd unit `LimitRTPRIO=99` (or `AmbientCapabilities=CAP_SYS_NICE`)";
/// How to grant mlockall (EPERM, ENOMEM).
pub const GRANT_MLOCKALL: &str = "run as root, or `setcap cap_sys_nice,cap_ipc_lock+ep $(command -v hilgate)`, \
or raise the limit: `ulimit -l unlimited`, an /etc/security/limits.d/hilgate.conf line `@hilgate - memlock unlimited`, \
or in the systemd unit `LimitMEMLOCK=infinity` (or `AmbientCapabilities=CAP_IPC_LOCK`)";
/// How to grant a CPU (EINVAL: not online or not in the allowed set).
pub const GRANT_CPU: &str = "name an online CPU the process may use (`nproc`, `taskset -pc $$`); \
in the systemd unit `CPUAffinity=` must include it (and a cgroup cpuset must allow it)";

impl RtReport {
    /// True when every item asked for was granted (`--require-rt`).
    #[must_use]
    pub fn all_granted(&self) -> bool {
        ![&self.priority.grant, &self.cpu.grant, &self.mlockall.grant]
            .into_iter()
            .any(|g| matches!(g, Grant::Refused { .. }))
    }

    /// Each refused item: what was asked, the errno, how to grant it.
    fn refusals(&self) -> Vec<(String, Errno, &'static str)> {
        let mut out = Vec::new();
        let mut item = |what: String, grant: &Grant| {
            if let Grant::Refused {
                errno,
                how_to_grant,
            } = grant
            {
                out.push((what, Errno::from_raw(*errno), *how_to_grant));
            }
        };
        if let Some(p) = self.priority.asked {
            item(format!("SCHED_FIFO priority {p}"), &self.priority.grant);
        }
        if let Some(c) = self.cpu.asked {
            item(format!("pinning to CPU {c}"), &self.cpu.grant);
        }
        item("mlockall".to_string(), &self.mlockall.grant);
        out
    }

    /// One warning per refused item, each saying how to grant it.
    #[must_use]
    pub fn warnings(&self) -> Vec<String> {
        self.refusals()
            .into_iter()
            .map(|(what, errno, how)| format!("{what} refused ({errno}): {how}"))
            .collect()
    }

    /// One `tracing` warning per refused item (`thread`, the errno, how to grant it). Called
    /// off the real-time path: by the thread itself before its loop starts, or by the thread
    /// that streams its output.
    pub fn warn_refused(&self, thread: &str) {
        for (what, errno, how) in self.refusals() {
            tracing::warn!(thread, errno = %errno, grant = how, "{what} refused");
        }
    }

    /// The summary.txt line.
    #[must_use]
    pub fn render_line(&self) -> String {
        fn item<T: std::fmt::Display>(name: &str, i: &RtItem<T>) -> String {
            match (&i.asked, &i.grant) {
                (None, _) | (_, Grant::NotAsked) => format!("{name} not asked"),
                (Some(v), Grant::Granted) => format!("{name} {v} granted"),
                (Some(v), Grant::Refused { errno, .. }) => {
                    format!("{name} {v} REFUSED ({})", Errno::from_raw(*errno))
                }
            }
        }
        let mlock = match &self.mlockall.grant {
            Grant::NotAsked => "mlockall not asked".to_string(),
            Grant::Granted => "mlockall granted".to_string(),
            Grant::Refused { errno, .. } => {
                format!("mlockall REFUSED ({})", Errno::from_raw(*errno))
            }
        };
        format!(
            "real time: {}, {}, {mlock}, prefaulted {} KiB stack and {} KiB heap",
            item("SCHED_FIFO", &self.priority),
            item("CPU", &self.cpu),
            self.prefault_stack_kib,
            self.prefault_heap_kib
        )
    }
}

/// Blocks SIGINT and SIGTERM on the calling thread. Cannot fail with these two valid signals
/// (`pthread_sigmask` fails only for an invalid `how`).
fn block_stop_signals() {
    use nix::sys::signal::{SigSet, Signal};
    let mut set = SigSet::empty();
    set.add(Signal::SIGINT);
    set.add(Signal::SIGTERM);
    let _ = set.thread_block();
}

/// Applies `req` to the calling thread (see the module docs for the order).
pub fn apply(req: &RtRequest) -> RtReport {
    block_stop_signals();
    let mlockall = if req.mlockall {
        use nix::sys::mman::{MlockAllFlags, mlockall};
        RtItem {
            asked: Some(true),
            grant: refused_or_granted(
                mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE),
                GRANT_MLOCKALL,
            ),
        }
    } else {
        RtItem {
            asked: None,
            grant: Grant::NotAsked,
        }
    };
    let cpu = RtItem {
        asked: req.cpu,
        grant: match req.cpu {
            None => Grant::NotAsked,
            Some(c) => refused_or_granted(pin(c), GRANT_CPU),
        },
    };
    let priority = RtItem {
        asked: (req.priority > 0).then_some(req.priority),
        grant: if req.priority == 0 {
            Grant::NotAsked
        } else {
            set_fifo(req.priority)
        },
    };
    prefault_stack(req.prefault_stack_kib);
    prefault_heap(req.prefault_heap_kib);
    RtReport {
        priority,
        cpu,
        mlockall,
        prefault_stack_kib: req.prefault_stack_kib,
        prefault_heap_kib: req.prefault_heap_kib,
    }
}

fn refused_or_granted(r: nix::Result<()>, how_to_grant: &'static str) -> Grant {
    match r {
        Ok(()) => Grant::Granted,
        Err(e) => Grant::Refused {
            errno: e as i32,
            how_to_grant,
        },
    }
}

fn pin(cpu: usize) -> nix::Result<()> {
    let mut set = nix::sched::CpuSet::new();
    set.set(cpu)?;
    // Pid 0: the calling thread (sched_setaffinity(2) takes a thread id).
    nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set)
}

fn set_fifo(priority: u8) -> Grant {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let Ok(value) = ThreadPriorityValue::try_from(priority) else {
        return Grant::Refused {
            errno: Errno::EINVAL as i32,
            how_to_grant: "give a priority 1..=99",
        };
    };
    match set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    ) {
        Ok(()) => Grant::Granted,
        Err(thread_priority::Error::OS(errno)) => Grant::Refused {
            errno,
            how_to_grant: GRANT_PRIORITY,
        },
        Err(_) => Grant::Refused {
            errno: Errno::EINVAL as i32,
            how_to_grant: "give a priority 1..=99",
        },
    }
}

/// Touches `kib` KiB of this thread's stack, 16 KiB per frame, so the pages are mapped (and,
/// after mlockall, locked) before the loop needs them.
fn prefault_stack(kib: u32) {
    const CHUNK: usize = 16 * 1024;
    #[inline(never)]
    fn touch(left: usize) -> u8 {
        let mut buf = [0u8; CHUNK];
        for i in (0..CHUNK).step_by(4096) {
            buf[i] = 1;
        }
        let buf = std::hint::black_box(buf);
        if left <= CHUNK {
            buf[0]
        } else {
            buf[CHUNK - 1].wrapping_add(touch(left - CHUNK))
        }
    }
    if kib > 0 {
        std::hint::black_box(touch(kib as usize * 1024));
    }
}

/// Allocates `kib` KiB, writes every page, frees it, twice. On glibc the first block is above
/// the mmap threshold (128 KiB) and comes from mmap; freeing it raises the thresholds
/// (mmap to that size, trim to twice it, up to 32 MiB), so the second block comes from the
/// thread's arena and stays mapped after its free. Other allocators may return it at once:
/// the prefault then only warms what they keep. Nothing here is checked afterwards.
fn prefault_heap(kib: u32) {
    if kib == 0 {
        return;
    }
    for _ in 0..2 {
        let mut v = vec![0u8; kib as usize * 1024];
        for i in (0..v.len()).step_by(4096) {
            v[i] = 1;
        }
        std::hint::black_box(&v);
    }
}

/// Absolute-deadline sleeps on `CLOCK_MONOTONIC`, in the epoch of a [`MonotonicClock`].
#[derive(Debug, Clone, Copy)]
pub struct AbsoluteSleep {
    clock: MonotonicClock,
    /// `CLOCK_MONOTONIC` at the clock's epoch (ns).
    epoch_ns: i128,
}

impl AbsoluteSleep {
    /// Maps `clock`'s epoch to raw `CLOCK_MONOTONIC` (std's `Instant` reads the same clock:
    /// the two reads back to back differ by well under a microsecond).
    pub fn new(clock: MonotonicClock) -> nix::Result<Self> {
        let raw = clock_gettime(ClockId::CLOCK_MONOTONIC)?;
        let since = std::time::Instant::now().saturating_duration_since(clock.epoch());
        let raw_ns = i128::from(raw.tv_sec()) * 1_000_000_000 + i128::from(raw.tv_nsec());
        Ok(Self {
            clock,
            epoch_ns: raw_ns - since.as_nanos() as i128,
        })
    }

    /// The clock the deadlines count on.
    pub fn clock(&self) -> MonotonicClock {
        self.clock
    }

    /// Sleeps until `deadline` (the clock's epoch plus `deadline`) with
    /// `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`; a signal (EINTR) sleeps again to the
    /// same deadline. Returns how late it woke: now minus the deadline, zero if not late.
    pub fn sleep_until(&self, deadline: std::time::Instant) -> nix::Result<StdDuration> {
        let d = deadline.saturating_duration_since(self.clock.epoch());
        let ns = self.epoch_ns + d.as_nanos() as i128;
        let ts = TimeSpec::new((ns / 1_000_000_000) as _, (ns % 1_000_000_000) as _);
        loop {
            match clock_nanosleep(
                ClockId::CLOCK_MONOTONIC,
                ClockNanosleepFlags::TIMER_ABSTIME,
                &ts,
            ) {
                Ok(_) => break,
                Err(Errno::EINTR) => continue,
                Err(e) => return Err(e),
            }
        }
        Ok(std::time::Instant::now().saturating_duration_since(deadline))
    }

    /// [`sleep_until`](Self::sleep_until) for a core instant.
    pub fn sleep_until_instant(&self, deadline: Instant) -> nix::Result<StdDuration> {
        self.sleep_until(self.clock.to_std(deadline))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(priority: Grant, cpu: Grant) -> RtReport {
        RtReport {
            priority: RtItem {
                asked: Some(80),
                grant: priority,
            },
            cpu: RtItem {
                asked: Some(7),
                grant: cpu,
            },
            mlockall: RtItem {
                asked: Some(true),
                grant: Grant::Granted,
            },
            prefault_stack_kib: 512,
            prefault_heap_kib: 4096,
        }
    }

    #[test]
    fn an_rt_thread_takes_no_stop_signal() {
        use nix::sys::signal::{SigSet, Signal};
        let blocked = std::thread::spawn(|| {
            let _ = apply(&RtRequest {
                priority: 0,
                cpu: None,
                mlockall: false,
                prefault_stack_kib: 0,
                prefault_heap_kib: 0,
            });
            let mask = SigSet::thread_get_mask().unwrap();
            (
                mask.contains(Signal::SIGINT),
                mask.contains(Signal::SIGTERM),
            )
        })
        .join()
        .unwrap();
        assert_eq!(blocked, (true, true));
    }

    #[test]
    fn a_refused_item_warns_with_its_errno_and_how_to_grant_it() {
        let r = report(
            Grant::Refused {
                errno: Errno::EPERM as i32,
                how_to_grant: GRANT_PRIORITY,
            },
            Grant::Granted,
        );
        assert!(!r.all_granted());
        let w = r.warnings();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("SCHED_FIFO priority 80 refused (EPERM"),
            "{}",
            w[0]
        );
        for needle in [
            "setcap cap_sys_nice,cap_ipc_lock+ep",
            "ulimit -r 99",
            "LimitRTPRIO=99",
        ] {
            assert!(w[0].contains(needle), "{needle} in {}", w[0]);
        }
        assert_eq!(
            r.render_line(),
            "real time: SCHED_FIFO 80 REFUSED (EPERM: Operation not permitted), CPU 7 granted, mlockall granted, \
             prefaulted 512 KiB stack and 4096 KiB heap"
        );
    }

    #[test]
    fn the_report_serializes_asked_and_status_per_item() {
        let r = report(Grant::Granted, Grant::NotAsked);
        assert!(r.all_granted());
        assert!(r.warnings().is_empty());
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(v["priority"]["asked"], 80);
        assert_eq!(v["priority"]["status"], "granted");
        assert_eq!(v["cpu"]["status"], "not_asked");
        assert_eq!(v["mlockall"]["asked"], true);
        let refused = report(
            Grant::Granted,
            Grant::Refused {
                errno: 22,
                how_to_grant: GRANT_CPU,
            },
        );
        let v = serde_json::to_value(&refused).unwrap();
        assert_eq!(v["cpu"]["status"], "refused");
        assert_eq!(v["cpu"]["errno"], 22);
        assert!(
            v["cpu"]["how_to_grant"]
                .as_str()
                .unwrap()
                .contains("CPUAffinity=")
        );
    }

    #[test]
    fn an_invalid_cpu_is_refused_with_einval_and_nothing_asked_is_not_asked() {
        let r = apply(&RtRequest {
            priority: 0,
            cpu: Some(4000),
            mlockall: false,
            prefault_stack_kib: 64,
            prefault_heap_kib: 256,
        });
        assert_eq!(
            r.cpu.grant,
            Grant::Refused {
                errno: Errno::EINVAL as i32,
                how_to_grant: GRANT_CPU
            }
        );
        assert_eq!(r.priority.grant, Grant::NotAsked);
        assert_eq!(r.mlockall.grant, Grant::NotAsked);
        assert!(r.warnings()[0].starts_with("pinning to CPU 4000 refused (EINVAL"));
    }

    #[test]
    fn an_absolute_sleep_wakes_at_or_after_its_deadline() {
        let s = AbsoluteSleep::new(MonotonicClock::new()).unwrap();
        let deadline = std::time::Instant::now() + StdDuration::from_millis(3);
        let late = s.sleep_until(deadline).unwrap();
        assert!(std::time::Instant::now() >= deadline);
        assert!(late < StdDuration::from_millis(500), "{late:?}");
    }
}
