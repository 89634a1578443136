//! Data types, values, access types and object codes of the object dictionary
//! (CiA 301 7.1 data types, 7.4.3 object codes, 7.4.5 access attributes; CiA 306 4.6.3).

use core::fmt;

/// A CiA 301 static data type (CiA 301 7.4.7, table 44, object indices 0x0001..0x001B).
///
/// Codes the crate does not store (INTEGER24, TIME_OF_DAY, ...) keep their raw value in
/// [`DataType::Unknown`]; the EDS loader refuses them with a message naming the code.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum DataType {
    /// 0x0001 BOOLEAN (one byte over SDO, 0 or 1).
    Boolean,
    /// 0x0002 INTEGER8.
    Integer8,
    /// 0x0003 INTEGER16.
    Integer16,
    /// 0x0004 INTEGER32.
    Integer32,
    /// 0x0005 UNSIGNED8.
    Unsigned8,
    /// 0x0006 UNSIGNED16.
    Unsigned16,
    /// 0x0007 UNSIGNED32.
    Unsigned32,
    /// 0x0008 REAL32 (IEEE 754 single).
    Real32,
    /// 0x0009 VISIBLE_STRING.
    VisibleString,
    /// 0x000A OCTET_STRING.
    OctetString,
    /// 0x000B UNICODE_STRING.
    UnicodeString,
    /// 0x000F DOMAIN.
    Domain,
    /// 0x0011 REAL64 (IEEE 754 double).
    Real64,
    /// 0x0015 INTEGER64.
    Integer64,
    /// 0x001B UNSIGNED64.
    Unsigned64,
    /// Any other data type code.
    Unknown(u16),
}

impl DataType {
    /// The CiA 301 data type code (the object index of its definition).
    pub const fn code(self) -> u16 {
        match self {
            DataType::Boolean => 0x0001,
            DataType::Integer8 => 0x0002,
            DataType::Integer16 => 0x0003,
            DataType::Integer32 => 0x0004,
            DataType::Unsigned8 => 0x0005,
            DataType::Unsigned16 => 0x0006,
            DataType::Unsigned32 => 0x0007,
            DataType::Real32 => 0x0008,
            DataType::VisibleString => 0x0009,
            DataType::OctetString => 0x000A,
            DataType::UnicodeString => 0x000B,
            DataType::Domain => 0x000F,
            DataType::Real64 => 0x0011,
            DataType::Integer64 => 0x0015,
            DataType::Unsigned64 => 0x001B,
            DataType::Unknown(code) => code,
        }
    }

    /// The data type with the given CiA 301 code.
    pub const fn from_code(code: u16) -> DataType {
        match code {
            0x0001 => DataType::Boolean,
            0x0002 => DataType::Integer8,
            0x0003 => DataType::Integer16,
            0x0004 => DataType::Integer32,
            0x0005 => DataType::Unsigned8,
            0x0006 => DataType::Unsigned16,
            0x0007 => DataType::Unsigned32,
            0x0008 => DataType::Real32,
            0x0009 => DataType::VisibleString,
            0x000A => DataType::OctetString,
            0x000B => DataType::UnicodeString,
            0x000F => DataType::Domain,
            0x0011 => DataType::Real64,
            0x0015 => DataType::Integer64,
            0x001B => DataType::Unsigned64,
            other => DataType::Unknown(other),
        }
    }

    /// Size in bytes of a fixed-size (numeric) type; `None` for strings, DOMAIN and unknown
    /// types.
    pub const fn size(self) -> Option<usize> {
        match self {
            DataType::Boolean | DataType::Integer8 | DataType::Unsigned8 => Some(1),
            DataType::Integer16 | DataType::Unsigned16 => Some(2),
            DataType::Integer32 | DataType::Unsigned32 | DataType::Real32 => Some(4),
            DataType::Integer64 | DataType::Unsigned64 | DataType::Real64 => Some(8),
            _ => None,
        }
    }

    /// Size in bits of a fixed-size type (what a PDO mapping entry of this type carries).
    pub const fn bits(self) -> Option<u8> {
        match self.size() {
            Some(n) => Some((n * 8) as u8),
            None => None,
        }
    }

    /// A numeric type: stored in place, PDO-mappable, range-checkable.
    pub const fn is_numeric(self) -> bool {
        self.size().is_some()
    }

    /// A byte-sequence type (VISIBLE_STRING, OCTET_STRING, UNICODE_STRING, DOMAIN).
    pub const fn is_bytes(self) -> bool {
        matches!(
            self,
            DataType::VisibleString
                | DataType::OctetString
                | DataType::UnicodeString
                | DataType::Domain
        )
    }

