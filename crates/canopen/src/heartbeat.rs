//! Heartbeat protocol (CiA 301, 7.2.8.3.2.2): the producer (object 0x1017) and the consumer
//! (object 0x1016), plus a boot timeout for nodes that never speak.
//!
//! The consumer starts monitoring a node with the first heartbeat it receives from it, so a
//! node that never sends anything would never time out; [`HeartbeatConsumer::expect_boot`]
//! arms a separate deadline that catches it.

use heapless::{Deque, Vec};

use crate::frame::Frame;
use crate::nmt::NmtState;
use crate::node::NodeId;
use crate::time::{Duration, Instant, earliest};
use crate::timer::push_evicting;
use crate::wire::heartbeat::{HeartbeatRepr, HeartbeatState};

/// Sends the boot-up message and then one heartbeat every producer time (0x1017).
///
/// Method kinds:
/// - inputs: [`handle_timeout`](Self::handle_timeout);
/// - mutators: [`boot`](Self::boot), [`set_state`](Self::set_state),
///   [`set_period`](Self::set_period), [`stop`](Self::stop);
/// - outputs, in this order: [`poll_transmit`](Self::poll_transmit),
///   [`poll_timeout`](Self::poll_timeout) (the producer has no events);
/// - getters: [`period`](Self::period), [`state`](Self::state).
#[derive(Debug, Clone)]
pub struct HeartbeatProducer {
    node: NodeId,
    period: Duration,
    state: NmtState,
    next: Option<Instant>,
    running: bool,
    tx: Deque<Frame, 2>,
}

impl HeartbeatProducer {
    /// A producer for `node` with producer time `period` (zero disables heartbeats; the
    /// boot-up message is sent regardless). Nothing is sent before [`boot`](Self::boot).
    pub const fn new(node: NodeId, period: Duration) -> Self {
        Self {
            node,
            period,
            state: NmtState::Initialising,
            next: None,
            running: false,
            tx: Deque::new(),
        }
    }

    /// The node has finished initialising: queue the boot-up message (which always comes
    /// first) and start the heartbeat, reporting pre-operational.
    pub fn boot(&mut self, now: Instant) {
        self.tx.clear();
        push_evicting(&mut self.tx, HeartbeatRepr::boot_up(self.node).emit());
        self.state = NmtState::PreOperational;
        self.running = true;
        self.arm(now);
    }

    /// The state the next heartbeats report.
    pub fn set_state(&mut self, state: NmtState) {
        self.state = state;
    }

    /// A new producer time (a write of 0x1017, in ms there): the next heartbeat is due one
    /// period from `now`; zero stops the heartbeat.
    pub fn set_period(&mut self, now: Instant, period: Duration) {
        self.period = period;
        if self.running {
            self.arm(now);
        }
    }

    /// Stop producing (the node re-enters initialising); [`boot`](Self::boot) restarts it.
    pub fn stop(&mut self) {
        self.running = false;
        self.next = None;
        self.state = NmtState::Initialising;
        self.tx.clear();
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    pub fn state(&self) -> NmtState {
        self.state
    }

    fn arm(&mut self, now: Instant) {
        self.next = if self.period.is_zero() {
            None
        } else {
            Some(now + self.period)
        };
    }

    /// Send the heartbeat that is due. A late call sends one heartbeat, not a burst, and the
    /// schedule restarts from `now`.
    pub fn handle_timeout(&mut self, now: Instant) {
        let Some(due) = self.next else { return };
        if due > now {
            return;
        }
        let frame = HeartbeatRepr {
            node: self.node,
            state: self.state.heartbeat(),
        }
        .emit();
        push_evicting(&mut self.tx, frame);
        let next = due + self.period;
        self.next = Some(if next <= now { now + self.period } else { next });
    }

    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }

    pub fn poll_timeout(&self) -> Option<Instant> {
        self.next
    }
}

/// One entry of object 0x1016: a monitored node and its consumer heartbeat time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ConsumerEntry {
    pub node: NodeId,
    pub timeout: Duration,
}

impl ConsumerEntry {
    /// Decode a 0x1016 sub-index value: bits 16-23 node ID, bits 0-15 time in ms. `None`
    /// when the entry is unused (node 0 or above 127, or time 0).
    pub const fn from_raw(raw: u32) -> Option<ConsumerEntry> {
        let node = ((raw >> 16) & 0xFF) as u8;
        let ms = (raw & 0xFFFF) as u64;
        match NodeId::new(node) {
            Some(node) if ms > 0 => Some(ConsumerEntry {
                node,
                timeout: Duration::from_millis(ms),
            }),
            _ => None,
        }
    }

