//! Rigid-body dynamics `M(q) qdd + C(q, qd) qd + G(q) = tau = J^T F` (eq. 11), by Lagrange.
//!
//! Every body moves so that its centre of mass has velocity `v_c = A_v(q) qd` and it rotates
//! about a fixed axis direction with rate `w = a_w(q) qd`, where `A_v` and `a_w` are true
//! Jacobians of a position and of an angle. Then
//!
//! * `T = sum_b 1/2 m_b |A_v qd|^2 + 1/2 I_b (a_w qd)^2`, so `M = sum m A_v^T A_v + I a_w^T a_w`;
//! * `C = sum m A_v^T Adot_v + I a_w^T adot_w`, which gives the exact Lagrange term `C qd` and
//!   makes `Mdot - 2C = sum m (Adot^T A - A^T Adot) + ...` skew-symmetric;
//! * `V = g sum m_b z_c,b`, `G = dV/dq = g sum m_b (dz_c,b/dq)^T`, gravity along `-Z`.
//!
//! Bodies (rows of `A_v` as velocity components, `J_i` the rows of eq. 10,
//! `e_y = (1,0,0)`, `e_z = (0,1,0)`, `e_b = (0,0,1)`):
//!
//! | body | velocity rows | angular rate row |
//! |---|---|---|
//! | platform (mass at `O'`, inertia about `Y`) | `v_y = e_y`, `v_z = e_z` | `e_b` |
//! | slider 1, 2 (along `Z`) | `v_z = J_1`, `J_2` | - |
//! | slider 3 (along `Z`, carried in `y`) | `v_y = e_y`, `v_z = J_3` | - |
//! | y-carriage of chain 3 | `v_y = e_y` | - |
//! | slider 4 (horizontal, `z4 = -y`) | `v = J_4 = -e_y` | - |
//! | leg 1, 2 (uniform rods in the Y-Z plane) | `v_y = e_y/2`, `v_z = (J_i + e_z)/2` | `(1/s_i, 0, 0)` |
//! | leg 3 (uniform rod in a plane `y = const`) | `v_x = (0,0,r3 sin b)/2`, `v_y = e_y`, `v_z = (J_3 + (0,1,r3 cos b))/2` | `(0,0,r3 sin b / s3)` |
//!
//! A rod's inertia about its centre is `m L^2 / 12`. Slider 4 moves horizontally, so it has
//! no potential energy; all other bodies rise with their centre of mass.

use nalgebra::{Cholesky, Matrix3, Matrix4x3, Vector3, Vector4};

use crate::error::{DynamicsError, MassParam, Quantity};
use crate::geometry::Geometry;
use crate::kinematics::Configuration;
use crate::pose::Pose;

/// Standard gravity (m/s^2), the default of [`Dynamics`].
pub const STANDARD_GRAVITY: f64 = 9.806_65;

/// Masses (kg) and inertias (kg m^2) of the moving bodies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Mass of the moving platform (kg), centre of mass at `O'`.
    pub platform_mass: f64,
    /// Rotational inertia of the platform about the `Y` axis through `O'` (kg m^2).
    pub platform_inertia: f64,
    /// Masses of legs 1-3 (kg), each a uniform rod of the geometry's length.
    pub leg_mass: [f64; 3],
    /// Masses of sliders 1-4 (kg): 1-3 move along `Z` (3 also along `Y` with the carriage),
    /// slider 4 moves horizontally with `z4 = -y`.
    pub slider_mass: [f64; 4],
    /// Mass of the y-carriage of chain 3 (kg), which carries slider 3's guide and moves in `y`.
    pub carriage_mass: f64,
}

impl Default for MassProperties {
    fn default() -> Self {
        Self::default_prototype()
    }
}

impl MassProperties {
    /// Plausible values for the prototype: platform 8 kg and 0.05 kg m^2, legs 1.5 kg,
    /// sliders 2.5 kg, carriage 3 kg (see `docs/model.md`).
    #[must_use]
    pub const fn default_prototype() -> Self {
        Self {
            platform_mass: 8.0,
            platform_inertia: 0.05,
            leg_mass: [1.5; 3],
            slider_mass: [2.5; 4],
            carriage_mass: 3.0,
        }
    }

