//! SDO frames (CiA 301, 7.2.4.3): every command of the expedited, segmented and block
//! protocols as typed representations.
//!
//! Two levels, after smoltcp's `wire` modules:
//!
//! - [`Packet`] is a zero-copy view over the eight data bytes of an SDO frame, with getters for
//!   the command byte and the multiplexer (index, sub-index);
//! - the `Repr`s are the validated forms, each with `parse(&Frame)` / `parse_bytes(&[u8])` and
//!   `emit(node) -> Frame` (predefined connection set) / `emit_with_cob_id(CanId) -> Frame` /
//!   `to_bytes() -> [u8; 8]`:
//!   - [`ClientRepr`]: what an SDO client sends (COB-ID 0x600 + node, "request" in CiA 301),
//!   - [`ServerRepr`]: what an SDO server sends (COB-ID 0x580 + node),
//!   - [`BlockSegment`]: a segment of a block-transfer sub-block. Its first byte carries no
//!     command specifier (bit 7 "last", bits 6..0 the sequence number), so only the protocol
//!     state tells a segment from a command; the state machines parse it separately. The one
//!     exception is the abort command (0x80), which can never be a valid segment (sequence
//!     number 0) and is checked for first: see [`is_abort`].
//!
//! Every SDO frame has DLC 8 (CiA 301 7.2.4.3); reserved bytes are emitted as zero and ignored
//! on parse. Multi-byte fields are little-endian.
//!
//! Parse errors ([`SdoWireError`]) name the abort code a state machine answers them with
//! ([`SdoWireError::abort_code`]).

use crate::abort::AbortCode;
use crate::frame::{CanId, Frame};
use crate::node::{NodeId, cob};

/// Data length of every SDO frame.
pub const FRAME_LEN: usize = 8;
/// Data bytes in one segment (segmented and block transfers).
pub const SEGMENT_LEN: usize = 7;
/// Largest block size (segments per sub-block) of a block transfer.
pub const MAX_BLOCK_SIZE: u8 = 127;
/// The command byte of an abort transfer frame (both directions).
pub const ABORT_COMMAND: u8 = 0x80;

/// Byte ranges of the SDO frame fields.
mod field {
    use core::ops::Range;

    pub(super) const COMMAND: usize = 0;
    pub(super) const INDEX: Range<usize> = 1..3;
    pub(super) const SUB: usize = 3;
    pub(super) const DATA: Range<usize> = 4..8;
    pub(super) const SEGMENT: Range<usize> = 1..8;
    /// Block download / upload acknowledge: last sequence number received in order.
    pub(super) const ACKSEQ: usize = 1;
    /// Block download / upload acknowledge: block size for the next sub-block.
    pub(super) const ACK_BLKSIZE: usize = 2;
    /// Block initiate: block size (server response for download, client request for upload).
    pub(super) const INIT_BLKSIZE: usize = 4;
    /// Block upload initiate: protocol switch threshold.
    pub(super) const PST: usize = 5;
    /// Block end: CRC.
    pub(super) const CRC: Range<usize> = 1..3;
}

/// Why bytes are not a valid SDO frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SdoWireError {
    /// SDO frames carry exactly 8 data bytes. State machines ignore such frames.
    #[error("SDO frame has {len} data bytes; CiA 301 SDO frames have 8")]
    Length { len: usize },
    /// A remote frame on an SDO COB-ID. State machines ignore such frames.
    #[error("remote frame on an SDO COB-ID")]
    Remote,
    /// Command specifier (or block sub-command) not defined for this direction.
    #[error("SDO command byte 0x{command:02X} is not valid or unknown")]
    UnknownCommand { command: u8 },
    /// Block size outside 1..=127.
    #[error("invalid SDO block size {blksize} (valid: 1..=127)")]
    InvalidBlockSize { blksize: u8 },
    /// Sequence number 0 in a block segment, or an acknowledged sequence number above 127.
    #[error("invalid SDO block sequence number {seqno}")]
    InvalidSequence { seqno: u8 },
}

impl SdoWireError {
    /// The abort code a state machine answers this error with; `None` for frames it ignores.
    pub const fn abort_code(self) -> Option<AbortCode> {
        match self {
            SdoWireError::Length { .. } | SdoWireError::Remote => None,
            SdoWireError::UnknownCommand { .. } => Some(AbortCode::InvalidCommand),
            SdoWireError::InvalidBlockSize { .. } => Some(AbortCode::InvalidBlockSize),
            SdoWireError::InvalidSequence { .. } => Some(AbortCode::InvalidSequence),
        }
    }
}

/// The data bytes of an SDO frame, checked for length and kind (data frame, DLC 8).
pub fn frame_bytes(frame: &Frame) -> Result<&[u8; FRAME_LEN], SdoWireError> {
    if frame.is_remote() {
        return Err(SdoWireError::Remote);
    }
    frame.data().try_into().map_err(|_| SdoWireError::Length {
        len: frame.data().len(),
    })
}

/// Whether `data` is an abort transfer frame (command byte 0x80). Checked before parsing a
/// block segment, since 0x80 is never a valid segment (sequence number 0).
pub fn is_abort(data: &[u8]) -> bool {
    data.len() == FRAME_LEN && data[field::COMMAND] == ABORT_COMMAND
}

enum_with_unknown! {
    /// Client command specifier (ccs): bits 7..5 of a frame sent by the client, shifted down.
    pub enum ClientSpecifier(u8) {
        DownloadSegment = 0,
        InitiateDownload = 1,
        InitiateUpload = 2,
        UploadSegment = 3,
        Abort = 4,
        BlockUpload = 5,
        BlockDownload = 6,
    }
}

enum_with_unknown! {
    /// Server command specifier (scs): bits 7..5 of a frame sent by the server, shifted down.
    pub enum ServerSpecifier(u8) {
        UploadSegment = 0,
        DownloadSegment = 1,
        InitiateUpload = 2,
        InitiateDownload = 3,
        Abort = 4,
        BlockDownload = 5,
        BlockUpload = 6,
    }
}

