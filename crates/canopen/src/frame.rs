//! The CAN frame as the protocol core sees it: classical CAN, up to 8 data bytes.
//!
//! The core has its own frame type so that no SocketCAN (or any other I/O) type reaches the
//! protocol code; the bus shells convert at their edge.

use core::fmt;

/// A CAN identifier: 11-bit standard (CANopen's default) or 29-bit extended.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum CanId {
    Standard(u16),
    Extended(u32),
}

impl CanId {
    /// A standard 11-bit identifier; `None` above 0x7FF.
    pub const fn standard(id: u16) -> Option<CanId> {
        if id <= 0x7FF {
            Some(CanId::Standard(id))
        } else {
            None
        }
    }
    /// A standard identifier built from a value the caller guarantees is at most 0x7FF
    /// (the CANopen predefined connection set: function code + node ID). Masks to 11 bits.
    pub const fn std(id: u16) -> CanId {
        CanId::Standard(id & 0x7FF)
    }
    pub const fn extended(id: u32) -> Option<CanId> {
        if id <= 0x1FFF_FFFF {
            Some(CanId::Extended(id))
        } else {
            None
        }
    }
    /// The raw identifier without flags.
    pub const fn raw(self) -> u32 {
        match self {
            CanId::Standard(id) => id as u32,
            CanId::Extended(id) => id,
        }
    }
    pub const fn is_extended(self) -> bool {
        matches!(self, CanId::Extended(_))
    }
}

impl fmt::Debug for CanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CanId::Standard(id) => write!(f, "{id:03X}"),
            CanId::Extended(id) => write!(f, "{id:08X}"),
        }
    }
}

impl fmt::Display for CanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

/// Which way a frame went, seen from the station that sends or receives it (the gateway,
/// the host that writes a candump log).
///
/// The one direction type of the workspace: the harnesses' traces, the run log's
/// `/can/frames` (`dir`: `"tx"`, `"rx"`) and candump's `-x` marks (` T`, ` R`) all use it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Sent by the station (handed to its socket).
    Tx,
    /// Received by the station from the bus.
    Rx,
}

/// A classical CAN data or remote frame.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: CanId,
    len: u8,
    rtr: bool,
    data: [u8; 8],
}

/// Why a frame could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("CAN frame data is {len} bytes; classical CAN carries at most 8")]
    TooLong { len: usize },
}

impl Frame {
    /// A data frame; `data` longer than 8 bytes is an error.
    pub fn new(id: CanId, data: &[u8]) -> Result<Frame, FrameError> {
        if data.len() > 8 {
            return Err(FrameError::TooLong { len: data.len() });
        }
        let mut buf = [0u8; 8];
        buf[..data.len()].copy_from_slice(data);
        Ok(Frame {
            id,
            len: data.len() as u8,
            rtr: false,
            data: buf,
        })
    }

    /// A data frame from a fixed-size array (length checked at compile time).
    pub const fn from_array<const N: usize>(id: CanId, data: [u8; N]) -> Frame {
        assert!(N <= 8, "classical CAN carries at most 8 data bytes");
        let mut buf = [0u8; 8];
        let mut i = 0;
        while i < N {
            buf[i] = data[i];
            i += 1;
        }
        Frame {
            id,
            len: N as u8,
            rtr: false,
            data: buf,
        }
    }

    /// A remote-transmission-request frame with the given DLC.
    pub const fn remote(id: CanId, dlc: u8) -> Frame {
        let len = if dlc > 8 { 8 } else { dlc };
        Frame {
            id,
            len,
            rtr: true,
            data: [0; 8],
        }
    }

    pub const fn id(&self) -> CanId {
        self.id
    }
    /// The data bytes (empty for a remote frame).
    pub fn data(&self) -> &[u8] {
        if self.rtr {
            &[]
        } else {
            &self.data[..self.len as usize]
        }
    }
    /// Data length code (for a remote frame, the requested length).
    pub const fn dlc(&self) -> u8 {
        self.len
    }
    pub const fn is_remote(&self) -> bool {
        self.rtr
    }
    /// The eight-byte payload buffer, zero-padded past `dlc`.
    pub const fn padded(&self) -> [u8; 8] {
        self.data
    }

    /// Bits this frame occupies on the wire with worst-case bit stuffing and the interframe
    /// space, as the Linux kernel's `can_frame_bits()` counts them (standard ID: 55 + 10*n
    /// bits for n data bytes; extended ID: 80 + 10*n... see [`frame_bits`]).
    pub fn wire_bits(&self) -> u32 {
        frame_bits(self.id.is_extended(), if self.rtr { 0 } else { self.len })
    }
}

/// Worst-case bits on the wire for a classical CAN frame, interframe space included.
///
/// Matches the kernel's `can_frame_bits(is_fd=false, is_eff, bitstuffing=true, ...)`:
/// standard ID with n data bytes: 55 + 10 n (0 -> 55, 1 -> 65, 4 -> 95, 8 -> 135).
pub const fn frame_bits(extended: bool, data_len: u8) -> u32 {
    // Header (SOF .. DLC) + data + CRC, the stuffable part, worst case one stuff bit per 4.
    let header = if extended { 39 } else { 19 };
    let stuffable = header + 8 * data_len as u32 + 15;
    let stuffed = stuffable + (stuffable - 1) / 4;
    // CRC delimiter, ACK slot, ACK delimiter, EOF (7), intermission (3).
    stuffed + 1 + 1 + 1 + 7 + 3
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}#", self.id)?;
        if self.rtr {
            write!(f, "R{}", self.len)
        } else {
            for b in self.data() {
                write!(f, "{b:02X}")?;
            }
            Ok(())
        }
    }
}

impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_bits_match_the_kernel_table() {
        // Figures from the kernel's can_frame_bits() (see shared notes): 0/1/4/6/8 bytes.
        assert_eq!(frame_bits(false, 0), 55);
        assert_eq!(frame_bits(false, 1), 65);
        assert_eq!(frame_bits(false, 4), 95);
        assert_eq!(frame_bits(false, 6), 115);
        assert_eq!(frame_bits(false, 8), 135);
    }

    #[test]
    fn frame_roundtrip_and_limits() {
        let f = Frame::new(CanId::std(0x181), &[1, 2, 3]).unwrap();
        assert_eq!(f.data(), &[1, 2, 3]);
        assert_eq!(format!("{f}"), "181#010203");
        assert_eq!(
            Frame::new(CanId::std(1), &[0; 9]),
            Err(FrameError::TooLong { len: 9 })
        );
        assert_eq!(CanId::standard(0x800), None);
        assert_eq!(format!("{}", Frame::remote(CanId::std(0x701), 1)), "701#R1");
    }
}
