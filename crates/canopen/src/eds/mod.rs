//! CiA 306 electronic data sheet (EDS/DCF) loader: above the object dictionary ([`crate::od`])
//! and the PDO module, whose default mappings it checks.
//!
//! The format is INI-like (CiA 306 4.3): `[Section]` headers, `Key=Value` lines and comment
//! lines starting with `;`. Keys are matched ignoring ASCII case. The loader reads:
//!
//! - `[FileInfo]` (kept as text), `[DeviceInfo]` (parsed into [`DeviceInfo`]),
//!   `[DummyUsage]` (`Dummy0001`..`Dummy0007`);
//! - the object lists `[MandatoryObjects]`, `[OptionalObjects]`, `[ManufacturerObjects]`
//!   (`SupportedObjects=n`, `1=0x1000` ...);
//! - object sections `[1018]` and sub-index sections `[1018sub1]` (CiA 306 4.6.3) with
//!   `ParameterName`, `ObjectType` (0x7 VAR, 0x8 ARRAY, 0x9 RECORD; default VAR),
//!   `DataType`, `AccessType`, `DefaultValue`, `PDOMapping`, `LowLimit`, `HighLimit`,
//!   `SubNumber`, `ParameterValue` (DCF: kept as text in [`EdsSubObject`]; the dictionary
//!   starts from `DefaultValue`, which is also what NMT resets restore).
//!
//! Other sections (`[Comments]`, `[DeviceComissioning]`, ...) and unknown keys are kept in
//! [`Eds::sections`] and otherwise ignored, as CiA 306 asks of tools.
//!
//! Integer values may be decimal, `0x` hexadecimal, octal with a leading `0` (CiA 306 4.5.2)
//! or `$NODEID`, `$NODEID+n`, `n+$NODEID`. Signed types accept hexadecimal two's complement
//! (`0xFFFF` for an INTEGER16 is -1).
//!
//! Parsing ([`Eds::parse`]) checks the structure; building the dictionary
//! ([`ObjectDictionary::from_eds`], which also registers the PDO write rules,
//! [`crate::pdo::rules::VALIDATOR`]) resolves values for a node ID, checks them against their
//! types and limits, and checks the default PDO mappings. Every error names the line, the
//! section and the key, and says how to fix the file. Not supported (refused with a message):
//! `CompactSubObj` and `[XXXXName]`/`[XXXXValue]` compact sections, complex data types.

//!
//! | file | what |
//! |---|---|
//! | `lex.rs` | sections and `Key=Value` lines |
//! | `parse.rs` | [`Eds::parse`]: object lists, object and sub-index sections, device info |
//! | `values.rs` | integers (`$NODEID`, octal, two's complement), values and byte strings of a type |
//! | `build.rs` | [`ObjectDictionary::from_eds`]: definitions for a node, the default PDO check |

use core::fmt;

use crate::od::{AccessType, DataType, ObjectKind, OdBuildError};
use crate::pdo::MappingError;

mod build;
mod lex;
mod parse;
mod values;

pub use values::parse_int;

#[cfg(doc)]
use crate::od::ObjectDictionary;

/// An EDS error: where, and what is wrong.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("line {line}{}: {kind}", location(.section, .key))]
pub struct EdsError {
    /// 1-based line number (of the key, or of the section header).
    pub line: usize,
    /// The section, without brackets.
    pub section: Option<String>,
    /// The key.
    pub key: Option<String>,
    pub kind: EdsErrorKind,
}

fn location(section: &Option<String>, key: &Option<String>) -> String {
    match (section, key) {
        (Some(s), Some(k)) => format!(", [{s}] {k}"),
        (Some(s), None) => format!(", [{s}]"),
        _ => String::new(),
    }
}

