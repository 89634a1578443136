//! The device-side PDO engine: TPDO producer and RPDO consumer (CiA 301 7.2.2, 7.3.4,
//! 7.5.2.35-38), sans-IO.
//!
//! The engine does not own the object dictionary: every input takes it as a parameter, and
//! the engine recompiles its mappings whenever [`ObjectDictionary::pdo_generation`] moves
//! (an SDO write, or the application, changed a PDO parameter). Compiling never allocates.
//!
//! # Methods
//!
//! - **inputs**: [`set_operational`](PdoEngine::set_operational) (NMT state),
//!   [`handle_sync`](PdoEngine::handle_sync), [`handle_frame`](PdoEngine::handle_frame),
//!   [`handle_timeout`](PdoEngine::handle_timeout);
//! - **mutators** (application events): [`notify_changed`](PdoEngine::notify_changed),
//!   [`request_transmit`](PdoEngine::request_transmit);
//! - **outputs**, in this order after every input: [`poll_transmit`](PdoEngine::poll_transmit)
//!   until `None`, then [`poll_timeout`](PdoEngine::poll_timeout), then
//!   [`poll_event`](PdoEngine::poll_event) until `None`;
//! - **getters**: mappings and parameters in force.
//!
//! # Timing rules implemented
//!
//! PDOs are produced and consumed only while operational (CiA 301 7.3.2.2.3).
//!
//! TPDOs, by transmission type:
//! - 0: sampled and sent at the SYNC after an application event
//!   ([`notify_changed`](PdoEngine::notify_changed) / [`request_transmit`](PdoEngine::request_transmit)).
//! - 1..=240 (n): sampled and sent at every n-th SYNC. Counting starts with the first SYNC
//!   after the PDO became active, which transmits; when the SYNC carries a counter
//!   (0x1019 > 0) and the SYNC start value (:06) is non-zero, counting starts instead with
//!   the SYNC whose counter equals the start value.
//! - 252: sampled at each SYNC, sent on RTR. 253: sampled and sent on RTR.
//! - 254/255: sent on an application event or when the event timer (:05, ms) elapses, at
//!   least the inhibit time (:03, 100 us) after the previous transmission; the event timer
//!   restarts with each transmission. Entering operational (or creating the PDO while
//!   operational) counts as an event, so the master gets the initial values.
//! - Any type answers an RTR unless COB-ID bit 30 is set.
//!
//! Synchronous TPDOs are sampled in `handle_sync`: update the process inputs in the object
//! dictionary before calling it.
//!
//! RPDOs: an RPDO of type 0..=240 is latched on reception and written into the object
//! dictionary at the next SYNC (CiA 301 7.3.4: "a target received between two SYNCs takes
//! effect at the next SYNC"); an RPDO of type 254/255 is written at once. Either way a
//! [`PdoEvent::RpdoWritten`] says which objects were written and which changed. A shorter
//! RPDO than mapped is not processed; a longer one is processed from its first bytes; both
//! raise [`PdoEvent::RpdoLength`] with the EMCY code to send (0x8210 / 0x8220). An event
//! timer on an RPDO is a deadline: after the first reception, a gap longer than it raises
//! [`PdoEvent::RpdoTimeout`] (EMCY 0x8250) once.

use super::comm::{CommParams, TransmissionType};
use super::mapping::{CompiledMapping, FieldMask, MappingError};
use super::{PdoId, PdoKind};
use crate::frame::{CanId, Frame};
use crate::od::ObjectDictionary;
use crate::time::{Instant, earliest};

/// Capacity of the event queue; the oldest event is dropped (and counted) on overflow.
pub const EVENT_CAPACITY: usize = 32;