packet_view! {
    /// A zero-copy view over the data bytes of an SDO frame.
    |len| if len == FRAME_LEN {
        Ok(())
    } else {
        Err(SdoWireError::Length { len })
    },
    SdoWireError
}

impl<T: AsRef<[u8]>> Packet<T> {
    /// Byte 0: the command byte.
    pub fn command(&self) -> u8 {
        self.buffer.as_ref()[field::COMMAND]
    }

    /// Bits 7..5 of the command byte read as a client command specifier.
    pub fn client_specifier(&self) -> ClientSpecifier {
        ClientSpecifier::from_raw(self.command() >> 5)
    }

    /// Bits 7..5 of the command byte read as a server command specifier.
    pub fn server_specifier(&self) -> ServerSpecifier {
        ServerSpecifier::from_raw(self.command() >> 5)
    }

    /// Bytes 1..3: the object index (little-endian), in frames that carry the multiplexer.
    pub fn index(&self) -> u16 {
        let b = &self.buffer.as_ref()[field::INDEX];
        u16::from_le_bytes([b[0], b[1]])
    }

    /// Byte 3: the sub-index, in frames that carry the multiplexer.
    pub fn sub_index(&self) -> u8 {
        self.buffer.as_ref()[field::SUB]
    }

    /// Bytes 4..8: expedited data, size, or abort code.
    pub fn data(&self) -> [u8; 4] {
        let b = &self.buffer.as_ref()[field::DATA];
        [b[0], b[1], b[2], b[3]]
    }

    /// Bytes 4..8 as a little-endian `u32` (size indicated, abort code).
    pub fn data_u32(&self) -> u32 {
        u32::from_le_bytes(self.data())
    }

    /// Bytes 1..8: segment data.
    pub fn segment(&self) -> [u8; SEGMENT_LEN] {
        let mut out = [0; SEGMENT_LEN];
        out.copy_from_slice(&self.buffer.as_ref()[field::SEGMENT]);
        out
    }

    fn byte(&self, i: usize) -> u8 {
        self.buffer.as_ref()[i]
    }

    fn crc(&self) -> u16 {
        let b = &self.buffer.as_ref()[field::CRC];
        u16::from_le_bytes([b[0], b[1]])
    }
}

/// Bit masks of the command byte.
mod bits {
    /// Toggle bit of segment frames.
    pub(super) const TOGGLE: u8 = 0x10;
    /// Expedited transfer (initiate).
    pub(super) const EXPEDITED: u8 = 0x02;
    /// Size indicated (initiate, block initiate).
    pub(super) const SIZE: u8 = 0x01;
    /// Size indicated in block download initiate / block upload initiate response.
    pub(super) const BLOCK_SIZE_IND: u8 = 0x02;
    /// CRC supported (block initiate).
    pub(super) const CRC: u8 = 0x04;
    /// "No more segments" (segment frames).
    pub(super) const LAST: u8 = 0x01;
    /// "Last segment" of a block segment.
    pub(super) const BLOCK_LAST: u8 = 0x80;
}

/// How the value travels, as announced by an initiate download request or an initiate upload
/// response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InitiateData {
    /// `e = 1`: the value is in this frame. `len` is `Some(1..=4)` when the size is indicated
    /// (`s = 1`, `n = 4 - len`), `None` when it is not (`s = 0`: all four bytes are sent and
    /// the receiver decides how many it needs).
    Expedited { data: [u8; 4], len: Option<u8> },
    /// `e = 0`: the value follows in segments; `size` (in bytes) when indicated (`s = 1`).
    Segmented { size: Option<u32> },
}

impl InitiateData {
    /// Expedited with the size indicated; `None` unless `value` is 1 to 4 bytes.
    pub fn expedited(value: &[u8]) -> Option<InitiateData> {
        if value.is_empty() || value.len() > 4 {
            return None;
        }
        let mut data = [0; 4];
        data[..value.len()].copy_from_slice(value);
        Some(InitiateData::Expedited {
            data,
            len: Some(value.len() as u8),
        })
    }

    /// The value bytes of an expedited transfer (all four when the size is not indicated).
    pub fn expedited_value(&self) -> Option<&[u8]> {
        match self {
            InitiateData::Expedited { data, len } => {
                Some(&data[..len.map_or(4, |l| l.clamp(1, 4) as usize)])
            }
            InitiateData::Segmented { .. } => None,
        }
    }

    fn parse(command: u8, data: [u8; 4]) -> InitiateData {
        let size = command & bits::SIZE != 0;
        if command & bits::EXPEDITED != 0 {
            let n = (command >> 2) & 0x03;
            InitiateData::Expedited {
                data,
                len: size.then_some(4 - n),
            }
        } else {
            InitiateData::Segmented {
                size: size.then_some(u32::from_le_bytes(data)),
            }
        }
    }

    /// The low five bits of the command byte, and bytes 4..8.
    fn emit(&self) -> (u8, [u8; 4]) {
        match *self {
            InitiateData::Expedited {
                data,
                len: Some(len),
            } => {
                let n = 4 - len.clamp(1, 4);
                ((n << 2) | bits::EXPEDITED | bits::SIZE, data)
            }
            InitiateData::Expedited { data, len: None } => (bits::EXPEDITED, data),
            InitiateData::Segmented { size: Some(size) } => (bits::SIZE, size.to_le_bytes()),
            InitiateData::Segmented { size: None } => (0, [0; 4]),
        }
    }
}

/// A segment of a segmented transfer: a download segment request or an upload segment response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Segment {
    /// Toggle bit `t`: 0 in the first segment, alternating after.
    pub toggle: bool,
    /// Segment data; only the first `len` bytes are meaningful.
    pub bytes: [u8; SEGMENT_LEN],
    /// Data bytes in this segment, 0..=7 (`n = 7 - len` on the wire).
    pub len: u8,
    /// `c = 1`: no more segments.
    pub last: bool,
}