    /// INTEGER8..INTEGER64.
    pub const fn is_signed(self) -> bool {
        matches!(
            self,
            DataType::Integer8 | DataType::Integer16 | DataType::Integer32 | DataType::Integer64
        )
    }

    /// REAL32 or REAL64.
    pub const fn is_real(self) -> bool {
        matches!(self, DataType::Real32 | DataType::Real64)
    }

    /// Whether the type can be used as a dummy mapping entry in an RPDO (CiA 301 7.4.8.2:
    /// the static data types 0x0001..0x0007).
    pub const fn is_dummy_capable(self) -> bool {
        matches!(self.code(), 0x0001..=0x0007)
    }

    /// The name used in the standard (`UNSIGNED16`).
    pub const fn name(self) -> &'static str {
        match self {
            DataType::Boolean => "BOOLEAN",
            DataType::Integer8 => "INTEGER8",
            DataType::Integer16 => "INTEGER16",
            DataType::Integer32 => "INTEGER32",
            DataType::Unsigned8 => "UNSIGNED8",
            DataType::Unsigned16 => "UNSIGNED16",
            DataType::Unsigned32 => "UNSIGNED32",
            DataType::Real32 => "REAL32",
            DataType::VisibleString => "VISIBLE_STRING",
            DataType::OctetString => "OCTET_STRING",
            DataType::UnicodeString => "UNICODE_STRING",
            DataType::Domain => "DOMAIN",
            DataType::Real64 => "REAL64",
            DataType::Integer64 => "INTEGER64",
            DataType::Unsigned64 => "UNSIGNED64",
            DataType::Unknown(_) => "unknown data type",
        }
    }

    /// Mask of the significant bits of a fixed-size type's raw value.
    pub(crate) const fn raw_mask(self) -> u64 {
        match self.size() {
            Some(8) | None => u64::MAX,
            Some(n) => (1u64 << (n * 8)) - 1,
        }
    }
}

impl fmt::Display for DataType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DataType::Unknown(code) => write!(f, "data type 0x{code:04X}"),
            other => f.write_str(other.name()),
        }
    }
}

/// Access attribute of a sub-object (CiA 301 7.4.5; CiA 306 4.6.3.2 `AccessType`).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum AccessType {
    /// `ro`: read only; the value may change (e.g. a process input).
    ReadOnly,
    /// `wo`: write only.
    WriteOnly,
    /// `rw`: read and write.
    ReadWrite,
    /// `rwr`: read and write, typically mapped to a TPDO (process input).
    ReadWriteRead,
    /// `rww`: read and write, typically mapped to an RPDO (process output).
    ReadWriteWrite,
    /// `const`: read only, never changes.
    Const,
}

impl AccessType {
    /// Whether an SDO upload (read) is allowed.
    pub const fn readable(self) -> bool {
        !matches!(self, AccessType::WriteOnly)
    }
    /// Whether an SDO download (write) is allowed.
    pub const fn writable(self) -> bool {
        !matches!(self, AccessType::ReadOnly | AccessType::Const)
    }
    /// The CiA 306 spelling (`rw`, `const`, ...).
    pub const fn as_str(self) -> &'static str {
        match self {
            AccessType::ReadOnly => "ro",
            AccessType::WriteOnly => "wo",
            AccessType::ReadWrite => "rw",
            AccessType::ReadWriteRead => "rwr",
            AccessType::ReadWriteWrite => "rww",
            AccessType::Const => "const",
        }
    }
    /// Parse the CiA 306 spelling, ignoring ASCII case.
    pub fn parse(text: &str) -> Option<AccessType> {
        let t = text.trim();
        [
            AccessType::ReadOnly,
            AccessType::WriteOnly,
            AccessType::ReadWrite,
            AccessType::ReadWriteRead,
            AccessType::ReadWriteWrite,
            AccessType::Const,
        ]
        .into_iter()
        .find(|a| a.as_str().eq_ignore_ascii_case(t))
    }
}

impl fmt::Display for AccessType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Object code of an object (CiA 301 7.4.3, table 42; CiA 306 `ObjectType`).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum ObjectKind {
    /// 0x7 VAR: a single value at sub-index 0.
    Var,
    /// 0x8 ARRAY: sub-index 0 holds the number of entries, all entries share one type.
    Array,
    /// 0x9 RECORD: sub-index 0 holds the highest sub-index, entries have their own types.
    Record,
}

