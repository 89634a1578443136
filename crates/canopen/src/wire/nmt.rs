//! NMT module control (CiA 301, 7.2.8.3.1): COB-ID 0x000, two data bytes, the command
//! specifier and the addressed node (0 = all nodes).
//!
//! ```text
//! byte 0: command specifier (0x01 start, 0x02 stop, 0x80 enter pre-operational,
//!         0x81 reset node, 0x82 reset communication)
//! byte 1: node ID, 0 = every node
//! ```

use crate::frame::{CanId, Frame};
use crate::node::{NodeId, cob};

/// The COB-ID of NMT module control (CiA 301, 7.3.5 predefined connection set).
pub const COB_ID: CanId = CanId::Standard(cob::NMT);
/// Data bytes of an NMT module control frame.
pub const LEN: usize = 2;

mod field {
    pub(super) const COMMAND: usize = 0;
    pub(super) const NODE: usize = 1;
}

enum_with_unknown! {
    /// NMT command specifier (CiA 301, 7.2.8.3.1).
    pub enum Command(u8) {
        /// Start remote node: enter operational.
        Start = 0x01,
        /// Stop remote node: enter stopped.
        Stop = 0x02,
        /// Enter pre-operational.
        EnterPreOperational = 0x80,
        /// Reset node: application reset, then communication reset, then boot-up.
        ResetNode = 0x81,
        /// Reset communication: communication objects back to their defaults, then boot-up.
        ResetCommunication = 0x82,
    }
}

impl Command {
    /// The five commands CiA 301 defines.
    pub const ALL: [Command; 5] = [
        Command::Start,
        Command::Stop,
        Command::EnterPreOperational,
        Command::ResetNode,
        Command::ResetCommunication,
    ];
}

/// Who an NMT command addresses: byte 1 of the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Target {
    /// Node ID 0: every node on the network.
    All,
    /// One node.
    Node(NodeId),
}

impl Target {
    /// The node byte on the wire.
    pub const fn raw(self) -> u8 {
        match self {
            Target::All => 0,
            Target::Node(node) => node.get(),
        }
    }

    /// Decode the node byte; 128..=255 are no valid targets.
    pub const fn from_raw(raw: u8) -> Result<Target, ParseError> {
        if raw == 0 {
            return Ok(Target::All);
        }
        match NodeId::new(raw) {
            Some(node) => Ok(Target::Node(node)),
            None => Err(ParseError::InvalidNode { raw }),
        }
    }

    /// Whether a command with this target applies to `node`.
    pub fn addresses(self, node: NodeId) -> bool {
        match self {
            Target::All => true,
            Target::Node(n) => n == node,
        }
    }
}

impl From<NodeId> for Target {
    fn from(node: NodeId) -> Self {
        Target::Node(node)
    }
}

/// Why a frame is not an NMT module control command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    #[error("NMT commands use COB-ID 000, this frame has {id}")]
    UnexpectedCobId { id: CanId },
    #[error("an NMT command is a data frame, this is a remote frame")]
    RemoteFrame,
    #[error("an NMT command has {expected} data bytes, this frame has {actual}")]
    Length { expected: usize, actual: usize },
    #[error("an NMT command addresses node 0 (all) or 1 to 127, this one addresses {raw}")]
    InvalidNode { raw: u8 },
}

packet_view! {
    /// A zero-copy view of NMT module control data bytes.
    exact LEN, ParseError
}

impl<T: AsRef<[u8]>> Packet<T> {
    pub fn command(&self) -> Command {
        Command::from_raw(self.buffer.as_ref()[field::COMMAND])
    }

    /// The raw node byte (0 = all).
    pub fn node(&self) -> u8 {
        self.buffer.as_ref()[field::NODE]
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> Packet<T> {
    pub fn set_command(&mut self, command: Command) {
        self.buffer.as_mut()[field::COMMAND] = command.raw();
    }

    pub fn set_node(&mut self, raw: u8) {
        self.buffer.as_mut()[field::NODE] = raw;
    }
}

/// A validated NMT module control command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NmtRepr {
    pub command: Command,
    pub target: Target,
}

impl NmtRepr {
    /// Parse a frame received on the bus. Unknown command specifiers parse as
    /// [`Command::Unknown`]; a receiver ignores them.
    pub fn parse(frame: &Frame) -> Result<NmtRepr, ParseError> {
        if frame.id() != COB_ID {
            return Err(ParseError::UnexpectedCobId { id: frame.id() });
        }
        if frame.is_remote() {
            return Err(ParseError::RemoteFrame);
        }
        NmtRepr::parse_packet(&Packet::new_checked(frame.data())?)
    }

