//! The device-side object dictionary (CiA 301 7.4): typed VAR, ARRAY and RECORD objects with
//! access rights, PDO-mappable flags, value ranges and defaults, loaded from an EDS
//! (CiA 306, [`eds`]) or built from [`ObjectDef`]s.
//!
//! # Storage and cost
//!
//! All entries live in one `Vec` sorted by (index, sub-index), built at load time; objects are
//! found by binary search over a second sorted `Vec`. Numeric values are stored in place as
//! raw bits; strings and domains get a buffer of fixed capacity at load time. No getter,
//! setter, SDO read or SDO write allocates. [`EntryHandle`]s skip the lookup entirely for
//! per-cycle access.
//!
//! # Two kinds of access
//!
//! - **The network** ([`ObjectAccess`], used by the SDO server) is subject to the CiA 301
//!   rules: existence (0x06020000, 0x06090011), access rights (0x06010001, 0x06010002), length
//!   (0x06070012, 0x06070013), value range (0x06090030/31/32), then the
//!   [`WriteValidator`]s a higher layer registered for the written index (the PDO module
//!   registers its parameter rules for 0x1400..=0x1BFF; a dictionary loaded from an EDS has
//!   them), and finally an optional application [`WriteGuard`] (state-dependent refusals,
//!   write notifications).
//! - **The device application** ([`get`](ObjectDictionary::get),
//!   [`set`](ObjectDictionary::set) and the typed `get_u16`/`set_i32`... helpers) is
//!   trusted: it may update read-only objects such as the statusword. Only the type is checked;
//!   a wrong type is an [`OdError`], which maps to 0x06070010 (data type does not match).
//!
//! ```
//! use canopen::od::{AccessType, DataType, ObjectDef, ObjectDictionary, SubObjectDef};
//! use canopen::{AbortCode, ObjectAccess};
//!
//! let mut od = ObjectDictionary::new([
//!     ObjectDef::var(0x1017, SubObjectDef::new(0, "Producer heartbeat time",
//!         DataType::Unsigned16, AccessType::ReadWrite)),
//!     ObjectDef::var(0x6041, SubObjectDef::new(0, "Statusword",
//!         DataType::Unsigned16, AccessType::ReadOnly).mappable()),
//! ])?;
//! // What an SDO server answers:
//! assert_eq!(od.write(0x1017, 0, &[100, 0]), Ok(()));
//! assert_eq!(od.write(0x1017, 0, &[100]), Err(AbortCode::LengthTooLow));
//! assert_eq!(od.write(0x6041, 0, &[0, 0]), Err(AbortCode::ReadOnly));
//! assert_eq!(od.write(0x1018, 1, &[0; 4]), Err(AbortCode::NoObject));
//! // The device application:
//! od.set_u16(0x6041, 0, 0x0237)?;
//! assert_eq!(od.get_u16(0x1017, 0)?, 100);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod entry;
mod types;

pub use entry::{
    DEFAULT_BYTES_CAPACITY, DefaultValue, EntryHandle, ObjectDef, ObjectRef, SubObjectDef,
    SubObjectRef,
};
pub use types::{AccessType, DataType, ObjectKind, OdValue, Value};

use core::fmt;
use core::ops::RangeInclusive;

use crate::abort::AbortCode;
use crate::access::ObjectAccess;
use entry::{Entry, Slot, Storage};

/// Why a typed access by the device application failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum OdError {
    #[error("object 0x{index:04X} does not exist")]
    NoObject { index: u16 },
    #[error("object 0x{index:04X} has no sub-index {sub}")]
    NoSubIndex { index: u16, sub: u8 },
    #[error("0x{index:04X}:{sub} is {actual}, not {requested}; use the matching typed accessor")]
    TypeMismatch {
        index: u16,
        sub: u8,
        actual: DataType,
        requested: DataType,
    },
    #[error("0x{index:04X}:{sub} holds at most {capacity} bytes, {len} given")]
    TooLong {
        index: u16,
        sub: u8,
        len: usize,
        capacity: usize,
    },
    #[error("0x{index:04X}:{sub} is {actual}, not a number; use `bytes`/`set_bytes`")]
    NotNumeric {
        index: u16,
        sub: u8,
        actual: DataType,
    },
    #[error("0x{index:04X}:{sub} is {actual}, not a string or domain; use `value`/`set_value`")]
    NotBytes {
        index: u16,
        sub: u8,
        actual: DataType,
    },
}

