//! The plant: four servo drives (eq. 14 and its torque-mode extension), four compliant chains
//! and the rigid-body mechanism (eq. 11), integrated in fixed sub-steps, deterministic for a
//! seed and an input sequence. The model, the integration and its limits are in
//! `docs/plant.md`.
//!
//! [`Plant`] is a state machine driven by its caller (the CANopen drive emulation, the
//! lockstep harness); it never reads a clock. Its methods are of four kinds:
//!
//! - construction: [`Plant::new`] (at `simulation.initial_*`) or [`Plant::at_pose`],
//!   assembled at rest with the chains carrying gravity and no internal preload;
//! - inputs, held until changed and taking effect at the next sub-step:
//!   [`Plant::set_drive_input`], [`Plant::set_external_wrench`];
//! - time: [`Plant::advance_to`], [`Plant::advance_by`], [`Plant::step`] (integer
//!   microseconds; the state lives on the grid `k * sub_step_us`);
//! - getters: [`Plant::drive`] (what a drive measures: position in rad and encoder
//!   increments, velocity, torque, current), the chain forces, the true pose and its rate
//!   ([`Plant::vision_pose`] for the vision node), energies, modes, the parameter
//!   uncertainty, and [`Plant::state`] for bit-level comparisons.
//!
//! Advancing does not allocate. A failure (the platform leaving its workspace, a non-finite
//! state) leaves the state at the last good sub-step and is latched: every later call to
//! advance returns the same error. The plant never holds a NaN.
//!
//! ```
//! use hil_sim::plant::{Chain, DriveInput, Plant};
//!
//! let config = hilgate_config::load_default()?;
//! let mut plant = Plant::new(&config)?;
//! for chain in Chain::ALL {
//!     plant.set_drive_input(chain, DriveInput::Velocity { rad_s: 0.0 })?;
//! }
//! plant.advance_to(2_000)?; // one 2 ms cycle: 20 sub-steps of 100 us
//! let pose = plant.vision_pose();
//! assert!(pose.y.abs() < 1e-3);
//! let f = plant.chain_forces();
//! assert!(f.iter().all(|v| v.is_finite()));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod chain;
mod disturbance;
mod drive_motor;
mod error;
mod friction;
mod local_kinematics;
mod modes;
mod perturbation;

pub use chain::{Chain, ChainCompliance};
pub use disturbance::Disturbance;
pub use drive_motor::{
    DriveInput, DriveMotor, DriveMotorParams, DriveRegime, QUICK_STOP_STANDSTILL_RAD_S, Zoh,
};
pub use error::PlantError;
pub use friction::{SliderFriction, tanh};
pub use local_kinematics::{MAX_EXCURSION_BETA_RAD, MAX_EXCURSION_Y_M};
pub use modes::{ModalAnalysis, RotorMode};
pub use perturbation::{Eq15, MotorUncertainty, Perturbation};

use core::f64::consts::PI;

use hilgate_config::Config;
use mechanism::nalgebra::{Matrix3, Matrix4x3, Vector3, Vector4};
use mechanism::{
    Configuration, CurrentLoop, Dynamics, ForceError, Geometry, KinematicsError, MotorParams, Pose,
    Screw, internal_force_direction, min_norm,
};

use local_kinematics::LocalKinematics;
use modes::ModalInputs;

/// What a drive measures, as its CANopen objects would report it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveReadout {
    /// Motor angle (rad); 0 at the nominal home (zero) pose.
    pub position_rad: f64,
    /// Position actual value (0x6064): `floor(theta / (2 pi) * increments_per_rev)`,
    /// wrapped to `i32`.
    pub position_increments: i32,
    /// Motor speed (rad/s).
    pub velocity_rad_s: f64,
    /// Velocity actual value (0x606C): `round(w / (2 pi) * increments_per_rev)` per second,
    /// wrapped to `i32`.
    pub velocity_increments_per_s: i32,
    /// Motor torque `1.5 Ktp i` (N m) of the actual motor.
    pub torque_nm: f64,
    /// Winding current (A).
    pub current_a: f64,
    /// The regime the drive runs in.
    pub regime: DriveRegime,
    /// A quick stop has brought the motor to standstill ("motion stopped").
    pub quick_stop_complete: bool,
}

