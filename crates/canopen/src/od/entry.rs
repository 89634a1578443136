//! Object and sub-object definitions (the input of [`ObjectDictionary::new`]) and the stored
//! entries with their read-only views (CiA 301 7.4.3 object structure, 7.4.4 sub-index 0).
//!
//! [`ObjectDictionary::new`]: super::ObjectDictionary::new

use super::types::{AccessType, DataType, ObjectKind, Value};

/// Capacity in bytes given to a string or domain entry whose definition does not set one:
/// writes up to this length (or the default's length, if longer) never allocate.
pub const DEFAULT_BYTES_CAPACITY: usize = 64;

/// The initial (and restore-default) value of a sub-object.
#[derive(Clone, Debug, PartialEq)]
pub enum DefaultValue {
    /// Zero for numeric types, empty for strings and domains.
    Zero,
    /// A numeric value; its type must be the sub-object's data type.
    Value(Value),
    /// The bytes of a string, octet string or domain.
    Bytes(Vec<u8>),
}

/// Definition of one sub-object: what an EDS `[XXXX]` (VAR) or `[XXXXsubN]` section
/// describes (CiA 306 4.6.3.2).
#[derive(Clone, Debug, PartialEq)]
pub struct SubObjectDef {
    /// Sub-index (0 for a VAR).
    pub sub: u8,
    /// `ParameterName`.
    pub name: String,
    /// `DataType`.
    pub data_type: DataType,
    /// `AccessType`.
    pub access: AccessType,
    /// `PDOMapping`: may be mapped into a PDO (in the direction its access allows).
    pub pdo_mappable: bool,
    /// `DefaultValue` (the power-on value).
    pub default: DefaultValue,
    /// `LowLimit`: SDO writes below it are refused with 0x06090032.
    pub low_limit: Option<Value>,
    /// `HighLimit`: SDO writes above it are refused with 0x06090031.
    pub high_limit: Option<Value>,
    /// For strings and domains: the largest value a write may store, in bytes
    /// (default: the larger of [`DEFAULT_BYTES_CAPACITY`] and the default's length).
    pub capacity: Option<usize>,
}

impl SubObjectDef {
    /// A sub-object with a zero default, no limits, not PDO-mappable.
    pub fn new(sub: u8, name: impl Into<String>, data_type: DataType, access: AccessType) -> Self {
        SubObjectDef {
            sub,
            name: name.into(),
            data_type,
            access,
            pdo_mappable: false,
            default: DefaultValue::Zero,
            low_limit: None,
            high_limit: None,
            capacity: None,
        }
    }
    /// Set a numeric default value.
    pub fn with_default(mut self, value: impl Into<Value>) -> Self {
        self.default = DefaultValue::Value(value.into());
        self
    }
    /// Set the default of a string or domain.
    pub fn with_default_bytes(mut self, bytes: &[u8]) -> Self {
        self.default = DefaultValue::Bytes(bytes.to_vec());
        self
    }
    /// Mark the sub-object PDO-mappable.
    pub fn mappable(mut self) -> Self {
        self.pdo_mappable = true;
        self
    }
    /// Set the value range.
    pub fn with_limits(mut self, low: Option<Value>, high: Option<Value>) -> Self {
        self.low_limit = low;
        self.high_limit = high;
        self
    }
    /// Set the capacity of a string or domain.
    pub fn with_capacity(mut self, capacity: usize) -> Self {
        self.capacity = Some(capacity);
        self
    }
}

/// Definition of an object: a VAR, ARRAY or RECORD with its sub-objects.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectDef {
    /// Object index.
    pub index: u16,
    /// `ParameterName` of the object.
    pub name: String,
    /// Object code.
    pub kind: ObjectKind,
    /// Sub-objects; for a VAR exactly one, at sub-index 0. For ARRAY and RECORD, sub-index 0
    /// ("highest sub-index supported", UNSIGNED8) is added as `const` if absent.
    pub subs: Vec<SubObjectDef>,
}

impl ObjectDef {
    /// A VAR object; the object takes the sub-object's name, and sub-index 0.
    pub fn var(index: u16, mut sub: SubObjectDef) -> Self {
        sub.sub = 0;
        ObjectDef {
            index,
            name: sub.name.clone(),
            kind: ObjectKind::Var,
            subs: vec![sub],
        }
    }
    /// A RECORD object.
    pub fn record(index: u16, name: impl Into<String>, subs: Vec<SubObjectDef>) -> Self {
        ObjectDef {
            index,
            name: name.into(),
            kind: ObjectKind::Record,
            subs,
        }
    }
    /// An ARRAY object.
    pub fn array(index: u16, name: impl Into<String>, subs: Vec<SubObjectDef>) -> Self {
        ObjectDef {
            index,
            name: name.into(),
            kind: ObjectKind::Array,
            subs,
        }
    }
}

