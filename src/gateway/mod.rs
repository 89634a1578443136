//! The gateway as a sans-IO state machine: start-up, the SYNC cycle, and the safety reactions.
//!
//! Like the protocol core it drives, [`Gateway`] never touches a socket or a clock:
//!
//! - **inputs**: [`handle_frame`](Gateway::handle_frame), [`handle_timeout`](Gateway::handle_timeout),
//!   [`handle_bus_event`](Gateway::handle_bus_event);
//! - **mutators**: [`request_stop`](Gateway::request_stop) (SIGINT/SIGTERM: controlled stop);
//! - **outputs**, polled in this order after every input: [`poll_transmit`](Gateway::poll_transmit),
//!   [`poll_timeout`](Gateway::poll_timeout), [`poll_event`](Gateway::poll_event);
//! - **getters**: [`phase`](Gateway::phase), [`outcome`](Gateway::outcome), [`stats`](Gateway::stats).
//!
//! The same machine runs on the real-time thread over SocketCAN, in the lockstep harness with
//! the in-process simulator over the in-memory bus, and over vcan against `hil-sim`.
//!
//! # Phases
//!
//! 1. **Boot**: NMT reset communication to all, then wait for the boot-up (stamped after the
//!    reset) of every configured node (`canopen.boot_timeout_ms`; the fault names the missing
//!    nodes).
//! 2. **Configure**: per node, by SDO: identity (0x1000 profile, 0x1018 vendor and product)
//!    against the configuration, the PDO mappings by the CiA 301 procedure, the mode (CSV for
//!    chains 1-3, CST for chain 4), the interpolation period, the rated torque, heartbeats both
//!    ways, the abort-connection reaction, and the mode display read back. A drive described
//!    by its vendor's EDS (`canopen.drive.eds`) is not written where the EDS forbids it, its
//!    rated torque is read, its fixed PDO mappings verified, its units checked, and its
//!    reference established (homing by SDO) before its cyclic mode is set (`plan.rs`,
//!    docs/canopen.md "Real drives").
//! 3. **Start**: NMT start; every node must report operational in its heartbeat.
//! 4. **Enable**: SYNC runs; the CiA 402 sequencers bring every drive to operation enabled
//!    (targets zero).
//! 5. **Run**: per SYNC: collect the TPDOs, run the law, send all four RPDOs in the same period.
//! 6. **Ramp** (controlled stop): the law brings its reference to rest, then the drives are
//!    disabled. **SafeStop** (after a fault): quick stop of every drive, then disable.
//!
//! # Timing of a cycle
//!
//! SYNC k goes out at t_k. The drives answer with the actual values sampled at t_k. When every
//! drive's synchronous TPDOs are in (lockstep), or at 3/4 of the period (paced), the law runs
//! and the RPDOs go out; they take effect at SYNC k+1. In lockstep the next SYNC waits for
//! the commands (never earlier than t_k + period), so a run gives the same commands whatever
//! the transport's latency: over the in-memory bus, over vcan and on replay.
//!
//! # Files
//!
//! This file holds the type and its public methods (in the order above). The machine behind
//! them is split by phase: `startup.rs` (the tables built from the configuration; boot,
//! configure, NMT start), `cycle.rs` (SYNC, TPDOs in, the law, RPDOs out, the record),
//! `safety.rs` (faults, the controlled and the safe stop, the limits, lost nodes, deadlines);
//! `bus.rs` the reactions to bus states and link faults;
//! `io.rs` holds what goes in and out besides frames, `law_seam.rs` the [`CycleLaw`] seam,
//! `plan.rs` the start-up SDO plans, `process.rs` the process data and drive units.

mod bus;
mod cycle;
mod error;
mod fault;
mod io;
mod law_seam;
mod plan;
mod process;
mod safety;
mod startup;

pub use error::SetupError;
pub use fault::{BusLoss, ChainSet, GatewayFault, HomingFailure};
pub use io::{
    CycleRecord, GatewayEvent, GatewayStats, Outcome, Pacing, Phase, Settings, VisionStatus,
    Warning,
};
pub use law_seam::{ChainTrace, CycleLaw, DriveSample, LawFault, LawInput, LawOutput, PoseSample};
pub use process::DriveUnits;

