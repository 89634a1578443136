//! The emergency (EMCY) message (CiA 301, 7.2.7): COB-ID 0x080 + node ID, eight data bytes.
//!
//! ```text
//! bytes 0-1: emergency error code, little endian (0x0000 = error reset / no error)
//! byte  2:   error register (object 0x1001)
//! bytes 3-7: manufacturer-specific error field
//! ```
//!
//! The standard's texts for the codes and their classes are in [`crate::emcy`].

use core::fmt;

use crate::frame::{CanId, Frame};
use crate::node::{NodeId, cob};

/// Data bytes of an EMCY message.
pub const LEN: usize = 8;

mod field {
    use core::ops::Range;
    pub(super) const CODE: Range<usize> = 0..2;
    pub(super) const REGISTER: usize = 2;
    pub(super) const MANUFACTURER: Range<usize> = 3..8;
}

/// The default EMCY COB-ID of `node` (0x1014 = 0x80 + node).
pub const fn cob_id(node: NodeId) -> CanId {
    CanId::Standard(cob::EMCY_BASE + node.get() as u16)
}

/// The node whose default EMCY COB-ID is `id` (0x081 ..= 0x0FF), if any.
pub const fn node_of(id: CanId) -> Option<NodeId> {
    match id {
        CanId::Standard(raw) if raw > cob::EMCY_BASE && raw <= cob::EMCY_BASE + 127 => {
            NodeId::new((raw - cob::EMCY_BASE) as u8)
        }
        _ => None,
    }
}

enum_with_unknown! {
    /// Emergency error codes (CiA 301, 7.2.7.1 "emergency error codes"; the drive codes from
    /// CiA 402-2, annex "error codes"). Texts: [`ErrorCode::description`](crate::emcy).
    pub enum ErrorCode(u16) {
        /// Error reset or no error: the device has left its error state.
        NoError = 0x0000,
        Generic = 0x1000,
        /// CiA 402: continuous over-current (device output side).
        ContinuousOverCurrent = 0x2310,
        /// CiA 402: DC link over-voltage.
        DcLinkOverVoltage = 0x3210,
        /// CiA 402: excess temperature of the drive.
        DriveTemperature = 0x4310,
        DeviceHardware = 0x5000,
        InternalSoftware = 0x6100,
        /// CiA 402: sensor (feedback) error.
        Sensor = 0x7300,
        CanOverrun = 0x8110,
        CanErrorPassive = 0x8120,
        /// Life guard error or heartbeat error.
        HeartbeatOrGuarding = 0x8130,
        RecoveredFromBusOff = 0x8140,
        CanIdCollision = 0x8150,
        /// PDO not processed due to length error.
        PdoLength = 0x8210,
        PdoLengthExceeded = 0x8220,
        /// DAM MPDO not processed, destination object not available.
        DamMpdoNotProcessed = 0x8230,
        UnexpectedSyncLength = 0x8240,
        RpdoTimeout = 0x8250,
        /// CiA 402: following error.
        FollowingError = 0x8611,
        /// Device specific (manufacturer).
        DeviceSpecific = 0xFF00,
    }
}

impl ErrorCode {
    /// The class byte (the high byte of the code).
    pub const fn class_byte(self) -> u8 {
        (self.raw() >> 8) as u8
    }
}

/// The error register, object 0x1001 (CiA 301, 7.5.2.2): one bit per error class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ErrorRegister(pub u8);

impl ErrorRegister {
    pub const NONE: ErrorRegister = ErrorRegister(0);
    /// Bit 0, generic error; set whenever any other bit is.
    pub const GENERIC: u8 = 1 << 0;
    pub const CURRENT: u8 = 1 << 1;
    pub const VOLTAGE: u8 = 1 << 2;
    pub const TEMPERATURE: u8 = 1 << 3;
    pub const COMMUNICATION: u8 = 1 << 4;
    pub const DEVICE_PROFILE: u8 = 1 << 5;
    pub const MANUFACTURER: u8 = 1 << 7;

    pub const fn contains(self, bits: u8) -> bool {
        self.0 & bits == bits
    }
    pub const fn is_clear(self) -> bool {
        self.0 == 0
    }
}

/// Why a frame is not an EMCY message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    #[error("EMCY messages use COB-IDs 081 to 0FF, this frame has {id}")]
    UnexpectedCobId { id: CanId },
    #[error("an EMCY message is a data frame, this is a remote frame")]
    RemoteFrame,
    #[error("an EMCY message has {expected} data bytes, this frame has {actual}")]
    Length { expected: usize, actual: usize },
}

packet_view! {
    /// A zero-copy view of EMCY data bytes.
    exact LEN, ParseError
}

impl<T: AsRef<[u8]>> Packet<T> {
    pub fn code(&self) -> ErrorCode {
        let b = &self.buffer.as_ref()[field::CODE];
        ErrorCode::from_raw(u16::from_le_bytes([b[0], b[1]]))
    }

    pub fn register(&self) -> ErrorRegister {
        ErrorRegister(self.buffer.as_ref()[field::REGISTER])
    }

