//! A generic CiA 301 slave: object dictionary, NMT slave with heartbeat producer, SDO
//! server, PDO engine, EMCY producer, SYNC consumer and heartbeat consumer, wired together
//! the way CiA 301 wires them. Sans-IO: frames and time in, frames, one deadline and events
//! out. A device is a [`CanopenNode`] plus its application (hil-sim's virtual CiA 402 drives
//! and its vision node are).
//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | the node, its inputs, outputs and getters; the types it reports |
//! | `comm_rules.rs` | the CiA 301 rules of the communication objects on SDO writes |
//! | `configure.rs` | the services (re)configured from the dictionary at boot and on writes |
//! | `errors.rs` | error register 0x1001, pre-defined error field 0x1003, EMCY |
//! | `drain.rs` | each service's frames and events moved into the node's queues |
//!
//! # What the node does by itself
//!
//! | trigger | reaction |
//! |---|---|
//! | [`power_on`](CanopenNode::power_on) | every object at its EDS default; NMT initialising; after the boot delay the boot-up message and pre-operational |
//! | NMT reset node (0x81) | objects 0x2000..=0x9FFF and 0x1000..=0x1FFF back to their defaults; initialising; boot-up after the boot delay |
//! | NMT reset communication (0x82) | objects 0x1000..=0x1FFF back to their defaults; initialising; boot-up after the boot delay |
//! | NMT start / stop / pre-operational | the state; PDOs run only while operational, SDO and SYNC in pre-operational and operational, EMCY is not sent while stopped |
//! | write of 0x1017 | new heartbeat producer time, next heartbeat one period later |
//! | write of 0x1016:n | the heartbeat consumer is rebuilt from all entries; monitoring of a node starts with its first heartbeat |
//! | heartbeat of a monitored node missing | EMCY 0x8130 (error register bit 4), [`NodeEvent::HeartbeatLost`] |
//! | write of 0x1005, 0x1006, 0x1007, 0x1019 | the SYNC consumer is reconfigured |
//! | write of 0x1015 (if the EDS has it) | new EMCY inhibit time (100 us units) |
//! | write of 0x1014 | bit 31 set disables EMCY, clear enables it |
//! | RPDO of the wrong length | EMCY 0x8210 (shorter, not processed) or 0x8220 (longer, processed) |
//! | RPDO deadline (event timer) missed | EMCY 0x8250 |
//!
//! # What it refuses (SDO aborts), beyond the object dictionary's own rules
//!
//! The object dictionary checks existence, access, length, range and the PDO rules
//! ([`crate::pdo::rules`], registered by [`ObjectDictionary::from_eds`]); the node adds the CiA 301 rules of the communication objects:
//!
//! | write | refused when | abort |
//! |---|---|---|
//! | 0x1003:00 | value other than 0 (only clearing the error history is allowed) | 0x06090030 |
//! | 0x1005 | bit 30 set (this device cannot produce SYNC) or an ID other than 11 bits | 0x06090030 |
//! | 0x1014 | a CAN-ID other than 0x80 + node ID (the EMCY COB-ID cannot move here) | 0x06090030 |
//! | 0x1016:n | another entry already monitors the same node with a non-zero time | 0x06040043 |
//! | 0x1019 | 0x1006 is not 0 (CiA 301: change the counter only with SYNC stopped) | 0x08000022 |
//! | 0x1019 | value 1 (no valid counter overflow) | 0x06090030 |
//!
//! The application's [`WriteGuard`] is consulted after these.
//!
//! # Method kinds and poll order
//!
//! - inputs: [`handle_frame`](CanopenNode::handle_frame) (returns [`Handled::Sync`] for a
//!   SYNC, after which the application updates its process inputs and calls
//!   [`process_sync`](CanopenNode::process_sync)), [`handle_timeout`](CanopenNode::handle_timeout);
//! - mutators: [`power_on`](CanopenNode::power_on), [`signal_emcy`](CanopenNode::signal_emcy),
//!   [`clear_error`](CanopenNode::clear_error), [`notify_changed`](CanopenNode::notify_changed),
//!   [`set_heartbeat_muted`](CanopenNode::set_heartbeat_muted), [`od_mut`](CanopenNode::od_mut);
//! - outputs, after every input, in this order: [`poll_transmit`](CanopenNode::poll_transmit)
//!   until `None`, [`poll_timeout`](CanopenNode::poll_timeout),
//!   [`poll_event`](CanopenNode::poll_event) until `None`;

