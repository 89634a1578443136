//! PDO communication parameters (CiA 301 7.5.2.35 RPDO, 7.5.2.37 TPDO): COB-ID, transmission
//! type, inhibit time, event timer and SYNC start value.

use core::fmt;

use super::PdoId;
use crate::frame::CanId;
use crate::od::{ObjectDictionary, OdError};
use crate::time::Duration;

/// The COB-ID entry of a PDO communication record (sub-index 1, CiA 301 table 70/72).
///
/// Bit 31: 0 = PDO exists (valid), 1 = does not exist; bit 30: 0 = RTR allowed, 1 = no RTR
/// (TPDO only); bit 29: 0 = 11-bit CAN-ID, 1 = 29-bit; bits 28..0: the CAN-ID.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct PdoCobId(u32);

impl PdoCobId {
    /// Bit 31: the PDO does not exist.
    pub const INVALID: u32 = 1 << 31;
    /// Bit 30: no RTR allowed on this PDO.
    pub const NO_RTR: u32 = 1 << 30;
    /// Bit 29: 29-bit CAN-ID.
    pub const EXTENDED: u32 = 1 << 29;

    /// From the raw UNSIGNED32.
    pub const fn from_raw(raw: u32) -> Self {
        PdoCobId(raw)
    }
    /// A COB-ID for `id`, valid or not, with RTR allowed.
    pub const fn new(id: CanId, valid: bool) -> Self {
        let raw = match id {
            CanId::Standard(s) => (s & 0x7FF) as u32,
            CanId::Extended(e) => (e & 0x1FFF_FFFF) | Self::EXTENDED,
        };
        PdoCobId(if valid { raw } else { raw | Self::INVALID })
    }
    /// The raw UNSIGNED32.
    pub const fn raw(self) -> u32 {
        self.0
    }
    /// Bit 31 clear: the PDO exists.
    pub const fn is_valid(self) -> bool {
        self.0 & Self::INVALID == 0
    }
    /// Bit 30 clear: remote requests are answered (TPDO).
    pub const fn rtr_allowed(self) -> bool {
        self.0 & Self::NO_RTR == 0
    }
    /// Bit 29 set: 29-bit identifier.
    pub const fn is_extended(self) -> bool {
        self.0 & Self::EXTENDED != 0
    }
    /// The CAN identifier; `None` for an 11-bit COB-ID with any of bits 11..28 set.
    pub const fn can_id(self) -> Option<CanId> {
        if self.is_extended() {
            Some(CanId::Extended(self.0 & 0x1FFF_FFFF))
        } else if self.0 & 0x1FFF_F800 != 0 {
            None
        } else {
            Some(CanId::Standard((self.0 & 0x7FF) as u16))
        }
    }
    /// The same COB-ID with bit 31 set (`valid == false`) or cleared.
    pub const fn with_valid(self, valid: bool) -> Self {
        PdoCobId(if valid {
            self.0 & !Self::INVALID
        } else {
            self.0 | Self::INVALID
        })
    }
    /// The same COB-ID with bit 30 cleared (`allowed`) or set.
    pub const fn with_rtr(self, allowed: bool) -> Self {
        PdoCobId(if allowed {
            self.0 & !Self::NO_RTR
        } else {
            self.0 | Self::NO_RTR
        })
    }
    /// Whether bits 0..29 (frame format and CAN-ID) are equal: what CiA 301 forbids
    /// changing while the PDO exists.
    pub const fn same_identifier(self, other: PdoCobId) -> bool {
        (self.0 ^ other.0) & 0x3FFF_FFFF == 0
    }
    /// Whether the CAN-ID is one CiA 301 7.3.5 (table 43) restricts from use by PDOs:
    /// 0x000, 0x001-0x07F, 0x101-0x180, 0x581-0x5FF, 0x601-0x67F, 0x6E0-0x6FF,
    /// 0x701-0x77F, 0x780-0x7FF. 29-bit identifiers are never restricted.
    pub const fn is_restricted(self) -> bool {
        if self.is_extended() {
            return false;
        }
        matches!(
            self.0 & 0x7FF,
            0x000..=0x07F
                | 0x101..=0x180
                | 0x581..=0x5FF
                | 0x601..=0x67F
                | 0x6E0..=0x6FF
                | 0x701..=0x7FF
        )
    }
}

impl fmt::Debug for PdoCobId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "COB-ID 0x{:08X}", self.0)
    }
}

impl fmt::Display for PdoCobId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

/// Transmission type (sub-index 2, CiA 301 7.5.2.35 table 71 / 7.5.2.37 table 73).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum TransmissionType {
    /// 0: synchronous, acyclic. TPDO: sent at the SYNC after an application event.
    /// RPDO: applied at the next SYNC.
    SyncAcyclic,
    /// 1..=240: synchronous, every n-th SYNC. RPDO: applied at the next SYNC.
    SyncCyclic(u8),
    /// 252: TPDO sampled at SYNC, sent on RTR only.
    SyncRtr,
    /// 253: TPDO sampled and sent on RTR only.
    EventRtr,
    /// 254: event-driven, manufacturer-specific event.
    EventManufacturer,
    /// 255: event-driven, device-profile event.
    EventProfile,
    /// 241..=251: reserved.
    Reserved(u8),
}

