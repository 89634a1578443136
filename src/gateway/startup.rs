//! Start-up: the gateway's tables built from the configuration, then the phases before the
//! cycle runs: boot (every node seen), configure (identity and the SDO plan of every node),
//! NMT start (every node operational), and the CiA 402 enable that the cycle then drives.

use canopen::cia402::{Sequencer, SequencerConfig};
use canopen::emcy::EmcyConsumer;
use canopen::heartbeat::{HeartbeatConsumer, HeartbeatProducer};
use canopen::nmt::{NmtMaster, NmtState, Target};
use canopen::sdo::{ClientConfig, ClientEvent, RequestId, SdoClient};
use canopen::{Duration, Instant, NodeId};
use hilgate_config::{Config, DriveMode};

use super::bus;
use super::cycle::{DriveIo, VisionIo, mode_of};
use super::fault::HomingFailure;
use super::plan::{self, Expect, SdoOp};
use super::process::{self, DriveUnits, Pdo, obj};
use super::{
    CycleLaw, Gateway, GatewayEvent, GatewayFault, GatewayStats, Phase, Settings, SetupError,
};

/// A node and its start-up plan.
#[derive(Debug)]
pub(super) struct NodeSlot {
    pub(super) id: NodeId,
    pub(super) sdo: SdoClient<16, 2>,
    plan: Vec<SdoOp>,
    next: usize,
    pending: Option<RequestId>,
    pub(super) retry_at: Option<Instant>,
    first_try: Option<Instant>,
    pub(super) present: bool,
    pub(super) configured: bool,
    /// 0x6076 as the drive reported it (a drive with an EDS), mN m.
    pub(super) rated_torque_mnm: Option<u32>,
    /// A fixed mapping being uploaded: its count, then its entries.
    mapping_read: heapless::Vec<u32, 9>,
    /// The plan stopped after a start-up failure (its power stage off, if homing had it on).
    halted: bool,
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
            rated_torque_mnm: None,
            mapping_read: heapless::Vec::new(),
            halted: false,
        }
    }
}

impl<L: CycleLaw> Gateway<L> {
    /// A gateway for the network of `config`, running `law`. Allocates its tables here, once.
    pub fn new(config: &Config, settings: Settings, law: L) -> Result<Self, SetupError> {
        let seq_cfg = SequencerConfig {
            attempt_timeout: settings.enable_timeout,
            mode_timeout: settings.enable_timeout,
            ..SequencerConfig::default()
        };
        let mut nodes = Vec::new();
        let mut drives = Vec::new();
        for chain in 1..=4u8 {
            let eds = match config.drive(chain) {
                Some(d) => d.read_eds()?,
                None => None,
            };
            let (drive, plan) = DriveIo::build(config, chain, seq_cfg, eds.as_ref())?;
            nodes.push(NodeSlot::new(drive.node, settings.sdo, plan));
            drives.push(drive);
        }
        let (vision, vnode) = VisionIo::build(config)?;
        nodes.push(NodeSlot::new(
            vnode,
            settings.sdo,
            plan::vision_plan(config, vnode)?,
        ));
        let mut nmt = NmtMaster::default();
        for n in &nodes {
            nmt.track(n.id).map_err(|error| SetupError::Track {
                node: n.id.get(),
                error,
            })?;
        }
        let mut cob_ids = Vec::new();
        for n in &nodes {
            let id = u16::from(n.id.get());
            cob_ids.extend([0x080 + id, 0x580 + id, 0x700 + id]);
        }
        for d in &drives {
            cob_ids.extend(d.tpdos.iter().map(|p| p.cob));
        }
        cob_ids.extend(vision.tpdos.iter().map(|p| p.cob));
        cob_ids.sort_unstable();
        cob_ids.dedup();
        let hb_tx = HeartbeatProducer::new(settings.master_node, settings.heartbeat_period);
        let home_rad = home_motor_angles(config)?;
        Ok(Gateway {
            units: [1, 2, 3, 4].map(|chain| DriveUnits::of_chain(config, chain)),
            home_rad,
            mm_to_rad: std::f64::consts::TAU / config.geometry.pitch_mm,
            geometry: config.geometry_si(),
            limits: super::safety::PositionLimits::of(&config.safety),
            settings,
            law,
            phase: Phase::Boot,
            phase_since: Instant::ZERO,
            stalled: Duration::ZERO,
            phase_since_plant: Instant::ZERO,
            nodes,
            cob_ids,
            drives,
            vision,
            nmt,
            hb: HeartbeatConsumer::default(),
            hb_tx,
            emcy: EmcyConsumer::default(),
            started: false,
            reset_at: None,
            next_sync: None,
            open: None,
            sync_count: 0,
            motion_cycle: 0,
            outcome: None,
            startup_failure: None,
            stop_requested: false,
            bus_errors: bus::BusErrorWindow::default(),
            stats: GatewayStats::default(),
            tx: heapless::Deque::new(),
            events: heapless::Deque::new(),
        })
    }