use canopen::cia402::ShutdownKind;
use canopen::emcy::EmcyConsumer;
use canopen::heartbeat::{HeartbeatConsumer, HeartbeatProducer};
use canopen::nmt::NmtMaster;
use canopen::{Duration, Frame, Instant};

use cycle::{DriveIo, OpenCycle, VisionIo};
use startup::NodeSlot;

/// The gateway state machine (see the module docs).
#[derive(Debug)]
pub struct Gateway<L: CycleLaw> {
    settings: Settings,
    law: L,
    /// Scaling of each chain's drive.
    units: [DriveUnits; 4],
    /// Motor angle of each chain at the home pose (rad): added to the position actual.
    home_rad: [f64; 4],
    mm_to_rad: f64,
    /// The mechanism, for the workspace check of the measured pose every motion cycle.
    geometry: mechanism::Geometry,
    /// The software limits of the sliders and the workspace margin (`safety.rs`).
    limits: safety::PositionLimits,
    phase: Phase,
    phase_since: Instant,
    /// Lockstep: how long the plant has stood still in the run, the cycles' waits for their
    /// TPDOs past their period (see [`plant_time`](Self::plant_time)).
    stalled: Duration,
    /// [`plant_time`](Self::plant_time) when the phase began.
    phase_since_plant: Instant,
    nodes: Vec<NodeSlot>,
    /// Every standard COB-ID the gateway takes in (sorted): its nodes' EMCY, SDO responses
    /// and heartbeats, and their TPDOs. Any other frame is foreign (see `safety.rs`).
    cob_ids: Vec<u16>,
    drives: Vec<DriveIo>,
    vision: VisionIo,
    nmt: NmtMaster<8>,
    hb: HeartbeatConsumer<8>,
    hb_tx: HeartbeatProducer,
    emcy: EmcyConsumer,
    started: bool,
    /// When the NMT reset communication went out (`settings.reset_at_start`): a node counts as
    /// present only by a boot-up stamped after it (docs/canopen.md, start-up).
    reset_at: Option<Instant>,
    next_sync: Option<Instant>,
    open: Option<OpenCycle>,
    sync_count: u64,
    motion_cycle: u64,
    outcome: Option<Outcome>,
    /// A start-up failure held while a homing drive switches its power stage off.
    startup_failure: Option<GatewayFault>,
    stop_requested: bool,
    /// Plain bus errors since the last warning about them (`bus.rs`).
    bus_errors: bus::BusErrorWindow,
    stats: GatewayStats,
    tx: heapless::Deque<Frame, 128>,
    events: heapless::Deque<GatewayEvent, 128>,
}

impl<L: CycleLaw> Gateway<L> {
    // ----- getters -------------------------------------------------------------------------

    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// How the run ended, once [`Phase::Done`].
    pub fn outcome(&self) -> Option<&Outcome> {
        self.outcome.as_ref()
    }
    pub fn stats(&self) -> GatewayStats {
        self.stats
    }
    /// The SYNC period (`canopen.cycle_us`).
    pub fn cycle(&self) -> canopen::Duration {
        self.settings.cycle
    }
    /// Paced or lockstep.
    pub fn pacing(&self) -> Pacing {
        self.settings.pacing
    }
    pub fn law(&self) -> &L {
        &self.law
    }
    pub fn law_mut(&mut self) -> &mut L {
        &mut self.law
    }
    /// Every standard COB-ID the gateway takes in, sorted: what a kernel CAN filter may pass
    /// (each with the mask 0x7FF and neither the EFF nor the RTR flag). Every other frame is
    /// ignored and counted in [`GatewayStats::foreign_frames`], except the EMCY of an
    /// unconfigured node (`safety.foreign_emcy`).
    pub fn cob_ids(&self) -> &[u16] {
        &self.cob_ids
    }
    /// Kernel CAN acceptance filters (`CAN_RAW_FILTER`) for a SocketCAN shell: standard data
    /// frames on [`cob_ids`](Self::cob_ids), plus every node's EMCY (0x080-0x0FF) so that
    /// `safety.foreign_emcy` still sees a foreign emergency. Extended and remote frames never
    /// pass. Allocates: call it before the cycle runs.
    pub fn kernel_filters(&self) -> Vec<canbus::Filter> {
        let emcy = canbus::Filter::masked(canopen::CanId::std(0x080), 0x780).data_only();
        let mut f = vec![emcy];
        f.extend(
            self.cob_ids
                .iter()
                .filter(|&&c| !(0x080..=0x0FF).contains(&c))
                .map(|&c| canbus::Filter::id(canopen::CanId::std(c)).data_only()),
        );
        f
    }
    /// The scaling of the drive of `chain` (1..4).
    pub fn units(&self, chain: u8) -> DriveUnits {
        self.units[usize::from(chain.clamp(1, 4) - 1)]
    }

