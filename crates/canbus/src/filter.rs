//! Kernel-style CAN acceptance filters, shared by every bus in this crate.
//!
//! A [`Filter`] is the kernel's `struct can_filter` (`linux/can.h`): an identifier and a mask
//! over the 32-bit SocketCAN id word (the 11- or 29-bit id plus the `EFF` (extended) and `RTR`
//! (remote) flag bits). A frame passes when `word & mask == id & mask`, or the opposite for an
//! [inverted](Filter::inverted) filter. A list of filters passes a frame that any of them
//! passes; an **empty list passes nothing**, as in the kernel, and the default socket state is
//! the single filter [`Filter::ALL`].
//!
//! The SocketCAN shell installs the list in the kernel (`CAN_RAW_FILTER`), so foreign frames
//! never leave the kernel; the in-memory bus applies the same [`Filter::matches`] per endpoint.

use canopen::{CanId, Frame, NodeId};

/// Extended frame format flag in the SocketCAN id word (`CAN_EFF_FLAG`).
pub const EFF_FLAG: u32 = 0x8000_0000;
/// Remote transmission request flag in the SocketCAN id word (`CAN_RTR_FLAG`).
pub const RTR_FLAG: u32 = 0x4000_0000;
/// Error frame flag in the SocketCAN id word (`CAN_ERR_FLAG`).
pub const ERR_FLAG: u32 = 0x2000_0000;
/// Inverted filter flag in a filter's id (`CAN_INV_FILTER`).
pub const INV_FLAG: u32 = 0x2000_0000;
/// Valid bits of a standard (11-bit) identifier (`CAN_SFF_MASK`).
pub const SFF_MASK: u32 = 0x0000_07FF;
/// Valid bits of an extended (29-bit) identifier (`CAN_EFF_MASK`).
pub const EFF_MASK: u32 = 0x1FFF_FFFF;

/// The SocketCAN id word of a frame: raw id plus `EFF` and `RTR` flags.
pub const fn id_word(frame: &Frame) -> u32 {
    let id = frame.id();
    let mut word = id.raw();
    if id.is_extended() {
        word |= EFF_FLAG;
    }
    if frame.is_remote() {
        word |= RTR_FLAG;
    }
    word
}

/// One acceptance filter with the kernel's semantics (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Filter {
    /// Identifier word, possibly with [`INV_FLAG`].
    id: u32,
    mask: u32,
}

impl Filter {
    /// Passes every data and remote frame (the kernel's default filter).
    pub const ALL: Filter = Filter { id: 0, mask: 0 };

    /// A raw kernel filter: `id` and `mask` over the SocketCAN id word, with `id` bit 29
    /// ([`INV_FLAG`]) meaning inverted. Exactly what `CAN_RAW_FILTER` receives.
    pub const fn new(id: u32, mask: u32) -> Filter {
        Filter { id, mask }
    }

    /// Passes exactly this identifier (data and remote frames), and only in its own format: a
    /// standard filter does not pass an extended frame with the same number.
    pub const fn id(id: CanId) -> Filter {
        let (word, bits) = match id {
            CanId::Standard(raw) => (raw as u32, SFF_MASK),
            CanId::Extended(raw) => (raw | EFF_FLAG, EFF_MASK),
        };
        Filter {
            id: word,
            mask: bits | EFF_FLAG,
        }
    }

    /// Passes identifiers that equal `id` in the bits set in `id_mask` (same format only).
    /// `Filter::masked(CanId::std(0x180), 0x780)` passes 0x180..=0x1FF (every node's TPDO1).
    pub const fn masked(id: CanId, id_mask: u32) -> Filter {
        let (word, bits) = match id {
            CanId::Standard(raw) => (raw as u32, SFF_MASK),
            CanId::Extended(raw) => (raw | EFF_FLAG, EFF_MASK),
        };
        Filter {
            id: word,
            mask: (id_mask & bits) | EFF_FLAG,
        }
    }

