//! The CiA 402 drive profile (CiA 402-2, device control and modes of operation).
//!
//! - [`statusword`], [`controlword`], [`mode`]: the objects 0x6041, 0x6040, 0x6060/0x6061 and
//!   0x6502 as typed values.
//! - [`sequencer`]: the master side, one [`Sequencer`] per drive that turns statuswords into
//!   controlwords until the drive is enabled in the requested mode or safely stopped.
//! - [`device`]: the device side, the full state machine of a virtual drive ([`Device`]).

pub mod controlword;
pub mod device;
pub mod mode;
pub mod sequencer;
pub mod statusword;

pub use controlword::{Command, Controlword};
pub use device::{
    Device, DeviceConfig, DeviceEvent, QuickStopOption, QuickStopOptionError, Refusal,
};
pub use mode::{Mode, ModeError, SupportedModes};
pub use sequencer::{
    Action, Goal, Sequencer, SequencerConfig, SequencerError, SequencerEvent, SequencerStatus,
    ShutdownKind,
};
pub use statusword::{State, Statusword};
