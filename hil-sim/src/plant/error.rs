//! The plant's errors: construction (invalid parameters, an integration that would be
//! unstable) and run time (the mechanism leaves its workspace, a non-finite state, a bad
//! input). All are `Copy` and carry numbers; none allocates.

use mechanism::{DynamicsError, ForceError, KinematicsError, MotorError};

/// Something the plant refused or could not do.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// A parameter is out of its range (normally caught by the config validation first).
    #[error("{key} = {value}: {reason}")]
    InvalidParameter {
        /// The configuration key (or parameter name).
        key: &'static str,
        /// The offending value.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
    /// The motor model refused its parameters.
    #[error("chain {chain}: motor model: {source}")]
    Motor {
        /// The chain, 1 to 4.
        chain: u8,
        /// The mechanism crate's error.
        source: MotorError,
    },
    /// The rigid-body model refused its parameters or the initial state.
    #[error("mechanism model: {0}")]
    Dynamics(#[from] DynamicsError),
    /// The initial pose is outside the workspace, or its kinematics failed.
    #[error("initial pose: {0}")]
    InitialPose(#[from] KinematicsError),
    /// The initial force distribution failed (singular Jacobian at the initial pose).
    #[error("initial force distribution: {0}")]
    InitialForces(#[from] ForceError),
    /// The fixed-step integration would be unstable (or too inaccurate) with these
    /// parameters; `value` must not exceed `limit`.
    #[error(
        "{quantity} = {value:.3} exceeds {limit} at the sub-step: the integration would be \
         unstable; {hint}"
    )]
    Unstable {
        /// What was checked, e.g. `omega_max * h`.
        quantity: &'static str,
        /// Its value.
        value: f64,
        /// The largest value accepted.
        limit: f64,
        /// Which keys to change.
        hint: &'static str,
    },
    /// The platform left the workspace: leg `chain` can no longer span its horizontal offset.
    #[error(
        "at t = {t_us} us the platform left the workspace: chain {chain} must span \
         {:.3} mm with a {:.3} mm leg",
        offset_m * 1e3,
        leg_length_m * 1e3
    )]
    OutOfWorkspace {
        /// The chain whose leg fails, 1 to 3.
        chain: u8,
        /// Simulated time at the end of the failed sub-step (us).
        t_us: u64,
        /// The horizontal offset the leg would have to span (m).
        offset_m: f64,
        /// The leg length (m).
        leg_length_m: f64,
    },
    /// A drive's state would have become non-finite.
    #[error("at t = {t_us} us chain {chain}'s motor: {source}")]
    MotorDiverged {
        /// The chain, 1 to 4.
        chain: u8,
        /// Simulated time at the end of the failed sub-step (us).
        t_us: u64,
        /// What was not finite.
        source: MotorError,
    },
    /// The mechanism's state would have become non-finite.
    #[error("at t = {t_us} us the mechanism state became non-finite ({what})")]
    NonFinite {
        /// What was not finite.
        what: &'static str,
        /// Simulated time at the end of the failed sub-step (us).
        t_us: u64,
    },
    /// A non-finite drive target or external force was refused (nothing changed).
    #[error("{what} is not finite (chain {chain}; 0 = the whole mechanism)")]
    NonFiniteInput {
        /// The chain, 1 to 4, or 0 for an input to the mechanism.
        chain: u8,
        /// The input.
        what: &'static str,
    },
    /// `advance_to` was asked for a time before the plant's clock (nothing changed).
    #[error("cannot go back in time: the plant is at {now_us} us, asked for {requested_us} us")]
    TimeWentBackwards {
        /// The plant's clock (us).
        now_us: u64,
        /// The time asked for (us).
        requested_us: u64,
    },
}
