//! The server side of PDO configuration: what the object dictionary's write path enforces
//! for 0x1400..=0x1BFF once [`VALIDATOR`] is registered ([`ObjectDictionary::add_validator`];
//! [`ObjectDictionary::from_eds`] does), i.e. exactly what an SDO server answers
//! (CiA 301 7.5.2.35-38).
//!
//! | write | refused when | abort code |
//! |---|---|---|
//! | comm :01 COB-ID | PDO exists and bits 0..29 change | 0x06090030 value range |
//! | comm :01 COB-ID | 11-bit ID with bits 11..28 set, or a restricted CAN-ID (CiA 301 7.3.5) made valid | 0x06090030 |
//! | comm :01 COB-ID | creating (clearing bit 31) a PDO whose mapping count is 0 | 0x06040043 parameter incompatibility |
//! | comm :02 transmission type | reserved type (241..=251; 252/253 for RPDOs) | 0x06090030 |
//! | comm :03 inhibit, :06 SYNC start | PDO exists and the value changes | 0x06090030 |
//! | mapping :00..:40 | PDO exists (COB-ID bit 31 clear) | 0x08000022 device state |
//! | mapping :01..:40 | mapping count (:00) is not 0 | 0x08000022 |
//! | mapping :01..:40 | object missing / not mappable or wrong length | 0x06020000 / 0x06040041 |
//! | mapping :00 = n > 0 | entry 1..n missing / not mappable / total > 64 bits or n too large | 0x06020000 / 0x06040041 / 0x06040042 |
//!
//! Destroying a PDO (setting bit 31) is always accepted, whatever the other bits say.
//!
//! Choices where CiA 301 leaves room: mapping writes to an existing PDO are refused with
//! 0x08000022 (the state of the PDO, not the value, is the problem); creating an empty PDO
//! is refused with 0x06040043, since a PDO with nothing mapped has no defined content. The
//! event timer (:05) and transmission type (:02) may change while the PDO exists. Entries
//! with value 0 may be written (clearing an entry) and are checked when the count is set.

use super::comm::{PdoCobId, TransmissionType};
use super::mapping::{MAX_MAPPED, MAX_PDO_BITS, MappingEntry, validate_entry};
use super::{PdoId, PdoParam};
use crate::abort::AbortCode;
use crate::od::{ObjectDictionary, Value, WriteRequest, WriteValidator};

/// The PDO parameter rules as a write hook of the object dictionary.
pub const VALIDATOR: WriteValidator = WriteValidator {
    indices: 0x1400..=0x1BFF,
    check: check_request,
};

fn check_request(od: &ObjectDictionary, r: &WriteRequest<'_>) -> Result<(), AbortCode> {
    check_write(od, r.index, r.sub, r.value)
}

/// Check a network write to a PDO parameter; `value` is the decoded new value.
fn check_write(
    od: &ObjectDictionary,
    index: u16,
    sub: u8,
    value: Option<Value>,
) -> Result<(), AbortCode> {
    let (Some((pdo, param)), Some(value)) = (PdoId::from_index(index), value) else {
        return Ok(());
    };
    let Some(new) = value.as_u64() else {
        return Ok(());
    };
    let current_cob = od.get_u32(pdo.comm_index(), 1).ok().map(PdoCobId::from_raw);
    let exists = current_cob.is_some_and(|c| c.is_valid());
    match param {
        PdoParam::Communication => check_comm(od, pdo, sub, new, current_cob),
        PdoParam::Mapping => {
            if exists {
                return Err(AbortCode::DeviceState);
            }
            if sub == 0 {
                check_count(od, pdo, new)
            } else {
                if od.get_u8(index, 0).unwrap_or(0) != 0 {
                    return Err(AbortCode::DeviceState);
                }
                if new == 0 {
                    return Ok(());
                }
                validate_entry(od, pdo.kind, MappingEntry::from_raw(new as u32))
                    .map(|_| ())
                    .map_err(AbortCode::from)
            }
        }
    }
}

fn check_comm(
    od: &ObjectDictionary,
    pdo: PdoId,
    sub: u8,
    new: u64,
    current: Option<PdoCobId>,
) -> Result<(), AbortCode> {
    let index = pdo.comm_index();
    let exists = current.is_some_and(|c| c.is_valid());
    let unchanged = od.value(index, sub).ok().and_then(Value::as_u64) == Some(new);
    match sub {
        1 => {
            let cob = PdoCobId::from_raw(new as u32);
            if !cob.is_extended() && new & 0x1FFF_F800 != 0 {
                return Err(AbortCode::ValueRange);
            }
            if !cob.is_valid() {
                return Ok(());
            }
            if cob.is_restricted() {
                return Err(AbortCode::ValueRange);
            }
            match current {
                Some(cur) if cur.is_valid() => {
                    if cur.same_identifier(cob) {
                        Ok(())
                    } else {
                        Err(AbortCode::ValueRange)
                    }
                }
                _ => {
                    let count = od.get_u8(pdo.mapping_index(), 0);
                    if count == Ok(0) {
                        Err(AbortCode::ParameterIncompatible)
                    } else {
                        Ok(())
                    }
                }
            }
        }
        2 => {
            if TransmissionType::from_u8(new as u8).allowed_for(pdo.kind) {
                Ok(())
            } else {
                Err(AbortCode::ValueRange)
            }
        }
        3 | 6 if exists && !unchanged => Err(AbortCode::ValueRange),
        _ => Ok(()),
    }
}

fn check_count(od: &ObjectDictionary, pdo: PdoId, n: u64) -> Result<(), AbortCode> {
    if n == 0 {
        return Ok(());
    }
    let index = pdo.mapping_index();
    if n as usize > MAX_MAPPED || !od.contains(index, n as u8) {
        return Err(AbortCode::MappingTooLong);
    }
    let mut bits = 0u32;
    for sub in 1..=n as u8 {
        let raw = od.get_u32(index, sub).map_err(|_| AbortCode::NoObject)?;
        let entry = MappingEntry::from_raw(raw);
        validate_entry(od, pdo.kind, entry)?;
        bits += entry.bits as u32;
    }
    if bits > MAX_PDO_BITS {
        Err(AbortCode::MappingTooLong)
    } else {
        Ok(())
    }
}
