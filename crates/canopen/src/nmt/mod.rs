//! Network management (CiA 301, 7.2.8 and 7.3.2): the NMT state machine of a device
//! ([`NmtSlave`]) and the NMT master that commands nodes and tracks their states
//! ([`NmtMaster`]).
//!
//! ```text
//!            power on / reset
//!                  |
//!           Initialising ---- boot-up frame (0x700+node, 0x00) ---> Pre-operational
//!                                                                    ^   |  ^
//!                                      enter pre-operational (0x80) |   |  | 0x80
//!                                                                    |   v  |
//!                                    Stopped <--- stop (0x02) --- Operational
//!                                      |  ^------------------------- | start (0x01) from
//!                                      '--- start (0x01) ----------->'  pre-op or stopped
//! reset node (0x81) / reset communication (0x82) from any state -> Initialising
//! ```

mod master;
mod slave;

pub use crate::wire::nmt::{Command, NmtRepr, Target};
pub use master::{NmtCommandError, NmtMaster, NmtMasterError, NmtMasterEvent};
pub use slave::{BootError, NmtSlave, NmtSlaveEvent};

use core::fmt;

use crate::wire::heartbeat::HeartbeatState;

/// The NMT state of a node (CiA 301, 7.3.2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtState {
    /// Power-on or reset in progress; ends with the boot-up message.
    Initialising,
    /// SDO, SYNC, EMCY, TIME and NMT work; PDOs do not.
    PreOperational,
    /// Every communication object works.
    Operational,
    /// Only NMT and node guarding / heartbeat work.
    Stopped,
}

impl NmtState {
    /// The state a heartbeat byte reports; a boot-up message means the node just entered
    /// pre-operational. `None` for a value CiA 301 does not define.
    pub const fn from_heartbeat(state: HeartbeatState) -> Option<NmtState> {
        match state {
            HeartbeatState::BootUp => Some(NmtState::PreOperational),
            HeartbeatState::Stopped => Some(NmtState::Stopped),
            HeartbeatState::Operational => Some(NmtState::Operational),
            HeartbeatState::PreOperational => Some(NmtState::PreOperational),
            HeartbeatState::Unknown(_) => None,
        }
    }

    /// The heartbeat byte for this state (initialising maps to the boot-up code).
    pub const fn heartbeat(self) -> HeartbeatState {
        match self {
            NmtState::Initialising => HeartbeatState::BootUp,
            NmtState::PreOperational => HeartbeatState::PreOperational,
            NmtState::Operational => HeartbeatState::Operational,
            NmtState::Stopped => HeartbeatState::Stopped,
        }
    }

    /// PDOs are exchanged only in operational (CiA 301, 7.3.2.2, "NMT states and communication objects").
    pub const fn allows_pdo(self) -> bool {
        matches!(self, NmtState::Operational)
    }

    /// SDO works in pre-operational and operational.
    pub const fn allows_sdo(self) -> bool {
        matches!(self, NmtState::PreOperational | NmtState::Operational)
    }

    /// SYNC, EMCY and TIME work in pre-operational and operational.
    pub const fn allows_sync_emcy(self) -> bool {
        matches!(self, NmtState::PreOperational | NmtState::Operational)
    }

    pub const fn name(self) -> &'static str {
        match self {
            NmtState::Initialising => "initialising",
            NmtState::PreOperational => "pre-operational",
            NmtState::Operational => "operational",
            NmtState::Stopped => "stopped",
        }
    }
}

impl fmt::Display for NmtState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
