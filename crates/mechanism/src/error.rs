//! Error types, one enum per kind of operation.
//!
//! Every error is `Copy`, carries structured fields (lengths in metres, angles in radians) and
//! is `#[non_exhaustive]`. The `Display` texts print lengths in millimetres for people.

use core::fmt;

/// Formats a length given in metres as millimetres, rounded to 1 nm, without trailing zeros
/// ("312.4", "300", "12.4").
pub(crate) struct Mm(pub(crate) f64);

impl fmt::Display for Mm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = format!("{:.6}", self.0 * 1e3);
        let text = if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.')
        } else {
            &text
        };
        // Avoid printing "-0".
        if text == "-0" {
            f.write_str("0")
        } else {
            f.write_str(text)
        }
    }
}

/// A named quantity, used by the `NonFinite` variants to say what held a NaN or an infinity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Quantity {
    /// The geometric parameters (something inside [`crate::Geometry`]).
    Geometry,
    /// A platform pose `q = (y, z, beta)`.
    Pose,
    /// A pose rate `qd` (m/s, m/s, rad/s).
    PoseVelocity,
    /// A pose acceleration `qdd` (m/s^2, m/s^2, rad/s^2).
    PoseAcceleration,
    /// Slider positions `z_i` (m).
    SliderPositions,
    /// Slider inertias added to the model (kg).
    SliderInertia,
    /// A generalised force `tau` (N, N, N m).
    GeneralizedForce,
    /// Slider forces `F` (N).
    SliderForces,
    /// The force `f4` of the redundant chain (N).
    RedundantForce,
    /// A Jacobian matrix (m/m, m/rad).
    Jacobian,
    /// The time derivative of a Jacobian.
    JacobianRate,
    /// The mass matrix, Coriolis matrix or gravity vector.
    DynamicsTerms,
    /// A motor command `u` (see [`crate::MotorParams`]).
    MotorCommand,
    /// A motor load torque (N m).
    LoadTorque,
    /// A motor torque reference (N m).
    TorqueReference,
    /// A motor state vector.
    MotorState,
    /// A slider force given to the screw model (N).
    ScrewForce,
    /// A motor torque given to the screw model (N m).
    ScrewTorque,
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Geometry => "geometry",
            Self::Pose => "pose",
            Self::PoseVelocity => "pose velocity",
            Self::PoseAcceleration => "pose acceleration",
            Self::SliderPositions => "slider positions",
            Self::SliderInertia => "slider inertia",
            Self::GeneralizedForce => "generalised force",
            Self::SliderForces => "slider forces",
            Self::RedundantForce => "redundant force f4",
            Self::Jacobian => "Jacobian",
            Self::JacobianRate => "Jacobian rate",
            Self::DynamicsTerms => "dynamics terms",
            Self::MotorCommand => "motor command",
            Self::LoadTorque => "load torque",
            Self::TorqueReference => "torque reference",
            Self::MotorState => "motor state",
            Self::ScrewForce => "screw force",
            Self::ScrewTorque => "screw torque",
        })
    }
}

/// Names a field of [`crate::Geometry`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum GeometryParam {
    /// `big_r`: distance from `O` to the guides of sliders 1 and 2 (R).
    BigR,
    /// `r`: distance from `O'` to the platform joints `P1`, `P2` (r).
    R,
    /// `big_r3`: distance from the Y-Z plane to the guide of slider 3 (R3).
    BigR3,
    /// `r3`: distance from `O'` to the platform joint `P3` (r3).
    R3,
    /// `l1`: length of leg 1 (L1).
    L1,
    /// `l2`: length of leg 2 (L2).
    L2,
    /// `l3`: length of leg 3 (L3).
    L3,
    /// `pitch`: ball-screw lead (p).
    Pitch,
}

impl fmt::Display for GeometryParam {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::BigR => "R (big_r)",
            Self::R => "r",
            Self::BigR3 => "R3 (big_r3)",
            Self::R3 => "r3",
            Self::L1 => "L1 (l1)",
            Self::L2 => "L2 (l2)",
            Self::L3 => "L3 (l3)",
            Self::Pitch => "pitch",
        })
    }
}

