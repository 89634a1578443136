//! Shells that drive the [`Gateway`](crate::gateway::Gateway) state machine.
//!
//! - [`lockstep`]: the gateway and a simulated network in one thread over the in-memory bus on
//!   a virtual clock; time jumps to the earliest deadline; bit-for-bit reproducible.
//! - [`realtime`]: the gateway on a dedicated real-time thread that owns the bus (SocketCAN,
//!   or the in-memory bus on the monotonic clock), events out through a wait-free queue, and
//!   the frames and calls it makes through another (`/can/frames`, `/gateway/calls`).
//! - [`rt`]: that thread's set-up (priority, CPU, mlockall, prefaults) and what was granted,
//!   and the absolute-deadline sleep.

mod bus_watch;
pub mod lockstep;
pub mod realtime;
pub mod rt;