/// The dynamic state of the plant, for bit-for-bit comparisons of runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Simulated time of the state (us), a multiple of the sub-step.
    pub t_us: u64,
    /// Pose `q = (y, z, beta)` (m, m, rad).
    pub q: Vector3<f64>,
    /// Pose rate (m/s, m/s, rad/s).
    pub qd: Vector3<f64>,
    /// Pose acceleration of the last sub-step (m/s^2, m/s^2, rad/s^2).
    pub qdd: Vector3<f64>,
    /// Each drive's `(theta, w, i, xi)`.
    pub motors: [Vector4<f64>; 4],
    /// Each drive's quick-stop ramp reference (rad/s).
    pub ramps: [f64; 4],
    /// The disturbance samples in force (rad/s^3).
    pub disturbance: [f64; 4],
    /// Words drawn so far from each disturbance stream.
    pub rng_words: [u128; 4],
}

impl PlantState {
    /// Every `f64` of the state as its bit pattern (q, qd, qdd, motors, ramps, disturbance).
    #[must_use]
    pub fn bits(&self) -> [u64; 33] {
        let mut out = [0u64; 33];
        let values = self
            .q
            .iter()
            .chain(self.qd.iter())
            .chain(self.qdd.iter())
            .chain(self.motors.iter().flat_map(|m| m.iter()))
            .chain(self.ramps.iter())
            .chain(self.disturbance.iter());
        for (o, v) in out.iter_mut().zip(values) {
            *o = v.to_bits();
        }
        out
    }
}

/// The plant's energy, for sanity checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantEnergy {
    /// Kinetic energy of the mechanism `qd^T M qd / 2` (J).
    pub mechanism_kinetic: f64,
    /// Potential energy of gravity (J; zero with every centre of mass at `z = 0`).
    pub gravity: f64,
    /// Energy stored in the four chain springs `k sum (s - z - err)^2 / 2` (J).
    pub springs: f64,
    /// Kinetic energy of the four rotors `J w^2 / 2` (J).
    pub rotors: f64,
}

impl PlantEnergy {
    /// The sum of all four (J).
    #[must_use]
    pub fn total(&self) -> f64 {
        self.mechanism_kinetic + self.gravity + self.springs + self.rotors
    }
}

/// The rigid-body terms held between two evaluations.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Inertia {
    m_inv: Matrix3<f64>,
    coriolis: Matrix3<f64>,
    gravity: Vector3<f64>,
}

/// The emulated machine. See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    // Constants.
    h: f64,
    h_us: u64,
    update_every: u64,
    /// Sub-steps left until the next re-evaluation of `M`, `C`, `G`.
    until_update: u64,
    geometry: Geometry,
    dynamics: Dynamics,
    screw: Screw,
    /// `p / (2 pi eta)` (N m/N): [`Screw::load_torque`] of 1 N.
    torque_per_newton: f64,
    chain: ChainCompliance,
    friction: SliderFriction,
    increments_per_rev: f64,
    modes: ModalAnalysis,
    uncertainty: MotorUncertainty,
    // Drives.
    drives: [DriveMotor; 4],
    disturbance: Disturbance,
    // Mechanism.
    q: Vector3<f64>,
    qd: Vector3<f64>,
    qdd: Vector3<f64>,
    z: Vector4<f64>,
    z_dot: Vector4<f64>,
    jacobian: Matrix4x3<f64>,
    force: Vector4<f64>,
    friction_force: Vector4<f64>,
    wrench: Vector3<f64>,
    inertia: Inertia,
    kin: LocalKinematics,
    // Time.
    steps: u64,
    clock_us: u64,
    failed: Option<PlantError>,
}

fn invalid(key: &'static str, value: f64, reason: &'static str) -> PlantError {
    PlantError::InvalidParameter { key, value, reason }
}

/// The held terms; `None` unless `M` is positive definite (Sylvester's criterion) with a
/// finite inverse (closed-form 3x3).
fn inertia_of(m: &Matrix3<f64>, c: &Matrix3<f64>, g: &Vector3<f64>) -> Option<Inertia> {
    let minor2 = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    if !(m[(0, 0)] > 0.0 && minor2 > 0.0 && m.determinant() > 0.0) {
        return None;
    }
    let m_inv = m.try_inverse()?;
    m_inv.sum().is_finite().then_some(Inertia {
        m_inv,
        coriolis: *c,
        gravity: *g,
    })
}