impl OdError {
    /// The SDO abort code an SDO server would send for this error.
    pub const fn abort_code(self) -> AbortCode {
        match self {
            OdError::NoObject { .. } => AbortCode::NoObject,
            OdError::NoSubIndex { .. } => AbortCode::NoSubIndex,
            OdError::TypeMismatch { .. }
            | OdError::NotNumeric { .. }
            | OdError::NotBytes { .. } => AbortCode::LengthMismatch,
            OdError::TooLong { .. } => AbortCode::LengthTooHigh,
        }
    }
}

impl From<OdError> for AbortCode {
    fn from(e: OdError) -> AbortCode {
        e.abort_code()
    }
}

/// Why a set of [`ObjectDef`]s does not make an object dictionary.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum OdBuildError {
    #[error("object 0x{index:04X} is defined twice; remove one definition")]
    DuplicateObject { index: u16 },
    #[error("0x{index:04X}:{sub} is defined twice; remove one definition")]
    DuplicateSubIndex { index: u16, sub: u8 },
    #[error("object 0x{index:04X} is a VAR, which has exactly one sub-object at sub-index 0")]
    VarShape { index: u16 },
    #[error("0x{index:04X}:{sub} has {data_type}, which this object dictionary cannot store")]
    UnsupportedDataType {
        index: u16,
        sub: u8,
        data_type: DataType,
    },
    #[error("the default of 0x{index:04X}:{sub} is not a {data_type}")]
    DefaultType {
        index: u16,
        sub: u8,
        data_type: DataType,
    },
    #[error("a limit of 0x{index:04X}:{sub} is not a {data_type} (limits apply to numbers only)")]
    LimitType {
        index: u16,
        sub: u8,
        data_type: DataType,
    },
    #[error("0x{index:04X}:{sub} has LowLimit above HighLimit")]
    LimitsInverted { index: u16, sub: u8 },
    #[error("the default of 0x{index:04X}:{sub} is outside [LowLimit, HighLimit]")]
    DefaultOutOfRange { index: u16, sub: u8 },
    #[error("the default of 0x{index:04X}:{sub} is {len} bytes, above its capacity {capacity}")]
    DefaultTooLong {
        index: u16,
        sub: u8,
        len: usize,
        capacity: usize,
    },
}

/// A write as the network requested it, shown to the [`WriteValidator`]s and then to a
/// [`WriteGuard`] after the object dictionary accepted it.
#[derive(Clone, Copy, Debug)]
pub struct WriteRequest<'a> {
    pub index: u16,
    pub sub: u8,
    /// The bytes as received.
    pub data: &'a [u8],
    /// The decoded value (`None` for strings and domains).
    pub value: Option<Value>,
}