impl Segment {
    /// A segment carrying `chunk` (at most 7 bytes; longer is cut).
    pub fn new(toggle: bool, chunk: &[u8], last: bool) -> Segment {
        let len = chunk.len().min(SEGMENT_LEN);
        let mut bytes = [0; SEGMENT_LEN];
        bytes[..len].copy_from_slice(&chunk[..len]);
        Segment {
            toggle,
            bytes,
            len: len as u8,
            last,
        }
    }

    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.bytes[..(self.len as usize).min(SEGMENT_LEN)]
    }

    fn parse<T: AsRef<[u8]>>(p: &Packet<T>) -> Segment {
        let c = p.command();
        let n = (c >> 1) & 0x07;
        Segment {
            toggle: c & bits::TOGGLE != 0,
            bytes: p.segment(),
            len: SEGMENT_LEN as u8 - n,
            last: c & bits::LAST != 0,
        }
    }

    fn emit(&self, specifier: u8) -> [u8; FRAME_LEN] {
        let n = SEGMENT_LEN as u8 - self.len.min(SEGMENT_LEN as u8);
        let mut out = [0; FRAME_LEN];
        out[0] = (specifier << 5)
            | if self.toggle { bits::TOGGLE } else { 0 }
            | (n << 1)
            | if self.last { bits::LAST } else { 0 };
        out[field::SEGMENT].copy_from_slice(&self.bytes);
        // Bytes past `len` are not data; send them as zero.
        for b in &mut out[1 + (SEGMENT_LEN - n as usize)..] {
            *b = 0;
        }
        out
    }
}

/// Abort transfer (both directions): `0x80`, index (LE), sub-index, abort code (LE `u32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Abort {
    pub index: u16,
    pub sub: u8,
    pub code: AbortCode,
}

impl Abort {
    fn parse<T: AsRef<[u8]>>(p: &Packet<T>) -> Abort {
        Abort {
            index: p.index(),
            sub: p.sub_index(),
            code: AbortCode::from_code(p.data_u32()),
        }
    }

    fn emit(&self) -> [u8; FRAME_LEN] {
        mux_frame(
            ABORT_COMMAND,
            self.index,
            self.sub,
            self.code.code().to_le_bytes(),
        )
    }
}

/// A frame sent by an SDO client (to COB-ID 0x600 + node).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ClientRepr {
    /// Initiate SDO download (ccs 1): expedited, or the start of a segmented download.
    InitiateDownload {
        index: u16,
        sub: u8,
        data: InitiateData,
    },
    /// Download SDO segment (ccs 0).
    DownloadSegment(Segment),
    /// Initiate SDO upload (ccs 2).
    InitiateUpload { index: u16, sub: u8 },
    /// Upload SDO segment request (ccs 3) with toggle bit.
    UploadSegment { toggle: bool },
    /// Initiate block download (ccs 6, cs 0): `crc` = client supports CRC (`cc`), `size` when
    /// indicated.
    BlockDownloadInitiate {
        index: u16,
        sub: u8,
        crc: bool,
        size: Option<u32>,
    },
    /// End block download (ccs 6, cs 1): `unused` bytes (`n`, 0..=7) in the last segment, and the
    /// CRC (0 when CRC is not used).
    BlockDownloadEnd { unused: u8, crc: u16 },
    /// Initiate block upload (ccs 5, cs 0): `crc` = client supports CRC, `blksize` 1..=127,
    /// protocol switch threshold `pst` (0: no switch).
    BlockUploadInitiate {
        index: u16,
        sub: u8,
        crc: bool,
        blksize: u8,
        pst: u8,
    },
    /// Start block upload (ccs 5, cs 3).
    BlockUploadStart,
    /// Block upload acknowledge (ccs 5, cs 2): last sequence number received in order
    /// (`ackseq`, 0..=127) and the block size of the next sub-block (`blksize`, 1..=127).
    BlockUploadAck { ackseq: u8, blksize: u8 },
    /// End block upload response (ccs 5, cs 1).
    BlockUploadEnd,
    /// Abort SDO transfer (ccs 4).
    Abort(Abort),
}

/// A frame sent by an SDO server (to COB-ID 0x580 + node).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ServerRepr {
    /// Upload SDO segment (scs 0).
    UploadSegment(Segment),
    /// Download SDO segment response (scs 1) with toggle bit.
    DownloadSegment { toggle: bool },
    /// Initiate SDO upload response (scs 2): expedited value, or the start of a segmented
    /// upload.
    InitiateUpload {
        index: u16,
        sub: u8,
        data: InitiateData,
    },
    /// Initiate SDO download response (scs 3).
    InitiateDownload { index: u16, sub: u8 },
    /// Initiate block download response (scs 5, ss 0): `crc` = server supports CRC (`sc`),
    /// `blksize` 1..=127.
    BlockDownloadInitiate {
        index: u16,
        sub: u8,
        crc: bool,
        blksize: u8,
    },
    /// Block download acknowledge (scs 5, ss 2): `ackseq` 0..=127, next `blksize` 1..=127.
    BlockDownloadAck { ackseq: u8, blksize: u8 },
    /// End block download response (scs 5, ss 1).
    BlockDownloadEnd,
    /// Initiate block upload response (scs 6, ss 0): `crc` = server supports CRC, `size` when
    /// indicated.
    BlockUploadInitiate {
        index: u16,
        sub: u8,
        crc: bool,
        size: Option<u32>,
    },
    /// End block upload request (scs 6, ss 1): `unused` bytes (`n`) in the last segment, CRC.
    BlockUploadEnd { unused: u8, crc: u16 },
    /// Abort SDO transfer (scs 4).
    Abort(Abort),
}

fn mux_frame(command: u8, index: u16, sub: u8, data: [u8; 4]) -> [u8; FRAME_LEN] {
    let i = index.to_le_bytes();
    [command, i[0], i[1], sub, data[0], data[1], data[2], data[3]]
}

fn check_blksize(blksize: u8) -> Result<u8, SdoWireError> {
    if (1..=MAX_BLOCK_SIZE).contains(&blksize) {
        Ok(blksize)
    } else {
        Err(SdoWireError::InvalidBlockSize { blksize })
    }
}

fn check_ackseq(ackseq: u8) -> Result<u8, SdoWireError> {
    if ackseq <= MAX_BLOCK_SIZE {
        Ok(ackseq)
    } else {
        Err(SdoWireError::InvalidSequence { seqno: ackseq })
    }
}

