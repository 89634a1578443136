//! The cycle: SYNC out, the TPDOs in, the law, all four RPDOs out in the same period, and the
//! cycle's record (see "Timing of a cycle" in the module docs).

use canopen::cia402::{Mode, Sequencer, SequencerStatus, ShutdownKind, State, Statusword};
use canopen::od::Value;
use canopen::wire::sync::SyncRepr;
use canopen::{Duration, Frame, Instant, NodeId};
use hilgate_config::DriveMode;
use mechanism::Pose;

use super::process::{self, Pdo, Slot};
use super::{
    CycleLaw, CycleRecord, DriveSample, Gateway, GatewayEvent, GatewayFault, LawFault, LawInput,
    LawOutput, Outcome, Pacing, Phase, PoseSample, VisionStatus, Warning,
};

/// A drive's process data and CiA 402 sequencer.
#[derive(Debug)]
pub(super) struct DriveIo {
    pub(super) chain: u8,
    pub(super) node: NodeId,
    pub(super) mode: DriveMode,
    pub(super) rpdo: Pdo,
    pub(super) cw_field: usize,
    pub(super) target_field: usize,
    pub(super) tpdos: Vec<Pdo>,
    /// Bit per TPDO that arrives on every SYNC (transmission type 1).
    pub(super) expected: u8,
    pub(super) received: u8,
    pub(super) status: Slot,
    pub(super) position: Slot,
    pub(super) velocity: Slot,
    pub(super) torque: Slot,
    pub(super) statusword: u16,
    pub(super) position_inc: i32,
    pub(super) velocity_inc_s: i32,
    pub(super) torque_permille: i16,
    pub(super) missed: u32,
    /// Rebooted or silent: no TPDOs to wait for, no safe state to wait for.
    pub(super) lost: bool,
    /// The shell can reach the drive: its bus is not bus-off and its link is up. Cleared by a
    /// bus loss (`bus.rs`); an unreachable drive is left to its heartbeat consumer.
    pub(super) reachable: bool,
    /// The `[[canopen.bus]]` the drive is on (its index; 0 on one bus).
    pub(super) bus: u8,
    pub(super) seq: Sequencer,
    pub(super) controlword: u16,
}

impl DriveIo {
    /// Whether every TPDO that comes on each SYNC arrived in this cycle.
    pub(super) fn complete(&self) -> bool {
        self.received & self.expected == self.expected
    }

    /// Lost (rebooted, silent) or unreachable (its bus lost): nothing to wait for from it.
    pub(super) fn gone(&self) -> bool {
        self.lost || !self.reachable
    }
}

/// The vision node's process data.
#[derive(Debug)]
pub(super) struct VisionIo {
    pub(super) tpdos: Vec<Pdo>,
    pub(super) y: Slot,
    pub(super) z: Slot,
    pub(super) beta: Slot,
    pub(super) frame: Slot,
    /// The status 0x2001; unmapped: every frame is taken as valid.
    pub(super) status: Slot,
    pub(super) raw: [i32; 3],
    /// The last status received (in this frame's PDOs), `None` before the first.
    pub(super) raw_status: Option<u8>,
    /// The last usable measurement: an invalid or occluded frame never replaces it.
    pub(super) sample: Option<PoseSample>,
}

/// A cycle between its SYNC and its commands.
#[derive(Debug, Clone, Copy)]
pub(super) struct OpenCycle {
    /// When its SYNC went out.
    pub(super) at: Instant,
    /// When the law runs at the latest, with whatever arrived.
    pub(super) compute_by: Instant,
}

pub(super) fn mode_of(mode: DriveMode) -> Mode {
    match mode {
        DriveMode::Csv => Mode::CyclicSynchronousVelocity,
        DriveMode::Cst => Mode::CyclicSynchronousTorque,
    }
}

