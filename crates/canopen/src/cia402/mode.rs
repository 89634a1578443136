//! Modes of operation (CiA 402-2, objects 0x6060 modes of operation and 0x6061 modes of
//! operation display, INT8) and the supported drive modes bit field (object 0x6502).

use core::fmt;

use crate::abort::AbortCode;
use crate::wire::enum_with_unknown;

enum_with_unknown! {
    /// A mode of operation; 0 ("no mode") and the negative manufacturer modes are `Unknown`.
    pub enum Mode(i8) {
        ProfilePosition = 1,
        /// Velocity mode (vl), the frequency-converter mode.
        Velocity = 2,
        ProfileVelocity = 3,
        ProfileTorque = 4,
        Homing = 6,
        InterpolatedPosition = 7,
        CyclicSynchronousPosition = 8,
        CyclicSynchronousVelocity = 9,
        CyclicSynchronousTorque = 10,
    }
}

impl Mode {
    /// The cyclic synchronous modes (CSP, CSV, CST): the target is taken at each SYNC and
    /// statusword bit 12 reports whether the drive follows it.
    pub const fn is_cyclic(self) -> bool {
        matches!(
            self,
            Mode::CyclicSynchronousPosition
                | Mode::CyclicSynchronousVelocity
                | Mode::CyclicSynchronousTorque
        )
    }

    /// The bit of this mode in 0x6502.
    pub const fn supported_bit(self) -> Option<u32> {
        let bit = match self {
            Mode::ProfilePosition => 0,
            Mode::Velocity => 1,
            Mode::ProfileVelocity => 2,
            Mode::ProfileTorque => 3,
            Mode::Homing => 5,
            Mode::InterpolatedPosition => 6,
            Mode::CyclicSynchronousPosition => 7,
            Mode::CyclicSynchronousVelocity => 8,
            Mode::CyclicSynchronousTorque => 9,
            Mode::Unknown(_) => return None,
        };
        Some(1 << bit)
    }

    /// The usual abbreviation ("CSV").
    pub const fn abbreviation(self) -> &'static str {
        match self {
            Mode::ProfilePosition => "PP",
            Mode::Velocity => "VL",
            Mode::ProfileVelocity => "PV",
            Mode::ProfileTorque => "PT",
            Mode::Homing => "HM",
            Mode::InterpolatedPosition => "IP",
            Mode::CyclicSynchronousPosition => "CSP",
            Mode::CyclicSynchronousVelocity => "CSV",
            Mode::CyclicSynchronousTorque => "CST",
            Mode::Unknown(_) => "?",
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Mode::Unknown(raw) => write!(f, "mode {raw}"),
            m => write!(f, "{} ({})", m.abbreviation(), m.raw()),
        }
    }
}

/// Supported drive modes, object 0x6502 (UNSIGNED32 bit field).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct SupportedModes(pub u32);

impl SupportedModes {
    /// The modes of a drive built for this project (and the virtual drives): CSP, CSV, CST,
    /// PV, PT.
    pub const HILGATE: SupportedModes = SupportedModes::of(&[
        Mode::CyclicSynchronousPosition,
        Mode::CyclicSynchronousVelocity,
        Mode::CyclicSynchronousTorque,
        Mode::ProfileVelocity,
        Mode::ProfileTorque,
    ]);

    pub const fn of(modes: &[Mode]) -> SupportedModes {
        let mut bits = 0;
        let mut i = 0;
        while i < modes.len() {
            if let Some(bit) = modes[i].supported_bit() {
                bits |= bit;
            }
            i += 1;
        }
        SupportedModes(bits)
    }

    pub const fn contains(self, mode: Mode) -> bool {
        match mode.supported_bit() {
            Some(bit) => self.0 & bit != 0,
            None => false,
        }
    }
}

/// Why a mode request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ModeError {
    #[error("{mode} is not a supported mode of operation (0x6502)")]
    Unsupported { mode: Mode },
}

impl ModeError {
    /// The SDO abort for a refused 0x6060 write: invalid value for parameter (0x06090030).
    pub const fn abort_code(self) -> AbortCode {
        AbortCode::ValueRange
    }
}
