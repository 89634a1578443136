//! Seeded fault injection around any [`Bus`].
//!
//! [`FaultBus`] applies faults to the frames it receives (`rx`) and sends (`tx`), each with its
//! own probability and optional id filter, drawn from a ChaCha8 generator seeded by
//! [`FaultConfig::seed`]: the same seed and the same frames give the same faults, run after run.
//! [`FaultBus::fault_stats`] counts what it did.
//!
//! # Fault kinds
//!
//! Applied in this order to each frame whose id the fault's filter passes:
//!
//! - **drop**: the frame is lost (a receiver never sees it; a sender believes it was sent).
//! - **corrupt**: one payload bit, chosen at random, is flipped. On a real bus a frame damaged on
//!   the wire is destroyed by the CRC check and retransmitted by the controller, so a receiver
//!   never sees a corrupted frame; this fault therefore models a *faulty node application* that
//!   sends wrong data with a valid CRC. Remote frames and empty frames are left alone. Use
//!   **drop** for frames lost on the way.
//! - **delay**: the frame is held back by [`DirectionFaults::delay_by`]; frames behind it overtake
//!   it. A delayed received frame is stamped with its release time.
//! - **duplicate**: the frame is delivered twice in a row.
//! - **reorder**: the frame is held and swapped with the next frame in the same direction (it
//!   follows that frame, stamped no earlier than it). If no frame follows within
//!   [`FaultConfig::reorder_max_hold`] it goes on alone.
//!
//! **Bus-off windows** ([`FaultConfig::bus_off`], [`FaultBus::bus_off_for`]): while one is
//! active `send` fails with [`BusError::BusOff`] and nothing is received (frames arriving are
//! discarded and counted). Entering and leaving a window queues the events a controller's
//! error frames would give: `State(BusOff)`, then `Restarted`.
//!
//! **Link-down windows** ([`FaultConfig::link_down`]): the interface is lost as on
//! `ip link set IFACE down`: `send` fails with [`BusError::NetDown`] naming the wrapped bus's
//! [`Bus::iface`], `recv` discards what arrives and, once its wait is over, fails the same way
//! (as the SocketCAN shell does while it waits to reopen). Entering and leaving a window queue
//! [`BusEventKind::LinkDown`] and [`BusEventKind::LinkUp`].
//!
//! **Error frames** ([`FaultConfig::error_frames`]): each is queued as the event a controller's
//! error frame gives, at its instant (error-passive, warning, a bus error).
//!
//! **TX queue full** ([`FaultConfig::tx_queue_full`]): with its probability a `send` fails
//! with [`BusError::TxQueueFull`] (`ENOBUFS`, no retry) and the frame is not sent, as the
//! SocketCAN shell does with [`TxRetry::NONE`](crate::TxRetry::NONE). It is drawn before the
//! TX faults, and only when its probability is non-zero, so configurations without it draw
//! the same sequence as before.
//!
//! Held frames (delay, reorder) move only when the wrapper is called: on every `send` and
//! `recv`, or explicitly with [`FaultBus::flush`]. [`FaultBus::next_wakeup`] tells a lockstep
//! harness when something becomes due.

use std::collections::VecDeque;

use canopen::{Duration, Frame, Instant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bus::{Bus, BusError, BusStats, IfaceName, Received};
use crate::event::{BusEvent, BusEventKind, BusState, ErrorFrame};
use crate::filter::{Filter, matches_any};

/// One fault's probability and the frames it applies to.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultSpec {
    /// Probability per eligible frame, clamped to `0.0..=1.0`.
    pub probability: f64,
    /// Only frames these filters pass are eligible; `None`: every frame.
    pub only: Option<Vec<Filter>>,
}

impl FaultSpec {
    /// Never applies.
    pub const fn never() -> Self {
        Self {
            probability: 0.0,
            only: None,
        }
    }
    /// Applies to every eligible frame.
    pub const fn always() -> Self {
        Self {
            probability: 1.0,
            only: None,
        }
    }
    /// Applies with probability `p`.
    pub const fn with_probability(p: f64) -> Self {
        Self {
            probability: p,
            only: None,
        }
    }
    /// Restricts the fault to frames these filters pass.
    pub fn only(mut self, filters: impl Into<Vec<Filter>>) -> Self {
        self.only = Some(filters.into());
        self
    }

    fn eligible(&self, frame: &Frame) -> bool {
        self.probability > 0.0 && self.only.as_deref().is_none_or(|f| matches_any(f, frame))
    }

