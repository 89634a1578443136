//! Modal analysis of the slider-side dynamics (the mechanism on its four chain springs, nuts
//! held) and of each rotor against its chain, and the stability limits of the fixed-step
//! integration that follow from them.
//!
//! Slider side: `M(q0) qdd + c J^T J qd + k J^T J q = 0` (linearised at the initial pose,
//! nuts fixed, gravity's geometric stiffness neglected). With the same `k` and `c` on every
//! chain the damping is stiffness-proportional, so the modes of `(M, k J^T J)` diagonalise it
//! and `zeta_j = c omega_j / (2 k)`: the plant picks `c = 2 zeta_1 k / omega_1` from the
//! configured damping ratio of the lowest mode, and the higher modes are damped more.
//!
//! Rotor side: a rotor whose slider is held by the rest of the mechanism (a torque-mode or
//! coasting drive) swings on its chain with `omega_r = sqrt(k / m_r)` and
//! `zeta_r = c / (2 sqrt(k m_r))`, `m_r = eta J (2 pi / p)^2` the rotor inertia seen at the
//! nut (through the screw's driving efficiency, as the load torque `F p / (2 pi eta)`).

use mechanism::nalgebra::{Cholesky, Matrix3, Matrix4x3, SymmetricEigen, Vector3};

use crate::plant::PlantError;

/// One rotor swinging on its chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorMode {
    /// `m_r = eta J (2 pi / p)^2` (kg).
    pub effective_mass_kg: f64,
    /// `omega_r = sqrt(k / m_r)` (rad/s).
    pub frequency_rad_s: f64,
    /// `zeta_r = c / (2 sqrt(k m_r))`.
    pub damping_ratio: f64,
}

/// The modes of the plant at one pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModalAnalysis {
    /// Undamped slider-side mode frequencies (rad/s), ascending.
    pub frequencies_rad_s: [f64; 3],
    /// Their damping ratios.
    pub damping_ratios: [f64; 3],
    /// Mass-normalised mode shapes in `q = (y, z, beta)` (`phi^T M phi = 1`).
    pub shapes: [Vector3<f64>; 3],
    /// Largest decay rate (1/s) of the velocity-dependent forces: the largest eigenvalue of
    /// `M^-1 J^T diag(c + Fc_i / w + b_i) J` (chain damping plus friction near zero velocity).
    pub max_damping_rate: f64,
    /// Each rotor on its chain (chains 1-4).
    pub rotors: [RotorMode; 4],
}

/// Generalised symmetric eigenproblem `K phi = lambda M phi` by `M = L L^T`; returns the
/// eigenvalues ascending and the `M`-normalised eigenvectors.
fn generalized_eigen(m: &Matrix3<f64>, k: &Matrix3<f64>) -> Option<([f64; 3], [Vector3<f64>; 3])> {
    let l = Cholesky::new(*m)?.l();
    let linv = l.try_inverse()?;
    let a = linv * k * linv.transpose();
    let a = (a + a.transpose()) * 0.5;
    let eig = SymmetricEigen::new(a);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let values = order.map(|i| eig.eigenvalues[i]);
    let shapes = order.map(|i| linv.transpose() * eig.eigenvectors.column(i));
    Some((values, shapes))
}

/// Inputs of the analysis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ModalInputs<'a> {
    pub(crate) mass: &'a Matrix3<f64>,
    pub(crate) jacobian: &'a Matrix4x3<f64>,
    pub(crate) stiffness: f64,
    pub(crate) damping: f64,
    /// Friction damping near zero velocity of each slider (N s/m).
    pub(crate) friction_damping: [f64; 4],
    /// `eta J` of each rotor (kg m^2).
    pub(crate) rotor_inertia: [f64; 4],
    /// Motor radians per metre of slider travel, `2 pi / p` ([`mechanism::Geometry::rad_per_m`]).
    pub(crate) rad_per_m: f64,
}