/// What is wrong in an EDS, with the fix.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EdsErrorKind {
    #[error("cannot read {text:?}; expected `[Section]`, `Key=Value` or a `;` comment")]
    Syntax { text: String },
    #[error("key outside any section; put a `[Section]` header above it")]
    KeyOutsideSection,
    #[error("section repeated (first at line {first_line}); merge the two sections")]
    DuplicateSection { first_line: usize },
    #[error("key repeated (first at line {first_line}); remove one")]
    DuplicateKey { first_line: usize },
    #[error("missing section [{name}]; CiA 306 requires it")]
    MissingSection { name: &'static str },
    #[error("missing key {key}; add `{key}=...` to the section")]
    MissingKey { key: &'static str },
    #[error(
        "{text:?} is not a number; write decimal (10), hexadecimal (0x0A), octal (012) or \
         $NODEID+0x180"
    )]
    InvalidNumber { text: String },
    #[error("{text:?} is not a valid {data_type}: {reason}")]
    InvalidValue {
        text: String,
        data_type: DataType,
        reason: &'static str,
    },
    #[error("ObjectType {text:?} is not supported; use 0x7 (VAR), 0x8 (ARRAY) or 0x9 (RECORD)")]
    ObjectType { text: String },
    #[error(
        "{data_type} is not supported; use a basic type (0x0001..0x0009, 0x000A, 0x000B, \
         0x000F, 0x0011, 0x0015, 0x001B)"
    )]
    UnsupportedDataType { data_type: DataType },
    #[error("AccessType {text:?} is not one of ro, wo, rw, rwr, rww, const")]
    AccessType { text: String },
    #[error("SubNumber={declared} but {found} sub-index sections exist; make them agree")]
    SubNumber { declared: usize, found: usize },
    #[error(
        "object 0x{index:04X} has a section but is in no object list; add it to \
         [MandatoryObjects], [OptionalObjects] or [ManufacturerObjects]"
    )]
    NotListed { index: u16 },
    #[error("object 0x{index:04X} is listed but has no [{index:04X}] section; add one")]
    ListedWithoutSection { index: u16 },
    #[error("object 0x{index:04X} is listed twice; keep one entry")]
    ListedTwice { index: u16 },
    #[error("SupportedObjects={declared} but {found} entries are listed; make them agree")]
    SupportedObjects { declared: usize, found: usize },
    #[error("entry {key} is missing (SupportedObjects={declared}); number entries 1..=n")]
    MissingListEntry { key: usize, declared: usize },
    #[error("sub-index section without its object section [{index:04X}]; add it")]
    OrphanSub { index: u16 },
    #[error(
        "object 0x{index:04X} is a VAR, which has no sub-index sections; use ObjectType=0x8 or 0x9"
    )]
    SubOfVar { index: u16 },
    #[error("object 0x{index:04X} has no [{index:04X}sub0] (highest sub-index); add it")]
    MissingSub0 { index: u16 },
    #[error("sub-index sections must have ObjectType=0x7 (VAR)")]
    SubObjectType,
    #[error(
        "CompactSubObj and [XXXXName]/[XXXXValue] sections are not supported; expand into [XXXXsubN] sections"
    )]
    CompactUnsupported,
    #[error("mandatory object 0x{index:04X} is missing (CiA 301 requires 0x1000, 0x1001, 0x1018)")]
    MandatoryObject { index: u16 },
    #[error("{what}")]
    Build { what: OdBuildError },
    #[error("default PDO mapping invalid: {error}")]
    Mapping { error: MappingError },
    #[error(
        "transmission type {tt} is reserved for this PDO; use 0..=240, 252..=255 (TPDO) or 254/255 (RPDO)"
    )]
    TransmissionType { tt: u8 },
}

/// One `Key=Value` line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EdsEntry {
    pub key: String,
    pub value: String,
    pub line: usize,
}

/// One section, in file order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EdsSection {
    pub name: String,
    pub line: usize,
    pub entries: Vec<EdsEntry>,
}

impl EdsSection {
    /// The entry for `key` (ASCII case ignored).
    pub fn entry(&self, key: &str) -> Option<&EdsEntry> {
        self.entries
            .iter()
            .find(|e| e.key.eq_ignore_ascii_case(key))
    }
    /// The value of `key`.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.entry(key).map(|e| e.value.as_str())
    }
    fn err(&self, key: Option<&str>, line: usize, kind: EdsErrorKind) -> EdsError {
        EdsError {
            line,
            section: Some(self.name.clone()),
            key: key.map(str::to_owned),
            kind,
        }
    }
    fn require(&self, key: &'static str) -> Result<&EdsEntry, EdsError> {
        self.entry(key)
            .ok_or_else(|| self.err(Some(key), self.line, EdsErrorKind::MissingKey { key }))
    }
    fn int(&self, key: &'static str) -> Result<Option<i128>, EdsError> {
        match self.entry(key) {
            None => Ok(None),
            Some(e) => parse_int(&e.value, None)
                .map(Some)
                .map_err(|kind| self.err(Some(key), e.line, kind)),
        }
    }
}

/// The object list an object is declared in (CiA 306 4.6.2).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum ObjectList {
    Mandatory,
    Optional,
    Manufacturer,
}

/// A sub-object as the EDS describes it; values are kept as text until a node ID is known.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EdsSubObject {
    pub sub: u8,
    pub name: String,
    pub data_type: DataType,
    pub access: AccessType,
    pub pdo_mapping: bool,
    pub default_value: Option<EdsEntry>,
    pub low_limit: Option<EdsEntry>,
    pub high_limit: Option<EdsEntry>,
    pub parameter_value: Option<EdsEntry>,
    /// The section it was read from, and its header line.
    pub section: String,
    pub line: usize,
}

/// An object as the EDS describes it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EdsObject {
    pub index: u16,
    pub name: String,
    pub kind: ObjectKind,
    pub list: ObjectList,
    pub line: usize,
    /// For a VAR, one sub-object at sub-index 0 read from the object section itself.
    pub subs: Vec<EdsSubObject>,
}

/// `[DeviceInfo]` (CiA 306 4.6.1.2).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct DeviceInfo {
    pub vendor_name: Option<String>,
    pub vendor_number: Option<u32>,
    pub product_name: Option<String>,
    pub product_number: Option<u32>,
    pub revision_number: Option<u32>,
    pub order_code: Option<String>,
    /// Supported bit rates in kbit/s (`BaudRate_xxx=1`).
    pub baud_rates_kbit: Vec<u16>,
    pub simple_boot_up_master: bool,
    pub simple_boot_up_slave: bool,
    /// Mapping granularity in bits (0 = no mapping).
    pub granularity: u8,
    pub dynamic_channels_supported: bool,
    pub group_messaging: bool,
    pub nr_of_rx_pdo: u16,
    pub nr_of_tx_pdo: u16,
    pub lss_supported: bool,
}

/// A parsed EDS (or DCF).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Eds {
    sections: Vec<EdsSection>,
    objects: Vec<EdsObject>,
    device_info: DeviceInfo,
    dummy_usage: u16,
}

impl fmt::Display for ObjectList {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ObjectList::Mandatory => "MandatoryObjects",
            ObjectList::Optional => "OptionalObjects",
            ObjectList::Manufacturer => "ManufacturerObjects",
        })
    }
}
