//! Faults on demand: the schedule of `[[simulation.fault]]` (and `hil-sim --fault`), turned
//! into actions on the nodes and verdicts on the frames the simulator sends.
//!
//! # Catalogue
//!
//! | kind | effect |
//! |---|---|
//! | `drive_fault` | the drive raises a fault with `code` (default 0x5000): EMCY, 0x603F, error register, fault reaction active, fault; it stays until the master's fault reset |
//! | `heartbeat_stop` | the node sends no heartbeats (for `duration_s`, default for ever); NMT, SDO, PDOs go on |
//! | `drive_reboot` | the node power-cycles: objects at their defaults (the PDO configuration by SDO is lost), CiA 402 state not ready to switch on, boot-up after the boot delay |
//! | `frame_loss` | each frame the simulator sends (of `node`, default all) is dropped with probability `fraction`, drawn from the seeded stream [`Stream::Faults`] |
//! | `late_tpdo` | on the SYNC of the start and every `every`-th SYNC after it, the TPDOs of that SYNC (of `node`, default all) are dropped (`delay_us` = 0) or sent `delay_us` later |
//! | `bus_off` | for `duration_s` the simulator neither receives nor sends (every frame is lost, SYNCs too, so simulated time stops); afterwards each node sends EMCY 0x8140 (recovered from bus-off) |
//!
//! # Time
//!
//! A fault starts at `at_s` on its clock: `sync` (default) is simulated time, the number of
//! SYNCs received times `canopen.cycle_us`, so a start is checked at each SYNC and is as
//! deterministic as the SYNC sequence; `protocol` is the simulator's `now` minus the instant
//! it was created (wall-clock seconds since start on a real bus). Durations are always
//! protocol time, because simulated time stands still without SYNCs (during a bus-off, for
//! instance).

use canopen::{Duration, Instant, NodeId};
use hilgate_config::{FaultClock, FaultKind, SimFault};
use rand_chacha::ChaCha8Rng;

use crate::rng::{Stream, stream, uniform01};

/// Something the simulator must do to a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultAction {
    /// Raise a drive fault with this error code.
    /// `until`: the cause persists (fault reset refused) until then; `None`: one-shot.
    DriveFault {
        node: NodeId,
        code: u16,
        until: Option<Instant>,
    },
    /// Mute (or unmute) the node's heartbeat.
    MuteHeartbeat { node: NodeId, muted: bool },
    /// Power-cycle the node.
    Reboot { node: NodeId },
    /// A bus-off window ended: every node signals EMCY 0x8140.
    BusOffEnded,
}

/// What happens to a TPDO sampled at this SYNC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TpdoVerdict {
    /// Sent now.
    Send,
    /// Not sent.
    Drop,
    /// Sent this much later.
    Delay(Duration),
}

/// Counters of what the faults did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct FaultStats {
    /// Faults started so far.
    pub started: u64,
    /// Frames dropped by `frame_loss`.
    pub frames_dropped: u64,
    /// TPDOs dropped by `late_tpdo`.
    pub tpdos_dropped: u64,
    /// TPDOs delayed by `late_tpdo`.
    pub tpdos_delayed: u64,
    /// Frames lost (received or sent) during a bus-off.
    pub bus_off_lost: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Waiting,
    Active {
        end: Option<Instant>,
        /// SYNCs seen since the start (late_tpdo).
        syncs: u64,
    },
    Done,
}

#[derive(Debug, Clone)]
struct Slot {
    spec: SimFault,
    node: Option<NodeId>,
    phase: Phase,
}

/// The fault schedule. See the [module documentation](self).
#[derive(Debug, Clone)]
pub struct FaultInjector {
    slots: Vec<Slot>,
    epoch: Instant,
    rng: ChaCha8Rng,
    stats: FaultStats,
}

