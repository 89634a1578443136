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
//!
//! # Faults of the bus
//!
//! Bus-state events ([`Bus::poll_event`], drained whenever `recv` returns without a frame or
//! a call on the bus fails) go to [`Gateway::handle_bus_event`] with the bus's interface, each
//! traced as a [`Call::Bus`] so that replay makes the same call. A link error from `recv` or
//! `send` (`ENETDOWN`, `ENODEV`) does not end the loop: it is the `LinkDown` event (made here if
//! the bus queued none) and the gateway's reaction, and the loop runs until the gateway is
//! done (bounded by its safe stop's own deadlines). Other bus errors end it as before.
//!
//! A frame the bus refuses (`ENOBUFS` with [`canbus::TxRetry::NONE`], bus-off, link down) is
//! traced as not sent, with the errno ([`Observer::not_sent`]; `/can/frames` `"sent": false`),
//! counted in [`RtCounters::tx_not_sent`]; the thread never sleeps or retries on it
//! (docs/realtime.md, "The TX path").

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use canbus::{Bus, BusError, BusEvent, BusEventKind, IfaceName};
use canopen::{Frame, Instant};
use runlog::{BusCall, BusCallEvent, IfaceLabel};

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
    /// Bus errors on send: the frames not sent ([`RtCounters::tx_not_sent`] counts the same).
    pub send_errors: AtomicU64,
    /// Frames the gateway sent that the bus refused (traced as not sent).
    pub tx_not_sent: AtomicU64,
    /// Link errors from `recv` (the loop went on).
    pub recv_link_errors: AtomicU64,
    /// Bus-state events handed to the gateway.
    pub bus_events: AtomicU64,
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
            not_sent: None,
        }));
    }
    fn call(&mut self, at: Instant, call: Call) {
        self.push(TraceItem::Call { at, call });
    }
    fn not_sent(&mut self, at: Instant, frame: &Frame, errno: Option<i32>) {
        self.push(TraceItem::Frame(runlog::TracedFrame {
            at,
            dir: Direction::Tx,
            frame: *frame,
            not_sent: Some(runlog::NotSent { errno }),
        }));
    }
}

/// The trace of a bus event: its error frame (or the one a controller would send for it), or
/// the link change. Replay rebuilds the event with [`bus_event_of`].
pub fn bus_call(iface: IfaceName, ev: &BusEvent) -> BusCall {
    let event = match (ev.kind, ev.error_frame) {
        (BusEventKind::LinkDown, _) => BusCallEvent::LinkDown,
        (BusEventKind::LinkUp, _) => BusCallEvent::LinkUp,
        (_, Some(f)) => BusCallEvent::ErrorFrame {
            class: f.class(),
            data: *f.data(),
        },
        (kind, None) => {
            let f = canbus::ErrorFrame::equivalent(kind);
            BusCallEvent::ErrorFrame {
                class: f.class(),
                data: *f.data(),
            }
        }
    };
    BusCall {
        iface: IfaceLabel::new(iface.as_str()),
        event,
    }
}

/// The bus event a traced [`BusCall`] reports, stamped `at`, and its interface.
pub fn bus_event_of(at: Instant, call: &BusCall) -> (IfaceName, BusEvent) {
    let iface = IfaceName::new(call.iface.as_str()).unwrap_or(IfaceName::MEMORY);
    let ev = match call.event {
        BusCallEvent::LinkDown => BusEvent::new(at, BusEventKind::LinkDown),
        BusCallEvent::LinkUp => BusEvent::new(at, BusEventKind::LinkUp),
        BusCallEvent::ErrorFrame { class, data } => {
            BusEvent::from_error_frame(at, canbus::ErrorFrame::new(class, data))
        }
    };
    (iface, ev)
}

/// Hands every queued bus event to the gateway, each traced first. `link_down` tracks
/// whether the gateway was told the link is down.
fn drain_bus_events<L: CycleLaw, B: Bus>(
    gateway: &mut Gateway<L>,
    bus: &mut B,
    counters: &RtCounters,
    trace: &mut impl Observer,
    link_down: &mut bool,
) {
    let iface = bus.iface();
    while let Some(ev) = bus.poll_event() {
        match ev.kind {
            BusEventKind::LinkDown => *link_down = true,
            BusEventKind::LinkUp => *link_down = false,
            _ => {}
        }
        hand_over(gateway, bus.now(), iface, &ev, counters, trace);
    }
}

fn hand_over<L: CycleLaw>(
    gateway: &mut Gateway<L>,
    now: Instant,
    iface: IfaceName,
    ev: &BusEvent,
    counters: &RtCounters,
    trace: &mut impl Observer,
) {
    counters.bus_events.fetch_add(1, Ordering::Relaxed);
    trace.call(now, Call::Bus(bus_call(iface, ev)));
    gateway.handle_bus_event(now, iface, ev);
}

/// A link error with no `LinkDown` event told: the gateway gets one now.
fn link_lost<L: CycleLaw, B: Bus>(
    gateway: &mut Gateway<L>,
    bus: &mut B,
    counters: &RtCounters,
    trace: &mut impl Observer,
    link_down: &mut bool,
) {
    drain_bus_events(gateway, bus, counters, trace, link_down);
    if !*link_down {
        *link_down = true;
        let now = bus.now();
        let ev = BusEvent::new(now, BusEventKind::LinkDown);
        hand_over(gateway, now, bus.iface(), &ev, counters, trace);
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
    let mut link_down = false;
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
        let mut refused = None;
        while let Some(f) = gateway.poll_transmit() {
            let at = *sent_at.get_or_insert_with(|| bus.now());
            match bus.send(&f) {
                Ok(()) => trace.frame(at, Direction::Tx, &f),
                Err(e) => {
                    // Not on the wire: traced so, never retried or waited for here. The
                    // gateway's own limits (missed TPDOs, heartbeats) judge the loss; a lost
                    // bus is its event, handed over below.
                    counters.send_errors.fetch_add(1, Ordering::Relaxed);
                    counters.tx_not_sent.fetch_add(1, Ordering::Relaxed);
                    trace.not_sent(at, &f, e.errno());
                    refused = Some(e.is_link_error());
                }
            }
        }
        match refused {
            Some(true) => link_lost(gateway, bus, counters, trace, &mut link_down),
            Some(false) => drain_bus_events(gateway, bus, counters, trace, &mut link_down),
            None => {}
        }
        if refused.is_some() {
            // The reaction's frames (and its events) go out in this pass.
            continue;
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
                match bus.recv(wait) {
                    Ok(Some(r)) => {
                        trace.frame(r.at, Direction::Rx, &r.frame);
                        gateway.handle_frame(r.at, &r.frame);
                    }
                    Ok(None) => {
                        drain_bus_events(gateway, bus, counters, trace, &mut link_down);
                    }
                    Err(e) if e.is_link_error() => {
                        counters.recv_link_errors.fetch_add(1, Ordering::Relaxed);
                        link_lost(gateway, bus, counters, trace, &mut link_down);
                    }
                    Err(e) => return Err(e.into()),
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
