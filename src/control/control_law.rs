//! The paper's controllers as the gateway's [`CycleLaw`]: the trajectory (stoppable), the
//! [`CycleController`] (IK, observers, the chain laws, dynamics feed-forward, force
//! distribution, chain-4 torque), and forward kinematics of the measured sliders for the log.

use mechanism::nalgebra::Vector3;
use mechanism::{ForwardError, Geometry, Pose};

use super::calibrate::{CalibrationError, CalibrationSettings, VisionCalibration};
use super::{ControlError, CycleController, CycleInput, ReferenceWindow};
use crate::gateway::{ChainTrace, CycleLaw, LawInput, LawOutput};
use crate::trajectory::{Plan, Stoppable, Trajectory};

/// Why [`ControlLaw`] refused to start or to go on.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LawError {
    /// The mechanism is not where the trajectory starts.
    #[error(
        "the mechanism is at y = {actual_mm:.3?} mm (y, z) / beta = {actual_beta_deg:.3} deg, but the \
         trajectory starts {offset_mm:.3} mm away (limit {limit_mm} mm): move it to the start pose first"
    )]
    StartOffset {
        actual_mm: [f64; 2],
        actual_beta_deg: f64,
        offset_mm: f64,
        limit_mm: f64,
    },
    /// The measured sliders give no pose (forward kinematics failed).
    #[error("no pose for the measured slider positions: {0}")]
    Pose(ForwardError),
    /// The reference or the model failed (outside the workspace, singular).
    #[error("control law failed at cycle {cycle}: {error}")]
    Compute { cycle: u64, error: ControlError },
    /// The calibration before the motion failed (the message names the key).
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
}

/// The controller of the configuration, following a planned trajectory.
#[derive(Debug)]
pub struct ControlLaw {
    controller: CycleController,
    trajectory: Stoppable<Plan>,
    geometry: Geometry,
    cycle_s: f64,
    max_start_offset_m: f64,
    /// The slider calibration against the vision node before the motion.
    calibration: VisionCalibration,
    /// The slider corrections (m) of this cycle, subtracted from the measured sliders 1-3.
    correction_m: [f64; 3],
    /// Cycle at which the run is over (a requested stop has come to rest).
    end_cycle: Option<u64>,
}

impl ControlLaw {
    pub fn new(
        controller: CycleController,
        plan: Plan,
        cycle_s: f64,
        max_start_offset_m: f64,
        calibration: CalibrationSettings,
    ) -> ControlLaw {
        ControlLaw {
            geometry: *controller.geometry(),
            controller,
            trajectory: Stoppable::new(plan),
            cycle_s,
            max_start_offset_m,
            calibration: VisionCalibration::new(calibration),
            correction_m: [0.0; 3],
            end_cycle: None,
        }
    }

    /// How long the motion waits at the start pose for the calibration (s); the trajectory's
    /// time is the motion's time minus this.
    pub fn lead_s(&self) -> f64 {
        self.calibration.settings().lead_s()
    }

    /// The calibration: its offsets once the hold is over.
    pub fn calibration(&self) -> &VisionCalibration {
        &self.calibration
    }

    /// The measured motor angles of chains 1-3, corrected by the calibration.
    fn corrected_theta(&self, input: &LawInput) -> [f64; 3] {
        let to_rad = self.geometry.rad_per_m();
        std::array::from_fn(|i| input.drives[i].position_rad - self.correction_m[i] * to_rad)
    }

    pub fn controller(&self) -> &CycleController {
        &self.controller
    }

    /// Where the steady part of the run ends (s after motion start): the start of the final
    /// move home, or the end of the trajectory.
    pub fn steady_until_s(&self) -> f64 {
        let plan = self.trajectory.inner();
        self.lead_s()
            + plan
                .segments()
                .iter()
                .rev()
                .find(|s| s.label == crate::trajectory::SegmentLabel::Home)
                .map_or(plan.duration(), |s| s.t0)
    }

    /// The pose of the measured motor angles of chains 1-3 (forward kinematics), with the
    /// calibration's corrections.
    fn measured_pose(&self, input: &LawInput) -> Result<Pose, LawError> {
        let p = self.geometry.m_per_rad();
        let theta = self.corrected_theta(input);
        let z = Vector3::new(theta[0] * p, theta[1] * p, theta[2] * p);
        self.geometry.forward_kinematics(&z).map_err(LawError::Pose)
    }
}

impl CycleLaw for ControlLaw {
    type Error = LawError;