    /// The first input: the master's heartbeat starts, NMT reset communication to all, and
    /// every node's boot-up is awaited.
    pub(super) fn ensure_started(&mut self, now: Instant) {
        if self.started {
            return;
        }
        self.started = true;
        self.phase_since = now;
        self.phase_since_plant = now;
        self.hb_tx.boot(now);
        self.hb_tx.set_state(NmtState::Operational);
        if self.settings.reset_at_start {
            let _ = self.nmt.reset_communication(Target::All);
            self.reset_at = Some(now);
        }
        for n in &self.nodes {
            let _ = self.hb.expect_boot(now, n.id, self.settings.boot_timeout);
        }
        self.emit(GatewayEvent::PhaseChanged {
            at: now,
            phase: Phase::Boot,
        });
    }

    pub(super) fn mark_present(&mut self, now: Instant, node: NodeId) {
        if let Some(n) = self.nodes.iter_mut().find(|n| n.id == node && !n.present) {
            n.present = true;
            self.emit(GatewayEvent::NodeSeen { at: now, node });
        }
    }

    /// Moves the start-up phases on (boot, configure, NMT start); nothing in the others.
    pub(super) fn advance_startup(&mut self, now: Instant) {
        match self.phase {
            Phase::Boot => self.boot(now),
            Phase::Configure => self.configure(now),
            Phase::Start => self.start(now),
            Phase::Enable | Phase::Run | Phase::Ramp | Phase::SafeStop | Phase::Done => {}
        }
    }