fn ack_frame(command: u8, ackseq: u8, blksize: u8) -> [u8; FRAME_LEN] {
    [command, ackseq, blksize, 0, 0, 0, 0, 0]
}

fn end_frame(command: u8, unused: u8, crc: u16) -> [u8; FRAME_LEN] {
    let c = crc.to_le_bytes();
    [command | ((unused & 0x07) << 2), c[0], c[1], 0, 0, 0, 0, 0]
}

fn flag(on: bool, bit: u8) -> u8 {
    if on { bit } else { 0 }
}

impl ClientRepr {
    /// Parse the eight data bytes of a frame sent by a client.
    pub fn parse_bytes(data: &[u8]) -> Result<ClientRepr, SdoWireError> {
        let p = Packet::new_checked(data)?;
        let c = p.command();
        let unknown = SdoWireError::UnknownCommand { command: c };
        Ok(match p.client_specifier() {
            ClientSpecifier::DownloadSegment => ClientRepr::DownloadSegment(Segment::parse(&p)),
            ClientSpecifier::InitiateDownload => ClientRepr::InitiateDownload {
                index: p.index(),
                sub: p.sub_index(),
                data: InitiateData::parse(c, p.data()),
            },
            ClientSpecifier::InitiateUpload => ClientRepr::InitiateUpload {
                index: p.index(),
                sub: p.sub_index(),
            },
            ClientSpecifier::UploadSegment => ClientRepr::UploadSegment {
                toggle: c & bits::TOGGLE != 0,
            },
            ClientSpecifier::Abort => ClientRepr::Abort(Abort::parse(&p)),
            ClientSpecifier::BlockUpload => match c & 0x03 {
                0 => ClientRepr::BlockUploadInitiate {
                    index: p.index(),
                    sub: p.sub_index(),
                    crc: c & bits::CRC != 0,
                    blksize: check_blksize(p.byte(field::INIT_BLKSIZE))?,
                    pst: p.byte(field::PST),
                },
                1 => ClientRepr::BlockUploadEnd,
                2 => ClientRepr::BlockUploadAck {
                    ackseq: check_ackseq(p.byte(field::ACKSEQ))?,
                    blksize: check_blksize(p.byte(field::ACK_BLKSIZE))?,
                },
                _ => ClientRepr::BlockUploadStart,
            },
            ClientSpecifier::BlockDownload => {
                if c & 0x01 == 0 {
                    ClientRepr::BlockDownloadInitiate {
                        index: p.index(),
                        sub: p.sub_index(),
                        crc: c & bits::CRC != 0,
                        size: (c & bits::BLOCK_SIZE_IND != 0).then_some(p.data_u32()),
                    }
                } else {
                    ClientRepr::BlockDownloadEnd {
                        unused: (c >> 2) & 0x07,
                        crc: p.crc(),
                    }
                }
            }
            ClientSpecifier::Unknown(_) => return Err(unknown),
        })
    }

    /// Parse a frame sent by a client (data frame, DLC 8).
    pub fn parse(frame: &Frame) -> Result<ClientRepr, SdoWireError> {
        ClientRepr::parse_bytes(frame_bytes(frame)?)
    }

    /// The eight data bytes of this command. Out-of-range fields are clamped (segment and
    /// expedited lengths) or masked to their bit width.
    pub fn to_bytes(&self) -> [u8; FRAME_LEN] {
        match *self {
            ClientRepr::InitiateDownload { index, sub, data } => {
                let (low, d) = data.emit();
                mux_frame(0x20 | low, index, sub, d)
            }
            ClientRepr::DownloadSegment(seg) => seg.emit(0),
            ClientRepr::InitiateUpload { index, sub } => mux_frame(0x40, index, sub, [0; 4]),
            ClientRepr::UploadSegment { toggle } => {
                [0x60 | flag(toggle, bits::TOGGLE), 0, 0, 0, 0, 0, 0, 0]
            }
            ClientRepr::BlockDownloadInitiate {
                index,
                sub,
                crc,
                size,
            } => mux_frame(
                0xC0 | flag(crc, bits::CRC) | flag(size.is_some(), bits::BLOCK_SIZE_IND),
                index,
                sub,
                size.unwrap_or(0).to_le_bytes(),
            ),
            ClientRepr::BlockDownloadEnd { unused, crc } => end_frame(0xC1, unused, crc),
            ClientRepr::BlockUploadInitiate {
                index,
                sub,
                crc,
                blksize,
                pst,
            } => mux_frame(
                0xA0 | flag(crc, bits::CRC),
                index,
                sub,
                [blksize, pst, 0, 0],
            ),
            ClientRepr::BlockUploadStart => [0xA3, 0, 0, 0, 0, 0, 0, 0],
            ClientRepr::BlockUploadAck { ackseq, blksize } => ack_frame(0xA2, ackseq, blksize),
            ClientRepr::BlockUploadEnd => [0xA1, 0, 0, 0, 0, 0, 0, 0],
            ClientRepr::Abort(abort) => abort.emit(),
        }
    }

    /// This command as a frame to the server of `node`: COB-ID 0x600 + node (predefined
    /// connection set).
    pub fn emit(&self, node: NodeId) -> Frame {
        self.emit_with_cob_id(CanId::std(cob::SDO_RX_BASE + node.get() as u16))
    }

    /// This command as a frame with identifier `cob_id` (a configured SDO channel).
    pub fn emit_with_cob_id(&self, cob_id: CanId) -> Frame {
        Frame::from_array(cob_id, self.to_bytes())
    }
}

