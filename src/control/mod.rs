//! The controllers of the four chains (paper section 3; the corrected law and every
//! deviation are in `docs/control.md`).
//!
//! * [`ChainController`]: one position-mode chain on its motor angle, with the laws
//!   `bio` (corrected backstepping adaptive SMC with the shunting neuron, eq. 18-39, the
//!   default), `smc` (the same with `sgn(s)`), `paper` (eq. 35/40 as printed, for comparison)
//!   and `pd`. Its output `u` is the "Kv-scaled speed": the drive's target velocity is
//!   [`target_velocity_rad_s`]`(u, Kv) = u / Kv`.
//! * [`ShuntingNeuron`]: the Grossberg neuron of eq. 39, discretised exactly.
//! * [`ChainObserver`]: a steady-state Kalman filter on the exact zero-order-hold model of
//!   eq. 16 (with the lumped disturbance as a state) that predicts to the instant the next
//!   command takes effect.
//! * [`RedundantDrive`]: the CST torque of chain 4 (force `f4` through `Kc`, plus the rotor
//!   inertia feed-forward).
//! * [`InertiaEstimator`]: online identification of a chain's rotor inertia from the drive's
//!   torque actual value (issue 15, optional).
//! * [`CycleController`]: all of it for one cycle, allocation-free.
//!
//! # Timing
//!
//! ```text
//!   SYNC k          SYNC k+1           SYNC k+2
//!     |  t_k          |  t_{k+1}          |  t_{k+2}
//!     |-- u_{k-1} held -|---- u_k held ----|
//!     ^ drives sample theta(t_k), send TPDOs
//!        [ gateway: correct with theta(t_k), propagate with u_{k-1} to t_{k+1},
//!          compute u_k from X(t_{k+1}) and the reference at t_{k+1} ] -> RPDOs
//!                     ^ u_k takes effect (cyclic synchronous modes)
//! ```
//!
//! ```
//! use hilgate::control::{CycleController, CycleInput};
//! use hilgate::trajectory::{self, Trajectory};
//!
//! let config = hilgate_config::load_default()?;
//! let (plan, _report) = trajectory::checked_from_config(&config)?;
//! let mut ctl = CycleController::from_config(&config)?;
//! let dt = ctl.settings().cycle_s;
//! let start = trajectory::slider_jets(ctl.geometry(), &plan.sample(0.0))?
//!     .motor_angles(ctl.geometry().pitch);
//! let input = CycleInput { theta: [start.z[0], start.z[1], start.z[2]], omega: None, torque_nm: None, missing: [false; 3] };
//! let out = ctl.step_trajectory(&input, &plan, dt)?; // cycle 0: commands for t_1
//! assert!(out.u.iter().all(|u| u.is_finite()));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod calibrate;
mod chain_law;
mod control_law;
mod cycle;
mod error;
mod identify;
mod observer;
mod redundant;
mod shunting;

pub use chain_law::{
    ChainController, ChainGains, ChainInternals, ChainReference, ChainState, PaperFilter,
    command_from_velocity, target_velocity_rad_s,
};
pub use control_law::{ControlLaw, LawError};
pub use cycle::{CycleController, CycleInput, CycleOutput, CycleSettings, ReferenceWindow};
pub use error::ControlError;
pub use identify::{IdentificationSettings, InertiaEstimate, InertiaEstimator};
pub use observer::{ChainObserver, ObserverEstimate, ObserverSettings};
pub use redundant::{Chain4Command, RedundantDrive, torque_permille};
pub use shunting::{ShuntingNeuron, ShuntingParams};

pub use hilgate_config::ControllerKind;
