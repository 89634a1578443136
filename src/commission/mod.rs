//! Commissioning: what an engineer does on the IPC before the first run — find the nodes, read
//! and write objects, switch NMT states, and watch the bus.
//!
//! Each operation drives the sans-IO state machines of `canopen` over any [`canbus::Bus`] with a
//! clock that really passes (SocketCAN, or the in-memory bus on a monotonic clock); the scan is
//! a sans-IO [`Scanner`] of its own, which the CLI drives over the tokio socket. The CLI in
//! `src/cli/can_cmd.rs` is a thin layer over these.

mod decode;
mod scan;
mod sdo;
mod value;

pub use decode::Decoder;
pub use scan::{NodeSeen, Scanner, SeenBy};
pub use sdo::{SdoFailure, sdo_download, sdo_upload};
pub use value::{ValueError, ValueType, format_value, parse_value};

use canbus::{Bus, BusError};
use canopen::nmt::{Command, Target};
use canopen::wire::nmt::NmtRepr;

/// Sends one NMT command.
pub fn nmt<B: Bus>(bus: &mut B, command: Command, target: Target) -> Result<(), BusError> {
    bus.send(&NmtRepr { command, target }.emit())
}