impl ModalAnalysis {
    /// The undamped slider-side frequencies (rad/s) for `M` and `k J^T J`.
    pub(crate) fn slider_frequencies(
        mass: &Matrix3<f64>,
        jacobian: &Matrix4x3<f64>,
        stiffness: f64,
    ) -> Option<[f64; 3]> {
        let kq = jacobian.tr_mul(jacobian) * stiffness;
        let (values, _) = generalized_eigen(mass, &kq)?;
        Some(values.map(|v| v.max(0.0).sqrt()))
    }

    pub(crate) fn new(p: &ModalInputs<'_>) -> Option<Self> {
        let jtj = p.jacobian.tr_mul(p.jacobian);
        let (values, shapes) = generalized_eigen(p.mass, &(jtj * p.stiffness))?;
        let frequencies_rad_s = values.map(|v| v.max(0.0).sqrt());
        let cq = jtj * p.damping;
        let damping_ratios = [0, 1, 2].map(|j| {
            let w = frequencies_rad_s[j];
            if w > 0.0 {
                shapes[j].dot(&(cq * shapes[j])) / (2.0 * w)
            } else {
                0.0
            }
        });
        let mut weighted = *p.jacobian;
        for i in 0..4 {
            let ci = p.damping + p.friction_damping[i];
            weighted.row_mut(i).scale_mut(ci);
        }
        let c_total = p.jacobian.tr_mul(&weighted);
        let (rates, _) = generalized_eigen(p.mass, &c_total)?;
        let k2 = p.rad_per_m.powi(2);
        let rotors = p.rotor_inertia.map(|j| {
            let m_r = j * k2;
            RotorMode {
                effective_mass_kg: m_r,
                frequency_rad_s: (p.stiffness / m_r).sqrt(),
                damping_ratio: p.damping / (2.0 * (p.stiffness * m_r).sqrt()),
            }
        });
        Some(Self {
            frequencies_rad_s,
            damping_ratios,
            shapes,
            max_damping_rate: rates[2].max(0.0),
            rotors,
        })
    }

    /// Checks the explicit parts of the integration at the sub-step `h` (s): the velocity
    /// Verlet scheme is stable for `omega h < 2` and its velocity-dependent forces for
    /// `rate h < 2`; the rotor's load torque, held over the sub-step, likewise. The plant
    /// keeps a factor of 2 margin (limit 1).
    ///
    /// # Errors
    /// [`PlantError::Unstable`] naming the first limit exceeded.
    pub fn check_stability(&self, h: f64) -> Result<(), PlantError> {
        const LIMIT: f64 = 1.0;
        let omega_max = self.frequencies_rad_s[2];
        let rotor_omega = self
            .rotors
            .iter()
            .map(|r| r.frequency_rad_s)
            .fold(0.0, f64::max);
        let rotor_rate = self
            .rotors
            .iter()
            .map(|r| 2.0 * r.damping_ratio * r.frequency_rad_s)
            .fold(0.0, f64::max);
        let checks = [
            (
                "omega_max * h (highest slider-side mode)",
                omega_max * h,
                "lower simulation.chain.stiffness_n_per_m or simulation.sub_step_us",
            ),
            (
                "damping_rate_max * h (chain damping and friction)",
                self.max_damping_rate * h,
                "lower simulation.chain.damping_ratio, the friction (coulomb_n / \
                 tanh_width_m_s, viscous_n_s_per_m) or simulation.sub_step_us",
            ),
            (
                "omega_rotor * h (a rotor on its chain)",
                rotor_omega * h,
                "the rotor inertia motor.j_kg_m2 is too small for the chain stiffness at \
                 this sub-step: lower simulation.sub_step_us",
            ),
            (
                "c h / m_r (chain damping on a rotor)",
                rotor_rate * h,
                "the rotor inertia motor.j_kg_m2 is too small for the chain damping at this \
                 sub-step: lower simulation.chain.damping_ratio or simulation.sub_step_us",
            ),
        ];
        for (quantity, value, hint) in checks {
            if value.is_nan() || value > LIMIT {
                return Err(PlantError::Unstable {
                    quantity,
                    value,
                    limit: LIMIT,
                    hint,
                });
            }
        }
        Ok(())
    }
}
