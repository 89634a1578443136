//! An in-memory CAN bus with vcan's semantics, for simulation and tests.
//!
//! A [`MemoryBus`] is a hub; each [`MemoryEndpoint`] is one node's socket on it. A frame sent by
//! one endpoint is delivered to every other open endpoint whose [`Filter`]s pass it, and to the
//! sender itself only if it asked for its own frames (as `CAN_RAW_RECV_OWN_MSGS`). All sends go
//! through one lock and get one global sequence number, so every endpoint sees the frames in the
//! same order — the order of the sends.
//!
//! # Two uses, one type
//!
//! - **Lockstep** ([`MemoryBus::lockstep`]): a harness in one thread owns a [`VirtualClock`],
//!   steps the gateway and the simulator alternately and moves time between steps. Frames are
//!   stamped with the virtual time of the send (plus the [`Advance`] per send, if set: e.g.
//!   [`Advance::WireTime`] serialises frames at the bit rate). `recv` never blocks here: in one
//!   thread nobody could deliver while it waits, so it returns `Ok(None)` when the queue is
//!   empty, whatever the timeout.
//! - **Paced real time** ([`MemoryBus::realtime`]): the gateway's RT thread and a simulator
//!   thread each own an endpoint (endpoints are `Send`). Frames are stamped from a shared
//!   [`MonotonicClock`], and `recv(timeout)` really waits (on a condition variable) for a frame.
//!
//! # Several buses on one hub
//!
//! A hub carries up to 32 *segments*, separate buses that share its clock, its lock and its
//! one sequence of sends: an endpoint is on one segment ([`MemoryBus::endpoint_on`]) or on
//! several ([`MemoryBus::endpoint_on_segments`]: a gateway's sockets on every bus, as one
//! endpoint). A frame sent on a segment reaches only the endpoints on that segment. An
//! endpoint on several segments receives their frames in one queue, in the order of the sends
//! across all of them, and knows which segment each came on; as a [`crate::Members`] it is the
//! in-memory bus of a [`crate::BusSet`]. [`MemoryBus::endpoint`] is on segment 0.
//!
//! The hub is `Arc<Mutex<..>>` inside: cheap when uncontended, but a plain mutex (no priority
//! inheritance), which is fine for simulation and not meant for production RT paths. Queues are
//! allocated up front ([`MemoryBus::with_queue_capacity`]); a full queue drops the new frame and
//! counts it in the receiver's [`BusStats::drops`], as the kernel does when a socket's receive
//! buffer is full.
//!
//! # Example: one lockstep step
//!
//! ```
//! use canbus::{Bus, MemoryBus, VirtualClock};
//! use canopen::{CanId, Duration, Frame, Instant};
//!
//! let clock = VirtualClock::default();
//! let bus = MemoryBus::lockstep(clock.clone());
//! let mut gateway = bus.endpoint();
//! let mut drive = bus.endpoint();
//!
//! gateway.send(&Frame::from_array(CanId::std(0x080), []))?; // SYNC at t = 0
//! clock.advance(Duration::from_micros(100)); // the harness moves time
//! let sync = drive.try_recv()?.expect("delivered at once");
//! assert_eq!(sync.at, Instant::ZERO);
//! drive.send(&Frame::from_array(CanId::std(0x181), [0x27, 0x06]))?; // TPDO at t = 100 us
//! assert_eq!(gateway.try_recv()?.map(|r| r.at), Some(Instant::from_micros(100)));
//! assert_eq!(gateway.try_recv()?, None, "lockstep recv never blocks");
//! # Ok::<(), canbus::BusError>(())
//! ```

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

use canopen::{Duration, Frame, Instant};

use crate::bus::{Bus, BusError, BusStats, Received};
use crate::clock::{MonotonicClock, VirtualClock};
use crate::event::{BusEvent, BusEventKind, ErrorFrame};
use crate::filter::{Filter, matches_any};

