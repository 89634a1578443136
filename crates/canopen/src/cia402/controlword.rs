//! The controlword, object 0x6040 (CiA 402-2, device control: controlword): device
//! control commands, fault reset and halt.

use core::fmt;

/// A device control command, as encoded in controlword bits 0-3 and 7 (CiA 402-2, controlword: command coding).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// `0xxx x110`: transitions 2, 6, 8.
    Shutdown,
    /// `0xxx 0111`: transition 3 ("switch on") and 5 ("disable operation", the same bits).
    SwitchOn,
    /// `0xxx 1111`: transitions 4 and 16 ("enable operation"); from ready to switch on,
    /// 3 + 4 ("switch on + enable operation").
    EnableOperation,
    /// `0xxx xx0x`: transitions 7, 9, 10, 12.
    DisableVoltage,
    /// `0xxx x01x`: transitions 7, 10, 11.
    QuickStop,
    /// `1xxx xxxx`: bit 7 set; the rising edge triggers transition 15.
    FaultReset,
}

impl Command {
    /// "Disable operation" is encoded exactly like "switch on".
    pub const DISABLE_OPERATION: Command = Command::SwitchOn;

    /// The controlword a master sends for this command (bits 4-15 zero).
    pub const fn controlword(self) -> Controlword {
        Controlword(match self {
            Command::Shutdown => 0x06,
            Command::SwitchOn => 0x07,
            Command::EnableOperation => 0x0F,
            Command::DisableVoltage => 0x00,
            Command::QuickStop => 0x02,
            Command::FaultReset => 0x80,
        })
    }
}

/// A controlword value (0x6040).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Controlword(pub u16);

impl Controlword {
    /// Bit 0.
    pub const SWITCH_ON: u16 = 1 << 0;
    /// Bit 1.
    pub const ENABLE_VOLTAGE: u16 = 1 << 1;
    /// Bit 2, active low: 0 requests quick stop.
    pub const QUICK_STOP_BIT: u16 = 1 << 2;
    /// Bit 3.
    pub const ENABLE_OPERATION_BIT: u16 = 1 << 3;
    /// Bit 7: fault reset on the rising edge.
    pub const FAULT_RESET_BIT: u16 = 1 << 7;
    /// Bit 8: halt.
    pub const HALT_BIT: u16 = 1 << 8;

    pub const SHUTDOWN: Controlword = Command::Shutdown.controlword();
    pub const SWITCH_ON_CMD: Controlword = Command::SwitchOn.controlword();
    pub const ENABLE_OPERATION: Controlword = Command::EnableOperation.controlword();
    pub const DISABLE_VOLTAGE: Controlword = Command::DisableVoltage.controlword();
    pub const QUICK_STOP: Controlword = Command::QuickStop.controlword();
    pub const DISABLE_OPERATION: Controlword = Command::SwitchOn.controlword();
    pub const FAULT_RESET: Controlword = Command::FaultReset.controlword();

    pub const fn raw(self) -> u16 {
        self.0
    }

    /// Decode bits 0-3 and 7. Every value is some command; bit 7 set is always
    /// [`Command::FaultReset`] (whether it is an edge depends on the previous value).
    pub const fn command(self) -> Command {
        let v = self.0;
        if v & Self::FAULT_RESET_BIT != 0 {
            Command::FaultReset
        } else if v & Self::ENABLE_VOLTAGE == 0 {
            Command::DisableVoltage
        } else if v & Self::QUICK_STOP_BIT == 0 {
            Command::QuickStop
        } else if v & Self::SWITCH_ON == 0 {
            Command::Shutdown
        } else if v & Self::ENABLE_OPERATION_BIT == 0 {
            Command::SwitchOn
        } else {
            Command::EnableOperation
        }
    }

    pub const fn fault_reset(self) -> bool {
        self.0 & Self::FAULT_RESET_BIT != 0
    }

    /// Whether bit 7 rises from `previous` to `self`.
    pub const fn is_fault_reset_edge(self, previous: Controlword) -> bool {
        self.fault_reset() && !previous.fault_reset()
    }

    pub const fn halt(self) -> bool {
        self.0 & Self::HALT_BIT != 0
    }

    /// This controlword with the halt bit set or cleared.
    pub const fn with_halt(self, halt: bool) -> Controlword {
        Controlword(if halt {
            self.0 | Self::HALT_BIT
        } else {
            self.0 & !Self::HALT_BIT
        })
    }
}

impl From<Command> for Controlword {
    fn from(c: Command) -> Self {
        c.controlword()
    }
}

impl fmt::Display for Controlword {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:04X} ({:?})", self.0, self.command())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn master_commands_decode_to_themselves() {
        for c in [
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation,
            Command::DisableVoltage,
            Command::QuickStop,
            Command::FaultReset,
        ] {
            assert_eq!(c.controlword().command(), c);
        }
        assert_eq!(Controlword(0x0006).raw(), 0x06);
        assert_eq!(Controlword(0x010F).command(), Command::EnableOperation);
        assert!(Controlword(0x010F).halt());
        assert_eq!(Controlword(0x000E).command(), Command::Shutdown);
        assert_eq!(Controlword(0x000D).command(), Command::DisableVoltage);
        assert_eq!(Controlword(0x000B).command(), Command::QuickStop);
        assert!(Controlword(0x80).is_fault_reset_edge(Controlword(0x00)));
        assert!(!Controlword(0x80).is_fault_reset_edge(Controlword(0x8F)));
    }
}