/// An invalid [`crate::Geometry`], returned by [`crate::Geometry::validate`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// A parameter is NaN or infinite.
    #[error("geometry parameter {param} is not finite")]
    NonFinite {
        /// The offending parameter.
        param: GeometryParam,
    },
    /// A length is zero or negative.
    #[error("geometry parameter {param} must be positive, got {} mm", Mm(*value))]
    NonPositive {
        /// The offending parameter.
        param: GeometryParam,
        /// Its value (m).
        value: f64,
    },
    /// A leg cannot span the horizontal offset between its slider guide and its platform joint
    /// at the zero pose (`L1 <= |R - r|`, `L2 <= |R - r|` or `L3 <= |R3 - r3|`).
    #[error(
        "chain {chain}: leg length {} mm does not exceed the horizontal offset {} mm at the zero pose",
        Mm(*leg_length),
        Mm(*offset)
    )]
    LegTooShort {
        /// The chain, 1 to 3.
        chain: u8,
        /// The leg's length (m).
        leg_length: f64,
        /// The horizontal offset it has to span at the zero pose (m).
        offset: f64,
    },
    /// `R` and `r` are (nearly) equal: legs 1 and 2 are both vertical, hence parallel, at the
    /// zero pose, which is a singularity of the non-redundant chains.
    #[error("R - r = {} mm: legs 1 and 2 are parallel at the zero pose (singular)", Mm(*offset))]
    ParallelLegs {
        /// `R - r` (m).
        offset: f64,
    },
}

/// A failure of the inverse kinematics or of a Jacobian evaluation.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum KinematicsError {
    /// An input (or a result computed from it) is NaN or infinite.
    #[error("{quantity} is not finite")]
    NonFinite {
        /// What was not finite.
        quantity: Quantity,
    },
    /// The pose is outside the workspace: the horizontal offset that leg `chain` must span is
    /// at least its length, so the square-root argument of eq. 7 is not positive.
    #[error(
        "chain {chain}: horizontal offset {} mm exceeds leg length {} mm by {} mm",
        Mm(*offset),
        Mm(*leg_length),
        Mm(*offset - *leg_length)
    )]
    OutOfWorkspace {
        /// The chain, 1 to 3.
        chain: u8,
        /// The horizontal offset the leg must span, `|y - r + R|`, `|y + r - R|` or
        /// `|R3 - r3 cos(beta)|` (m).
        offset: f64,
        /// The leg's length (m).
        leg_length: f64,
    },
    /// `J_123` (the Jacobian of the three non-redundant sliders) is (nearly) singular, so slider
    /// rates do not determine the pose rate. `hadamard` as in [`ForceError::Singular`].
    #[error("J_123 is singular: Hadamard ratio {hadamard:e} below {threshold:e}")]
    Singular {
        /// `|det J_123| / prod |column_k(J_123)|`.
        hadamard: f64,
        /// The threshold it fell below.
        threshold: f64,
    },
}

impl KinematicsError {
    /// For [`KinematicsError::OutOfWorkspace`], how far outside the workspace the pose is
    /// (offset minus leg length, m, `>= 0`). `None` for other variants.
    #[must_use]
    pub fn margin(&self) -> Option<f64> {
        match self {
            Self::OutOfWorkspace {
                offset, leg_length, ..
            } => Some(offset - leg_length),
            Self::NonFinite { .. } | Self::Singular { .. } => None,
        }
    }
}

/// A failure of the forward kinematics (slider positions to pose).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ForwardError {
    /// An input (or a result computed from it) is NaN or infinite.
    #[error("{quantity} is not finite")]
    NonFinite {
        /// What was not finite.
        quantity: Quantity,
    },
    /// Legs 1 and 2 cannot meet: the distance between the slider joints `B1`, `B2` is not
    /// between `|L1 - L2|` and `L1 + L2`.
    #[error(
        "legs 1 and 2 cannot meet: joints B1, B2 are {} mm apart, legs reach {} to {} mm",
        Mm(*distance),
        Mm(*min_reach),
        Mm(*max_reach)
    )]
    ChainsDoNotMeet {
        /// Distance `|B1 B2|` in the Y-Z plane (m).
        distance: f64,
        /// `|L1 - L2|` (m).
        min_reach: f64,
        /// `L1 + L2` (m).
        max_reach: f64,
    },
    /// Leg 3 cannot reach the circle of radius `r3` around `O'`: no `beta` solves chain 3.
    #[error("chain 3 cannot be closed: |C| / sqrt(A^2 + B^2) = {ratio} >= 1")]
    OrientationUnreachable {
        /// `|C| / sqrt(A^2 + B^2)` of `A cos(beta) + B sin(beta) = C` (`>= 1`).
        ratio: f64,
    },
    /// The solution found has the platform joint of `chain` at or above its slider joint,
    /// i.e. another assembly mode than the one eq. 7 (all signs `+`) describes.
    #[error("chain {chain}: platform joint is {} mm below its slider joint (must be > 0)", Mm(*height))]
    PlatformNotBelow {
        /// The chain, 1 to 3.
        chain: u8,
        /// Height of the slider joint above the platform joint (m, `<= 0` here).
        height: f64,
    },
}

/// A failure of a force distribution.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ForceError {
    /// An input (or a result computed from it) is NaN or infinite.
    #[error("{quantity} is not finite")]
    NonFinite {
        /// What was not finite.
        quantity: Quantity,
    },
    /// The matrix to invert (`J^T J`, or `J_123`) is singular or too badly conditioned.
    ///
    /// `hadamard` is `|det(A)| / prod(|column_k(A)|)`, in `[0, 1]`, invariant to scaling of
    /// the columns (so to the unit of `beta`); `0` is singular, `1` is orthogonal.
    #[error("singular configuration: Hadamard ratio {hadamard:e} below {threshold:e}")]
    Singular {
        /// The Hadamard ratio found.
        hadamard: f64,
        /// The threshold it fell below.
        threshold: f64,
    },
}