/// A rule of a higher layer on network writes to a range of objects, registered with
/// [`ObjectDictionary::add_validator`]. It runs after the dictionary's own checks
/// (existence, access, length, range) and before the application's [`WriteGuard`], and
/// sees the dictionary as it is before the write. The PDO parameter rules are one
/// (`canopen::pdo::rules::VALIDATOR`).
#[derive(Clone, Debug)]
pub struct WriteValidator {
    /// The objects the rule applies to.
    pub indices: RangeInclusive<u16>,
    /// Accept the write, or refuse it with the abort code the SDO server answers.
    pub check: fn(&ObjectDictionary, &WriteRequest<'_>) -> Result<(), AbortCode>,
}

/// The device application's say on network writes (CiA 301 allows a device to refuse a
/// write "because of the present device state", 0x08000022, or "because of local control",
/// 0x08000021), and its notification of accepted writes.
///
/// The guard is consulted last, after existence, access, length, range and the registered
/// [`WriteValidator`]s (such as the PDO rules), so it only sees writes the object dictionary
/// itself would accept.
pub trait WriteGuard {
    /// Accept or refuse a write the object dictionary has validated.
    fn check_write(&mut self, request: &WriteRequest<'_>) -> Result<(), AbortCode> {
        let _ = request;
        Ok(())
    }
    /// Called after a write was stored.
    fn written(&mut self, index: u16, sub: u8) {
        let _ = (index, sub);
    }
}

/// The guard that accepts every write.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoGuard;

impl WriteGuard for NoGuard {}

/// A guard that refuses writes to the PDO parameters (0x1400..=0x1BFF) with 0x08000022
/// while `locked` is set, e.g. while the device is NMT operational. CiA 301 does not require
/// this, but allows it.
#[derive(Clone, Copy, Debug, Default)]
pub struct PdoLock {
    pub locked: bool,
}

impl WriteGuard for PdoLock {
    fn check_write(&mut self, r: &WriteRequest<'_>) -> Result<(), AbortCode> {
        if self.locked && (0x1400..=0x1BFF).contains(&r.index) {
            Err(AbortCode::DeviceState)
        } else {
            Ok(())
        }
    }
}

/// An [`ObjectAccess`] that runs network writes past a [`WriteGuard`]: hand it to the SDO
/// server. Build it with [`ObjectDictionary::guarded`].
pub struct Guarded<'a, G: ?Sized> {
    od: &'a mut ObjectDictionary,
    guard: &'a mut G,
}

impl<G: ?Sized> fmt::Debug for Guarded<'_, G> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Guarded")
            .field("od", &self.od)
            .finish_non_exhaustive()
    }
}

impl<G: WriteGuard + ?Sized> ObjectAccess for Guarded<'_, G> {
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, AbortCode> {
        self.od.read(index, sub, buf)
    }
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        self.od.write_with(index, sub, data, self.guard)
    }
}

/// The object dictionary of one device. See the [module documentation](self).
pub struct ObjectDictionary {
    slots: Vec<Slot>,
    entries: Vec<Entry>,
    dummies: u16,
    pdo_generation: u32,
    validators: Vec<WriteValidator>,
}

impl fmt::Debug for ObjectDictionary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ObjectDictionary")
            .field("objects", &self.slots.len())
            .field("entries", &self.entries.len())
            .field("pdo_generation", &self.pdo_generation)
            .field("validators", &self.validators.len())
            .finish()
    }
}

/// Whether `index` is a PDO communication or mapping parameter (CiA 301 7.5.2.35-38).
const fn is_pdo_parameter(index: u16) -> bool {
    matches!(index, 0x1400..=0x1BFF)
}

macro_rules! typed_accessors {
    ($($get:ident, $set:ident, $t:ty;)*) => {
        $(
            #[doc = concat!("The value of a `", stringify!($t), "` sub-object (application access).")]
            pub fn $get(&self, index: u16, sub: u8) -> Result<$t, OdError> {
                self.get::<$t>(index, sub)
            }
            #[doc = concat!("Set a `", stringify!($t), "` sub-object (application access).")]
            pub fn $set(&mut self, index: u16, sub: u8, value: $t) -> Result<(), OdError> {
                self.set::<$t>(index, sub, value)
            }
        )*
    };
}

