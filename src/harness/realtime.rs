//! Paced real time: the gateway on one dedicated thread that owns the bus.
//!
//! The thread (after ethercrab's examples) is named and set up by [`super::rt::apply`] from
//! `[realtime]` (SCHED_FIFO, CPU, mlockall, prefaults; what was refused is reported, not
//! fatal, unless `--require-rt`). It waits for the gateway's next deadline *in the bus's
//! receive call*: each pass recomputes the wait as the absolute [`Gateway::poll_timeout`]
//! minus `now`, and hands it to [`Bus::recv`] as a relative timeout (`ppoll(2)` on SocketCAN,
//! a condition variable on the in-memory bus), so a frame wakes it early and waits never
//! accumulate drift, but the sleep itself is relative, not `clock_nanosleep(TIMER_ABSTIME)`.
//! On each wake at or after a deadline it records the wake-up latency (now minus the deadline,
//! us) in [`RtCounters`]. In the cycle it neither allocates, locks nor logs: every [`GatewayEvent`] goes out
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

/// Counters the real-time loop shares with the other side.
#[derive(Debug, Default)]
pub struct RtCounters {
    /// Events dropped because the queue was full.
    pub dropped_events: AtomicU64,
    /// Worst lateness of a wake-up against its deadline (us).
    pub worst_wake_late_us: AtomicU64,
    /// The last wake-up's lateness against its deadline (us): now minus the deadline, read
    /// when the loop, after the bus wait and the frames it sends, finds the deadline passed.
    pub last_wake_late_us: AtomicU64,
    /// Wake-ups at or after a deadline (the ones [`RtCounters::last_wake_late_us`] measures).
    pub deadline_wakes: AtomicU64,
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
        self.frame_on(at, dir, None, frame);
    }
    fn frame_on(&mut self, at: Instant, dir: Direction, bus: Option<u8>, frame: &Frame) {
        self.push(TraceItem::Frame(runlog::TracedFrame {
            at,
            dir,
            frame: *frame,
            bus,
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
            trace.frame_on(at, Direction::Tx, bus.tx_bus(&f), &f);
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
                counters.last_wake_late_us.store(late, Ordering::Relaxed);
                counters.deadline_wakes.fetch_add(1, Ordering::Relaxed);
                trace.call(now, Call::Timeout);
                gateway.handle_timeout(now);
                continue;
            }
            deadline => {
                let wait = deadline.map(|d| d.saturating_duration_since(now));
                match bus.recv(wait)? {
                    Some(r) => {
                        trace.frame_on(r.at, Direction::Rx, bus.rx_bus(), &r.frame);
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