impl FaultInjector {
    /// The schedule of `faults`; protocol time counts from `epoch`. Faults whose node is no
    /// valid node ID are ignored (the configuration's validation refuses them).
    pub fn new(faults: &[SimFault], seed: u64, epoch: Instant) -> Self {
        let slots = faults
            .iter()
            .map(|f| Slot {
                spec: f.clone(),
                node: f.node.and_then(NodeId::new),
                phase: Phase::Waiting,
            })
            .collect();
        Self {
            slots,
            epoch,
            rng: stream(seed, Stream::Faults),
            stats: FaultStats::default(),
        }
    }

    /// Add a fault to the schedule.
    pub fn schedule(&mut self, fault: SimFault) {
        self.slots.push(Slot {
            node: fault.node.and_then(NodeId::new),
            spec: fault,
            phase: Phase::Waiting,
        });
    }

    fn start_us(spec: &SimFault) -> u64 {
        (spec.at_s * 1e6).round().max(0.0) as u64
    }

    fn start(&mut self, i: usize, now: Instant, out: &mut Vec<FaultAction>) {
        let slot = &mut self.slots[i];
        let spec = &slot.spec;
        self.stats.started += 1;
        let end = spec
            .duration_s
            .map(|d| now + Duration::from_micros((d * 1e6).round().max(0.0) as u64));
        slot.phase = Phase::Active { end, syncs: 0 };
        match (spec.kind, slot.node) {
            (FaultKind::DriveFault, Some(node)) => {
                out.push(FaultAction::DriveFault {
                    node,
                    code: spec.code.unwrap_or(crate::drive::DEFAULT_FAULT_CODE),
                    until: end,
                });
                slot.phase = Phase::Done;
            }
            (FaultKind::DriveReboot, Some(node)) => {
                out.push(FaultAction::Reboot { node });
                slot.phase = Phase::Done;
            }
            (FaultKind::HeartbeatStop, Some(node)) => {
                out.push(FaultAction::MuteHeartbeat { node, muted: true });
            }
            (FaultKind::DriveFault | FaultKind::DriveReboot | FaultKind::HeartbeatStop, None) => {
                slot.phase = Phase::Done;
            }
            (
                FaultKind::FrameLoss
                | FaultKind::LateTpdo
                | FaultKind::BusOff
                | FaultKind::VisionOccluded,
                _,
            ) => {}
        }
    }

    fn finish(&mut self, i: usize, out: &mut Vec<FaultAction>) {
        let slot = &mut self.slots[i];
        slot.phase = Phase::Done;
        match (slot.spec.kind, slot.node) {
            (FaultKind::HeartbeatStop, Some(node)) => {
                out.push(FaultAction::MuteHeartbeat { node, muted: false })
            }
            (FaultKind::BusOff, _) => out.push(FaultAction::BusOffEnded),
            _ => {}
        }
    }

    /// A SYNC arrived at simulated time `sim_us`: faults on the SYNC clock that are due
    /// start, and the SYNC counts of active `late_tpdo` faults move.
    pub fn on_sync(&mut self, now: Instant, sim_us: u64, out: &mut Vec<FaultAction>) {
        for i in 0..self.slots.len() {
            match self.slots[i].phase {
                Phase::Waiting
                    if self.slots[i].spec.clock == FaultClock::Sync
                        && Self::start_us(&self.slots[i].spec) <= sim_us =>
                {
                    self.start(i, now, out);
                    // The SYNC the fault starts on is its first.
                    if let Phase::Active { end, .. } = self.slots[i].phase {
                        self.slots[i].phase = Phase::Active { end, syncs: 1 };
                    }
                }
                Phase::Active { end, syncs } => {
                    self.slots[i].phase = Phase::Active {
                        end,
                        syncs: syncs + 1,
                    };
                }
                _ => {}
            }
        }
    }

