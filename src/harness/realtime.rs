//! Paced real time: the gateway on one dedicated thread that owns the bus.
//!
//! The thread (after ethercrab's examples) is named and set up by [`super::rt::apply`] from
//! `[realtime]` (SCHED_FIFO, CPU, mlockall, prefaults; what was refused is reported, not
//! fatal, unless `--require-rt`).
//!
//! # How it waits
//!
//! - **While SYNC runs paced** ([`Phase::is_cyclic`]: enable, run, the stops) the loop sleeps to
//!   the gateway's next deadline ([`Gateway::poll_timeout`]: the SYNC, 3/4 of a period later
//!   the computation, heartbeats) with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`
//!   ([`AbsoluteSleep`]), reads the clock at once (the wake-up latency: now minus the
//!   deadline, what cyclictest measures), then takes in the frames that arrived meanwhile
//!   without waiting ([`Bus::try_recv`]: each stamped by the kernel on arrival) up to the
//!   deadline, and hands the gateway the timeout. A frame stamped after the deadline waits for
//!   the pass after it. So frames never wake the thread in the cycle: the TPDOs are read at
//!   the compute deadline, EMCYs and heartbeats at the next deadline (at most 3/4 of a period
//!   later).
//! - **Before** (boot, SDO configuration, NMT start), and throughout a lockstep run on a real
//!   bus (`--lockstep`: the law runs when the last TPDO arrives), it waits in the bus's receive call
//!   ([`Bus::recv`], `ppoll(2)` on SocketCAN, a condition variable on the in-memory bus) with
//!   the timeout recomputed from the absolute deadline each pass, so each SDO answer is
//!   handled when it arrives.
//!
//! # What it measures
//!
//! Per cycle, a [`LoopTiming`] travels with the gateway's cycle record ([`RtEvent`]): the
//! wake-up latency at the SYNC and at the compute deadline (ns), compute (the compute wake-up
//! to the last frame of that pass, the RPDOs, handed to the socket), SYNC to the last RPDO
//! (the two send calls: no bus here gives kernel TX stamps) and deadline overruns (the last
//! RPDO after the next SYNC was due, or SYNC periods skipped), counted apart from missed
//! TPDOs. Clock readings are `CLOCK_MONOTONIC` (`std::time::Instant`) at nanosecond
//! resolution.
//!
//! # What it does not do in the cycle
//!
//! It neither allocates, locks nor logs: every event goes out through a wait-free
//! single-producer queue ([`rtrb`]) to the non-real-time side, which logs, writes the MCAP
//! file and builds the summary. With [`run_traced`], every frame and every call on the gateway
//! go out the same way through a second queue ([`TraceProducer`]), so the log holds every
//! input of the run (`hilgate replay`). A full queue drops items and counts them; it never
//! blocks the cycle.
//!
//! # Faults of the bus
//!
//! Bus-state events ([`Bus::poll_event`], drained whenever a receive returns without a frame
//! or a call on the bus fails) go to [`Gateway::handle_bus_event`] with the bus's interface,
//! each traced as a [`Call::Bus`] so that replay makes the same call. A link error from a
//! receive or a send (`ENETDOWN`, `ENODEV`) does not end the loop: it is the `LinkDown` event
//! (made here if the bus queued none) and the gateway's reaction, and the loop runs until the
//! gateway is done (bounded by its safe stop's own deadlines). Other bus errors end it as
//! before.
//!
//! A frame the bus refuses (`ENOBUFS` with [`canbus::TxRetry::NONE`], bus-off, link down) is
//! traced as not sent, with the errno ([`Observer::not_sent`]; `/can/frames` `"sent": false`),
//! counted in [`RtCounters::tx_not_sent`]; the thread never sleeps or retries on it
//! (docs/realtime.md, "The TX path"). The frames of the gateway's reaction go out in the same
//! pass.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use canbus::{Bus, BusError, BusEvent, BusEventKind, IfaceName, MonotonicClock, Received};
use canopen::{CanId, Frame, Instant};
use runlog::{BusCall, BusCallEvent, IfaceLabel};

use super::bus_watch::{BusWatch, Refused};
use super::lockstep::{Call, Direction, Ignore, Observer};
use super::rt::AbsoluteSleep;
use crate::gateway::{CycleLaw, Gateway, GatewayEvent, Pacing, Phase};

