//! Process data objects (CiA 301 7.2.2, 7.5.2.35-38).
//!
//! - [`comm`]: communication records (COB-ID, transmission type, inhibit time, event timer,
//!   SYNC start value).
//! - [`mapping`]: mapping records and their [`CompiledMapping`] form.
//! - [`codec`]: bit-packed little-endian encoding and decoding by a compiled mapping.
//! - [`rules`]: the server-side rules of PDO (re)configuration, enforced by the object
//!   dictionary's write path; see the table there for the abort codes.
//! - [`reconfig`]: the client-side SDO write sequence that reconfigures a PDO.
//! - [`engine`]: the device-side TPDO producer and RPDO consumer.
//!
//! Master side, the gateway encodes RPDOs and decodes TPDOs with the [`CompiledMapping`] of
//! the [`PdoConfig`] it wrote to the drive:
//!
//! ```
//! use canopen::od::{DataType, Value};
//! use canopen::pdo::{MappingEntry, PdoCobId, PdoConfig, PdoId, TransmissionType};
//!
//! let cfg = PdoConfig::new(PdoId::rpdo(1), PdoCobId::from_raw(0x201), TransmissionType::SyncCyclic(1))
//!     .with_mapping(&[MappingEntry::new(0x6040, 0, 16), MappingEntry::new(0x60FF, 0, 32)])?;
//! cfg.validate()?;
//! let writes: Vec<_> = cfg.writes().map(|w| (w.index, w.sub)).collect();
//! assert_eq!(writes[0], (0x1400, 1)); // destroy first ...
//! assert_eq!(writes.last(), Some(&(0x1400, 1))); // ... create last
//!
//! let rpdo1 = cfg.compile_typed(|e| match e.index {
//!     0x6040 => Some(DataType::Unsigned16),
//!     _ => Some(DataType::Integer32),
//! })?;
//! let id = cfg.cob_id.can_id().unwrap();
//! let frame = rpdo1.encode_frame(id, &[Value::U16(0x000F), Value::I32(1000)])?;
//! assert_eq!(frame.data(), &[0x0F, 0x00, 0xE8, 0x03, 0x00, 0x00]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod codec;
pub mod comm;
pub mod engine;
pub mod mapping;
pub mod reconfig;
pub mod rules;

use core::fmt;

pub use codec::CodecError;
pub use comm::{CommParams, PdoCobId, TransmissionType};
pub use engine::{PdoEngine, PdoEvent};
pub use mapping::{
    CompiledMapping, Field, FieldMask, MAX_MAPPED, MAX_PDO_BITS, MappingEntry, MappingError,
};
pub use reconfig::{ConfigError, PdoConfig, ReconfigWrites, SdoWrite};

use crate::node::NodeId;

/// Receive or transmit, from the point of view of the device that holds the parameters.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Debug)]
pub enum PdoKind {
    /// Receive PDO: consumed by the device (the master's output).
    Rpdo,
    /// Transmit PDO: produced by the device (the master's input).
    Tpdo,
}

impl PdoKind {
    /// Index of the first communication record: 0x1400 (RPDO), 0x1800 (TPDO).
    pub const fn comm_base(self) -> u16 {
        match self {
            PdoKind::Rpdo => 0x1400,
            PdoKind::Tpdo => 0x1800,
        }
    }
    /// Index of the first mapping record: 0x1600 (RPDO), 0x1A00 (TPDO).
    pub const fn mapping_base(self) -> u16 {
        self.comm_base() + 0x200
    }
}

/// Which parameter record of a PDO an index addresses.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum PdoParam {
    Communication,
    Mapping,
}

/// One PDO of a device: kind and number, 1..=512.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PdoId {
    pub kind: PdoKind,
    number: u16,
}

impl PdoId {
    /// `None` unless `number` is in 1..=512.
    pub const fn new(kind: PdoKind, number: u16) -> Option<PdoId> {
        if number >= 1 && number <= 512 {
            Some(PdoId { kind, number })
        } else {
            None
        }
    }
    /// RPDO `number` (1..=512; out-of-range numbers clamp).
    pub const fn rpdo(number: u16) -> PdoId {
        PdoId {
            kind: PdoKind::Rpdo,
            number: clamp(number),
        }
    }
    /// TPDO `number` (1..=512; out-of-range numbers clamp).
    pub const fn tpdo(number: u16) -> PdoId {
        PdoId {
            kind: PdoKind::Tpdo,
            number: clamp(number),
        }
    }
    /// The PDO number, 1..=512.
    pub const fn number(self) -> u16 {
        self.number
    }
    /// Index of the communication record.
    pub const fn comm_index(self) -> u16 {
        self.kind.comm_base() + self.number - 1
    }
    /// Index of the mapping record.
    pub const fn mapping_index(self) -> u16 {
        self.kind.mapping_base() + self.number - 1
    }
    /// The PDO and record addressed by an index in 0x1400..=0x1BFF.
    pub const fn from_index(index: u16) -> Option<(PdoId, PdoParam)> {
        let (kind, param, base) = match index {
            0x1400..=0x15FF => (PdoKind::Rpdo, PdoParam::Communication, 0x1400),
            0x1600..=0x17FF => (PdoKind::Rpdo, PdoParam::Mapping, 0x1600),
            0x1800..=0x19FF => (PdoKind::Tpdo, PdoParam::Communication, 0x1800),
            0x1A00..=0x1BFF => (PdoKind::Tpdo, PdoParam::Mapping, 0x1A00),
            _ => return None,
        };
        Some((
            PdoId {
                kind,
                number: index - base + 1,
            },
            param,
        ))
    }
    /// The default COB-ID of the predefined connection set (CiA 301 7.3.5) for PDOs 1..=4:
    /// TPDOn 0x180/0x280/0x380/0x480 + node ID, RPDOn 0x200/0x300/0x400/0x500 + node ID.
    pub const fn default_cob_id(self, node: NodeId) -> Option<PdoCobId> {
        if self.number > 4 {
            return None;
        }
        let base = match self.kind {
            PdoKind::Tpdo => 0x180,
            PdoKind::Rpdo => 0x200,
        } + (self.number - 1) * 0x100;
        Some(PdoCobId::from_raw((base + node.get() as u16) as u32))
    }
}

const fn clamp(n: u16) -> u16 {
    if n < 1 {
        1
    } else if n > 512 {
        512
    } else {
        n
    }
}

impl fmt::Debug for PdoId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            PdoKind::Rpdo => write!(f, "RPDO{}", self.number),
            PdoKind::Tpdo => write!(f, "TPDO{}", self.number),
        }
    }
}

impl fmt::Display for PdoId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}