    /// Time passed: faults on the protocol clock that are due start, windows that are over
    /// end.
    pub fn handle_timeout(&mut self, now: Instant, out: &mut Vec<FaultAction>) {
        for i in 0..self.slots.len() {
            match self.slots[i].phase {
                Phase::Waiting
                    if self.slots[i].spec.clock == FaultClock::Protocol
                        && self.epoch
                            + Duration::from_micros(Self::start_us(&self.slots[i].spec))
                            <= now =>
                {
                    self.start(i, now, out);
                }
                Phase::Active { end: Some(end), .. } if end <= now => self.finish(i, out),
                _ => {}
            }
        }
    }

    /// The next protocol-time start or end.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.slots
            .iter()
            .filter_map(|s| match s.phase {
                Phase::Waiting if s.spec.clock == FaultClock::Protocol => {
                    Some(self.epoch + Duration::from_micros(Self::start_us(&s.spec)))
                }
                Phase::Active { end, .. } => end,
                _ => None,
            })
            .min()
    }

    fn active(&self, kind: FaultKind) -> impl Iterator<Item = &Slot> + '_ {
        self.slots
            .iter()
            .filter(move |s| s.spec.kind == kind && matches!(s.phase, Phase::Active { .. }))
    }

    /// Whether a bus-off window is open.
    pub fn bus_off(&self) -> bool {
        self.active(FaultKind::BusOff).next().is_some()
    }

    /// Whether a `vision_occluded` window is open.
    pub fn vision_occluded(&self) -> bool {
        self.active(FaultKind::VisionOccluded).next().is_some()
    }

    /// Count a frame lost to a bus-off.
    pub fn count_bus_off_loss(&mut self) {
        self.stats.bus_off_lost += 1;
    }

    /// Whether `frame_loss` drops a frame of `node` (one random draw per active fault that
    /// covers the node, so the stream only moves while such a fault is active).
    pub fn drop_frame(&mut self, node: NodeId) -> bool {
        let mut dropped = false;
        for i in 0..self.slots.len() {
            let s = &self.slots[i];
            if s.spec.kind != FaultKind::FrameLoss
                || !matches!(s.phase, Phase::Active { .. })
                || s.node.is_some_and(|n| n != node)
            {
                continue;
            }
            let fraction = s.spec.fraction.unwrap_or(0.0);
            if uniform01(&mut self.rng) < fraction {
                dropped = true;
            }
        }
        if dropped {
            self.stats.frames_dropped += 1;
        }
        dropped
    }

    /// What happens to a TPDO of `node` sampled at the present SYNC.
    pub fn tpdo_verdict(&mut self, node: NodeId) -> TpdoVerdict {
        let mut verdict = TpdoVerdict::Send;
        for s in self.active(FaultKind::LateTpdo) {
            if s.node.is_some_and(|n| n != node) {
                continue;
            }
            let Phase::Active { syncs, .. } = s.phase else {
                continue;
            };
            // `syncs` is 1 at the SYNC the fault started on (it counted that SYNC).
            let every = u64::from(s.spec.every.unwrap_or(1).max(1));
            if syncs.saturating_sub(1) % every != 0 {
                continue;
            }
            verdict = match s.spec.delay_us.unwrap_or(0) {
                0 => TpdoVerdict::Drop,
                d => TpdoVerdict::Delay(Duration::from_micros(u64::from(d))),
            };
        }
        match verdict {
            TpdoVerdict::Drop => self.stats.tpdos_dropped += 1,
            TpdoVerdict::Delay(_) => self.stats.tpdos_delayed += 1,
            TpdoVerdict::Send => {}
        }
        verdict
    }

    pub fn stats(&self) -> FaultStats {
        self.stats
    }

    /// 64-bit words drawn from the fault stream (for determinism checks).
    pub fn rng_word_pos(&self) -> u128 {
        self.rng.get_word_pos()
    }

    /// The faults and whether each is waiting, active or done (for status displays).
    pub fn describe(&self) -> impl Iterator<Item = (&SimFault, &'static str)> + '_ {
        self.slots.iter().map(|s| {
            let phase = match s.phase {
                Phase::Waiting => "waiting",
                Phase::Active { .. } => "active",
                Phase::Done => "done",
            };
            (&s.spec, phase)
        })
    }
}
