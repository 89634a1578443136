//! Paced real time: the gateway on one dedicated thread that owns the bus.
//!
//! The thread (after ethercrab's examples) is named, raised to SCHED_FIFO when the process may
//! (root or CAP_SYS_NICE; otherwise it says so and runs at normal priority), optionally pinned
//! to a core. It sleeps until the gateway's next absolute deadline — each wait is computed from
//! the absolute [`Gateway::poll_timeout`], so waits never accumulate drift — wakes early for
//! frames, and in the cycle neither allocates, locks nor logs: every [`GatewayEvent`] goes out
//! through a wait-free single-producer queue ([`rtrb`]) to the non-real-time side, which logs,
//! writes the MCAP file and builds the summary. With [`run_traced`], every frame and every call
//! on the gateway go out the same way through a second queue ([`TraceProducer`]), so the log
//! holds every input of the run (`hilgate replay`). A full queue drops items and counts them;
//! it never blocks the cycle.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use canbus::{Bus, BusError};
use canopen::{Frame, Instant};

use super::lockstep::{Call, Direction, Ignore, Observer};
use crate::gateway::{CycleLaw, Gateway, GatewayEvent, Phase};

/// How the real-time thread is set up.
#[derive(Debug, Clone, Default)]
pub struct RtOptions {
    /// SCHED_FIFO priority 1..=99; `None` leaves the default scheduler.
    pub fifo_priority: Option<u8>,
    /// Pin the thread to this CPU.
    pub cpu: Option<usize>,
}

/// What became of the real-time thread's set-up wishes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtSetup {
    /// The SCHED_FIFO priority in force, or why not.
    pub fifo: Result<u8, FifoError>,
    /// Whether pinning to the requested CPU worked.
    pub pinned: Option<bool>,
}

/// Applies [`RtOptions`] to the calling thread.
pub fn apply(options: &RtOptions) -> RtSetup {
    let fifo = match options.fifo_priority {
        None => Err(FifoError::NotRequested),
        Some(p) => set_fifo(p),
    };
    let pinned = options.cpu.map(|cpu| {
        core_affinity::get_core_ids()
            .and_then(|ids| ids.into_iter().find(|c| c.id == cpu))
            .is_some_and(core_affinity::set_for_current)
    });
    RtSetup { fifo, pinned }
}

/// Why the real-time thread runs without SCHED_FIFO.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FifoError {
    /// [`RtOptions::fifo_priority`] was `None`.
    #[error("not requested")]
    NotRequested,
    /// The priority is outside what the platform accepts.
    #[error("priority {priority} is outside the range the platform accepts")]
    Priority { priority: u8 },
    /// The OS refused the policy (on Linux `error` is `OS(errno)`, EPERM without the right).
    #[error("SCHED_FIFO refused ({error:?}); run as root or grant CAP_SYS_NICE")]
    Refused { error: thread_priority::Error },
}

impl FifoError {
    /// The OS error code (errno on Linux) of a refusal.
    #[must_use]
    pub fn os_error(&self) -> Option<i32> {
        match self {
            FifoError::Refused {
                error: thread_priority::Error::OS(code),
            } => Some(*code),
            _ => None,
        }
    }
}

fn set_fifo(priority: u8) -> Result<u8, FifoError> {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let clamped = priority.clamp(1, 99);
    let value = ThreadPriorityValue::try_from(clamped)
        .map_err(|_| FifoError::Priority { priority: clamped })?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map(|()| priority)
    .map_err(|error| FifoError::Refused { error })
}

/// Counters the real-time loop shares with the other side.
#[derive(Debug, Default)]
pub struct RtCounters {
    /// Events dropped because the queue was full.
    pub dropped_events: AtomicU64,
    /// Worst lateness of a wake-up against its deadline (us).
    pub worst_wake_late_us: AtomicU64,
    /// Bus errors on send (each also reported as a warning event if the queue has room).
    pub send_errors: AtomicU64,
}

/// Why the loop ended early.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    #[error("CAN bus: {0}")]
    Bus(#[from] BusError),
}

/// One item of the real-time loop's trace: a frame or a call, in the order they happened
/// (the trace type the harnesses, the run log and replay share).
pub use runlog::TraceItem;

/// The real-time side of the trace: a wait-free single-producer queue of [`TraceItem`]s to the
/// non-real-time side, which logs them (`/can/frames`, `/gateway/calls`). A full queue drops
/// the item and counts it; it never blocks the cycle.
#[derive(Debug)]
pub struct TraceProducer {
    queue: rtrb::Producer<TraceItem>,
    dropped: u64,
}