fn kinematics_error(e: KinematicsError, t_us: u64) -> PlantError {
    match e {
        KinematicsError::OutOfWorkspace {
            chain,
            offset,
            leg_length,
        } => PlantError::OutOfWorkspace {
            chain,
            t_us,
            offset_m: offset,
            leg_length_m: leg_length,
        },
        _ => PlantError::NonFinite { what: "pose", t_us },
    }
}

impl Plant {
    /// The plant of `config`, assembled at `simulation.initial_*`.
    ///
    /// # Errors
    /// See [`Plant::at_pose`].
    pub fn new(config: &Config) -> Result<Self, PlantError> {
        Self::at_pose(config, config.simulation.initial_pose())
    }

    /// The plant of `config`, assembled at rest at `pose`: every chain carries its share of
    /// gravity (the minimum-norm distribution of eq. 12, so no internal preload) with the
    /// matching static deflection, the drives are disabled, and motor angle 0 is the
    /// nominal home.
    ///
    /// # Errors
    /// [`PlantError::InvalidParameter`], [`PlantError::Motor`], [`PlantError::Dynamics`]
    /// for invalid parameters; [`PlantError::InitialPose`] for a pose outside the workspace;
    /// [`PlantError::Unstable`] when the sub-step is too long for the chain stiffness,
    /// damping or friction.
    pub fn at_pose(config: &Config, pose: Pose) -> Result<Self, PlantError> {
        let sim = &config.simulation;
        let h_us = u64::from(sim.sub_step_us);
        if h_us == 0 {
            return Err(invalid(
                "simulation.sub_step_us",
                0.0,
                "must be at least 1 us",
            ));
        }
        let update_us = u64::from(sim.dynamics_update_us);
        if update_us == 0 || update_us % h_us != 0 {
            return Err(invalid(
                "simulation.dynamics_update_us",
                update_us as f64,
                "must be a positive multiple of simulation.sub_step_us",
            ));
        }
        let h = h_us as f64 * 1e-6;

        let perturbation = Perturbation::from_config(&sim.perturbation);
        let geometry = config.geometry_si();
        let masses = perturbation.actual_masses(&config.mass_properties());
        let dynamics = Dynamics::new(geometry, masses)?.with_gravity(config.masses.gravity_m_s2)?;
        let screw = config.screw();
        screw
            .validate()
            .map_err(|source| PlantError::Motor { chain: 0, source })?;

        // Chains 1-3: the speed-mode motor of eq. 14 ([motor]); chain 4: [motor4] if given.
        let drive_of = |chain: u8| -> Result<DriveMotor, PlantError> {
            let nominal = config.motor_params_of(chain);
            let params = DriveMotorParams {
                nominal,
                actual: perturbation.actual_motor(&nominal),
                current_loop: CurrentLoop {
                    bandwidth: config.motor_of(chain).current_loop_bandwidth_rad_s,
                },
                brake_when_disabled: sim.drive.brake_when_disabled,
                quick_stop_decel_rad_s2: sim.drive.quick_stop_decel_rad_s2,
            };
            DriveMotor::new(&params, h)
        };
        let drive = drive_of(1)?;
        let drive4 = drive_of(4)?;
        // The motor uncertainty of eq. 16-17 is reported for the speed-mode chains.
        let nominal = config.motor_params();

        let k = sim.chain.stiffness_n_per_m;
        if !(k.is_finite() && k > 0.0) {
            return Err(invalid(
                "simulation.chain.stiffness_n_per_m",
                k,
                "must be positive",
            ));
        }
        let zeta = sim.chain.damping_ratio;
        if !(zeta.is_finite() && zeta >= 0.0) {
            return Err(invalid(
                "simulation.chain.damping_ratio",
                zeta,
                "must be at least 0",
            ));
        }
        let friction = SliderFriction::from_config(&sim.friction);
        if !(friction.width.is_finite() && friction.width > 0.0) {
            return Err(invalid(
                "simulation.friction.tanh_width_m_s",
                friction.width,
                "must be positive",
            ));
        }
        for v in friction.coulomb.iter().chain(friction.viscous.iter()) {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(invalid(
                    "simulation.friction",
                    *v,
                    "forces must be at least 0",
                ));
            }
        }
        let wrong_error = perturbation.geometry_error.iter().find(|e| !e.is_finite());
        if let Some(e) = wrong_error {
            return Err(invalid(
                "simulation.perturbation.geometry_error_mm",
                *e,
                "not finite",
            ));
        }

