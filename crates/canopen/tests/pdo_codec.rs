//! PDO payload encoding and decoding by a compiled mapping: golden bytes and round trips.

use canopen::od::{DataType, ObjectDictionary, Value};
use canopen::pdo::{CodecError, CompiledMapping, MappingEntry, MappingError, PdoId, PdoKind};
use canopen::{CanId, NodeId};
use proptest::prelude::*;

fn typed(entries: &[(u16, u8, u8, DataType)]) -> CompiledMapping {
    CompiledMapping::from_typed(
        entries
            .iter()
            .map(|&(i, s, b, t)| (MappingEntry::new(i, s, b), t)),
    )
    .unwrap()
}

#[test]
fn mapping_entry_raw_form() {
    let e = MappingEntry::from_raw(0x6064_0020);
    assert_eq!(e, MappingEntry::new(0x6064, 0, 32));
    assert_eq!(e.raw(), 0x6064_0020);
    assert_eq!(MappingEntry::new(0x2000, 3, 32).raw(), 0x2000_0320);
    assert!(MappingEntry::new(0x0005, 0, 8).is_dummy());
}

#[test]
fn statusword_and_position_golden_bytes() {
    // TPDO1 of the drive: 6041 statusword (16) + 6064 position actual (32).
    let m = typed(&[
        (0x6041, 0, 16, DataType::Unsigned16),
        (0x6064, 0, 32, DataType::Integer32),
    ]);
    assert_eq!((m.bits(), m.byte_len()), (48, 6));
    let mut buf = [0u8; 8];
    let n = m
        .encode(&[Value::U16(0x1637), Value::I32(-2)], &mut buf)
        .unwrap();
    assert_eq!(&buf[..n], &[0x37, 0x16, 0xFE, 0xFF, 0xFF, 0xFF]);
    let mut out = [Value::U8(0); 2];
    m.decode(&[0x27, 0x06, 0x78, 0x56, 0x34, 0x12], &mut out)
        .unwrap();
    assert_eq!(out, [Value::U16(0x0627), Value::I32(0x1234_5678)]);
    assert_eq!(m.get(&buf[..n], 1), Some(Value::I32(-2)));
    assert_eq!(m.fields()[1].offset(), 16);
}

#[test]
fn controlword_and_target_velocity_frame() {
    let m = typed(&[
        (0x6040, 0, 16, DataType::Unsigned16),
        (0x60FF, 0, 32, DataType::Integer32),
    ]);
    let f = m
        .encode_frame(
            CanId::std(0x201),
            &[Value::U16(0x000F), Value::I32(100_000)],
        )
        .unwrap();
    assert_eq!(f.to_string(), "201#0F00A0860100");
}

#[test]
fn vision_pose_golden_bytes() {
    let m = typed(&[
        (0x2000, 3, 32, DataType::Integer32),
        (0x2001, 0, 8, DataType::Unsigned8),
        (0x2002, 0, 16, DataType::Unsigned16),
    ]);
    let mut buf = [0u8; 8];
    let n = m
        .encode(
            &[Value::I32(-1_500_000), Value::U8(0x07), Value::U16(0xBEEF)],
            &mut buf,
        )
        .unwrap();
    assert_eq!(&buf[..n], &[0xA0, 0x1C, 0xE9, 0xFF, 0x07, 0xEF, 0xBE]);
}

#[test]
fn bit_fields_pack_lsb_first() {
    // 1-bit, 3-bit signed, 4-bit unsigned, 12-bit unsigned, 4-bit signed: 24 bits.
    let m = typed(&[
        (0x2100, 1, 1, DataType::Boolean),
        (0x2100, 2, 3, DataType::Integer8),
        (0x2100, 3, 4, DataType::Unsigned8),
        (0x2100, 4, 12, DataType::Unsigned16),
        (0x2100, 5, 4, DataType::Integer16),
    ]);
    assert_eq!(m.byte_len(), 3);
    let mut buf = [0u8; 8];
    let vals = [
        Value::Bool(true),
        Value::I8(-2),
        Value::U8(0xA),
        Value::U16(0xABC),
        Value::I16(-8),
    ];
    let n = m.encode(&vals, &mut buf).unwrap();
    // bit0 = 1, bits1..3 = 0b110, bits4..7 = 0xA -> 0xAD; bits8..19 = 0xABC; bits20..23 = 0x8.
    assert_eq!(&buf[..n], &[0xAD, 0xBC, 0x8A]);
    let mut out = [Value::U8(0); 5];
    m.decode(&buf[..n], &mut out).unwrap();
    assert_eq!(out, vals);
}