/// Names a field of [`crate::MassProperties`] or of [`crate::Dynamics`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum MassParam {
    /// Platform mass (kg).
    PlatformMass,
    /// Platform inertia about the Y axis through `O'` (kg m^2).
    PlatformInertia,
    /// Mass of leg 1, 2 or 3 (kg).
    LegMass(u8),
    /// Mass of slider 1, 2, 3 or 4 (kg).
    SliderMass(u8),
    /// Mass of the y-carriage of chain 3 (kg).
    CarriageMass,
    /// Gravitational acceleration (m/s^2).
    Gravity,
}

impl fmt::Display for MassParam {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::PlatformMass => f.write_str("platform mass"),
            Self::PlatformInertia => f.write_str("platform inertia"),
            Self::LegMass(i) => write!(f, "mass of leg {i}"),
            Self::SliderMass(i) => write!(f, "mass of slider {i}"),
            Self::CarriageMass => f.write_str("carriage mass"),
            Self::Gravity => f.write_str("gravity"),
        }
    }
}

/// A failure of a dynamics evaluation.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DynamicsError {
    /// The geometry is invalid.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The pose is outside the workspace or not finite.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// A force distribution failed.
    #[error(transparent)]
    Force(#[from] ForceError),
    /// An input (or a result computed from it) is NaN or infinite.
    #[error("{quantity} is not finite")]
    NonFinite {
        /// What was not finite.
        quantity: Quantity,
    },
    /// A mass, inertia or gravity value is out of range.
    ///
    /// Platform mass and inertia must be positive, the other masses non-negative, gravity
    /// non-negative; all finite.
    #[error("{param} out of range: {value}")]
    InvalidMass {
        /// The offending parameter.
        param: MassParam,
        /// Its value.
        value: f64,
    },
    /// The mass matrix is not positive definite (cannot happen with valid mass properties).
    #[error("mass matrix is not positive definite")]
    NotPositiveDefinite,
}

/// Names a field of [`crate::MotorParams`], [`crate::CurrentLoop`] or [`crate::Screw`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum MotorParam {
    /// Speed-loop gain `Kpre`.
    Kpre,
    /// Velocity feedback coefficient `Kv`.
    Kv,
    /// Power amplifier gain `Ka`.
    Ka,
    /// Current feedback gain `Ki`.
    Ki,
    /// Torque constant `Ktp` (N m/A).
    Ktp,
    /// Winding resistance `Rp` (ohm).
    Rp,
    /// Winding inductance `Lp` (H).
    Lp,
    /// Rotor inertia `J` (kg m^2).
    J,
    /// Current-loop bandwidth (rad/s).
    Bandwidth,
    /// Screw lead (m).
    Pitch,
    /// Screw efficiency (in `(0, 1]`).
    Efficiency,
    /// Torque constant given to [`crate::Screw::kc`] (N m/A).
    TorqueConstant,
}

impl fmt::Display for MotorParam {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Kpre => "Kpre",
            Self::Kv => "Kv",
            Self::Ka => "Ka",
            Self::Ki => "Ki",
            Self::Ktp => "Ktp",
            Self::Rp => "Rp",
            Self::Lp => "Lp",
            Self::J => "J",
            Self::Bandwidth => "current-loop bandwidth",
            Self::Pitch => "screw pitch",
            Self::Efficiency => "screw efficiency",
            Self::TorqueConstant => "torque constant",
        })
    }
}

/// A failure in the motor or screw models.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MotorError {
    /// A parameter is non-finite or out of its range (all must be positive; the screw
    /// efficiency must be in `(0, 1]`).
    #[error("motor parameter {param} out of range: {value}")]
    InvalidParameter {
        /// The offending parameter.
        param: MotorParam,
        /// Its value.
        value: f64,
    },
    /// The discretisation step is not positive and finite.
    #[error("discretisation step {dt} s must be positive and finite")]
    InvalidStep {
        /// The step given (s).
        dt: f64,
    },
    /// An input (or a result computed from it) is NaN or infinite.
    #[error("{quantity} is not finite")]
    NonFinite {
        /// What was not finite.
        quantity: Quantity,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mm_formatting() {
        assert_eq!(Mm(0.3124).to_string(), "312.4");
        assert_eq!(Mm(0.3).to_string(), "300");
        assert_eq!(Mm(0.3124 - 0.3).to_string(), "12.4");
        assert_eq!(Mm(-1e-13).to_string(), "0");
        assert_eq!(Mm(-0.0015).to_string(), "-1.5");
    }
}
