//! The statusword, object 0x6041 (CiA 402-2, device control: statusword): the state of
//! the power drive system state machine and the status flags.

use core::fmt;

/// The states of the CiA 402 drive state machine (CiA 402-2, device control: the state machine figure).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    /// Low-level power is on, the drive initialises; the brake is applied, no torque.
    NotReadyToSwitchOn,
    /// Initialised; high voltage may be applied; no torque.
    SwitchOnDisabled,
    /// High voltage may be applied; no torque.
    ReadyToSwitchOn,
    /// High voltage applied, power stage ready, no torque.
    SwitchedOn,
    /// The drive function is enabled: torque, the mode of operation runs.
    OperationEnabled,
    /// The quick stop function runs (or has stopped the motor and holds it).
    QuickStopActive,
    /// A fault occurred; the fault reaction runs.
    FaultReactionActive,
    /// The fault reaction is complete; the power stage is off; waits for fault reset.
    Fault,
}

impl State {
    /// Every state, in the order of the standard's statusword table.
    pub const ALL: [State; 8] = [
        State::NotReadyToSwitchOn,
        State::SwitchOnDisabled,
        State::ReadyToSwitchOn,
        State::SwitchedOn,
        State::OperationEnabled,
        State::QuickStopActive,
        State::FaultReactionActive,
        State::Fault,
    ];

    /// The (mask, value) that identifies this state in the statusword (CiA 402-2, statusword: state coding).
    pub const fn pattern(self) -> (u16, u16) {
        match self {
            State::NotReadyToSwitchOn => (0x4F, 0x00),
            State::SwitchOnDisabled => (0x4F, 0x40),
            State::ReadyToSwitchOn => (0x6F, 0x21),
            State::SwitchedOn => (0x6F, 0x23),
            State::OperationEnabled => (0x6F, 0x27),
            State::QuickStopActive => (0x6F, 0x07),
            State::FaultReactionActive => (0x4F, 0x0F),
            State::Fault => (0x4F, 0x08),
        }
    }

    /// Decode the state bits of a statusword; `None` when they match no state.
    pub const fn from_statusword(raw: u16) -> Option<State> {
        let mut i = 0;
        while i < State::ALL.len() {
            let (mask, value) = State::ALL[i].pattern();
            if raw & mask == value {
                return Some(State::ALL[i]);
            }
            i += 1;
        }
        None
    }

    pub const fn name(self) -> &'static str {
        match self {
            State::NotReadyToSwitchOn => "not ready to switch on",
            State::SwitchOnDisabled => "switch on disabled",
            State::ReadyToSwitchOn => "ready to switch on",
            State::SwitchedOn => "switched on",
            State::OperationEnabled => "operation enabled",
            State::QuickStopActive => "quick stop active",
            State::FaultReactionActive => "fault reaction active",
            State::Fault => "fault",
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A statusword value (0x6041).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Statusword(pub u16);

impl Statusword {
    /// Bit 0.
    pub const READY_TO_SWITCH_ON: u16 = 1 << 0;
    /// Bit 1.
    pub const SWITCHED_ON: u16 = 1 << 1;
    /// Bit 2.
    pub const OPERATION_ENABLED: u16 = 1 << 2;
    /// Bit 3.
    pub const FAULT: u16 = 1 << 3;
    /// Bit 4: high voltage is applied to the power drive system.
    pub const VOLTAGE_ENABLED: u16 = 1 << 4;
    /// Bit 5, active low: 0 while quick stop is active.
    pub const QUICK_STOP: u16 = 1 << 5;
    /// Bit 6.
    pub const SWITCH_ON_DISABLED: u16 = 1 << 6;
    /// Bit 7.
    pub const WARNING: u16 = 1 << 7;
    /// Bit 9: the controlword is processed (remote), not local control.
    pub const REMOTE: u16 = 1 << 9;
    /// Bit 10: target reached (in quick stop active: the drive has stopped).
    pub const TARGET_REACHED: u16 = 1 << 10;
    /// Bit 11: internal limit active.
    pub const INTERNAL_LIMIT: u16 = 1 << 11;
    /// Bit 12, cyclic synchronous modes: the drive follows the command value
    /// (target position / velocity / torque).
    pub const FOLLOWS_COMMAND: u16 = 1 << 12;
    /// Bit 13, CSP (and PP): following error.
    pub const FOLLOWING_ERROR: u16 = 1 << 13;

    pub const fn raw(self) -> u16 {
        self.0
    }

    /// The state bits for `state` and nothing else (bit 5 set outside quick stop active
    /// where the pattern includes it).
    pub const fn for_state(state: State) -> Statusword {
        Statusword(state.pattern().1)
    }

    /// This statusword with `bits` set or cleared.
    pub const fn with(self, bits: u16, on: bool) -> Statusword {
        Statusword(if on { self.0 | bits } else { self.0 & !bits })
    }

    pub const fn has(self, bits: u16) -> bool {
        self.0 & bits == bits
    }

    pub const fn state(self) -> Option<State> {
        State::from_statusword(self.0)
    }

    pub const fn voltage_enabled(self) -> bool {
        self.has(Self::VOLTAGE_ENABLED)
    }
    pub const fn warning(self) -> bool {
        self.has(Self::WARNING)
    }
    pub const fn remote(self) -> bool {
        self.has(Self::REMOTE)
    }
    pub const fn target_reached(self) -> bool {
        self.has(Self::TARGET_REACHED)
    }
    pub const fn internal_limit(self) -> bool {
        self.has(Self::INTERNAL_LIMIT)
    }
    /// Bit 12 in CSP/CSV/CST.
    pub const fn follows_command(self) -> bool {
        self.has(Self::FOLLOWS_COMMAND)
    }
    /// Bit 13 in CSP.
    pub const fn following_error(self) -> bool {
        self.has(Self::FOLLOWING_ERROR)
    }
}

impl fmt::Display for Statusword {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.state() {
            Some(s) => write!(f, "0x{:04X} ({s})", self.0),
            None => write!(f, "0x{:04X} (no state)", self.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typical_drive_values_decode() {
        let cases = [
            (0x0000, State::NotReadyToSwitchOn),
            (0x0250, State::SwitchOnDisabled),
            (0x0231, State::ReadyToSwitchOn),
            (0x0233, State::SwitchedOn),
            (0x1237, State::OperationEnabled),
            (0x0617, State::QuickStopActive),
            (0x021F, State::FaultReactionActive),
            (0x0218, State::Fault),
            (0x0208, State::Fault),
        ];
        for (raw, state) in cases {
            assert_eq!(Statusword(raw).state(), Some(state), "0x{raw:04X}");
        }
        assert_eq!(Statusword(0x0001).state(), None);
        for s in State::ALL {
            assert_eq!(Statusword::for_state(s).state(), Some(s));
        }
    }
}
