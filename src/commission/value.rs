//! SDO values on the command line: `--type` names, parsing VALUE, printing what was read.

use std::fmt::Write as _;

/// The CiA 301 basic types the commissioning commands speak.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ValueType {
    U8,
    U16,
    U32,
    U64,
    I8,
    I16,
    I32,
    I64,
    F32,
    F64,
    /// VISIBLE_STRING.
    Str,
    /// OCTET_STRING / DOMAIN as hex bytes (`DE:AD:BE:EF` or `deadbeef`).
    Hex,
}

impl ValueType {
    /// Size in bytes of a fixed-size type.
    pub fn size(self) -> Option<usize> {
        Some(match self {
            ValueType::U8 | ValueType::I8 => 1,
            ValueType::U16 | ValueType::I16 => 2,
            ValueType::U32 | ValueType::I32 | ValueType::F32 => 4,
            ValueType::U64 | ValueType::I64 | ValueType::F64 => 8,
            ValueType::Str | ValueType::Hex => return None,
        })
    }
}

/// Why a VALUE on the command line is not a value of its `--type`, or a read value not one of
/// the `--type` asked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ValueError {
    #[error("`{text}` is not an integer")]
    NotInteger { text: String },
    #[error("`{text}` is outside {min} ..= {max} for {ty:?}")]
    OutOfRange {
        text: String,
        min: i128,
        max: i128,
        ty: ValueType,
    },
    #[error("`{text}` is not a number")]
    NotNumber { text: String },
    #[error("`{text}` has an odd number of hex digits")]
    OddHexDigits { text: String },
    #[error("`{text}` is not hex bytes")]
    NotHex { text: String },
    #[error("the object holds {len} bytes ({hex}); {ty:?} needs {size}: pick another --type")]
    SizeMismatch {
        len: usize,
        hex: String,
        ty: ValueType,
        size: usize,
    },
}

/// VALUE as little-endian bytes of `ty`. Integers take decimal or `0x` hex.
///
/// # Errors
/// A [`ValueError`] naming the text and what it should be.
pub fn parse_value(text: &str, ty: ValueType) -> Result<Vec<u8>, ValueError> {
    let int = |min: i128, max: i128| -> Result<i128, ValueError> {
        let t = text.trim();
        let (neg, digits) = match t.strip_prefix('-') {
            Some(rest) => (true, rest),
            None => (false, t),
        };
        let v = match digits
            .strip_prefix("0x")
            .or_else(|| digits.strip_prefix("0X"))
        {
            Some(hex) => i128::from_str_radix(hex, 16),
            None => digits.parse::<i128>(),
        }
        .map_err(|_| ValueError::NotInteger { text: text.into() })?;
        let v = if neg { -v } else { v };
        if v < min || v > max {
            return Err(ValueError::OutOfRange {
                text: text.into(),
                min,
                max,
                ty,
            });
        }
        Ok(v)
    };
    Ok(match ty {
        ValueType::U8 => (int(0, u8::MAX.into())? as u8).to_le_bytes().to_vec(),
        ValueType::U16 => (int(0, u16::MAX.into())? as u16).to_le_bytes().to_vec(),
        ValueType::U32 => (int(0, u32::MAX.into())? as u32).to_le_bytes().to_vec(),
        ValueType::U64 => (int(0, u64::MAX.into())? as u64).to_le_bytes().to_vec(),
        ValueType::I8 => (int(i8::MIN.into(), i8::MAX.into())? as i8)
            .to_le_bytes()
            .to_vec(),
        ValueType::I16 => (int(i16::MIN.into(), i16::MAX.into())? as i16)
            .to_le_bytes()
            .to_vec(),
        ValueType::I32 => (int(i32::MIN.into(), i32::MAX.into())? as i32)
            .to_le_bytes()
            .to_vec(),
        ValueType::I64 => (int(i64::MIN.into(), i64::MAX.into())? as i64)
            .to_le_bytes()
            .to_vec(),
        ValueType::F32 => {
            let v: f32 = text
                .trim()
                .parse()
                .map_err(|_| ValueError::NotNumber { text: text.into() })?;
            v.to_le_bytes().to_vec()
        }
        ValueType::F64 => {
            let v: f64 = text
                .trim()
                .parse()
                .map_err(|_| ValueError::NotNumber { text: text.into() })?;
            v.to_le_bytes().to_vec()
        }
        ValueType::Str => text.as_bytes().to_vec(),
        ValueType::Hex => {
            let clean: String = text
                .chars()
                .filter(|c| !matches!(c, ':' | ' ' | '-'))
                .collect();
            if !clean.len().is_multiple_of(2) {
                return Err(ValueError::OddHexDigits { text: text.into() });
            }
            (0..clean.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&clean[i..i + 2], 16))
                .collect::<Result<_, _>>()
                .map_err(|_| ValueError::NotHex { text: text.into() })?
        }
    })
}

