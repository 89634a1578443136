//! hil-sim: the emulator that stands in for the redundantly actuated 3-DOF parallel mechanism
//! of the paper in hardware-in-the-loop tests of the hilgate gateway.
//!
//! It uses the same physics model as the gateway (the `mechanism` crate), with the "true"
//! parameters of the `[simulation]` configuration instead of the nominal ones.
//!
//! - [`plant`]: the coupled plant (four servo drives, compliant chains, rigid-body
//!   mechanism), integrated in fixed sub-steps, deterministic for a seed and an input
//!   sequence (`docs/plant.md`);
//! - [`rng`]: the seeded random streams every random consumer draws from;
//! - [`drive`]: a virtual CiA 402 servo drive on a generic CiA 301 slave
//!   ([`canopen::slave::CanopenNode`]), linked to one motor of the plant;
//! - [`vision`]: the binocular vision node on a CiA 301 slave (seeded noise, bias, latency);
//! - [`fault`]: faults on demand (drive fault, heartbeat stop, reboot, frame loss, late
//!   TPDOs, bus-off);
//! - [`sim`]: the [`Simulator`](sim::Simulator): four drives, the vision node and the plant,
//!   sans-IO over frames, with `run_realtime` for a thread on a bus (`docs/hil-sim.md`).

pub mod drive;
pub mod fault;
pub mod plant;
pub mod rng;
pub mod sim;
pub mod vision;