use std::collections::VecDeque;

use crate::emcy::EmcyProducer;
use crate::heartbeat::HeartbeatConsumer;
use crate::nmt::{NmtSlave, NmtState};
use crate::od::{ObjectDictionary, WriteGuard};
use crate::pdo::{MappingError, PdoEngine, PdoId};
use crate::sdo::{AbortOrigin, SdoServer, ServerConfig};
use crate::sync::{SyncConsumer, SyncConsumerConfig, SyncConsumerEvent};
use crate::{AbortCode, CanId, Duration, Frame, Instant, NodeId};

mod comm_rules;
mod configure;
mod drain;
mod errors;

pub use errors::register_bits;

/// How many heartbeat producers one node can monitor (0x1016 entries).
pub const HEARTBEAT_CONSUMERS: usize = 4;
/// EMCY messages that can wait for the inhibit time.
pub const EMCY_QUEUE: usize = 8;
/// Events kept when the application does not poll (the oldest are dropped beyond this).
pub const EVENT_CAPACITY: usize = 256;

/// Settings of a [`CanopenNode`] that are not in its object dictionary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeConfig {
    /// Power-on (or NMT reset) to the boot-up message (`simulation.boot_delay_ms`).
    pub boot_delay: Duration,
    /// SDO server timeouts.
    pub sdo: ServerConfig,
}

impl Default for NodeConfig {
    fn default() -> Self {
        Self {
            boot_delay: Duration::from_millis(200),
            sdo: ServerConfig::default(),
        }
    }
}

/// What a frame was to this node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handled {
    /// Not for this node, or not processed in its present state.
    Ignored,
    /// Consumed (NMT, SDO, RPDO, a monitored heartbeat).
    Consumed,
    /// A SYNC this node acts on: update the process inputs in the object dictionary, then
    /// call [`CanopenNode::process_sync`] with this counter.
    Sync { counter: Option<u8> },
}

/// Why the node's objects went back to their defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ResetKind {
    /// Power-on (or a power cycle): every object.
    PowerOn,
    /// NMT reset node: application (0x2000..=0x9FFF) and communication objects.
    Node,
    /// NMT reset communication: communication objects (0x1000..=0x1FFF) only.
    Communication,
}

/// Where an object write came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WriteSource {
    /// An SDO download.
    Sdo,
    /// An RPDO (`at_sync`: a synchronous RPDO applied at a SYNC).
    Rpdo { at_sync: bool },
}

/// What the node reports to its application.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeEvent {
    /// The objects were restored ([`ResetKind`]); the application re-initialises and may
    /// write its power-on values (its "non-volatile memory") into the dictionary now.
    Reset(ResetKind),
    /// The boot-up message went out; the node is pre-operational.
    BootUp,
    /// The NMT state changed.
    NmtChanged { from: NmtState, to: NmtState },
    /// `index:sub` was written from the network.
    Written {
        index: u16,
        sub: u8,
        source: WriteSource,
    },
    /// An SDO transfer was aborted (a refusal of this node or an abort of the client).
    SdoAborted {
        index: u16,
        sub: u8,
        code: AbortCode,
        origin: AbortOrigin,
    },
    /// A monitored heartbeat producer went silent (EMCY 0x8130 was signalled).
    HeartbeatLost { node: NodeId, timeout: Duration },
    /// A lost heartbeat producer is back.
    HeartbeatResumed { node: NodeId },
    /// An RPDO with the wrong length arrived (EMCY 0x8210 / 0x8220 signalled).
    PdoLength {
        pdo: PdoId,
        expected: u8,
        received: u8,
    },
    /// An RPDO deadline passed (EMCY 0x8250 signalled).
    RpdoTimeout { pdo: PdoId },
    /// A valid PDO's mapping does not compile; the PDO is inactive.
    PdoMisconfigured { pdo: PdoId, error: MappingError },
}

/// The service that produced an outgoing frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TxKind {
    /// The boot-up message.
    BootUp,
    /// A heartbeat.
    Heartbeat,
    /// An SDO response.
    Sdo,
    /// A TPDO (`sync`: sampled at a SYNC).
    Tpdo { sync: bool },
    /// An EMCY message.
    Emcy,
}

