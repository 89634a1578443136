//! Encoding and decoding PDO payloads by a compiled mapping (CiA 301 7.4.7.1: data is
//! transmitted least significant bit first; mapped objects are packed in mapping order
//! starting at bit 0 of byte 0, with no padding, so any bit length works).
//!
//! The payload is handled as one little-endian `u64`; a field is `bits` bits at `offset`.

use super::mapping::{CompiledMapping, Field, FieldMask};
use crate::frame::{CanId, Frame};
use crate::od::{DataType, ObjectDictionary, Value};

/// Why a payload could not be encoded or decoded.
#[derive(Clone, Copy, PartialEq, Eq, Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CodecError {
    #[error("PDO payload is {actual} bytes; the mapping needs {expected}")]
    TooShort { expected: usize, actual: usize },
    #[error("{actual} values given for a mapping of {expected} objects")]
    ValueCount { expected: usize, actual: usize },
    #[error("field {field} is {expected}, value given is {actual}")]
    TypeMismatch {
        field: usize,
        expected: DataType,
        actual: DataType,
    },
}

const fn field_mask(bits: u8) -> u64 {
    if bits >= 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    }
}

impl Field {
    /// Extract this field's raw bits from the payload word, extended to the data type's
    /// width (sign-extended for signed integers mapped with fewer bits).
    #[inline]
    pub(crate) fn extract(&self, word: u64) -> u64 {
        let bits = self.entry.bits;
        let mask = field_mask(bits);
        let mut raw = (word >> self.offset) & mask;
        if self.data_type.is_signed() && bits < 64 && (raw >> (bits - 1)) & 1 == 1 {
            raw |= !mask & self.data_type.raw_mask();
        }
        raw
    }

    /// Insert raw bits (truncated to the field length) into the payload word.
    #[inline]
    pub(crate) fn insert(&self, word: &mut u64, raw: u64) {
        let mask = field_mask(self.entry.bits);
        *word &= !(mask << self.offset);
        *word |= (raw & mask) << self.offset;
    }
}

fn word_of(data: &[u8]) -> u64 {
    let mut buf = [0u8; 8];
    let n = data.len().min(8);
    buf[..n].copy_from_slice(&data[..n]);
    u64::from_le_bytes(buf)
}

impl CompiledMapping {
    fn check_len(&self, data: &[u8]) -> Result<(), CodecError> {
        if data.len() < self.byte_len() {
            Err(CodecError::TooShort {
                expected: self.byte_len(),
                actual: data.len(),
            })
        } else {
            Ok(())
        }
    }

    /// Encode raw field values (one per field, dummies ignored) into `out`; returns the
    /// payload length. Bytes past it are zero.
    pub fn encode_raw(&self, raws: &[u64], out: &mut [u8; 8]) -> Result<usize, CodecError> {
        if raws.len() != self.fields.len() {
            return Err(CodecError::ValueCount {
                expected: self.fields.len(),
                actual: raws.len(),
            });
        }
        let mut word = 0u64;
        for (f, &raw) in self.fields.iter().zip(raws) {
            if !f.is_dummy() {
                f.insert(&mut word, raw);
            }
        }
        *out = word.to_le_bytes();
        Ok(self.byte_len())
    }

    /// Decode raw field values (one per field; dummies decode as the skipped bits).
    /// Extra payload bytes are ignored; a short payload is [`CodecError::TooShort`].
    pub fn decode_raw(&self, data: &[u8], out: &mut [u64]) -> Result<(), CodecError> {
        self.check_len(data)?;
        if out.len() != self.fields.len() {
            return Err(CodecError::ValueCount {
                expected: self.fields.len(),
                actual: out.len(),
            });
        }
        let word = word_of(data);
        for (f, slot) in self.fields.iter().zip(out) {
            *slot = f.extract(word);
        }
        Ok(())
    }

