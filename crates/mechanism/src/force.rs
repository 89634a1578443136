//! Force distribution over the four sliders: `tau = J^T F` (eq. 11) has a one-dimensional
//! family of solutions `F` for a given `tau` because the mechanism is redundantly actuated.
//!
//! * [`min_norm`]: the minimum-2-norm solution `F = J (J^T J)^-1 tau` of eq. 12.
//! * [`chain4_force_mode`]: the gateway's scheme (paper section 3.1): chain 4 is in force mode
//!   with a chosen `f4`, chains 1-3 carry the rest, `F_123 = (J_123^T)^-1 (tau - J_4^T f4)`.
//! * [`internal_force_direction`]: the unit `n` with `J^T n = 0`; `F + lambda n` is another
//!   solution (an internal preload that produces no motion).
//!
//! Units: `tau = (N, N, N m)` for `(y, z, beta)`, `F` in N, `J` as in eq. 10.

use nalgebra::{Matrix3, Matrix4x3, Vector3, Vector4};

use crate::checks::at_least;
use crate::error::{ForceError, Quantity};

/// Hadamard ratio below which a matrix is treated as singular by the force distributions
/// (dimensionless, see [`ForceError::Singular`]). For the default prototype the ratio of
/// `J_123` stays above 0.72 over the working range (`y, z` within 60 mm, `beta` within
/// 10 deg).
pub const SINGULARITY_THRESHOLD: f64 = 1e-9;

/// Solves `a x = b` for a 3x3 `a` by the adjugate (closed form, no pivoting needed for the
/// well-conditioned matrices accepted by the callers). Returns `None` if `det(a) == 0`.
#[inline]
pub(crate) fn solve3(a: &Matrix3<f64>, b: &Vector3<f64>, det: f64) -> Option<Vector3<f64>> {
    if det == 0.0 {
        return None;
    }
    let c0 = a.column(0);
    let c1 = a.column(1);
    let c2 = a.column(2);
    // Cramer's rule: x_k = det(a with column k replaced by b) / det(a).
    let x0 = b.dot(&c1.cross(&c2));
    let x1 = c0.dot(&b.cross(&c2));
    let x2 = c0.dot(&c1.cross(b));
    Some(Vector3::new(x0, x1, x2) / det)
}

/// `|det| / prod |column_k|` of a 3x3 matrix whose determinant is `det` (`0` for a zero
/// column).
#[inline]
pub(crate) fn hadamard3(m: &Matrix3<f64>, det: f64) -> f64 {
    let norms = m.column(0).norm() * m.column(1).norm() * m.column(2).norm();
    if norms > 0.0 { det.abs() / norms } else { 0.0 }
}

fn check_inputs(j: &Matrix4x3<f64>, tau: &Vector3<f64>) -> Result<(), ForceError> {
    if !j.iter().all(|v| v.is_finite()) {
        return Err(ForceError::NonFinite {
            quantity: Quantity::Jacobian,
        });
    }
    if !tau.iter().all(|v| v.is_finite()) {
        return Err(ForceError::NonFinite {
            quantity: Quantity::GeneralizedForce,
        });
    }
    Ok(())
}

fn finite_forces(f: Vector4<f64>) -> Result<Vector4<f64>, ForceError> {
    if f.iter().all(|v| v.is_finite()) {
        Ok(f)
    } else {
        Err(ForceError::NonFinite {
            quantity: Quantity::SliderForces,
        })
    }
}

/// The minimum-norm slider forces `F = J (J^T J)^-1 tau` (N), eq. 12.
///
/// `F` solves `J^T F = tau` exactly and is orthogonal to [`internal_force_direction`].
///
/// # Errors
/// [`ForceError::NonFinite`] for non-finite inputs; [`ForceError::Singular`] when the columns
/// of `J` are (nearly) dependent (`sqrt(det(J^T J) / prod |J_k|^2)` below
/// [`SINGULARITY_THRESHOLD`]).
pub fn min_norm(j: &Matrix4x3<f64>, tau: &Vector3<f64>) -> Result<Vector4<f64>, ForceError> {
    check_inputs(j, tau)?;
    let gram = j.tr_mul(j);
    let det = gram.determinant();
    let diag = gram[(0, 0)] * gram[(1, 1)] * gram[(2, 2)];
    let hadamard = if diag > 0.0 {
        (det / diag).max(0.0).sqrt()
    } else {
        0.0
    };
    if !at_least(hadamard, SINGULARITY_THRESHOLD) {
        return Err(ForceError::Singular {
            hadamard,
            threshold: SINGULARITY_THRESHOLD,
        });
    }
    let x = solve3(&gram, tau, det).ok_or(ForceError::Singular {
        hadamard,
        threshold: SINGULARITY_THRESHOLD,
    })?;
    finite_forces(j * x)
}

