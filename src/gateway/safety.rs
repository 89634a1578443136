//! Safety: faults and how the run ends on them (at once before the cycle runs, a quick stop of
//! every drive in it), the controlled and the safe stop, the limits checked every cycle, lost
//! and rebooted nodes, emergencies, and the deadlines of the enable and the safe stop.

use canopen::cia402::{SequencerStatus, ShutdownKind, State, Statusword};
use canopen::emcy::EmcyEvent;
use canopen::heartbeat::HeartbeatEvent;
use canopen::nmt::{NmtMasterEvent, Target};
use canopen::od::Value;
use canopen::wire::emcy::EmcyRepr;
use canopen::{CanId, Frame, Instant, NodeId};
use hilgate_config::{DriveMode, ForeignEmcy};

use super::process;
use super::{
    CycleLaw, Gateway, GatewayEvent, GatewayFault, LawInput, LawOutput, Outcome, Phase, Warning,
};

/// The position limits checked every motion cycle (`[safety]`, mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct PositionLimits {
    pub(super) slider_min_mm: [f64; 4],
    pub(super) slider_max_mm: [f64; 4],
    pub(super) min_workspace_margin_mm: f64,
}

impl PositionLimits {
    pub(super) fn of(s: &hilgate_config::SafetyConfig) -> PositionLimits {
        PositionLimits {
            slider_min_mm: s.slider_min_mm,
            slider_max_mm: s.slider_max_mm,
            min_workspace_margin_mm: s.min_workspace_margin_mm,
        }
    }
}

impl<L: CycleLaw> Gateway<L> {
    /// Whether `frame` is one the gateway takes in: a standard data frame on one of its
    /// COB-IDs. Any other (a node the configuration does not name, an extended or a remote
    /// frame, whatever its identifier bits) is counted and changes nothing, except an EMCY
    /// of an unconfigured node: a warning, or a fault under `safety.foreign_emcy = "stop"`.
    pub(super) fn admit(&mut self, now: Instant, frame: &Frame) -> bool {
        let CanId::Standard(id) = frame.id() else {
            self.stats.foreign_frames += 1;
            return false;
        };
        if !frame.is_remote() && self.cob_ids.binary_search(&id).is_ok() {
            return true;
        }
        self.stats.foreign_frames += 1;
        if !frame.is_remote()
            && (0x081..=0x0FF).contains(&id)
            && let Ok(emcy) = EmcyRepr::parse(frame)
            && !emcy.is_reset()
        {
            match self.settings.foreign_emcy {
                ForeignEmcy::Warn => self.warn(
                    now,
                    Warning::ForeignEmergency {
                        node: emcy.node,
                        code: emcy.code,
                    },
                ),
                ForeignEmcy::Stop => self.fault(
                    now,
                    GatewayFault::ForeignEmergency {
                        node: emcy.node.get(),
                        code: emcy.code.into(),
                        text: emcy.code.description(),
                    },
                ),
            }
        }
        false
    }