/// Counters the real-time loop shares with the other side.
#[derive(Debug, Default)]
pub struct RtCounters {
    /// Events dropped because the queue was full.
    pub dropped_events: AtomicU64,
    /// Wake-ups at a deadline while SYNC runs (each one measured).
    pub deadline_wakes: AtomicU64,
    /// The worst of them: now minus the deadline (ns).
    pub worst_wake_late_ns: AtomicU64,
    /// Bus errors on send: the frames not sent ([`RtCounters::tx_not_sent`] counts the same).
    pub send_errors: AtomicU64,
    /// Frames the gateway sent that the bus refused (traced as not sent).
    pub tx_not_sent: AtomicU64,
}

/// What the loop measured of one cycle (the shell's figures; the gateway's own record of the
/// cycle is [`crate::gateway::CycleRecord`]). `None`: that moment was not a measured wake-up
/// (a SYNC sent while starting the cycle, before the loop slept to a deadline).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopTiming {
    /// The SYNC's wake-up: actual minus deadline (ns).
    pub sync_wake_ns: Option<i64>,
    /// The compute wake-up: actual minus deadline (ns).
    pub compute_wake_ns: Option<i64>,
    /// The compute wake-up to the last frame of that pass handed to the bus (ns).
    pub compute_ns: Option<u64>,
    /// The SYNC's send call to the last RPDO's send call (ns).
    pub sync_to_last_rpdo_ns: Option<u64>,
    /// The last RPDO went out after the next SYNC was due, or SYNC periods were skipped
    /// before this cycle's SYNC ([`crate::gateway::GatewayStats::skipped_syncs`]).
    pub overrun: bool,
}

/// What the real-time loop hands the other side: a gateway event and, with a cycle record,
/// the loop's timing of that cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct RtEvent {
    pub event: GatewayEvent,
    pub timing: Option<LoopTiming>,
}

/// Why the loop ended early.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    #[error("CAN bus: {0}")]
    Bus(#[from] BusError),
    #[error("clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME): {0}")]
    Sleep(nix::errno::Errno),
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
            bus: None,
        }));
    }
}

/// The trace of a bus event of `iface` (member `bus` of a set, `None`: the only bus or every
/// bus): its error frame (or the one a controller would send for it), or the link change.
/// Replay rebuilds the event with [`bus_event_of`].
pub fn bus_call(iface: IfaceName, bus: Option<u8>, ev: &BusEvent) -> BusCall {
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
        bus,
        event,
    }
}

/// The bus event a traced [`BusCall`] reports, stamped `at`, its interface and its member bus.
pub fn bus_event_of(at: Instant, call: &BusCall) -> (IfaceName, Option<u8>, BusEvent) {
    let iface = IfaceName::new(call.iface.as_str()).unwrap_or(IfaceName::MEMORY);
    let ev = match call.event {
        BusCallEvent::LinkDown => BusEvent::new(at, BusEventKind::LinkDown),
        BusCallEvent::LinkUp => BusEvent::new(at, BusEventKind::LinkUp),
        BusCallEvent::ErrorFrame { class, data } => {
            BusEvent::from_error_frame(at, canbus::ErrorFrame::new(class, data))
        }
    };
    (iface, call.bus, ev)
}

/// Runs `gateway` on `bus` on the calling thread until the gateway is done. `clock` is the
/// bus's clock (its [`Bus::now`]: the deadlines are on it); `stop` asks for a controlled stop
/// (set by the SIGINT/SIGTERM handler); `events` receives every event.
pub fn run<L: CycleLaw, B: Bus>(
    gateway: &mut Gateway<L>,
    bus: &mut B,
    clock: MonotonicClock,
    stop: &AtomicBool,
    events: &mut rtrb::Producer<RtEvent>,
    counters: &RtCounters,
) -> Result<Instant, RtError> {
    run_traced(gateway, bus, clock, stop, events, counters, &mut Ignore)
}

/// A measured wake-up at a deadline.
#[derive(Debug, Clone, Copy)]
struct Wake {
    deadline: Instant,
    /// When the loop found itself awake (`CLOCK_MONOTONIC`).
    at: std::time::Instant,
    late_ns: i64,
}

/// The cycle the loop is timing: opened by a SYNC sent after a measured wake-up.
#[derive(Debug, Clone, Copy)]
struct OpenTiming {
    sync_deadline: Option<Instant>,
    sync_wake_ns: Option<i64>,
    sync_sent: std::time::Instant,
    skipped_before: u64,
}

