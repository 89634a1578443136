//! The client (master) side of PDO configuration: the SDO write sequence of the CiA 301
//! 7.5.2.36 procedure, for the master to run through its SDO client.
//!
//! Order: (1) destroy the PDO (COB-ID with bit 31 set), (2) disable the mapping (count 0),
//! (3) write the entries, (4) enable the mapping (count n), (5) transmission type, inhibit
//! time, event timer, SYNC start value, (6) create the PDO (COB-ID with bit 31 clear). A
//! server following [`rules`](super::rules) accepts exactly this order.

use core::fmt;

use super::comm::{PdoCobId, TransmissionType};
use super::mapping::{CompiledMapping, MAX_MAPPED, MAX_PDO_BITS, MappingEntry, MappingError};
use super::{PdoId, PdoKind};
use crate::od::{DataType, ObjectDictionary};

/// One SDO download of the sequence: `data` to `index:sub` (at most 4 bytes: expedited).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct SdoWrite {
    pub index: u16,
    pub sub: u8,
    len: u8,
    bytes: [u8; 4],
}

impl SdoWrite {
    pub const fn u8(index: u16, sub: u8, v: u8) -> Self {
        SdoWrite {
            index,
            sub,
            len: 1,
            bytes: [v, 0, 0, 0],
        }
    }
    pub const fn u16(index: u16, sub: u8, v: u16) -> Self {
        let b = v.to_le_bytes();
        SdoWrite {
            index,
            sub,
            len: 2,
            bytes: [b[0], b[1], 0, 0],
        }
    }
    pub const fn u32(index: u16, sub: u8, v: u32) -> Self {
        SdoWrite {
            index,
            sub,
            len: 4,
            bytes: v.to_le_bytes(),
        }
    }
    /// The bytes to download (little endian).
    pub fn data(&self) -> &[u8] {
        &self.bytes[..self.len as usize]
    }
}

impl fmt::Debug for SdoWrite {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:04X}:{:02X} <- ", self.index, self.sub)?;
        match self.len {
            1 => write!(f, "0x{:02X}", self.bytes[0]),
            2 => write!(
                f,
                "0x{:04X}",
                u16::from_le_bytes([self.bytes[0], self.bytes[1]])
            ),
            _ => write!(f, "0x{:08X}", u32::from_le_bytes(self.bytes)),
        }
    }
}

/// Why a PDO configuration cannot be applied.
#[derive(Clone, Copy, PartialEq, Eq, Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    #[error("{pdo} is to be created with nothing mapped; map an object or leave bit 31 set")]
    EmptyValidPdo { pdo: PdoId },
    #[error("{pdo}: transmission type {tt} is reserved for this PDO kind")]
    TransmissionType { pdo: PdoId, tt: u8 },
    #[error("{pdo}: {what} exists for TPDOs only; set it to None")]
    TpdoOnly { pdo: PdoId, what: &'static str },
    #[error("{pdo}: the mapping totals {bits} bits; a PDO carries at most 64")]
    TooLong { pdo: PdoId, bits: u32 },
    #[error("{pdo}: more than 64 mapping entries")]
    TooManyEntries { pdo: PdoId },
    #[error("{pdo}: COB-ID {cob:?} has an 11-bit ID with bits 11..28 set or is restricted")]
    CobId { pdo: PdoId, cob: PdoCobId },
}

/// The configuration the master wants on one PDO of a device.
#[derive(Clone, PartialEq, Eq, Debug)]
pub struct PdoConfig {
    pub pdo: PdoId,
    /// The final COB-ID; bit 31 clear creates the PDO, set leaves it destroyed.
    pub cob_id: PdoCobId,
    pub transmission_type: TransmissionType,
    /// Inhibit time in 100 us (TPDO), written if `Some`.
    pub inhibit_time: Option<u16>,
    /// Event timer in ms (TPDO: period; RPDO: deadline), written if `Some`.
    pub event_timer: Option<u16>,
    /// SYNC start value (TPDO), written if `Some`.
    pub sync_start: Option<u8>,
    pub mapping: heapless::Vec<MappingEntry, MAX_MAPPED>,
}

impl PdoConfig {
    /// A configuration with no mapping and no optional parameters.
    pub fn new(pdo: PdoId, cob_id: PdoCobId, transmission_type: TransmissionType) -> Self {
        PdoConfig {
            pdo,
            cob_id,
            transmission_type,
            inhibit_time: None,
            event_timer: None,
            sync_start: None,
            mapping: heapless::Vec::new(),
        }
    }

    /// Append mapping entries.
    pub fn with_mapping(mut self, entries: &[MappingEntry]) -> Result<Self, ConfigError> {
        for &e in entries {
            self.mapping
                .push(e)
                .map_err(|_| ConfigError::TooManyEntries { pdo: self.pdo })?;
        }
        Ok(self)
    }