        let cfg0 = geometry.configure(&pose)?;
        let jac0 = cfg0.jacobian();
        let rest = dynamics.evaluate_at(&cfg0, &Vector3::zeros())?;
        let unstable_model = PlantError::Unstable {
            quantity: "mass matrix",
            value: f64::NAN,
            limit: 0.0,
            hint: "the mass matrix is not positive definite; check [masses]",
        };
        let omega = ModalAnalysis::slider_frequencies(&rest.m, &jac0, k).ok_or(unstable_model)?;
        let c = if omega[0] > 0.0 {
            2.0 * zeta * k / omega[0]
        } else {
            0.0
        };
        let rotor_inertia = [1, 2, 3, 4].map(|chain| {
            screw.efficiency * perturbation.actual_motor(&config.motor_params_of(chain)).j
        });
        let modes = ModalAnalysis::new(&ModalInputs {
            mass: &rest.m,
            jacobian: &jac0,
            stiffness: k,
            damping: c,
            friction_damping: [0, 1, 2, 3].map(|i| friction.max_damping(i)),
            rotor_inertia,
            rad_per_m: geometry.rad_per_m(),
        })
        .ok_or(unstable_model)?;
        modes.check_stability(h)?;

        let chain = ChainCompliance {
            stiffness: k,
            damping: c,
            geometry_error: perturbation.geometry_error,
            home: geometry.home_sliders()?,
            pitch: geometry.pitch,
        };
        // Static equilibrium: J^T F = G with F in the range of J (no internal force).
        let f0 = min_norm(&jac0, &rest.g)?;
        let z0 = cfg0.sliders();
        let drives = [0, 1, 2, 3].map(|i| {
            let mut d = if i == 3 {
                drive4.clone()
            } else {
                drive.clone()
            };
            let s = z0[i] + chain.geometry_error[i] + f0[i] / k;
            d.place(chain.motor_angle(i, s));
            d
        });
        let inertia = inertia_of(&rest.m, &rest.c, &rest.g).ok_or(unstable_model)?;
        let increments = sim.drive.encoder_increments_per_rev;
        if increments == 0 {
            return Err(invalid(
                "simulation.drive.encoder_increments_per_rev",
                0.0,
                "must be positive",
            ));
        }