impl ServerRepr {
    /// Parse the eight data bytes of a frame sent by a server.
    pub fn parse_bytes(data: &[u8]) -> Result<ServerRepr, SdoWireError> {
        let p = Packet::new_checked(data)?;
        let c = p.command();
        let unknown = SdoWireError::UnknownCommand { command: c };
        Ok(match p.server_specifier() {
            ServerSpecifier::UploadSegment => ServerRepr::UploadSegment(Segment::parse(&p)),
            ServerSpecifier::DownloadSegment => ServerRepr::DownloadSegment {
                toggle: c & bits::TOGGLE != 0,
            },
            ServerSpecifier::InitiateUpload => ServerRepr::InitiateUpload {
                index: p.index(),
                sub: p.sub_index(),
                data: InitiateData::parse(c, p.data()),
            },
            ServerSpecifier::InitiateDownload => ServerRepr::InitiateDownload {
                index: p.index(),
                sub: p.sub_index(),
            },
            ServerSpecifier::Abort => ServerRepr::Abort(Abort::parse(&p)),
            ServerSpecifier::BlockDownload => match c & 0x03 {
                0 => ServerRepr::BlockDownloadInitiate {
                    index: p.index(),
                    sub: p.sub_index(),
                    crc: c & bits::CRC != 0,
                    blksize: check_blksize(p.byte(field::INIT_BLKSIZE))?,
                },
                1 => ServerRepr::BlockDownloadEnd,
                2 => ServerRepr::BlockDownloadAck {
                    ackseq: check_ackseq(p.byte(field::ACKSEQ))?,
                    blksize: check_blksize(p.byte(field::ACK_BLKSIZE))?,
                },
                _ => return Err(unknown),
            },
            ServerSpecifier::BlockUpload => {
                if c & 0x01 == 0 {
                    ServerRepr::BlockUploadInitiate {
                        index: p.index(),
                        sub: p.sub_index(),
                        crc: c & bits::CRC != 0,
                        size: (c & bits::BLOCK_SIZE_IND != 0).then_some(p.data_u32()),
                    }
                } else {
                    ServerRepr::BlockUploadEnd {
                        unused: (c >> 2) & 0x07,
                        crc: p.crc(),
                    }
                }
            }
            ServerSpecifier::Unknown(_) => return Err(unknown),
        })
    }

    /// Parse a frame sent by a server (data frame, DLC 8).
    pub fn parse(frame: &Frame) -> Result<ServerRepr, SdoWireError> {
        ServerRepr::parse_bytes(frame_bytes(frame)?)
    }

    /// The eight data bytes of this command (fields clamped or masked as in
    /// [`ClientRepr::to_bytes`]).
    pub fn to_bytes(&self) -> [u8; FRAME_LEN] {
        match *self {
            ServerRepr::UploadSegment(seg) => seg.emit(0),
            ServerRepr::DownloadSegment { toggle } => {
                [0x20 | flag(toggle, bits::TOGGLE), 0, 0, 0, 0, 0, 0, 0]
            }
            ServerRepr::InitiateUpload { index, sub, data } => {
                let (low, d) = data.emit();
                mux_frame(0x40 | low, index, sub, d)
            }
            ServerRepr::InitiateDownload { index, sub } => mux_frame(0x60, index, sub, [0; 4]),
            ServerRepr::BlockDownloadInitiate {
                index,
                sub,
                crc,
                blksize,
            } => mux_frame(0xA0 | flag(crc, bits::CRC), index, sub, [blksize, 0, 0, 0]),
            ServerRepr::BlockDownloadAck { ackseq, blksize } => ack_frame(0xA2, ackseq, blksize),
            ServerRepr::BlockDownloadEnd => [0xA1, 0, 0, 0, 0, 0, 0, 0],
            ServerRepr::BlockUploadInitiate {
                index,
                sub,
                crc,
                size,
            } => mux_frame(
                0xC0 | flag(crc, bits::CRC) | flag(size.is_some(), bits::BLOCK_SIZE_IND),
                index,
                sub,
                size.unwrap_or(0).to_le_bytes(),
            ),
            ServerRepr::BlockUploadEnd { unused, crc } => end_frame(0xC1, unused, crc),
            ServerRepr::Abort(abort) => abort.emit(),
        }
    }

    /// This command as a frame from the server of `node`: COB-ID 0x580 + node (predefined
    /// connection set).
    pub fn emit(&self, node: NodeId) -> Frame {
        self.emit_with_cob_id(CanId::std(cob::SDO_TX_BASE + node.get() as u16))
    }

    /// This command as a frame with identifier `cob_id` (a configured SDO channel).
    pub fn emit_with_cob_id(&self, cob_id: CanId) -> Frame {
        Frame::from_array(cob_id, self.to_bytes())
    }
}

/// A segment of a block-transfer sub-block (both directions): byte 0 is `c` (bit 7, last
/// segment of the transfer) and `seqno` (bits 6..0, 1..=127); bytes 1..8 are data.
///
/// How many bytes of the last segment are data is only announced afterwards, by the end
/// command (`n`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BlockSegment {
    /// Sequence number within the sub-block, 1..=127.
    pub seqno: u8,
    /// `c = 1`: the last segment of the transfer.
    pub last: bool,
    pub data: [u8; SEGMENT_LEN],
}

impl BlockSegment {
    /// A segment carrying `chunk` (at most 7 bytes; longer is cut, shorter is zero-padded).
    pub fn new(seqno: u8, chunk: &[u8], last: bool) -> BlockSegment {
        let len = chunk.len().min(SEGMENT_LEN);
        let mut data = [0; SEGMENT_LEN];
        data[..len].copy_from_slice(&chunk[..len]);
        BlockSegment { seqno, last, data }
    }

    /// Parse a block segment. Check [`is_abort`] first: an abort frame parses as sequence
    /// number 0, which is an error here.
    pub fn parse_bytes(data: &[u8]) -> Result<BlockSegment, SdoWireError> {
        let p = Packet::new_checked(data)?;
        let c = p.command();
        let seqno = c & 0x7F;
        if seqno == 0 {
            return Err(SdoWireError::InvalidSequence { seqno });
        }
        Ok(BlockSegment {
            seqno,
            last: c & bits::BLOCK_LAST != 0,
            data: p.segment(),
        })
    }

    /// Parse a block segment frame (data frame, DLC 8).
    pub fn parse(frame: &Frame) -> Result<BlockSegment, SdoWireError> {
        BlockSegment::parse_bytes(frame_bytes(frame)?)
    }

