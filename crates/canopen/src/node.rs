//! CANopen node IDs and the function codes of the predefined connection set (CiA 301 7.3.5).

use core::fmt;

/// A CANopen node ID, 1 to 127.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u8);

impl NodeId {
    pub const fn new(id: u8) -> Option<NodeId> {
        if id >= 1 && id <= 127 {
            Some(NodeId(id))
        } else {
            None
        }
    }
    pub const fn get(self) -> u8 {
        self.0
    }
}

impl fmt::Debug for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "node {}", self.0)
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// COB-IDs of the predefined connection set.
pub mod cob {
    pub const NMT: u16 = 0x000;
    pub const SYNC: u16 = 0x080;
    pub const EMCY_BASE: u16 = 0x080;
    pub const TIME: u16 = 0x100;
    pub const TPDO1: u16 = 0x180;
    pub const RPDO1: u16 = 0x200;
    pub const TPDO2: u16 = 0x280;
    pub const RPDO2: u16 = 0x300;
    pub const TPDO3: u16 = 0x380;
    pub const RPDO3: u16 = 0x400;
    pub const TPDO4: u16 = 0x480;
    pub const RPDO4: u16 = 0x500;
    pub const SDO_TX_BASE: u16 = 0x580;
    pub const SDO_RX_BASE: u16 = 0x600;
    pub const HEARTBEAT_BASE: u16 = 0x700;
}