    /// Encode as a 0x1016 sub-index value (the time saturates at 65535 ms).
    pub const fn raw(self) -> u32 {
        let ms = self.timeout.as_millis();
        let ms = if ms > 0xFFFF { 0xFFFF } else { ms as u32 };
        ((self.node.get() as u32) << 16) | ms
    }
}

/// What the heartbeat consumer observed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatEvent {
    /// The first heartbeat from `node` arrived: monitoring has started.
    Started { node: NodeId, state: HeartbeatState },
    /// No heartbeat from `node` within its consumer time. Reported once, until it resumes.
    TimedOut {
        node: NodeId,
        timeout: Duration,
        last_state: HeartbeatState,
    },
    /// `node` sends heartbeats again after a timeout.
    Resumed { node: NodeId, state: HeartbeatState },
    /// `node` sent nothing at all (no boot-up, no heartbeat) within the boot timeout.
    BootTimeout { node: NodeId, waited: Duration },
}

/// Why a consumer entry could not be configured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HeartbeatConfigError {
    #[error("the heartbeat consumer monitors at most {capacity} nodes; remove one first")]
    Full { capacity: usize },
    #[error("{node:?} is not monitored; add it with `monitor` before arming its boot timeout")]
    NotMonitored { node: NodeId },
}

/// Whether a monitored node is being watched, alive or lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MonitorStatus {
    /// No heartbeat yet (or the node just sent a boot-up): not timed yet.
    Waiting,
    /// Heartbeats arrive within the consumer time.
    Alive,
    /// The last heartbeat is older than the consumer time.
    Lost,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    node: NodeId,
    timeout: Duration,
    status: MonitorStatus,
    /// Deadline of the next heartbeat while [`MonitorStatus::Alive`].
    deadline: Option<Instant>,
    boot: Option<(Instant, Duration)>,
    last_state: Option<HeartbeatState>,
}

/// Monitors up to `N` nodes' heartbeats (0x1016 semantics) and their boot.
///
/// Rules (CiA 301, 7.2.8.3.2.2): a node is timed only after its first heartbeat; each
/// heartbeat re-arms its deadline at `receive time + consumer time`; a timeout is reported
/// once; the next heartbeat reports `Resumed`. A boot-up message (state 0x00) proves the node
/// is alive but puts it back to [`MonitorStatus::Waiting`]: after a reset its producer time may
/// not be configured yet, and the NMT master reports the reboot.
///
/// Method kinds:
/// - inputs: [`handle_frame`](Self::handle_frame), [`handle_timeout`](Self::handle_timeout);
/// - mutators: [`monitor`](Self::monitor), [`unmonitor`](Self::unmonitor),
///   [`expect_boot`](Self::expect_boot);
/// - outputs, in this order: [`poll_timeout`](Self::poll_timeout),
///   [`poll_event`](Self::poll_event) (the consumer sends nothing);
/// - getters: [`status`](Self::status), [`last_state`](Self::last_state).
///
/// Up to `N` events are queued; poll after every input (the oldest is dropped when full).
#[derive(Debug, Clone)]
pub struct HeartbeatConsumer<const N: usize> {
    slots: Vec<Slot, N>,
    events: Deque<HeartbeatEvent, N>,
}

impl<const N: usize> Default for HeartbeatConsumer<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> HeartbeatConsumer<N> {
    pub const fn new() -> Self {
        assert!(
            N > 0,
            "a heartbeat consumer needs room for at least one node"
        );
        Self {
            slots: Vec::new(),
            events: Deque::new(),
        }
    }

    /// Monitor `node` with consumer time `timeout` (updating an existing entry restarts its
    /// monitoring). A zero timeout removes the entry, as 0 does in 0x1016.
    pub fn monitor(&mut self, node: NodeId, timeout: Duration) -> Result<(), HeartbeatConfigError> {
        if timeout.is_zero() {
            self.unmonitor(node);
            return Ok(());
        }
        let slot = Slot {
            node,
            timeout,
            status: MonitorStatus::Waiting,
            deadline: None,
            boot: None,
            last_state: None,
        };
        if let Some(existing) = self.slots.iter_mut().find(|s| s.node == node) {
            *existing = Slot {
                boot: existing.boot,
                ..slot
            };
            return Ok(());
        }
        self.slots
            .push(slot)
            .map_err(|_| HeartbeatConfigError::Full { capacity: N })
    }

    /// Monitor the node of a raw 0x1016 entry (an unused entry changes nothing).
    pub fn monitor_entry(&mut self, raw: u32) -> Result<(), HeartbeatConfigError> {
        match ConsumerEntry::from_raw(raw) {
            Some(e) => self.monitor(e.node, e.timeout),
            None => Ok(()),
        }
    }

