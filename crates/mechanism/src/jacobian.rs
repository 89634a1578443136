//! The analytic Jacobian of eq. 10 (`pdot = J qd`), its time derivative, and a conditioning
//! measure.
//!
//! With `d_i`, `s_i` as in [`crate::Configuration`] (`s_i = sqrt(L_i^2 - d_i^2)`):
//!
//! ```text
//!     | -d1/s1  1  0  |
//! J = | -d2/s2  1  0  |     c3 = r3 cos(beta) - d3 r3 sin(beta) / s3
//!     |   0     1  c3 |
//!     |  -1     0  0  |
//! ```
//!
//! and `Jdot` has only three non-zero entries:
//! `Jdot[0,0] = -ydot L1^2 / s1^3`, `Jdot[1,0] = -ydot L2^2 / s2^3`,
//! `Jdot[2,2] = betadot * (-r3 sin(beta) - d3 r3 cos(beta) / s3 - r3^2 sin(beta)^2 L3^2 / s3^3)`.

use nalgebra::{Matrix4x3, Vector3};

use crate::error::{KinematicsError, Quantity};
use crate::geometry::Geometry;
use crate::kinematics::Configuration;
use crate::pose::Pose;

/// `J` from the intermediate terms of `cfg` (eq. 10).
#[inline]
pub(crate) fn evaluate(cfg: &Configuration) -> Matrix4x3<f64> {
    let [d1, d2, d3] = cfg.d;
    let [s1, s2, s3] = cfg.s;
    let c3 = cfg.r3 * cfg.cos_b - d3 * cfg.r3 * cfg.sin_b / s3;
    Matrix4x3::new(
        -d1 / s1,
        1.0,
        0.0,
        -d2 / s2,
        1.0,
        0.0,
        0.0,
        1.0,
        c3,
        -1.0,
        0.0,
        0.0,
    )
}

impl Configuration {
    /// `d c3 / d beta` (m/rad^2), the only `beta`-dependence of `J` (in `J[2,2]`).
    #[inline]
    pub(crate) fn dc3_dbeta(&self) -> f64 {
        let (sb, cb, r3) = (self.sin_b, self.cos_b, self.r3);
        let (d3, s3, l3) = (self.d[2], self.s[2], self.l[2]);
        -r3 * sb - d3 * r3 * cb / s3 - r3 * r3 * sb * sb * l3 * l3 / (s3 * s3 * s3)
    }

    /// `d(-d_i/s_i)/dy = -L_i^2 / s_i^3` (1/m) for chain `i` in `0..2`.
    #[inline]
    pub(crate) fn dj_dy(&self, i: usize) -> f64 {
        let s = self.s[i];
        -self.l[i] * self.l[i] / (s * s * s)
    }

    /// `Jdot = dJ/dt` for the pose rate `qd = (ydot, zdot, betadot)` (m/s, m/s, rad/s), so that
    /// slider accelerations are `pdd = J qdd + Jdot qd`. Units: 1/s and m/(rad s).
    ///
    /// # Errors
    /// [`KinematicsError::NonFinite`] if `qd` (or the result) is not finite.
    pub fn jacobian_dot(&self, qd: &Vector3<f64>) -> Result<Matrix4x3<f64>, KinematicsError> {
        if !qd.iter().all(|v| v.is_finite()) {
            return Err(KinematicsError::NonFinite {
                quantity: Quantity::PoseVelocity,
            });
        }
        let jd = self.jacobian_dot_unchecked(qd);
        if jd.iter().all(|v| v.is_finite()) {
            Ok(jd)
        } else {
            Err(KinematicsError::NonFinite {
                quantity: Quantity::JacobianRate,
            })
        }
    }

    /// [`Configuration::jacobian_dot`] without the finiteness checks.
    #[inline]
    pub(crate) fn jacobian_dot_unchecked(&self, qd: &Vector3<f64>) -> Matrix4x3<f64> {
        let mut jd = Matrix4x3::zeros();
        jd[(0, 0)] = self.dj_dy(0) * qd[0];
        jd[(1, 0)] = self.dj_dy(1) * qd[0];
        jd[(2, 2)] = self.dc3_dbeta() * qd[2];
        jd
    }
}

