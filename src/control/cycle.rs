//! One gateway cycle for the four chains: references by inverse kinematics, observers, the
//! three position-mode laws, the dynamics feed-forward, the force distribution and the
//! chain-4 torque. Fixed-size arrays and `nalgebra` fixed-size types only: no allocation.

use hilgate_config::{Config, ControllerKind};
use mechanism::nalgebra::{Vector3, Vector4};
use mechanism::{Dynamics, Geometry, MotorParams, Screw, chain4_force_mode, min_norm};

use super::chain_law::{
    ChainController, ChainGains, ChainInternals, ChainReference, ChainState, target_velocity_rad_s,
};
use super::error::ControlError;
use super::identify::{IdentificationSettings, InertiaEstimate, InertiaEstimator};
use super::observer::{ChainObserver, ObserverEstimate, ObserverSettings};
use super::redundant::{Chain4Command, RedundantDrive};
use crate::trajectory::{MotionLimits, PoseJet, SliderJets, Trajectory, slider_jets_at};

/// Settings of a [`CycleController`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleSettings {
    /// The law of chains 1-3.
    pub kind: ControllerKind,
    /// Its gains and limits.
    pub gains: ChainGains,
    /// The observers' noise model.
    pub observer: ObserverSettings,
    /// Cycle time `T` (s): SYNC period.
    pub cycle_s: f64,
    /// Evaluate the feed-forward for the middle of the interval over which the command is held
    /// (`t_{k+1} + T/2`) instead of its start (docs/control.md, "Hold compensation"). Not
    /// applied to the `paper` law, which is kept as printed.
    pub hold_compensation: bool,
    /// Compensate the observers' estimate of the lumped disturbance `D` in the `bio` and
    /// `smc` laws, in addition to the adaptive `Dhat` (docs/control.md, "Disturbance
    /// feed-forward").
    pub disturbance_feedforward: bool,
    /// Preload added to the chain-4 force of the minimum-norm distribution (N).
    pub f4_preload_n: f64,
    /// Rated torque of the chain-4 drive (N m), the unit of its CST target.
    pub rated_torque_nm: f64,
    /// Slider following error that stops the motion (m).
    pub max_following_error_m: f64,
    /// Online identification of the rotor inertias (`controller.identification`; `None`:
    /// off, the nominal model throughout). docs/control.md section 10d.
    pub identification: Option<IdentificationSettings>,
}

impl CycleSettings {
    /// From a configuration: `[controller]` (gains, observer noise model, hold compensation,
    /// disturbance feed-forward, chain-4 preload), `[motor]` (rated torque), `[canopen]`
    /// (cycle), `[trajectory.limits]` (motor speed), `[safety]` (following error).
    #[must_use]
    pub fn from_config(config: &Config) -> Self {
        let limits = MotionLimits::from_config(&config.trajectory.limits);
        let motor = config.motor_params();
        Self {
            kind: config.controller.kind,
            gains: ChainGains::from_config(
                &config.controller,
                &motor,
                limits.max_motor_speed_rad_s,
            ),
            observer: ObserverSettings {
                position_noise_rad: config.controller.observer_position_noise_rad,
                velocity_noise_rad_s: config.controller.observer_velocity_noise_rad_s,
                jerk_noise_density: config.controller.observer_jerk_density,
                disturbance_density: config.controller.observer_disturbance_density,
                estimate_disturbance: true,
            },
            cycle_s: config.canopen.cycle().as_secs_f64(),
            hold_compensation: config.controller.hold_compensation,
            disturbance_feedforward: config.controller.disturbance_feedforward,
            f4_preload_n: config.controller.f4_preload_n,
            rated_torque_nm: f64::from(config.motor_of(4).rated_torque_mnm) * 1e-3,
            max_following_error_m: config.safety.max_following_error_mm * 1e-3,
            identification: config
                .controller
                .identification
                .then(IdentificationSettings::default),
        }
    }
}

/// The measurements of cycle `k`, sampled by the drives at SYNC `k` (time `t_k`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleInput {
    /// Motor angles of chains 1-3 (rad) in the convention of eq. 9, `theta_i = 2 pi z_i / p`
    /// with `z_i` the inverse-kinematics slider coordinate (the drive interface applies the
    /// home offset).
    pub theta: [f64; 3],
    /// Measured motor velocities of chains 1-3 (rad/s), if the drives send them.
    pub omega: Option<[f64; 3]>,
    /// Measured motor torques of chains 1-3 (N m, torque actual 0x6077), if the drives send
    /// them; used by the identification only.
    pub torque_nm: Option<[f64; 3]>,
    /// The chains whose angle was not measured at `t_k` (their TPDO missed the cycle):
    /// `theta[i]` is ignored and the observer predicts without a correction, from the
    /// commands it knows (a Kalman filter's time update alone). An observer not started yet
    /// starts at `theta[i]` all the same.
    pub missing: [bool; 3],
}

