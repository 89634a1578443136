//! Measurements the product prints (`hilgate bench ...`), as opposed to the criterion benches
//! under `benches/`: they need a whole run, so they live here.
//!
//! - [`latency`]: the real-time thread's wake-up latency, no bus (`hilgate bench latency`).
//! - [`logging`]: the real-time cycle's timing with and without MCAP logging, same run.
//! - [`timing_bus`]: the bus wrapper that times cycles from the gateway's side.

pub mod latency;
pub mod logging;
pub mod timing_bus;