impl ObjectDictionary {
    /// Build a dictionary from object definitions (in any order). It has no
    /// [`WriteValidator`]s: add the PDO parameter rules (`canopen::pdo::rules::VALIDATOR`)
    /// with [`add_validator`](Self::add_validator) if the network may configure its PDOs
    /// (a dictionary loaded from an EDS has them).
    pub fn new(defs: impl IntoIterator<Item = ObjectDef>) -> Result<Self, OdBuildError> {
        let mut defs: Vec<ObjectDef> = defs.into_iter().collect();
        defs.sort_by_key(|d| d.index);
        if let Some(w) = defs.windows(2).find(|w| w[0].index == w[1].index) {
            return Err(OdBuildError::DuplicateObject { index: w[0].index });
        }
        let total: usize = defs.iter().map(|d| d.subs.len() + 1).sum();
        let mut slots = Vec::with_capacity(defs.len());
        let mut entries = Vec::with_capacity(total);
        for mut def in defs {
            let index = def.index;
            def.subs.sort_by_key(|s| s.sub);
            if let Some(w) = def.subs.windows(2).find(|w| w[0].sub == w[1].sub) {
                return Err(OdBuildError::DuplicateSubIndex {
                    index,
                    sub: w[0].sub,
                });
            }
            match def.kind {
                ObjectKind::Var => {
                    if def.subs.len() != 1 || def.subs[0].sub != 0 {
                        return Err(OdBuildError::VarShape { index });
                    }
                }
                ObjectKind::Array | ObjectKind::Record => {
                    if def.subs.first().is_none_or(|s| s.sub != 0) {
                        let highest = def.subs.last().map_or(0, |s| s.sub);
                        def.subs.insert(
                            0,
                            SubObjectDef::new(
                                0,
                                "Highest sub-index supported",
                                DataType::Unsigned8,
                                AccessType::Const,
                            )
                            .with_default(highest),
                        );
                    }
                }
            }
            let first = entries.len() as u32;
            for sub in &def.subs {
                entries.push(build_entry(index, sub)?);
            }
            slots.push(Slot {
                index,
                name: def.name.into_boxed_str(),
                kind: def.kind,
                first,
                len: def.subs.len() as u16,
            });
        }
        Ok(ObjectDictionary {
            slots,
            entries,
            dummies: 0,
            pdo_generation: 0,
            validators: Vec::new(),
        })
    }

    // ---- lookup ----------------------------------------------------------------------

    fn slot(&self, index: u16) -> Option<&Slot> {
        let i = self.slots.binary_search_by_key(&index, |s| s.index).ok()?;
        Some(&self.slots[i])
    }

    fn slot_entries(&self, slot: &Slot) -> &[Entry] {
        &self.entries[slot.first as usize..slot.first as usize + slot.len as usize]
    }

    fn locate(&self, index: u16, sub: u8) -> Result<usize, OdError> {
        let slot = self.slot(index).ok_or(OdError::NoObject { index })?;
        let i = self
            .slot_entries(slot)
            .binary_search_by_key(&sub, |e| e.sub)
            .map_err(|_| OdError::NoSubIndex { index, sub })?;
        Ok(slot.first as usize + i)
    }

    /// Whether `index:sub` exists.
    pub fn contains(&self, index: u16, sub: u8) -> bool {
        self.locate(index, sub).is_ok()
    }

