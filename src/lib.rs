//! hilgate: a hardware-in-the-loop gateway for a redundantly actuated 3-DOF parallel
//! mechanism over CANopen (see README.md and docs/).

pub mod bench;
pub mod campaign;
pub mod cli;
pub mod commission;
pub mod control;
pub mod gateway;
pub mod harness;
pub mod replay;
pub mod report;
pub mod run;
pub mod trajectory;