    /// The eight data bytes (`seqno` masked to 7 bits).
    pub fn to_bytes(&self) -> [u8; FRAME_LEN] {
        let mut out = [0; FRAME_LEN];
        out[0] = flag(self.last, bits::BLOCK_LAST) | (self.seqno & 0x7F);
        out[field::SEGMENT].copy_from_slice(&self.data);
        out
    }

    /// This segment as a frame with identifier `cob_id` (0x600 + node from a client,
    /// 0x580 + node from a server).
    pub fn emit_with_cob_id(&self, cob_id: CanId) -> Frame {
        Frame::from_array(cob_id, self.to_bytes())
    }
}

#[cfg(test)]
mod tests {
    //! Golden bytes written from the CiA 301 frame layouts (7.2.4.3.3 to 7.2.4.3.17).
    use super::*;

    const TX: CanId = CanId::std(0x605);
    const NODE: NodeId = match NodeId::new(5) {
        Some(n) => n,
        None => panic!(),
    };

    fn client(bytes: [u8; 8], repr: ClientRepr) {
        assert_eq!(
            ClientRepr::parse_bytes(&bytes),
            Ok(repr),
            "parse {bytes:02X?}"
        );
        assert_eq!(repr.to_bytes(), bytes, "emit {repr:?}");
        let frame = repr.emit(NODE);
        assert_eq!(frame.id(), CanId::std(0x605));
        assert_eq!(frame.data(), &bytes);
        assert_eq!(ClientRepr::parse(&frame), Ok(repr));
    }

    fn server(bytes: [u8; 8], repr: ServerRepr) {
        assert_eq!(
            ServerRepr::parse_bytes(&bytes),
            Ok(repr),
            "parse {bytes:02X?}"
        );
        assert_eq!(repr.to_bytes(), bytes, "emit {repr:?}");
        let frame = repr.emit(NODE);
        assert_eq!(frame.id(), CanId::std(0x585));
        assert_eq!(ServerRepr::parse(&frame), Ok(repr));
        assert_eq!(ServerRepr::parse(&repr.emit_with_cob_id(TX)), Ok(repr));
    }

    #[test]
    fn initiate_download_expedited() {
        // ccs=1, n=4-len, e=1, s=1: 4 bytes -> 0x23, 2 bytes -> 0x2B, 1 byte -> 0x2F.
        client(
            [0x23, 0x00, 0x10, 0x00, 0x11, 0x22, 0x33, 0x44],
            ClientRepr::InitiateDownload {
                index: 0x1000,
                sub: 0,
                data: InitiateData::expedited(&[0x11, 0x22, 0x33, 0x44]).unwrap(),
            },
        );
        client(
            [0x2B, 0x40, 0x60, 0x00, 0x0F, 0x00, 0x00, 0x00],
            ClientRepr::InitiateDownload {
                index: 0x6040,
                sub: 0,
                data: InitiateData::expedited(&[0x0F, 0x00]).unwrap(),
            },
        );
        client(
            [0x2F, 0x60, 0x60, 0x00, 0x08, 0x00, 0x00, 0x00],
            ClientRepr::InitiateDownload {
                index: 0x6060,
                sub: 0,
                data: InitiateData::expedited(&[0x08]).unwrap(),
            },
        );
        // e=1, s=0: size not indicated, four bytes carried.
        client(
            [0x22, 0x17, 0x10, 0x00, 0xE8, 0x03, 0x00, 0x00],
            ClientRepr::InitiateDownload {
                index: 0x1017,
                sub: 0,
                data: InitiateData::Expedited {
                    data: [0xE8, 0x03, 0, 0],
                    len: None,
                },
            },
        );
        let InitiateData::Expedited { .. } = InitiateData::expedited(&[1, 2, 3]).unwrap() else {
            panic!()
        };
        assert_eq!(
            InitiateData::expedited(&[1, 2, 3])
                .unwrap()
                .expedited_value(),
            Some(&[1, 2, 3][..])
        );
        assert_eq!(InitiateData::expedited(&[]), None);
        assert_eq!(InitiateData::expedited(&[0; 5]), None);
    }

    #[test]
    fn initiate_download_segmented() {
        // e=0, s=1: size in bytes 4..8.
        client(
            [0x21, 0x08, 0x10, 0x00, 0x1E, 0x00, 0x00, 0x00],
            ClientRepr::InitiateDownload {
                index: 0x1008,
                sub: 0,
                data: InitiateData::Segmented { size: Some(30) },
            },
        );
        // e=0, s=0: size not indicated.
        client(
            [0x20, 0x08, 0x10, 0x00, 0x00, 0x00, 0x00, 0x00],
            ClientRepr::InitiateDownload {
                index: 0x1008,
                sub: 0,
                data: InitiateData::Segmented { size: None },
            },
        );
    }

    #[test]
    fn initiate_download_response() {
        server(
            [0x60, 0x40, 0x60, 0x00, 0, 0, 0, 0],
            ServerRepr::InitiateDownload {
                index: 0x6040,
                sub: 0,
            },
        );
    }

    #[test]
    fn download_segment_and_response() {
        // ccs=0, t=0, n=0, c=0: seven data bytes.
        client(
            [0x00, 1, 2, 3, 4, 5, 6, 7],
            ClientRepr::DownloadSegment(Segment::new(false, &[1, 2, 3, 4, 5, 6, 7], false)),
        );
        // t=1, n=4 (3 bytes), c=1 -> 0001 1001 = 0x19.
        client(
            [0x19, 8, 9, 10, 0, 0, 0, 0],
            ClientRepr::DownloadSegment(Segment::new(true, &[8, 9, 10], true)),
        );
        // Zero data bytes: n=7, c=1 -> 0x0F.
        client(
            [0x0F, 0, 0, 0, 0, 0, 0, 0],
            ClientRepr::DownloadSegment(Segment::new(false, &[], true)),
        );
        server(
            [0x20, 0, 0, 0, 0, 0, 0, 0],
            ServerRepr::DownloadSegment { toggle: false },
        );
        server(
            [0x30, 0, 0, 0, 0, 0, 0, 0],
            ServerRepr::DownloadSegment { toggle: true },
        );
        assert_eq!(Segment::new(true, &[8, 9, 10], true).data(), &[8, 9, 10]);
    }

