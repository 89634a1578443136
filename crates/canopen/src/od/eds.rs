//! CiA 306 electronic data sheet (EDS/DCF) loader.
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
//! ([`ObjectDictionary::from_eds`]) resolves values for a node ID, checks them against their
//! types and limits, and checks the default PDO mappings. Every error names the line, the
//! section and the key, and says how to fix the file. Not supported (refused with a message):
//! `CompactSubObj` and `[XXXXName]`/`[XXXXValue]` compact sections, complex data types.

use core::fmt;

use super::entry::{DefaultValue, ObjectDef, SubObjectDef};
use super::types::{AccessType, DataType, ObjectKind, Value};
use super::{ObjectDictionary, OdBuildError};
use crate::node::NodeId;
use crate::pdo::mapping::{MAX_PDO_BITS, MappingEntry, MappingError, validate_entry};
use crate::pdo::{CommParams, PdoId, PdoParam, TransmissionType};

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

enum SectionName {
    Object(u16),
    Sub(u16, u8),
    Compact,
    Other,
}

fn classify(name: &str) -> SectionName {
    let hex4 = |s: &str| {
        (s.len() == 4 && s.bytes().all(|b| b.is_ascii_hexdigit()))
            .then(|| u16::from_str_radix(s, 16).ok())
            .flatten()
    };
    if let Some(i) = hex4(name) {
        return SectionName::Object(i);
    }
    if name.len() > 4 && name.is_char_boundary(4) {
        let (head, tail) = name.split_at(4);
        if let Some(i) = hex4(head) {
            if tail.len() > 3 && tail.is_char_boundary(3) && tail[..3].eq_ignore_ascii_case("sub") {
                let n = &tail[3..];
                if (1..=2).contains(&n.len())
                    && n.bytes().all(|b| b.is_ascii_hexdigit())
                    && let Ok(s) = u8::from_str_radix(n, 16)
                {
                    return SectionName::Sub(i, s);
                }
            }
            if tail.eq_ignore_ascii_case("name") || tail.eq_ignore_ascii_case("value") {
                return SectionName::Compact;
            }
        }
    }
    SectionName::Other
}

/// Parse a CiA 306 integer: decimal, `0x` hex, leading-`0` octal, optional `-`, and
/// `$NODEID` terms (`node` must then be given).
pub fn parse_int(text: &str, node: Option<NodeId>) -> Result<i128, EdsErrorKind> {
    let bad = || EdsErrorKind::InvalidNumber {
        text: text.to_owned(),
    };
    let compact: String = text.chars().filter(|c| !c.is_whitespace()).collect();
    let upper = compact.to_ascii_uppercase();
    if let Some(pos) = upper.find("$NODEID") {
        let rest = format!("{}{}", &upper[..pos], &upper[pos + 7..]);
        let offset = rest.trim_start_matches('+').trim_end_matches('+');
        let offset = if offset.is_empty() {
            0
        } else {
            parse_plain(offset).ok_or_else(bad)?
        };
        let node = node.ok_or(EdsErrorKind::InvalidValue {
            text: text.to_owned(),
            data_type: DataType::Unsigned32,
            reason: "$NODEID needs a node ID; load the EDS for a node",
        })?;
        return Ok(offset + node.get() as i128);
    }
    parse_plain(&upper).ok_or_else(bad)
}

fn parse_plain(t: &str) -> Option<i128> {
    let (neg, t) = match t.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, t.strip_prefix('+').unwrap_or(t)),
    };
    if t.is_empty() {
        return None;
    }
    let v = if let Some(h) = t.strip_prefix("0X").or_else(|| t.strip_prefix("0x")) {
        if h.is_empty() {
            return None;
        }
        i128::from_str_radix(h, 16).ok()?
    } else if t.len() > 1 && t.starts_with('0') {
        i128::from_str_radix(&t[1..], 8).ok()?
    } else {
        if !t.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        t.parse::<i128>().ok()?
    };
    Some(if neg { -v } else { v })
}