    /// Checks the values: platform mass and inertia positive, every other mass
    /// non-negative, all finite.
    ///
    /// # Errors
    /// [`DynamicsError::InvalidMass`] naming the first offending value.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let positive = [
            (MassParam::PlatformMass, self.platform_mass),
            (MassParam::PlatformInertia, self.platform_inertia),
        ];
        for (param, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(DynamicsError::InvalidMass { param, value });
            }
        }
        let legs = (0u8..)
            .zip(self.leg_mass)
            .map(|(i, m)| (MassParam::LegMass(i + 1), m));
        let sliders = (0u8..)
            .zip(self.slider_mass)
            .map(|(i, m)| (MassParam::SliderMass(i + 1), m));
        for (param, value) in legs
            .chain(sliders)
            .chain([(MassParam::CarriageMass, self.carriage_mass)])
        {
            if !(value.is_finite() && value >= 0.0) {
                return Err(DynamicsError::InvalidMass { param, value });
            }
        }
        Ok(())
    }
}

/// The dynamic model: a validated geometry, mass properties and gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    geometry: Geometry,
    mass: MassProperties,
    gravity: f64,
}

/// `M`, `C`, `G` (and the kinematic terms) at one state `(q, qd)`, from
/// [`Dynamics::evaluate`].
///
/// Units: `M` in kg, kg m (y/z-beta coupling) and kg m^2 (beta-beta); `C` likewise per
/// second; `G` and `tau` in `(N, N, N m)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicsTerms {
    /// The pose `q`.
    pub pose: Pose,
    /// The pose rate `qd` (m/s, m/s, rad/s).
    pub qd: Vector3<f64>,
    /// Slider positions `p` (m), eq. 7-8.
    pub sliders: Vector4<f64>,
    /// Jacobian `J` (eq. 10).
    pub jacobian: Matrix4x3<f64>,
    /// Its time derivative `Jdot`.
    pub jacobian_dot: Matrix4x3<f64>,
    /// Mass matrix `M(q)` (symmetric positive definite).
    pub m: Matrix3<f64>,
    /// Coriolis/centrifugal matrix `C(q, qd)` (`Mdot - 2C` skew-symmetric).
    pub c: Matrix3<f64>,
    /// Gravity vector `G(q)`.
    pub g: Vector3<f64>,
}

/// Adds `m a^T a` to `mm` and `m a^T adot` to `cc` for one velocity component.
#[inline(always)]
fn add(
    mm: &mut Matrix3<f64>,
    cc: &mut Matrix3<f64>,
    m: f64,
    a: &Vector3<f64>,
    adot: &Vector3<f64>,
) {
    let ma = a * m;
    *mm += ma * a.transpose();
    *cc += ma * adot.transpose();
}

impl Dynamics {
    /// A model with standard gravity ([`STANDARD_GRAVITY`]).
    ///
    /// # Errors
    /// [`DynamicsError::Geometry`] or [`DynamicsError::InvalidMass`] for invalid parameters.
    pub fn new(geometry: Geometry, mass: MassProperties) -> Result<Self, DynamicsError> {
        geometry.validate()?;
        mass.validate()?;
        Ok(Self {
            geometry,
            mass,
            gravity: STANDARD_GRAVITY,
        })
    }

    /// The same model with gravitational acceleration `g` (m/s^2, along `-Z`, `>= 0`).
    ///
    /// # Errors
    /// [`DynamicsError::InvalidMass`] with [`MassParam::Gravity`] for a negative or
    /// non-finite `g`.
    pub fn with_gravity(mut self, g: f64) -> Result<Self, DynamicsError> {
        if !(g.is_finite() && g >= 0.0) {
            return Err(DynamicsError::InvalidMass {
                param: MassParam::Gravity,
                value: g,
            });
        }
        self.gravity = g;
        Ok(self)
    }

    /// The geometry.
    #[must_use]
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The mass properties.
    #[must_use]
    pub fn mass(&self) -> &MassProperties {
        &self.mass
    }

    /// Gravitational acceleration (m/s^2).
    #[must_use]
    pub fn gravity(&self) -> f64 {
        self.gravity
    }

    /// Inverse kinematics, `J`, `Jdot`, `M`, `C` and `G` at `(pose, qd)` in one pass.
    ///
    /// No allocation; intended for a 2 ms real-time cycle.
    ///
    /// # Errors
    /// [`DynamicsError::Kinematics`] for a pose outside the workspace or non-finite;
    /// [`DynamicsError::NonFinite`] for a non-finite `qd`.
    pub fn evaluate(&self, pose: &Pose, qd: &Vector3<f64>) -> Result<DynamicsTerms, DynamicsError> {
        let cfg = self.geometry.configure(pose)?;
        self.evaluate_at(&cfg, qd)
    }

