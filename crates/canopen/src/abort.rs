//! SDO abort codes (CiA 301, 7.2.4.3.17), shared by the SDO client and server and by the
//! object dictionary, which reports access errors with them.

use core::fmt;

macro_rules! abort_codes {
    ($( $(#[$doc:meta])* $name:ident = $code:literal, $text:literal; )*) => {
        /// An SDO abort code. Codes the standard does not list keep their raw value in
        /// [`AbortCode::Unknown`].
        #[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
        pub enum AbortCode {
            $( $(#[$doc])* $name, )*
            Unknown(u32),
        }

        impl AbortCode {
            pub const fn code(self) -> u32 {
                match self {
                    $( AbortCode::$name => $code, )*
                    AbortCode::Unknown(raw) => raw,
                }
            }
            pub const fn from_code(code: u32) -> AbortCode {
                match code {
                    $( $code => AbortCode::$name, )*
                    raw => AbortCode::Unknown(raw),
                }
            }
            /// The standard's description of the code.
            pub const fn description(self) -> &'static str {
                match self {
                    $( AbortCode::$name => $text, )*
                    AbortCode::Unknown(_) => "unknown abort code",
                }
            }
        }
    };
}

abort_codes! {
    ToggleBit = 0x0503_0000, "toggle bit not alternated";
    Timeout = 0x0504_0000, "SDO protocol timed out";
    InvalidCommand = 0x0504_0001, "client/server command specifier not valid or unknown";
    InvalidBlockSize = 0x0504_0002, "invalid block size (block mode only)";
    InvalidSequence = 0x0504_0003, "invalid sequence number (block mode only)";
    CrcError = 0x0504_0004, "CRC error (block mode only)";
    OutOfMemory = 0x0504_0005, "out of memory";
    UnsupportedAccess = 0x0601_0000, "unsupported access to an object";
    WriteOnly = 0x0601_0001, "attempt to read a write only object";
    ReadOnly = 0x0601_0002, "attempt to write a read only object";
    NoObject = 0x0602_0000, "object does not exist in the object dictionary";
    CannotMap = 0x0604_0041, "object cannot be mapped to the PDO";
    MappingTooLong = 0x0604_0042, "the number and length of the objects to be mapped would exceed PDO length";
    ParameterIncompatible = 0x0604_0043, "general parameter incompatibility reason";
    DeviceIncompatible = 0x0604_0047, "general internal incompatibility in the device";
    HardwareError = 0x0606_0000, "access failed due to a hardware error";
    LengthMismatch = 0x0607_0010, "data type does not match, length of service parameter does not match";
    LengthTooHigh = 0x0607_0012, "data type does not match, length of service parameter too high";
    LengthTooLow = 0x0607_0013, "data type does not match, length of service parameter too low";
    NoSubIndex = 0x0609_0011, "sub-index does not exist";
    ValueRange = 0x0609_0030, "invalid value for parameter (download only)";
    ValueTooHigh = 0x0609_0031, "value of parameter written too high (download only)";
    ValueTooLow = 0x0609_0032, "value of parameter written too low (download only)";
    MaxLessThanMin = 0x0609_0036, "maximum value is less than minimum value";
    ResourceUnavailable = 0x060A_0023, "resource not available: SDO connection";
    General = 0x0800_0000, "general error";
    TransferOrStore = 0x0800_0020, "data cannot be transferred or stored to the application";
    LocalControl = 0x0800_0021, "data cannot be transferred or stored because of local control";
    DeviceState = 0x0800_0022, "data cannot be transferred or stored because of the present device state";
    NoObjectDictionary = 0x0800_0023, "object dictionary dynamic generation fails or no object dictionary is present";
    NoData = 0x0800_0024, "no data available";
}

impl fmt::Display for AbortCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:08X} ({})", self.code(), self.description())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for code in [0x0503_0000, 0x0609_0030, 0x0800_0022, 0x1234_5678] {
            assert_eq!(AbortCode::from_code(code).code(), code);
        }
        assert_eq!(AbortCode::from_code(0x0602_0000), AbortCode::NoObject);
        assert_eq!(
            AbortCode::ReadOnly.to_string(),
            "0x06010002 (attempt to write a read only object)"
        );
    }
}