/// A read value: as `ty` when given (its size must match), otherwise hex bytes plus, for up
/// to 8 bytes, the unsigned little-endian reading.
///
/// # Errors
/// [`ValueError::SizeMismatch`] when `ty` has a size other than `data`'s.
pub fn format_value(data: &[u8], ty: Option<ValueType>) -> Result<String, ValueError> {
    let hex = hex_bytes(data);
    let Some(ty) = ty else {
        if data.is_empty() {
            return Ok("(empty)".to_string());
        }
        if data.len() <= 8 {
            let mut buf = [0u8; 8];
            buf[..data.len()].copy_from_slice(data);
            let v = u64::from_le_bytes(buf);
            return Ok(format!(
                "{hex} (unsigned {v}, 0x{v:0w$X})",
                w = data.len() * 2
            ));
        }
        return Ok(format!("{hex} ({} bytes)", data.len()));
    };
    if let Some(size) = ty.size()
        && data.len() != size
    {
        return Err(ValueError::SizeMismatch {
            len: data.len(),
            hex,
            ty,
            size,
        });
    }
    let mut b = [0u8; 8];
    b[..data.len().min(8)].copy_from_slice(&data[..data.len().min(8)]);
    Ok(match ty {
        ValueType::U8 => format!("{} (0x{:02X})", b[0], b[0]),
        ValueType::U16 => {
            let v = u16::from_le_bytes([b[0], b[1]]);
            format!("{v} (0x{v:04X})")
        }
        ValueType::U32 => {
            let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            format!("{v} (0x{v:08X})")
        }
        ValueType::U64 => {
            let v = u64::from_le_bytes(b);
            format!("{v} (0x{v:016X})")
        }
        ValueType::I8 => (b[0] as i8).to_string(),
        ValueType::I16 => i16::from_le_bytes([b[0], b[1]]).to_string(),
        ValueType::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]).to_string(),
        ValueType::I64 => i64::from_le_bytes(b).to_string(),
        ValueType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]).to_string(),
        ValueType::F64 => f64::from_le_bytes(b).to_string(),
        ValueType::Str => format!("{:?}", String::from_utf8_lossy(data)),
        ValueType::Hex => hex,
    })
}

/// `DE AD BE EF`.
pub(crate) fn hex_bytes(data: &[u8]) -> String {
    let mut s = String::with_capacity(data.len() * 3);
    for (i, b) in data.iter().enumerate() {
        if i > 0 {
            s.push(' ');
        }
        let _ = write!(s, "{b:02X}");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_format_round_trip() {
        assert_eq!(
            parse_value("0x1A00", ValueType::U16).unwrap(),
            vec![0x00, 0x1A]
        );
        assert_eq!(parse_value("-2", ValueType::I8).unwrap(), vec![0xFE]);
        assert_eq!(
            parse_value("256", ValueType::U8).unwrap_err().to_string(),
            "`256` is outside 0 ..= 255 for U8"
        );
        assert_eq!(
            parse_value("x", ValueType::U32).unwrap_err(),
            ValueError::NotInteger { text: "x".into() }
        );
        assert!(matches!(
            parse_value("abc", ValueType::Hex),
            Err(ValueError::OddHexDigits { .. })
        ));
        assert_eq!(
            parse_value("de:ad", ValueType::Hex).unwrap(),
            vec![0xDE, 0xAD]
        );
        assert_eq!(
            format_value(&[0x92, 0x01, 0x02, 0x00], Some(ValueType::U32)).unwrap(),
            "131474 (0x00020192)"
        );
        assert_eq!(
            format_value(&[0x92, 0x01], None).unwrap(),
            "92 01 (unsigned 402, 0x0192)"
        );
        assert!(
            format_value(&[1, 2], Some(ValueType::U32))
                .unwrap_err()
                .to_string()
                .contains("holds 2 bytes")
        );
        assert_eq!(
            format_value(b"drive", Some(ValueType::Str)).unwrap(),
            "\"drive\""
        );
    }
}
