//! Controller errors. All variants are `Copy` and carry numbers, so the per-cycle path can
//! return them without allocating.

use mechanism::{DynamicsError, ForceError, KinematicsError, MotorError};

/// Why a controller could not be built or a cycle could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A gain, limit or setting is out of range (non-finite, or non-positive where it must
    /// be positive).
    #[error("invalid controller parameter {what} = {value}")]
    InvalidParameter {
        /// The parameter.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// A measurement is NaN or infinite.
    #[error("chain {chain}: measured {quantity} is not finite")]
    NonFiniteMeasurement {
        /// The chain (1-4).
        chain: u8,
        /// "angle" or "velocity".
        quantity: &'static str,
    },
    /// The reference pose jet is NaN or infinite.
    #[error("the reference pose jet is not finite")]
    NonFiniteReference,
    /// The reference pose is outside the workspace (the source names the chain).
    #[error("reference pose: {0}")]
    Kinematics(#[from] KinematicsError),
    /// The dynamics feed-forward failed.
    #[error("dynamics feed-forward: {0}")]
    Dynamics(#[from] DynamicsError),
    /// The force distribution failed (singular `J`).
    #[error("force distribution: {0}")]
    Force(#[from] ForceError),
    /// The motor model failed (invalid parameters or step).
    #[error("motor model: {0}")]
    Motor(#[from] MotorError),
    /// The steady-state observer gain could not be computed.
    #[error("observer design failed: {reason}")]
    ObserverDesign {
        /// What went wrong.
        reason: &'static str,
    },
    /// A chain lags its reference by more than the limit: the motion must stop. Produced by
    /// [`crate::control::CycleController::step`] (the cycle's outputs are still available
    /// from [`crate::control::CycleController::last_output`]).
    #[error(
        "chain {chain}: following error {:.3} mm exceeds the limit {:.3} mm",
        error_m * 1e3,
        limit_m * 1e3
    )]
    FollowingError {
        /// The chain (1-3).
        chain: u8,
        /// Slider following error (m, signed: estimate minus reference).
        error_m: f64,
        /// The limit (m).
        limit_m: f64,
    },
    /// An internal quantity became non-finite (cannot happen with finite inputs; reported
    /// rather than sent to a drive).
    #[error("chain {chain}: {quantity} is not finite")]
    NonFinite {
        /// The chain (1-4).
        chain: u8,
        /// What.
        quantity: &'static str,
    },
}
