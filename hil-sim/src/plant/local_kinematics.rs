//! The kinematics between two exact evaluations: a second-order expansion of the inverse
//! kinematics (eq. 7-8) around the last exactly solved pose `q_r`.
//!
//! Each slider depends on one angle-like coordinate besides `z` (which enters linearly):
//! `z1, z2` on `y`, `z3` on `beta`, `z4 = -y` linearly. So with `Delta = q - q_r`
//!
//! ```text
//! z_i(q) = z_i(q_r) + J_i(q_r) Delta + H_i Delta_v^2 / 2 + O(Delta_v^3)
//! J(q)   = J(q_r) + Jdot(q_r, Delta) + O(Delta_v^2)
//! ```
//!
//! where `H_1, H_2 = d^2 z / dy^2` and `H_3 = d^2 z_3 / d beta^2` are exactly the entries of
//! the mechanism crate's `Jdot(q_r, qd)` for unit rates (`Jdot(q_r, Delta)` is linear in
//! `Delta`). The neglected third-order term is `|z'''| |Delta|^3 / 6`; with
//! `z''' = -3 L^2 d / s^5` at most about 120 m^-2 in the working range, a `y` excursion of
//! 0.5 mm (the limit before an early re-evaluation, [`MAX_EXCURSION_Y_M`]) errs by at most
//! 2.5 nm, i.e. 0.05 N of chain force at 2e7 N/m; at 0.1 m/s over 1 ms it is 0.02 nm.

use mechanism::nalgebra::{Matrix4x3, Vector3, Vector4};
use mechanism::{Configuration, KinematicsError};

/// Largest `|y - y_r|` (m) the expansion is used for; beyond, the plant solves the
/// kinematics exactly again.
pub const MAX_EXCURSION_Y_M: f64 = 0.5e-3;
/// Largest `|beta - beta_r|` (rad) the expansion is used for.
pub const MAX_EXCURSION_BETA_RAD: f64 = 5e-3;

/// The expansion around one exactly solved pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LocalKinematics {
    q_r: Vector3<f64>,
    z_r: Vector4<f64>,
    j_r: Matrix4x3<f64>,
    /// `d^2 z1/dy^2`, `d^2 z2/dy^2`, `d^2 z3/dbeta^2`.
    hessian: [f64; 3],
}

impl LocalKinematics {
    /// The expansion around the pose `cfg` was solved for.
    pub(crate) fn new(cfg: &Configuration) -> Result<Self, KinematicsError> {
        let dy = cfg.jacobian_dot(&Vector3::new(1.0, 0.0, 0.0))?;
        let db = cfg.jacobian_dot(&Vector3::new(0.0, 0.0, 1.0))?;
        Ok(Self {
            q_r: cfg.pose().to_vector(),
            z_r: cfg.sliders(),
            j_r: cfg.jacobian(),
            hessian: [dy[(0, 0)], dy[(1, 0)], db[(2, 2)]],
        })
    }

    /// Whether `q` is close enough to the expansion point.
    #[inline]
    pub(crate) fn covers(&self, q: &Vector3<f64>) -> bool {
        (q[0] - self.q_r[0]).abs() <= MAX_EXCURSION_Y_M
            && (q[2] - self.q_r[2]).abs() <= MAX_EXCURSION_BETA_RAD
    }

    /// Slider positions and Jacobian at `q`.
    #[inline]
    pub(crate) fn at(&self, q: &Vector3<f64>) -> (Vector4<f64>, Matrix4x3<f64>) {
        let d = q - self.q_r;
        let [h1, h2, h3] = self.hessian;
        let (hy1, hy2, hb3) = (h1 * d[0], h2 * d[0], h3 * d[2]);
        let z = self.z_r
            + self.j_r * d
            + Vector4::new(0.5 * hy1 * d[0], 0.5 * hy2 * d[0], 0.5 * hb3 * d[2], 0.0);
        let mut j = self.j_r;
        j[(0, 0)] += hy1;
        j[(1, 0)] += hy2;
        j[(2, 2)] += hb3;
        (z, j)
    }
}