    /// Encode typed values (one per field, each of the field's data type; dummy fields
    /// accept any value and send zeros).
    pub fn encode(&self, values: &[Value], out: &mut [u8; 8]) -> Result<usize, CodecError> {
        if values.len() != self.fields.len() {
            return Err(CodecError::ValueCount {
                expected: self.fields.len(),
                actual: values.len(),
            });
        }
        let mut word = 0u64;
        for (i, (f, v)) in self.fields.iter().zip(values).enumerate() {
            if f.is_dummy() {
                continue;
            }
            if v.data_type() != f.data_type {
                return Err(CodecError::TypeMismatch {
                    field: i,
                    expected: f.data_type,
                    actual: v.data_type(),
                });
            }
            f.insert(&mut word, v.to_raw());
        }
        *out = word.to_le_bytes();
        Ok(self.byte_len())
    }

    /// Decode typed values, one per field.
    pub fn decode(&self, data: &[u8], out: &mut [Value]) -> Result<(), CodecError> {
        self.check_len(data)?;
        if out.len() != self.fields.len() {
            return Err(CodecError::ValueCount {
                expected: self.fields.len(),
                actual: out.len(),
            });
        }
        let word = word_of(data);
        for (f, slot) in self.fields.iter().zip(out) {
            *slot = Value::from_raw(f.data_type, f.extract(word)).unwrap_or(Value::U64(0));
        }
        Ok(())
    }

    /// Decode one field (`None` if out of range or the payload is short).
    pub fn get(&self, data: &[u8], field: usize) -> Option<Value> {
        self.check_len(data).ok()?;
        let f = self.fields.get(field)?;
        Value::from_raw(f.data_type, f.extract(word_of(data)))
    }

    /// Overwrite one field of an encoded payload.
    pub fn set(&self, buf: &mut [u8; 8], field: usize, value: Value) -> Result<(), CodecError> {
        let f = self.fields.get(field).ok_or(CodecError::ValueCount {
            expected: self.fields.len(),
            actual: field + 1,
        })?;
        if value.data_type() != f.data_type {
            return Err(CodecError::TypeMismatch {
                field,
                expected: f.data_type,
                actual: value.data_type(),
            });
        }
        let mut word = u64::from_le_bytes(*buf);
        f.insert(&mut word, value.to_raw());
        *buf = word.to_le_bytes();
        Ok(())
    }

    /// Encode typed values into a frame for `id`.
    pub fn encode_frame(&self, id: CanId, values: &[Value]) -> Result<Frame, CodecError> {
        let mut buf = [0u8; 8];
        let n = self.encode(values, &mut buf)?;
        Ok(Frame::new(id, &buf[..n]).unwrap_or_else(|_| Frame::from_array(id, buf)))
    }

    /// Sample the mapped objects from `od` (fields compiled against `od`; others send
    /// zeros) into `out`; returns the payload length. The TPDO producer's encoder.
    pub fn encode_from_od(&self, od: &ObjectDictionary, out: &mut [u8; 8]) -> usize {
        let mut word = 0u64;
        for f in &self.fields {
            if let Some(h) = f.target {
                f.insert(&mut word, od.raw_at(h));
            }
        }
        *out = word.to_le_bytes();
        self.byte_len()
    }

    /// Store the mapped objects of a received payload into `od`; returns the fields written
    /// and the subset whose value changed. The RPDO consumer's decoder.
    pub fn decode_into_od(
        &self,
        od: &mut ObjectDictionary,
        data: &[u8],
    ) -> Result<(FieldMask, FieldMask), CodecError> {
        self.check_len(data)?;
        let word = word_of(data);
        let mut written = FieldMask::EMPTY;
        let mut changed = FieldMask::EMPTY;
        for (i, f) in self.fields.iter().enumerate() {
            if let Some(h) = f.target {
                written.insert(i);
                if od.set_raw_at(h, f.extract(word)) {
                    changed.insert(i);
                }
            }
        }
        Ok((written, changed))
    }
}