/// A frame to send, with the service that produced it (the fault injector needs it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outgoing {
    pub kind: TxKind,
    pub frame: Frame,
}

/// One CANopen device. See the [module documentation](self).
#[derive(Debug)]
pub struct CanopenNode {
    id: NodeId,
    config: NodeConfig,
    od: ObjectDictionary,
    nmt: NmtSlave,
    sdo: SdoServer,
    pdo: PdoEngine,
    emcy: EmcyProducer<EMCY_QUEUE>,
    sync: SyncConsumer,
    heartbeats: HeartbeatConsumer<HEARTBEAT_CONSUMERS>,
    powered: bool,
    boot_at: Option<Instant>,
    emcy_enabled: bool,
    heartbeat_muted: bool,
    /// Error register bits held by each active error (code, bits), newest last.
    active_errors: Vec<(u16, u8)>,
    rpdos_since_sync: u32,
    tx: VecDeque<Outgoing>,
    events: VecDeque<NodeEvent>,
    dropped_events: u64,
    emcy_overflows: u64,
}

impl CanopenNode {
    /// A node with dictionary `od` (its defaults are the power-on values), not powered.
    pub fn new(id: NodeId, od: ObjectDictionary, config: NodeConfig) -> Self {
        let pdo = PdoEngine::new(&od);
        Self {
            id,
            config,
            nmt: NmtSlave::new(id, Duration::ZERO),
            sdo: SdoServer::new(id, config.sdo),
            pdo,
            emcy: EmcyProducer::new(id, Duration::ZERO),
            sync: SyncConsumer::new(SyncConsumerConfig::default())
                .expect("the default SYNC consumer configuration (no counter) is valid"),
            heartbeats: HeartbeatConsumer::new(),
            od,
            powered: false,
            boot_at: None,
            emcy_enabled: true,
            heartbeat_muted: false,
            active_errors: Vec::with_capacity(8),
            rpdos_since_sync: 0,
            tx: VecDeque::with_capacity(32),
            events: VecDeque::with_capacity(EVENT_CAPACITY),
            dropped_events: 0,
            emcy_overflows: 0,
        }
    }

    // ---- mutators ------------------------------------------------------------------------

    /// Power on (or power cycle): every object back to its EDS default, the services reset,
    /// NMT initialising; the boot-up message follows after the boot delay.
    /// [`NodeEvent::Reset`]`(PowerOn)` is queued first.
    pub fn power_on(&mut self, now: Instant) {
        self.od.restore_defaults(0x0000..=0xFFFF);
        self.nmt = NmtSlave::new(self.id, Duration::ZERO);
        self.heartbeat_muted = false;
        self.restart(now, ResetKind::PowerOn);
    }

    /// Power off: nothing is received or sent until [`power_on`](Self::power_on).
    pub fn power_off(&mut self) {
        self.powered = false;
        self.boot_at = None;
        self.nmt = NmtSlave::new(self.id, Duration::ZERO);
        self.pdo.set_operational(false, &self.od);
        self.sdo.reset();
        self.tx.clear();
    }

    pub(super) fn restart(&mut self, now: Instant, kind: ResetKind) {
        self.powered = true;
        self.sdo.reset();
        self.pdo.set_operational(false, &self.od);
        self.heartbeats = HeartbeatConsumer::new();
        self.emcy = EmcyProducer::new(self.id, Duration::ZERO);
        self.active_errors.clear();
        self.rpdos_since_sync = 0;
        self.tx.clear();
        self.boot_at = Some(now + self.config.boot_delay);
        self.push_event(NodeEvent::Reset(kind));
    }

    pub(super) fn boot(&mut self, now: Instant) {
        self.boot_at = None;
        self.configure_from_od(now);
        if self.nmt.boot(now).is_ok() {
            self.push_event(NodeEvent::BootUp);
        }
        self.drain_nmt(now);
        self.pump(now);
    }

    /// The application changed `index:sub`: event-driven TPDOs mapping it are scheduled.
    pub fn notify_changed(&mut self, now: Instant, index: u16, sub: u8) {
        self.notify_changed_all(now, &[(index, sub)]);
    }

    /// The application changed these objects together: each event-driven TPDO mapping any
    /// of them is scheduled once.
    pub fn notify_changed_all(&mut self, now: Instant, objects: &[(u16, u8)]) {
        for &(index, sub) in objects {
            self.pdo.notify_changed(index, sub);
        }
        self.pump(now);
    }

