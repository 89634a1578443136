//! PDO mapping parameters (CiA 301 7.5.2.36 RPDO, 7.5.2.38 TPDO) and their compiled form.
//!
//! A mapping record holds at sub-index 0 the number of mapped objects and at sub-indices
//! 1..=64 one UNSIGNED32 entry each: `index << 16 | sub-index << 8 | length in bits`.
//! [`CompiledMapping`] turns those entries into bit offsets, lengths, data types and (on the
//! device) resolved [`EntryHandle`]s once, so per-cycle encoding and decoding is a few
//! shifts per object and never allocates.

use super::{PdoId, PdoKind};
use crate::abort::AbortCode;
use crate::od::{DataType, EntryHandle, ObjectDictionary, OdError};

/// Most objects one PDO can map (sub-indices 1..=64, one bit each).
pub const MAX_MAPPED: usize = 64;

/// Most bits a classical CAN PDO carries.
pub const MAX_PDO_BITS: u32 = 64;

/// One mapping entry: which object, and how many bits of it.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub struct MappingEntry {
    pub index: u16,
    pub sub: u8,
    /// Length in bits.
    pub bits: u8,
}

impl MappingEntry {
    pub const fn new(index: u16, sub: u8, bits: u8) -> Self {
        MappingEntry { index, sub, bits }
    }
    /// Decode the UNSIGNED32 stored in the mapping record.
    pub const fn from_raw(raw: u32) -> Self {
        MappingEntry {
            index: (raw >> 16) as u16,
            sub: (raw >> 8) as u8,
            bits: raw as u8,
        }
    }
    /// The UNSIGNED32 stored in the mapping record.
    pub const fn raw(self) -> u32 {
        (self.index as u32) << 16 | (self.sub as u32) << 8 | self.bits as u32
    }
    /// Whether the entry names a data type definition (0x0001..=0x0007, sub-index 0): a
    /// dummy entry that skips bits of an RPDO (CiA 301 7.4.8.2).
    pub const fn is_dummy(self) -> bool {
        matches!(self.index, 0x0001..=0x0007) && self.sub == 0
    }
}

/// Why a mapping is not acceptable. Each maps to the SDO abort code CiA 301 7.5.2.36
/// prescribes for the mapping procedure.
#[derive(Clone, Copy, PartialEq, Eq, Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MappingError {
    #[error("{count} mapping entries; a PDO maps at most 64 objects")]
    TooManyEntries { count: usize },
    #[error("the mapped objects total {bits} bits; a PDO carries at most 64")]
    TooLong { bits: u32 },
    #[error("mapped object 0x{index:04X}:{sub} does not exist")]
    NoObject { index: u16, sub: u8 },
    #[error(
        "0x{index:04X}:{sub} cannot be mapped into this PDO (not PDO-mappable, wrong access \
         direction, or not a number)"
    )]
    CannotMap { index: u16, sub: u8 },
    #[error("0x{index:04X}:{sub} is mapped with {bits} bits, but its data type has {expected}")]
    Length {
        index: u16,
        sub: u8,
        bits: u8,
        expected: u8,
    },
    #[error("the mapping object 0x{index:04X} is missing or malformed")]
    NoMappingObject { index: u16 },
    #[error(
        "the communication record 0x{index:04X} is malformed: :01 must be UNSIGNED32, :02 and \
         :06 UNSIGNED8, :03 and :05 UNSIGNED16"
    )]
    CommRecord { index: u16 },
}

impl MappingError {
    /// The SDO abort code: 0x06020000 for a missing object, 0x06040041 for an object that
    /// cannot be mapped (length mismatch included), 0x06040042 for too many or too long.
    pub const fn abort_code(self) -> AbortCode {
        match self {
            MappingError::TooManyEntries { .. } | MappingError::TooLong { .. } => {
                AbortCode::MappingTooLong
            }
            MappingError::NoObject { .. } | MappingError::NoMappingObject { .. } => {
                AbortCode::NoObject
            }
            MappingError::CannotMap { .. } | MappingError::Length { .. } => AbortCode::CannotMap,
            MappingError::CommRecord { .. } => AbortCode::ParameterIncompatible,
        }
    }
}

impl From<MappingError> for AbortCode {
    fn from(e: MappingError) -> AbortCode {
        e.abort_code()
    }
}