/// The sends of one pass: the SYNC's send call, the last send call.
#[derive(Debug, Clone, Copy, Default)]
struct Sent {
    sync: Option<std::time::Instant>,
    last: Option<std::time::Instant>,
}

fn signed_ns(d: std::time::Duration) -> i64 {
    i64::try_from(d.as_nanos()).unwrap_or(i64::MAX)
}

/// [`run`], telling `trace` every frame and every call on the gateway with the exact `now`
/// it was given (a [`TraceProducer`] on the real-time thread), so the run can be replayed.
pub fn run_traced<L: CycleLaw, B: Bus>(
    gateway: &mut Gateway<L>,
    bus: &mut B,
    clock: MonotonicClock,
    stop: &AtomicBool,
    events: &mut rtrb::Producer<RtEvent>,
    counters: &RtCounters,
    trace: &mut impl Observer,
) -> Result<Instant, RtError> {
    let sleep = AbsoluteSleep::new(clock).map_err(RtError::Sleep)?;
    let period = clock.to_std(Instant::ZERO + gateway.cycle()) - clock.epoch();
    let mut stop_sent = false;
    let mut wake: Option<Wake> = None;
    let mut open: Option<OpenTiming> = None;
    // A frame stamped after the deadline the loop woke for: handled after that timeout.
    // (With several buses, the bus it came on.)
    let mut pending: Option<(Received, Option<u8>)> = None;
    let mut watch = BusWatch::default();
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
        let sent = transmit(gateway, bus, trace, counters, &mut watch);
        let woke = wake.take();
        if let Some(at) = sent.sync {
            open = Some(OpenTiming {
                sync_deadline: woke.map(|w| w.deadline),
                sync_wake_ns: woke.map(|w| w.late_ns),
                sync_sent: at,
                skipped_before: gateway.stats().skipped_syncs,
            });
        }
        while let Some(event) = gateway.poll_event() {
            let timing = match (&event, woke) {
                (GatewayEvent::Cycle(_), Some(w)) => open.take().map(|o| {
                    let last = sent.last.unwrap_or(w.at);
                    let next_sync_due = o.sync_deadline.map(|d| clock.to_std(d) + period);
                    LoopTiming {
                        sync_wake_ns: o.sync_wake_ns,
                        compute_wake_ns: Some(w.late_ns),
                        compute_ns: Some(last.saturating_duration_since(w.at).as_nanos() as u64),
                        sync_to_last_rpdo_ns: Some(
                            last.saturating_duration_since(o.sync_sent).as_nanos() as u64,
                        ),
                        overrun: next_sync_due.is_some_and(|due| last > due)
                            || gateway.stats().skipped_syncs > o.skipped_before,
                    }
                }),
                // Not after a measured wake-up (the cycle started before the loop slept to
                // deadlines): nothing was measured.
                (GatewayEvent::Cycle(_), None) => {
                    open = None;
                    None
                }
                _ => None,
            };
            if events.push(RtEvent { event, timing }).is_err() {
                counters.dropped_events.fetch_add(1, Ordering::Relaxed);
            }
        }
        if gateway.phase() == Phase::Done {
            return Ok(bus.now());
        }
        if let Some((r, on)) = pending.take() {
            trace.frame_on(r.at, Direction::Rx, on, &r.frame);
            gateway.handle_frame(r.at, &r.frame);
            continue;
        }
        let now = bus.now();
        let deadline = gateway.poll_timeout();
        match deadline {
            Some(d) if d <= now && !sleeps_to_deadlines(gateway) => {
                trace.call(now, Call::Timeout);
                gateway.handle_timeout(now);
            }
            Some(d) if sleeps_to_deadlines(gateway) => {
                if d > now {
                    let late = sleep.sleep_until_instant(d).map_err(RtError::Sleep)?;
                    wake = Some(measured(counters, d, clock.to_std(d) + late, late));
                } else {
                    // Already late (the previous pass ran past it): measured like a sleep's.
                    let at = std::time::Instant::now();
                    wake = Some(measured(counters, d, at, at - clock.to_std(d)));
                }
                while let Some(r) = take_frame(gateway, bus, trace, &mut watch)? {
                    let on = bus.rx_bus();
                    if r.at > d {
                        pending = Some((r, on));
                        break;
                    }
                    trace.frame_on(r.at, Direction::Rx, on, &r.frame);
                    gateway.handle_frame(r.at, &r.frame);
                    if gateway.phase() == Phase::Done {
                        break;
                    }
                }
                if gateway.phase() == Phase::Done {
                    // A bus event or a frame ended the run: nothing more goes to the gateway
                    // (as replay does); its last frames go out at the top of the loop.
                    continue;
                }
                // The clock may not have reached `d` on the bus's microsecond scale if the
                // sleep's nanosecond deadline rounded down: the gateway acts at `d` then.
                let now = bus.now().max(d);
                trace.call(now, Call::Timeout);
                gateway.handle_timeout(now);
            }
            deadline => {
                let wait = deadline.map(|d| d.saturating_duration_since(now));
                match bus.recv(wait) {
                    Ok(Some(r)) => {
                        trace.frame_on(r.at, Direction::Rx, bus.rx_bus(), &r.frame);
                        gateway.handle_frame(r.at, &r.frame);
                    }
                    Ok(None) => {
                        watch.drain(gateway, bus, trace);
                    }
                    Err(e) => watch.on_recv_error(e, gateway, bus, trace)?,
                }
            }
        }
    }
}