#[test]
fn sixty_four_bit_and_reals() {
    let m = typed(&[(0x2200, 0, 64, DataType::Integer64)]);
    let mut buf = [0u8; 8];
    m.encode(&[Value::I64(i64::MIN + 5)], &mut buf).unwrap();
    assert_eq!(buf, (i64::MIN + 5).to_le_bytes());
    let m = typed(&[
        (0x2201, 0, 32, DataType::Real32),
        (0x2202, 0, 32, DataType::Real32),
    ]);
    m.encode(&[Value::F32(1.0), Value::F32(-0.5)], &mut buf)
        .unwrap();
    assert_eq!(buf, [0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0xBF]);
    let bad = CompiledMapping::from_typed([(MappingEntry::new(0x2201, 0, 16), DataType::Real32)]);
    assert!(matches!(bad, Err(MappingError::Length { .. })));
}

#[test]
fn errors() {
    let m = typed(&[
        (0x6041, 0, 16, DataType::Unsigned16),
        (0x6064, 0, 32, DataType::Integer32),
    ]);
    let mut out = [Value::U8(0); 2];
    assert_eq!(
        m.decode(&[1, 2, 3], &mut out),
        Err(CodecError::TooShort {
            expected: 6,
            actual: 3
        })
    );
    // Longer payloads decode from their first bytes.
    assert!(m.decode(&[1, 0, 2, 0, 0, 0, 9, 9], &mut out).is_ok());
    assert_eq!(out, [Value::U16(1), Value::I32(2)]);
    let mut buf = [0u8; 8];
    assert_eq!(
        m.encode(&[Value::U16(1)], &mut buf),
        Err(CodecError::ValueCount {
            expected: 2,
            actual: 1
        })
    );
    assert_eq!(
        m.encode(&[Value::U16(1), Value::U32(2)], &mut buf),
        Err(CodecError::TypeMismatch {
            field: 1,
            expected: DataType::Integer32,
            actual: DataType::Unsigned32
        })
    );
    let too_long = CompiledMapping::from_typed([
        (MappingEntry::new(1, 0, 32), DataType::Unsigned32),
        (MappingEntry::new(2, 0, 32), DataType::Unsigned32),
        (MappingEntry::new(3, 0, 8), DataType::Unsigned8),
    ]);
    assert_eq!(too_long, Err(MappingError::TooLong { bits: 72 }));
    assert_eq!(
        MappingError::TooLong { bits: 72 }.abort_code().code(),
        0x0604_0042
    );
}

#[test]
fn set_overwrites_one_field() {
    let m = typed(&[
        (0x6040, 0, 16, DataType::Unsigned16),
        (0x60FF, 0, 32, DataType::Integer32),
    ]);
    let mut buf = [0u8; 8];
    m.encode(&[Value::U16(0x0F), Value::I32(7)], &mut buf)
        .unwrap();
    m.set(&mut buf, 1, Value::I32(-1)).unwrap();
    assert_eq!(&buf[..6], &[0x0F, 0x00, 0xFF, 0xFF, 0xFF, 0xFF]);
}

#[test]
fn device_side_encode_and_decode_through_the_dictionary() {
    let mut od = ObjectDictionary::from_eds_str(
        include_str!("../../../config/drive.eds"),
        NodeId::new(1).unwrap(),
    )
    .unwrap();
    let t1 = CompiledMapping::read(&od, PdoId::tpdo(1)).unwrap();
    od.set_u16(0x6041, 0, 0x0637).unwrap();
    od.set_i32(0x6064, 0, -1000).unwrap();
    let mut buf = [0u8; 8];
    let n = t1.encode_from_od(&od, &mut buf);
    assert_eq!(&buf[..n], &[0x37, 0x06, 0x18, 0xFC, 0xFF, 0xFF]);

    let r1 = CompiledMapping::read(&od, PdoId::rpdo(1)).unwrap();
    let (written, changed) = r1
        .decode_into_od(&mut od, &[0x0F, 0x00, 0x10, 0x27, 0x00, 0x00])
        .unwrap();
    assert_eq!((written.0, changed.0), (0b11, 0b11));
    assert_eq!(od.get_u16(0x6040, 0), Ok(0x000F));
    assert_eq!(od.get_i32(0x60FF, 0), Ok(10_000));
    let (_, changed) = r1
        .decode_into_od(&mut od, &[0x0F, 0x00, 0x11, 0x27, 0x00, 0x00])
        .unwrap();
    assert_eq!(r1.objects(changed).collect::<Vec<_>>(), vec![(0x60FF, 0)]);

    // Dummy entries skip bits (the drive's [DummyUsage] enables 0x0002..0x0007).
    let m = CompiledMapping::from_entries(
        &od,
        PdoKind::Rpdo,
        &[
            MappingEntry::new(0x0006, 0, 16),
            MappingEntry::new(0x6071, 0, 16),
        ],
    )
    .unwrap();
    assert!(m.fields()[0].is_dummy());
    m.decode_into_od(&mut od, &[0xFF, 0xFF, 0x2C, 0x01])
        .unwrap();
    assert_eq!(od.get_i16(0x6071, 0), Ok(300));
    // ...but not in TPDOs, and only with the type's length.
    assert!(
        CompiledMapping::from_entries(&od, PdoKind::Tpdo, &[MappingEntry::new(0x0006, 0, 16)])
            .is_err()
    );
    assert!(
        CompiledMapping::from_entries(&od, PdoKind::Rpdo, &[MappingEntry::new(0x0006, 0, 8)])
            .is_err()
    );
    // Direction: the statusword (ro) cannot go into an RPDO.
    assert_eq!(
        CompiledMapping::from_entries(&od, PdoKind::Rpdo, &[MappingEntry::new(0x6041, 0, 16)]),
        Err(MappingError::CannotMap {
            index: 0x6041,
            sub: 0
        })
    );
}

