//! Pose jets `(q, q', q'', q''')` and the exact slider jets `(z, z', z'', z''')` they map to
//! through the inverse kinematics (eq. 7-9).
//!
//! Eq. 10 gives `z' = J q'` and `z'' = J q'' + J' q'`; the controller also needs `z'''` (its
//! feed-forward contains `x_d'''`, docs/control.md). Rather than differentiating `J` twice,
//! each slider is written as a sum of terms whose time derivatives are exact:
//!
//! * `z1 = z + s1`, `z2 = z + s2`, `z3 = z + r3 sin(beta) + s3`, `z4 = -y` (eq. 7-8, as
//!   corrected in `crates/mechanism/src/kinematics.rs`), with
//! * `s = sqrt(L^2 - d^2)`, differentiated implicitly from `s^2 + d^2 = L^2`:
//!   `s s' = -d d'`, `s s'' = -(d'^2 + d d'' + s'^2)`,
//!   `s s''' = -(3 d' d'' + d d''' + 3 s' s'')`,
//! * `d1 = y - r + R`, `d2 = y + r - R` (so `d^(n) = y^(n)`) and `d3 = R3 - r3 cos(beta)`.
//!
//! Every division is by `s_i > 0`, which the inverse kinematics guarantees; the result is
//! exact up to rounding (checked against `J` and `J'` in the tests). No allocation.

use core::f64::consts::PI;

use mechanism::nalgebra::{Vector3, Vector4};
use mechanism::{Configuration, Geometry, KinematicsError, Pose};

/// The pose and its first three time derivatives at one instant. Units: `q = (y, z, beta)`
/// in (m, m, rad), derivatives per second.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseJet {
    /// `q = (y, z, beta)` (m, m, rad).
    pub q: Vector3<f64>,
    /// `q'` (m/s, m/s, rad/s).
    pub qd: Vector3<f64>,
    /// `q''` (m/s^2, m/s^2, rad/s^2).
    pub qdd: Vector3<f64>,
    /// `q'''` (m/s^3, m/s^3, rad/s^3).
    pub qddd: Vector3<f64>,
}

impl PoseJet {
    /// A pose at rest.
    #[must_use]
    pub fn at_rest(q: Vector3<f64>) -> Self {
        Self {
            q,
            ..Self::default()
        }
    }

    /// The pose `q` as a [`Pose`].
    #[must_use]
    pub fn pose(&self) -> Pose {
        Pose::from_vector(&self.q)
    }

    /// Whether every component is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        [self.q, self.qd, self.qdd, self.qddd]
            .iter()
            .all(|v| v.iter().all(|x| x.is_finite()))
    }
}

/// The four slider positions and their first three time derivatives (m, m/s, m/s^2, m/s^3),
/// index 0..4 for sliders 1..4.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SliderJets {
    /// `z_i` (m).
    pub z: Vector4<f64>,
    /// `z_i'` (m/s).
    pub zd: Vector4<f64>,
    /// `z_i''` (m/s^2).
    pub zdd: Vector4<f64>,
    /// `z_i'''` (m/s^3).
    pub zddd: Vector4<f64>,
}

impl SliderJets {
    /// The motor-angle jets `theta_i = 2 pi z_i / p` (eq. 9), same layout (rad, rad/s, ...).
    #[must_use]
    pub fn motor_angles(&self, pitch: f64) -> SliderJets {
        let k = 2.0 * PI / pitch;
        SliderJets {
            z: self.z * k,
            zd: self.zd * k,
            zdd: self.zdd * k,
            zddd: self.zddd * k,
        }
    }

    /// Slider `i` (0-based) as `[z, z', z'', z''']`.
    #[must_use]
    pub fn slider(&self, i: usize) -> [f64; 4] {
        [self.z[i], self.zd[i], self.zdd[i], self.zddd[i]]
    }
}

/// `[s, s', s'', s''']` of `s = sqrt(L^2 - d^2)` from `s` (> 0) and `[d, d', d'', d''']`.
#[inline]
fn root_jet(s: f64, d: [f64; 4]) -> [f64; 4] {
    let [d0, d1, d2, d3] = d;
    let s1 = -d0 * d1 / s;
    let s2 = -(d1 * d1 + d0 * d2 + s1 * s1) / s;
    let s3 = -(3.0 * d1 * d2 + d0 * d3 + 3.0 * s1 * s2) / s;
    [s, s1, s2, s3]
}