    #[test]
    fn initiate_upload_request_and_response() {
        client(
            [0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0],
            ClientRepr::InitiateUpload {
                index: 0x1008,
                sub: 0,
            },
        );
        // scs=2 expedited, 4 bytes: 0x43; 2 bytes: 0x4B; 1 byte: 0x4F.
        server(
            [0x43, 0x18, 0x10, 0x01, 0x78, 0x56, 0x34, 0x12],
            ServerRepr::InitiateUpload {
                index: 0x1018,
                sub: 1,
                data: InitiateData::expedited(&0x1234_5678u32.to_le_bytes()).unwrap(),
            },
        );
        server(
            [0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0, 0],
            ServerRepr::InitiateUpload {
                index: 0x6041,
                sub: 0,
                data: InitiateData::expedited(&[0x37, 0x02]).unwrap(),
            },
        );
        server(
            [0x4F, 0x61, 0x60, 0x00, 0x08, 0, 0, 0],
            ServerRepr::InitiateUpload {
                index: 0x6061,
                sub: 0,
                data: InitiateData::expedited(&[0x08]).unwrap(),
            },
        );
        // Segmented, size indicated: 0x41.
        server(
            [0x41, 0x08, 0x10, 0x00, 0x14, 0x00, 0x00, 0x00],
            ServerRepr::InitiateUpload {
                index: 0x1008,
                sub: 0,
                data: InitiateData::Segmented { size: Some(20) },
            },
        );
        server(
            [0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0],
            ServerRepr::InitiateUpload {
                index: 0x1008,
                sub: 0,
                data: InitiateData::Segmented { size: None },
            },
        );
    }

    #[test]
    fn upload_segment_request_and_response() {
        client(
            [0x60, 0, 0, 0, 0, 0, 0, 0],
            ClientRepr::UploadSegment { toggle: false },
        );
        client(
            [0x70, 0, 0, 0, 0, 0, 0, 0],
            ClientRepr::UploadSegment { toggle: true },
        );
        server(
            [0x00, b'h', b'i', b'l', b'g', b'a', b't', b'e'],
            ServerRepr::UploadSegment(Segment::new(false, b"hilgate", false)),
        );
        // t=1, n=5 (2 bytes), c=1 -> 0001 1011 = 0x1B.
        server(
            [0x1B, b'!', b'!', 0, 0, 0, 0, 0],
            ServerRepr::UploadSegment(Segment::new(true, b"!!", true)),
        );
    }

    #[test]
    fn block_download_frames() {
        // ccs=6, cc=1, s=1, cs=0 -> 1100 0110 = 0xC6.
        client(
            [0xC6, 0x00, 0x20, 0x01, 0x00, 0x04, 0x00, 0x00],
            ClientRepr::BlockDownloadInitiate {
                index: 0x2000,
                sub: 1,
                crc: true,
                size: Some(1024),
            },
        );
        client(
            [0xC0, 0x00, 0x20, 0x01, 0, 0, 0, 0],
            ClientRepr::BlockDownloadInitiate {
                index: 0x2000,
                sub: 1,
                crc: false,
                size: None,
            },
        );
        // scs=5, sc=1, ss=0 -> 1010 0100 = 0xA4; blksize in byte 4.
        server(
            [0xA4, 0x00, 0x20, 0x01, 0x7F, 0, 0, 0],
            ServerRepr::BlockDownloadInitiate {
                index: 0x2000,
                sub: 1,
                crc: true,
                blksize: 127,
            },
        );
        server(
            [0xA0, 0x00, 0x20, 0x01, 0x10, 0, 0, 0],
            ServerRepr::BlockDownloadInitiate {
                index: 0x2000,
                sub: 1,
                crc: false,
                blksize: 16,
            },
        );
        // Block download response: scs=5, ss=2 -> 0xA2, ackseq, blksize.
        server(
            [0xA2, 0x7F, 0x7F, 0, 0, 0, 0, 0],
            ServerRepr::BlockDownloadAck {
                ackseq: 127,
                blksize: 127,
            },
        );
        server(
            [0xA2, 0x00, 0x04, 0, 0, 0, 0, 0],
            ServerRepr::BlockDownloadAck {
                ackseq: 0,
                blksize: 4,
            },
        );
        // End block download request: ccs=6, n=3, cs=1 -> 1100 1101 = 0xCD, CRC LE.
        client(
            [0xCD, 0xC3, 0x31, 0, 0, 0, 0, 0],
            ClientRepr::BlockDownloadEnd {
                unused: 3,
                crc: 0x31C3,
            },
        );
        // End block download response: scs=5, ss=1 -> 0xA1.
        server([0xA1, 0, 0, 0, 0, 0, 0, 0], ServerRepr::BlockDownloadEnd);
    }

    #[test]
    fn block_upload_frames() {
        // ccs=5, cc=1, cs=0 -> 1010 0100 = 0xA4; blksize byte 4, pst byte 5.
        client(
            [0xA4, 0x08, 0x10, 0x00, 0x7F, 0x00, 0, 0],
            ClientRepr::BlockUploadInitiate {
                index: 0x1008,
                sub: 0,
                crc: true,
                blksize: 127,
                pst: 0,
            },
        );
        client(
            [0xA0, 0x08, 0x10, 0x00, 0x20, 0x04, 0, 0],
            ClientRepr::BlockUploadInitiate {
                index: 0x1008,
                sub: 0,
                crc: false,
                blksize: 32,
                pst: 4,
            },
        );
        // scs=6, sc=1, s=1, ss=0 -> 1100 0110 = 0xC6; size bytes 4..8.
        server(
            [0xC6, 0x08, 0x10, 0x00, 0xE8, 0x03, 0x00, 0x00],
            ServerRepr::BlockUploadInitiate {
                index: 0x1008,
                sub: 0,
                crc: true,
                size: Some(1000),
            },
        );
        server(
            [0xC0, 0x08, 0x10, 0x00, 0, 0, 0, 0],
            ServerRepr::BlockUploadInitiate {
                index: 0x1008,
                sub: 0,
                crc: false,
                size: None,
            },
        );
        // Start upload: ccs=5, cs=3 -> 0xA3. Ack: cs=2 -> 0xA2. End response: cs=1 -> 0xA1.
        client([0xA3, 0, 0, 0, 0, 0, 0, 0], ClientRepr::BlockUploadStart);
        client(
            [0xA2, 0x05, 0x7F, 0, 0, 0, 0, 0],
            ClientRepr::BlockUploadAck {
                ackseq: 5,
                blksize: 127,
            },
        );
        client([0xA1, 0, 0, 0, 0, 0, 0, 0], ClientRepr::BlockUploadEnd);
        // End block upload request: scs=6, n=6, ss=1 -> 1101 1001 = 0xD9.
        server(
            [0xD9, 0x34, 0x12, 0, 0, 0, 0, 0],
            ServerRepr::BlockUploadEnd {
                unused: 6,
                crc: 0x1234,
            },
        );
    }

