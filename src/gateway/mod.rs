//! The gateway as a sans-IO state machine: start-up, the SYNC cycle, and the safety reactions.
//!
//! Like the protocol core it drives, [`Gateway`] never touches a socket or a clock:
//!
//! - **inputs**: [`handle_frame`](Gateway::handle_frame), [`handle_timeout`](Gateway::handle_timeout);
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
//! 1. **Boot**: NMT reset communication to all, then wait for a boot-up or heartbeat of every
//!    configured node (`canopen.boot_timeout_ms`; the fault names the missing nodes).
//! 2. **Configure**: per node, by SDO: identity (0x1000 profile, 0x1018 vendor and product)
//!    against the configuration, the PDO mappings by the CiA 301 procedure, the mode (CSV for
//!    chains 1-3, CST for chain 4), the interpolation period, the rated torque, heartbeats both
//!    ways, the abort-connection reaction, and the mode display read back.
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

mod fault;
pub mod law;
mod plan;
mod process;

pub use fault::GatewayFault;
pub use law::{ChainTrace, CycleLaw, DriveSample, LawError, LawInput, LawOutput, PoseSample};
pub use process::DriveUnits;

use canopen::cia402::{
    Mode, Sequencer, SequencerConfig, SequencerStatus, ShutdownKind, State, Statusword,
};
use canopen::emcy::{EmcyConsumer, EmcyEvent};
use canopen::heartbeat::{HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer};
use canopen::nmt::{NmtMaster, NmtMasterEvent, NmtState, Target};
use canopen::od::Value;
use canopen::sdo::{ClientConfig, ClientEvent, RequestId, SdoClient};
use canopen::wire::sync::SyncRepr;
use canopen::{Duration, Frame, Instant, NodeId};
use hilgate_config::{Config, DriveMode};

use plan::{Expect, SdoOp};
use process::{Pdo, Slot, obj};

/// How the cycle is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// SYNC strictly every period; the law runs at 3/4 of the period with whatever arrived.
    RealTime,
    /// The law waits for every drive's TPDOs; the next SYNC waits for the commands.
    Lockstep,
}

/// Where the gateway is (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Boot,
    Configure,
    Start,
    Enable,
    Run,
    Ramp,
    SafeStop,
    Done,
}

/// Why the run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The trajectory (or the configured number of cycles) is complete.
    Completed,
    /// A stop was requested (SIGINT/SIGTERM); the drives were ramped down and disabled.
    Stopped,
    /// A fault; the drives were quick-stopped (or never enabled).
    Faulted(GatewayFault),
}

/// One cycle, as the shell logs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// Motion cycle index (0 at the first cycle of Run), or `None` while enabling/stopping.
    pub motion_cycle: Option<u64>,
    /// SYNC count since the cycle began.
    pub sync: u64,
    pub sync_at: Instant,
    pub computed_at: Instant,
    pub input: LawInput,
    pub output: LawOutput,
    /// Targets sent: velocities (increments/s) of chains 1..3, torque (per mille) of chain 4.
    pub target_velocity: [i32; 3],
    pub target_torque: i16,
    pub controlword: [u16; 4],
    pub statusword: [u16; 4],
    /// Drives whose TPDOs were missing this cycle (bit per chain).
    pub missed: u8,
    pub saturated: bool,
}

/// What the gateway reports.
// `Cycle` is large, and it is the one event of every cycle: boxing it would allocate there.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum GatewayEvent {
    PhaseChanged {
        at: Instant,
        phase: Phase,
    },
    NodeSeen {
        at: Instant,
        node: NodeId,
    },
    NodeConfigured {
        at: Instant,
        node: NodeId,
    },
    DriveEnabled {
        at: Instant,
        chain: u8,
    },
    Cycle(CycleRecord),
    /// Something worth a line in the log that does not stop the run.
    Warning {
        at: Instant,
        text: String,
    },
    Finished {
        at: Instant,
        outcome: Outcome,
    },
}

/// Counters of the whole run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GatewayStats {
    pub syncs: u64,
    pub motion_cycles: u64,
    pub missed_tpdos: u64,
    pub saturations: u64,
    pub sdo_operations: u64,
}

/// Settings derived from the configuration and the run's options.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub cycle: Duration,
    pub pacing: Pacing,
    pub boot_timeout: Duration,
    pub sdo: ClientConfig,
    pub enable_timeout: Duration,
    pub heartbeat_period: Duration,
    pub heartbeat_timeout: Duration,
    pub safe_state_timeout: Duration,
    pub max_following_error_rad: f64,
    pub max_speed_rad_s: f64,
    pub max_missed_cycles: u32,
    pub stop_ramp_s: f64,
    /// Send NMT reset communication to all nodes first (a clean, known start).
    pub reset_at_start: bool,
    /// Stop (controlled) after this many motion cycles.
    pub max_motion_cycles: Option<u64>,
    /// The master's own node ID (its heartbeat).
    pub master_node: NodeId,
    /// Lockstep: how long to wait for a TPDO before giving up.
    pub lockstep_tpdo_timeout: Duration,
}