    /// Schedule event-driven (or type 0) TPDO `number`.
    pub fn request_transmit(&mut self, now: Instant, number: u16) -> bool {
        let done = self.pdo.request_transmit(number);
        self.pump(now);
        done
    }

    /// Stop (or resume) sending heartbeats while everything else goes on (a fault:
    /// "heartbeat stop"). The boot-up message is not affected.
    pub fn set_heartbeat_muted(&mut self, muted: bool) {
        self.heartbeat_muted = muted;
    }

    /// The dictionary, for the application (trusted access, no network rules).
    pub fn od_mut(&mut self) -> &mut ObjectDictionary {
        &mut self.od
    }

    // ---- inputs --------------------------------------------------------------------------

    /// Feed a received frame. `guard` is the application's say on SDO writes (see the
    /// [module docs](self) for the node's own rules, checked first).
    pub fn handle_frame<G: WriteGuard + ?Sized>(
        &mut self,
        now: Instant,
        frame: &Frame,
        guard: &mut G,
    ) -> Handled {
        if !self.powered || self.nmt.state() == NmtState::Initialising {
            return Handled::Ignored;
        }
        let id = frame.id();
        if id == CanId::std(0x000) {
            self.nmt.handle_frame(now, frame);
            self.drain_nmt(now);
            self.pump(now);
            return Handled::Consumed;
        }
        let state = self.nmt.state();
        // Heartbeats of monitored producers (error control works in every state but
        // initialising).
        if let CanId::Standard(raw) = id
            && (0x701..=0x77F).contains(&raw)
        {
            self.heartbeats.handle_frame(now, frame);
            self.drain_heartbeats(now);
            self.pump(now);
            return Handled::Consumed;
        }
        if state.allows_sync_emcy() && id == self.sync.config().cob_id {
            self.sync.handle_frame(now, frame);
            let mut sync = None;
            while let Some(e) = self.sync.poll_event() {
                if let SyncConsumerEvent::Sync { counter } = e {
                    sync = Some(counter);
                }
            }
            return match sync {
                Some(counter) => Handled::Sync { counter },
                None => Handled::Consumed,
            };
        }
        if state.allows_sdo() && id == self.sdo.rx_id() {
            let mut access = comm_rules::NodeAccess {
                node: self.id,
                od: &mut self.od,
                guard,
            };
            self.sdo.handle_frame(now, frame, &mut access);
            self.drain_sdo(now);
            self.pump(now);
            return Handled::Consumed;
        }
        if state == NmtState::Operational && self.pdo.handle_frame(now, frame, &mut self.od) {
            self.drain_pdo(now);
            self.pump(now);
            return Handled::Consumed;
        }
        Handled::Ignored
    }

    /// Run the PDOs of a SYNC ([`Handled::Sync`]): synchronous TPDOs are sampled from the
    /// dictionary (update the process inputs first) and queued; synchronous RPDOs latched
    /// since the previous SYNC are written into the dictionary ([`NodeEvent::Written`]).
    /// Returns how many RPDOs were written since the previous SYNC (at this SYNC or on
    /// reception, for event-driven RPDOs).
    pub fn process_sync(&mut self, now: Instant, counter: Option<u8>) -> u32 {
        self.pdo.handle_sync(now, counter, &mut self.od);
        self.drain_pdo(now);
        self.pump(now);
        core::mem::take(&mut self.rpdos_since_sync)
    }

    /// Time passed: boot, heartbeats, SDO timeouts, event timers, EMCY inhibit, heartbeat
    /// consumer deadlines.
    pub fn handle_timeout(&mut self, now: Instant) {
        if !self.powered {
            return;
        }
        if self.boot_at.is_some_and(|t| t <= now) {
            self.boot(now);
        }
        self.nmt.handle_timeout(now);
        self.sdo.handle_timeout(now);
        self.drain_sdo(now);
        self.pdo.handle_timeout(now, &self.od);
        self.drain_pdo(now);
        self.emcy.handle_timeout(now);
        self.sync.handle_timeout(now);
        while self.sync.poll_event().is_some() {}
        if self.nmt.state() != NmtState::Initialising {
            self.heartbeats.handle_timeout(now);
            self.drain_heartbeats(now);
        }
        self.pump(now);
    }