/// How much a lockstep bus's virtual clock moves per frame sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Advance {
    /// Not at all: every frame sent in a step carries the step's time.
    #[default]
    None,
    /// A fixed amount per frame.
    Fixed(Duration),
    /// The frame's worst-case time on the wire ([`Frame::wire_bits`]) at this bit rate (bit/s),
    /// so back-to-back frames are serialised as on a real bus.
    WireTime { bitrate: u32 },
}

impl Advance {
    fn for_frame(self, frame: &Frame) -> Duration {
        match self {
            Advance::None => Duration::ZERO,
            Advance::Fixed(d) => d,
            Advance::WireTime { bitrate } => {
                let bits = u64::from(frame.wire_bits());
                Duration::from_micros((bits * 1_000_000).div_ceil(u64::from(bitrate.max(1))))
            }
        }
    }
}

/// One frame on the bus as the hub's trace records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TraceEntry {
    /// Global sequence number (1 for the first frame).
    pub seq: u64,
    pub at: Instant,
    /// Index of the sending endpoint ([`MemoryEndpoint::index`]).
    pub from: usize,
    /// The segment (bus) it was sent on.
    pub segment: u8,
    pub frame: Frame,
}

/// The most segments (buses) a hub carries.
pub const MAX_SEGMENTS: u8 = 32;

#[derive(Debug, Clone)]
enum TimeSource {
    Virtual(VirtualClock),
    Monotonic(MonotonicClock),
}

impl TimeSource {
    fn now(&self) -> Instant {
        match self {
            TimeSource::Virtual(c) => c.now(),
            TimeSource::Monotonic(c) => c.now(),
        }
    }
}

#[derive(Debug)]
struct Slot {
    open: bool,
    /// Receive queue capacity (frames).
    cap: usize,
    recv_own: bool,
    /// Bit `s`: the endpoint is on segment `s`.
    segments: u32,
    filters: Vec<Filter>,
    /// Frames with the segment each came on.
    queue: VecDeque<(u8, Received)>,
    /// Events, each with the segment it is of (`None`: the whole bus).
    events: VecDeque<(Option<u8>, BusEvent)>,
    /// An event was queued that `recv` has not yet returned early for.
    notice: bool,
    stats: BusStats,
}

#[derive(Debug)]
struct Hub {
    advance: Advance,
    queue_capacity: usize,
    event_capacity: usize,
    seq: u64,
    last_at: Instant,
    slots: Vec<Slot>,
    trace: Option<(usize, VecDeque<TraceEntry>)>,
}