fn type_strategy() -> impl Strategy<Value = DataType> {
    prop::sample::select(vec![
        DataType::Boolean,
        DataType::Integer8,
        DataType::Integer16,
        DataType::Integer32,
        DataType::Integer64,
        DataType::Unsigned8,
        DataType::Unsigned16,
        DataType::Unsigned32,
        DataType::Unsigned64,
        DataType::Real32,
        DataType::Real64,
    ])
}

/// A random field: a type, a bit length valid for it, and a raw value.
fn field_strategy() -> impl Strategy<Value = (DataType, u8, u64)> {
    type_strategy().prop_flat_map(|ty| {
        let max = ty.bits().unwrap();
        let bits = if ty.is_real() {
            Just(max).boxed()
        } else {
            (1..=max).boxed()
        };
        (Just(ty), bits, any::<u64>())
    })
}

/// The value a field of `bits` bits can carry for raw input `raw`.
fn representable(ty: DataType, bits: u8, raw: u64) -> Value {
    let mask = if bits >= 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    };
    let mut r = raw & mask;
    if ty.is_signed() && bits < 64 && (r >> (bits - 1)) & 1 == 1 {
        r |= !mask;
    }
    if ty == DataType::Boolean {
        r &= 1;
    }
    Value::from_raw(ty, r).unwrap()
}

fn same(a: Value, b: Value) -> bool {
    match (a, b) {
        (Value::F32(x), Value::F32(y)) => x.to_bits() == y.to_bits(),
        (Value::F64(x), Value::F64(y)) => x.to_bits() == y.to_bits(),
        _ => a == b,
    }
}

proptest! {
    #[test]
    fn encode_decode_round_trip(fields in prop::collection::vec(field_strategy(), 1..12)) {
        // Keep the fields that fit in 64 bits.
        let mut total = 0u32;
        let fields: Vec<_> = fields.into_iter().filter(|&(_, b, _)| {
            if total + b as u32 <= 64 { total += b as u32; true } else { false }
        }).collect();
        prop_assume!(!fields.is_empty());
        let m = CompiledMapping::from_typed(
            fields.iter().enumerate().map(|(i, &(ty, bits, _))| (MappingEntry::new(0x2000 + i as u16, 0, bits), ty)),
        ).unwrap();
        let values: Vec<Value> = fields.iter().map(|&(ty, bits, raw)| representable(ty, bits, raw)).collect();
        let mut buf = [0u8; 8];
        let n = m.encode(&values, &mut buf).unwrap();
        prop_assert_eq!(n, (total as usize).div_ceil(8));
        prop_assert!(buf[n..].iter().all(|&b| b == 0));
        let mut out = vec![Value::U8(0); values.len()];
        m.decode(&buf[..n], &mut out).unwrap();
        for (a, b) in values.iter().zip(&out) {
            prop_assert!(same(*a, *b), "{:?} != {:?}", a, b);
        }
        // The raw path agrees.
        let raws: Vec<u64> = values.iter().map(|v| v.to_raw()).collect();
        let mut buf2 = [0u8; 8];
        m.encode_raw(&raws, &mut buf2).unwrap();
        prop_assert_eq!(buf, buf2);
    }
}
