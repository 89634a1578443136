//! Shells that drive the [`Gateway`](crate::gateway::Gateway) state machine.
//!
//! - [`lockstep`]: the gateway and a simulated network in one thread over the in-memory bus on
//!   a virtual clock; time jumps to the earliest deadline; bit-for-bit reproducible.

pub mod lockstep;