/// What the PDO engine reports to the device application.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum PdoEvent {
    /// An RPDO's objects were written into the object dictionary: at a SYNC for
    /// synchronous RPDOs (`at_sync`), on reception otherwise. The masks index the fields of
    /// [`PdoEngine::rpdo_mapping`]; `changed` is the subset whose value differs.
    RpdoWritten {
        pdo: PdoId,
        written: FieldMask,
        changed: FieldMask,
        at_sync: bool,
    },
    /// An RPDO arrived with a length other than its mapping's.
    RpdoLength {
        pdo: PdoId,
        expected: u8,
        received: u8,
    },
    /// The RPDO deadline (event timer) elapsed without a reception.
    RpdoTimeout { pdo: PdoId },
    /// A valid PDO's mapping does not compile against the dictionary; the PDO is inactive.
    Misconfigured { pdo: PdoId, error: MappingError },
}

impl PdoEvent {
    /// The EMCY error code CiA 301 assigns (table 21): 0x8210 PDO not processed due to
    /// length error, 0x8220 PDO length exceeded, 0x8250 RPDO timeout.
    pub const fn emcy_code(&self) -> Option<u16> {
        match *self {
            PdoEvent::RpdoLength {
                expected, received, ..
            } => Some(if received < expected { 0x8210 } else { 0x8220 }),
            PdoEvent::RpdoTimeout { .. } => Some(0x8250),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
struct Active {
    comm: CommParams,
    mapping: CompiledMapping,
    id: CanId,
}

#[derive(Clone, Copy, Debug)]
struct Sample {
    data: [u8; 8],
    len: u8,
}

impl Sample {
    fn of(active: &Active, od: &ObjectDictionary) -> Sample {
        let mut data = [0u8; 8];
        let len = active.mapping.encode_from_od(od, &mut data) as u8;
        Sample { data, len }
    }
    fn frame(&self, id: CanId) -> Option<Frame> {
        Frame::new(id, &self.data[..self.len as usize]).ok()
    }
}

#[derive(Debug)]
struct Tpdo {
    pdo: PdoId,
    active: Option<Active>,
    error: Option<MappingError>,
    started: bool,
    count: u8,
    pending: bool,
    ready: Option<Sample>,
    rtr_sample: Option<Sample>,
    last_tx: Option<Instant>,
    event_deadline: Option<Instant>,
}

impl Tpdo {
    fn reset(&mut self, operational: bool) {
        self.started = false;
        self.count = 0;
        self.ready = None;
        self.rtr_sample = None;
        self.last_tx = None;
        self.event_deadline = None;
        self.pending = operational
            && self
                .active
                .as_ref()
                .is_some_and(|a| a.comm.transmission_type.is_event_driven());
    }
    fn transmitted(&mut self, now: Instant) {
        self.last_tx = Some(now);
        if let Some(a) = &self.active
            && a.comm.transmission_type.is_event_driven()
        {
            self.event_deadline = a.comm.event_period().map(|p| now + p);
        }
    }
}

#[derive(Debug)]
struct Rpdo {
    pdo: PdoId,
    active: Option<Active>,
    error: Option<MappingError>,
    latched: Option<Sample>,
    deadline: Option<Instant>,
}

#[derive(Debug, Default)]
struct Events {
    queue: heapless::Deque<PdoEvent, EVENT_CAPACITY>,
    dropped: u32,
}

impl Events {
    fn push(&mut self, e: PdoEvent) {
        if self.queue.is_full() {
            self.queue.pop_front();
            self.dropped = self.dropped.wrapping_add(1);
        }
        let _ = self.queue.push_back(e);
    }
}

/// The device's TPDO producer and RPDO consumer. See the [module documentation](self).
#[derive(Debug)]
pub struct PdoEngine {
    tpdos: Vec<Tpdo>,
    rpdos: Vec<Rpdo>,
    generation: Option<u32>,
    operational: bool,
    events: Events,
}

fn load(od: &ObjectDictionary, pdo: PdoId) -> Result<Option<Active>, MappingError> {
    let comm = CommParams::read(od, pdo).map_err(|_| MappingError::CommRecord {
        index: pdo.comm_index(),
    })?;
    if !comm.cob_id.is_valid() {
        return Ok(None);
    }
    let Some(id) = comm.cob_id.can_id() else {
        return Ok(None);
    };
    let mapping = CompiledMapping::read(od, pdo)?;
    if mapping.is_empty() {
        return Ok(None);
    }
    Ok(Some(Active { comm, mapping, id }))
}

impl PdoEngine {
    /// An engine for every PDO communication record present in `od` (0x1400..=0x15FF,
    /// 0x1800..=0x19FF). Starts not operational.
    pub fn new(od: &ObjectDictionary) -> Self {
        let mut tpdos = Vec::new();
        let mut rpdos = Vec::new();
        for obj in od.objects() {
            match PdoId::from_index(obj.index()) {
                Some((pdo, super::PdoParam::Communication)) if pdo.kind == PdoKind::Tpdo => tpdos
                    .push(Tpdo {
                        pdo,
                        active: None,
                        error: None,
                        started: false,
                        count: 0,
                        pending: false,
                        ready: None,
                        rtr_sample: None,
                        last_tx: None,
                        event_deadline: None,
                    }),
                Some((pdo, super::PdoParam::Communication)) => rpdos.push(Rpdo {
                    pdo,
                    active: None,
                    error: None,
                    latched: None,
                    deadline: None,
                }),
                _ => {}
            }
        }
        let mut engine = PdoEngine {
            tpdos,
            rpdos,
            generation: None,
            operational: false,
            events: Events::default(),
        };
        engine.refresh(od);
        engine
    }

    fn refresh(&mut self, od: &ObjectDictionary) {
        let generation = od.pdo_generation();
        if self.generation == Some(generation) {
            return;
        }
        self.generation = Some(generation);
        let operational = self.operational;
        let events = &mut self.events;
        let mut reload =
            |pdo: PdoId, active: &mut Option<Active>, error: &mut Option<MappingError>| {
                let (new, err) = match load(od, pdo) {
                    Ok(a) => (a, None),
                    Err(e) => (None, Some(e)),
                };
                if err != *error {
                    if let Some(e) = err {
                        events.push(PdoEvent::Misconfigured { pdo, error: e });
                    }
                    *error = err;
                }
                if new != *active {
                    *active = new;
                    true
                } else {
                    false
                }
            };
        for t in &mut self.tpdos {
            if reload(t.pdo, &mut t.active, &mut t.error) {
                t.reset(operational);
            }
        }
        for r in &mut self.rpdos {
            if reload(r.pdo, &mut r.active, &mut r.error) {
                r.latched = None;
                r.deadline = None;
            }
        }
    }

    // ---- inputs --------------------------------------------------------------------------

    /// Enter (`true`) or leave NMT operational. Either way all PDO timing restarts; entering
    /// schedules one transmission of each event-driven TPDO.
    pub fn set_operational(&mut self, operational: bool, od: &ObjectDictionary) {
        self.refresh(od);
        self.operational = operational;
        for t in &mut self.tpdos {
            t.reset(operational);
        }
        for r in &mut self.rpdos {
            r.latched = None;
            r.deadline = None;
        }
    }

    /// A SYNC was received (`counter`: its counter byte, if 0x1019 > 0). Samples the
    /// synchronous TPDOs (then [`poll_transmit`](Self::poll_transmit) sends them) and writes
    /// the latched synchronous RPDOs into `od`.
    pub fn handle_sync(&mut self, now: Instant, counter: Option<u8>, od: &mut ObjectDictionary) {
        let _ = now;
        self.refresh(od);
        if !self.operational {
            return;
        }
        for t in &mut self.tpdos {
            let Some(a) = &t.active else { continue };
            match a.comm.transmission_type {
                TransmissionType::SyncAcyclic if t.pending => {
                    t.pending = false;
                    t.ready = Some(Sample::of(a, od));
                }
                TransmissionType::SyncCyclic(n) => {
                    if !t.started {
                        let start = a.comm.sync_start;
                        if let Some(c) = counter
                            && start != 0
                            && c != start
                        {
                            continue;
                        }
                        t.started = true;
                        t.count = 0;
                    }
                    if t.count == 0 {
                        t.ready = Some(Sample::of(a, od));
                    }
                    t.count += 1;
                    if t.count >= n {
                        t.count = 0;
                    }
                }
                TransmissionType::SyncRtr => t.rtr_sample = Some(Sample::of(a, od)),
                _ => {}
            }
        }
        for r in &mut self.rpdos {
            let (Some(a), Some(s)) = (&r.active, r.latched.take()) else {
                continue;
            };
            if let Ok((written, changed)) = a.mapping.decode_into_od(od, &s.data[..s.len as usize])
            {
                self.events.push(PdoEvent::RpdoWritten {
                    pdo: r.pdo,
                    written,
                    changed,
                    at_sync: true,
                });
            }
        }
    }

    /// A frame was received; returns whether it was a PDO of this device (an RPDO, or an RTR
    /// for one of its TPDOs).
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame, od: &mut ObjectDictionary) -> bool {
        self.refresh(od);
        if !self.operational {
            return false;
        }
        let id = frame.id();
        if frame.is_remote() {
            for t in &mut self.tpdos {
                let Some(a) = &t.active else { continue };
                if a.id != id {
                    continue;
                }
                if a.comm.cob_id.rtr_allowed() {
                    match a.comm.transmission_type {
                        TransmissionType::SyncRtr => {
                            if let Some(s) = t.rtr_sample.take() {
                                t.ready = Some(s);
                            }
                        }
                        _ => t.ready = Some(Sample::of(a, od)),
                    }
                }
                return true;
            }
            return false;
        }
        for r in &mut self.rpdos {
            let Some(a) = &r.active else { continue };
            if a.id != id {
                continue;
            }
            let data = frame.data();
            let expected = a.mapping.byte_len();
            if data.len() != expected {
                self.events.push(PdoEvent::RpdoLength {
                    pdo: r.pdo,
                    expected: expected as u8,
                    received: data.len() as u8,
                });
                if data.len() < expected {
                    return true;
                }
            }
            if let Some(p) = a.comm.event_period() {
                r.deadline = Some(now + p);
            }
            if a.comm.transmission_type.is_synchronous() {
                let mut s = Sample {
                    data: [0; 8],
                    len: expected as u8,
                };
                s.data[..expected].copy_from_slice(&data[..expected]);
                r.latched = Some(s);
            } else if let Ok((written, changed)) = a.mapping.decode_into_od(od, data) {
                self.events.push(PdoEvent::RpdoWritten {
                    pdo: r.pdo,
                    written,
                    changed,
                    at_sync: false,
                });
            }
            return true;
        }
        false
    }

    /// Time passed: fires elapsed event timers (TPDO) and deadlines (RPDO).
    pub fn handle_timeout(&mut self, now: Instant, od: &ObjectDictionary) {
        self.refresh(od);
        if !self.operational {
            return;
        }
        for t in &mut self.tpdos {
            if t.event_deadline.is_some_and(|d| d <= now) {
                t.event_deadline = None;
                t.pending = true;
            }
        }
        for r in &mut self.rpdos {
            if r.deadline.is_some_and(|d| d <= now) {
                r.deadline = None;
                self.events.push(PdoEvent::RpdoTimeout { pdo: r.pdo });
            }
        }
    }

    // ---- mutators ------------------------------------------------------------------------

    /// The application changed `index:sub`: every TPDO of type 0, 254 or 255 mapping it is
    /// scheduled (type 0 for the next SYNC).
    pub fn notify_changed(&mut self, index: u16, sub: u8) {
        for t in &mut self.tpdos {
            if let Some(a) = &t.active {
                let tt = a.comm.transmission_type;
                let eventful = tt == TransmissionType::SyncAcyclic || tt.is_event_driven();
                if eventful && a.mapping.position(index, sub).is_some() {
                    t.pending = true;
                }
            }
        }
    }

    /// Schedule TPDO `number` (types 0, 254, 255); returns whether it is active with such a
    /// type.
    pub fn request_transmit(&mut self, number: u16) -> bool {
        for t in &mut self.tpdos {
            if t.pdo.number() == number
                && let Some(a) = &t.active
            {
                let tt = a.comm.transmission_type;
                if tt == TransmissionType::SyncAcyclic || tt.is_event_driven() {
                    t.pending = true;
                    return true;
                }
            }
        }
        false
    }

    // ---- outputs -------------------------------------------------------------------------

    /// The next TPDO frame to send now: sampled synchronous and RTR frames first, by PDO
    /// number, then event-driven ones whose inhibit time has passed.
    pub fn poll_transmit(&mut self, now: Instant, od: &ObjectDictionary) -> Option<Frame> {
        self.refresh(od);
        if !self.operational {
            return None;
        }
        for t in &mut self.tpdos {
            let Some(s) = t.ready.take() else { continue };
            let Some(id) = t.active.as_ref().map(|a| a.id) else {
                continue;
            };
            t.transmitted(now);
            return s.frame(id);
        }
        for t in &mut self.tpdos {
            let Some(a) = &t.active else { continue };
            if !t.pending || !a.comm.transmission_type.is_event_driven() {
                continue;
            }
            let allowed = t.last_tx.is_none_or(|last| now >= last + a.comm.inhibit());
            if allowed {
                let s = Sample::of(a, od);
                let id = a.id;
                t.pending = false;
                t.transmitted(now);
                return s.frame(id);
            }
        }
        None
    }

    /// The next instant at which [`handle_timeout`](Self::handle_timeout) or
    /// [`poll_transmit`](Self::poll_transmit) has work: an event timer, an RPDO deadline, or
    /// the end of an inhibit time holding back a pending TPDO.
    pub fn poll_timeout(&self) -> Option<Instant> {
        if !self.operational {
            return None;
        }
        let mut next = None;
        for t in &self.tpdos {
            let Some(a) = &t.active else { continue };
            next = earliest(next, t.event_deadline);
            if t.pending && a.comm.transmission_type.is_event_driven() {
                next = earliest(next, t.last_tx.map(|l| l + a.comm.inhibit()));
            }
        }
        for r in &self.rpdos {
            next = earliest(next, r.deadline);
        }
        next
    }

    /// The next event.
    pub fn poll_event(&mut self) -> Option<PdoEvent> {
        self.events.queue.pop_front()
    }

    // ---- getters -------------------------------------------------------------------------

    pub fn is_operational(&self) -> bool {
        self.operational
    }
    /// Events dropped because the queue was full.
    pub fn events_dropped(&self) -> u32 {
        self.events.dropped
    }
    /// The mapping of RPDO `number`, if it is active.
    pub fn rpdo_mapping(&self, number: u16) -> Option<&CompiledMapping> {
        self.rpdos
            .iter()
            .find(|r| r.pdo.number() == number)?
            .active
            .as_ref()
            .map(|a| &a.mapping)
    }
    /// The mapping of TPDO `number`, if it is active.
    pub fn tpdo_mapping(&self, number: u16) -> Option<&CompiledMapping> {
        self.tpdos
            .iter()
            .find(|t| t.pdo.number() == number)?
            .active
            .as_ref()
            .map(|a| &a.mapping)
    }
    /// The communication parameters in force for `pdo`, if it is active.
    pub fn params(&self, pdo: PdoId) -> Option<CommParams> {
        let active = match pdo.kind {
            PdoKind::Tpdo => self.tpdos.iter().find(|t| t.pdo == pdo)?.active.as_ref(),
            PdoKind::Rpdo => self.rpdos.iter().find(|r| r.pdo == pdo)?.active.as_ref(),
        };
        active.map(|a| a.comm)
    }
    /// The objects named by the masks of an [`PdoEvent::RpdoWritten`].
    pub fn rpdo_objects(
        &self,
        pdo: PdoId,
        mask: FieldMask,
    ) -> impl Iterator<Item = (u16, u8)> + '_ {
        self.rpdo_mapping(pdo.number())
            .into_iter()
            .flat_map(move |m| m.objects(mask))
    }
}