/// Convert EDS text to a value of `ty` (numeric types only).
fn parse_value(text: &str, ty: DataType, node: Option<NodeId>) -> Result<Value, EdsErrorKind> {
    let text_t = text.trim();
    let invalid = |reason| EdsErrorKind::InvalidValue {
        text: text.to_owned(),
        data_type: ty,
        reason,
    };
    if ty.is_real() {
        let v: f64 = match text_t.parse::<f64>() {
            Ok(v) => v,
            Err(_) => parse_int(text_t, node)? as f64,
        };
        return Ok(match ty {
            DataType::Real32 => Value::F32(v as f32),
            _ => Value::F64(v),
        });
    }
    let v = if text_t.is_empty() {
        0
    } else {
        parse_int(text_t, node)?
    };
    let bits = ty.bits().unwrap_or(64) as u32;
    let is_hex = text_t
        .to_ascii_lowercase()
        .trim_start_matches('-')
        .starts_with("0x");
    let v = if ty.is_signed() {
        let min = -(1i128 << (bits - 1));
        let max = (1i128 << (bits - 1)) - 1;
        if is_hex && v > max && v < (1i128 << bits) {
            v - (1i128 << bits)
        } else if v < min || v > max {
            return Err(invalid("out of the type's range"));
        } else {
            v
        }
    } else {
        let max = if ty == DataType::Boolean {
            1
        } else {
            (1i128 << bits) - 1
        };
        if v < 0 || v > max {
            return Err(invalid("out of the type's range"));
        }
        v
    };
    Value::from_raw(ty, v as u64).ok_or_else(|| invalid("not a number type"))
}

fn parse_bytes(text: &str, ty: DataType) -> Result<Vec<u8>, EdsErrorKind> {
    match ty {
        DataType::VisibleString => Ok(text.as_bytes().to_vec()),
        DataType::UnicodeString => Ok(text.encode_utf16().flat_map(u16::to_le_bytes).collect()),
        _ => {
            let digits: Vec<u8> = text.bytes().filter(|b| !b.is_ascii_whitespace()).collect();
            if !digits.len().is_multiple_of(2) || !digits.iter().all(u8::is_ascii_hexdigit) {
                return Err(EdsErrorKind::InvalidValue {
                    text: text.to_owned(),
                    data_type: ty,
                    reason: "write the bytes as pairs of hex digits, e.g. 0102FF",
                });
            }
            Ok(digits
                .chunks(2)
                .map(|p| {
                    let s = core::str::from_utf8(p).unwrap_or("00");
                    u8::from_str_radix(s, 16).unwrap_or(0)
                })
                .collect())
        }
    }
}

impl Eds {
    /// Parse the text of an EDS or DCF file.
    pub fn parse(text: &str) -> Result<Eds, EdsError> {
        let sections = lex(text)?;
        let find = |name: &str| sections.iter().find(|s| s.name.eq_ignore_ascii_case(name));
        let top_err = |name: &'static str| EdsError {
            line: 1,
            section: None,
            key: None,
            kind: EdsErrorKind::MissingSection { name },
        };
        find("FileInfo").ok_or_else(|| top_err("FileInfo"))?;
        let device = find("DeviceInfo").ok_or_else(|| top_err("DeviceInfo"))?;
        let device_info = parse_device_info(device)?;
        find("MandatoryObjects").ok_or_else(|| top_err("MandatoryObjects"))?;

        let mut dummy_usage = 0u16;
        if let Some(d) = find("DummyUsage") {
            for code in 1..=7u16 {
                let key = format!("Dummy{code:04}");
                if let Some(e) = d.entry(&key) {
                    let v = parse_int(&e.value, None).map_err(|k| d.err(Some(&key), e.line, k))?;
                    if v != 0 {
                        dummy_usage |= 1 << code;
                    }
                }
            }
        }