impl TraceProducer {
    /// A trace queue of `capacity` items: the producer and the consumer to drain.
    pub fn new(capacity: usize) -> (TraceProducer, rtrb::Consumer<TraceItem>) {
        let (queue, rx) = rtrb::RingBuffer::new(capacity);
        (TraceProducer { queue, dropped: 0 }, rx)
    }

    /// Items dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    fn push(&mut self, item: TraceItem) {
        if self.queue.push(item).is_err() {
            self.dropped += 1;
        }
    }
}

impl Observer for TraceProducer {
    fn frame(&mut self, at: Instant, dir: Direction, frame: &Frame) {
        self.push(TraceItem::Frame(runlog::TracedFrame {
            at,
            dir,
            frame: *frame,
        }));
    }
    fn call(&mut self, at: Instant, call: Call) {
        self.push(TraceItem::Call { at, call });
    }
}

/// Runs `gateway` on `bus` on the calling thread until the gateway is done. `stop` asks for a
/// controlled stop (set by the SIGINT/SIGTERM handler); `events` receives every event.
pub fn run<L: CycleLaw, B: Bus>(
    gateway: &mut Gateway<L>,
    bus: &mut B,
    stop: &AtomicBool,
    events: &mut rtrb::Producer<GatewayEvent>,
    counters: &RtCounters,
) -> Result<Instant, RtError> {
    run_traced(gateway, bus, stop, events, counters, &mut Ignore)
}

/// [`run`], telling `trace` every frame and every call on the gateway with the exact `now`
/// it was given (a [`TraceProducer`] on the real-time thread), so the run can be replayed.
pub fn run_traced<L: CycleLaw, B: Bus>(
    gateway: &mut Gateway<L>,
    bus: &mut B,
    stop: &AtomicBool,
    events: &mut rtrb::Producer<GatewayEvent>,
    counters: &RtCounters,
    trace: &mut impl Observer,
) -> Result<Instant, RtError> {
    let mut stop_sent = false;
    let start = bus.now();
    trace.call(start, Call::Timeout);
    gateway.handle_timeout(start);
    loop {
        if !stop_sent && stop.load(Ordering::Relaxed) {
            stop_sent = true;
            let now = bus.now();
            trace.call(now, Call::Stop);
            gateway.request_stop(now);
        }
        let mut sent_at = None;
        while let Some(f) = gateway.poll_transmit() {
            let at = *sent_at.get_or_insert_with(|| bus.now());
            trace.frame(at, Direction::Tx, &f);
            if bus.send(&f).is_err() {
                // The gateway's own limits (missed TPDOs, heartbeats) react to a dead bus; the
                // drives' heartbeat consumers stop them if the gateway cannot be heard.
                counters.send_errors.fetch_add(1, Ordering::Relaxed);
            }
        }
        while let Some(ev) = gateway.poll_event() {
            if events.push(ev).is_err() {
                counters.dropped_events.fetch_add(1, Ordering::Relaxed);
            }
        }
        if gateway.phase() == Phase::Done {
            return Ok(bus.now());
        }
        let now = bus.now();
        match gateway.poll_timeout() {
            Some(deadline) if deadline <= now => {
                let late = now.saturating_duration_since(deadline).as_micros();
                counters
                    .worst_wake_late_us
                    .fetch_max(late, Ordering::Relaxed);
                trace.call(now, Call::Timeout);
                gateway.handle_timeout(now);
                continue;
            }
            deadline => {
                let wait = deadline.map(|d| d.saturating_duration_since(now));
                match bus.recv(wait)? {
                    Some(r) => {
                        trace.frame(r.at, Direction::Rx, &r.frame);
                        gateway.handle_frame(r.at, &r.frame);
                    }
                    None => while bus.poll_event().is_some() {},
                }
            }
        }
    }
}

/// The SIGINT/SIGTERM flag: set once a signal arrives; a second signal ends the process
/// at once (the drives' heartbeat consumers then quick-stop them).
pub fn stop_flag() -> std::io::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&flag))?;
        signal_hook::flag::register(sig, Arc::clone(&flag))?;
    }
    Ok(flag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_fifo_keeps_the_os_error_and_says_what_to_grant() {
        let e = FifoError::Refused {
            error: thread_priority::Error::OS(1),
        };
        assert_eq!(e.os_error(), Some(1));
        assert_eq!(
            e.to_string(),
            "SCHED_FIFO refused (OS(1)); run as root or grant CAP_SYS_NICE"
        );
        assert_eq!(FifoError::NotRequested.to_string(), "not requested");
        assert_eq!(FifoError::NotRequested.os_error(), None);
    }

    #[test]
    fn no_fifo_priority_is_not_requested() {
        let setup = apply(&RtOptions::default());
        assert_eq!(setup.fifo, Err(FifoError::NotRequested));
        assert_eq!(setup.pinned, None);
    }
}