    /// The object at `index`.
    pub fn object(&self, index: u16) -> Option<ObjectRef<'_>> {
        let slot = self.slot(index)?;
        Some(ObjectRef {
            slot,
            entries: self.slot_entries(slot),
        })
    }

    /// All objects, by increasing index.
    pub fn objects(&self) -> impl Iterator<Item = ObjectRef<'_>> + '_ {
        self.slots.iter().map(|slot| ObjectRef {
            slot,
            entries: self.slot_entries(slot),
        })
    }

    /// The sub-object at `index:sub`.
    pub fn entry(&self, index: u16, sub: u8) -> Result<SubObjectRef<'_>, OdError> {
        let i = self.locate(index, sub)?;
        Ok(SubObjectRef {
            index,
            handle: EntryHandle(i as u32),
            entry: &self.entries[i],
        })
    }

    /// A handle for repeated access to `index:sub`.
    pub fn handle(&self, index: u16, sub: u8) -> Result<EntryHandle, OdError> {
        self.locate(index, sub).map(|i| EntryHandle(i as u32))
    }

    /// The sub-object a handle refers to. Panics on a handle from another dictionary that is
    /// out of bounds.
    pub fn entry_at(&self, handle: EntryHandle) -> SubObjectRef<'_> {
        let entry = &self.entries[handle.0 as usize];
        let index = self.index_of(handle);
        SubObjectRef {
            index,
            handle,
            entry,
        }
    }

    fn index_of(&self, handle: EntryHandle) -> u16 {
        let pos = self.slots.partition_point(|s| s.first <= handle.0);
        self.slots[pos.saturating_sub(1)].index
    }

    // ---- application access ------------------------------------------------------------

    /// The value of a numeric sub-object as a `T` (whose data type must match exactly).
    pub fn get<T: OdValue>(&self, index: u16, sub: u8) -> Result<T, OdError> {
        let i = self.locate(index, sub)?;
        let e = &self.entries[i];
        if e.data_type != T::DATA_TYPE {
            return Err(OdError::TypeMismatch {
                index,
                sub,
                actual: e.data_type,
                requested: T::DATA_TYPE,
            });
        }
        Ok(T::from_raw(e.raw()))
    }

    /// Set a numeric sub-object from a `T` (whose data type must match exactly). Access
    /// rights and limits are not checked: this is the device application's own access.
    pub fn set<T: OdValue>(&mut self, index: u16, sub: u8, value: T) -> Result<(), OdError> {
        self.set_value(index, sub, value.into_value())
    }

    /// [`get`](Self::get) through a handle.
    pub fn get_at<T: OdValue>(&self, handle: EntryHandle) -> Result<T, OdError> {
        let e = &self.entries[handle.0 as usize];
        if e.data_type != T::DATA_TYPE {
            return Err(OdError::TypeMismatch {
                index: self.index_of(handle),
                sub: e.sub,
                actual: e.data_type,
                requested: T::DATA_TYPE,
            });
        }
        Ok(T::from_raw(e.raw()))
    }

    /// [`set`](Self::set) through a handle.
    pub fn set_at<T: OdValue>(&mut self, handle: EntryHandle, value: T) -> Result<(), OdError> {
        self.set_value_at(handle, value.into_value())
    }

    /// The value of a numeric sub-object.
    pub fn value(&self, index: u16, sub: u8) -> Result<Value, OdError> {
        let i = self.locate(index, sub)?;
        let e = &self.entries[i];
        Value::from_raw(e.data_type, e.raw()).ok_or(OdError::NotNumeric {
            index,
            sub,
            actual: e.data_type,
        })
    }

    /// Set a numeric sub-object; the value's type must match the sub-object's.
    pub fn set_value(&mut self, index: u16, sub: u8, value: Value) -> Result<(), OdError> {
        let i = self.locate(index, sub)?;
        self.set_value_at(EntryHandle(i as u32), value)
    }

    /// [`value`](Self::value) through a handle.
    pub fn value_at(&self, handle: EntryHandle) -> Option<Value> {
        let e = &self.entries[handle.0 as usize];
        Value::from_raw(e.data_type, e.raw())
    }

    /// [`set_value`](Self::set_value) through a handle.
    pub fn set_value_at(&mut self, handle: EntryHandle, value: Value) -> Result<(), OdError> {
        let actual = self.entries[handle.0 as usize].data_type;
        if actual != value.data_type() {
            let index = self.index_of(handle);
            let e = &self.entries[handle.0 as usize];
            return Err(OdError::TypeMismatch {
                index,
                sub: e.sub,
                actual,
                requested: value.data_type(),
            });
        }
        let e = &mut self.entries[handle.0 as usize];
        e.value = Storage::Num(value.to_raw());
        if e.pdo_parameter {
            self.bump_pdo_generation();
        }
        Ok(())
    }

    /// The bytes of a string or domain sub-object.
    pub fn bytes(&self, index: u16, sub: u8) -> Result<&[u8], OdError> {
        let i = self.locate(index, sub)?;
        match &self.entries[i].value {
            Storage::Bytes(b) => Ok(b),
            Storage::Num(_) => Err(OdError::NotBytes {
                index,
                sub,
                actual: self.entries[i].data_type,
            }),
        }
    }

    /// Set a string or domain sub-object (up to its capacity; never allocates).
    pub fn set_bytes(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), OdError> {
        let i = self.locate(index, sub)?;
        let e = &mut self.entries[i];
        let capacity = e.capacity;
        match &mut e.value {
            Storage::Bytes(b) if data.len() <= capacity => {
                b.clear();
                b.extend_from_slice(data);
                Ok(())
            }
            Storage::Bytes(_) => Err(OdError::TooLong {
                index,
                sub,
                len: data.len(),
                capacity,
            }),
            Storage::Num(_) => Err(OdError::NotBytes {
                index,
                sub,
                actual: e.data_type,
            }),
        }
    }

    typed_accessors! {
        get_bool, set_bool, bool;
        get_i8, set_i8, i8;
        get_i16, set_i16, i16;
        get_i32, set_i32, i32;
        get_i64, set_i64, i64;
        get_u8, set_u8, u8;
        get_u16, set_u16, u16;
        get_u32, set_u32, u32;
        get_u64, set_u64, u64;
        get_f32, set_f32, f32;
        get_f64, set_f64, f64;
    }

    /// Raw bits of a numeric entry (crate-internal fast path for the PDO codec).
    pub(crate) fn raw_at(&self, handle: EntryHandle) -> u64 {
        self.entries[handle.0 as usize].raw()
    }

    /// Store raw bits into a numeric entry; returns whether the value changed.
    pub(crate) fn set_raw_at(&mut self, handle: EntryHandle, raw: u64) -> bool {
        let e = &mut self.entries[handle.0 as usize];
        let raw = match e.data_type {
            DataType::Boolean => (raw & 0xFF != 0) as u64,
            ty => raw & ty.raw_mask(),
        };
        match &mut e.value {
            Storage::Num(old) => {
                let changed = *old != raw;
                *old = raw;
                changed
            }
            Storage::Bytes(_) => false,
        }
    }

    pub(crate) fn entry_internal(&self, handle: EntryHandle) -> &Entry {
        &self.entries[handle.0 as usize]
    }

    // ---- defaults ----------------------------------------------------------------------

    /// Restore the power-on values of all objects whose index is in `range`.
    pub fn restore_defaults(&mut self, range: RangeInclusive<u16>) {
        let mut pdo = false;
        for slot in &self.slots {
            if !range.contains(&slot.index) {
                continue;
            }
            pdo |= is_pdo_parameter(slot.index);
            let first = slot.first as usize;
            for e in &mut self.entries[first..first + slot.len as usize] {
                match (&mut e.value, &e.default) {
                    (Storage::Bytes(b), Storage::Bytes(d)) => {
                        b.clear();
                        b.extend_from_slice(d);
                    }
                    (v, d) => *v = d.clone(),
                }
            }
        }
        if pdo {
            self.bump_pdo_generation();
        }
    }

    /// NMT reset communication: restore the communication area 0x1000..=0x1FFF
    /// (CiA 301 7.3.2.2.1).
    pub fn reset_communication(&mut self) {
        self.restore_defaults(0x1000..=0x1FFF);
    }

    /// NMT reset application: restore the manufacturer and profile areas 0x2000..=0x9FFF
    /// (CiA 301 7.3.2.2.1).
    pub fn reset_application(&mut self) {
        self.restore_defaults(0x2000..=0x9FFF);
    }

    // ---- PDO support ---------------------------------------------------------------------

    /// A counter incremented by every change to a PDO parameter (0x1400..=0x1BFF), from the
    /// network or the application; the PDO engine recompiles its mappings when it moves.
    pub fn pdo_generation(&self) -> u32 {
        self.pdo_generation
    }

    fn bump_pdo_generation(&mut self) {
        self.pdo_generation = self.pdo_generation.wrapping_add(1);
    }

    /// Declare whether the data type with code `code` (0x0001..=0x0007) may be mapped into
    /// RPDOs as a dummy entry (CiA 301 7.4.8.2; CiA 306 `[DummyUsage]`).
    pub fn set_dummy_usage(&mut self, code: u16, supported: bool) {
        if (1..=7).contains(&code) {
            if supported {
                self.dummies |= 1 << code;
            } else {
                self.dummies &= !(1 << code);
            }
        }
    }

    /// Whether the data type with code `code` is usable as an RPDO dummy entry.
    pub fn dummy_supported(&self, code: u16) -> bool {
        (1..=7).contains(&code) && self.dummies & (1 << code) != 0
    }

    // ---- network access ------------------------------------------------------------------

    /// Validate a network write without storing it: everything [`ObjectAccess::write`]
    /// checks except the guard.
    pub fn check_write(&self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        self.prepare_write(index, sub, data).map(|_| ())
    }

    fn prepare_write(
        &self,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<(usize, Option<Value>), AbortCode> {
        let i = self.locate(index, sub)?;
        let e = &self.entries[i];
        if !e.access.writable() {
            return Err(AbortCode::ReadOnly);
        }
        let value = match e.data_type.size() {
            Some(size) => {
                if data.len() > size {
                    return Err(AbortCode::LengthTooHigh);
                }
                if data.len() < size {
                    return Err(AbortCode::LengthTooLow);
                }
                let v = Value::from_le_bytes(e.data_type, data).ok_or(AbortCode::LengthMismatch)?;
                if e.data_type == DataType::Boolean && data[0] > 1 {
                    return Err(AbortCode::ValueRange);
                }
                check_range(v, e.low, e.high)?;
                Some(v)
            }
            None => {
                if data.len() > e.capacity {
                    return Err(AbortCode::LengthTooHigh);
                }
                None
            }
        };
        let request = WriteRequest {
            index,
            sub,
            data,
            value,
        };
        for v in self
            .validators
            .iter()
            .filter(|v| v.indices.contains(&index))
        {
            (v.check)(self, &request)?;
        }
        Ok((i, value))
    }

    /// Add a rule on network writes to `validator.indices` (at set-up: the list grows).
    /// Validators run in the order they were added; the first refusal wins.
    pub fn add_validator(&mut self, validator: WriteValidator) {
        self.validators.push(validator);
    }

    /// A network write (what an SDO download does), consulting `guard` last.
    pub fn write_with<G: WriteGuard + ?Sized>(
        &mut self,
        index: u16,
        sub: u8,
        data: &[u8],
        guard: &mut G,
    ) -> Result<(), AbortCode> {
        let (i, value) = self.prepare_write(index, sub, data)?;
        guard.check_write(&WriteRequest {
            index,
            sub,
            data,
            value,
        })?;
        let e = &mut self.entries[i];
        match (&mut e.value, value) {
            (Storage::Num(raw), Some(v)) => *raw = v.to_raw(),
            (Storage::Bytes(b), _) => {
                b.clear();
                b.extend_from_slice(data);
            }
            (Storage::Num(_), None) => return Err(AbortCode::General),
        }
        if is_pdo_parameter(index) {
            self.bump_pdo_generation();
        }
        guard.written(index, sub);
        Ok(())
    }

    /// An [`ObjectAccess`] whose writes pass `guard`.
    pub fn guarded<'a, G: WriteGuard + ?Sized>(&'a mut self, guard: &'a mut G) -> Guarded<'a, G> {
        Guarded { od: self, guard }
    }
}