/// The reference over the hold interval of the command being computed: the pose jet at
/// `t_{k+1}` (when the command takes effect) and at `t_{k+1} + T/2` (the middle of the interval
/// over which it is held).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceWindow {
    /// At `t_{k+1}`.
    pub next: PoseJet,
    /// At `t_{k+1} + T/2`.
    pub mid: PoseJet,
}

impl ReferenceWindow {
    /// Samples `trajectory` at `t_next` and `t_next + cycle_s / 2`.
    #[must_use]
    pub fn sample<T: Trajectory + ?Sized>(trajectory: &T, t_next: f64, cycle_s: f64) -> Self {
        Self {
            next: trajectory.sample(t_next),
            mid: trajectory.sample(t_next + 0.5 * cycle_s),
        }
    }

    /// A constant reference (both instants the same jet).
    #[must_use]
    pub fn constant(jet: PoseJet) -> Self {
        Self {
            next: jet,
            mid: jet,
        }
    }
}

/// Everything one cycle computed: the commands and the internals for logging.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleOutput {
    /// Commands `u` of chains 1-3 (Kv-scaled speed), to take effect at `t_{k+1}`.
    pub u: [f64; 3],
    /// The drives' target velocities `u / Kv` (rad/s), CSV mode.
    pub target_velocity_rad_s: [f64; 3],
    /// The laws' internals (s, e1..e3, Dhat, switching term, neuron state).
    pub chains: [ChainInternals; 3],
    /// The observers' predictions at `t_{k+1}`.
    pub estimate: [ObserverEstimate; 3],
    /// Motor-angle references of chains 1-4 at `t_{k+1}`.
    pub reference: [ChainReference; 4],
    /// Slider following errors of chains 1-3, estimate minus reference at `t_{k+1}` (m).
    pub following_error_m: [f64; 3],
    /// Dynamics feed-forward `tau = M qdd + C qd + G` at the desired state (N, N, N m).
    pub tau: Vector3<f64>,
    /// Slider forces with chain 4 in force mode (N), `J^T F = tau`.
    pub forces_n: Vector4<f64>,
    /// The chain-4 CST command.
    pub chain4: Chain4Command,
    /// The identification of chains 1-3 (when on).
    pub identification: Option<[InertiaEstimate; 3]>,
}

/// The three chain controllers and observers, the dynamics and the chain-4 torque path.
///
/// Call [`CycleController::step`] once per cycle, during `[t_k, t_{k+1})`, with the angles
/// sampled at SYNC `k` and the reference around `t_{k+1}`; send the result so that it takes
/// effect at SYNC `k+1`. See `docs/control.md` for the timing.
#[derive(Debug, Clone)]
pub struct CycleController {
    geometry: Geometry,
    dynamics: Dynamics,
    motor: MotorParams,
    drive4: RedundantDrive,
    settings: CycleSettings,
    chains: [ChainController; 3],
    observers: [ChainObserver; 3],
    /// The identification of chains 1-3 (when on) and the nominal `a2 / b`.
    identifiers: Option<[InertiaEstimator; 3]>,
    a2_over_b: f64,
    /// The commands in effect over `[t_k, t_{k+1}]` (the previous cycle's output).
    applied: [f64; 3],
    last: CycleOutput,
}

fn chain_no(i: usize) -> u8 {
    // i < 4 by construction.
    u8::try_from(i + 1).unwrap_or(u8::MAX)
}

fn renumber(e: ControlError, chain: u8) -> ControlError {
    match e {
        ControlError::NonFinite { quantity, .. } => ControlError::NonFinite { chain, quantity },
        other => other,
    }
}

