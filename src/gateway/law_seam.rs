//! The seam between the gateway's cycle and the control law.
//!
//! The gateway owns the bus, the drives' state machines and the drive units; the law sees SI
//! quantities of the motors (rad, rad/s, N m) and answers with the commands for the next
//! interval. `control::ControlLaw` implements it with the paper's controllers; tests
//! implement it with scripted laws. The law brings its own error type
//! ([`CycleLaw::Error`]); the gateway keeps it, unnamed, in a [`LawFault`].

use std::sync::Arc;

use mechanism::Pose;

/// What one drive reported at this cycle's SYNC, in motor units.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriveSample {
    /// Motor angle theta (rad), absolute: theta = 2 pi z / p (eq. 9).
    pub position_rad: f64,
    /// Motor speed (rad/s).
    pub velocity_rad_s: f64,
    /// Motor torque (N m).
    pub torque_nm: f64,
    /// False when this cycle's TPDOs did not arrive (the values are the last ones received).
    pub fresh: bool,
}

/// The vision node's latest measurement of the platform pose.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PoseSample {
    /// The measured pose: y, z (m), beta (rad).
    pub pose: Pose,
    /// The frame counter of the measurement.
    pub frame: u16,
    /// The motion cycle in which it arrived.
    pub cycle: u64,
}

/// The law's inputs for one cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawInput {
    /// Motion cycle index, 0 at the first cycle with all drives enabled. The command computed
    /// now takes effect at the next SYNC, i.e. at time (cycle + 1) * Ts.
    pub cycle: u64,
    /// Drives of chains 1..4.
    pub drives: [DriveSample; 4],
    /// The last usable vision measurement, if any arrived yet (a frame whose status 0x2001
    /// is not valid, or occluded, is never one).
    pub vision: Option<PoseSample>,
    /// Vision frames not used so far in the run (status not valid, or occluded; before the
    /// node's first valid frame too): the calibration counts those of its window.
    pub vision_rejected: u64,
}

/// The law's commands for the next interval.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawOutput {
    /// Target velocities of chains 1..3 (rad/s of the motor).
    pub velocity_rad_s: [f64; 3],
    /// Target torque of chain 4 (N m of the motor).
    pub torque_nm: f64,
    /// theta_d - theta of every chain (rad), for the following-error limit.
    pub following_error_rad: [f64; 4],
    /// The reference pose at the instant the command takes effect.
    pub desired_pose: Pose,
    /// The pose from the measured sliders 1-3 (forward kinematics).
    pub measured_pose: Pose,
    /// The controller's internals per chain, for the log.
    pub chains: [ChainTrace; 4],
}

/// One chain's controller internals in one cycle (chain 4: force path only).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChainTrace {
    /// Desired motor angle at the instant the command takes effect (rad).
    pub theta_d: f64,
    /// Observer estimates at that instant: theta (rad), theta' (rad/s), theta'' (rad/s^2).
    pub theta: f64,
    pub theta_dot: f64,
    pub theta_ddot: f64,
    /// The control u of eq. 35 ("Kv-scaled speed"), the sliding surface s (eq. 28), the
    /// adaptive estimate Dhat (eq. 33), and `switching`: w, what stands in for sgn(s)
    /// (sgn(s) for smc and paper, the shunting neuron's output x/B for bio, 0 for pd).
    pub u: f64,
    /// The model-inverse feed-forward part of u; `u - u_ff` is what the feedback adds.
    pub u_ff: f64,
    pub s: f64,
    pub dhat: f64,
    pub switching: f64,
    /// Slider force of the force distribution (N): f1..f4 (eq. 12, chain 4 in force mode).
    pub force_n: f64,
    /// The identified rotor inertia (kg m^2) and whether the law uses it, when
    /// `controller.identification` is on (chains 1-3; docs/control.md section 10d).
    pub inertia_kg_m2: Option<f64>,
    pub inertia_in_use: Option<bool>,
}

/// A control law driven by the gateway's cycle.
pub trait CycleLaw {
    /// Why the law refuses to start or to go on; it ends the run as
    /// [`GatewayFault::Law`](super::GatewayFault::Law), its message unchanged.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Called once, when all drives are enabled, with their first values. May refuse, e.g. when
    /// the mechanism is not at the trajectory's start.
    fn start(&mut self, input: &LawInput) -> Result<(), Self::Error>;

    /// Computes the commands of the next interval. Called once per SYNC; must not allocate.
    fn compute(&mut self, input: &LawInput, out: &mut LawOutput) -> Result<(), Self::Error>;

    /// True once the trajectory is over (or a requested stop has brought the reference to
    /// rest): the gateway then disables the drives.
    fn finished(&self, cycle: u64) -> bool;

    /// A controlled stop from motion cycle `cycle` on: bring the reference to rest within
    /// `ramp_s` seconds (smoothly), keep controlling, then report [`finished`](Self::finished).
    fn request_stop(&mut self, cycle: u64, ramp_s: f64);
}

/// A law's error as the gateway keeps it: the law's own error (any [`CycleLaw::Error`]),
/// shared, so that the fault can be cloned and sent to the shell. Displays as the law's error.
#[derive(Debug, Clone)]
pub struct LawFault(Arc<dyn std::error::Error + Send + Sync>);

impl LawFault {
    /// Keeps `error` (one allocation, at the fault).
    pub fn new<E: std::error::Error + Send + Sync + 'static>(error: E) -> Self {
        LawFault(Arc::new(error))
    }

    /// The law's error, if it is an `E`.
    pub fn downcast_ref<E: std::error::Error + 'static>(&self) -> Option<&E> {
        self.0.downcast_ref::<E>()
    }
}

impl std::fmt::Display for LawFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for LawFault {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

/// Two faults are equal when they are the same error or say the same.
impl PartialEq for LawFault {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || self.0.to_string() == other.0.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, thiserror::Error)]
    #[error("scripted law refused at cycle {0}")]
    struct Refused(u64);

    #[test]
    fn a_law_fault_says_what_the_law_said_and_gives_the_error_back() {
        let f = LawFault::new(Refused(7));
        assert_eq!(f.to_string(), "scripted law refused at cycle 7");
        assert_eq!(f.downcast_ref::<Refused>(), Some(&Refused(7)));
        assert!(f.downcast_ref::<std::fmt::Error>().is_none());
        assert_eq!(f.clone(), f);
        assert_eq!(f, LawFault::new(Refused(7)));
        assert_ne!(f, LawFault::new(Refused(8)));
    }
}