        // Object lists.
        let mut listed: Vec<(u16, ObjectList, usize, &EdsSection)> = Vec::new();
        for (name, list) in [
            ("MandatoryObjects", ObjectList::Mandatory),
            ("OptionalObjects", ObjectList::Optional),
            ("ManufacturerObjects", ObjectList::Manufacturer),
        ] {
            let Some(s) = find(name) else { continue };
            let declared = s.int("SupportedObjects")?.unwrap_or(0).max(0) as usize;
            let found = s
                .entries
                .iter()
                .filter(|e| e.key.bytes().all(|b| b.is_ascii_digit()))
                .count();
            if declared != found {
                let line = s.entry("SupportedObjects").map_or(s.line, |e| e.line);
                return Err(s.err(
                    Some("SupportedObjects"),
                    line,
                    EdsErrorKind::SupportedObjects { declared, found },
                ));
            }
            for n in 1..=declared {
                let key = n.to_string();
                let e = s.entry(&key).ok_or_else(|| {
                    s.err(
                        None,
                        s.line,
                        EdsErrorKind::MissingListEntry { key: n, declared },
                    )
                })?;
                let v = parse_int(&e.value, None).map_err(|k| s.err(Some(&key), e.line, k))?;
                let index = u16::try_from(v).map_err(|_| {
                    s.err(
                        Some(&key),
                        e.line,
                        EdsErrorKind::InvalidNumber {
                            text: e.value.clone(),
                        },
                    )
                })?;
                if let Some(&(_, _, first, _)) = listed.iter().find(|l| l.0 == index) {
                    let _ = first;
                    return Err(s.err(Some(&key), e.line, EdsErrorKind::ListedTwice { index }));
                }
                listed.push((index, list, e.line, s));
            }
        }