    // ---- outputs -------------------------------------------------------------------------

    /// The next frame to send.
    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.poll_outgoing().map(|o| o.frame)
    }

    /// The next frame to send, with the service it comes from.
    pub fn poll_outgoing(&mut self) -> Option<Outgoing> {
        self.tx.pop_front()
    }

    /// The next deadline of any service (boot, heartbeat, SDO, PDO timers, EMCY inhibit,
    /// SYNC and heartbeat monitoring).
    pub fn poll_timeout(&self) -> Option<Instant> {
        use crate::time::earliest;
        if !self.powered {
            return None;
        }
        let mut t = self.boot_at;
        t = earliest(t, self.nmt.poll_timeout());
        t = earliest(t, self.sdo.poll_timeout());
        t = earliest(t, self.pdo.poll_timeout());
        t = earliest(t, self.emcy.poll_timeout());
        t = earliest(t, self.sync.poll_timeout());
        if self.nmt.state() != NmtState::Initialising {
            t = earliest(t, self.heartbeats.poll_timeout());
        }
        t
    }

    /// The next event for the application.
    pub fn poll_event(&mut self) -> Option<NodeEvent> {
        self.events.pop_front()
    }

    // ---- getters -------------------------------------------------------------------------

    pub fn id(&self) -> NodeId {
        self.id
    }

    pub fn config(&self) -> &NodeConfig {
        &self.config
    }

    pub fn od(&self) -> &ObjectDictionary {
        &self.od
    }

    pub fn nmt_state(&self) -> NmtState {
        self.nmt.state()
    }

    pub fn is_powered(&self) -> bool {
        self.powered
    }

    /// When the boot-up message is due (while initialising).
    pub fn boot_due(&self) -> Option<Instant> {
        self.boot_at
    }

    pub fn heartbeat_period(&self) -> Duration {
        self.nmt.heartbeat_period()
    }

    pub fn is_heartbeat_muted(&self) -> bool {
        self.heartbeat_muted
    }

    /// The PDO engine (mappings and parameters in force).
    pub fn pdo(&self) -> &PdoEngine {
        &self.pdo
    }

    /// The error register 0x1001.
    pub fn error_register(&self) -> u8 {
        self.od.get_u8(0x1001, 0).unwrap_or(0)
    }

    /// The active error codes, oldest first.
    pub fn active_errors(&self) -> impl Iterator<Item = u16> + '_ {
        self.active_errors.iter().map(|(c, _)| *c)
    }

    /// Events dropped because the application did not poll.
    pub fn dropped_events(&self) -> u64 {
        self.dropped_events
    }

    // ---- internals -----------------------------------------------------------------------

    pub(super) fn push_event(&mut self, e: NodeEvent) {
        if self.events.len() >= EVENT_CAPACITY {
            self.events.pop_front();
            self.dropped_events += 1;
        }
        self.events.push_back(e);
    }

    pub(super) fn push_tx(&mut self, kind: TxKind, frame: Frame) {
        self.tx.push_back(Outgoing { kind, frame });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::od::NoGuard;

    const EDS: &str = include_str!("../../../../config/drive.eds");

    fn node() -> CanopenNode {
        let id = NodeId::new(1).unwrap();
        let od = ObjectDictionary::from_eds_str(EDS, id).unwrap();
        CanopenNode::new(id, od, NodeConfig::default())
    }

    /// Power on and run to the boot-up message; returns the time after boot.
    fn booted(n: &mut CanopenNode) -> Instant {
        n.power_on(Instant::ZERO);
        let t = n.poll_timeout().expect("the boot-up is due");
        n.handle_timeout(t);
        t
    }

    fn sdo(n: &mut CanopenNode, now: Instant, data: [u8; 8]) -> Frame {
        let req = Frame::from_array(CanId::std(0x601), data);
        assert_eq!(n.handle_frame(now, &req, &mut NoGuard), Handled::Consumed);
        n.poll_transmit().expect("an SDO response")
    }

    #[test]
    fn power_on_resets_then_boots_after_the_boot_delay() {
        let mut n = node();
        assert_eq!(n.poll_timeout(), None, "not powered");
        n.power_on(Instant::ZERO);
        assert_eq!(n.poll_event(), Some(NodeEvent::Reset(ResetKind::PowerOn)));
        assert_eq!(
            n.poll_timeout(),
            Some(Instant::ZERO + Duration::from_millis(200))
        );
        assert_eq!(n.poll_transmit(), None);
        let t = n.poll_timeout().unwrap();
        n.handle_timeout(t);
        let boot = n.poll_outgoing().unwrap();
        assert_eq!(boot.kind, TxKind::BootUp);
        assert_eq!(boot.frame, Frame::from_array(CanId::std(0x701), [0x00]));
        assert_eq!(n.nmt_state(), NmtState::PreOperational);
        assert_eq!(n.poll_event(), Some(NodeEvent::BootUp));
    }

    #[test]
    fn frames_before_boot_are_ignored() {
        let mut n = node();
        n.power_on(Instant::ZERO);
        let start = Frame::from_array(CanId::std(0x000), [0x01, 0x01]);
        assert_eq!(
            n.handle_frame(Instant::ZERO, &start, &mut NoGuard),
            Handled::Ignored
        );
    }

    #[test]
    fn sdo_write_of_0x1017_starts_the_heartbeat_and_is_reported() {
        let mut n = node();
        let t = booted(&mut n);
        while n.poll_event().is_some() {}
        while n.poll_transmit().is_some() {}
        let resp = sdo(&mut n, t, [0x2B, 0x17, 0x10, 0x00, 100, 0, 0, 0]);
        assert_eq!(resp.data(), &[0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0]);
        assert_eq!(n.heartbeat_period(), Duration::from_millis(100));
        assert_eq!(
            n.poll_event(),
            Some(NodeEvent::Written {
                index: 0x1017,
                sub: 0,
                source: WriteSource::Sdo
            })
        );
        assert_eq!(n.poll_timeout(), Some(t + Duration::from_millis(100)));
    }

    #[test]
    fn communication_rules_refuse_before_the_guard() {
        let mut n = node();
        let t = booted(&mut n);
        while n.poll_transmit().is_some() {}
        // 0x1003:00 may only be cleared.
        let resp = sdo(&mut n, t, [0x2F, 0x03, 0x10, 0x00, 1, 0, 0, 0]);
        assert_eq!(resp.data()[0], 0x80);
        assert_eq!(
            u32::from_le_bytes(resp.data()[4..8].try_into().unwrap()),
            AbortCode::ValueRange.code()
        );
        // The EMCY COB-ID cannot move.
        let resp = sdo(&mut n, t, [0x23, 0x14, 0x10, 0x00, 0x82, 0, 0, 0]);
        assert_eq!(resp.data()[0], 0x80);
    }

    #[test]
    fn nmt_start_then_sync_is_handed_to_the_application() {
        let mut n = node();
        let t = booted(&mut n);
        while n.poll_event().is_some() {}
        let start = Frame::from_array(CanId::std(0x000), [0x01, 0x01]);
        assert_eq!(n.handle_frame(t, &start, &mut NoGuard), Handled::Consumed);
        assert_eq!(n.nmt_state(), NmtState::Operational);
        assert_eq!(
            n.poll_event(),
            Some(NodeEvent::NmtChanged {
                from: NmtState::PreOperational,
                to: NmtState::Operational
            })
        );
        let sync = Frame::new(CanId::std(0x080), &[]).unwrap();
        assert_eq!(
            n.handle_frame(t, &sync, &mut NoGuard),
            Handled::Sync { counter: None }
        );
    }

    #[test]
    fn an_emcy_sets_the_register_and_the_error_field_and_its_reset_clears_them() {
        let mut n = node();
        let t = booted(&mut n);
        while n.poll_transmit().is_some() {}
        n.signal_emcy(t, 0x2310, [0; 5]);
        let emcy = n.poll_outgoing().unwrap();
        assert_eq!(emcy.kind, TxKind::Emcy);
        assert_eq!(emcy.frame.id(), CanId::std(0x081));
        assert_eq!(&emcy.frame.data()[..3], &[0x10, 0x23, 0x03]);
        assert_eq!(n.error_register(), 0x03);
        assert_eq!(n.od().get_u32(0x1003, 1), Ok(0x2310));
        assert_eq!(n.active_errors().collect::<Vec<_>>(), [0x2310]);
        n.clear_error(t + Duration::from_millis(1), Some(0x2310));
        assert_eq!(n.error_register(), 0);
        assert_eq!(n.active_errors().count(), 0);
    }
}