impl Geometry {
    /// The Jacobian `J(q)` of eq. 10 (see [`Configuration::jacobian`]).
    ///
    /// # Errors
    /// As [`Geometry::configure`].
    pub fn jacobian(&self, pose: &Pose) -> Result<Matrix4x3<f64>, KinematicsError> {
        self.configure(pose).map(|c| c.jacobian)
    }

    /// `Jdot(q, qd)` (see [`Configuration::jacobian_dot`]).
    ///
    /// # Errors
    /// As [`Geometry::configure`] and [`Configuration::jacobian_dot`].
    pub fn jacobian_dot(
        &self,
        pose: &Pose,
        qd: &Vector3<f64>,
    ) -> Result<Matrix4x3<f64>, KinematicsError> {
        self.configure(pose)?.jacobian_dot(qd)
    }

    /// [`condition`] of `j` with this geometry's [`Geometry::characteristic_length`].
    #[must_use]
    pub fn condition(&self, j: &Matrix4x3<f64>) -> f64 {
        condition(j, self.characteristic_length())
    }
}

/// Condition number (`>= 1`, dimensionless) of the Jacobian with its `beta` column divided by
/// `length` (m), i.e. of the map from `(ydot, zdot, length * betadot)` to slider velocities.
///
/// Scaling by a characteristic length (use [`Geometry::characteristic_length`], `r3`) makes
/// all three columns m/m so that the singular values are comparable. The value is
/// `sqrt(lambda_max / lambda_min)` of the scaled `J^T J`, whose eigenvalues are computed in
/// closed form (trigonometric solution of the characteristic cubic; no iteration, about 50 ns).
/// Returns `1` for an isotropic configuration, large values near a singularity (reliable up
/// to about 1e7), `f64::INFINITY` at a singularity or for a non-finite input (never NaN).
#[must_use]
pub fn condition(j: &Matrix4x3<f64>, length: f64) -> f64 {
    if !(length.is_finite() && length > 0.0 && j.iter().all(|v| v.is_finite())) {
        return f64::INFINITY;
    }
    let mut scaled = *j;
    scaled.column_mut(2).scale_mut(1.0 / length);
    let a = scaled.tr_mul(&scaled);
    let (lmax, lmin) = symmetric_extreme_eigenvalues(&a);
    if lmin > 0.0 && lmax.is_finite() {
        (lmax / lmin).sqrt()
    } else {
        f64::INFINITY
    }
}

/// Largest and smallest eigenvalues of a symmetric 3x3 matrix (closed form).
fn symmetric_extreme_eigenvalues(a: &nalgebra::Matrix3<f64>) -> (f64, f64) {
    let q = a.trace() / 3.0;
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    if p2 <= f64::EPSILON * f64::EPSILON * q * q {
        return (q, q);
    }
    let p = (p2 / 6.0).sqrt();
    let b = (a - nalgebra::Matrix3::from_diagonal_element(q)) / p;
    let r = (0.5 * b.determinant()).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let l_max = q + 2.0 * p * phi.cos();
    let l_min = q + 2.0 * p * (phi + 2.0 * core::f64::consts::FRAC_PI_3).cos();
    (l_max, l_min)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed form agrees with nalgebra's SVD over the working range and beyond.
    #[test]
    fn condition_matches_svd() {
        let g = Geometry::default_prototype();
        let ell = g.characteristic_length();
        for iy in -12..=12 {
            for iz in [-60.0, 0.0, 60.0] {
                for ib in -11..=11 {
                    let pose = Pose::from_mm_deg(f64::from(iy) * 10.0, iz, f64::from(ib) * 5.0);
                    let Ok(j) = g.jacobian(&pose) else { continue };
                    let mut scaled = j;
                    scaled.column_mut(2).scale_mut(1.0 / ell);
                    let sv = scaled.singular_values();
                    let reference = sv.max() / sv.min();
                    let got = condition(&j, ell);
                    assert!(
                        (got - reference).abs() <= 1e-9 * reference,
                        "{pose:?}: {got} vs {reference}"
                    );
                }
            }
        }
    }
}