impl<L: CycleLaw> Gateway<L> {
    /// A TPDO of a drive or of the vision node: its values into the process image.
    pub(super) fn handle_pdo(&mut self, now: Instant, frame: &Frame) {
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
            let get = |slot: Slot| process::slot_value(p, i, data, slot);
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
            let get = |slot: Slot| process::slot_value(p, i, data, slot);
            for (k, slot) in [v.y, v.z, v.beta].into_iter().enumerate() {
                if let Some(x) = get(slot) {
                    v.raw[k] = x as i32;
                }
            }
            if let Some(x) = get(v.status) {
                v.raw_status = Some(x as u8);
            }
            // The sample is complete when the PDO with the frame counter arrives; a frame whose
            // status is not valid, or occluded, is counted and never used. Before the node's
            // first valid frame it has measured nothing yet (hil-sim's TPDOs before the first
            // capture): counted apart, no warning.
            if let Some(frame) = get(v.frame) {
                let status = VisionStatus(v.raw_status.unwrap_or(VisionStatus::VALID));
                if v.status.is_some() && !status.usable() {
                    if v.sample.is_none() {
                        self.stats.vision_not_ready += 1;
                        return;
                    }
                    self.stats.vision_rejected += 1;
                    if self.stats.vision_rejected == 1 {
                        let frame = frame as u16;
                        self.warn(now, Warning::VisionRejected { frame, status });
                    }
                    return;
                }
                v.sample = Some(PoseSample {
                    pose: Pose::new(
                        f64::from(v.raw[0]) * 1e-6,
                        f64::from(v.raw[1]) * 1e-6,
                        (f64::from(v.raw[2]) * 1e-6).to_radians(),
                    ),
                    frame: frame as u16,
                    cycle: self.motion_cycle,
                });
            }
        }
    }

    /// SYNC out: a cycle opens.
    ///
    /// Paced, the SYNCs keep to a grid: SYNC k+1 is due one period after SYNC k was *due*
    /// (not after it went out), so a late wake-up never shifts the cycles that follow, and
    /// the law computes 3/4 of a period after the SYNC was due. A wake-up so late that one or
    /// more grid points have passed skips them ([`GatewayStats::skipped_syncs`]) and
    /// computes a quarter period before the next point at the latest (docs/realtime.md).
    pub(super) fn send_sync(&mut self, now: Instant) {
        let _ = self.tx.push_back(SyncRepr { counter: None }.emit());
        self.stats.syncs += 1;
        self.sync_count += 1;
        for d in &mut self.drives {
            d.received = 0;
        }
        let (compute_by, next_sync) = match self.settings.pacing {
            Pacing::RealTime => self.paced_grid(now),
            Pacing::Lockstep => (now + self.settings.lockstep_tpdo_timeout, None),
        };
        self.open = Some(OpenCycle {
            at: now,
            compute_by,
        });
        self.next_sync = next_sync;
    }

    /// Paced: when to compute and when the next SYNC is due, for a SYNC sent at `now` that was
    /// due at `self.next_sync` (see [`send_sync`](Self::send_sync)).
    fn paced_grid(&mut self, now: Instant) -> (Instant, Option<Instant>) {
        let period = self.settings.cycle.as_micros().max(1);
        let due = self.next_sync.unwrap_or(now).min(now);
        let mut next = due + Duration::from_micros(period);
        if next <= now {
            let behind = (now - next).as_micros() / period + 1;
            self.stats.skipped_syncs += behind;
            next += Duration::from_micros(behind * period);
        }
        let on_grid = due + Duration::from_micros(period * 3 / 4);
        let latest = Instant::from_micros(next.as_micros().saturating_sub(period / 4));
        let compute_by = if on_grid > now {
            on_grid
        } else {
            (now + Duration::from_micros(period / 4))
                .min(latest)
                .max(now)
        };
        (compute_by, Some(next))
    }

    /// The cycle's work: sequencers, law, limits, RPDOs, the record.
    pub(super) fn compute(&mut self, now: Instant) {
        let Some(open) = self.open else { return };
        // The plant stood still for the wait past the period (see `plant_time`), counted
        // before the sequencers look at the time.
        self.stalled = self.stalled + self.open_cycle_stall(now);
        self.open = None;
        let missed = self.count_missed();
        let input = self.law_input();
        self.check_missed(now);
        self.update_sequencers(now);
        self.start_law(now, &input);
        let mut output = LawOutput::default();
        let motion_cycle = self.run_law(now, &input, &mut output);
        if self.phase == Phase::SafeStop
            && self
                .drives
                .iter()
                .all(|d| d.gone() || matches!(d.seq.status(), SequencerStatus::Safe { .. }))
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

    /// The drives whose TPDOs are missing this cycle (bit per chain), counted.
    fn count_missed(&mut self) -> u8 {
        let mut missed = 0u8;
        for d in &mut self.drives {
            if d.complete() {
                d.missed = 0;
            } else {
                d.missed += 1;
                missed |= 1 << (d.chain - 1);
                self.stats.missed_tpdos += 1;
            }
        }
        missed
    }

    /// The process image in the law's units.
    fn law_input(&self) -> LawInput {
        let mut input = LawInput {
            cycle: self.motion_cycle,
            vision: self.vision.sample,
            vision_rejected: self.stats.vision_rejected + self.stats.vision_not_ready,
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
                fresh: d.complete(),
            };
        }
        input
    }

    /// Every drive's CiA 402 sequencer on its statusword: the controlwords of this cycle.
    fn update_sequencers(&mut self, now: Instant) {
        let mut fault = None;
        let mut enabled = Vec::new();
        let plant_now = self.plant_time(now);
        for d in &mut self.drives {
            let action = d
                .seq
                .update(plant_now, Statusword(d.statusword), mode_of(d.mode));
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

    /// Enable: once every drive is enabled the law starts (it may refuse) and the run begins.
    fn start_law(&mut self, now: Instant, input: &LawInput) {
        if self.phase == Phase::Enable
            && self
                .drives
                .iter()
                .all(|d| matches!(d.seq.status(), SequencerStatus::Enabled { .. }))
        {
            match self.law.start(input) {
                Ok(()) => {
                    self.set_phase(now, Phase::Run);
                    if self.stop_requested {
                        self.request_stop(now);
                    }
                }
                Err(e) => self.fault(now, GatewayFault::Law(LawFault::new(e))),
            }
        }
    }

    /// Run and ramp: the law's commands, the limits, the end of the motion. Returns the
    /// motion cycle it computed, if any.
    fn run_law(&mut self, now: Instant, input: &LawInput, output: &mut LawOutput) -> Option<u64> {
        if !matches!(self.phase, Phase::Run | Phase::Ramp) {
            return None;
        }
        let motion_cycle = Some(self.motion_cycle);
        if let Err(e) = self.law.compute(input, output) {
            self.fault(now, GatewayFault::Law(LawFault::new(e)));
            *output = LawOutput::default();
        } else {
            self.check_limits(now, input, output);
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
        motion_cycle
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
            if !d.reachable {
                // Its bus is lost: nothing can reach it (its heartbeat consumer stops it).
                continue;
            }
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