    /// Check the configuration before sending it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pdo = self.pdo;
        let tt = self.transmission_type;
        if !tt.allowed_for(pdo.kind) {
            return Err(ConfigError::TransmissionType {
                pdo,
                tt: tt.to_u8(),
            });
        }
        if pdo.kind == PdoKind::Rpdo {
            if self.inhibit_time.is_some() {
                return Err(ConfigError::TpdoOnly {
                    pdo,
                    what: "the inhibit time",
                });
            }
            if self.sync_start.is_some() {
                return Err(ConfigError::TpdoOnly {
                    pdo,
                    what: "the SYNC start value",
                });
            }
        }
        let bits: u32 = self.mapping.iter().map(|e| e.bits as u32).sum();
        if bits > MAX_PDO_BITS {
            return Err(ConfigError::TooLong { pdo, bits });
        }
        let cob = self.cob_id;
        if cob.can_id().is_none() || (cob.is_valid() && cob.is_restricted()) {
            return Err(ConfigError::CobId { pdo, cob });
        }
        if cob.is_valid() && self.mapping.is_empty() {
            return Err(ConfigError::EmptyValidPdo { pdo });
        }
        Ok(())
    }

    /// The SDO writes that apply this configuration, in the CiA 301 order (see the
    /// [module documentation](self)). Validate first: the sequence of an invalid
    /// configuration is refused by a conforming server.
    pub fn writes(&self) -> ReconfigWrites<'_> {
        ReconfigWrites {
            cfg: self,
            step: Step::Destroy,
        }
    }

    /// The single write that destroys `pdo` (COB-ID with bit 31 set).
    pub fn destroy(pdo: PdoId, cob_id: PdoCobId) -> SdoWrite {
        SdoWrite::u32(pdo.comm_index(), 1, cob_id.with_valid(false).raw())
    }

    /// The compiled mapping, with data types from `types` (e.g. the master's configuration).
    pub fn compile_typed(
        &self,
        mut types: impl FnMut(MappingEntry) -> Option<DataType>,
    ) -> Result<CompiledMapping, MappingError> {
        let mut typed = heapless::Vec::<(MappingEntry, DataType), MAX_MAPPED>::new();
        for &e in &self.mapping {
            let ty = types(e).ok_or(MappingError::NoObject {
                index: e.index,
                sub: e.sub,
            })?;
            let _ = typed.push((e, ty));
        }
        CompiledMapping::from_typed(typed)
    }

    /// The compiled mapping, validated against the device's dictionary (e.g. loaded from its
    /// EDS), exactly as the device will check it.
    pub fn compile(&self, od: &ObjectDictionary) -> Result<CompiledMapping, MappingError> {
        CompiledMapping::from_entries(od, self.pdo.kind, &self.mapping)
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Step {
    Destroy,
    ClearCount,
    Entry(u8),
    SetCount,
    TransmissionType,
    Inhibit,
    EventTimer,
    SyncStart,
    Create,
    Done,
}

/// Iterator over the [`SdoWrite`]s of a [`PdoConfig`]. Allocation-free.
#[derive(Clone, Debug)]
pub struct ReconfigWrites<'a> {
    cfg: &'a PdoConfig,
    step: Step,
}

impl Iterator for ReconfigWrites<'_> {
    type Item = SdoWrite;

    fn next(&mut self) -> Option<SdoWrite> {
        let c = self.cfg;
        let comm = c.pdo.comm_index();
        let map = c.pdo.mapping_index();
        loop {
            let (write, next) = match self.step {
                Step::Destroy => (Some(PdoConfig::destroy(c.pdo, c.cob_id)), Step::ClearCount),
                Step::ClearCount => (Some(SdoWrite::u8(map, 0, 0)), Step::Entry(0)),
                Step::Entry(i) => match c.mapping.get(i as usize) {
                    Some(e) => (Some(SdoWrite::u32(map, i + 1, e.raw())), Step::Entry(i + 1)),
                    None => (None, Step::SetCount),
                },
                Step::SetCount => {
                    let n = c.mapping.len() as u8;
                    (
                        (n > 0).then(|| SdoWrite::u8(map, 0, n)),
                        Step::TransmissionType,
                    )
                }
                Step::TransmissionType => (
                    Some(SdoWrite::u8(comm, 2, c.transmission_type.to_u8())),
                    Step::Inhibit,
                ),
                Step::Inhibit => (
                    c.inhibit_time.map(|v| SdoWrite::u16(comm, 3, v)),
                    Step::EventTimer,
                ),
                Step::EventTimer => (
                    c.event_timer.map(|v| SdoWrite::u16(comm, 5, v)),
                    Step::SyncStart,
                ),
                Step::SyncStart => (c.sync_start.map(|v| SdoWrite::u8(comm, 6, v)), Step::Create),
                Step::Create => (
                    c.cob_id
                        .is_valid()
                        .then(|| SdoWrite::u32(comm, 1, c.cob_id.raw())),
                    Step::Done,
                ),
                Step::Done => return None,
            };
            self.step = next;
            if write.is_some() {
                return write;
            }
        }
    }
}
