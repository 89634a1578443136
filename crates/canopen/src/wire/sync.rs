//! The SYNC message (CiA 301, 7.2.5): COB-ID from 0x1005 (default 0x080), either no data or
//! one counter byte when the synchronous counter overflow value 0x1019 is above zero.
//!
//! ```text
//! no counter:   080#
//! with counter: 080#CC   CC in 1 ..= overflow (overflow 2 ..= 240)
//! ```

use crate::frame::{CanId, Frame};
use crate::node::cob;

/// The default SYNC COB-ID (0x1005 = 0x0000_0080).
pub const DEFAULT_COB_ID: CanId = CanId::Standard(cob::SYNC);
/// The largest counter value CiA 301 allows (0x1019 range 2 ..= 240).
pub const MAX_COUNTER: u8 = 240;

/// Why a frame is not a SYNC message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    #[error("SYNC is configured on COB-ID {expected}, this frame has {id}")]
    UnexpectedCobId { id: CanId, expected: CanId },
    #[error("a SYNC message is a data frame, this is a remote frame")]
    RemoteFrame,
    #[error("a SYNC message has 0 or 1 data bytes, this frame has {actual}")]
    Length { actual: usize },
    #[error("a SYNC counter runs from 1 to 240, this frame carries {counter}")]
    CounterOutOfRange { counter: u8 },
}

packet_view! {
    /// A zero-copy view of SYNC data bytes (none, or the counter).
    |actual| if actual <= 1 {
        Ok(())
    } else {
        Err(ParseError::Length { actual })
    },
    ParseError
}

impl<T: AsRef<[u8]>> Packet<T> {
    /// The counter byte, if the message carries one.
    pub fn counter(&self) -> Option<u8> {
        self.buffer.as_ref().first().copied()
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> Packet<T> {
    /// Write the counter into a one-byte buffer.
    pub fn set_counter(&mut self, counter: u8) {
        self.buffer.as_mut()[0] = counter;
    }
}

/// A validated SYNC message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct SyncRepr {
    /// The synchronous counter (CiA 301, 7.2.5.2.1), when 0x1019 is above zero.
    pub counter: Option<u8>,
}

impl SyncRepr {
    /// Parse a SYNC on the default COB-ID 0x080.
    pub fn parse(frame: &Frame) -> Result<SyncRepr, ParseError> {
        SyncRepr::parse_with_cob_id(frame, DEFAULT_COB_ID)
    }

    /// Parse a SYNC on the COB-ID configured in 0x1005.
    pub fn parse_with_cob_id(frame: &Frame, cob_id: CanId) -> Result<SyncRepr, ParseError> {
        if frame.id() != cob_id {
            return Err(ParseError::UnexpectedCobId {
                id: frame.id(),
                expected: cob_id,
            });
        }
        if frame.is_remote() {
            return Err(ParseError::RemoteFrame);
        }
        let packet = Packet::new_checked(frame.data())?;
        match packet.counter() {
            Some(counter) if counter == 0 || counter > MAX_COUNTER => {
                Err(ParseError::CounterOutOfRange { counter })
            }
            counter => Ok(SyncRepr { counter }),
        }
    }

    /// The frame on the default COB-ID.
    pub fn emit(&self) -> Frame {
        self.emit_with_cob_id(DEFAULT_COB_ID)
    }

    pub fn emit_with_cob_id(&self, cob_id: CanId) -> Frame {
        match self.counter {
            None => Frame::from_array(cob_id, []),
            Some(counter) => {
                let mut data = [0u8; 1];
                Packet::new_unchecked(&mut data[..]).set_counter(counter);
                Frame::from_array(cob_id, data)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_emit_golden_frames() {
        let plain = Frame::from_array(CanId::Standard(0x080), []);
        assert_eq!(SyncRepr::parse(&plain), Ok(SyncRepr { counter: None }));
        assert_eq!(SyncRepr { counter: None }.emit(), plain);

        for c in [1u8, 2, 17, 240] {
            let f = Frame::from_array(CanId::Standard(0x080), [c]);
            assert_eq!(SyncRepr::parse(&f), Ok(SyncRepr { counter: Some(c) }));
            assert_eq!(SyncRepr { counter: Some(c) }.emit(), f);
        }
        let custom = Frame::from_array(CanId::Standard(0x081), [3]);
        assert_eq!(
            SyncRepr::parse_with_cob_id(&custom, CanId::Standard(0x081)),
            Ok(SyncRepr { counter: Some(3) })
        );
        assert_eq!(
            SyncRepr { counter: Some(3) }.emit_with_cob_id(CanId::Standard(0x081)),
            custom
        );
    }

    #[test]
    fn rejects_with_reasons() {
        let f = Frame::from_array(CanId::Standard(0x080), [0]);
        assert_eq!(
            SyncRepr::parse(&f),
            Err(ParseError::CounterOutOfRange { counter: 0 })
        );
        let f = Frame::from_array(CanId::Standard(0x080), [241]);
        assert_eq!(
            SyncRepr::parse(&f),
            Err(ParseError::CounterOutOfRange { counter: 241 })
        );
        let f = Frame::from_array(CanId::Standard(0x080), [1, 2]);
        assert_eq!(SyncRepr::parse(&f), Err(ParseError::Length { actual: 2 }));
        assert_eq!(
            SyncRepr::parse(&Frame::remote(DEFAULT_COB_ID, 0)),
            Err(ParseError::RemoteFrame)
        );
        let f = Frame::from_array(CanId::Standard(0x081), []);
        assert_eq!(
            SyncRepr::parse(&f),
            Err(ParseError::UnexpectedCobId {
                id: CanId::Standard(0x081),
                expected: DEFAULT_COB_ID
            })
        );
    }
}