        let mut plant = Self {
            h,
            h_us,
            update_every: update_us / h_us,
            until_update: update_us / h_us,
            geometry,
            dynamics,
            screw,
            torque_per_newton: screw
                .load_torque(1.0)
                .map_err(|source| PlantError::Motor { chain: 0, source })?,
            chain,
            friction,
            increments_per_rev: f64::from(increments),
            modes,
            uncertainty: MotorUncertainty::new(&nominal, &perturbation.actual_motor(&nominal))
                .map_err(|source| PlantError::Motor { chain: 0, source })?,
            drives,
            disturbance: Disturbance::new(
                sim.seed,
                sim.disturbance_amplitude,
                sim.disturbance_hold_us,
            ),
            q: pose.to_vector(),
            qd: Vector3::zeros(),
            qdd: Vector3::zeros(),
            z: z0,
            z_dot: Vector4::zeros(),
            jacobian: jac0,
            force: Vector4::zeros(),
            friction_force: Vector4::zeros(),
            wrench: Vector3::zeros(),
            inertia,
            kin: LocalKinematics::new(&cfg0)?,
            steps: 0,
            clock_us: 0,
            failed: None,
        };
        let (nut, nut_dot) = plant.nuts();
        let (f, ff) = plant.forces(&z0, &Vector4::zeros(), &nut, &nut_dot);
        plant.force = f;
        plant.friction_force = ff;
        plant.qdd = plant.acceleration(&jac0, &f, &ff, &Vector3::zeros(), &inertia);
        Ok(plant)
    }

    // ---- inputs ---------------------------------------------------------------------

    /// Sets what drive `chain` does from the next sub-step on (held until changed).
    ///
    /// # Errors
    /// [`PlantError::NonFiniteInput`] for a non-finite target (nothing changes).
    pub fn set_drive_input(&mut self, chain: Chain, input: DriveInput) -> Result<(), PlantError> {
        self.drives[chain.index()]
            .set_input(input)
            .map_err(|_| PlantError::NonFiniteInput {
                chain: chain.number(),
                what: "drive target",
            })
    }

    /// The input in force on drive `chain`.
    #[must_use]
    pub fn drive_input(&self, chain: Chain) -> DriveInput {
        self.drives[chain.index()].input()
    }

    /// Sets an external generalised force on the platform `(F_y [N], F_z [N], M_beta [N m])`,
    /// held until changed (a payload, a push, a fault); zero at construction.
    ///
    /// # Errors
    /// [`PlantError::NonFiniteInput`] for a non-finite wrench (nothing changes).
    pub fn set_external_wrench(&mut self, wrench: Vector3<f64>) -> Result<(), PlantError> {
        if wrench.iter().all(|v| v.is_finite()) {
            // The acceleration the next sub-step starts from (velocity Verlet's first kick)
            // takes the new wrench, so it acts over whole sub-steps only.
            self.qdd += self.inertia.m_inv * (wrench - self.wrench);
            self.wrench = wrench;
            Ok(())
        } else {
            Err(PlantError::NonFiniteInput {
                chain: 0,
                what: "external wrench",
            })
        }
    }

    // ---- time -----------------------------------------------------------------------

    /// Integrates every sub-step that ends at or before `t_us`; the remainder stays
    /// pending. `t_us` must not be before the last time asked for.
    ///
    /// # Errors
    /// [`PlantError::TimeWentBackwards`] (nothing changes), or the latched failure of a
    /// sub-step ([`PlantError::OutOfWorkspace`], [`PlantError::NonFinite`],
    /// [`PlantError::MotorDiverged`]).
    pub fn advance_to(&mut self, t_us: u64) -> Result<(), PlantError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        if t_us < self.clock_us {
            return Err(PlantError::TimeWentBackwards {
                now_us: self.clock_us,
                requested_us: t_us,
            });
        }
        self.clock_us = t_us;
        while self.steps.saturating_add(1).saturating_mul(self.h_us) <= t_us {
            self.step_once()?;
        }
        Ok(())
    }

    /// [`Plant::advance_to`] the last time asked for plus `dt_us`.
    ///
    /// # Errors
    /// As [`Plant::advance_to`].
    pub fn advance_by(&mut self, dt_us: u64) -> Result<(), PlantError> {
        self.advance_to(self.clock_us.saturating_add(dt_us))
    }

    /// Integrates exactly one sub-step.
    ///
    /// # Errors
    /// The latched failure of a sub-step (see [`Plant::advance_to`]).
    pub fn step(&mut self) -> Result<(), PlantError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        self.step_once()?;
        self.clock_us = self.clock_us.max(self.now_us());
        Ok(())
    }

    fn step_once(&mut self) -> Result<(), PlantError> {
        match self.sub_step() {
            Ok(()) => {
                self.steps += 1;
                Ok(())
            }
            Err(e) => {
                self.failed = Some(e);
                Err(e)
            }
        }
    }

    /// Nut positions and velocities `s = theta p / (2 pi) + h`, `s' = w p / (2 pi)` (m, m/s).
    #[inline]
    fn nuts(&self) -> (Vector4<f64>, Vector4<f64>) {
        let lead = self.chain.lead_per_rad();
        let [d1, d2, d3, d4] = &self.drives;
        let c = &self.chain;
        let s = Vector4::new(
            c.nut_position(0, d1.theta()),
            c.nut_position(1, d2.theta()),
            c.nut_position(2, d3.theta()),
            c.nut_position(3, d4.theta()),
        );
        let s_dot = Vector4::new(d1.omega(), d2.omega(), d3.omega(), d4.omega()) * lead;
        (s, s_dot)
    }

    /// Chain forces and slider friction (N) for slider positions and velocities and nut
    /// positions and velocities.
    #[inline]
    fn forces(
        &self,
        z: &Vector4<f64>,
        z_dot: &Vector4<f64>,
        nut: &Vector4<f64>,
        nut_dot: &Vector4<f64>,
    ) -> (Vector4<f64>, Vector4<f64>) {
        let f = self.chain.forces(nut, nut_dot, z, z_dot);
        (f, self.friction.forces(z_dot))
    }

    /// `qdd = M^-1 (J^T (F + F_f) + wrench - C qd - G)` with the held rigid-body terms.
    #[inline]
    fn acceleration(
        &self,
        jacobian: &Matrix4x3<f64>,
        f: &Vector4<f64>,
        ff: &Vector4<f64>,
        qd: &Vector3<f64>,
        inertia: &Inertia,
    ) -> Vector3<f64> {
        let tau =
            jacobian.tr_mul(&(f + ff)) + self.wrench - inertia.coriolis * qd - inertia.gravity;
        inertia.m_inv * tau
    }

    /// `M`, `C`, `G` for the next `update_every` force evaluations, taken at the middle of
    /// their poses as predicted from `(q, qd)` (at `q` itself when re-evaluated every
    /// sub-step).
    fn evaluate_inertia(
        &self,
        cfg: &Configuration,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        t_us: u64,
    ) -> Result<Inertia, PlantError> {
        let ahead = 0.5 * (self.update_every - 1) as f64 * self.h;
        let mid_cfg;
        let at = if ahead > 0.0 {
            match self
                .geometry
                .configure(&Pose::from_vector(&(q + qd * ahead)))
            {
                Ok(c) => {
                    mid_cfg = c;
                    &mid_cfg
                }
                // Predicted outside the workspace: use the pose itself.
                Err(_) => cfg,
            }
        } else {
            cfg
        };
        let terms = self
            .dynamics
            .evaluate_at(at, qd)
            .map_err(|_| PlantError::NonFinite {
                what: "rigid-body terms",
                t_us,
            })?;
        inertia_of(&terms.m, &terms.c, &terms.g).ok_or(PlantError::NonFinite {
            what: "mass matrix",
            t_us,
        })
    }

    /// One sub-step. See `docs/plant.md`, "Integration".
    fn sub_step(&mut self) -> Result<(), PlantError> {
        let h = self.h;
        let t0 = self.steps * self.h_us;
        let t1 = t0 + self.h_us;
        let d = self.disturbance.at(t0);

        // 1. Drives: exact ZOH, load torque held at the chain force predicted for the middle
        //    of the sub-step.
        let (nut, nut_dot) = self.nuts();
        let saved = [0, 1, 2, 3].map(|i| self.drives[i].save());
        for i in 0..4 {
            let half = 0.5 * h;
            let f_mid = self.chain.force(
                i,
                nut[i] + nut_dot[i] * half,
                nut_dot[i],
                self.z[i] + self.z_dot[i] * half,
                self.z_dot[i],
            );
            if let Err(source) = self.drives[i].step(f_mid * self.torque_per_newton, d[i]) {
                self.restore(&saved);
                return Err(PlantError::MotorDiverged {
                    chain: i as u8 + 1,
                    t_us: t1,
                    source,
                });
            }
        }
        let (nut1, nut_dot1) = self.nuts();

        // 2. Mechanism: velocity Verlet (kick, drift, forces, kick).
        let qd_half = self.qd + self.qdd * (0.5 * h);
        let q1 = self.q + qd_half * h;
        let qd_pred = self.qd + self.qdd * h;
        self.until_update -= 1;
        let update = self.until_update == 0;
        if update || !self.kin.covers(&q1) {
            // Exact kinematics (and the rigid-body terms of the next window): the expansion
            // point moves to q1. On failure nothing is kept.
            if let Err(e) = self.exact_terms(&q1, &qd_pred, update, t1) {
                self.until_update += 1;
                self.restore(&saved);
                return Err(e);
            }
        }
        if update {
            self.until_update = self.update_every;
        }
        let (z1, jac) = self.kin.at(&q1);
        let z_dot_pred = jac * qd_pred;
        let (f_pred, ff) = self.forces(&z1, &z_dot_pred, &nut1, &nut_dot1);
        let qdd1 = self.acceleration(&jac, &f_pred, &ff, &qd_pred, &self.inertia);
        let qd1 = qd_half + qdd1 * (0.5 * h);

        // 3. The chain forces of the new state (the friction stays at the predicted
        //    velocity).
        let z_dot1 = jac * qd1;
        let f1 = self.chain.forces(&nut1, &nut_dot1, &z1, &z_dot1);
        let finite = (q1.sum() + qd1.sum() + qdd1.sum() + f1.sum() + ff.sum()).is_finite();
        if !finite {
            // The expansion and the held terms may have moved: they are only evaluation
            // aids, and the plant is failed from here on.
            self.restore(&saved);
            return Err(PlantError::NonFinite {
                what: "pose, rate or forces",
                t_us: t1,
            });
        }
        self.q = q1;
        self.qd = qd1;
        self.qdd = qdd1;
        self.z = z1;
        self.z_dot = z_dot1;
        self.jacobian = jac;
        self.force = f1;
        self.friction_force = ff;
        Ok(())
    }

    /// Solves the kinematics at `q` exactly and moves the expansion there; with `update`
    /// also evaluates the rigid-body terms of the next window. Changes nothing on error.
    #[cold]
    fn exact_terms(
        &mut self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        update: bool,
        t_us: u64,
    ) -> Result<(), PlantError> {
        let cfg = self
            .geometry
            .configure(&Pose::from_vector(q))
            .map_err(|e| kinematics_error(e, t_us))?;
        let kin = LocalKinematics::new(&cfg).map_err(|e| kinematics_error(e, t_us))?;
        if update {
            self.inertia = self.evaluate_inertia(&cfg, q, qd, t_us)?;
        }
        self.kin = kin;
        Ok(())
    }

    fn restore(&mut self, saved: &[(Vector4<f64>, f64); 4]) {
        for (d, s) in self.drives.iter_mut().zip(saved) {
            d.restore(*s);
        }
    }

    // ---- getters --------------------------------------------------------------------

    /// Simulated time of the state (us): the last sub-step boundary reached.
    #[must_use]
    pub fn now_us(&self) -> u64 {
        self.steps * self.h_us
    }

    /// The last time asked for by [`Plant::advance_to`] (us), at or after [`Plant::now_us`].
    #[must_use]
    pub fn clock_us(&self) -> u64 {
        self.clock_us
    }

    /// The integration sub-step (us).
    #[must_use]
    pub fn sub_step_us(&self) -> u64 {
        self.h_us
    }

    /// Sub-steps integrated so far.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The latched failure, if a sub-step failed.
    #[must_use]
    pub fn failure(&self) -> Option<PlantError> {
        self.failed
    }

    /// What drive `chain` measures.
    #[must_use]
    pub fn drive(&self, chain: Chain) -> DriveReadout {
        let d = &self.drives[chain.index()];
        let per_rad = self.increments_per_rev / (2.0 * PI);
        DriveReadout {
            position_rad: d.theta(),
            position_increments: (d.theta() * per_rad).floor() as i64 as i32,
            velocity_rad_s: d.omega(),
            velocity_increments_per_s: (d.omega() * per_rad).round() as i64 as i32,
            torque_nm: d.torque(),
            current_a: d.current(),
            regime: d.regime(),
            quick_stop_complete: d.quick_stop_complete(),
        }
    }

    /// Drive `chain`'s model (parameters, discrete matrices, state).
    #[must_use]
    pub fn drive_motor(&self, chain: Chain) -> &DriveMotor {
        &self.drives[chain.index()]
    }

    /// Encoder increments per motor revolution.
    #[must_use]
    pub fn increments_per_rev(&self) -> f64 {
        self.increments_per_rev
    }

    /// The true pose `q`.
    #[must_use]
    pub fn pose(&self) -> Pose {
        Pose::from_vector(&self.q)
    }

    /// The pose the vision node measures (the true pose; the vision emulation adds its
    /// noise, bias and latency).
    #[must_use]
    pub fn vision_pose(&self) -> Pose {
        self.pose()
    }

    /// Pose rate `qd` (m/s, m/s, rad/s).
    #[must_use]
    pub fn pose_velocity(&self) -> Vector3<f64> {
        self.qd
    }

    /// Pose acceleration of the last sub-step (m/s^2, m/s^2, rad/s^2).
    #[must_use]
    pub fn pose_acceleration(&self) -> Vector3<f64> {
        self.qdd
    }

    /// The Jacobian `J(q)` at the present pose.
    #[must_use]
    pub fn jacobian(&self) -> Matrix4x3<f64> {
        self.jacobian
    }

    /// True slider positions `z_i(q) + err_i` (m).
    #[must_use]
    pub fn slider_positions(&self) -> Vector4<f64> {
        self.z + self.chain.geometry_error
    }

    /// Slider velocities `J qd` (m/s).
    #[must_use]
    pub fn slider_velocities(&self) -> Vector4<f64> {
        self.z_dot
    }

    /// Nut positions `s_i` (m).
    #[must_use]
    pub fn nut_positions(&self) -> Vector4<f64> {
        self.nuts().0
    }

    /// The four chain forces `F_i` (N, pushing slider `i` along `+z_i`).
    #[must_use]
    pub fn chain_forces(&self) -> Vector4<f64> {
        self.force
    }

    /// Chain `chain`'s force (N).
    #[must_use]
    pub fn chain_force(&self, chain: Chain) -> f64 {
        self.force[chain.index()]
    }

    /// The friction force on each slider (N, along `+z_i`).
    #[must_use]
    pub fn friction_forces(&self) -> Vector4<f64> {
        self.friction_force
    }

    /// Each motor's load torque `F_i p / (2 pi eta)` at the present state (N m): the force
    /// times [`Screw::load_torque`] of 1 N.
    #[must_use]
    pub fn load_torques(&self) -> Vector4<f64> {
        self.force * self.torque_per_newton
    }

    /// The internal (preload) force: the component `n . F` (N) of the chain forces along
    /// the null space `n` of `J^T` ([`internal_force_direction`]); it produces no motion.
    ///
    /// # Errors
    /// [`ForceError::Singular`] at a singular pose.
    pub fn internal_force(&self) -> Result<f64, ForceError> {
        internal_force_direction(&self.jacobian).map(|n| n.dot(&self.force))
    }

    /// The chain compliance (stiffness, damping, geometry errors, nut offsets).
    #[must_use]
    pub fn chain_compliance(&self) -> &ChainCompliance {
        &self.chain
    }

    /// The slider friction.
    #[must_use]
    pub fn friction(&self) -> &SliderFriction {
        &self.friction
    }

    /// The modes at the initial pose.
    #[must_use]
    pub fn modes(&self) -> &ModalAnalysis {
        &self.modes
    }

    /// The true rigid-body model (perturbed masses).
    #[must_use]
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }

    /// The nominal motor (what the gateway assumes).
    #[must_use]
    pub fn nominal_motor(&self) -> MotorParams {
        self.drives[0].params().nominal
    }

    /// The true motor of every chain.
    #[must_use]
    pub fn actual_motor(&self) -> MotorParams {
        self.drives[0].params().actual
    }

    /// Eq. 16's `Delta a1`, `Delta a2`, `Delta b` of the motors (the same for all four).
    #[must_use]
    pub fn motor_uncertainty(&self) -> MotorUncertainty {
        self.uncertainty
    }

    /// The disturbance samples in force (rad/s^3).
    #[must_use]
    pub fn disturbance(&self) -> [f64; 4] {
        self.disturbance.values()
    }

    /// The energies of the present state.
    ///
    /// # Errors
    /// [`PlantError::Dynamics`] if the model cannot be evaluated (cannot happen for a state
    /// the plant reached).
    pub fn energy(&self) -> Result<PlantEnergy, PlantError> {
        let pose = self.pose();
        let terms = self.dynamics.evaluate(&pose, &self.qd)?;
        let (nut, _) = self.nuts();
        let springs = (0..4)
            .map(|i| {
                let e = self.chain.deflection(i, nut[i], self.z[i]);
                0.5 * self.chain.stiffness * e * e
            })
            .sum();
        let rotors = self
            .drives
            .iter()
            .map(|d| 0.5 * d.params().actual.j * d.omega() * d.omega())
            .sum();
        Ok(PlantEnergy {
            mechanism_kinetic: terms.kinetic_energy(),
            gravity: self.dynamics.potential_energy(&pose)?,
            springs,
            rotors,
        })
    }

    /// The dynamic state, for bit-level comparisons.
    #[must_use]
    pub fn state(&self) -> PlantState {
        PlantState {
            t_us: self.now_us(),
            q: self.q,
            qd: self.qd,
            qdd: self.qdd,
            motors: [0, 1, 2, 3].map(|i| self.drives[i].state()),
            ramps: [0, 1, 2, 3].map(|i| self.drives[i].ramp_reference()),
            disturbance: self.disturbance.values(),
            rng_words: self.disturbance.word_positions(),
        }
    }
}