impl Settings {
    pub fn from_config(c: &Config, pacing: Pacing) -> Settings {
        let co = &c.canopen;
        let mm_to_rad = std::f64::consts::TAU / c.geometry.pitch_mm;
        Settings {
            cycle: Duration::from_micros(co.cycle_us.into()),
            pacing,
            boot_timeout: Duration::from_millis(co.boot_timeout_ms.into()),
            sdo: ClientConfig {
                timeout: Duration::from_millis(co.sdo_timeout_ms.into()),
                retries: co.sdo_retries,
                ..ClientConfig::default()
            },
            enable_timeout: Duration::from_millis(co.enable_timeout_ms.into()),
            heartbeat_period: Duration::from_millis(co.heartbeat_producer_ms.into()),
            heartbeat_timeout: Duration::from_millis(co.heartbeat_consumer_timeout_ms.into()),
            safe_state_timeout: Duration::from_millis(c.safety.safe_state_timeout_ms.into()),
            max_following_error_rad: c.safety.max_following_error_mm * mm_to_rad,
            max_speed_rad_s: c.safety.max_slider_speed_mm_s * mm_to_rad,
            max_missed_cycles: c.safety.max_missed_tpdo_cycles,
            stop_ramp_s: c.safety.stop_ramp_s,
            reset_at_start: true,
            max_motion_cycles: None,
            master_node: NodeId::new(co.master_node_id).unwrap_or(NodeId::new(127).expect("127")),
            lockstep_tpdo_timeout: Duration::from_secs(2),
        }
    }
}

/// A node and its start-up plan.
#[derive(Debug)]
struct NodeSlot {
    id: NodeId,
    sdo: SdoClient<16, 2>,
    plan: Vec<SdoOp>,
    next: usize,
    pending: Option<RequestId>,
    retry_at: Option<Instant>,
    first_try: Option<Instant>,
    present: bool,
    configured: bool,
}

/// A drive's process data and CiA 402 sequencer.
#[derive(Debug)]
struct DriveIo {
    chain: u8,
    node: NodeId,
    mode: DriveMode,
    rpdo: Pdo,
    cw_field: usize,
    target_field: usize,
    tpdos: Vec<Pdo>,
    /// Bit per TPDO that arrives on every SYNC (transmission type 1).
    expected: u8,
    received: u8,
    status: Slot,
    position: Slot,
    velocity: Slot,
    torque: Slot,
    statusword: u16,
    position_inc: i32,
    velocity_inc_s: i32,
    torque_permille: i16,
    missed: u32,
    /// Rebooted or silent: no TPDOs to wait for, no safe state to wait for.
    lost: bool,
    seq: Sequencer,
    controlword: u16,
}

/// The vision node's process data.
#[derive(Debug)]
struct VisionIo {
    tpdos: Vec<Pdo>,
    y: Slot,
    z: Slot,
    beta: Slot,
    frame: Slot,
    raw: [i32; 3],
    sample: Option<PoseSample>,
}

#[derive(Debug, Clone, Copy)]
struct OpenCycle {
    at: Instant,
    compute_by: Instant,
}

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
    phase: Phase,
    phase_since: Instant,
    nodes: Vec<NodeSlot>,
    drives: Vec<DriveIo>,
    vision: VisionIo,
    nmt: NmtMaster<8>,
    hb: HeartbeatConsumer<8>,
    hb_tx: HeartbeatProducer,
    emcy: EmcyConsumer,
    started: bool,
    next_sync: Option<Instant>,
    open: Option<OpenCycle>,
    sync_count: u64,
    motion_cycle: u64,
    outcome: Option<Outcome>,
    stop_requested: bool,
    stats: GatewayStats,
    tx: heapless::Deque<Frame, 128>,
    events: heapless::Deque<GatewayEvent, 128>,
}

