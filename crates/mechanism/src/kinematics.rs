//! Inverse kinematics, eq. 1-9 with the print errors corrected (see `docs/model.md`).
//!
//! Platform joints in the base frame (eq. 3-5, corrected):
//! `P1 = (0, y - r, z)`, `P2 = (0, y + r, z)`, `P3 = (-r3 cos(beta), y, z + r3 sin(beta))`.
//! Leg constraints (eq. 6, corrected: sums of squares):
//! `(y - r + R)^2 + (z - z1)^2 = L1^2`, `(y + r - R)^2 + (z - z2)^2 = L2^2`,
//! `(R3 - r3 cos(beta))^2 + (z3 - z - r3 sin(beta))^2 = L3^2`.
//! Solution with all signs `+` (eq. 7, sliders above the platform) and eq. 8:
//! `z1 = z + s1`, `z2 = z + s2`, `z3 = z + r3 sin(beta) + s3`, `z4 = -y` with
//! `s_i = sqrt(L_i^2 - d_i^2)`, `d1 = y - r + R`, `d2 = y + r - R`, `d3 = R3 - r3 cos(beta)`.

use nalgebra::{Matrix3, Matrix4x3, Vector3, Vector4};

use crate::checks::at_least;
use crate::error::{KinematicsError, Quantity};
use crate::force;
use crate::geometry::Geometry;
use crate::jacobian;
use crate::pose::Pose;

/// The inverse-kinematics solution of one pose, with the intermediate terms the Jacobian, its
/// derivative and the dynamics reuse.
///
/// Built by [`Geometry::configure`]; it is small (`Copy`, no heap) and carries the few
/// geometric constants it needs, so it is self-consistent whatever geometry built it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Configuration {
    pub(crate) pose: Pose,
    pub(crate) sliders: Vector4<f64>,
    pub(crate) jacobian: Matrix4x3<f64>,
    /// Signed horizontal offsets `d1, d2, d3` (m).
    pub(crate) d: [f64; 3],
    /// Vertical leg extents `s1, s2, s3 = sqrt(L_i^2 - d_i^2)` (m), all `> 0`.
    pub(crate) s: [f64; 3],
    /// Leg lengths `L1, L2, L3` (m).
    pub(crate) l: [f64; 3],
    /// `r3` (m).
    pub(crate) r3: f64,
    /// `sin(beta)`, `cos(beta)`.
    pub(crate) sin_b: f64,
    pub(crate) cos_b: f64,
}

/// `s = sqrt(L^2 - d^2)`, or the workspace error for `chain`.
#[inline]
fn leg_height(chain: u8, leg_length: f64, d: f64) -> Result<f64, KinematicsError> {
    let offset = d.abs();
    // (L - |d|)(L + |d|) is the accurate form of L^2 - d^2.
    let arg = (leg_length - offset) * (leg_length + offset);
    if arg > 0.0 && arg.is_finite() {
        Ok(arg.sqrt())
    } else if arg.is_nan() || !leg_length.is_finite() || !offset.is_finite() {
        Err(KinematicsError::NonFinite {
            quantity: Quantity::Geometry,
        })
    } else {
        Err(KinematicsError::OutOfWorkspace {
            chain,
            offset,
            leg_length: leg_length.abs(),
        })
    }
}

impl Geometry {
    /// Solves the inverse kinematics of `pose` (eq. 7-8) and evaluates the Jacobian (eq. 10).
    ///
    /// Cost: three square roots, one `sin_cos`, a few dozen flops; no allocation.
    ///
    /// # Errors
    /// [`KinematicsError::NonFinite`] for a non-finite pose (or geometry),
    /// [`KinematicsError::OutOfWorkspace`] naming the chain whose leg cannot span its offset.
    pub fn configure(&self, pose: &Pose) -> Result<Configuration, KinematicsError> {
        if !pose.is_finite() {
            return Err(KinematicsError::NonFinite {
                quantity: Quantity::Pose,
            });
        }
        let (sin_b, cos_b) = pose.beta.sin_cos();
        let d = [
            pose.y - self.r + self.big_r,
            pose.y + self.r - self.big_r,
            self.big_r3 - self.r3 * cos_b,
        ];
        let l = [self.l1, self.l2, self.l3];
        let s = [
            leg_height(1, l[0], d[0])?,
            leg_height(2, l[1], d[1])?,
            leg_height(3, l[2], d[2])?,
        ];
        let sliders = Vector4::new(
            pose.z + s[0],
            pose.z + s[1],
            pose.z + self.r3 * sin_b + s[2],
            -pose.y,
        );
        let mut cfg = Configuration {
            pose: *pose,
            sliders,
            jacobian: Matrix4x3::zeros(),
            d,
            s,
            l,
            r3: self.r3,
            sin_b,
            cos_b,
        };
        cfg.jacobian = jacobian::evaluate(&cfg);
        if !(cfg.sliders.iter().all(|v| v.is_finite())) {
            return Err(KinematicsError::NonFinite {
                quantity: Quantity::SliderPositions,
            });
        }
        if !(cfg.jacobian.iter().all(|v| v.is_finite())) {
            return Err(KinematicsError::NonFinite {
                quantity: Quantity::Jacobian,
            });
        }
        Ok(cfg)
    }

    /// Slider positions `p = (z1, z2, z3, z4)` (m) for `pose` (eq. 7-8).
    ///
    /// # Errors
    /// As [`Geometry::configure`].
    pub fn inverse_kinematics(&self, pose: &Pose) -> Result<Vector4<f64>, KinematicsError> {
        self.configure(pose).map(|c| c.sliders)
    }