    /// Every standard COB-ID of one CANopen node in the predefined connection set: the low
    /// seven bits equal the node id (EMCY 0x80+n, PDOs 0x180+n..0x500+n, SDO 0x580+n / 0x600+n,
    /// heartbeat and node guarding 0x700+n, remote frames included). Add
    /// [`Filter::id`]`(CanId::std(0x000))` for NMT and 0x080 for SYNC if the receiver needs them.
    pub const fn canopen_node(node: NodeId) -> Filter {
        Filter::masked(CanId::Standard(node.get() as u16), 0x07F)
    }

    /// The same filter with its sense inverted (passes what it used to block).
    pub const fn inverted(self) -> Filter {
        Filter {
            id: self.id ^ INV_FLAG,
            mask: self.mask,
        }
    }

    /// Only data frames: additionally requires the `RTR` flag to be clear.
    pub const fn data_only(self) -> Filter {
        Filter {
            id: self.id & !RTR_FLAG,
            mask: self.mask | RTR_FLAG,
        }
    }

    /// The raw identifier word handed to the kernel (with [`INV_FLAG`] if inverted).
    pub const fn raw_id(&self) -> u32 {
        self.id
    }

    /// The raw mask handed to the kernel.
    pub const fn raw_mask(&self) -> u32 {
        self.mask
    }

    pub const fn is_inverted(&self) -> bool {
        self.id & INV_FLAG != 0
    }

    /// Whether this filter passes `frame`, exactly as the kernel's `CAN_RAW` receive path
    /// decides (including its rule that a mask with `EFF` set on a standard id compares only
    /// the 11 standard bits). A mask with [`ERR_FLAG`] set selects error frames, never data.
    pub const fn matches(&self, frame: &Frame) -> bool {
        let inverted = self.is_inverted();
        let mut mask = self.mask;
        if mask & ERR_FLAG != 0 {
            return false;
        }
        let mut id = self.id & !INV_FLAG;
        if mask & EFF_FLAG != 0 && id & EFF_FLAG == 0 {
            mask &= SFF_MASK | EFF_FLAG | RTR_FLAG;
        }
        id &= mask;
        let hit = id_word(frame) & mask == id;
        hit != inverted
    }
}

impl Default for Filter {
    fn default() -> Self {
        Filter::ALL
    }
}

/// Whether any filter in `filters` passes `frame`; an empty list passes nothing.
pub fn matches_any(filters: &[Filter], frame: &Frame) -> bool {
    filters.iter().any(|f| f.matches(frame))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(id: CanId) -> Frame {
        Frame::from_array(id, [1])
    }

    #[test]
    fn exact_and_masked_filters() {
        let f = Filter::id(CanId::std(0x181));
        assert!(f.matches(&data(CanId::std(0x181))));
        assert!(f.matches(&Frame::remote(CanId::std(0x181), 0)));
        assert!(!f.matches(&data(CanId::std(0x182))));
        assert!(
            !f.matches(&data(CanId::Extended(0x181))),
            "format is part of the match"
        );
        assert!(!f.data_only().matches(&Frame::remote(CanId::std(0x181), 0)));

        let node5 = Filter::canopen_node(NodeId::new(5).unwrap());
        for cob in [0x085, 0x185, 0x285, 0x585, 0x705] {
            assert!(node5.matches(&data(CanId::std(cob))), "{cob:03X}");
        }
        assert!(!node5.matches(&data(CanId::std(0x186))));
        assert!(!node5.matches(&data(CanId::std(0x080))));
    }

    #[test]
    fn inverted_all_and_empty() {
        let f = Filter::id(CanId::std(0x100)).inverted();
        assert!(f.is_inverted());
        assert!(!f.matches(&data(CanId::std(0x100))));
        assert!(f.matches(&data(CanId::std(0x101))));
        assert!(Filter::ALL.matches(&data(CanId::Extended(0x1234_5678))));
        assert!(!matches_any(&[], &data(CanId::std(1))));
        assert!(!Filter::new(0, ERR_FLAG).matches(&data(CanId::std(1))));
    }

    #[test]
    fn extended_filter_compares_29_bits() {
        let f = Filter::masked(CanId::Extended(0x1800_0000), 0x1F00_0000);
        assert!(f.matches(&data(CanId::Extended(0x18FF_1234))));
        assert!(!f.matches(&data(CanId::Extended(0x1000_0000))));
        assert!(!f.matches(&data(CanId::std(0))));
    }
}