impl CycleController {
    /// A controller for `dynamics` (geometry and masses), the nominal drive `motor` of every
    /// chain and the `screw` of chain 4.
    ///
    /// # Errors
    /// Invalid settings, motor or screw parameters, or a failed observer design.
    pub fn new(
        dynamics: Dynamics,
        motor: MotorParams,
        screw: Screw,
        settings: CycleSettings,
    ) -> Result<Self, ControlError> {
        for (what, value) in [
            ("cycle time", settings.cycle_s),
            ("max following error", settings.max_following_error_m),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::InvalidParameter { what, value });
            }
        }
        if !settings.f4_preload_n.is_finite() {
            return Err(ControlError::InvalidParameter {
                what: "f4 preload",
                value: settings.f4_preload_n,
            });
        }
        let chain = ChainController::new(settings.kind, settings.gains, &motor, settings.cycle_s)?;
        let observer = ChainObserver::new(&motor, settings.cycle_s, &settings.observer)?;
        let identifiers = match settings.identification {
            Some(id) => Some([InertiaEstimator::new(motor.j, settings.cycle_s, id)?; 3]),
            None => None,
        };
        Ok(Self {
            geometry: *dynamics.geometry(),
            dynamics,
            motor,
            drive4: RedundantDrive::new(&motor, screw, settings.rated_torque_nm)?,
            settings,
            chains: [chain; 3],
            observers: [observer; 3],
            identifiers,
            a2_over_b: motor.a2()? / motor.b()?,
            applied: [0.0; 3],
            last: CycleOutput::default(),
        })
    }

    /// The controller of a configuration ([`CycleSettings::from_config`], the geometry,
    /// masses, gravity, motor and screw of `config`).
    ///
    /// # Errors
    /// As [`CycleController::new`], and [`ControlError::Dynamics`] for invalid masses.
    pub fn from_config(config: &Config) -> Result<Self, ControlError> {
        let dynamics = Dynamics::new(config.geometry_si(), config.mass_properties())?
            .with_gravity(config.masses.gravity_m_s2)?;
        let settings = CycleSettings::from_config(config);
        let mut c = Self::new(dynamics, config.motor_params(), config.screw(), settings)?;
        c.drive4 = RedundantDrive::new(
            &config.motor_params_of(4),
            config.screw(),
            settings.rated_torque_nm,
        )?;
        Ok(c)
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &CycleSettings {
        &self.settings
    }

    /// The geometry.
    #[must_use]
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The chain-4 drive model.
    #[must_use]
    pub fn redundant_drive(&self) -> &RedundantDrive {
        &self.drive4
    }

    /// The output of the last [`CycleController::step`] (also after a following error).
    #[must_use]
    pub fn last_output(&self) -> &CycleOutput {
        &self.last
    }

    /// Back to the initial state: laws and observers reset, no command applied.
    pub fn reset(&mut self) {
        for c in &mut self.chains {
            c.reset();
        }
        for o in &mut self.observers {
            o.reset();
        }
        if let Some(ids) = &mut self.identifiers {
            for e in ids {
                e.reset();
            }
        }
        self.applied = [0.0; 3];
        self.last = CycleOutput::default();
    }

    /// Starts the observers at the angles `theta` at rest (otherwise the first
    /// [`CycleController::step`] starts them at its measurement).
    pub fn start_at(&mut self, theta: [f64; 3]) {
        for (o, th) in self.observers.iter_mut().zip(theta) {
            o.start_at(th);
        }
    }

    /// Tells the controller which commands are actually in effect over the current interval,
    /// when they differ from the last output (a dropped RPDO, a stop).
    pub fn note_applied(&mut self, u: [f64; 3]) {
        self.applied = u;
    }

    /// The motor-angle jets of `jet` and its inverse-kinematics solution.
    fn references(
        &self,
        jet: &PoseJet,
    ) -> Result<(mechanism::Configuration, SliderJets), ControlError> {
        let cfg = self.geometry.configure(&jet.pose())?;
        let theta = slider_jets_at(&self.geometry, &cfg, jet).motor_angles(self.geometry.pitch);
        Ok((cfg, theta))
    }

    /// One cycle `k` (module doc and `docs/control.md`): corrects the observers with the
    /// angles measured at `t_k`, propagates them to `t_{k+1}` with the commands in effect,
    /// and computes the commands for `t_{k+1}` from the predicted states and `reference`.
    ///
    /// # Errors
    /// [`ControlError::NonFiniteMeasurement`], [`ControlError::NonFiniteReference`],
    /// [`ControlError::Kinematics`] (reference outside the workspace, naming the chain),
    /// dynamics or force-distribution failures, and [`ControlError::FollowingError`] when a
    /// chain lags by more than the limit: the motion must stop (the outputs of the cycle are
    /// in [`CycleController::last_output`]). No error leaves the controller's state NaN.
    pub fn step(
        &mut self,
        input: &CycleInput,
        reference: &ReferenceWindow,
    ) -> Result<CycleOutput, ControlError> {
        for (i, th) in input.theta.iter().enumerate() {
            if !th.is_finite() {
                return Err(ControlError::NonFiniteMeasurement {
                    chain: chain_no(i),
                    quantity: "angle",
                });
            }
        }
        if let Some(ids) = &mut self.identifiers {
            let mut estimates = [InertiaEstimate::default(); 3];
            for (i, (e, est)) in ids.iter_mut().zip(&mut estimates).enumerate() {
                let sample = match (input.omega, input.torque_nm) {
                    (Some(w), Some(t)) => Some((w[i], t[i])),
                    _ => None,
                };
                *est = e.update(sample);
            }
            for (c, est) in self.chains.iter_mut().zip(&estimates) {
                c.set_model_scale(est.model_scale);
            }
            self.last.identification = Some(estimates);
        }
        if let Some(w) = input.omega {
            for (i, v) in w.iter().enumerate() {
                if !v.is_finite() {
                    return Err(ControlError::NonFiniteMeasurement {
                        chain: chain_no(i),
                        quantity: "velocity",
                    });
                }
            }
        }
        if !(reference.next.is_finite() && reference.mid.is_finite()) {
            return Err(ControlError::NonFiniteReference);
        }
        let hold = self.settings.hold_compensation;
        let (cfg_next, th_next) = self.references(&reference.next)?;
        let (cfg_mid, th_mid, jet_mid) = if hold {
            let (c, t) = self.references(&reference.mid)?;
            (c, t, reference.mid)
        } else {
            (cfg_next, th_next, reference.next)
        };

        let mut out = CycleOutput {
            identification: self.last.identification,
            ..CycleOutput::default()
        };
        let to_slider = self.geometry.m_per_rad();
        let mut worst: Option<(u8, f64)> = None;
        for i in 0..4 {
            out.reference[i] = ChainReference {
                theta: th_next.z[i],
                omega: th_next.zd[i],
                alpha: th_next.zdd[i],
                jerk: th_next.zddd[i],
            };
        }
        for i in 0..3 {
            // With the identification, the observer runs on the identified model: the part
            // of `b u + a2 x2` the nominal model misses is a known input (section 10d).
            let applied = match &out.identification {
                Some(ids) => {
                    let r = ids[i].model_scale;
                    let w = self.observers[i].estimate().omega;
                    self.applied[i] * r + (r - 1.0) * self.a2_over_b * w
                }
                None => self.applied[i],
            };
            let est = if input.missing[i] && self.observers[i].started() {
                self.observers[i].predict(applied)
            } else {
                self.observers[i].update(input.theta[i], input.omega.map(|w| w[i]), applied)
            };
            let state = ChainState {
                theta: est.theta,
                omega: est.omega,
                alpha: est.alpha,
                disturbance: if self.settings.disturbance_feedforward {
                    est.disturbance
                } else {
                    0.0
                },
            };
            let r = out.reference[i];
            let ctl = &mut self.chains[i];
            let correction = if hold && ctl.kind() != ControllerKind::Paper {
                let r_mid = ChainReference {
                    theta: th_mid.z[i],
                    omega: th_mid.zd[i],
                    alpha: th_mid.zdd[i],
                    jerk: th_mid.zddd[i],
                };
                ctl.feedforward(&r_mid) - ctl.feedforward(&r)
            } else {
                0.0
            };
            let internals = ctl
                .update(&state, &r, correction)
                .map_err(|e| renumber(e, chain_no(i)))?;
            out.u[i] = internals.u;
            out.target_velocity_rad_s[i] = target_velocity_rad_s(internals.u, self.motor.k_v);
            out.chains[i] = internals;
            out.estimate[i] = est;
            let fe = (est.theta - r.theta) * to_slider;
            out.following_error_m[i] = fe;
            if fe.abs() > self.settings.max_following_error_m
                && worst.is_none_or(|(_, w)| fe.abs() > w.abs())
            {
                worst = Some((chain_no(i), fe));
            }
        }

        // Dynamics and forces for the hold interval.
        let terms = self.dynamics.evaluate_at(&cfg_mid, &jet_mid.qd)?;
        out.tau = terms.inverse_dynamics(&jet_mid.qdd)?;
        let f_min = min_norm(&terms.jacobian, &out.tau)?;
        let f4 = f_min[3] + self.settings.f4_preload_n;
        out.forces_n = chain4_force_mode(&terms.jacobian, &out.tau, f4)?;
        out.chain4 = self.drive4.command(f4, th_mid.zdd[3])?;

        self.applied = out.u;
        self.last = out;
        if let Some((chain, error_m)) = worst {
            return Err(ControlError::FollowingError {
                chain,
                error_m,
                limit_m: self.settings.max_following_error_m,
            });
        }
        Ok(out)
    }

    /// [`CycleController::step`] with the reference sampled from `trajectory` at `t_next`
    /// (the instant the commands take effect) and `t_next + T/2`.
    ///
    /// # Errors
    /// As [`CycleController::step`].
    pub fn step_trajectory<T: Trajectory + ?Sized>(
        &mut self,
        input: &CycleInput,
        trajectory: &T,
        t_next: f64,
    ) -> Result<CycleOutput, ControlError> {
        let window = ReferenceWindow::sample(trajectory, t_next, self.settings.cycle_s);
        self.step(input, &window)
    }
}