impl TransmissionType {
    pub const fn from_u8(v: u8) -> Self {
        match v {
            0 => TransmissionType::SyncAcyclic,
            1..=240 => TransmissionType::SyncCyclic(v),
            252 => TransmissionType::SyncRtr,
            253 => TransmissionType::EventRtr,
            254 => TransmissionType::EventManufacturer,
            255 => TransmissionType::EventProfile,
            r => TransmissionType::Reserved(r),
        }
    }
    pub const fn to_u8(self) -> u8 {
        match self {
            TransmissionType::SyncAcyclic => 0,
            TransmissionType::SyncCyclic(n) | TransmissionType::Reserved(n) => n,
            TransmissionType::SyncRtr => 252,
            TransmissionType::EventRtr => 253,
            TransmissionType::EventManufacturer => 254,
            TransmissionType::EventProfile => 255,
        }
    }
    /// Types 0..=240: tied to SYNC.
    pub const fn is_synchronous(self) -> bool {
        matches!(
            self,
            TransmissionType::SyncAcyclic | TransmissionType::SyncCyclic(_)
        )
    }
    /// Types 254 and 255: inhibit time and event timer apply.
    pub const fn is_event_driven(self) -> bool {
        matches!(
            self,
            TransmissionType::EventManufacturer | TransmissionType::EventProfile
        )
    }
    /// Whether CiA 301 allows this type for `kind`: TPDO 0..=240, 252..=255;
    /// RPDO 0..=240, 254, 255.
    pub const fn allowed_for(self, kind: super::PdoKind) -> bool {
        match self {
            TransmissionType::Reserved(_) => false,
            TransmissionType::SyncRtr | TransmissionType::EventRtr => {
                matches!(kind, super::PdoKind::Tpdo)
            }
            _ => true,
        }
    }
}

/// The communication record of one PDO, as stored in 0x1400+ / 0x1800+.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct CommParams {
    /// Sub-index 1.
    pub cob_id: PdoCobId,
    /// Sub-index 2.
    pub transmission_type: TransmissionType,
    /// Sub-index 3, in multiples of 100 us (0 = none); event-driven TPDOs only.
    pub inhibit_time: u16,
    /// Sub-index 5, in ms (0 = off). TPDO: period of the event timer (types 254/255);
    /// RPDO: deadline monitoring.
    pub event_timer: u16,
    /// Sub-index 6 (TPDO): the SYNC counter value of the first SYNC counted (0 = not used).
    pub sync_start: u8,
}

impl CommParams {
    /// Read the communication record of `pdo` from the object dictionary. Missing optional
    /// sub-indices (3, 5, 6) read as 0; sub-indices 1 and 2 are required.
    pub fn read(od: &ObjectDictionary, pdo: PdoId) -> Result<Self, OdError> {
        let index = pdo.comm_index();
        let opt_u16 = |sub| match od.get_u16(index, sub) {
            Err(OdError::NoSubIndex { .. }) => Ok(0),
            other => other,
        };
        Ok(CommParams {
            cob_id: PdoCobId::from_raw(od.get_u32(index, 1)?),
            transmission_type: TransmissionType::from_u8(od.get_u8(index, 2)?),
            inhibit_time: opt_u16(3)?,
            event_timer: opt_u16(5)?,
            sync_start: match od.get_u8(index, 6) {
                Err(OdError::NoSubIndex { .. }) => 0,
                other => other?,
            },
        })
    }

    /// The inhibit time as a duration.
    pub const fn inhibit(&self) -> Duration {
        Duration::from_micros(self.inhibit_time as u64 * 100)
    }

    /// The event timer period, `None` when disabled.
    pub const fn event_period(&self) -> Option<Duration> {
        if self.event_timer == 0 {
            None
        } else {
            Some(Duration::from_millis(self.event_timer as u64))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cob_id_bits() {
        let c = PdoCobId::from_raw(0x8000_0181);
        assert!(!c.is_valid());
        assert!(c.rtr_allowed());
        assert_eq!(c.can_id(), Some(CanId::Standard(0x181)));
        assert_eq!(c.with_valid(true).raw(), 0x181);
        assert!(PdoCobId::from_raw(0x4000_0181).same_identifier(PdoCobId::from_raw(0x181)));
        assert!(!PdoCobId::from_raw(0x182).same_identifier(PdoCobId::from_raw(0x181)));
        assert_eq!(PdoCobId::from_raw(0x0000_1181).can_id(), None);
        let e = PdoCobId::new(CanId::Extended(0x1234567), true);
        assert_eq!(e.raw(), 0x2123_4567);
        assert!(PdoCobId::from_raw(0x581).is_restricted());
        assert!(!PdoCobId::from_raw(0x181).is_restricted());
        assert!(!PdoCobId::from_raw(0x080).is_restricted());
    }

    #[test]
    fn transmission_types() {
        for v in 0..=255u8 {
            assert_eq!(TransmissionType::from_u8(v).to_u8(), v);
        }
        use super::super::PdoKind;
        assert!(!TransmissionType::SyncRtr.allowed_for(PdoKind::Rpdo));
        assert!(TransmissionType::SyncRtr.allowed_for(PdoKind::Tpdo));
        assert!(!TransmissionType::from_u8(241).allowed_for(PdoKind::Tpdo));
    }
}
