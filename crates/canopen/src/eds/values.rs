//! Values in an EDS (CiA 306 4.5.2): integers in decimal, hexadecimal, octal or relative to
//! `$NODEID`, numbers of a data type, octet and visible strings.

use super::EdsErrorKind;
use crate::node::NodeId;
use crate::od::{DataType, Value};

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
pub(super) fn parse_value(
    text: &str,
    ty: DataType,
    node: Option<NodeId>,
) -> Result<Value, EdsErrorKind> {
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

pub(super) fn parse_bytes(text: &str, ty: DataType) -> Result<Vec<u8>, EdsErrorKind> {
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