    fn start(&mut self, input: &LawInput) -> Result<(), Self::Error> {
        let m = self.measured_pose(input)?;
        let q0 = self.trajectory.sample(0.0).q;
        // Offset in the Y-Z plane, with beta counted as the arc of the platform joint r3.
        let dy = m.y - q0[0];
        let dz = m.z - q0[1];
        let db = (m.beta - q0[2]) * self.geometry.r3;
        let offset = (dy * dy + dz * dz + db * db).sqrt();
        if offset > self.max_start_offset_m {
            return Err(LawError::StartOffset {
                actual_mm: [m.y * 1e3, m.z * 1e3],
                actual_beta_deg: m.beta.to_degrees(),
                offset_mm: offset * 1e3,
                limit_mm: self.max_start_offset_m * 1e3,
            });
        }
        self.calibration = VisionCalibration::new(*self.calibration.settings());
        self.correction_m = [0.0; 3];
        self.controller.reset();
        self.controller.start_at([
            input.drives[0].position_rad,
            input.drives[1].position_rad,
            input.drives[2].position_rad,
        ]);
        Ok(())
    }

    fn compute(&mut self, input: &LawInput, out: &mut LawOutput) -> Result<(), Self::Error> {
        let k = input.cycle;
        let raw = [
            input.drives[0].position_rad,
            input.drives[1].position_rad,
            input.drives[2].position_rad,
        ];
        self.correction_m = self.calibration.update(
            k as f64 * self.cycle_s,
            raw,
            input.vision.as_ref(),
            input.vision_rejected,
            &self.geometry,
        )?;
        // Before the trajectory's start the plan rests at its start pose.
        let t_next = (k + 1) as f64 * self.cycle_s - self.lead_s();
        let reference = ReferenceWindow::sample(&self.trajectory, t_next, self.cycle_s);
        let theta = self.corrected_theta(input);
        let omega = [
            input.drives[0].velocity_rad_s,
            input.drives[1].velocity_rad_s,
            input.drives[2].velocity_rad_s,
        ];
        let fresh = input.drives[..3].iter().all(|d| d.fresh);
        let torque = [
            input.drives[0].torque_nm,
            input.drives[1].torque_nm,
            input.drives[2].torque_nm,
        ];
        let step = self
            .controller
            .step(
                &CycleInput {
                    theta,
                    omega: fresh.then_some(omega),
                    torque_nm: fresh.then_some(torque),
                    missing: [0, 1, 2].map(|i| !input.drives[i].fresh),
                },
                &reference,
            )
            .map_err(|error| LawError::Compute { cycle: k, error })?;
        let to_rad = self.geometry.rad_per_m();
        out.velocity_rad_s = step.target_velocity_rad_s;
        out.torque_nm = step.chain4.torque_nm;
        for i in 0..3 {
            out.following_error_rad[i] = step.following_error_m[i] * to_rad;
        }
        out.following_error_rad[3] = 0.0; // chain 4 is force-controlled
        let q = reference.next.q;
        out.desired_pose = Pose::from_vector(&q);
        out.measured_pose = self.measured_pose(input)?;
        for i in 0..4 {
            let r = step.reference[i];
            let mut trace = ChainTrace {
                theta_d: r.theta,
                force_n: step.forces_n[i],
                ..ChainTrace::default()
            };
            if i < 3 {
                let c = step.chains[i];
                let e = step.estimate[i];
                trace.theta = e.theta;
                trace.theta_dot = e.omega;
                trace.theta_ddot = e.alpha;
                trace.u = c.u;
                trace.u_ff = c.u_ff;
                trace.s = c.s;
                trace.dhat = c.dhat;
                trace.switching = c.w;
                if let Some(ids) = &step.identification {
                    trace.inertia_kg_m2 = Some(ids[i].inertia_kg_m2);
                    trace.inertia_in_use = Some(ids[i].in_use);
                }
            } else {
                trace.theta = input.drives[3].position_rad;
                trace.theta_dot = input.drives[3].velocity_rad_s;
                trace.u = step.chain4.torque_nm;
            }
            out.chains[i] = trace;
        }
        Ok(())
    }

    fn finished(&self, cycle: u64) -> bool {
        let t = cycle as f64 * self.cycle_s - self.lead_s();
        match self.end_cycle {
            Some(end) => cycle >= end,
            None => t >= self.trajectory.duration(),
        }
    }

    fn request_stop(&mut self, cycle: u64, ramp_s: f64) {
        let lead = self.lead_s();
        let t = cycle as f64 * self.cycle_s - lead;
        if t <= 0.0 {
            // Still at rest in the calibration hold: stop at once.
            self.end_cycle = Some(cycle + 10);
            return;
        }
        self.trajectory.request_stop(t, ramp_s);
        let rest = self.trajectory.rest_time().unwrap_or(t + ramp_s);
        // Rest, plus a few cycles for the drives to settle on it.
        self.end_cycle = Some(((rest + lead) / self.cycle_s).ceil() as u64 + 10);
    }
}