    /// Draws only for eligible frames, so the draw sequence depends on the frames alone.
    fn roll(&self, rng: &mut ChaCha8Rng, frame: &Frame) -> bool {
        self.eligible(frame) && rng.random_bool(self.probability.clamp(0.0, 1.0))
    }
}

/// The faults of one direction.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DirectionFaults {
    pub drop: FaultSpec,
    pub corrupt: FaultSpec,
    pub delay: FaultSpec,
    /// How long a delayed frame is held.
    pub delay_by: Duration,
    pub duplicate: FaultSpec,
    pub reorder: FaultSpec,
}

/// A bus-off window on the wrapped bus's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub start: Instant,
    pub duration: Duration,
}

impl Window {
    fn end(&self) -> Instant {
        self.start + self.duration
    }
    fn contains(&self, t: Instant) -> bool {
        self.start <= t && t < self.end()
    }
}

/// What [`FaultBus`] injects.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultConfig {
    pub seed: u64,
    /// Faults on frames received from the wrapped bus.
    pub rx: DirectionFaults,
    /// Faults on frames sent to the wrapped bus.
    pub tx: DirectionFaults,
    /// Bus-off windows.
    pub bus_off: Vec<Window>,
    /// Link-down windows (the interface lost, then back).
    pub link_down: Vec<Window>,
    /// Error frames queued as events at their instants, in order.
    pub error_frames: Vec<(Instant, ErrorFrame)>,
    /// Sends refused as if the kernel's TX queue were full (`ENOBUFS`).
    pub tx_queue_full: FaultSpec,
    /// Longest a reordered frame waits for a successor. Default 100 ms.
    pub reorder_max_hold: Duration,
}

impl FaultConfig {
    /// No faults yet, with this seed.
    pub fn new(seed: u64) -> Self {
        Self {
            seed,
            rx: DirectionFaults::default(),
            tx: DirectionFaults::default(),
            bus_off: Vec::new(),
            link_down: Vec::new(),
            error_frames: Vec::new(),
            tx_queue_full: FaultSpec::never(),
            reorder_max_hold: Duration::from_millis(100),
        }
    }
    /// Adds a bus-off window.
    pub fn with_bus_off(mut self, start: Instant, duration: Duration) -> Self {
        self.bus_off.push(Window { start, duration });
        self
    }
    /// Adds a link-down window.
    pub fn with_link_down(mut self, start: Instant, duration: Duration) -> Self {
        self.link_down.push(Window { start, duration });
        self
    }
    /// Adds an error frame, reported at `at`.
    pub fn with_error_frame(mut self, at: Instant, frame: ErrorFrame) -> Self {
        self.error_frames.push((at, frame));
        self.error_frames.sort_by_key(|(t, _)| *t);
        self
    }
    /// Sends refused with `ENOBUFS` with this probability (and filter).
    pub fn with_tx_queue_full(mut self, spec: FaultSpec) -> Self {
        self.tx_queue_full = spec;
        self
    }
}

/// What one direction's faults did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct DirectionStats {
    /// Frames that went through the fault stage.
    pub seen: u64,
    pub dropped: u64,
    pub corrupted: u64,
    pub delayed: u64,
    pub duplicated: u64,
    pub reordered: u64,
}

/// What [`FaultBus`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct FaultStats {
    pub rx: DirectionStats,
    pub tx: DirectionStats,
    /// Bus-off windows entered.
    pub bus_off_windows: u64,
    /// Sends refused with [`BusError::BusOff`].
    pub bus_off_rejected: u64,
    /// Frames discarded by bus-off: received meanwhile, or held (delayed, reordered) when
    /// the window began.
    pub bus_off_discarded: u64,
    /// Held (delayed or reordered) TX frames the wrapped bus refused when they were released.
    pub tx_release_failed: u64,
    /// Link-down windows entered.
    pub link_down_windows: u64,
    /// Sends refused with [`BusError::NetDown`] in a link-down window.
    pub link_down_rejected: u64,
    /// Frames received in a link-down window (discarded).
    pub link_down_discarded: u64,
    /// Sends refused with [`BusError::TxQueueFull`].
    pub tx_queue_full: u64,
    /// Error frames reported.
    pub error_frames: u64,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    release: Instant,
    seq: u64,
    frame: Frame,
    /// RX: stamp to deliver with.
    at: Instant,
}