    /// Slider positions at the zero pose (m): the home offsets. For the default prototype
    /// `z1 = z2 = z3 = 259.81 mm`, `z4 = 0`.
    ///
    /// # Errors
    /// As [`Geometry::configure`] (only for an invalid geometry).
    pub fn home_sliders(&self) -> Result<Vector4<f64>, KinematicsError> {
        self.inverse_kinematics(&Pose::ZERO)
    }
}

impl Configuration {
    /// The pose this configuration was solved for.
    #[must_use]
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Slider positions `p = (z1, z2, z3, z4)` (m), eq. 7-8.
    #[must_use]
    pub fn sliders(&self) -> Vector4<f64> {
        self.sliders
    }

    /// The 4x3 Jacobian `J = dp/dq` of eq. 10 (rows: sliders 1-4; columns: `y`, `z`, `beta`;
    /// units m/m in the first two columns, m/rad in the third).
    #[must_use]
    pub fn jacobian(&self) -> Matrix4x3<f64> {
        self.jacobian
    }

    /// Slider velocities `pdot = J qd` (m/s) for the pose rate `qd` (eq. 10).
    ///
    /// # Errors
    /// [`KinematicsError::NonFinite`] for a non-finite `qd` (or result).
    pub fn slider_velocities(&self, qd: &Vector3<f64>) -> Result<Vector4<f64>, KinematicsError> {
        let pd = self.jacobian * qd;
        if qd.iter().chain(pd.iter()).all(|v| v.is_finite()) {
            Ok(pd)
        } else {
            Err(KinematicsError::NonFinite {
                quantity: Quantity::PoseVelocity,
            })
        }
    }

    /// Horizontal offsets `|d_i|` that legs 1-3 span (m).
    #[must_use]
    pub fn leg_offsets(&self) -> Vector3<f64> {
        Vector3::new(self.d[0].abs(), self.d[1].abs(), self.d[2].abs())
    }

    /// Vertical extents `s_i = sqrt(L_i^2 - d_i^2)` of legs 1-3 (m): the height of each
    /// slider joint above its platform joint.
    #[must_use]
    pub fn leg_heights(&self) -> Vector3<f64> {
        Vector3::new(self.s[0], self.s[1], self.s[2])
    }

    /// Leg angles from the vertical, `asin(d_i / L_i)` (rad), signed like `d_i`.
    #[must_use]
    pub fn leg_angles(&self) -> Vector3<f64> {
        Vector3::new(
            self.d[0].atan2(self.s[0]),
            self.d[1].atan2(self.s[1]),
            self.d[2].atan2(self.s[2]),
        )
    }

    /// The pose rate `qd` (m/s, m/s, rad/s) for the rates `(z1', z2', z3')` (m/s) of the three
    /// non-redundant sliders: solves `J_123 qd = p_123'` (eq. 10, rows 1-3). For a simulator
    /// whose motors 1-3 drive the sliders.
    ///
    /// # Errors
    /// [`KinematicsError::NonFinite`] for a non-finite input, [`KinematicsError::Singular`]
    /// when `J_123` is (nearly) singular.
    pub fn pose_velocity(
        &self,
        slider_rates: &Vector3<f64>,
    ) -> Result<Vector3<f64>, KinematicsError> {
        if !slider_rates.iter().all(|v| v.is_finite()) {
            return Err(KinematicsError::NonFinite {
                quantity: Quantity::SliderPositions,
            });
        }
        self.solve_j123(slider_rates)
    }

    /// The pose acceleration `qdd` for the accelerations `(z1'', z2'', z3'')` (m/s^2) of the
    /// three non-redundant sliders at the pose rate `qd`: solves
    /// `J_123 qdd = p_123'' - Jdot_123 qd`.
    ///
    /// # Errors
    /// As [`Configuration::pose_velocity`].
    pub fn pose_acceleration(
        &self,
        slider_accelerations: &Vector3<f64>,
        qd: &Vector3<f64>,
    ) -> Result<Vector3<f64>, KinematicsError> {
        if !slider_accelerations.iter().all(|v| v.is_finite()) {
            return Err(KinematicsError::NonFinite {
                quantity: Quantity::SliderPositions,
            });
        }
        let jd = self.jacobian_dot(qd)?;
        let rhs = slider_accelerations - jd.fixed_rows::<3>(0) * qd;
        self.solve_j123(&rhs)
    }

    fn solve_j123(&self, rhs: &Vector3<f64>) -> Result<Vector3<f64>, KinematicsError> {
        let j123: Matrix3<f64> = self.jacobian.fixed_rows::<3>(0).into_owned();
        let det = j123.determinant();
        let hadamard = force::hadamard3(&j123, det);
        let singular = KinematicsError::Singular {
            hadamard,
            threshold: force::SINGULARITY_THRESHOLD,
        };
        if !at_least(hadamard, force::SINGULARITY_THRESHOLD) {
            return Err(singular);
        }
        let x = force::solve3(&j123, rhs, det).ok_or(singular)?;
        if x.iter().all(|v| v.is_finite()) {
            Ok(x)
        } else {
            Err(KinematicsError::NonFinite {
                quantity: Quantity::PoseVelocity,
            })
        }
    }

    /// Workspace margin (m): the smallest `L_i - |d_i|` over the three legs, i.e. how much
    /// further the worst leg could swing before it is horizontal (the boundary of eq. 7).
    #[must_use]
    pub fn workspace_margin(&self) -> f64 {
        (0..3)
            .map(|i| self.l[i] - self.d[i].abs())
            .fold(f64::INFINITY, f64::min)
    }
}
