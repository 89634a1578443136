//! hil-sim: the emulator that stands in for the redundantly actuated 3-DOF parallel mechanism
//! of the paper in hardware-in-the-loop tests of the hilgate gateway.
//!
//! It uses the same physics model as the gateway (the `mechanism` crate), with the "true"
//! parameters of the `[simulation]` configuration instead of the nominal ones.
//!
//! - [`plant`]: the coupled plant (four servo drives, compliant chains, rigid-body
//!   mechanism), integrated in fixed sub-steps, deterministic for a seed and an input
//!   sequence (`docs/plant.md`);
//! - [`rng`]: the seeded random streams every random consumer draws from.

pub mod plant;
pub mod rng;
