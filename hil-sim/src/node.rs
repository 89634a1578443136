//! A generic CANopen device: object dictionary, NMT slave with heartbeat producer, SDO
//! server, PDO engine, EMCY producer, SYNC consumer and heartbeat consumer, wired together
//! the way CiA 301 wires them. Sans-IO: frames and time in, frames, one deadline and events
//! out. [`VirtualDrive`](crate::drive::VirtualDrive) and
//! [`VisionNode`](crate::vision::VisionNode) are a [`CanopenNode`] plus their application.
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
//! ([`canopen::pdo::rules`]); the node adds the CiA 301 rules of the communication objects:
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
//! - getters: [`od`](CanopenNode::od), [`nmt_state`](CanopenNode::nmt_state), ...

use std::collections::VecDeque;

use canopen::emcy::{EmcyProducer, ErrorCode, ErrorRegister};
use canopen::heartbeat::{HeartbeatConsumer, HeartbeatEvent};
use canopen::nmt::{NmtSlave, NmtSlaveEvent, NmtState};
use canopen::od::{ObjectDictionary, WriteGuard};
use canopen::pdo::{MappingError, PdoEngine, PdoEvent, PdoId};
use canopen::sdo::{AbortOrigin, SdoServer, ServerConfig, ServerEvent};
use canopen::sync::{SyncConsumer, SyncConsumerConfig, SyncConsumerEvent};
use canopen::{AbortCode, CanId, Duration, Frame, Instant, NodeId, ObjectAccess};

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

/// The CiA 301 rules of the communication objects, then the application's guard.
struct NodeAccess<'a, G: ?Sized> {
    node: NodeId,
    od: &'a mut ObjectDictionary,
    guard: &'a mut G,
}

impl<G: WriteGuard + ?Sized> ObjectAccess for NodeAccess<'_, G> {
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, AbortCode> {
        self.od.read(index, sub, buf)
    }

    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        // The dictionary's own checks first, so the standard's order of abort codes holds.
        self.od.check_write(index, sub, data)?;
        communication_rules(self.node, self.od, index, sub, data)?;
        self.od.write_with(index, sub, data, self.guard)
    }
}

fn le_u32(data: &[u8]) -> u32 {
    let mut b = [0u8; 4];
    for (d, s) in b.iter_mut().zip(data) {
        *d = *s;
    }
    u32::from_le_bytes(b)
}

fn communication_rules(
    node: NodeId,
    od: &ObjectDictionary,
    index: u16,
    sub: u8,
    data: &[u8],
) -> Result<(), AbortCode> {
    let value = le_u32(data);
    match (index, sub) {
        (0x1003, 0) if value != 0 => Err(AbortCode::ValueRange),
        (0x1005, 0)
            if value & (1 << 30) != 0 || value & (1 << 29) != 0 || value & 0x1FFF_F800 != 0 =>
        {
            Err(AbortCode::ValueRange)
        }
        (0x1014, 0)
            if value & 0x7FF != 0x80 + u32::from(node.get()) || value & 0x3FFF_F800 != 0 =>
        {
            Err(AbortCode::ValueRange)
        }
        (0x1016, n) if n > 0 => {
            let new_node = (value >> 16) & 0xFF;
            if value & 0xFFFF == 0 || new_node == 0 || new_node > 127 {
                return Ok(());
            }
            let count = od.get_u8(0x1016, 0).unwrap_or(0);
            for other in 1..=count {
                if other == n {
                    continue;
                }
                let raw = od.get_u32(0x1016, other).unwrap_or(0);
                if raw & 0xFFFF != 0 && (raw >> 16) & 0xFF == new_node {
                    return Err(AbortCode::ParameterIncompatible);
                }
            }
            Ok(())
        }
        (0x1019, 0) => {
            if od.get_u32(0x1006, 0).unwrap_or(0) != 0 {
                Err(AbortCode::DeviceState)
            } else if value == 1 {
                Err(AbortCode::ValueRange)
            } else {
                Ok(())
            }
        }
        _ => Ok(()),
    }
}

