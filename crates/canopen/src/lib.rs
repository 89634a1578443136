//! Sans-IO CANopen: CiA 301 services and the CiA 402 drive profile as pure state machines.
//!
//! Nothing in this crate opens a socket, spawns a thread or reads a clock. Each service is a
//! state machine with the same four kinds of methods (after quinn-proto's `Connection`):
//!
//! - **inputs** `handle_frame(now, &Frame)` and `handle_timeout(now)`;
//! - **mutators** (requests such as "start an SDO upload", "send NMT start");
//! - **outputs**, polled in this order after every input: `poll_transmit()` (frames to send),
//!   then `poll_timeout()` (the next deadline, for the shell to arm one timer), then
//!   `poll_event()` (what happened);
//! - **getters**.
//!
//! The same code runs over SocketCAN, the in-memory bus, a lockstep simulation and an MCAP
//! replay, because the shell owns every clock and every socket.
//!
//! Layers, each knowing only those below it: [`wire`] (frame views and reprs) and [`od`]
//! (the object dictionary, with write hooks for the layers above); the services ([`nmt`],
//! [`sdo`], [`pdo`], which registers its parameter rules on the dictionary, [`emcy`],
//! [`sync`], [`heartbeat`], [`cia402`]); [`eds`], which loads a dictionary from a CiA 306
//! file and checks its PDO defaults; [`slave`], a whole CiA 301 device made of the services
//! (its `handle_frame` takes the application's write guard, and its process data is updated
//! between [`slave::Handled::Sync`] and `process_sync`).

pub mod abort;
pub mod access;
pub mod cia402;
pub mod eds;
pub mod emcy;
pub mod frame;
pub mod heartbeat;
pub mod nmt;
pub mod node;
pub mod od;
pub mod pdo;
pub mod sdo;
pub mod slave;
pub mod sync;
pub mod time;
mod timer;
pub mod wire;

pub use abort::AbortCode;
pub use access::ObjectAccess;
pub use frame::{CanId, Direction, Frame, FrameError};
pub use node::NodeId;
pub use time::{Duration, Instant};