    /// Parse checked data bytes.
    pub fn parse_packet<T: AsRef<[u8]>>(packet: &Packet<T>) -> Result<NmtRepr, ParseError> {
        Ok(NmtRepr {
            command: packet.command(),
            target: Target::from_raw(packet.node())?,
        })
    }

    /// Write the data bytes into `packet`.
    pub fn emit_packet<T: AsRef<[u8]> + AsMut<[u8]>>(&self, packet: &mut Packet<T>) {
        packet.set_command(self.command);
        packet.set_node(self.target.raw());
    }

    /// The frame to send.
    pub fn emit(&self) -> Frame {
        let mut data = [0u8; LEN];
        self.emit_packet(&mut Packet::new_unchecked(&mut data[..]));
        Frame::from_array(COB_ID, data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const START_NODE_5: [u8; 2] = [0x01, 0x05];
    const RESET_COMM_ALL: [u8; 2] = [0x82, 0x00];

    fn node(id: u8) -> NodeId {
        NodeId::new(id).unwrap()
    }

    #[test]
    fn deconstruct() {
        let p = Packet::new_checked(&START_NODE_5[..]).unwrap();
        assert_eq!(p.command(), Command::Start);
        assert_eq!(p.node(), 5);
    }

    #[test]
    fn construct() {
        let mut buf = [0u8; 2];
        let mut p = Packet::new_unchecked(&mut buf[..]);
        p.set_command(Command::ResetCommunication);
        p.set_node(0);
        assert_eq!(buf, RESET_COMM_ALL);
    }

    #[test]
    fn parse_and_emit_golden_frames() {
        let golden: [(u8, u8, Command, Target); 6] = [
            (0x01, 0x05, Command::Start, Target::Node(node(5))),
            (0x02, 0x7F, Command::Stop, Target::Node(node(127))),
            (0x80, 0x00, Command::EnterPreOperational, Target::All),
            (0x81, 0x01, Command::ResetNode, Target::Node(node(1))),
            (0x82, 0x00, Command::ResetCommunication, Target::All),
            (0x42, 0x03, Command::Unknown(0x42), Target::Node(node(3))),
        ];
        for (cs, id, command, target) in golden {
            let frame = Frame::from_array(CanId::Standard(0), [cs, id]);
            let repr = NmtRepr::parse(&frame).unwrap();
            assert_eq!(repr, NmtRepr { command, target });
            assert_eq!(repr.emit(), frame);
        }
    }

    #[test]
    fn rejects_with_reasons() {
        let wrong_id = Frame::from_array(CanId::Standard(0x001), START_NODE_5);
        assert_eq!(
            NmtRepr::parse(&wrong_id),
            Err(ParseError::UnexpectedCobId {
                id: CanId::Standard(1)
            })
        );
        let short = Frame::from_array(COB_ID, [0x01]);
        assert_eq!(
            NmtRepr::parse(&short),
            Err(ParseError::Length {
                expected: 2,
                actual: 1
            })
        );
        let remote = Frame::remote(COB_ID, 2);
        assert_eq!(NmtRepr::parse(&remote), Err(ParseError::RemoteFrame));
        let bad_node = Frame::from_array(COB_ID, [0x01, 0x80]);
        assert_eq!(
            NmtRepr::parse(&bad_node),
            Err(ParseError::InvalidNode { raw: 0x80 })
        );
        let extended = Frame::from_array(CanId::Extended(0), START_NODE_5);
        assert!(matches!(
            NmtRepr::parse(&extended),
            Err(ParseError::UnexpectedCobId { .. })
        ));
    }

    #[test]
    fn codes_round_trip() {
        for raw in 0..=255u8 {
            assert_eq!(Command::from_raw(raw).raw(), raw);
        }
        assert!(Target::Node(node(9)).addresses(node(9)));
        assert!(!Target::Node(node(9)).addresses(node(8)));
        assert!(Target::All.addresses(node(8)));
    }
}