    pub fn manufacturer(&self) -> [u8; 5] {
        let mut out = [0u8; 5];
        out.copy_from_slice(&self.buffer.as_ref()[field::MANUFACTURER]);
        out
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> Packet<T> {
    pub fn set_code(&mut self, code: ErrorCode) {
        self.buffer.as_mut()[field::CODE].copy_from_slice(&code.raw().to_le_bytes());
    }

    pub fn set_register(&mut self, register: ErrorRegister) {
        self.buffer.as_mut()[field::REGISTER] = register.0;
    }

    pub fn set_manufacturer(&mut self, data: [u8; 5]) {
        self.buffer.as_mut()[field::MANUFACTURER].copy_from_slice(&data);
    }
}

/// A validated EMCY message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EmcyRepr {
    pub node: NodeId,
    pub code: ErrorCode,
    pub register: ErrorRegister,
    pub manufacturer: [u8; 5],
}

impl EmcyRepr {
    /// Whether this is the "error reset / no error" message (code 0x0000).
    pub const fn is_reset(&self) -> bool {
        self.code.raw() == 0
    }

    /// Parse a frame on a default EMCY COB-ID (0x080 + node).
    pub fn parse(frame: &Frame) -> Result<EmcyRepr, ParseError> {
        let Some(node) = node_of(frame.id()) else {
            return Err(ParseError::UnexpectedCobId { id: frame.id() });
        };
        if frame.is_remote() {
            return Err(ParseError::RemoteFrame);
        }
        let p = Packet::new_checked(frame.data())?;
        Ok(EmcyRepr {
            node,
            code: p.code(),
            register: p.register(),
            manufacturer: p.manufacturer(),
        })
    }

    pub fn emit(&self) -> Frame {
        let mut data = [0u8; LEN];
        let mut p = Packet::new_unchecked(&mut data[..]);
        p.set_code(self.code);
        p.set_register(self.register);
        p.set_manufacturer(self.manufacturer);
        Frame::from_array(cob_id(self.node), data)
    }
}

impl fmt::Display for EmcyRepr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = self.manufacturer;
        write!(
            f,
            "EMCY from node {}: {} register 0x{:02X} data {:02X} {:02X} {:02X} {:02X} {:02X}",
            self.node, self.code, self.register.0, m[0], m[1], m[2], m[3], m[4]
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Node 3 reports DC link over-voltage (0x3210), register voltage|generic, data 01..05.
    const OVERVOLTAGE: [u8; 8] = [0x10, 0x32, 0x05, 0x01, 0x02, 0x03, 0x04, 0x05];

    fn node(id: u8) -> NodeId {
        NodeId::new(id).unwrap()
    }

    #[test]
    fn deconstruct() {
        let p = Packet::new_checked(&OVERVOLTAGE[..]).unwrap();
        assert_eq!(p.code(), ErrorCode::DcLinkOverVoltage);
        assert_eq!(p.register(), ErrorRegister(0x05));
        assert!(
            p.register()
                .contains(ErrorRegister::VOLTAGE | ErrorRegister::GENERIC)
        );
        assert_eq!(p.manufacturer(), [1, 2, 3, 4, 5]);
    }

    #[test]
    fn parse_and_emit_golden_frames() {
        let frame = Frame::from_array(CanId::Standard(0x083), OVERVOLTAGE);
        let repr = EmcyRepr::parse(&frame).unwrap();
        assert_eq!(
            repr,
            EmcyRepr {
                node: node(3),
                code: ErrorCode::DcLinkOverVoltage,
                register: ErrorRegister(0x05),
                manufacturer: [1, 2, 3, 4, 5],
            }
        );
        assert_eq!(repr.emit(), frame);

        let reset = Frame::from_array(CanId::Standard(0x0FF), [0; 8]);
        let repr = EmcyRepr::parse(&reset).unwrap();
        assert!(repr.is_reset());
        assert_eq!(repr.node, node(127));
        assert_eq!(repr.emit(), reset);

        let unknown = Frame::from_array(CanId::Standard(0x081), [0x34, 0x12, 0, 0, 0, 0, 0, 0]);
        assert_eq!(
            EmcyRepr::parse(&unknown).unwrap().code,
            ErrorCode::Unknown(0x1234)
        );
    }

    #[test]
    fn rejects_with_reasons() {
        let sync = Frame::from_array(CanId::Standard(0x080), OVERVOLTAGE);
        assert_eq!(
            EmcyRepr::parse(&sync),
            Err(ParseError::UnexpectedCobId {
                id: CanId::Standard(0x080)
            })
        );
        let short = Frame::from_array(CanId::Standard(0x083), [0x10, 0x32, 0x05]);
        assert_eq!(
            EmcyRepr::parse(&short),
            Err(ParseError::Length {
                expected: 8,
                actual: 3
            })
        );
        assert_eq!(
            EmcyRepr::parse(&Frame::remote(CanId::Standard(0x083), 8)),
            Err(ParseError::RemoteFrame)
        );
    }
}