/// One mapped object in a compiled mapping.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct Field {
    pub(crate) entry: MappingEntry,
    pub(crate) offset: u8,
    pub(crate) data_type: DataType,
    pub(crate) target: Option<EntryHandle>,
}

impl Field {
    /// The mapping entry.
    pub const fn entry(&self) -> MappingEntry {
        self.entry
    }
    /// Bit offset in the PDO payload (bit 0 = least significant bit of byte 0).
    pub const fn offset(&self) -> u8 {
        self.offset
    }
    /// Length in bits.
    pub const fn bits(&self) -> u8 {
        self.entry.bits
    }
    /// Data type used to interpret the bits.
    pub const fn data_type(&self) -> DataType {
        self.data_type
    }
    /// A dummy entry: bits skipped on reception, zero on transmission.
    pub const fn is_dummy(&self) -> bool {
        self.target.is_none() && self.entry.is_dummy()
    }
    /// The object dictionary entry this field reads or writes (device side).
    pub const fn target(&self) -> Option<EntryHandle> {
        self.target
    }
}

/// A set of fields of one compiled mapping, bit `i` = field `i`.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default, Debug)]
pub struct FieldMask(pub u64);

impl FieldMask {
    pub const EMPTY: FieldMask = FieldMask(0);
    pub const fn contains(self, field: usize) -> bool {
        field < 64 && self.0 & (1 << field) != 0
    }
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }
    pub(crate) fn insert(&mut self, field: usize) {
        if field < 64 {
            self.0 |= 1 << field;
        }
    }
    /// The field numbers in the set, increasing.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        (0..64).filter(move |&i| self.contains(i))
    }
}

/// A mapping compiled for encoding and decoding: fields with offsets, lengths and types.
///
/// Master side, build it from the mapping the master configured
/// ([`from_typed`](Self::from_typed), or [`from_entries`](Self::from_entries) against an
/// object dictionary loaded from the device's EDS). Device side, the
/// [`PdoEngine`](super::PdoEngine) builds it from the device's own object dictionary
/// ([`read`](Self::read)).
#[derive(Clone, PartialEq, Eq, Debug, Default)]
pub struct CompiledMapping {
    pub(crate) fields: heapless::Vec<Field, MAX_MAPPED>,
    pub(crate) bits: u8,
}

impl CompiledMapping {
    /// The empty mapping.
    pub const fn new() -> Self {
        CompiledMapping {
            fields: heapless::Vec::new(),
            bits: 0,
        }
    }

    /// Compile entries whose data types the caller knows (e.g. from its configuration).
    /// Each entry's length must be 1..=the type's bits (reals: exactly 32 or 64); shorter
    /// integer fields are truncated on encoding and sign- or zero-extended on decoding.
    pub fn from_typed(
        entries: impl IntoIterator<Item = (MappingEntry, DataType)>,
    ) -> Result<Self, MappingError> {
        let mut m = CompiledMapping::new();
        for (entry, data_type) in entries {
            let MappingEntry { index, sub, bits } = entry;
            let expected = data_type
                .bits()
                .ok_or(MappingError::CannotMap { index, sub })?;
            let ok = if data_type.is_real() {
                bits == expected
            } else {
                (1..=expected).contains(&bits)
            };
            if !ok {
                return Err(MappingError::Length {
                    index,
                    sub,
                    bits,
                    expected,
                });
            }
            m.push(Field {
                entry,
                offset: 0,
                data_type,
                target: None,
            })?;
        }
        Ok(m)
    }

    /// Compile entries against an object dictionary: each must exist (0x06020000), be
    /// PDO-mappable in the direction of `kind` (readable for a TPDO, writable for an RPDO;
    /// 0x06040041) and be mapped with its type's length (BOOLEAN: 1..=8 bits); dummy
    /// entries are accepted in RPDOs when the dictionary supports them. Fields carry handles
    /// into `od`.
    pub fn from_entries(
        od: &ObjectDictionary,
        kind: PdoKind,
        entries: &[MappingEntry],
    ) -> Result<Self, MappingError> {
        let mut m = CompiledMapping::new();
        for &entry in entries {
            let (data_type, target) = validate_entry(od, kind, entry)?;
            m.push(Field {
                entry,
                offset: 0,
                data_type,
                target,
            })?;
        }
        Ok(m)
    }