    // ----- mutators ------------------------------------------------------------------------

    /// A controlled stop (SIGINT/SIGTERM): the reference is brought to rest over
    /// `safety.stop_ramp_s`, then the drives are disabled. Before the cycle runs, start-up is
    /// abandoned with nothing enabled.
    pub fn request_stop(&mut self, now: Instant) {
        self.stop_requested = true;
        match self.phase {
            Phase::Boot | Phase::Configure | Phase::Start => {
                self.finish(now, Outcome::Stopped);
            }
            Phase::Enable => self.safe_stop(now, ShutdownKind::DisableOperation, Outcome::Stopped),
            Phase::Run => {
                self.law
                    .request_stop(self.motion_cycle, self.settings.stop_ramp_s);
                self.set_phase(now, Phase::Ramp);
            }
            Phase::Ramp | Phase::SafeStop | Phase::Done => {}
        }
    }

    // ----- inputs --------------------------------------------------------------------------

    /// A frame from the bus, stamped `now`. A frame the gateway does not take in (of a node
    /// the configuration does not name, an extended or a remote frame) changes nothing but
    /// [`GatewayStats::foreign_frames`]; an EMCY of such a node is a warning, or a fault under
    /// `safety.foreign_emcy = "stop"`.
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        self.ensure_started(now);
        if !self.admit(now, frame) {
            self.process(now);
            return;
        }
        self.nmt.handle_frame(now, frame);
        self.hb.handle_frame(now, frame);
        self.emcy.handle_frame(now, frame);
        for n in &mut self.nodes {
            if n.sdo.handle_frame(now, frame) {
                break;
            }
        }
        self.handle_pdo(now, frame);
        let complete = self
            .drives
            .iter()
            .all(|d| d.gone() || d.received & d.expected == d.expected);
        if self.open.is_some() && complete && self.settings.pacing == Pacing::Lockstep {
            self.compute(now);
        }
        self.process(now);
    }

    /// Time has reached `now` (at least the last [`poll_timeout`](Self::poll_timeout)).
    pub fn handle_timeout(&mut self, now: Instant) {
        self.ensure_started(now);
        self.hb_tx.handle_timeout(now);
        self.hb.handle_timeout(now);
        for n in &mut self.nodes {
            n.sdo.handle_timeout(now);
        }
        if self.next_sync.is_some_and(|t| now >= t) && self.open.is_none() {
            self.send_sync(now);
        }
        if self.open.is_some_and(|open| now >= open.compute_by) {
            self.compute(now);
        }
        self.process(now);
    }

    /// A bus-state event of the bus on `iface` (the shell drains [`canbus::Bus::poll_event`]
    /// after every receive and hands each event here, `now` its stamp or later). `bus` is
    /// the index of the `[[canopen.bus]]` the event is of ([`canbus::Bus::event_bus`]);
    /// `None` on one bus, or for an event the shell cannot put on one bus: it is then taken
    /// as of every bus. Bus-off or link down in the run: the drives on that bus left to their
    /// heartbeat consumers, every other drive quick-stopped, the run ends with
    /// [`GatewayFault::BusLost`]; before the cycle runs the start-up is abandoned. Error-warning, error-passive, overflows and bus errors
    /// are warnings (bus errors at most one a second, counted in
    /// [`GatewayStats::bus_errors`]); a restart or link-up never resumes the run. See
    /// docs/canopen.md, "Bus states and link faults".
    pub fn handle_bus_event(
        &mut self,
        now: Instant,
        iface: canbus::IfaceName,
        bus: Option<u8>,
        event: &canbus::BusEvent,
    ) {
        self.ensure_started(now);
        self.on_bus_event(now, iface, bus, event);
        self.process(now);
    }

    // ----- outputs -------------------------------------------------------------------------

    pub fn poll_transmit(&mut self) -> Option<Frame> {
        if let Some(f) = self.tx.pop_front() {
            return Some(f);
        }
        if let Some(f) = self.nmt.poll_transmit() {
            return Some(f);
        }
        if let Some(f) = self.hb_tx.poll_transmit() {
            return Some(f);
        }
        self.nodes.iter_mut().find_map(|n| n.sdo.poll_transmit())
    }

    pub fn poll_timeout(&self) -> Option<Instant> {
        if self.phase == Phase::Done {
            return None;
        }
        let mut t = canopen::time::earliest(self.hb_tx.poll_timeout(), self.hb.poll_timeout());
        for n in &self.nodes {
            t = canopen::time::earliest(t, n.sdo.poll_timeout());
            t = canopen::time::earliest(t, n.retry_at);
        }
        t = canopen::time::earliest(t, self.phase_deadline());
        t = canopen::time::earliest(t, self.next_sync);
        t = canopen::time::earliest(t, self.open.map(|o| o.compute_by));
        if !self.started {
            t = Some(Instant::ZERO);
        }
        t
    }

    pub fn poll_event(&mut self) -> Option<GatewayEvent> {
        self.events.pop_front()
    }

    // ----- the machine (start-up, cycle, safety: in their files) -------------------------

    pub(super) fn emit(&mut self, ev: GatewayEvent) {
        if self.events.is_full() {
            self.events.pop_front();
        }
        let _ = self.events.push_back(ev);
    }

    pub(super) fn warn(&mut self, now: Instant, warning: Warning) {
        self.emit(GatewayEvent::Warning { at: now, warning });
    }

    pub(super) fn set_phase(&mut self, now: Instant, phase: Phase) {
        if self.phase != phase {
            self.phase = phase;
            self.phase_since = now;
            self.phase_since_plant = self.plant_time(now);
            self.emit(GatewayEvent::PhaseChanged { at: now, phase });
        }
    }

    /// The clock of the drives' sequencers and of the enable and safe-stop deadlines. In
    /// lockstep the plant moves only with SYNC, so a cycle that waits for its TPDOs past its
    /// period (a TPDO lost on a bus, [`Settings::lockstep_tpdo_timeout`]) stops this clock for
    /// as long, the open cycle's wait so far included: a wait of 2 s for a lost TPDO does not
    /// eat a 1 s safe-state timeout before the disable commands go out. Paced, and in every
    /// lockstep cycle whose TPDOs come in time, it is `now`.
    pub(super) fn plant_time(&self, now: Instant) -> Instant {
        let stalled = self.stalled + self.open_cycle_stall(now);
        Instant::from_micros(now.as_micros().saturating_sub(stalled.as_micros()))
    }

    /// How long the open lockstep cycle has waited past its period at `now` (zero when paced,
    /// with no cycle open, or within the period): the plant stood still for it.
    fn open_cycle_stall(&self, now: Instant) -> Duration {
        match self.open {
            Some(open) if self.settings.pacing == Pacing::Lockstep => {
                now - (open.at + self.settings.cycle)
            }
            _ => Duration::ZERO,
        }
    }

    /// How long the phase may last, on [`plant_time`](Self::plant_time).
    fn phase_timeout(&self) -> Option<Duration> {
        let s = &self.settings;
        match self.phase {
            Phase::Boot | Phase::Start => Some(s.boot_timeout),
            Phase::Enable => Some(s.enable_timeout + s.enable_timeout),
            Phase::SafeStop => Some(s.safe_state_timeout),
            _ => None,
        }
    }

    /// Whether the phase has timed out at `now`.
    pub(super) fn phase_timed_out(&self, now: Instant) -> bool {
        self.phase_timeout()
            .is_some_and(|t| self.plant_time(now) >= self.phase_since_plant + t)
    }

    /// When the phase times out, for the timer: `None` while a lockstep cycle is open (its
    /// wait stops the plant's clock; the deadline is looked at again when it computes).
    fn phase_deadline(&self) -> Option<Instant> {
        if self.settings.pacing == Pacing::Lockstep && self.open.is_some() {
            return None;
        }
        let t = self.phase_timeout()?;
        // No cycle open: plant time is `now - stalled`.
        Some(self.phase_since_plant + t + self.stalled)
    }

    /// Drains the services' events and moves the phases on.
    fn process(&mut self, now: Instant) {
        self.drain_services(now);
        self.advance_startup(now);
        self.check_deadlines(now);
    }
}