    /// As [`Dynamics::evaluate`], reusing an inverse-kinematics solution. The configuration
    /// carries its own geometric constants; only the masses and gravity come from `self`.
    ///
    /// # Errors
    /// [`DynamicsError::NonFinite`] for a non-finite `qd` or result.
    pub fn evaluate_at(
        &self,
        cfg: &Configuration,
        qd: &Vector3<f64>,
    ) -> Result<DynamicsTerms, DynamicsError> {
        if !qd.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite {
                quantity: Quantity::PoseVelocity,
            });
        }
        let j = cfg.jacobian;
        let jd = cfg.jacobian_dot_unchecked(qd);
        let mp = &self.mass;
        let (ydot, bdot) = (qd[0], qd[2]);
        let (sb, cb, r3) = (cfg.sin_b, cfg.cos_b, cfg.r3);
        let [d1, d2, d3] = cfg.d;
        let [s1, s2, s3] = cfg.s;
        let [l1, l2, l3] = cfg.l;
        let row = |i: usize| j.row(i).transpose();
        let row_dot = |i: usize| jd.row(i).transpose();
        let (j1, j2, j3) = (row(0), row(1), row(2));
        let (j1d, j2d, j3d) = (row_dot(0), row_dot(1), row_dot(2));
        let ez = Vector3::new(0.0, 1.0, 0.0);

        // Constant rows first: everything moving with y (e_y e_y^T), the platform's z and beta.
        let my = mp.platform_mass
            + mp.slider_mass[2]
            + mp.slider_mass[3]
            + mp.carriage_mass
            + 0.25 * (mp.leg_mass[0] + mp.leg_mass[1])
            + mp.leg_mass[2];
        let mut mm =
            Matrix3::from_diagonal(&Vector3::new(my, mp.platform_mass, mp.platform_inertia));
        let mut cc = Matrix3::zeros();

        // Sliders 1-3 along Z.
        add(&mut mm, &mut cc, mp.slider_mass[0], &j1, &j1d);
        add(&mut mm, &mut cc, mp.slider_mass[1], &j2, &j2d);
        add(&mut mm, &mut cc, mp.slider_mass[2], &j3, &j3d);

        // Legs 1 and 2: centre z-velocity (J_i + e_z)/2, rotation rate ydot / s_i.
        for (m, ji, jid, d, s, l) in [
            (mp.leg_mass[0], j1, j1d, d1, s1, l1),
            (mp.leg_mass[1], j2, j2d, d2, s2, l2),
        ] {
            let a = (ji + ez) * 0.5;
            add(&mut mm, &mut cc, m, &a, &(jid * 0.5));
            let inertia = m * l * l / 12.0;
            let w = Vector3::new(1.0 / s, 0.0, 0.0);
            let wd = Vector3::new(d * ydot / (s * s * s), 0.0, 0.0);
            add(&mut mm, &mut cc, inertia, &w, &wd);
        }

        // Leg 3: centre x-velocity r3 sin(b) bdot / 2, z-velocity (J_3 + (0,1,r3 cos b))/2,
        // rotation rate r3 sin(b) bdot / s3.
        {
            let m = mp.leg_mass[2];
            let ax = Vector3::new(0.0, 0.0, 0.5 * r3 * sb);
            let axd = Vector3::new(0.0, 0.0, 0.5 * r3 * cb * bdot);
            add(&mut mm, &mut cc, m, &ax, &axd);
            let az = (j3 + Vector3::new(0.0, 1.0, r3 * cb)) * 0.5;
            let azd = (j3d + Vector3::new(0.0, 0.0, -r3 * sb * bdot)) * 0.5;
            add(&mut mm, &mut cc, m, &az, &azd);
            let inertia = m * l3 * l3 / 12.0;
            let w = Vector3::new(0.0, 0.0, r3 * sb / s3);
            let wd = Vector3::new(
                0.0,
                0.0,
                (r3 * cb / s3 + r3 * r3 * sb * sb * d3 / (s3 * s3 * s3)) * bdot,
            );
            add(&mut mm, &mut cc, inertia, &w, &wd);
        }

        // Gravity: G = g * sum m dz_c/dq.
        let grad_z = ez * mp.platform_mass
            + j1 * mp.slider_mass[0]
            + j2 * mp.slider_mass[1]
            + j3 * mp.slider_mass[2]
            + (j1 + ez) * (0.5 * mp.leg_mass[0])
            + (j2 + ez) * (0.5 * mp.leg_mass[1])
            + (j3 + Vector3::new(0.0, 1.0, r3 * cb)) * (0.5 * mp.leg_mass[2]);
        let g = grad_z * self.gravity;

        let terms = DynamicsTerms {
            pose: cfg.pose,
            qd: *qd,
            sliders: cfg.sliders,
            jacobian: j,
            jacobian_dot: jd,
            m: mm,
            c: cc,
            g,
        };
        // Also the velocity products, so that bias(), slider_velocities() and
        // kinetic_energy() of these terms cannot overflow into NaN.
        let products = [terms.m * qd, terms.c * qd, terms.bias()];
        let pd = [j * qd, jd * qd];
        if terms
            .m
            .iter()
            .chain(terms.c.iter())
            .chain(terms.g.iter())
            .chain(terms.jacobian_dot.iter())
            .chain(products.iter().flat_map(|v| v.iter()))
            .chain(pd.iter().flat_map(|v| v.iter()))
            .all(|v| v.is_finite())
        {
            Ok(terms)
        } else {
            Err(DynamicsError::NonFinite {
                quantity: Quantity::DynamicsTerms,
            })
        }
    }

    /// Potential energy `V = g sum m_b z_c,b` (J) at `pose`, zero for all centres of mass at
    /// `z = 0`.
    ///
    /// # Errors
    /// [`DynamicsError::Kinematics`] for a pose outside the workspace or non-finite.
    pub fn potential_energy(&self, pose: &Pose) -> Result<f64, DynamicsError> {
        let cfg = self.geometry.configure(pose)?;
        let p = cfg.sliders;
        let mp = &self.mass;
        let z = pose.z;
        let leg3_top = z + cfg.r3 * cfg.sin_b;
        let sum = mp.platform_mass * z
            + mp.slider_mass[0] * p[0]
            + mp.slider_mass[1] * p[1]
            + mp.slider_mass[2] * p[2]
            + 0.5 * mp.leg_mass[0] * (p[0] + z)
            + 0.5 * mp.leg_mass[1] * (p[1] + z)
            + 0.5 * mp.leg_mass[2] * (p[2] + leg3_top);
        Ok(self.gravity * sum)
    }

    /// Total energy `T + V` (J) at `(pose, qd)`.
    ///
    /// # Errors
    /// As [`Dynamics::evaluate`].
    pub fn total_energy(&self, pose: &Pose, qd: &Vector3<f64>) -> Result<f64, DynamicsError> {
        let terms = self.evaluate(pose, qd)?;
        Ok(terms.kinetic_energy() + self.potential_energy(pose)?)
    }

    /// Forward dynamics `qdd = M^-1 (tau - C qd - G)` at `(pose, qd)` for the generalised
    /// force `tau` (N, N, N m). For the simulator.
    ///
    /// # Errors
    /// As [`Dynamics::evaluate`] and [`DynamicsTerms::forward_dynamics`].
    pub fn forward_dynamics(
        &self,
        pose: &Pose,
        qd: &Vector3<f64>,
        tau: &Vector3<f64>,
    ) -> Result<Vector3<f64>, DynamicsError> {
        self.evaluate(pose, qd)?.forward_dynamics(tau)
    }

    /// Inverse dynamics `tau = M qdd + C qd + G` (N, N, N m) at `(pose, qd)`.
    ///
    /// # Errors
    /// As [`Dynamics::evaluate`] and [`DynamicsTerms::inverse_dynamics`].
    pub fn inverse_dynamics(
        &self,
        pose: &Pose,
        qd: &Vector3<f64>,
        qdd: &Vector3<f64>,
    ) -> Result<Vector3<f64>, DynamicsError> {
        self.evaluate(pose, qd)?.inverse_dynamics(qdd)
    }
}