/// Stored value of an entry. Numeric values live in place as raw little-endian bits; strings
/// and domains in a buffer allocated once, at load time, with a fixed capacity.
#[derive(Clone, Debug)]
pub(crate) enum Storage {
    Num(u64),
    Bytes(Vec<u8>),
}

/// One stored sub-object.
#[derive(Debug)]
pub(crate) struct Entry {
    pub(crate) sub: u8,
    pub(crate) name: Box<str>,
    pub(crate) data_type: DataType,
    pub(crate) access: AccessType,
    pub(crate) pdo_mappable: bool,
    pub(crate) low: Option<Value>,
    pub(crate) high: Option<Value>,
    pub(crate) capacity: usize,
    /// In 0x1400..=0x1BFF: writes move the PDO generation.
    pub(crate) pdo_parameter: bool,
    pub(crate) value: Storage,
    pub(crate) default: Storage,
}

impl Entry {
    pub(crate) fn raw(&self) -> u64 {
        match self.value {
            Storage::Num(raw) => raw,
            Storage::Bytes(_) => 0,
        }
    }
}

/// One stored object: its slice of the entry table.
#[derive(Debug)]
pub(crate) struct Slot {
    pub(crate) index: u16,
    pub(crate) name: Box<str>,
    pub(crate) kind: ObjectKind,
    pub(crate) first: u32,
    pub(crate) len: u16,
}

/// A stable reference to one sub-object, resolved once
/// ([`ObjectDictionary::handle`](super::ObjectDictionary::handle)) so that per-cycle access
/// skips the lookup. Valid for the dictionary that issued it.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub struct EntryHandle(pub(crate) u32);

/// Read-only view of a sub-object's description and current value.
#[derive(Clone, Copy, Debug)]
pub struct SubObjectRef<'a> {
    pub(crate) index: u16,
    pub(crate) handle: EntryHandle,
    pub(crate) entry: &'a Entry,
}

impl<'a> SubObjectRef<'a> {
    pub fn index(&self) -> u16 {
        self.index
    }
    pub fn sub(&self) -> u8 {
        self.entry.sub
    }
    pub fn name(&self) -> &'a str {
        &self.entry.name
    }
    pub fn data_type(&self) -> DataType {
        self.entry.data_type
    }
    pub fn access(&self) -> AccessType {
        self.entry.access
    }
    pub fn pdo_mappable(&self) -> bool {
        self.entry.pdo_mappable
    }
    pub fn low_limit(&self) -> Option<Value> {
        self.entry.low
    }
    pub fn high_limit(&self) -> Option<Value> {
        self.entry.high
    }
    pub fn handle(&self) -> EntryHandle {
        self.handle
    }
    /// The current numeric value (`None` for strings and domains).
    pub fn value(&self) -> Option<Value> {
        Value::from_raw(self.entry.data_type, self.entry.raw())
    }
    /// The current bytes of a string or domain (empty for numeric types).
    pub fn bytes(&self) -> &'a [u8] {
        match &self.entry.value {
            Storage::Bytes(b) => b,
            Storage::Num(_) => &[],
        }
    }
    /// The power-on value (`None` for strings and domains).
    pub fn default_value(&self) -> Option<Value> {
        match self.entry.default {
            Storage::Num(raw) => Value::from_raw(self.entry.data_type, raw),
            Storage::Bytes(_) => None,
        }
    }
}

/// Read-only view of an object.
#[derive(Clone, Copy, Debug)]
pub struct ObjectRef<'a> {
    pub(crate) slot: &'a Slot,
    pub(crate) entries: &'a [Entry],
}

impl<'a> ObjectRef<'a> {
    pub fn index(&self) -> u16 {
        self.slot.index
    }
    pub fn name(&self) -> &'a str {
        &self.slot.name
    }
    pub fn kind(&self) -> ObjectKind {
        self.slot.kind
    }
    /// The sub-objects, by increasing sub-index.
    pub fn subs(&self) -> impl Iterator<Item = SubObjectRef<'a>> + 'a {
        let index = self.slot.index;
        let first = self.slot.first;
        self.entries
            .iter()
            .enumerate()
            .map(move |(i, entry)| SubObjectRef {
                index,
                handle: EntryHandle(first + i as u32),
                entry,
            })
    }
    /// The sub-object at `sub`.
    pub fn sub(&self, sub: u8) -> Option<SubObjectRef<'a>> {
        let i = self.entries.binary_search_by_key(&sub, |e| e.sub).ok()?;
        Some(SubObjectRef {
            index: self.slot.index,
            handle: EntryHandle(self.slot.first + i as u32),
            entry: &self.entries[i],
        })
    }
}
