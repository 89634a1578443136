//! The hilgate configuration: one TOML file for the gateway and the simulator.
//!
//! - [`schema`]: the serde types, `deny_unknown_fields`, units in every key name;
//! - [`validate`]: range checks whose messages name the key and the allowed range;
//! - [`load`]: read, parse and validate, collecting every error at once;
//! - [`drive`]: a real drive's keys of `[[canopen.drive]]` (EDS, units, reference).
//!
//! The default configuration `config/default.toml` is embedded ([`DEFAULT_TOML`]) so the
//! gateway's main job runs on a fresh clone with no arguments.

pub mod drive;
mod error;
pub mod faults;
mod load;
mod log;
pub mod pdo;
mod realtime;
pub mod schema;
mod simulation;
mod trajectory;
mod validate;

pub use drive::{DriveEdsError, Reference, VelocityUnit};
pub use error::{ConfigError, Issue};
pub use faults::{FaultClock, FaultKind, SimFault, SimFaultParseError};
pub use load::{DEFAULT_TOML, from_toml_str, load_default, load_file};
pub use log::{LogCompression, LogSection};
pub use pdo::{
    BusLoad, MapEntry, MapEntryError, MapEntryProblem, PdoConfig, PdoLayout, PdoSet, default_cob_id,
};
pub use realtime::{MAX_CPU, MAX_PREFAULT_HEAP_KIB, MAX_PREFAULT_STACK_KIB, RealtimeConfig};
pub use schema::*;
pub use simulation::*;
pub use trajectory::*;