    #[test]
    fn block_segments() {
        let seg = BlockSegment::new(1, &[1, 2, 3, 4, 5, 6, 7], false);
        assert_eq!(seg.to_bytes(), [0x01, 1, 2, 3, 4, 5, 6, 7]);
        assert_eq!(BlockSegment::parse_bytes(&seg.to_bytes()), Ok(seg));
        let last = BlockSegment::new(127, &[9], true);
        assert_eq!(last.to_bytes(), [0xFF, 9, 0, 0, 0, 0, 0, 0]);
        assert_eq!(BlockSegment::parse(&last.emit_with_cob_id(TX)), Ok(last));
        assert_eq!(
            BlockSegment::parse_bytes(&[0x00, 0, 0, 0, 0, 0, 0, 0]),
            Err(SdoWireError::InvalidSequence { seqno: 0 })
        );
        // 0x80 is an abort, never a segment.
        assert!(is_abort(&[0x80, 0, 0x20, 0, 0, 0, 4, 5]));
        assert_eq!(
            BlockSegment::parse_bytes(&[0x80, 0, 0, 0, 0, 0, 0, 0]),
            Err(SdoWireError::InvalidSequence { seqno: 0 })
        );
    }

    #[test]
    fn abort_frames() {
        // 0x80, index LE, sub, code LE: toggle bit 0x05030000 on 0x2000:01.
        let abort = Abort {
            index: 0x2000,
            sub: 1,
            code: AbortCode::ToggleBit,
        };
        client(
            [0x80, 0x00, 0x20, 0x01, 0x00, 0x00, 0x03, 0x05],
            ClientRepr::Abort(abort),
        );
        server(
            [0x80, 0x00, 0x20, 0x01, 0x00, 0x00, 0x03, 0x05],
            ServerRepr::Abort(abort),
        );
        // No object: 0x06020000.
        server(
            [0x80, 0x34, 0x12, 0x00, 0x00, 0x00, 0x02, 0x06],
            ServerRepr::Abort(Abort {
                index: 0x1234,
                sub: 0,
                code: AbortCode::NoObject,
            }),
        );
        // Codes the standard does not list survive.
        server(
            [0x80, 0x00, 0x10, 0x00, 0x78, 0x56, 0x34, 0x12],
            ServerRepr::Abort(Abort {
                index: 0x1000,
                sub: 0,
                code: AbortCode::Unknown(0x1234_5678),
            }),
        );
    }

    #[test]
    fn errors() {
        assert_eq!(
            ClientRepr::parse_bytes(&[0x40; 7]),
            Err(SdoWireError::Length { len: 7 })
        );
        assert_eq!(
            ClientRepr::parse_bytes(&[0xE0, 0, 0, 0, 0, 0, 0, 0]),
            Err(SdoWireError::UnknownCommand { command: 0xE0 })
        );
        assert_eq!(
            ServerRepr::parse_bytes(&[0xE0, 0, 0, 0, 0, 0, 0, 0]),
            Err(SdoWireError::UnknownCommand { command: 0xE0 })
        );
        // scs=5, ss=3 is not defined.
        assert_eq!(
            ServerRepr::parse_bytes(&[0xA3, 0, 0, 0, 0, 0, 0, 0]),
            Err(SdoWireError::UnknownCommand { command: 0xA3 })
        );
        assert_eq!(
            ClientRepr::parse_bytes(&[0xA4, 0, 0x10, 0, 0, 0, 0, 0]),
            Err(SdoWireError::InvalidBlockSize { blksize: 0 })
        );
        assert_eq!(
            ServerRepr::parse_bytes(&[0xA4, 0, 0x10, 0, 0x80, 0, 0, 0]),
            Err(SdoWireError::InvalidBlockSize { blksize: 128 })
        );
        assert_eq!(
            ServerRepr::parse_bytes(&[0xA2, 0x80, 0x10, 0, 0, 0, 0, 0]),
            Err(SdoWireError::InvalidSequence { seqno: 0x80 })
        );
        assert_eq!(
            SdoWireError::InvalidBlockSize { blksize: 0 }.abort_code(),
            Some(AbortCode::InvalidBlockSize)
        );
        assert_eq!(SdoWireError::Length { len: 3 }.abort_code(), None);
        let rtr = Frame::remote(TX, 8);
        assert_eq!(ClientRepr::parse(&rtr), Err(SdoWireError::Remote));
    }

    #[test]
    fn packet_view() {
        let bytes = [0x43u8, 0x18, 0x10, 0x01, 0x78, 0x56, 0x34, 0x12];
        let p = Packet::new_checked(&bytes[..]).unwrap();
        assert_eq!(p.server_specifier(), ServerSpecifier::InitiateUpload);
        assert_eq!(p.client_specifier(), ClientSpecifier::InitiateUpload);
        assert_eq!(p.index(), 0x1018);
        assert_eq!(p.sub_index(), 1);
        assert_eq!(p.data_u32(), 0x1234_5678);
        assert_eq!(
            Packet::new_checked(&bytes[..4]).unwrap_err(),
            SdoWireError::Length { len: 4 }
        );
        assert_eq!(ClientSpecifier::from(7), ClientSpecifier::Unknown(7));
        assert_eq!(u8::from(ServerSpecifier::BlockUpload), 6);
    }
}