/// The error register bits an error code belongs to (CiA 301 7.5.2.2, by error class):
/// always bit 0 (generic), plus current (2xxx), voltage (3xxx), temperature (4xxx),
/// communication (81xx, 82xx), device profile (other 8xxx, motion) or manufacturer (FFxx).
pub const fn register_bits(code: u16) -> u8 {
    let class = match code >> 12 {
        0x2 => ErrorRegister::CURRENT,
        0x3 => ErrorRegister::VOLTAGE,
        0x4 => ErrorRegister::TEMPERATURE,
        0x8 if code >> 8 == 0x81 || code >> 8 == 0x82 => ErrorRegister::COMMUNICATION,
        0x8 => ErrorRegister::DEVICE_PROFILE,
        0xF if code >> 8 == 0xFF => ErrorRegister::MANUFACTURER,
        _ => 0,
    };
    class | ErrorRegister::GENERIC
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

    fn restart(&mut self, now: Instant, kind: ResetKind) {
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

    fn boot(&mut self, now: Instant) {
        self.boot_at = None;
        self.configure_from_od(now);
        if self.nmt.boot(now).is_ok() {
            self.push_event(NodeEvent::BootUp);
        }
        self.drain_nmt(now);
        self.pump(now);
    }

    /// Read the communication objects into the services (at boot).
    fn configure_from_od(&mut self, now: Instant) {
        let period = self.od.get_u16(0x1017, 0).unwrap_or(0);
        self.nmt
            .set_heartbeat_period(now, Duration::from_millis(u64::from(period)));
        self.configure_sync();
        self.configure_heartbeat_consumer();
        if let Ok(inhibit) = self.od.get_u16(0x1015, 0) {
            self.emcy.set_inhibit_100us(inhibit);
        }
        self.emcy_enabled = self
            .od
            .get_u32(0x1014, 0)
            .map_or(true, |v| v & (1 << 31) == 0);
    }

    fn configure_sync(&mut self) {
        let cob = self.od.get_u32(0x1005, 0).unwrap_or(0x80);
        let micros = |index| {
            let v = self.od.get_u32(index, 0).unwrap_or(0);
            (v != 0).then(|| Duration::from_micros(u64::from(v)))
        };
        let config = SyncConsumerConfig {
            cob_id: CanId::std((cob & 0x7FF) as u16),
            period: micros(0x1006),
            window: micros(0x1007),
            overflow: self.od.get_u8(0x1019, 0).unwrap_or(0),
        };
        if self.sync.reconfigure(config).is_err() {
            // A counter overflow the consumer refuses (the OD's range allows it): no counter.
            let _ = self.sync.reconfigure(SyncConsumerConfig {
                overflow: 0,
                ..config
            });
        }
    }

    fn configure_heartbeat_consumer(&mut self) {
        self.heartbeats = HeartbeatConsumer::new();
        let count = self.od.get_u8(0x1016, 0).unwrap_or(0);
        for sub in 1..=count {
            if let Ok(raw) = self.od.get_u32(0x1016, sub) {
                let _ = self.heartbeats.monitor_entry(raw);
            }
        }
    }

    /// Signal an error: error register (0x1001) gets the bits of `code`
    /// ([`register_bits`]), the pre-defined error field 0x1003 records it, and an EMCY goes
    /// out (unless NMT stopped or 0x1014 bit 31 is set).
    pub fn signal_emcy(&mut self, now: Instant, code: u16, manufacturer: [u8; 5]) {
        let bits = register_bits(code);
        if !self.active_errors.iter().any(|(c, _)| *c == code) {
            self.active_errors.push((code, bits));
        }
        self.record_error(code);
        let register = self.update_register();
        if self.may_send_emcy()
            && self
                .emcy
                .signal(now, ErrorCode::from_raw(code), register, manufacturer)
                .is_err()
        {
            self.emcy_overflows += 1;
        }
        self.pump(now);
    }

    /// The error `code` is gone: its register bits are cleared and an EMCY "error reset"
    /// (0x0000) with the remaining register goes out. `None` clears every active error.
    pub fn clear_error(&mut self, now: Instant, code: Option<u16>) {
        let before = self.active_errors.len();
        match code {
            Some(c) => self.active_errors.retain(|(e, _)| *e != c),
            None => self.active_errors.clear(),
        }
        if self.active_errors.len() == before {
            return;
        }
        let register = self.update_register();
        if self.may_send_emcy() && self.emcy.reset(now, register).is_err() {
            self.emcy_overflows += 1;
        }
        self.pump(now);
    }

    fn may_send_emcy(&self) -> bool {
        self.emcy_enabled
            && self.powered
            && matches!(
                self.nmt.state(),
                NmtState::PreOperational | NmtState::Operational
            )
    }

    fn update_register(&mut self) -> ErrorRegister {
        let bits = self.active_errors.iter().fold(0u8, |acc, (_, b)| acc | b);
        let _ = self.od.set_u8(0x1001, 0, bits);
        ErrorRegister(bits)
    }

    /// Push `code` onto the pre-defined error field 0x1003 (newest at :01).
    fn record_error(&mut self, code: u16) {
        let Some(obj) = self.od.object(0x1003) else {
            return;
        };
        let capacity = obj.subs().filter(|s| s.sub() > 0).count() as u8;
        if capacity == 0 {
            return;
        }
        for sub in (2..=capacity).rev() {
            if let Ok(v) = self.od.get_u32(0x1003, sub - 1) {
                let _ = self.od.set_u32(0x1003, sub, v);
            }
        }
        let _ = self.od.set_u32(0x1003, 1, u32::from(code));
        let n = self.od.get_u8(0x1003, 0).unwrap_or(0);
        let _ = self.od.set_u8(0x1003, 0, n.saturating_add(1).min(capacity));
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
            let mut access = NodeAccess {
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
        use canopen::time::earliest;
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

    fn push_event(&mut self, e: NodeEvent) {
        if self.events.len() >= EVENT_CAPACITY {
            self.events.pop_front();
            self.dropped_events += 1;
        }
        self.events.push_back(e);
    }

    fn push_tx(&mut self, kind: TxKind, frame: Frame) {
        self.tx.push_back(Outgoing { kind, frame });
    }

    /// Move every service's frames into the transmit queue, in a fixed order.
    fn pump(&mut self, now: Instant) {
        while let Some(f) = self.nmt.poll_transmit() {
            let boot_up = f.data().first() == Some(&0);
            if boot_up {
                self.push_tx(TxKind::BootUp, f);
            } else if !self.heartbeat_muted {
                self.push_tx(TxKind::Heartbeat, f);
            }
        }
        while let Some(f) = self.sdo.poll_transmit() {
            self.push_tx(TxKind::Sdo, f);
        }
        while let Some(f) = self.emcy.poll_transmit() {
            if self.may_send_emcy() {
                self.push_tx(TxKind::Emcy, f);
            }
        }
        let sync_ids = self.sync_tpdo_ids();
        while let Some(f) = self.pdo.poll_transmit(now, &self.od) {
            let sync = sync_ids.contains(&Some(f.id()));
            self.push_tx(TxKind::Tpdo { sync }, f);
        }
        self.drain_pdo(now);
    }

    /// The CAN-IDs of the active synchronous TPDOs 1..=4.
    fn sync_tpdo_ids(&self) -> [Option<CanId>; 4] {
        [1u16, 2, 3, 4].map(|n| {
            let params = self.pdo.params(PdoId::tpdo(n))?;
            if params.transmission_type.is_synchronous()
                || params.transmission_type == canopen::pdo::TransmissionType::SyncRtr
            {
                params.cob_id.can_id()
            } else {
                None
            }
        })
    }

    fn drain_nmt(&mut self, now: Instant) {
        while let Some(e) = self.nmt.poll_event() {
            match e {
                NmtSlaveEvent::StateChanged { from, to } => {
                    self.pdo
                        .set_operational(to == NmtState::Operational, &self.od);
                    if to == NmtState::Operational {
                        self.rpdos_since_sync = 0;
                    }
                    self.push_event(NodeEvent::NmtChanged { from, to });
                }
                NmtSlaveEvent::ResetNode => {
                    self.od.reset_application();
                    self.od.reset_communication();
                    self.restart(now, ResetKind::Node);
                }
                NmtSlaveEvent::ResetCommunication => {
                    self.od.reset_communication();
                    self.restart(now, ResetKind::Communication);
                }
            }
        }
    }

    fn drain_sdo(&mut self, now: Instant) {
        while let Some(e) = self.sdo.poll_event() {
            match e {
                ServerEvent::Downloaded { index, sub, .. } => {
                    self.on_written(now, index, sub, WriteSource::Sdo);
                }
                ServerEvent::Aborted {
                    index,
                    sub,
                    code,
                    origin,
                } => self.push_event(NodeEvent::SdoAborted {
                    index,
                    sub,
                    code,
                    origin,
                }),
                ServerEvent::Uploaded { .. } => {}
            }
        }
    }

    fn drain_pdo(&mut self, now: Instant) {
        while let Some(e) = self.pdo.poll_event() {
            match e {
                PdoEvent::RpdoWritten {
                    pdo,
                    written,
                    at_sync,
                    ..
                } => {
                    self.rpdos_since_sync += 1;
                    let mut objects = [(0u16, 0u8); canopen::pdo::MAX_MAPPED];
                    let mut n = 0;
                    for (index, sub) in self.pdo.rpdo_objects(pdo, written) {
                        if n < objects.len() {
                            objects[n] = (index, sub);
                            n += 1;
                        }
                    }
                    for &(index, sub) in &objects[..n] {
                        self.on_written(now, index, sub, WriteSource::Rpdo { at_sync });
                    }
                }
                PdoEvent::RpdoLength {
                    pdo,
                    expected,
                    received,
                } => {
                    if let Some(code) = e.emcy_code() {
                        self.signal_pdo_emcy(now, code);
                    }
                    self.push_event(NodeEvent::PdoLength {
                        pdo,
                        expected,
                        received,
                    });
                }
                PdoEvent::RpdoTimeout { pdo } => {
                    if let Some(code) = e.emcy_code() {
                        self.signal_pdo_emcy(now, code);
                    }
                    self.push_event(NodeEvent::RpdoTimeout { pdo });
                }
                PdoEvent::Misconfigured { pdo, error } => {
                    self.push_event(NodeEvent::PdoMisconfigured { pdo, error });
                }
            }
        }
    }

    /// A communication error that is reported but not held active (CiA 301 leaves the
    /// register to the application; the next valid PDO shows the error is gone).
    fn signal_pdo_emcy(&mut self, now: Instant, code: u16) {
        self.record_error(code);
        let register = ErrorRegister(self.error_register() | register_bits(code));
        if self.may_send_emcy()
            && self
                .emcy
                .signal(now, ErrorCode::from_raw(code), register, [0; 5])
                .is_err()
        {
            self.emcy_overflows += 1;
        }
    }

    fn drain_heartbeats(&mut self, now: Instant) {
        while let Some(e) = self.heartbeats.poll_event() {
            match e {
                HeartbeatEvent::TimedOut { node, timeout, .. } => {
                    let mut data = [0u8; 5];
                    data[0] = node.get();
                    self.signal_emcy(now, 0x8130, data);
                    self.push_event(NodeEvent::HeartbeatLost { node, timeout });
                }
                HeartbeatEvent::Resumed { node, .. } => {
                    self.clear_error(now, Some(0x8130));
                    self.push_event(NodeEvent::HeartbeatResumed { node });
                }
                HeartbeatEvent::Started { .. } | HeartbeatEvent::BootTimeout { .. } => {}
            }
        }
    }

    fn on_written(&mut self, now: Instant, index: u16, sub: u8, source: WriteSource) {
        match index {
            0x1017 => {
                let ms = self.od.get_u16(0x1017, 0).unwrap_or(0);
                self.nmt
                    .set_heartbeat_period(now, Duration::from_millis(u64::from(ms)));
            }
            0x1016 => self.configure_heartbeat_consumer(),
            0x1005 | 0x1006 | 0x1007 | 0x1019 => self.configure_sync(),
            0x1015 => {
                if let Ok(v) = self.od.get_u16(0x1015, 0) {
                    self.emcy.set_inhibit_100us(v);
                }
            }
            0x1014 => {
                self.emcy_enabled = self
                    .od
                    .get_u32(0x1014, 0)
                    .map_or(true, |v| v & (1 << 31) == 0);
            }
            _ => {}
        }
        self.push_event(NodeEvent::Written { index, sub, source });
    }
}