    /// Boot: configure once every node was seen; a fault naming the missing ones at the
    /// timeout.
    fn boot(&mut self, now: Instant) {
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

    /// NMT start sent: enable the drives (and start SYNC) once every node is operational.
    fn start(&mut self, now: Instant) {
        let all_op = self
            .nodes
            .iter()
            .all(|n| self.nmt.state(n.id) == Some(NmtState::Operational));
        if all_op {
            self.set_phase(now, Phase::Enable);
            let plant_now = self.plant_time(now);
            for d in &mut self.drives {
                d.seq.enable(plant_now, mode_of(d.mode));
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

    /// Runs every node's plan, one SDO operation at a time per node, nodes in parallel.
    ///
    /// A failure stops every plan; a drive whose homing has its power stage on gets the
    /// plan's shutdown first, and the fault ends the start-up once none is left on (at once
    /// when no drive homes).
    fn configure(&mut self, now: Instant) {
        let mut failure = None;
        let mut configured = Vec::new();
        let stopping = self.startup_failure.is_some();
        for n in &mut self.nodes {
            if n.configured || n.halted {
                continue;
            }
            while let Some(ev) = n.sdo.poll_event() {
                n.pending = None;
                self.stats.sdo_operations += 1;
                if stopping {
                    n.wind_down(true);
                    continue;
                }
                match n.answer(now, ev, self.settings.enable_timeout) {
                    Answer::Next => n.next += 1,
                    Answer::Retry => continue,
                    Answer::Failed(f) => failure = Some(f),
                }
            }
            if failure.is_some() {
                break;
            }
            if n.halted {
                continue;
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
                n.send_next(now);
            }
        }
        for node in configured {
            self.emit(GatewayEvent::NodeConfigured { at: now, node });
        }
        if let Some(f) = failure {
            self.startup_failure.get_or_insert(f);
            for n in self.nodes.iter_mut().filter(|n| !n.configured && !n.halted) {
                if n.pending.is_none() {
                    n.wind_down(false);
                    if !n.halted {
                        n.send_next(now);
                    }
                }
            }
        }
        if self.startup_failure.is_some() {
            let powered = self
                .nodes
                .iter()
                .any(|n| !n.configured && !n.halted && n.homing_off_due().is_some());
            if !powered && let Some(f) = self.startup_failure.take() {
                self.fault(now, f);
            }
            return;
        }
        if self.nodes.iter().all(|n| n.configured) {
            // A drive's own rated torque (read with its EDS) is the unit of its torque objects.
            for (units, n) in self.units.iter_mut().zip(&self.nodes) {
                if let Some(mnm) = n.rated_torque_mnm {
                    units.rated_torque_nm = f64::from(mnm) * 1e-3;
                }
            }
            for n in &self.nodes {
                let _ = self.hb.monitor(n.id, self.settings.heartbeat_timeout);
            }
            for i in 0..self.nodes.len() {
                let _ = self.nmt.start(Target::Node(self.nodes[i].id));
            }
            self.set_phase(now, Phase::Start);
        }
    }
}

impl NodeSlot {
    /// The index of the homing's power-stage-off operation when the plan is between its
    /// first homing controlword and it (the power stage may be on).
    fn homing_off_due(&self) -> Option<usize> {
        let off = self
            .plan
            .iter()
            .rposition(|op| op.what() == plan::HOMING_OFF)?;
        let first = self
            .plan
            .iter()
            .position(|op| op.what() == plan::HOMING_FIRST)?;
        (self.next > first && self.next <= off).then_some(off)
    }

    /// After a start-up failure: on to the power stage off when homing may have it on,
    /// otherwise (or once that is `answered`) the plan stops.
    fn wind_down(&mut self, answered: bool) {
        match self.homing_off_due() {
            Some(off) if !(answered && self.next == off) => {
                self.next = off;
                self.retry_at = None;
            }
            _ => self.halted = true,
        }
    }
}

/// What an SDO answer means for a node's plan.
enum Answer {
    /// The operation is done: on to the next.
    Next,
    /// The mode display does not show the mode yet: ask again at `retry_at`.
    Retry,
    /// The plan failed.
    Failed(GatewayFault),
}

impl NodeSlot {
    /// The answer `ev` to the plan's current operation; `patience` bounds the retries of the
    /// mode display.
    fn answer(&mut self, now: Instant, ev: ClientEvent<16>, patience: Duration) -> Answer {
        let op = self.plan[self.next].clone();
        let answer = self.answer_op(now, ev, &op, patience);
        if matches!(answer, Answer::Next) {
            self.first_try = None;
        }
        answer
    }

    fn answer_op(
        &mut self,
        now: Instant,
        ev: ClientEvent<16>,
        op: &SdoOp,
        patience: Duration,
    ) -> Answer {
        let (index, sub) = op.object();
        match (ev, op) {
            (ClientEvent::Failed { error, .. }, _)
                if op.absent_ok() && error.abort_code() == canopen::AbortCode::NoObject =>
            {
                Answer::Next
            }
            (ClientEvent::Failed { error, .. }, _) => Answer::Failed(GatewayFault::Configure {
                node: self.id.get(),
                what: op.what(),
                index,
                sub,
                error,
            }),
            (ClientEvent::Uploaded { data, .. }, SdoOp::Check { expect, what, .. }) => {
                let mut b = [0u8; 4];
                let len = data.len().min(4);
                b[..len].copy_from_slice(&data[..len]);
                let v = u32::from_le_bytes(b);
                match *expect {
                    Expect::U32(e) if v != e => Answer::Failed(GatewayFault::Identity {
                        node: self.id.get(),
                        what,
                        index,
                        sub,
                        expected: e,
                        actual: v,
                    }),
                    Expect::Profile(p) if (v & 0xFFFF) as u16 != p => {
                        Answer::Failed(GatewayFault::Identity {
                            node: self.id.get(),
                            what,
                            index,
                            sub,
                            expected: u32::from(p),
                            actual: v & 0xFFFF,
                        })
                    }
                    Expect::ModeDisplay(m) if b[0] as i8 != m => {
                        let first = *self.first_try.get_or_insert(now);
                        let waited = now.saturating_duration_since(first);
                        if waited >= patience {
                            Answer::Failed(GatewayFault::ModeDisplay {
                                node: self.id.get(),
                                expected: m,
                                actual: b[0] as i8,
                                waited_ms: waited.as_millis(),
                            })
                        } else {
                            self.retry_at = Some(now + Duration::from_millis(10));
                            Answer::Retry
                        }
                    }
                    Expect::RatedTorque if v == 0 => Answer::Failed(GatewayFault::RatedTorque {
                        node: self.id.get(),
                    }),
                    Expect::RatedTorque => {
                        self.rated_torque_mnm = Some(v);
                        Answer::Next
                    }
                    Expect::Unit(config) if v != config => Answer::Failed(GatewayFault::Units {
                        node: self.id.get(),
                        what,
                        index,
                        sub,
                        drive: v,
                        config,
                    }),
                    Expect::State { mask, value } if v as u16 & mask != value => {
                        let waited = self.waited(now);
                        if waited >= patience {
                            Answer::Failed(GatewayFault::SdoState {
                                node: self.id.get(),
                                what,
                                statusword: v as u16,
                                mask,
                                value,
                                waited_ms: waited.as_millis(),
                            })
                        } else {
                            self.retry_at = Some(now + Duration::from_millis(10));
                            Answer::Retry
                        }
                    }
                    Expect::Homing { method, timeout_ms } => {
                        let sw = v as u16;
                        let waited = self.waited(now);
                        let failure = if sw & (1 << 13) != 0 {
                            Some(HomingFailure::Error)
                        } else if sw & (1 << 12) != 0 && sw & (1 << 10) != 0 {
                            return Answer::Next;
                        } else if waited >= Duration::from_millis(u64::from(timeout_ms)) {
                            Some(HomingFailure::Timeout)
                        } else {
                            None
                        };
                        match failure {
                            Some(failure) => Answer::Failed(GatewayFault::Homing {
                                node: self.id.get(),
                                method,
                                failure,
                                statusword: sw,
                                waited_ms: waited.as_millis(),
                            }),
                            None => {
                                self.retry_at = Some(now + Duration::from_millis(10));
                                Answer::Retry
                            }
                        }
                    }
                    _ => Answer::Next,
                }
            }
            (ClientEvent::Uploaded { data, .. }, SdoOp::VerifyMapping { index, expected }) => {
                let mut b = [0u8; 4];
                let len = data.len().min(4);
                b[..len].copy_from_slice(&data[..len]);
                let v = u32::from_le_bytes(b);
                let _ = self.mapping_read.push(v);
                let count = self.mapping_read[0] as usize;
                if count.min(8) + 1 > self.mapping_read.len() {
                    // The next entry.
                    return Answer::Retry;
                }
                let actual: Vec<u32> = self.mapping_read[1..].to_vec();
                self.mapping_read.clear();
                if actual.as_slice() == expected.as_slice() {
                    Answer::Next
                } else {
                    Answer::Failed(GatewayFault::FixedMapping {
                        node: self.id.get(),
                        index: *index,
                        expected: expected.to_vec(),
                        actual,
                    })
                }
            }
            _ => Answer::Next,
        }
    }

    /// How long the current operation has been retried.
    fn waited(&mut self, now: Instant) -> Duration {
        let first = *self.first_try.get_or_insert(now);
        now.saturating_duration_since(first)
    }

    /// Starts the plan's current operation.
    fn send_next(&mut self, now: Instant) {
        let id = match &self.plan[self.next] {
            SdoOp::Check { index, sub, .. } => self.sdo.upload(now, *index, *sub),
            SdoOp::Write {
                index, sub, data, ..
            } => self.sdo.download(now, *index, *sub, data),
            SdoOp::VerifyMapping { index, .. } => {
                self.sdo.upload(now, *index, self.mapping_read.len() as u8)
            }
        };
        self.pending = id.ok();
    }
}

impl DriveIo {
    /// The process data of the drive of `chain` as the configuration maps it, and its
    /// start-up plan.
    fn build(
        config: &Config,
        chain: u8,
        seq_cfg: SequencerConfig,
        eds: Option<&canopen::eds::Eds>,
    ) -> Result<(DriveIo, Vec<SdoOp>), SetupError> {
        let d = config.drive(chain).ok_or(SetupError::NoDrive { chain })?;
        let node = NodeId::new(d.node_id).ok_or(SetupError::NodeId { node_id: d.node_id })?;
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
            .ok_or(SetupError::NoCommandRpdo { chain, target })?;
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
        let drive = DriveIo {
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
            reachable: true,
            bus: config
                .canopen
                .bus_index(d.bus.as_deref())
                .and_then(|b| u8::try_from(b).ok())
                .unwrap_or(0),
            seq: Sequencer::new(seq_cfg),
            controlword: 0,
        };
        let plan = plan::drive_plan(config, d, node, eds)?;
        Ok((drive, plan))
    }
}

impl VisionIo {
    /// The vision node's process data as the configuration maps it, and its node ID.
    fn build(config: &Config) -> Result<(VisionIo, NodeId), SetupError> {
        let v = &config.canopen.vision;
        let vnode = NodeId::new(v.node_id).ok_or(SetupError::NodeId { node_id: v.node_id })?;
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
            status: process::find(&vt, obj::VISION_STATUS, 0),
            tpdos: vt,
            raw: [0; 3],
            raw_status: None,
            sample: None,
        };
        Ok((vision, vnode))
    }
}

/// The motor angle of each chain at the home pose (rad): what the position actual counts from.
fn home_motor_angles(config: &Config) -> Result<[f64; 4], SetupError> {
    let geometry = config.geometry_si();
    let home = geometry
        .inverse_kinematics(&config.home_pose())
        .and_then(|z| geometry.motor_angles(&z))
        .map_err(SetupError::HomePose)?;
    Ok([home[0], home[1], home[2], home[3]])
}
