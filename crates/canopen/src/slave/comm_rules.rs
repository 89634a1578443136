//! The CiA 301 rules of the communication objects on SDO writes (see the table in the
//! [module documentation](super)), checked after the dictionary's own rules and before the
//! application's guard.

use crate::od::{ObjectDictionary, WriteGuard};
use crate::{AbortCode, NodeId, ObjectAccess};

/// The CiA 301 rules of the communication objects, then the application's guard.
pub(super) struct NodeAccess<'a, G: ?Sized> {
    pub(super) node: NodeId,
    pub(super) od: &'a mut ObjectDictionary,
    pub(super) guard: &'a mut G,
}

impl<G: WriteGuard + ?Sized> ObjectAccess for NodeAccess<'_, G> {
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, AbortCode> {
        self.od.read(index, sub, buf)
    }

    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        // The dictionary's own checks first, so the standard's order of abort codes holds.
        self.od.check_write(index, sub, data)?;
        communication_rules(self.node, self.od, index, sub, data)?;
        self.od.write_with(index, sub, data, self.guard)
    }
}

fn le_u32(data: &[u8]) -> u32 {
    let mut b = [0u8; 4];
    for (d, s) in b.iter_mut().zip(data) {
        *d = *s;
    }
    u32::from_le_bytes(b)
}

fn communication_rules(
    node: NodeId,
    od: &ObjectDictionary,
    index: u16,
    sub: u8,
    data: &[u8],
) -> Result<(), AbortCode> {
    let value = le_u32(data);
    match (index, sub) {
        (0x1003, 0) if value != 0 => Err(AbortCode::ValueRange),
        (0x1005, 0)
            if value & (1 << 30) != 0 || value & (1 << 29) != 0 || value & 0x1FFF_F800 != 0 =>
        {
            Err(AbortCode::ValueRange)
        }
        (0x1014, 0)
            if value & 0x7FF != 0x80 + u32::from(node.get()) || value & 0x3FFF_F800 != 0 =>
        {
            Err(AbortCode::ValueRange)
        }
        (0x1016, n) if n > 0 => {
            let new_node = (value >> 16) & 0xFF;
            if value & 0xFFFF == 0 || new_node == 0 || new_node > 127 {
                return Ok(());
            }
            let count = od.get_u8(0x1016, 0).unwrap_or(0);
            for other in 1..=count {
                if other == n {
                    continue;
                }
                let raw = od.get_u32(0x1016, other).unwrap_or(0);
                if raw & 0xFFFF != 0 && (raw >> 16) & 0xFF == new_node {
                    return Err(AbortCode::ParameterIncompatible);
                }
            }
            Ok(())
        }
        (0x1019, 0) => {
            if od.get_u32(0x1006, 0).unwrap_or(0) != 0 {
                Err(AbortCode::DeviceState)
            } else if value == 1 {
                Err(AbortCode::ValueRange)
            } else {
                Ok(())
            }
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn od() -> ObjectDictionary {
        ObjectDictionary::from_eds_str(
            include_str!("../../../../config/drive.eds"),
            NodeId::new(5).unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn little_endian_of_short_data_is_zero_extended() {
        assert_eq!(le_u32(&[0x34, 0x12]), 0x1234);
        assert_eq!(le_u32(&[]), 0);
    }

    #[test]
    fn sync_cob_id_must_be_an_11_bit_consumer() {
        let (n, od) = (NodeId::new(5).unwrap(), od());
        let w = |v: u32| communication_rules(n, &od, 0x1005, 0, &v.to_le_bytes());
        assert_eq!(w(0x80), Ok(()));
        assert_eq!(w(0x4000_0080), Err(AbortCode::ValueRange), "producer bit");
        assert_eq!(w(0x2000_0080), Err(AbortCode::ValueRange), "29-bit frame");
        assert_eq!(w(0x0000_0880), Err(AbortCode::ValueRange), "above 11 bits");
    }

    #[test]
    fn emcy_cob_id_stays_at_0x80_plus_node() {
        let (n, od) = (NodeId::new(5).unwrap(), od());
        let w = |v: u32| communication_rules(n, &od, 0x1014, 0, &v.to_le_bytes());
        assert_eq!(w(0x85), Ok(()));
        assert_eq!(w(0x8000_0085), Ok(()), "disabling is allowed");
        assert_eq!(w(0x86), Err(AbortCode::ValueRange));
    }

    #[test]
    fn sync_overflow_changes_only_while_sync_is_stopped() {
        let (n, mut od) = (NodeId::new(5).unwrap(), od());
        assert_eq!(
            communication_rules(n, &od, 0x1019, 0, &[1]),
            Err(AbortCode::ValueRange)
        );
        assert_eq!(communication_rules(n, &od, 0x1019, 0, &[4]), Ok(()));
        if od.contains(0x1006, 0) {
            od.set_u32(0x1006, 0, 1000).unwrap();
            assert_eq!(
                communication_rules(n, &od, 0x1019, 0, &[4]),
                Err(AbortCode::DeviceState)
            );
        }
    }
}