/// The slider jets of `jet` for an inverse-kinematics solution `cfg` of `jet.q` (from
/// [`Geometry::configure`] with the same `geometry`). Use [`slider_jets`] when no
/// configuration is at hand.
#[must_use]
pub fn slider_jets_at(geometry: &Geometry, cfg: &Configuration, jet: &PoseJet) -> SliderJets {
    let s = cfg.leg_heights();
    let (y, z, b) = (jet.q[0], jet.q[1], jet.q[2]);
    let (yd, zd, bd) = (jet.qd[0], jet.qd[1], jet.qd[2]);
    let (ydd, zdd, bdd) = (jet.qdd[0], jet.qdd[1], jet.qdd[2]);
    let (yddd, zddd, bddd) = (jet.qddd[0], jet.qddd[1], jet.qddd[2]);
    let (sb, cb) = b.sin_cos();
    let r3 = geometry.r3;

    let d1 = [y - geometry.r + geometry.big_r, yd, ydd, yddd];
    let d2 = [y + geometry.r - geometry.big_r, yd, ydd, yddd];
    let bd2 = bd * bd;
    // d3 = R3 - r3 cos(beta) and e = r3 sin(beta), differentiated in time.
    let d3 = [
        geometry.big_r3 - r3 * cb,
        r3 * sb * bd,
        r3 * (cb * bd2 + sb * bdd),
        r3 * (-sb * bd2 * bd + 3.0 * cb * bd * bdd + sb * bddd),
    ];
    let e = [
        r3 * sb,
        r3 * cb * bd,
        r3 * (-sb * bd2 + cb * bdd),
        r3 * (-cb * bd2 * bd - 3.0 * sb * bd * bdd + cb * bddd),
    ];
    let j1 = root_jet(s[0], d1);
    let j2 = root_jet(s[1], d2);
    let j3 = root_jet(s[2], d3);
    let zj = [z, zd, zdd, zddd];
    let yj = [y, yd, ydd, yddd];
    let col = |n: usize| Vector4::new(zj[n] + j1[n], zj[n] + j2[n], zj[n] + e[n] + j3[n], -yj[n]);
    SliderJets {
        z: col(0),
        zd: col(1),
        zdd: col(2),
        zddd: col(3),
    }
}

/// The slider jets of `jet` (inverse kinematics plus exact derivatives, see the module doc).
///
/// # Errors
/// As [`Geometry::configure`]: [`KinematicsError::OutOfWorkspace`] naming the chain, or
/// [`KinematicsError::NonFinite`]; also `NonFinite` for non-finite derivatives.
pub fn slider_jets(geometry: &Geometry, jet: &PoseJet) -> Result<SliderJets, KinematicsError> {
    let cfg = geometry.configure(&jet.pose())?;
    let out = slider_jets_at(geometry, &cfg, jet);
    if [out.zd, out.zdd, out.zddd]
        .iter()
        .all(|v| v.iter().all(|x| x.is_finite()))
    {
        Ok(out)
    } else {
        Err(KinematicsError::NonFinite {
            quantity: mechanism::Quantity::PoseVelocity,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jet() -> PoseJet {
        PoseJet {
            q: Vector3::new(0.031, -0.022, 0.07),
            qd: Vector3::new(0.12, -0.08, 0.3),
            qdd: Vector3::new(-1.3, 0.7, 2.0),
            qddd: Vector3::new(9.0, -4.0, 11.0),
        }
    }

    /// `z' = J q'` and `z'' = J q'' + J' q'` (eq. 10) against the mechanism crate.
    #[test]
    fn first_two_derivatives_match_the_jacobian() {
        let g = Geometry::default_prototype();
        let j = jet();
        let cfg = g.configure(&j.pose()).unwrap();
        let s = slider_jets_at(&g, &cfg, &j);
        let jac = cfg.jacobian();
        let jd = cfg.jacobian_dot(&j.qd).unwrap();
        assert!((s.z - cfg.sliders()).norm() < 1e-15);
        assert!(
            (s.zd - jac * j.qd).norm() < 1e-14,
            "{:?}",
            s.zd - jac * j.qd
        );
        let zdd = jac * j.qdd + jd * j.qd;
        assert!((s.zdd - zdd).norm() < 1e-13, "{:?}", s.zdd - zdd);
    }

    /// `z'''` against a central difference of `z''` along the polynomial path with the jet's
    /// derivatives.
    #[test]
    fn third_derivative_matches_a_finite_difference() {
        let g = Geometry::default_prototype();
        let j = jet();
        let at = |t: f64| {
            let q = j.q + j.qd * t + j.qdd * (t * t / 2.0) + j.qddd * (t * t * t / 6.0);
            let qd = j.qd + j.qdd * t + j.qddd * (t * t / 2.0);
            let qdd = j.qdd + j.qddd * t;
            slider_jets(
                &g,
                &PoseJet {
                    q,
                    qd,
                    qdd,
                    qddd: j.qddd,
                },
            )
            .unwrap()
        };
        let h = 1e-5;
        let fd = (at(h).zdd - at(-h).zdd) / (2.0 * h);
        let exact = at(0.0).zddd;
        assert!(
            (fd - exact).norm() < 1e-6 * exact.norm(),
            "{fd:?} vs {exact:?}"
        );
    }
}