    /// Read and compile the active mapping of `pdo` (sub-index 0 entries) from `od`.
    pub fn read(od: &ObjectDictionary, pdo: PdoId) -> Result<Self, MappingError> {
        let index = pdo.mapping_index();
        let bad = |_: OdError| MappingError::NoMappingObject { index };
        let count = od.get_u8(index, 0).map_err(bad)? as usize;
        if count > MAX_MAPPED {
            return Err(MappingError::TooManyEntries { count });
        }
        let mut entries = [MappingEntry::new(0, 0, 0); MAX_MAPPED];
        for (i, slot) in entries.iter_mut().enumerate().take(count) {
            *slot = MappingEntry::from_raw(od.get_u32(index, i as u8 + 1).map_err(bad)?);
        }
        Self::from_entries(od, pdo.kind, &entries[..count])
    }

    fn push(&mut self, mut field: Field) -> Result<(), MappingError> {
        let total = self.bits as u32 + field.entry.bits as u32;
        if total > MAX_PDO_BITS {
            return Err(MappingError::TooLong { bits: total });
        }
        field.offset = self.bits;
        self.fields
            .push(field)
            .map_err(|_| MappingError::TooManyEntries {
                count: MAX_MAPPED + 1,
            })?;
        self.bits = total as u8;
        Ok(())
    }

    /// The fields, in PDO order.
    pub fn fields(&self) -> &[Field] {
        &self.fields
    }
    /// Number of mapped objects.
    pub fn len(&self) -> usize {
        self.fields.len()
    }
    pub fn is_empty(&self) -> bool {
        self.fields.is_empty()
    }
    /// Total mapped bits.
    pub fn bits(&self) -> u8 {
        self.bits
    }
    /// The PDO length in bytes (total bits rounded up).
    pub fn byte_len(&self) -> usize {
        (self.bits as usize).div_ceil(8)
    }
    /// The mapping entries, in PDO order.
    pub fn entries(&self) -> impl Iterator<Item = MappingEntry> + '_ {
        self.fields.iter().map(|f| f.entry)
    }
    /// The field mapping `index:sub`, if any.
    pub fn position(&self, index: u16, sub: u8) -> Option<usize> {
        self.fields
            .iter()
            .position(|f| f.entry.index == index && f.entry.sub == sub)
    }
    /// The (index, sub-index) of the fields in `mask`.
    pub fn objects(&self, mask: FieldMask) -> impl Iterator<Item = (u16, u8)> + '_ {
        mask.iter()
            .filter_map(|i| self.fields.get(i))
            .map(|f| (f.entry.index, f.entry.sub))
    }
}

/// Check one mapping entry against the object dictionary (CiA 301 7.5.2.36 step c).
pub(crate) fn validate_entry(
    od: &ObjectDictionary,
    kind: PdoKind,
    entry: MappingEntry,
) -> Result<(DataType, Option<EntryHandle>), MappingError> {
    let MappingEntry { index, sub, bits } = entry;
    let check_len = |ty: DataType| -> Result<(), MappingError> {
        let expected = ty.bits().ok_or(MappingError::CannotMap { index, sub })?;
        let ok = match ty {
            DataType::Boolean => (1..=8).contains(&bits),
            _ => bits == expected,
        };
        if ok {
            Ok(())
        } else {
            Err(MappingError::Length {
                index,
                sub,
                bits,
                expected,
            })
        }
    };
    if entry.is_dummy() && kind == PdoKind::Rpdo && od.dummy_supported(index) {
        let ty = DataType::from_code(index);
        check_len(ty)?;
        return Ok((ty, None));
    }
    let handle = od
        .handle(index, sub)
        .map_err(|_| MappingError::NoObject { index, sub })?;
    let e = od.entry_internal(handle);
    let direction_ok = match kind {
        PdoKind::Tpdo => e.access.readable(),
        PdoKind::Rpdo => e.access.writable(),
    };
    if !e.pdo_mappable || !direction_ok || !e.data_type.is_numeric() {
        return Err(MappingError::CannotMap { index, sub });
    }
    check_len(e.data_type)?;
    Ok((e.data_type, Some(handle)))
}