impl ObjectKind {
    /// The object code (0x7, 0x8, 0x9).
    pub const fn code(self) -> u8 {
        match self {
            ObjectKind::Var => 0x7,
            ObjectKind::Array => 0x8,
            ObjectKind::Record => 0x9,
        }
    }
    /// The kind with this object code; DOMAIN objects (0x2) are treated as VAR, as CiA 306
    /// describes them with a single section.
    pub const fn from_code(code: u8) -> Option<ObjectKind> {
        match code {
            0x2 | 0x7 => Some(ObjectKind::Var),
            0x8 => Some(ObjectKind::Array),
            0x9 => Some(ObjectKind::Record),
            _ => None,
        }
    }
}

/// A numeric value of one of the CiA 301 fixed-size data types.
///
/// Strings and domains are not `Value`s: they are read and written as byte slices
/// ([`ObjectDictionary::bytes`](super::ObjectDictionary::bytes)).
#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Value {
    Bool(bool),
    I8(i8),
    I16(i16),
    I32(i32),
    I64(i64),
    U8(u8),
    U16(u16),
    U32(u32),
    U64(u64),
    F32(f32),
    F64(f64),
}

impl Value {
    /// The data type of this value.
    pub const fn data_type(self) -> DataType {
        match self {
            Value::Bool(_) => DataType::Boolean,
            Value::I8(_) => DataType::Integer8,
            Value::I16(_) => DataType::Integer16,
            Value::I32(_) => DataType::Integer32,
            Value::I64(_) => DataType::Integer64,
            Value::U8(_) => DataType::Unsigned8,
            Value::U16(_) => DataType::Unsigned16,
            Value::U32(_) => DataType::Unsigned32,
            Value::U64(_) => DataType::Unsigned64,
            Value::F32(_) => DataType::Real32,
            Value::F64(_) => DataType::Real64,
        }
    }

    /// The raw little-endian bit pattern, zero-extended to 64 bits (two's complement
    /// truncated to the type's width for signed types, IEEE bits for reals).
    pub const fn to_raw(self) -> u64 {
        match self {
            Value::Bool(b) => b as u64,
            Value::I8(v) => v as u8 as u64,
            Value::I16(v) => v as u16 as u64,
            Value::I32(v) => v as u32 as u64,
            Value::I64(v) => v as u64,
            Value::U8(v) => v as u64,
            Value::U16(v) => v as u64,
            Value::U32(v) => v as u64,
            Value::U64(v) => v,
            Value::F32(v) => v.to_bits() as u64,
            Value::F64(v) => v.to_bits(),
        }
    }

    /// The value of type `ty` whose raw bit pattern is `raw` (extra high bits ignored);
    /// `None` for non-numeric types.
    pub const fn from_raw(ty: DataType, raw: u64) -> Option<Value> {
        Some(match ty {
            DataType::Boolean => Value::Bool(raw & 1 != 0),
            DataType::Integer8 => Value::I8(raw as u8 as i8),
            DataType::Integer16 => Value::I16(raw as u16 as i16),
            DataType::Integer32 => Value::I32(raw as u32 as i32),
            DataType::Integer64 => Value::I64(raw as i64),
            DataType::Unsigned8 => Value::U8(raw as u8),
            DataType::Unsigned16 => Value::U16(raw as u16),
            DataType::Unsigned32 => Value::U32(raw as u32),
            DataType::Unsigned64 => Value::U64(raw),
            DataType::Real32 => Value::F32(f32::from_bits(raw as u32)),
            DataType::Real64 => Value::F64(f64::from_bits(raw)),
            _ => return None,
        })
    }

    /// Decode the SDO/PDO byte form (little endian, CiA 301 7.1.3). `data` must have exactly
    /// the type's size.
    pub fn from_le_bytes(ty: DataType, data: &[u8]) -> Option<Value> {
        let size = ty.size()?;
        if data.len() != size {
            return None;
        }
        let mut buf = [0u8; 8];
        buf[..size].copy_from_slice(data);
        Value::from_raw(ty, u64::from_le_bytes(buf))
    }

    /// Write the little-endian byte form into `out` and return its length; `None` if `out`
    /// is too short.
    pub fn write_le_bytes(self, out: &mut [u8]) -> Option<usize> {
        let size = self.data_type().size().unwrap_or(8);
        let bytes = self.to_raw().to_le_bytes();
        out.get_mut(..size)?.copy_from_slice(&bytes[..size]);
        Some(size)
    }

    /// The value as a wide integer, for range comparisons (`None` for reals).
    pub(crate) const fn as_i128(self) -> Option<i128> {
        Some(match self {
            Value::Bool(b) => b as i128,
            Value::I8(v) => v as i128,
            Value::I16(v) => v as i128,
            Value::I32(v) => v as i128,
            Value::I64(v) => v as i128,
            Value::U8(v) => v as i128,
            Value::U16(v) => v as i128,
            Value::U32(v) => v as i128,
            Value::U64(v) => v as i128,
            Value::F32(_) | Value::F64(_) => return None,
        })
    }