impl DynamicsTerms {
    /// `tau = M qdd + C qd + G` (N, N, N m) for the acceleration `qdd`, eq. 11.
    ///
    /// # Errors
    /// [`DynamicsError::NonFinite`] for a non-finite `qdd`.
    pub fn inverse_dynamics(&self, qdd: &Vector3<f64>) -> Result<Vector3<f64>, DynamicsError> {
        if !qdd.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite {
                quantity: Quantity::PoseAcceleration,
            });
        }
        let tau = self.m * qdd + self.bias();
        if tau.iter().all(|v| v.is_finite()) {
            Ok(tau)
        } else {
            Err(DynamicsError::NonFinite {
                quantity: Quantity::GeneralizedForce,
            })
        }
    }

    /// The velocity and gravity terms `C qd + G` (N, N, N m).
    #[must_use]
    pub fn bias(&self) -> Vector3<f64> {
        self.c * self.qd + self.g
    }

    /// `qdd = M^-1 (tau - C qd - G)` for the generalised force `tau` (N, N, N m), by a 3x3
    /// Cholesky factorisation (no allocation).
    ///
    /// # Errors
    /// [`DynamicsError::NonFinite`] for a non-finite `tau` or result,
    /// [`DynamicsError::NotPositiveDefinite`] if `M` is not (cannot happen for valid masses).
    pub fn forward_dynamics(&self, tau: &Vector3<f64>) -> Result<Vector3<f64>, DynamicsError> {
        if !tau.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite {
                quantity: Quantity::GeneralizedForce,
            });
        }
        let chol = Cholesky::new(self.m).ok_or(DynamicsError::NotPositiveDefinite)?;
        let qdd = chol.solve(&(tau - self.bias()));
        if qdd.iter().all(|v| v.is_finite()) {
            Ok(qdd)
        } else {
            Err(DynamicsError::NonFinite {
                quantity: Quantity::PoseAcceleration,
            })
        }
    }

    /// Forward dynamics driven by slider forces `F` (N): `qdd = M^-1 (J^T F - C qd - G)`.
    ///
    /// # Errors
    /// As [`DynamicsTerms::forward_dynamics`] ([`Quantity::SliderForces`] for a non-finite
    /// `F`).
    pub fn forward_dynamics_from_forces(
        &self,
        f: &Vector4<f64>,
    ) -> Result<Vector3<f64>, DynamicsError> {
        if !f.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite {
                quantity: Quantity::SliderForces,
            });
        }
        self.forward_dynamics(&self.jacobian.tr_mul(f))
    }

    /// Per-chain load forces (N): the slider forces that make the mechanism follow `qdd` with
    /// chain 4 pushing `f4`, i.e. [`crate::chain4_force_mode`] of
    /// `tau = M qdd + C qd + G`. A simulator turns them into motor load torques with
    /// [`crate::Screw::load_torque`].
    ///
    /// # Errors
    /// [`DynamicsError::NonFinite`] for a non-finite input, [`DynamicsError::Force`] when
    /// `J_123` is singular.
    pub fn load_forces(&self, qdd: &Vector3<f64>, f4: f64) -> Result<Vector4<f64>, DynamicsError> {
        let tau = self.inverse_dynamics(qdd)?;
        Ok(crate::force::chain4_force_mode(&self.jacobian, &tau, f4)?)
    }

    /// Slider velocities `pdot = J qd` (m/s).
    #[must_use]
    pub fn slider_velocities(&self) -> Vector4<f64> {
        self.jacobian * self.qd
    }

    /// Slider accelerations `pdd = J qdd + Jdot qd` (m/s^2) for `qdd`; a non-finite `qdd`
    /// gives an error.
    ///
    /// # Errors
    /// [`DynamicsError::NonFinite`] for a non-finite `qdd`.
    pub fn slider_accelerations(&self, qdd: &Vector3<f64>) -> Result<Vector4<f64>, DynamicsError> {
        if !qdd.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite {
                quantity: Quantity::PoseAcceleration,
            });
        }
        let pdd = self.jacobian * qdd + self.jacobian_dot * self.qd;
        if pdd.iter().all(|v| v.is_finite()) {
            Ok(pdd)
        } else {
            Err(DynamicsError::NonFinite {
                quantity: Quantity::PoseAcceleration,
            })
        }
    }

    /// Kinetic energy `T = 1/2 qd^T M qd` (J); `f64::INFINITY` if it overflows (never NaN).
    #[must_use]
    pub fn kinetic_energy(&self) -> f64 {
        let t = 0.5 * self.qd.dot(&(self.m * self.qd));
        if t.is_nan() { f64::INFINITY } else { t }
    }

    /// Adds inertia rigidly attached to the sliders along their axes, e.g. the reflected rotor
    /// inertia `J_m (2 pi / p)^2` of each motor (kg; see [`crate::Screw::reflected_mass`]):
    /// `M += J^T D J`, `C += J^T D Jdot` with `D = diag(masses)`. No gravity is added.
    ///
    /// # Errors
    /// [`DynamicsError::NonFinite`] for non-finite masses (`self` is left unchanged).
    pub fn add_slider_inertia(&mut self, masses: &Vector4<f64>) -> Result<(), DynamicsError> {
        if !masses.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite {
                quantity: Quantity::SliderInertia,
            });
        }
        let dj = Matrix4x3::from_fn(|i, k| masses[i] * self.jacobian[(i, k)]);
        let djd = Matrix4x3::from_fn(|i, k| masses[i] * self.jacobian_dot[(i, k)]);
        self.m += self.jacobian.tr_mul(&dj);
        self.c += self.jacobian.tr_mul(&djd);
        Ok(())
    }
}