        // Object and sub-index sections.
        let mut objects: Vec<EdsObject> = Vec::new();
        let mut subs: Vec<(u16, EdsSubObject)> = Vec::new();
        for s in &sections {
            match classify(&s.name) {
                SectionName::Object(index) => {
                    let list = listed
                        .iter()
                        .find(|l| l.0 == index)
                        .map(|l| l.1)
                        .ok_or_else(|| s.err(None, s.line, EdsErrorKind::NotListed { index }))?;
                    if s.entry("CompactSubObj").is_some() {
                        return Err(s.err(
                            Some("CompactSubObj"),
                            s.line,
                            EdsErrorKind::CompactUnsupported,
                        ));
                    }
                    let name = s.require("ParameterName")?.value.clone();
                    let kind = match s.entry("ObjectType") {
                        None => ObjectKind::Var,
                        Some(e) => parse_int(&e.value, None)
                            .ok()
                            .and_then(|v| u8::try_from(v).ok())
                            .and_then(ObjectKind::from_code)
                            .ok_or_else(|| {
                                s.err(
                                    Some("ObjectType"),
                                    e.line,
                                    EdsErrorKind::ObjectType {
                                        text: e.value.clone(),
                                    },
                                )
                            })?,
                    };
                    let mut obj = EdsObject {
                        index,
                        name,
                        kind,
                        list,
                        line: s.line,
                        subs: Vec::new(),
                    };
                    if kind == ObjectKind::Var {
                        obj.subs.push(parse_sub(s, 0)?);
                    }
                    objects.push(obj);
                }
                SectionName::Sub(index, sub) => subs.push((index, parse_sub(s, sub)?)),
                SectionName::Compact => {
                    return Err(s.err(None, s.line, EdsErrorKind::CompactUnsupported));
                }
                SectionName::Other => {}
            }
        }
        for &(index, _, line, s) in &listed {
            if !objects.iter().any(|o| o.index == index) {
                return Err(s.err(None, line, EdsErrorKind::ListedWithoutSection { index }));
            }
        }
        objects.sort_by_key(|o| o.index);
        for (index, sub) in subs {
            let Ok(pos) = objects.binary_search_by_key(&index, |o| o.index) else {
                return Err(EdsError {
                    line: sub.line,
                    section: Some(sub.section),
                    key: None,
                    kind: EdsErrorKind::OrphanSub { index },
                });
            };
            let obj = &mut objects[pos];
            if obj.kind == ObjectKind::Var {
                return Err(EdsError {
                    line: sub.line,
                    section: Some(sub.section),
                    key: None,
                    kind: EdsErrorKind::SubOfVar { index },
                });
            }
            obj.subs.push(sub);
        }
        for obj in &mut objects {
            obj.subs.sort_by_key(|s| s.sub);
            if obj.kind == ObjectKind::Var {
                continue;
            }
            let sec = sections
                .iter()
                .find(|s| matches!(classify(&s.name), SectionName::Object(i) if i == obj.index))
                .ok_or(EdsError {
                    line: obj.line,
                    section: None,
                    key: None,
                    kind: EdsErrorKind::OrphanSub { index: obj.index },
                })?;
            if obj.subs.first().is_none_or(|s| s.sub != 0) {
                return Err(sec.err(
                    None,
                    sec.line,
                    EdsErrorKind::MissingSub0 { index: obj.index },
                ));
            }
            let e = sec.require("SubNumber")?;
            let declared =
                parse_int(&e.value, None).map_err(|k| sec.err(Some("SubNumber"), e.line, k))?;
            if declared != obj.subs.len() as i128 {
                return Err(sec.err(
                    Some("SubNumber"),
                    e.line,
                    EdsErrorKind::SubNumber {
                        declared: declared.max(0) as usize,
                        found: obj.subs.len(),
                    },
                ));
            }
        }
        for index in [0x1000u16, 0x1001, 0x1018] {
            if objects.binary_search_by_key(&index, |o| o.index).is_err() {
                return Err(EdsError {
                    line: 1,
                    section: None,
                    key: None,
                    kind: EdsErrorKind::MandatoryObject { index },
                });
            }
        }
        let sections_owned = sections;
        Ok(Eds {
            sections: sections_owned,
            objects,
            device_info,
            dummy_usage,
        })
    }

    /// All sections, in file order.
    pub fn sections(&self) -> &[EdsSection] {
        &self.sections
    }
    /// The section named `name` (ASCII case ignored).
    pub fn section(&self, name: &str) -> Option<&EdsSection> {
        self.sections
            .iter()
            .find(|s| s.name.eq_ignore_ascii_case(name))
    }
    /// The value of `key` in section `name`.
    pub fn get(&self, section: &str, key: &str) -> Option<&str> {
        self.section(section)?.get(key)
    }
    /// `[DeviceInfo]`.
    pub fn device_info(&self) -> &DeviceInfo {
        &self.device_info
    }
    /// The objects, by increasing index.
    pub fn objects(&self) -> &[EdsObject] {
        &self.objects
    }
    /// The object at `index`.
    pub fn object(&self, index: u16) -> Option<&EdsObject> {
        let i = self
            .objects
            .binary_search_by_key(&index, |o| o.index)
            .ok()?;
        Some(&self.objects[i])
    }
    /// Whether `[DummyUsage]` enables data type `code` as a dummy mapping entry.
    pub fn dummy_usage(&self, code: u16) -> bool {
        (1..=7).contains(&code) && self.dummy_usage & (1 << code) != 0
    }

    /// The object definitions for `node` (resolving `$NODEID`), values checked against
    /// their data types.
    pub fn object_defs(&self, node: NodeId) -> Result<Vec<ObjectDef>, EdsError> {
        self.objects
            .iter()
            .map(|o| {
                let subs = o
                    .subs
                    .iter()
                    .map(|s| sub_def(s, node))
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(ObjectDef {
                    index: o.index,
                    name: o.name.clone(),
                    kind: o.kind,
                    subs,
                })
            })
            .collect()
    }

    fn sub_location(&self, index: u16, sub: u8) -> (usize, Option<String>) {
        match self.object(index) {
            Some(o) => match o.subs.iter().find(|s| s.sub == sub) {
                Some(s) => (s.line, Some(s.section.clone())),
                None => (o.line, Some(format!("{index:04X}"))),
            },
            None => (1, None),
        }
    }
}

