//! Heartbeat and boot-up messages (CiA 301, 7.2.8.3.2): COB-ID 0x700 + node ID, one data
//! byte with the producer's NMT state. The boot-up message is the same frame with state 0x00.
//!
//! ```text
//! byte 0: 0x00 boot-up, 0x04 stopped, 0x05 operational, 0x7F pre-operational
//! ```
//!
//! A remote frame on 0x700 + node is a node-guarding request, not a heartbeat; it is rejected
//! with [`ParseError::RemoteFrame`].

use crate::frame::{CanId, Frame};
use crate::node::{NodeId, cob};

/// Data bytes of a heartbeat or boot-up message.
pub const LEN: usize = 1;

mod field {
    pub(super) const STATE: usize = 0;
}

/// The heartbeat COB-ID of `node`.
pub const fn cob_id(node: NodeId) -> CanId {
    CanId::Standard(cob::HEARTBEAT_BASE + node.get() as u16)
}

/// The node whose heartbeat COB-ID is `id`, if any.
pub const fn node_of(id: CanId) -> Option<NodeId> {
    match id {
        CanId::Standard(raw) if raw > cob::HEARTBEAT_BASE && raw <= cob::HEARTBEAT_BASE + 127 => {
            NodeId::new((raw - cob::HEARTBEAT_BASE) as u8)
        }
        _ => None,
    }
}

enum_with_unknown! {
    /// The NMT state a heartbeat reports (CiA 301, 7.2.8.3.2, table "heartbeat states").
    pub enum HeartbeatState(u8) {
        /// The boot-up message: the node has just left initialisation.
        BootUp = 0x00,
        Stopped = 0x04,
        Operational = 0x05,
        PreOperational = 0x7F,
    }
}

/// Why a frame is not a heartbeat or boot-up message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    #[error("heartbeats use COB-IDs 701 to 77F, this frame has {id}")]
    UnexpectedCobId { id: CanId },
    #[error("a remote frame on the heartbeat COB-ID of {node:?} is a node-guarding request")]
    RemoteFrame { node: NodeId },
    #[error("a heartbeat has {expected} data byte, this frame has {actual}")]
    Length { expected: usize, actual: usize },
}

packet_view! {
    /// A zero-copy view of heartbeat data bytes.
    exact LEN, ParseError
}

impl<T: AsRef<[u8]>> Packet<T> {
    pub fn state(&self) -> HeartbeatState {
        HeartbeatState::from_raw(self.buffer.as_ref()[field::STATE])
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> Packet<T> {
    pub fn set_state(&mut self, state: HeartbeatState) {
        self.buffer.as_mut()[field::STATE] = state.raw();
    }
}

/// A validated heartbeat or boot-up message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct HeartbeatRepr {
    pub node: NodeId,
    pub state: HeartbeatState,
}

impl HeartbeatRepr {
    /// The boot-up message of `node`.
    pub const fn boot_up(node: NodeId) -> HeartbeatRepr {
        HeartbeatRepr {
            node,
            state: HeartbeatState::BootUp,
        }
    }

    pub const fn is_boot_up(&self) -> bool {
        matches!(self.state, HeartbeatState::BootUp)
    }

    pub fn parse(frame: &Frame) -> Result<HeartbeatRepr, ParseError> {
        let Some(node) = node_of(frame.id()) else {
            return Err(ParseError::UnexpectedCobId { id: frame.id() });
        };
        if frame.is_remote() {
            return Err(ParseError::RemoteFrame { node });
        }
        let packet = Packet::new_checked(frame.data())?;
        Ok(HeartbeatRepr {
            node,
            state: packet.state(),
        })
    }

    pub fn emit(&self) -> Frame {
        let mut data = [0u8; LEN];
        Packet::new_unchecked(&mut data[..]).set_state(self.state);
        Frame::from_array(cob_id(self.node), data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(id: u8) -> NodeId {
        NodeId::new(id).unwrap()
    }

    #[test]
    fn parse_and_emit_golden_frames() {
        let golden = [
            (0x701, 0x00, 1, HeartbeatState::BootUp),
            (0x705, 0x04, 5, HeartbeatState::Stopped),
            (0x77F, 0x05, 127, HeartbeatState::Operational),
            (0x702, 0x7F, 2, HeartbeatState::PreOperational),
            (0x703, 0x85, 3, HeartbeatState::Unknown(0x85)),
        ];
        for (id, byte, n, state) in golden {
            let frame = Frame::from_array(CanId::Standard(id), [byte]);
            let repr = HeartbeatRepr::parse(&frame).unwrap();
            assert_eq!(
                repr,
                HeartbeatRepr {
                    node: node(n),
                    state
                }
            );
            assert_eq!(repr.emit(), frame);
        }
        assert_eq!(HeartbeatRepr::boot_up(node(4)).emit().to_string(), "704#00");
    }

    #[test]
    fn rejects_with_reasons() {
        let node_zero = Frame::from_array(CanId::Standard(0x700), [0x05]);
        assert_eq!(
            HeartbeatRepr::parse(&node_zero),
            Err(ParseError::UnexpectedCobId {
                id: CanId::Standard(0x700)
            })
        );
        let guarding = Frame::remote(CanId::Standard(0x703), 1);
        assert_eq!(
            HeartbeatRepr::parse(&guarding),
            Err(ParseError::RemoteFrame { node: node(3) })
        );
        let long = Frame::from_array(CanId::Standard(0x703), [0x05, 0x00]);
        assert_eq!(
            HeartbeatRepr::parse(&long),
            Err(ParseError::Length {
                expected: 1,
                actual: 2
            })
        );
        let empty = Frame::from_array(CanId::Standard(0x703), []);
        assert_eq!(
            HeartbeatRepr::parse(&empty),
            Err(ParseError::Length {
                expected: 1,
                actual: 0
            })
        );
        assert_eq!(node_of(CanId::Extended(0x705)), None);
    }
}
