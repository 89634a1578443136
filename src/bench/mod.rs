//! Measurements the product prints (`hilgate bench ...`), as opposed to the criterion benches
//! under `benches/`: they need a whole run, so they live here.
//!
//! - [`latency`]: the real-time thread's wake-up latency, no bus (`hilgate bench latency`).
//! - [`logging`]: the real-time cycle's timing with and without MCAP logging, same run.

pub mod latency;
pub mod logging;