fn sub_def(s: &EdsSubObject, node: NodeId) -> Result<SubObjectDef, EdsError> {
    let err = |e: &EdsEntry, kind| EdsError {
        line: e.line,
        section: Some(s.section.clone()),
        key: Some(e.key.clone()),
        kind,
    };
    let ty = s.data_type;
    let mut def = SubObjectDef::new(s.sub, s.name.clone(), ty, s.access);
    def.pdo_mappable = s.pdo_mapping;
    if let Some(e) = &s.default_value {
        def.default = if ty.is_numeric() {
            DefaultValue::Value(parse_value(&e.value, ty, Some(node)).map_err(|k| err(e, k))?)
        } else {
            DefaultValue::Bytes(parse_bytes(&e.value, ty).map_err(|k| err(e, k))?)
        };
    }
    for (slot, entry) in [
        (&mut def.low_limit, &s.low_limit),
        (&mut def.high_limit, &s.high_limit),
    ] {
        if let Some(e) = entry {
            if !ty.is_numeric() {
                return Err(err(
                    e,
                    EdsErrorKind::InvalidValue {
                        text: e.value.clone(),
                        data_type: ty,
                        reason: "limits apply to numeric types only; remove the key",
                    },
                ));
            }
            if !e.value.trim().is_empty() {
                *slot = Some(parse_value(&e.value, ty, Some(node)).map_err(|k| err(e, k))?);
            }
        }
    }
    Ok(def)
}

fn parse_sub(s: &EdsSection, sub: u8) -> Result<EdsSubObject, EdsError> {
    if s.entry("CompactSubObj").is_some() {
        return Err(s.err(
            Some("CompactSubObj"),
            s.line,
            EdsErrorKind::CompactUnsupported,
        ));
    }
    if (sub != 0 || matches!(classify(&s.name), SectionName::Sub(..)))
        && let Some(e) = s.entry("ObjectType")
        && parse_int(&e.value, None).ok() != Some(7)
    {
        return Err(s.err(Some("ObjectType"), e.line, EdsErrorKind::SubObjectType));
    }
    let name = s.require("ParameterName")?.value.clone();
    let dt = s.require("DataType")?;
    let code = parse_int(&dt.value, None).map_err(|k| s.err(Some("DataType"), dt.line, k))?;
    let data_type = DataType::from_code(u16::try_from(code).unwrap_or(0xFFFF));
    if !data_type.is_numeric() && !data_type.is_bytes() {
        return Err(s.err(
            Some("DataType"),
            dt.line,
            EdsErrorKind::UnsupportedDataType { data_type },
        ));
    }
    let at = s.require("AccessType")?;
    let access = AccessType::parse(&at.value).ok_or_else(|| {
        s.err(
            Some("AccessType"),
            at.line,
            EdsErrorKind::AccessType {
                text: at.value.clone(),
            },
        )
    })?;
    let pdo_mapping = match s.int("PDOMapping")? {
        None | Some(0) => false,
        Some(1) => true,
        Some(_) => {
            let e = s.entry("PDOMapping").map_or(s.line, |e| e.line);
            return Err(s.err(
                Some("PDOMapping"),
                e,
                EdsErrorKind::InvalidValue {
                    text: s.get("PDOMapping").unwrap_or("").to_owned(),
                    data_type: DataType::Boolean,
                    reason: "use 0 or 1",
                },
            ));
        }
    };
    Ok(EdsSubObject {
        sub,
        name,
        data_type,
        access,
        pdo_mapping,
        default_value: s.entry("DefaultValue").cloned(),
        low_limit: s.entry("LowLimit").cloned(),
        high_limit: s.entry("HighLimit").cloned(),
        parameter_value: s.entry("ParameterValue").cloned(),
        section: s.name.clone(),
        line: s.line,
    })
}