    /// The end of the run: the network left quiet, the outcome reported.
    pub(super) fn finish(&mut self, now: Instant, outcome: Outcome) {
        if self.phase == Phase::Done {
            return;
        }
        if self.stats.vision_rejected > 0 {
            let frames = self.stats.vision_rejected;
            self.warn(now, Warning::VisionRejectedTotal { frames });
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
    pub(super) fn fault(&mut self, now: Instant, fault: GatewayFault) {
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

    /// Every drive shut down by `kind`; the run ends once all are safe (or at the timeout).
    pub(super) fn safe_stop(&mut self, now: Instant, kind: ShutdownKind, outcome: Outcome) {
        let plant_now = self.plant_time(now);
        for d in &mut self.drives {
            d.seq.shutdown(plant_now, kind);
        }
        self.outcome = Some(outcome);
        self.set_phase(now, Phase::SafeStop);
        if kind == ShutdownKind::QuickStop {
            // Do not wait for the next cycle (its TPDOs may never come): quick stop now, with
            // every target zero. The sequencers take over from the next cycle on.
            for d in self.drives.iter_mut().filter(|d| d.reachable) {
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

    /// The services' events: boot-ups (seen, or a reboot in the run), heartbeats (started,
    /// lost), emergencies (a fault in the motion, a warning before).
    pub(super) fn drain_services(&mut self, now: Instant) {
        while let Some(ev) = self.nmt.poll_event() {
            match ev {
                NmtMasterEvent::BootUp { node, .. } | NmtMasterEvent::Rebooted { node } => {
                    if matches!(self.phase, Phase::Boot) {
                        // A boot-up from before the reset (queued since power-on) is not the
                        // answer to it: the node boots up again after the reset.
                        if self.reset_at.is_none_or(|t| now >= t) {
                            self.mark_present(now, node);
                        }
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
                // After a reset communication only the boot-up says the node has reset: a
                // heartbeat may have left it before the reset arrived.
                HeartbeatEvent::Started { node, .. } => {
                    if self.reset_at.is_none() {
                        self.mark_present(now, node);
                    }
                }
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
                    self.warn(
                        now,
                        Warning::Emergency {
                            node: emcy.node,
                            code: emcy.code,
                        },
                    );
                }
            }
        }
    }

    /// The deadlines of the enable (every drive enabled) and of the safe stop (every drive
    /// safe).
    pub(super) fn check_deadlines(&mut self, now: Instant) {
        if !self.phase_timed_out(now) {
            return;
        }
        if self.phase == Phase::Enable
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
            && let Some(d) = self
                .drives
                .iter()
                .find(|d| !d.gone() && !matches!(d.seq.status(), SequencerStatus::Safe { .. }))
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

    /// A drive silent for more than `safety.max_missed_tpdo_cycles` cycles is a fault, and
    /// the drive is silent from then on (`DriveIo::lost`): no cycle waits for its TPDOs
    /// again (in lockstep over a bus each wait would be `lockstep_tpdo_timeout`), and the
    /// safe stop does not wait for a state it cannot see. It was sent the quick stop with
    /// the others; the gateway's end stops its heartbeat, and its consumer stops it if the
    /// commands did not reach it (CiA 301, 0x1029 / 0x6007).
    pub(super) fn check_missed(&mut self, now: Instant) {
        let limit = self.settings.max_missed_cycles;
        let mut first = None;
        for d in self
            .drives
            .iter_mut()
            .filter(|d| !d.lost && d.missed > limit)
        {
            d.lost = true;
            first.get_or_insert(GatewayFault::MissedTpdo {
                node: d.node.get(),
                cycles: d.missed,
            });
        }
        if let Some(f) = first {
            self.fault(now, f);
        }
    }

    /// The limits of every motion cycle: each drive in operation enabled, the following error,
    /// the measured and the commanded slider speed, each slider within its software limits,
    /// and the measured pose inside the workspace with its margin.
    pub(super) fn check_limits(&mut self, now: Instant, input: &LawInput, output: &LawOutput) {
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
            let position_mm = input.drives[i].position_rad / self.mm_to_rad;
            let (min_mm, max_mm) = (self.limits.slider_min_mm[i], self.limits.slider_max_mm[i]);
            if !(min_mm..=max_mm).contains(&position_mm) {
                let f = GatewayFault::SliderLimit {
                    chain: d.chain,
                    position_mm,
                    min_mm,
                    max_mm,
                };
                self.fault(now, f);
                return;
            }
        }
        // The gateway's own forward kinematics of the measured sliders 1-3 (closed form, no
        // allocation), not the law's: the check does not trust what it checks.
        let z = mechanism::nalgebra::Vector3::from_fn(|i, _| {
            input.drives[i].position_rad / self.mm_to_rad * 1e-3
        });
        let pose = self.geometry.forward_kinematics(&z).ok();
        let margin_m = pose
            .and_then(|p| self.geometry.configure(&p).ok())
            .map_or(f64::NAN, |c| c.workspace_margin());
        let pose = pose.unwrap_or(mechanism::Pose::new(f64::NAN, f64::NAN, f64::NAN));
        let limit_mm = self.limits.min_workspace_margin_mm;
        if margin_m.is_nan() || margin_m * 1e3 < limit_mm {
            let f = GatewayFault::Workspace {
                y_mm: pose.y * 1e3,
                z_mm: pose.z * 1e3,
                beta_deg: pose.beta.to_degrees(),
                margin_mm: margin_m * 1e3,
                limit_mm,
            };
            self.fault(now, f);
        }
    }
}