impl ObjectAccess for ObjectDictionary {
    /// SDO upload: 0x06020000 / 0x06090011 if absent, 0x06010001 if write-only,
    /// 0x05040005 if `buf` is too small.
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, AbortCode> {
        let i = self.locate(index, sub)?;
        let e = &self.entries[i];
        if !e.access.readable() {
            return Err(AbortCode::WriteOnly);
        }
        match &e.value {
            Storage::Num(raw) => {
                let size = e.data_type.size().unwrap_or(8);
                let out = buf.get_mut(..size).ok_or(AbortCode::OutOfMemory)?;
                out.copy_from_slice(&raw.to_le_bytes()[..size]);
                Ok(size)
            }
            Storage::Bytes(b) => {
                let out = buf.get_mut(..b.len()).ok_or(AbortCode::OutOfMemory)?;
                out.copy_from_slice(b);
                Ok(b.len())
            }
        }
    }

    /// SDO download with no application guard; see [`ObjectDictionary::write_with`].
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        self.write_with(index, sub, data, &mut NoGuard)
    }
}

/// CiA 301 value-range check: 0x06090032 below `low`, 0x06090031 above `high`,
/// 0x06090030 for a NaN against any limit.
fn check_range(v: Value, low: Option<Value>, high: Option<Value>) -> Result<(), AbortCode> {
    use core::cmp::Ordering;
    let cmp = |limit: Value| -> Option<Ordering> {
        match (v.as_i128(), limit.as_i128()) {
            (Some(a), Some(b)) => Some(a.cmp(&b)),
            _ => v.as_f64().partial_cmp(&limit.as_f64()),
        }
    };
    if let Some(lo) = low {
        match cmp(lo) {
            None => return Err(AbortCode::ValueRange),
            Some(Ordering::Less) => return Err(AbortCode::ValueTooLow),
            _ => {}
        }
    }
    if let Some(hi) = high {
        match cmp(hi) {
            None => return Err(AbortCode::ValueRange),
            Some(Ordering::Greater) => return Err(AbortCode::ValueTooHigh),
            _ => {}
        }
    }
    Ok(())
}