    pub fn unmonitor(&mut self, node: NodeId) {
        if let Some(i) = self.slots.iter().position(|s| s.node == node) {
            self.slots.swap_remove(i);
        }
    }

    /// Expect a first frame (boot-up or heartbeat) from `node` within `within` of `now`;
    /// otherwise report [`HeartbeatEvent::BootTimeout`]. Useful after power-on or after
    /// sending a reset command.
    pub fn expect_boot(
        &mut self,
        now: Instant,
        node: NodeId,
        within: Duration,
    ) -> Result<(), HeartbeatConfigError> {
        let slot = self
            .slot_mut(node)
            .ok_or(HeartbeatConfigError::NotMonitored { node })?;
        slot.boot = Some((now + within, within));
        Ok(())
    }

    /// Feed a received frame; frames other than heartbeats of monitored nodes are ignored.
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        let Ok(hb) = HeartbeatRepr::parse(frame) else {
            return;
        };
        let Some(slot) = self.slots.iter_mut().find(|s| s.node == hb.node) else {
            return;
        };
        slot.boot = None;
        slot.last_state = Some(hb.state);
        if hb.is_boot_up() {
            if slot.status == MonitorStatus::Alive {
                slot.status = MonitorStatus::Waiting;
            }
            slot.deadline = None;
            return;
        }
        let event = match slot.status {
            MonitorStatus::Waiting => Some(HeartbeatEvent::Started {
                node: hb.node,
                state: hb.state,
            }),
            MonitorStatus::Lost => Some(HeartbeatEvent::Resumed {
                node: hb.node,
                state: hb.state,
            }),
            MonitorStatus::Alive => None,
        };
        slot.status = MonitorStatus::Alive;
        slot.deadline = Some(now + slot.timeout);
        if let Some(e) = event {
            push_evicting(&mut self.events, e);
        }
    }

    /// Report every deadline that has passed at `now`.
    pub fn handle_timeout(&mut self, now: Instant) {
        for slot in self.slots.iter_mut() {
            if let Some((at, waited)) = slot.boot
                && at <= now
            {
                slot.boot = None;
                push_evicting(
                    &mut self.events,
                    HeartbeatEvent::BootTimeout {
                        node: slot.node,
                        waited,
                    },
                );
            }
            if let Some(at) = slot.deadline
                && at <= now
            {
                slot.deadline = None;
                slot.status = MonitorStatus::Lost;
                let last_state = slot.last_state.unwrap_or(HeartbeatState::Unknown(0xFF));
                push_evicting(
                    &mut self.events,
                    HeartbeatEvent::TimedOut {
                        node: slot.node,
                        timeout: slot.timeout,
                        last_state,
                    },
                );
            }
        }
    }

    /// The earliest heartbeat or boot deadline.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.slots
            .iter()
            .map(|s| earliest(s.deadline, s.boot.map(|(at, _)| at)))
            .fold(None, earliest)
    }

    pub fn poll_event(&mut self) -> Option<HeartbeatEvent> {
        self.events.pop_front()
    }

    /// `None` when `node` is not monitored.
    pub fn status(&self, node: NodeId) -> Option<MonitorStatus> {
        self.slot(node).map(|s| s.status)
    }

    /// The state of the last heartbeat or boot-up from `node`.
    pub fn last_state(&self, node: NodeId) -> Option<HeartbeatState> {
        self.slot(node).and_then(|s| s.last_state)
    }

    /// The monitored entries, as 0x1016 would list them.
    pub fn entries(&self) -> impl Iterator<Item = ConsumerEntry> + '_ {
        self.slots.iter().map(|s| ConsumerEntry {
            node: s.node,
            timeout: s.timeout,
        })
    }

    fn slot(&self, node: NodeId) -> Option<&Slot> {
        self.slots.iter().find(|s| s.node == node)
    }

    fn slot_mut(&mut self, node: NodeId) -> Option<&mut Slot> {
        self.slots.iter_mut().find(|s| s.node == node)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consumer_entry_round_trips() {
        let e = ConsumerEntry::from_raw(0x0005_01F4).unwrap();
        assert_eq!(e.node.get(), 5);
        assert_eq!(e.timeout, Duration::from_millis(500));
        assert_eq!(e.raw(), 0x0005_01F4);
        assert_eq!(ConsumerEntry::from_raw(0x0000_01F4), None);
        assert_eq!(ConsumerEntry::from_raw(0x0005_0000), None);
        assert_eq!(ConsumerEntry::from_raw(0x0080_0010), None);
    }
}