/// Slider forces with chain 4 in force mode: `f4` is given (N) and chains 1-3 carry the rest,
/// `F_123 = (J_123^T)^-1 (tau - J_4^T f4)` (paper section 3.1). Returns the full
/// `F = (f1, f2, f3, f4)`.
///
/// `J_123` is the top 3x3 block of `J` (rows of sliders 1-3), `J_4` its last row.
///
/// # Errors
/// [`ForceError::NonFinite`] for non-finite inputs; [`ForceError::Singular`] when `J_123` is
/// (nearly) singular (`|det J_123| / prod |column_k(J_123)|` below [`SINGULARITY_THRESHOLD`]).
pub fn chain4_force_mode(
    j: &Matrix4x3<f64>,
    tau: &Vector3<f64>,
    f4: f64,
) -> Result<Vector4<f64>, ForceError> {
    check_inputs(j, tau)?;
    if !f4.is_finite() {
        return Err(ForceError::NonFinite {
            quantity: Quantity::RedundantForce,
        });
    }
    let j123: Matrix3<f64> = j.fixed_rows::<3>(0).into_owned();
    let j4 = j.row(3).transpose();
    let rhs = tau - j4 * f4;
    let a = j123.transpose();
    let det = a.determinant();
    let hadamard = hadamard3(&j123, det);
    if !at_least(hadamard, SINGULARITY_THRESHOLD) {
        return Err(ForceError::Singular {
            hadamard,
            threshold: SINGULARITY_THRESHOLD,
        });
    }
    let f123 = solve3(&a, &rhs, det).ok_or(ForceError::Singular {
        hadamard,
        threshold: SINGULARITY_THRESHOLD,
    })?;
    finite_forces(Vector4::new(f123[0], f123[1], f123[2], f4))
}

/// The generalised force `tau = J^T F` (N, N, N m) of slider forces `F` (N), eq. 11.
///
/// # Errors
/// [`ForceError::NonFinite`] for non-finite inputs (or result).
pub fn generalized_force(j: &Matrix4x3<f64>, f: &Vector4<f64>) -> Result<Vector3<f64>, ForceError> {
    if !f.iter().all(|v| v.is_finite()) {
        return Err(ForceError::NonFinite {
            quantity: Quantity::SliderForces,
        });
    }
    let tau = j.tr_mul(f);
    if tau.iter().all(|v| v.is_finite()) {
        Ok(tau)
    } else {
        Err(ForceError::NonFinite {
            quantity: Quantity::Jacobian,
        })
    }
}

/// The unit vector `n` spanning the null space of `J^T` (`J^T n = 0`): slider forces along
/// `n` only preload the mechanism. Its sign is chosen so that `n[3] >= 0`.
///
/// Computed in closed form as the generalised cross product of the three columns of `J`
/// (`n_k = (-1)^k det(J without row k)`).
///
/// # Errors
/// [`ForceError::NonFinite`] for a non-finite `J`; [`ForceError::Singular`] when the columns
/// of `J` are dependent (`n` would vanish).
pub fn internal_force_direction(j: &Matrix4x3<f64>) -> Result<Vector4<f64>, ForceError> {
    if !j.iter().all(|v| v.is_finite()) {
        return Err(ForceError::NonFinite {
            quantity: Quantity::Jacobian,
        });
    }
    let minor = |skip: usize| -> f64 {
        let mut m = Matrix3::zeros();
        let mut r = 0;
        for i in 0..4 {
            if i != skip {
                m.set_row(r, &j.row(i));
                r += 1;
            }
        }
        m.determinant()
    };
    let mut n = Vector4::new(minor(0), -minor(1), minor(2), -minor(3));
    let norm = n.norm();
    let cols = j.column(0).norm() * j.column(1).norm() * j.column(2).norm();
    let hadamard = if cols > 0.0 { norm / cols } else { 0.0 };
    if !at_least(hadamard, SINGULARITY_THRESHOLD) {
        return Err(ForceError::Singular {
            hadamard,
            threshold: SINGULARITY_THRESHOLD,
        });
    }
    n /= norm;
    if n[3] < 0.0 {
        n = -n;
    }
    Ok(n)
}