fn parse_device_info(s: &EdsSection) -> Result<DeviceInfo, EdsError> {
    let u32_of = |key: &'static str| -> Result<Option<u32>, EdsError> {
        match s.int(key)? {
            None => Ok(None),
            Some(v) => u32::try_from(v).map(Some).map_err(|_| {
                let e = s.entry(key).map_or(s.line, |e| e.line);
                s.err(
                    Some(key),
                    e,
                    EdsErrorKind::InvalidValue {
                        text: s.get(key).unwrap_or("").to_owned(),
                        data_type: DataType::Unsigned32,
                        reason: "out of the type's range",
                    },
                )
            }),
        }
    };
    let flag =
        |key: &'static str| -> Result<bool, EdsError> { Ok(s.int(key)?.is_some_and(|v| v != 0)) };
    let text = |key: &str| s.get(key).map(str::to_owned);
    let mut baud_rates_kbit = Vec::new();
    for rate in [10u16, 20, 50, 125, 250, 500, 800, 1000] {
        let key = format!("BaudRate_{rate}");
        if let Some(e) = s.entry(&key)
            && parse_int(&e.value, None).map_err(|k| s.err(Some(&key), e.line, k))? != 0
        {
            baud_rates_kbit.push(rate);
        }
    }
    Ok(DeviceInfo {
        vendor_name: text("VendorName"),
        vendor_number: u32_of("VendorNumber")?,
        product_name: text("ProductName"),
        product_number: u32_of("ProductNumber")?,
        revision_number: u32_of("RevisionNumber")?,
        order_code: text("OrderCode"),
        baud_rates_kbit,
        simple_boot_up_master: flag("SimpleBootUpMaster")?,
        simple_boot_up_slave: flag("SimpleBootUpSlave")?,
        granularity: u32_of("Granularity")?.unwrap_or(8).min(64) as u8,
        dynamic_channels_supported: flag("DynamicChannelsSupported")?,
        group_messaging: flag("GroupMessaging")?,
        nr_of_rx_pdo: u32_of("NrOfRXPDO")?.unwrap_or(0).min(512) as u16,
        nr_of_tx_pdo: u32_of("NrOfTXPDO")?.unwrap_or(0).min(512) as u16,
        lss_supported: flag("LSS_Supported")?,
    })
}

fn lex(text: &str) -> Result<Vec<EdsSection>, EdsError> {
    let mut sections: Vec<EdsSection> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let t = raw.trim_start_matches('\u{feff}').trim();
        if t.is_empty() || t.starts_with(';') {
            continue;
        }
        if let Some(rest) = t.strip_prefix('[') {
            let Some(name) = rest.strip_suffix(']') else {
                return Err(EdsError {
                    line,
                    section: None,
                    key: None,
                    kind: EdsErrorKind::Syntax { text: t.to_owned() },
                });
            };
            let name = name.trim();
            if let Some(first) = sections.iter().find(|s| s.name.eq_ignore_ascii_case(name)) {
                return Err(EdsError {
                    line,
                    section: Some(name.to_owned()),
                    key: None,
                    kind: EdsErrorKind::DuplicateSection {
                        first_line: first.line,
                    },
                });
            }
            sections.push(EdsSection {
                name: name.to_owned(),
                line,
                entries: Vec::new(),
            });
            continue;
        }
        let Some((key, value)) = t.split_once('=') else {
            return Err(EdsError {
                line,
                section: sections.last().map(|s| s.name.clone()),
                key: None,
                kind: EdsErrorKind::Syntax { text: t.to_owned() },
            });
        };
        let key = key.trim();
        let Some(section) = sections.last_mut() else {
            return Err(EdsError {
                line,
                section: None,
                key: Some(key.to_owned()),
                kind: EdsErrorKind::KeyOutsideSection,
            });
        };
        if key.is_empty() {
            return Err(EdsError {
                line,
                section: Some(section.name.clone()),
                key: None,
                kind: EdsErrorKind::Syntax { text: t.to_owned() },
            });
        }
        if let Some(first) = section.entry(key) {
            return Err(EdsError {
                line,
                section: Some(section.name.clone()),
                key: Some(key.to_owned()),
                kind: EdsErrorKind::DuplicateKey {
                    first_line: first.line,
                },
            });
        }
        section.entries.push(EdsEntry {
            key: key.to_owned(),
            value: value.trim().to_owned(),
            line,
        });
    }
    Ok(sections)
}