    /// The value as `f64` (exact for all integer types up to 2^53).
    pub fn as_f64(self) -> f64 {
        match self {
            Value::F32(v) => v as f64,
            Value::F64(v) => v,
            other => other.as_i128().unwrap_or(0) as f64,
        }
    }

    /// The value as `i64` if it is an integer that fits.
    pub fn as_i64(self) -> Option<i64> {
        self.as_i128().and_then(|v| i64::try_from(v).ok())
    }

    /// The value as `u64` if it is a non-negative integer.
    pub fn as_u64(self) -> Option<u64> {
        self.as_i128().and_then(|v| u64::try_from(v).ok())
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Value::Bool(v) => write!(f, "{v}"),
            Value::I8(v) => write!(f, "{v}"),
            Value::I16(v) => write!(f, "{v}"),
            Value::I32(v) => write!(f, "{v}"),
            Value::I64(v) => write!(f, "{v}"),
            Value::U8(v) => write!(f, "{v}"),
            Value::U16(v) => write!(f, "{v}"),
            Value::U32(v) => write!(f, "{v}"),
            Value::U64(v) => write!(f, "{v}"),
            Value::F32(v) => write!(f, "{v}"),
            Value::F64(v) => write!(f, "{v}"),
        }
    }
}

mod sealed {
    pub trait Sealed {}
}

/// A Rust type that stores one CiA 301 numeric data type exactly: `bool`, `i8`..`i64`,
/// `u8`..`u64`, `f32`, `f64`. Used by the typed getters and setters
/// ([`ObjectDictionary::get`](super::ObjectDictionary::get)).
pub trait OdValue: Copy + sealed::Sealed {
    /// The data type this Rust type stands for.
    const DATA_TYPE: DataType;
    /// Into the generic value.
    fn into_value(self) -> Value;
    /// From the raw bit pattern of a value of [`Self::DATA_TYPE`].
    fn from_raw(raw: u64) -> Self;
}

macro_rules! od_value {
    ($($t:ty => $variant:ident, $dt:ident, |$r:ident| $from:expr;)*) => {
        $(
            impl sealed::Sealed for $t {}
            impl OdValue for $t {
                const DATA_TYPE: DataType = DataType::$dt;
                fn into_value(self) -> Value {
                    Value::$variant(self)
                }
                fn from_raw($r: u64) -> Self {
                    $from
                }
            }
            impl From<$t> for Value {
                fn from(v: $t) -> Value {
                    Value::$variant(v)
                }
            }
        )*
    };
}

od_value! {
    bool => Bool, Boolean, |r| r & 1 != 0;
    i8 => I8, Integer8, |r| r as u8 as i8;
    i16 => I16, Integer16, |r| r as u16 as i16;
    i32 => I32, Integer32, |r| r as u32 as i32;
    i64 => I64, Integer64, |r| r as i64;
    u8 => U8, Unsigned8, |r| r as u8;
    u16 => U16, Unsigned16, |r| r as u16;
    u32 => U32, Unsigned32, |r| r as u32;
    u64 => U64, Unsigned64, |r| r;
    f32 => F32, Real32, |r| f32::from_bits(r as u32);
    f64 => F64, Real64, |r| f64::from_bits(r);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for code in 0..0x30u16 {
            assert_eq!(DataType::from_code(code).code(), code);
        }
        assert_eq!(DataType::Unsigned16.bits(), Some(16));
        assert_eq!(DataType::VisibleString.size(), None);
    }

    #[test]
    fn raw_round_trip() {
        let vals = [
            Value::Bool(true),
            Value::I8(-3),
            Value::I16(-300),
            Value::I32(-70000),
            Value::I64(i64::MIN),
            Value::U8(200),
            Value::U16(0xBEEF),
            Value::U32(0xDEAD_BEEF),
            Value::U64(u64::MAX),
            Value::F32(1.5),
            Value::F64(-2.25),
        ];
        for v in vals {
            let ty = v.data_type();
            assert_eq!(Value::from_raw(ty, v.to_raw()), Some(v));
            assert_eq!(v.to_raw() & !ty.raw_mask(), 0);
            let mut b = [0u8; 8];
            let n = v.write_le_bytes(&mut b).unwrap();
            assert_eq!(Value::from_le_bytes(ty, &b[..n]), Some(v));
        }
        assert_eq!(AccessType::parse("RWW"), Some(AccessType::ReadWriteWrite));
        assert_eq!(AccessType::parse("rx"), None);
    }
}