#[derive(Debug)]
struct Shared {
    time: TimeSource,
    hub: Mutex<Hub>,
    cond: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Hub> {
        // A panic in another endpoint's thread leaves the hub consistent (every mutation is a
        // few field updates), so carry on rather than cascade the panic.
        self.hub.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The hub: create endpoints from it, move its time, inspect its trace. `Clone` shares it.
#[derive(Debug, Clone)]
pub struct MemoryBus {
    shared: Arc<Shared>,
}

impl MemoryBus {
    fn with_time(time: TimeSource) -> Self {
        let hub = Hub {
            advance: Advance::None,
            queue_capacity: 1024,
            event_capacity: 64,
            seq: 0,
            last_at: Instant::ZERO,
            slots: Vec::new(),
            trace: None,
        };
        Self {
            shared: Arc::new(Shared {
                time,
                hub: Mutex::new(hub),
                cond: Condvar::new(),
            }),
        }
    }

    /// A lockstep bus on `clock` (the harness moves it; see the [module docs](self)).
    pub fn lockstep(clock: VirtualClock) -> Self {
        Self::with_time(TimeSource::Virtual(clock))
    }

    /// A bus for threads, stamped from `clock`, whose `recv` waits for real.
    pub fn realtime(clock: MonotonicClock) -> Self {
        Self::with_time(TimeSource::Monotonic(clock))
    }

    /// Sets how far a lockstep bus's clock moves per frame sent (ignored on a real-time bus).
    pub fn with_advance(self, advance: Advance) -> Self {
        self.shared.lock().advance = advance;
        self
    }

    /// Capacity of each endpoint's receive queue for endpoints created after this call
    /// (default 1024 frames).
    pub fn with_queue_capacity(self, frames: usize) -> Self {
        self.shared.lock().queue_capacity = frames.max(1);
        self
    }

    /// Keeps the last `capacity` frames sent in a trace (see [`take_trace`](Self::take_trace)).
    pub fn with_trace(self, capacity: usize) -> Self {
        self.shared.lock().trace = Some((capacity, VecDeque::with_capacity(capacity)));
        self
    }

    /// A new endpoint on segment 0 that receives every frame but its own.
    pub fn endpoint(&self) -> MemoryEndpoint {
        self.endpoint_with(vec![Filter::ALL], false)
    }

    /// A new endpoint on segment (bus) `segment` that receives every frame of it but its own.
    ///
    /// # Panics
    /// If `segment` is not below [`MAX_SEGMENTS`].
    pub fn endpoint_on(&self, segment: u8) -> MemoryEndpoint {
        assert!(segment < MAX_SEGMENTS, "segment {segment} of a MemoryBus");
        self.endpoint_on_segments(1 << segment, vec![Filter::ALL], false)
    }

    /// A new endpoint with these acceptance filters (empty: receives nothing) that receives its
    /// own frames if `recv_own`, on segment 0.
    pub fn endpoint_with(&self, filters: Vec<Filter>, recv_own: bool) -> MemoryEndpoint {
        self.endpoint_on_segments(1, filters, recv_own)
    }

    /// A new endpoint on every segment of the mask `segments` (bit `s`: segment `s`; at least
    /// one), with these filters, receiving its own frames if `recv_own`. [`Bus::send`] sends
    /// on its lowest segment, [`MemoryEndpoint::send_on`] on any of them.
    ///
    /// # Panics
    /// If `segments` is 0.
    pub fn endpoint_on_segments(
        &self,
        segments: u32,
        filters: Vec<Filter>,
        recv_own: bool,
    ) -> MemoryEndpoint {
        assert!(segments != 0, "a MemoryEndpoint needs a segment");
        let mut hub = self.shared.lock();
        let slot = Slot {
            open: true,
            cap: hub.queue_capacity,
            recv_own,
            segments,
            filters,
            queue: VecDeque::with_capacity(hub.queue_capacity),
            events: VecDeque::with_capacity(hub.event_capacity),
            notice: false,
            stats: BusStats::default(),
        };
        hub.slots.push(slot);
        let index = hub.slots.len() - 1;
        MemoryEndpoint {
            shared: Arc::clone(&self.shared),
            index,
            segments,
            last_segment: segments.trailing_zeros() as u8,
        }
    }

    /// The bus's time (the virtual clock, or the monotonic clock).
    pub fn now(&self) -> Instant {
        self.shared.time.now()
    }

    /// The lockstep clock, `None` on a real-time bus.
    pub fn virtual_clock(&self) -> Option<VirtualClock> {
        match &self.shared.time {
            TimeSource::Virtual(c) => Some(c.clone()),
            TimeSource::Monotonic(_) => None,
        }
    }

    /// Frames sent so far (the last global sequence number).
    pub fn sequence(&self) -> u64 {
        self.shared.lock().seq
    }

    /// Frames waiting in all endpoints' queues: zero means the bus is idle.
    pub fn pending(&self) -> usize {
        self.shared.lock().slots.iter().map(|s| s.queue.len()).sum()
    }

    /// Takes the trace recorded so far (empty unless [`with_trace`](Self::with_trace)).
    pub fn take_trace(&self) -> Vec<TraceEntry> {
        match self.shared.lock().trace.as_mut() {
            Some((_, t)) => t.drain(..).collect(),
            None => Vec::new(),
        }
    }

    /// Delivers an error frame to every open endpoint as a bus-state event (as if the shared
    /// controller reported it), e.g. `ErrorFrame::for_state(BusState::BusOff)`.
    pub fn inject_error_frame(&self, frame: ErrorFrame) {
        let at = self.now();
        self.inject_event(BusEvent::from_error_frame(at, frame));
    }

    /// Delivers an event to every open endpoint.
    pub fn inject_event(&self, event: BusEvent) {
        self.queue_event(None, event);
    }

    /// `event` to every endpoint on `segment`, as the event of that segment alone: a set of
    /// buses over the segments says it is of that member ([`Bus::event_bus`]), as a
    /// SocketCAN set does for the event of one of its sockets.
    pub fn inject_event_on(&self, segment: u8, event: BusEvent) {
        self.queue_event(Some(segment), event);
    }

    fn queue_event(&self, segment: Option<u8>, event: BusEvent) {
        let mut hub = self.shared.lock();
        let cap = hub.event_capacity;
        let on = segment.map_or(u32::MAX, |s| 1u32.checked_shl(u32::from(s)).unwrap_or(0));
        for slot in hub
            .slots
            .iter_mut()
            .filter(|s| s.open && s.segments & on != 0)
        {
            if slot.events.len() >= cap {
                slot.events.pop_front();
                slot.stats.drops += 1;
            }
            if event.error_frame.is_some() {
                slot.stats.error_frames += 1;
            }
            slot.events.push_back((segment, event));
            slot.notice = true;
        }
        drop(hub);
        self.shared.cond.notify_all();
    }

    /// Convenience: an event of this kind, stamped now, to every endpoint.
    pub fn inject(&self, kind: BusEventKind) {
        self.inject_event(BusEvent::new(self.now(), kind));
    }
}

/// One node's socket on a [`MemoryBus`]. `Send`; closing (dropping) it stops deliveries to it.
#[derive(Debug)]
pub struct MemoryEndpoint {
    shared: Arc<Shared>,
    index: usize,
    /// The segments it is on (a copy of its slot's, which never changes).
    segments: u32,
    /// The segment of the frame `recv` returned last.
    last_segment: u8,
}

impl MemoryEndpoint {
    /// This endpoint's index on the hub (as in [`TraceEntry::from`]).
    pub fn index(&self) -> usize {
        self.index
    }

    /// Replaces the acceptance filters (empty: receives nothing); frames already queued stay.
    pub fn set_filters(&mut self, filters: Vec<Filter>) {
        self.shared.lock().slots[self.index].filters = filters;
    }

    /// Whether this endpoint receives the frames it sends.
    pub fn set_recv_own(&mut self, on: bool) {
        self.shared.lock().slots[self.index].recv_own = on;
    }

    /// Frames waiting in this endpoint's queue.
    pub fn pending(&self) -> usize {
        self.shared.lock().slots[self.index].queue.len()
    }

    /// The hub this endpoint is on.
    pub fn hub(&self) -> MemoryBus {
        MemoryBus {
            shared: Arc::clone(&self.shared),
        }
    }

    /// The segments this endpoint is on (bit `s`: segment `s`).
    pub fn segments(&self) -> u32 {
        self.segments
    }

    /// The segment of the frame the last `recv` returned (its lowest before any).
    pub fn last_segment(&self) -> u8 {
        self.last_segment
    }

    /// [`Bus::poll_event`], with the segment the event is of (`None`: the whole bus).
    pub fn poll_event_on(&mut self) -> Option<(Option<u8>, BusEvent)> {
        self.shared.lock().slots[self.index].events.pop_front()
    }

    /// Sends `frame` on `segment`, which must be one of this endpoint's.
    ///
    /// # Panics
    /// If this endpoint is not on `segment`.
    pub fn send_on(&mut self, segment: u8, frame: &Frame) -> Result<(), BusError> {
        assert!(
            segment < MAX_SEGMENTS && self.segments & (1 << segment) != 0,
            "MemoryEndpoint {} is not on segment {segment}",
            self.index
        );
        let mut hub = self.shared.lock();
        let at = match &self.shared.time {
            TimeSource::Virtual(clock) => match hub.advance.for_frame(frame) {
                d if d.is_zero() => clock.now(),
                d => clock.advance(d),
            },
            TimeSource::Monotonic(clock) => clock.now(),
        };
        // One lock orders the sends; stamps follow that order even across threads.
        let at = at.max(hub.last_at);
        hub.last_at = at;
        hub.seq += 1;
        let seq = hub.seq;
        let received = Received { at, frame: *frame };
        let bit = 1u32 << segment;
        for (i, slot) in hub.slots.iter_mut().enumerate() {
            if !slot.open || slot.segments & bit == 0 || (i == self.index && !slot.recv_own) {
                continue;
            }
            if !matches_any(&slot.filters, frame) {
                continue;
            }
            if slot.queue.len() >= slot.cap {
                slot.stats.drops += 1;
                continue;
            }
            slot.queue.push_back((segment, received));
        }
        hub.slots[self.index].stats.tx += 1;
        if let Some((cap, trace)) = hub.trace.as_mut() {
            if trace.len() >= *cap {
                trace.pop_front();
            }
            if *cap > 0 {
                trace.push_back(TraceEntry {
                    seq,
                    at,
                    from: self.index,
                    segment,
                    frame: *frame,
                });
            }
        }
        drop(hub);
        self.shared.cond.notify_all();
        Ok(())
    }

    /// [`Bus::recv`], with the segment the frame came on.
    pub fn recv_on(
        &mut self,
        timeout: Option<Duration>,
    ) -> Result<Option<(u8, Received)>, BusError> {
        let realtime = matches!(self.shared.time, TimeSource::Monotonic(_));
        let deadline = timeout
            .map(|d| std::time::Instant::now() + std::time::Duration::from_micros(d.as_micros()));
        let mut hub = self.shared.lock();
        loop {
            let slot = &mut hub.slots[self.index];
            if let Some((segment, r)) = slot.queue.pop_front() {
                slot.stats.rx += 1;
                self.last_segment = segment;
                return Ok(Some((segment, r)));
            }
            if slot.notice {
                slot.notice = false;
                return Ok(None);
            }
            if !realtime {
                return Ok(None);
            }
            hub = match deadline {
                None => self
                    .shared
                    .cond
                    .wait(hub)
                    .unwrap_or_else(|e| e.into_inner()),
                Some(d) => {
                    let left = d.saturating_duration_since(std::time::Instant::now());
                    if left.is_zero() {
                        return Ok(None);
                    }
                    self.shared
                        .cond
                        .wait_timeout(hub, left)
                        .unwrap_or_else(|e| e.into_inner())
                        .0
                }
            };
        }
    }
}

impl Drop for MemoryEndpoint {
    fn drop(&mut self) {
        let mut hub = self.shared.lock();
        let slot = &mut hub.slots[self.index];
        slot.open = false;
        slot.queue.clear();
        slot.events.clear();
    }
}

impl Bus for MemoryEndpoint {
    /// Sends on the endpoint's lowest segment (segment 0 for [`MemoryBus::endpoint`]).
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.send_on(self.segments.trailing_zeros() as u8, frame)
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        Ok(self.recv_on(timeout)?.map(|(_, r)| r))
    }

    fn poll_event(&mut self) -> Option<BusEvent> {
        self.poll_event_on().map(|(_, ev)| ev)
    }

    fn now(&self) -> Instant {
        self.shared.time.now()
    }

    fn stats(&self) -> BusStats {
        self.shared.lock().slots[self.index].stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canopen::CanId;

    #[test]
    fn wire_time_advance() {
        let f = Frame::from_array(CanId::std(0x181), [0; 8]);
        assert_eq!(
            Advance::WireTime { bitrate: 1_000_000 }.for_frame(&f),
            Duration::from_micros(135)
        );
        assert_eq!(
            Advance::WireTime { bitrate: 500_000 }.for_frame(&f),
            Duration::from_micros(270)
        );
        assert_eq!(Advance::None.for_frame(&f), Duration::ZERO);
    }
}