/// A frame held back for a reorder swap.
#[derive(Debug, Clone, Copy)]
struct Held {
    since: Instant,
    frame: Frame,
    at: Instant,
}

/// Fault injection around `B`; see the [module docs](self).
#[derive(Debug)]
pub struct FaultBus<B> {
    inner: B,
    cfg: FaultConfig,
    rng: ChaCha8Rng,
    seq: u64,
    /// RX frames to deliver, sorted by (release, seq).
    rx_out: Vec<Pending>,
    rx_held: Option<Held>,
    /// Delayed TX frames, sorted by (release, seq).
    tx_out: Vec<Pending>,
    tx_held: Option<Held>,
    in_bus_off: bool,
    in_link_down: bool,
    /// Error frames of the configuration already reported.
    error_frames_done: usize,
    events: VecDeque<BusEvent>,
    /// The last polled event came from the wrapped bus (not from this wrapper's faults).
    inner_event: bool,
    /// An event was queued that `recv` has not yet returned early for.
    notice: bool,
    stats: FaultStats,
    delivered: u64,
}

fn insert_sorted(queue: &mut Vec<Pending>, p: Pending) {
    let pos = queue.partition_point(|q| (q.release, q.seq) <= (p.release, p.seq));
    queue.insert(pos, p);
}

fn flip_bit(rng: &mut ChaCha8Rng, frame: &Frame) -> Option<Frame> {
    if frame.is_remote() || frame.dlc() == 0 {
        return None;
    }
    let mut data = frame.padded();
    let bit = rng.random_range(0..u32::from(frame.dlc()) * 8);
    data[(bit / 8) as usize] ^= 1 << (bit % 8);
    Frame::new(frame.id(), &data[..frame.dlc() as usize]).ok()
}

/// The latest end of the `windows` that contain `now` (`None`: `now` is in none of them).
fn window_end(windows: &[Window], now: Instant) -> Option<Instant> {
    windows
        .iter()
        .filter(|w| w.contains(now))
        .map(|w| w.end())
        .max()
}

fn earliest(a: Option<Instant>, b: Option<Instant>) -> Option<Instant> {
    canopen::time::earliest(a, b)
}