/// The regime of the pass (module docs): paced and SYNC running. A lockstep gateway on a
/// real bus (`--bus IFACE --lockstep`) computes when the last TPDO arrives, so it always waits
/// on the bus.
fn sleeps_to_deadlines<L: CycleLaw>(gateway: &Gateway<L>) -> bool {
    gateway.pacing() == Pacing::RealTime && gateway.phase().is_cyclic()
}

/// Records a measured wake-up in the counters.
fn measured(
    counters: &RtCounters,
    deadline: Instant,
    at: std::time::Instant,
    late: std::time::Duration,
) -> Wake {
    let late_ns = signed_ns(late);
    counters.deadline_wakes.fetch_add(1, Ordering::Relaxed);
    counters
        .worst_wake_late_ns
        .fetch_max(late_ns as u64, Ordering::Relaxed);
    Wake {
        deadline,
        at,
        late_ns,
    }
}

/// The next frame already received, without waiting; bus events queued meanwhile go to the
/// gateway, and a link error is its to react to (then no frame).
fn take_frame<L: CycleLaw, B: Bus>(
    gateway: &mut Gateway<L>,
    bus: &mut B,
    trace: &mut impl Observer,
    watch: &mut BusWatch,
) -> Result<Option<Received>, BusError> {
    loop {
        match bus.try_recv() {
            Ok(Some(r)) => return Ok(Some(r)),
            Ok(None) => {}
            Err(e) => {
                watch.on_recv_error(e, gateway, bus, trace)?;
                return Ok(None);
            }
        }
        // `Ok(None)` may only mean an event was queued: hand it over and look once more.
        if !watch.drain(gateway, bus, trace) {
            return Ok(None);
        }
    }
}

/// Hands every frame the gateway has to send to the bus, timing the send calls. A frame the
/// bus refuses is traced as not sent (never retried or waited for here); the bus events that
/// came with the refusal (a lost link) go to the gateway at once, and the frames of its
/// reaction go out in the same call.
fn transmit<L: CycleLaw, B: Bus>(
    gateway: &mut Gateway<L>,
    bus: &mut B,
    trace: &mut impl Observer,
    counters: &RtCounters,
    watch: &mut BusWatch,
) -> Sent {
    let mut sent = Sent::default();
    let mut traced_at = None;
    loop {
        let mut refused = Refused::Nothing;
        while let Some(f) = gateway.poll_transmit() {
            let at = *traced_at.get_or_insert_with(|| bus.now());
            if f.id() == CanId::std(canopen::node::cob::SYNC) {
                // The SYNC counts from its send call (the first, if one goes to each of several
                // buses); the last frame to the return of its call.
                sent.sync.get_or_insert_with(std::time::Instant::now);
            }
            match bus.send(&f) {
                Ok(()) => trace.frame_on(at, Direction::Tx, bus.tx_bus(&f), &f),
                Err(e) => {
                    // The gateway's own limits (missed TPDOs, heartbeats) judge the loss; a
                    // lost bus is its event, handed over below.
                    counters.send_errors.fetch_add(1, Ordering::Relaxed);
                    counters.tx_not_sent.fetch_add(1, Ordering::Relaxed);
                    trace.not_sent(at, &f, e.errno());
                    refused.add(&e);
                }
            }
            sent.last = Some(std::time::Instant::now());
        }
        // A lost link's reaction, or the events of another refusal, may have frames to send.
        if !watch.after_sends(refused, gateway, bus, trace) {
            return sent;
        }
    }
}