impl ObjectDictionary {
    /// Build the dictionary of node `node` from an EDS: defaults resolved (`$NODEID`),
    /// checked against types and limits; default PDO parameters checked as the write path
    /// would (transmission types; each mapped entry exists, is mappable, has its type's
    /// length; at most 64 bits). A valid PDO with an empty default mapping is accepted (and
    /// stays inactive).
    pub fn from_eds(eds: &Eds, node: NodeId) -> Result<ObjectDictionary, EdsError> {
        let defs = eds.object_defs(node)?;
        let mut od = ObjectDictionary::new(defs).map_err(|e| {
            let (index, sub) = build_error_location(&e);
            let (line, section) = eds.sub_location(index, sub);
            EdsError {
                line,
                section,
                key: None,
                kind: EdsErrorKind::Build { what: e },
            }
        })?;
        for code in 1..=7 {
            od.set_dummy_usage(code, eds.dummy_usage(code));
        }
        check_default_pdos(eds, &od)?;
        Ok(od)
    }

    /// Parse EDS text and build the dictionary of node `node`.
    pub fn from_eds_str(text: &str, node: NodeId) -> Result<ObjectDictionary, EdsError> {
        ObjectDictionary::from_eds(&Eds::parse(text)?, node)
    }
}

fn build_error_location(e: &OdBuildError) -> (u16, u8) {
    match *e {
        OdBuildError::DuplicateObject { index } | OdBuildError::VarShape { index } => (index, 0),
        OdBuildError::DuplicateSubIndex { index, sub }
        | OdBuildError::UnsupportedDataType { index, sub, .. }
        | OdBuildError::DefaultType { index, sub, .. }
        | OdBuildError::LimitType { index, sub, .. }
        | OdBuildError::LimitsInverted { index, sub }
        | OdBuildError::DefaultOutOfRange { index, sub }
        | OdBuildError::DefaultTooLong { index, sub, .. } => (index, sub),
    }
}

fn check_default_pdos(eds: &Eds, od: &ObjectDictionary) -> Result<(), EdsError> {
    let at = |index: u16, sub: u8, kind: EdsErrorKind| {
        let (line, section) = eds.sub_location(index, sub);
        EdsError {
            line,
            section,
            key: Some("DefaultValue".to_owned()),
            kind,
        }
    };
    for obj in od.objects() {
        let index = obj.index();
        let Some((pdo, param)) = PdoId::from_index(index) else {
            continue;
        };
        match param {
            PdoParam::Communication => {
                if CommParams::read(od, pdo).is_err() {
                    return Err(at(
                        index,
                        0,
                        EdsErrorKind::Mapping {
                            error: MappingError::CommRecord { index },
                        },
                    ));
                }
                if let Ok(tt) = od.get_u8(index, 2)
                    && !TransmissionType::from_u8(tt).allowed_for(pdo.kind)
                {
                    return Err(at(index, 2, EdsErrorKind::TransmissionType { tt }));
                }
            }
            PdoParam::Mapping => {
                let Ok(count) = od.get_u8(index, 0) else {
                    continue;
                };
                let mut bits = 0u32;
                for sub in 1..=count {
                    let Ok(raw) = od.get_u32(index, sub) else {
                        return Err(at(
                            index,
                            0,
                            EdsErrorKind::Mapping {
                                error: MappingError::TooManyEntries {
                                    count: count as usize,
                                },
                            },
                        ));
                    };
                    let entry = MappingEntry::from_raw(raw);
                    validate_entry(od, pdo.kind, entry)
                        .map_err(|error| at(index, sub, EdsErrorKind::Mapping { error }))?;
                    bits += entry.bits as u32;
                }
                if bits > MAX_PDO_BITS {
                    return Err(at(
                        index,
                        0,
                        EdsErrorKind::Mapping {
                            error: MappingError::TooLong { bits },
                        },
                    ));
                }
            }
        }
    }
    Ok(())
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