impl<L: CycleLaw> Gateway<L> {
    /// A gateway for the network of `config`, running `law`. Allocates its tables here, once.
    pub fn new(config: &Config, settings: Settings, law: L) -> Result<Self, String> {
        let mut nodes = Vec::new();
        let mut drives = Vec::new();
        let seq_cfg = SequencerConfig {
            attempt_timeout: settings.enable_timeout,
            mode_timeout: settings.enable_timeout,
            ..SequencerConfig::default()
        };
        for chain in 1..=4u8 {
            let d = config
                .drive(chain)
                .ok_or_else(|| format!("no drive for chain {chain}"))?;
            let node = NodeId::new(d.node_id).ok_or_else(|| format!("node ID {}", d.node_id))?;
            let set = match d.mode {
                DriveMode::Csv => &config.canopen.pdo.csv,
                DriveMode::Cst => &config.canopen.pdo.cst,
            };
            let target = match d.mode {
                DriveMode::Csv => obj::TARGET_VELOCITY,
                DriveMode::Cst => obj::TARGET_TORQUE,
            };
            let rpdo = set
                .rpdo
                .iter()
                .map(|p| Pdo::compile(d.node_id, p, false))
                .collect::<Result<Vec<_>, _>>()?
                .into_iter()
                .find(|p| p.field(obj::CONTROLWORD, 0).is_some() && p.field(target, 0).is_some())
                .ok_or_else(|| {
                    format!(
                        "chain {chain}: no RPDO maps the controlword and 0x{target:04X} together"
                    )
                })?;
            let tpdos = set
                .tpdo
                .iter()
                .map(|p| Pdo::compile(d.node_id, p, true))
                .collect::<Result<Vec<_>, _>>()?;
            let expected = tpdos
                .iter()
                .enumerate()
                .filter(|(_, p)| p.transmission == 1)
                .fold(0u8, |m, (i, _)| m | 1 << i);
            let cw_field = rpdo.field(obj::CONTROLWORD, 0).unwrap_or(0);
            let target_field = rpdo.field(target, 0).unwrap_or(0);
            drives.push(DriveIo {
                chain,
                node,
                mode: d.mode,
                cw_field,
                target_field,
                status: process::find(&tpdos, obj::STATUSWORD, 0),
                position: process::find(&tpdos, obj::POSITION_ACTUAL, 0),
                velocity: process::find(&tpdos, obj::VELOCITY_ACTUAL, 0),
                torque: process::find(&tpdos, obj::TORQUE_ACTUAL, 0),
                rpdo,
                tpdos,
                expected,
                received: 0,
                statusword: 0,
                position_inc: 0,
                velocity_inc_s: 0,
                torque_permille: 0,
                missed: 0,
                lost: false,
                seq: Sequencer::new(seq_cfg),
                controlword: 0,
            });
            nodes.push(NodeSlot::new(
                node,
                settings.sdo,
                plan::drive_plan(config, chain, node, d.mode, d.vendor_id, d.product_code)?,
            ));
        }
        let v = &config.canopen.vision;
        let vnode = NodeId::new(v.node_id).ok_or_else(|| format!("node ID {}", v.node_id))?;
        let vt = config
            .canopen
            .pdo
            .vision
            .tpdo
            .iter()
            .map(|p| Pdo::compile(v.node_id, p, true))
            .collect::<Result<Vec<_>, _>>()?;
        let vision = VisionIo {
            y: process::find(&vt, obj::VISION_POSE, 1),
            z: process::find(&vt, obj::VISION_POSE, 2),
            beta: process::find(&vt, obj::VISION_POSE, 3),
            frame: process::find(&vt, obj::VISION_FRAME, 0),
            tpdos: vt,
            raw: [0; 3],
            sample: None,
        };
        nodes.push(NodeSlot::new(
            vnode,
            settings.sdo,
            plan::vision_plan(config, vnode)?,
        ));
        let mut nmt = NmtMaster::default();
        for n in &nodes {
            nmt.track(n.id).map_err(|e| e.to_string())?;
        }
        let hb_tx = HeartbeatProducer::new(settings.master_node, settings.heartbeat_period);
        let geometry = config.geometry_si();
        let home = geometry
            .inverse_kinematics(&config.home_pose())
            .and_then(|z| geometry.motor_angles(&z))
            .map_err(|e| format!("home pose: {e}"))?;
        Ok(Gateway {
            units: [1, 2, 3, 4].map(|chain| DriveUnits::of_chain(config, chain)),
            home_rad: [home[0], home[1], home[2], home[3]],
            mm_to_rad: std::f64::consts::TAU / config.geometry.pitch_mm,
            settings,
            law,
            phase: Phase::Boot,
            phase_since: Instant::ZERO,
            nodes,
            drives,
            vision,
            nmt,
            hb: HeartbeatConsumer::default(),
            hb_tx,
            emcy: EmcyConsumer::default(),
            started: false,
            next_sync: None,
            open: None,
            sync_count: 0,
            motion_cycle: 0,
            outcome: None,
            stop_requested: false,
            stats: GatewayStats::default(),
            tx: heapless::Deque::new(),
            events: heapless::Deque::new(),
        })
    }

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
    pub fn law(&self) -> &L {
        &self.law
    }
    pub fn law_mut(&mut self) -> &mut L {
        &mut self.law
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

    /// A frame from the bus, stamped `now`.
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        self.ensure_started(now);
        self.nmt.handle_frame(now, frame);
        self.hb.handle_frame(now, frame);
        self.emcy.handle_frame(now, frame);
        for n in &mut self.nodes {
            if n.sdo.handle_frame(now, frame) {
                break;
            }
        }
        self.handle_pdo(frame);
        let complete = self
            .drives
            .iter()
            .all(|d| d.lost || d.received & d.expected == d.expected);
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

    // ----- the machine ---------------------------------------------------------------------

    fn ensure_started(&mut self, now: Instant) {
        if self.started {
            return;
        }
        self.started = true;
        self.phase_since = now;
        self.hb_tx.boot(now);
        self.hb_tx.set_state(NmtState::Operational);
        if self.settings.reset_at_start {
            let _ = self.nmt.reset_communication(Target::All);
        }
        for n in &self.nodes {
            let _ = self.hb.expect_boot(now, n.id, self.settings.boot_timeout);
        }
        self.emit(GatewayEvent::PhaseChanged {
            at: now,
            phase: Phase::Boot,
        });
    }

    fn emit(&mut self, ev: GatewayEvent) {
        if self.events.is_full() {
            self.events.pop_front();
        }
        let _ = self.events.push_back(ev);
    }

    fn warn(&mut self, now: Instant, text: String) {
        self.emit(GatewayEvent::Warning { at: now, text });
    }

    fn set_phase(&mut self, now: Instant, phase: Phase) {
        if self.phase != phase {
            self.phase = phase;
            self.phase_since = now;
            self.emit(GatewayEvent::PhaseChanged { at: now, phase });
        }
    }

    fn phase_deadline(&self) -> Option<Instant> {
        let s = &self.settings;
        match self.phase {
            Phase::Boot | Phase::Start => Some(self.phase_since + s.boot_timeout),
            Phase::Enable => Some(self.phase_since + s.enable_timeout + s.enable_timeout),
            Phase::SafeStop => Some(self.phase_since + s.safe_state_timeout),
            _ => None,
        }
    }

    fn finish(&mut self, now: Instant, outcome: Outcome) {
        if self.phase == Phase::Done {
            return;
        }
        // Leave the network quiet: no SYNC, every node pre-operational (PDOs off).
        self.next_sync = None;
        self.open = None;
        if matches!(
            self.phase,
            Phase::Enable | Phase::Run | Phase::Ramp | Phase::SafeStop | Phase::Start
        ) {
            let _ = self.nmt.enter_pre_operational(Target::All);
        }
        self.outcome = Some(outcome.clone());
        self.set_phase(now, Phase::Done);
        self.emit(GatewayEvent::Finished { at: now, outcome });
    }

    /// A fault: before the cycle runs nothing is enabled, so stop at once; in the cycle, quick
    /// stop every drive first.
    fn fault(&mut self, now: Instant, fault: GatewayFault) {
        match self.phase {
            Phase::Boot | Phase::Configure | Phase::Start => {
                self.finish(now, Outcome::Faulted(fault))
            }
            Phase::Enable | Phase::Run | Phase::Ramp => {
                self.safe_stop(now, ShutdownKind::QuickStop, Outcome::Faulted(fault))
            }
            Phase::SafeStop => {
                // Already stopping: keep the first fault.
                if !matches!(self.outcome, Some(Outcome::Faulted(_))) {
                    self.outcome = Some(Outcome::Faulted(fault));
                }
            }
            Phase::Done => {}
        }
    }

    fn safe_stop(&mut self, now: Instant, kind: ShutdownKind, outcome: Outcome) {
        for d in &mut self.drives {
            d.seq.shutdown(now, kind);
        }
        self.outcome = Some(outcome);
        self.set_phase(now, Phase::SafeStop);
        if kind == ShutdownKind::QuickStop {
            // Do not wait for the next cycle (its TPDOs may never come): quick stop now, with
            // every target zero. The sequencers take over from the next cycle on.
            for d in &mut self.drives {
                d.controlword = canopen::cia402::Controlword::QUICK_STOP.0;
                let target = match d.mode {
                    DriveMode::Csv => Value::I32(0),
                    DriveMode::Cst => Value::I16(0),
                };
                let cw = Value::U16(d.controlword);
                let frame = process::encode(&d.rpdo, &[(d.cw_field, cw), (d.target_field, target)]);
                let _ = self.tx.push_back(frame);
            }
        }
    }

    /// Marks the drive on `node` lost (rebooted, or its heartbeat timed out).
    fn mark_lost(&mut self, node: NodeId) {
        if let Some(d) = self.drives.iter_mut().find(|d| d.node == node) {
            d.lost = true;
        }
    }

    /// Drains the services' events and moves the phases on.
    fn process(&mut self, now: Instant) {
        while let Some(ev) = self.nmt.poll_event() {
            match ev {
                NmtMasterEvent::BootUp { node, .. } | NmtMasterEvent::Rebooted { node } => {
                    if matches!(self.phase, Phase::Boot) {
                        self.mark_present(now, node);
                    } else if self.phase != Phase::Done {
                        self.mark_lost(node);
                        self.fault(now, GatewayFault::NodeRebooted { node: node.get() });
                    }
                }
                NmtMasterEvent::StateChanged { .. } | NmtMasterEvent::InvalidState { .. } => {}
            }
        }
        while let Some(ev) = self.hb.poll_event() {
            match ev {
                HeartbeatEvent::Started { node, .. } => self.mark_present(now, node),
                HeartbeatEvent::TimedOut { node, timeout, .. } => {
                    if !matches!(self.phase, Phase::Boot | Phase::Configure | Phase::Done) {
                        self.mark_lost(node);
                        self.fault(
                            now,
                            GatewayFault::HeartbeatLost {
                                node: node.get(),
                                timeout_ms: timeout.as_millis(),
                            },
                        );
                    }
                }
                HeartbeatEvent::Resumed { .. } | HeartbeatEvent::BootTimeout { .. } => {}
            }
        }
        while let Some(ev) = self.emcy.poll_event() {
            if let EmcyEvent::Emergency { emcy, .. } = ev {
                let code: u16 = emcy.code.into();
                if matches!(self.phase, Phase::Run | Phase::Ramp) {
                    self.fault(
                        now,
                        GatewayFault::Emergency {
                            node: emcy.node.get(),
                            code,
                            text: emcy.code.description(),
                        },
                    );
                } else {
                    self.warn(now, format!("EMCY from node {}: {}", emcy.node, emcy.code));
                }
            }
        }
        match self.phase {
            Phase::Boot => {
                if self.nodes.iter().all(|n| n.present) {
                    self.set_phase(now, Phase::Configure);
                } else if now >= self.phase_since + self.settings.boot_timeout {
                    let nodes = self
                        .nodes
                        .iter()
                        .filter(|n| !n.present)
                        .map(|n| n.id.get())
                        .collect();
                    let waited_ms = self.settings.boot_timeout.as_millis();
                    self.fault(now, GatewayFault::MissingNodes { nodes, waited_ms });
                }
            }
            Phase::Configure => self.configure(now),
            Phase::Start => {
                let all_op = self
                    .nodes
                    .iter()
                    .all(|n| self.nmt.state(n.id) == Some(NmtState::Operational));
                if all_op {
                    self.set_phase(now, Phase::Enable);
                    for d in &mut self.drives {
                        d.seq.enable(now, mode_of(d.mode));
                    }
                    self.next_sync = Some(now);
                } else if now >= self.phase_since + self.settings.boot_timeout {
                    let node = self
                        .nodes
                        .iter()
                        .find(|n| self.nmt.state(n.id) != Some(NmtState::Operational))
                        .map_or(0, |n| n.id.get());
                    self.fault(
                        now,
                        GatewayFault::NotOperational {
                            node,
                            waited_ms: self.settings.boot_timeout.as_millis(),
                        },
                    );
                }
            }
            Phase::Enable | Phase::Run | Phase::Ramp | Phase::SafeStop | Phase::Done => {}
        }
        let enable_by =
            self.phase_since + self.settings.enable_timeout + self.settings.enable_timeout;
        if self.phase == Phase::Enable
            && now >= enable_by
            && let Some(d) = self
                .drives
                .iter()
                .find(|d| !matches!(d.seq.status(), SequencerStatus::Enabled { .. }))
        {
            let reason = format!("{:?} (statusword 0x{:04X})", d.seq.status(), d.statusword);
            let f = GatewayFault::Enable {
                chain: d.chain,
                node: d.node.get(),
                reason,
            };
            self.fault(now, f);
        }
        if self.phase == Phase::SafeStop
            && now >= self.phase_since + self.settings.safe_state_timeout
            && let Some(d) = self
                .drives
                .iter()
                .find(|d| !d.lost && !matches!(d.seq.status(), SequencerStatus::Safe { .. }))
        {
            let waited_ms = self.settings.safe_state_timeout.as_millis();
            let node = d.node.get();
            let outcome = match self.outcome.take() {
                Some(Outcome::Faulted(f)) => Outcome::Faulted(f),
                _ => Outcome::Faulted(GatewayFault::SafeStateTimeout { node, waited_ms }),
            };
            self.finish(now, outcome);
        }
    }

    fn mark_present(&mut self, now: Instant, node: NodeId) {
        if let Some(n) = self.nodes.iter_mut().find(|n| n.id == node && !n.present) {
            n.present = true;
            self.emit(GatewayEvent::NodeSeen { at: now, node });
        }
    }

    /// Runs every node's plan, one SDO operation at a time per node, nodes in parallel.
    fn configure(&mut self, now: Instant) {
        let mut failure = None;
        let mut configured = Vec::new();
        for n in &mut self.nodes {
            if n.configured {
                continue;
            }
            while let Some(ev) = n.sdo.poll_event() {
                n.pending = None;
                self.stats.sdo_operations += 1;
                let op = n.plan[n.next].clone();
                let (index, sub) = op.object();
                match (ev, &op) {
                    (ClientEvent::Failed { error, .. }, _)
                        if op.absent_ok() && error.abort_code() == canopen::AbortCode::NoObject =>
                    {
                        n.next += 1;
                    }
                    (ClientEvent::Failed { error, .. }, _) => {
                        failure = Some(GatewayFault::Configure {
                            node: n.id.get(),
                            what: op.what(),
                            index,
                            sub,
                            error,
                        });
                    }
                    (ClientEvent::Uploaded { data, .. }, SdoOp::Check { expect, what, .. }) => {
                        let mut b = [0u8; 4];
                        let len = data.len().min(4);
                        b[..len].copy_from_slice(&data[..len]);
                        let v = u32::from_le_bytes(b);
                        match *expect {
                            Expect::U32(e) if v != e => {
                                failure = Some(GatewayFault::Identity {
                                    node: n.id.get(),
                                    what,
                                    index,
                                    sub,
                                    expected: e,
                                    actual: v,
                                });
                            }
                            Expect::Profile(p) if (v & 0xFFFF) as u16 != p => {
                                failure = Some(GatewayFault::Identity {
                                    node: n.id.get(),
                                    what,
                                    index,
                                    sub,
                                    expected: u32::from(p),
                                    actual: v & 0xFFFF,
                                });
                            }
                            Expect::ModeDisplay(m) if b[0] as i8 != m => {
                                let first = *n.first_try.get_or_insert(now);
                                let waited = now.saturating_duration_since(first);
                                if waited >= self.settings.enable_timeout {
                                    failure = Some(GatewayFault::ModeDisplay {
                                        node: n.id.get(),
                                        expected: m,
                                        actual: b[0] as i8,
                                        waited_ms: waited.as_millis(),
                                    });
                                } else {
                                    n.retry_at = Some(now + Duration::from_millis(10));
                                    continue;
                                }
                            }
                            _ => n.next += 1,
                        }
                    }
                    _ => n.next += 1,
                }
            }
            if failure.is_some() {
                break;
            }
            if n.retry_at.is_some_and(|t| now < t) {
                continue;
            }
            n.retry_at = None;
            if n.pending.is_none() {
                if n.next >= n.plan.len() {
                    n.configured = true;
                    configured.push(n.id);
                    continue;
                }
                let id = match &n.plan[n.next] {
                    SdoOp::Check { index, sub, .. } => n.sdo.upload(now, *index, *sub),
                    SdoOp::Write {
                        index, sub, data, ..
                    } => n.sdo.download(now, *index, *sub, data),
                };
                n.pending = id.ok();
            }
        }
        for node in configured {
            self.emit(GatewayEvent::NodeConfigured { at: now, node });
        }
        if let Some(f) = failure {
            self.fault(now, f);
            return;
        }
        if self.nodes.iter().all(|n| n.configured) {
            for n in &self.nodes {
                let _ = self.hb.monitor(n.id, self.settings.heartbeat_timeout);
            }
            for i in 0..self.nodes.len() {
                let _ = self.nmt.start(Target::Node(self.nodes[i].id));
            }
            self.set_phase(now, Phase::Start);
        }
    }

    fn handle_pdo(&mut self, frame: &Frame) {
        let canopen::CanId::Standard(id) = frame.id() else {
            return;
        };
        if !(0x180..0x580).contains(&id) || frame.is_remote() {
            return;
        }
        let data = frame.data();
        for d in &mut self.drives {
            let Some(i) = d.tpdos.iter().position(|p| p.cob == id) else {
                continue;
            };
            let p = &d.tpdos[i];
            if data.len() < p.mapping.byte_len() {
                return; // a short PDO is not processed (CiA 301); counted as missing
            }
            let get = |slot: Slot| -> Option<i64> {
                let (pi, f) = slot?;
                if pi == i {
                    process::get_i64(p, data, f)
                } else {
                    None
                }
            };
            if let Some(v) = get(d.status) {
                d.statusword = v as u16;
            }
            if let Some(v) = get(d.position) {
                d.position_inc = v as i32;
            }
            if let Some(v) = get(d.velocity) {
                d.velocity_inc_s = v as i32;
            }
            if let Some(v) = get(d.torque) {
                d.torque_permille = v as i16;
            }
            d.received |= 1 << i;
            return;
        }
        let v = &mut self.vision;
        if let Some(i) = v.tpdos.iter().position(|p| p.cob == id) {
            let p = &v.tpdos[i];
            if data.len() < p.mapping.byte_len() {
                return;
            }
            let get = |slot: Slot| -> Option<i64> {
                let (pi, f) = slot?;
                if pi == i {
                    process::get_i64(p, data, f)
                } else {
                    None
                }
            };
            for (k, slot) in [v.y, v.z, v.beta].into_iter().enumerate() {
                if let Some(x) = get(slot) {
                    v.raw[k] = x as i32;
                }
            }
            // The sample is complete when the PDO with the frame counter arrives.
            if let Some(frame) = get(v.frame) {
                v.sample = Some(PoseSample {
                    y_m: f64::from(v.raw[0]) * 1e-6,
                    z_m: f64::from(v.raw[1]) * 1e-6,
                    beta_rad: (f64::from(v.raw[2]) * 1e-6).to_radians(),
                    frame: frame as u16,
                    cycle: self.motion_cycle,
                });
            }
        }
    }

    fn send_sync(&mut self, now: Instant) {
        let _ = self.tx.push_back(SyncRepr { counter: None }.emit());
        self.stats.syncs += 1;
        self.sync_count += 1;
        for d in &mut self.drives {
            d.received = 0;
        }
        let compute_by = match self.settings.pacing {
            Pacing::RealTime => {
                now + Duration::from_micros(self.settings.cycle.as_micros() * 3 / 4)
            }
            Pacing::Lockstep => now + self.settings.lockstep_tpdo_timeout,
        };
        self.open = Some(OpenCycle {
            at: now,
            compute_by,
        });
        self.next_sync = match self.settings.pacing {
            Pacing::RealTime => Some(now + self.settings.cycle),
            Pacing::Lockstep => None,
        };
    }

    /// The cycle's work: sequencers, law, limits, RPDOs, the record.
    fn compute(&mut self, now: Instant) {
        let Some(open) = self.open.take() else { return };
        let mut missed = 0u8;
        for d in &mut self.drives {
            if d.received & d.expected == d.expected {
                d.missed = 0;
            } else {
                d.missed += 1;
                missed |= 1 << (d.chain - 1);
                self.stats.missed_tpdos += 1;
            }
        }
        let mut input = LawInput {
            cycle: self.motion_cycle,
            vision: self.vision.sample,
            ..LawInput::default()
        };
        for (((slot, d), home), units) in input
            .drives
            .iter_mut()
            .zip(&self.drives)
            .zip(self.home_rad)
            .zip(self.units)
        {
            *slot = DriveSample {
                position_rad: home + units.position_rad(d.position_inc),
                velocity_rad_s: units.velocity_rad_s(d.velocity_inc_s),
                torque_nm: units.torque_nm(d.torque_permille),
                fresh: d.received & d.expected == d.expected,
            };
        }
        if let Some(d) = self
            .drives
            .iter()
            .find(|d| d.missed > self.settings.max_missed_cycles)
        {
            let f = GatewayFault::MissedTpdo {
                node: d.node.get(),
                cycles: d.missed,
            };
            self.fault(now, f);
        }
        self.update_sequencers(now);
        let mut output = LawOutput::default();
        let mut motion_cycle = None;
        if self.phase == Phase::Enable
            && self
                .drives
                .iter()
                .all(|d| matches!(d.seq.status(), SequencerStatus::Enabled { .. }))
        {
            match self.law.start(&input) {
                Ok(()) => {
                    self.set_phase(now, Phase::Run);
                    if self.stop_requested {
                        self.request_stop(now);
                    }
                }
                Err(e) => self.fault(now, GatewayFault::Law(e)),
            }
        }
        if matches!(self.phase, Phase::Run | Phase::Ramp) {
            motion_cycle = Some(self.motion_cycle);
            if let Err(e) = self.law.compute(&input, &mut output) {
                self.fault(now, GatewayFault::Law(e));
                output = LawOutput::default();
            } else {
                self.check_limits(now, &input, &output);
            }
            self.motion_cycle += 1;
            self.stats.motion_cycles += 1;
            let done_cycles = self
                .settings
                .max_motion_cycles
                .is_some_and(|n| self.motion_cycle >= n);
            if matches!(self.phase, Phase::Run | Phase::Ramp) {
                if self.law.finished(self.motion_cycle) {
                    let outcome = if self.stop_requested {
                        Outcome::Stopped
                    } else {
                        Outcome::Completed
                    };
                    self.safe_stop(now, ShutdownKind::DisableOperation, outcome);
                } else if done_cycles && self.phase == Phase::Run {
                    self.law
                        .request_stop(self.motion_cycle, self.settings.stop_ramp_s);
                    self.set_phase(now, Phase::Ramp);
                }
            }
        }
        if self.phase == Phase::SafeStop
            && self
                .drives
                .iter()
                .all(|d| d.lost || matches!(d.seq.status(), SequencerStatus::Safe { .. }))
        {
            let outcome = self.outcome.take().unwrap_or(Outcome::Stopped);
            self.send_rpdos(&output, motion_cycle, open, now, &input, missed);
            self.finish(now, outcome);
            return;
        }
        self.send_rpdos(&output, motion_cycle, open, now, &input, missed);
        if self.settings.pacing == Pacing::Lockstep && self.phase != Phase::Done {
            let earliest = open.at + self.settings.cycle;
            self.next_sync = Some(if now > earliest { now } else { earliest });
        }
    }

    fn update_sequencers(&mut self, now: Instant) {
        let mut fault = None;
        let mut enabled = Vec::new();
        for d in &mut self.drives {
            let action = d.seq.update(now, Statusword(d.statusword), mode_of(d.mode));
            d.controlword = action.controlword.0;
            while let Some(ev) = d.seq.poll_event() {
                use canopen::cia402::SequencerEvent as E;
                match ev {
                    E::Enabled { .. } => enabled.push(d.chain),
                    E::Failed(e) => {
                        fault.get_or_insert(GatewayFault::Enable {
                            chain: d.chain,
                            node: d.node.get(),
                            reason: e.to_string(),
                        });
                    }
                    E::Lost { state } => {
                        let state = state.unwrap_or(State::NotReadyToSwitchOn);
                        fault.get_or_insert(GatewayFault::DriveLeftOperation {
                            chain: d.chain,
                            node: d.node.get(),
                            state,
                        });
                    }
                    _ => {}
                }
            }
        }
        for chain in enabled {
            self.emit(GatewayEvent::DriveEnabled { at: now, chain });
        }
        if let Some(f) = fault {
            self.fault(now, f);
        }
    }

    fn check_limits(&mut self, now: Instant, input: &LawInput, output: &LawOutput) {
        for (i, d) in self.drives.iter().enumerate() {
            let state = Statusword(d.statusword).state();
            if state != Some(State::OperationEnabled) && self.phase != Phase::SafeStop {
                let state = state.unwrap_or(State::NotReadyToSwitchOn);
                let f = GatewayFault::DriveLeftOperation {
                    chain: d.chain,
                    node: d.node.get(),
                    state,
                };
                self.fault(now, f);
                return;
            }
            let fe = output.following_error_rad[i].abs();
            if fe.is_nan() || fe > self.settings.max_following_error_rad {
                let f = GatewayFault::FollowingError {
                    chain: d.chain,
                    error_mm: fe / self.mm_to_rad,
                    limit_mm: self.settings.max_following_error_rad / self.mm_to_rad,
                };
                self.fault(now, f);
                return;
            }
            let speed = input.drives[i].velocity_rad_s.abs();
            let commanded = if i < 3 {
                output.velocity_rad_s[i].abs()
            } else {
                0.0
            };
            let worst = speed.max(commanded);
            if worst.is_nan() || worst > self.settings.max_speed_rad_s {
                let f = GatewayFault::Speed {
                    chain: d.chain,
                    speed_mm_s: worst / self.mm_to_rad,
                    limit_mm_s: self.settings.max_speed_rad_s / self.mm_to_rad,
                };
                self.fault(now, f);
                return;
            }
        }
    }

    /// All four RPDOs of the cycle, and the cycle's record.
    fn send_rpdos(
        &mut self,
        output: &LawOutput,
        motion_cycle: Option<u64>,
        open: OpenCycle,
        now: Instant,
        input: &LawInput,
        missed: u8,
    ) {
        let moving = matches!(self.phase, Phase::Run | Phase::Ramp);
        let mut record = CycleRecord {
            motion_cycle,
            sync: self.sync_count,
            sync_at: open.at,
            computed_at: now,
            input: *input,
            output: *output,
            target_velocity: [0; 3],
            target_torque: 0,
            controlword: [0; 4],
            statusword: [0; 4],
            missed,
            saturated: false,
        };
        for (i, d) in self.drives.iter().enumerate() {
            let target = match d.mode {
                DriveMode::Csv => {
                    let rad_s = if moving && i < 3 {
                        output.velocity_rad_s[i]
                    } else {
                        0.0
                    };
                    let (v, sat) = self.units[i].velocity_inc_s(rad_s);
                    record.saturated |= sat;
                    if i < 3 {
                        record.target_velocity[i] = v;
                    }
                    Value::I32(v)
                }
                DriveMode::Cst => {
                    let nm = if moving { output.torque_nm } else { 0.0 };
                    let (t, sat) = self.units[i].torque_permille(nm);
                    record.saturated |= sat;
                    record.target_torque = t;
                    Value::I16(t)
                }
            };
            record.controlword[i] = d.controlword;
            record.statusword[i] = d.statusword;
            let frame = process::encode(
                &d.rpdo,
                &[
                    (d.cw_field, Value::U16(d.controlword)),
                    (d.target_field, target),
                ],
            );
            let _ = self.tx.push_back(frame);
        }
        if record.saturated {
            self.stats.saturations += 1;
        }
        self.emit(GatewayEvent::Cycle(record));
    }
}

fn mode_of(mode: DriveMode) -> Mode {
    match mode {
        DriveMode::Csv => Mode::CyclicSynchronousVelocity,
        DriveMode::Cst => Mode::CyclicSynchronousTorque,
    }
}

impl NodeSlot {
    fn new(id: NodeId, sdo: ClientConfig, plan: Vec<SdoOp>) -> NodeSlot {
        NodeSlot {
            id,
            sdo: SdoClient::new(id, sdo),
            plan,
            next: 0,
            pending: None,
            retry_at: None,
            first_try: None,
            present: false,
            configured: false,
        }
    }
}