impl<B: Bus> FaultBus<B> {
    pub fn new(inner: B, cfg: FaultConfig) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        Self {
            inner,
            cfg,
            rng,
            seq: 0,
            rx_out: Vec::with_capacity(64),
            rx_held: None,
            tx_out: Vec::with_capacity(64),
            tx_held: None,
            in_bus_off: false,
            in_link_down: false,
            error_frames_done: 0,
            events: VecDeque::with_capacity(16),
            inner_event: false,
            notice: false,
            stats: FaultStats::default(),
            delivered: 0,
        }
    }

    pub fn fault_stats(&self) -> FaultStats {
        self.stats
    }

    pub fn inner(&self) -> &B {
        &self.inner
    }

    pub fn inner_mut(&mut self) -> &mut B {
        &mut self.inner
    }

    pub fn into_inner(self) -> B {
        self.inner
    }

    pub fn config(&self) -> &FaultConfig {
        &self.cfg
    }

    /// The configuration, to add windows and error frames at run time (instants on the wrapped
    /// bus's clock; keep `error_frames` sorted). Nothing allocates unless the lists grow.
    pub fn config_mut(&mut self) -> &mut FaultConfig {
        &mut self.cfg
    }

    /// Replaces the fault probabilities at run time (the generator keeps its state).
    pub fn set_faults(&mut self, rx: DirectionFaults, tx: DirectionFaults) {
        self.cfg.rx = rx;
        self.cfg.tx = tx;
    }

    /// Starts a bus-off window now, lasting `duration`.
    pub fn bus_off_for(&mut self, duration: Duration) {
        let start = self.inner.now();
        self.cfg.bus_off.push(Window { start, duration });
        self.update_bus_off(start);
    }

    /// Whether a bus-off window is active now.
    pub fn is_bus_off(&self) -> bool {
        let now = self.inner.now();
        self.cfg.bus_off.iter().any(|w| w.contains(now))
    }

    /// When something held becomes due or a bus-off window starts or ends: the instant a
    /// lockstep harness should step to next (`None`: nothing pending).
    pub fn next_wakeup(&self) -> Option<Instant> {
        let now = self.inner.now();
        let mut t = self.rx_out.first().map(|p| p.release);
        t = earliest(t, self.tx_out.first().map(|p| p.release));
        let hold = self.cfg.reorder_max_hold;
        t = earliest(t, self.rx_held.map(|h| h.since + hold));
        t = earliest(t, self.tx_held.map(|h| h.since + hold));
        for w in self.cfg.bus_off.iter().chain(&self.cfg.link_down) {
            if w.start > now {
                t = earliest(t, Some(w.start));
            } else if w.end() > now {
                t = earliest(t, Some(w.end()));
            }
        }
        if let Some((at, _)) = self.cfg.error_frames.get(self.error_frames_done) {
            t = earliest(t, Some(*at));
        }
        t
    }

    /// Whether a link-down window is active now.
    pub fn is_link_down(&self) -> bool {
        let now = self.inner.now();
        self.cfg.link_down.iter().any(|w| w.contains(now))
    }

    fn net_down(&self) -> BusError {
        BusError::NetDown {
            iface: self.inner.iface(),
        }
    }

    /// Enters or leaves link-down windows, and reports the error frames that are due.
    fn update_link(&mut self, now: Instant) {
        while let Some((at, ef)) = self.cfg.error_frames.get(self.error_frames_done).copied()
            && at <= now
        {
            self.error_frames_done += 1;
            self.stats.error_frames += 1;
            let ev = BusEvent::from_error_frame(at, ef);
            // As the SocketCAN shell does: a plain bus error behind another still queued is
            // merged into it, so a flood takes one slot (and the queue never grows).
            match (ev.kind, self.events.back_mut()) {
                (BusEventKind::BusError { classes }, Some(last))
                    if matches!(last.kind, BusEventKind::BusError { .. }) =>
                {
                    if let BusEventKind::BusError { classes: before } = last.kind {
                        last.kind = BusEventKind::BusError {
                            classes: before | classes,
                        };
                    }
                    last.at = ev.at;
                    last.counters = ev.counters.or(last.counters);
                    last.error_frame = ev.error_frame;
                }
                _ => self.events.push_back(ev),
            }
            self.notice = true;
        }
        let active = self.cfg.link_down.iter().any(|w| w.contains(now));
        if active == self.in_link_down {
            return;
        }
        self.in_link_down = active;
        self.notice = true;
        let kind = if active {
            self.stats.link_down_windows += 1;
            BusEventKind::LinkDown
        } else {
            BusEventKind::LinkUp
        };
        self.events.push_back(BusEvent::new(now, kind));
    }

    /// Releases everything held now: delayed and reordered TX frames are sent, held RX frames
    /// become receivable at once.
    pub fn flush(&mut self) -> Result<(), BusError> {
        if let Some(h) = self.rx_held.take() {
            self.push_rx(h.frame, h.at, h.at);
        }
        let now = self.inner.now();
        for p in &mut self.rx_out {
            p.release = now;
            p.at = p.at.min(now);
        }
        self.rx_out.sort_by_key(|p| (p.at, p.seq));
        let mut first_err = None;
        let held = self.tx_held.take().map(|h| h.frame);
        let delayed: Vec<Frame> = self.tx_out.drain(..).map(|p| p.frame).collect();
        for f in delayed.into_iter().chain(held) {
            if let Err(e) = self.inner.send(&f) {
                self.stats.tx_release_failed += 1;
                first_err.get_or_insert(e);
            }
        }
        first_err.map_or(Ok(()), Err)
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    fn push_rx(&mut self, frame: Frame, at: Instant, release: Instant) {
        let seq = self.next_seq();
        insert_sorted(
            &mut self.rx_out,
            Pending {
                release,
                seq,
                frame,
                at,
            },
        );
    }

    /// Enters or leaves bus-off windows as time says, queuing the controller's events.
    fn update_bus_off(&mut self, now: Instant) {
        let active = self.cfg.bus_off.iter().any(|w| w.contains(now));
        if active == self.in_bus_off {
            return;
        }
        self.in_bus_off = active;
        self.notice = true;
        if active {
            self.stats.bus_off_windows += 1;
            let ef = ErrorFrame::for_state(BusState::BusOff);
            self.events.push_back(BusEvent::from_error_frame(now, ef));
            // Nothing held survives a bus-off: the controller's queues are flushed.
            self.stats.bus_off_discarded += self.rx_out.len() as u64;
            self.rx_out.clear();
            if self.rx_held.take().is_some() {
                self.stats.bus_off_discarded += 1;
            }
            let tx_held = self.tx_out.len() + usize::from(self.tx_held.is_some());
            self.stats.bus_off_discarded += tx_held as u64;
            self.tx_out.clear();
            self.tx_held = None;
        } else {
            self.events
                .push_back(BusEvent::from_error_frame(now, ErrorFrame::restarted()));
        }
    }

    /// Runs a received frame through the RX faults.
    fn fault_rx(&mut self, r: Received) {
        let now = r.at;
        let faults = &self.cfg.rx;
        self.stats.rx.seen += 1;
        if faults.drop.roll(&mut self.rng, &r.frame) {
            self.stats.rx.dropped += 1;
            return;
        }
        let mut frame = r.frame;
        if faults.corrupt.roll(&mut self.rng, &frame)
            && let Some(f) = flip_bit(&mut self.rng, &frame)
        {
            frame = f;
            self.stats.rx.corrupted += 1;
        }
        let mut at = r.at;
        if faults.delay.roll(&mut self.rng, &frame) {
            at = r.at + faults.delay_by;
            self.stats.rx.delayed += 1;
        }
        let copies = if faults.duplicate.roll(&mut self.rng, &frame) {
            self.stats.rx.duplicated += 1;
            2
        } else {
            1
        };
        let reorder = self.rx_held.is_none() && faults.reorder.roll(&mut self.rng, &frame);
        if reorder {
            self.stats.rx.reordered += 1;
            // Duplicated and reordered: one copy goes on now, the other swaps with the next.
            self.rx_held = Some(Held {
                since: now,
                frame,
                at,
            });
            if copies == 2 {
                self.push_rx(frame, at, at);
            }
            return;
        }
        for _ in 0..copies {
            self.push_rx(frame, at, at);
        }
        if let Some(h) = self.rx_held.take() {
            let at = h.at.max(at);
            self.push_rx(h.frame, at, at);
        }
    }

    /// Releases a reordered frame that waited too long.
    fn expire_held(&mut self, now: Instant) {
        let hold = self.cfg.reorder_max_hold;
        if let Some(h) = self.rx_held
            && now >= h.since + hold
        {
            self.rx_held = None;
            self.push_rx(h.frame, h.at, h.at);
        }
        if let Some(h) = self.tx_held
            && now >= h.since + hold
        {
            self.tx_held = None;
            self.release_tx(&h.frame);
        }
    }

    fn release_tx(&mut self, frame: &Frame) {
        if self.inner.send(frame).is_err() {
            self.stats.tx_release_failed += 1;
        }
    }

    /// Sends delayed TX frames that are due.
    fn flush_due_tx(&mut self, now: Instant) {
        while self.tx_out.first().is_some_and(|p| p.release <= now) {
            let p = self.tx_out.remove(0);
            self.release_tx(&p.frame);
        }
    }

    fn tick(&mut self) -> Instant {
        let now = self.inner.now();
        self.update_bus_off(now);
        self.update_link(now);
        self.expire_held(now);
        if !self.in_bus_off {
            self.flush_due_tx(now);
        }
        now
    }
}