fn build_entry(index: u16, def: &SubObjectDef) -> Result<Entry, OdBuildError> {
    let sub = def.sub;
    let ty = def.data_type;
    if !ty.is_numeric() && !ty.is_bytes() {
        return Err(OdBuildError::UnsupportedDataType {
            index,
            sub,
            data_type: ty,
        });
    }
    for limit in [def.low_limit, def.high_limit].into_iter().flatten() {
        if limit.data_type() != ty {
            return Err(OdBuildError::LimitType {
                index,
                sub,
                data_type: ty,
            });
        }
    }
    if let (Some(lo), Some(hi)) = (def.low_limit, def.high_limit)
        && check_range(lo, None, Some(hi)).is_err()
    {
        return Err(OdBuildError::LimitsInverted { index, sub });
    }
    let (storage, capacity) = if ty.is_numeric() {
        let raw = match &def.default {
            DefaultValue::Zero => 0,
            DefaultValue::Value(v) if v.data_type() == ty => {
                check_range(*v, def.low_limit, def.high_limit)
                    .map_err(|_| OdBuildError::DefaultOutOfRange { index, sub })?;
                v.to_raw()
            }
            _ => {
                return Err(OdBuildError::DefaultType {
                    index,
                    sub,
                    data_type: ty,
                });
            }
        };
        (Storage::Num(raw), ty.size().unwrap_or(8))
    } else {
        let bytes: &[u8] = match &def.default {
            DefaultValue::Zero => &[],
            DefaultValue::Bytes(b) => b,
            DefaultValue::Value(_) => {
                return Err(OdBuildError::DefaultType {
                    index,
                    sub,
                    data_type: ty,
                });
            }
        };
        let capacity = def
            .capacity
            .unwrap_or(DEFAULT_BYTES_CAPACITY.max(bytes.len()));
        if bytes.len() > capacity {
            return Err(OdBuildError::DefaultTooLong {
                index,
                sub,
                len: bytes.len(),
                capacity,
            });
        }
        let mut buf = Vec::with_capacity(capacity);
        buf.extend_from_slice(bytes);
        (Storage::Bytes(buf), capacity)
    };
    Ok(Entry {
        sub,
        name: def.name.clone().into_boxed_str(),
        data_type: ty,
        access: def.access,
        pdo_mappable: def.pdo_mappable,
        low: def.low_limit,
        high: def.high_limit,
        capacity,
        pdo_parameter: is_pdo_parameter(index),
        default: match &storage {
            Storage::Num(raw) => Storage::Num(*raw),
            Storage::Bytes(b) => Storage::Bytes(b.clone()),
        },
        value: storage,
    })
}
