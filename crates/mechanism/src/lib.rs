//! Kinematics, Jacobian, Lagrangian dynamics and motor model of the redundantly actuated 3-DOF
//! parallel mechanism of the paper (`shared/paper/bio-inspired-asmc-parallel-mechanism.md`,
//! section 2; derivations in `docs/model.md`).
//!
//! The platform pose is `q = (y, z, beta)` ([`Pose`]); four sliders `p = (z1, z2, z3, z4)`
//! drive it, three set the pose and the fourth is redundant (`z4 = -y`).
//!
//! * [`Geometry`]: parameters, [`Geometry::configure`] / [`Geometry::inverse_kinematics`]
//!   (eq. 1-9, corrected), [`Geometry::forward_kinematics`] (closed form),
//!   [`Configuration::jacobian`] and [`Configuration::jacobian_dot`] (eq. 10),
//!   [`condition`].
//! * [`min_norm`] (eq. 12) and [`chain4_force_mode`]: slider forces for a generalised force.
//! * [`Dynamics`]: `M`, `C`, `G` of eq. 11 by Lagrange, forward and inverse dynamics, energy.
//! * [`MotorParams`]: the servo drive of eq. 14-15 in speed mode and (extension) torque mode,
//!   with exact zero-order-hold discretisations; [`Screw`]: force/torque conversions and `Kc`.
//!
//! Conventions: SI units everywhere (m, rad, kg, N, N m, s, A, V); gravity along `-Z`. Pure
//! math on fixed-size `nalgebra` types: the per-cycle functions neither allocate nor do I/O,
//! and no NaN leaves the crate (non-finite inputs or results are errors).
//!
//! ```
//! use mechanism::{chain4_force_mode, Dynamics, Geometry, MassProperties, Pose};
//! use mechanism::nalgebra::Vector3;
//!
//! let dynamics = Dynamics::new(Geometry::default_prototype(), MassProperties::default())?;
//! let pose = Pose::from_mm_deg(50.0, 0.0, 0.0);
//! let qd = Vector3::new(0.0, 0.157, 0.0); // m/s, m/s, rad/s
//! let terms = dynamics.evaluate(&pose, &qd)?; // IK, J, Jdot, M, C, G
//! let tau = terms.inverse_dynamics(&Vector3::zeros())?; // N, N, N m
//! let forces = chain4_force_mode(&terms.jacobian, &tau, 50.0)?; // N, f4 = 50 N
//! assert!((terms.jacobian.transpose() * forces - tau).norm() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub use nalgebra;

mod checks;
mod dynamics;
mod error;
mod force;
mod forward;
mod geometry;
mod jacobian;
mod kinematics;
mod motor;
mod pose;
mod screw;

pub use dynamics::{Dynamics, DynamicsTerms, MassProperties, STANDARD_GRAVITY};
pub use error::{
    DynamicsError, ForceError, ForwardError, GeometryError, GeometryParam, KinematicsError,
    MassParam, MotorError, MotorParam, Quantity,
};
pub use force::{
    SINGULARITY_THRESHOLD, chain4_force_mode, generalized_force, internal_force_direction, min_norm,
};
pub use geometry::Geometry;
pub use jacobian::condition;
pub use kinematics::Configuration;
pub use motor::{
    CurrentLoop, DiscreteMotor, DiscreteTorqueMotor, MotorParams, MotorState, TorqueMotorState,
    TransferFunction,
};
pub use pose::Pose;
pub use screw::Screw;