impl<B: Bus> Bus for FaultBus<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let now = self.tick();
        if self.in_link_down {
            self.stats.link_down_rejected += 1;
            return Err(self.net_down());
        }
        if self.in_bus_off {
            self.stats.bus_off_rejected += 1;
            return Err(BusError::BusOff);
        }
        if self.cfg.tx_queue_full.roll(&mut self.rng, frame) {
            self.stats.tx_queue_full += 1;
            return Err(BusError::TxQueueFull {
                retries: 0,
                errno: libc::ENOBUFS,
            });
        }
        let faults = &self.cfg.tx;
        self.stats.tx.seen += 1;
        if faults.drop.roll(&mut self.rng, frame) {
            self.stats.tx.dropped += 1;
            return Ok(());
        }
        let mut frame = *frame;
        if faults.corrupt.roll(&mut self.rng, &frame)
            && let Some(f) = flip_bit(&mut self.rng, &frame)
        {
            frame = f;
            self.stats.tx.corrupted += 1;
        }
        let delay = faults.delay.roll(&mut self.rng, &frame);
        let copies = if faults.duplicate.roll(&mut self.rng, &frame) {
            2
        } else {
            1
        };
        if copies == 2 {
            self.stats.tx.duplicated += 1;
        }
        if delay {
            self.stats.tx.delayed += 1;
            let release = now + faults.delay_by;
            for _ in 0..copies {
                let seq = self.next_seq();
                insert_sorted(
                    &mut self.tx_out,
                    Pending {
                        release,
                        seq,
                        frame,
                        at: now,
                    },
                );
            }
            return Ok(());
        }
        if self.tx_held.is_none() && faults.reorder.roll(&mut self.rng, &frame) {
            self.stats.tx.reordered += 1;
            self.tx_held = Some(Held {
                since: now,
                frame,
                at: now,
            });
            if copies == 2 {
                self.inner.send(&frame)?;
            }
            return Ok(());
        }
        for _ in 0..copies {
            self.inner.send(&frame)?;
        }
        if let Some(h) = self.tx_held.take() {
            self.release_tx(&h.frame);
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        let deadline = timeout.map(|d| self.inner.now() + d);
        loop {
            let now = self.tick();
            if self.notice {
                // A bus-off or link-down window began or ended, or an error frame is due: let
                // the caller drain the event.
                self.notice = false;
                return Ok(None);
            }
            if self.in_link_down {
                // Nothing is received while the link is down; once the caller's wait is over
                // (or the window ends) the error, as from the SocketCAN shell.
                let end = window_end(&self.cfg.link_down, now);
                let wait = earliest(deadline, end).map(|t| t.saturating_duration_since(now));
                match self.inner.recv(wait)? {
                    Some(_) => self.stats.link_down_discarded += 1,
                    None if end.is_some_and(|e| self.inner.now() >= e) => {}
                    None => return Err(self.net_down()),
                }
                continue;
            }
            if self.in_bus_off {
                // Nothing is received while bus-off: drain and discard until the window or
                // the caller's wait ends.
                let end = window_end(&self.cfg.bus_off, now);
                let wait = earliest(deadline, end).map(|t| t.saturating_duration_since(now));
                match self.inner.recv(wait)? {
                    Some(_) => self.stats.bus_off_discarded += 1,
                    None if end.is_some_and(|e| self.inner.now() >= e) => {}
                    None => return Ok(None),
                }
                continue;
            }
            if self.rx_out.first().is_some_and(|p| p.release <= now) {
                let p = self.rx_out.remove(0);
                self.delivered += 1;
                return Ok(Some(Received {
                    at: p.at,
                    frame: p.frame,
                }));
            }
            let wait =
                earliest(deadline, self.next_wakeup()).map(|t| t.saturating_duration_since(now));
            match self.inner.recv(wait)? {
                // A frame that arrived during a bus-off window (read only now) never existed.
                Some(r) if self.cfg.bus_off.iter().any(|w| w.contains(r.at)) => {
                    self.stats.bus_off_discarded += 1;
                }
                Some(r) => self.fault_rx(r),
                None => {
                    // Go round again only if something held became due meanwhile.
                    let now = self.inner.now();
                    if self.next_wakeup().is_none_or(|t| t > now) {
                        return Ok(None);
                    }
                }
            }
        }
    }

    fn poll_event(&mut self) -> Option<BusEvent> {
        let now = self.inner.now();
        self.update_bus_off(now);
        self.update_link(now);
        if let Some(ev) = self.events.pop_front() {
            self.inner_event = false;
            return Some(ev);
        }
        let ev = self.inner.poll_event();
        self.inner_event = ev.is_some();
        ev
    }

    fn now(&self) -> Instant {
        self.inner.now()
    }

    /// The wrapped bus's counters, except that `rx` counts the frames this wrapper delivered
    /// and `drops` adds the frames its faults dropped or bus-off discarded.
    fn stats(&self) -> BusStats {
        let mut s = self.inner.stats();
        s.rx = self.delivered;
        s.drops += self.stats.rx.dropped
            + self.stats.tx.dropped
            + self.stats.bus_off_discarded
            + self.stats.link_down_discarded;
        s.error_frames += self.stats.error_frames;
        s
    }

    fn iface(&self) -> IfaceName {
        self.inner.iface()
    }

    /// The wrapped bus's, for its own events; this wrapper's faults are of the whole bus.
    fn event_bus(&self) -> Option<u8> {
        if self.inner_event {
            self.inner.event_bus()
        } else {
            None
        }
    }

    fn member_iface(&self, bus: u8) -> IfaceName {
        self.inner.member_iface(bus)
    }

    fn member_of_iface(&self, iface: IfaceName) -> Option<u8> {
        self.inner.member_of_iface(iface)
    }
}
