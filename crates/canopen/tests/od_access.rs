//! Object dictionary access through `ObjectAccess` (what an SDO server answers) and the
//! application's typed accessors.

use canopen::od::{
    AccessType, DataType, NoGuard, ObjectDef, ObjectDictionary, OdError, PdoLock, SubObjectDef,
    Value, WriteGuard, WriteRequest,
};
use canopen::{AbortCode, ObjectAccess};
use proptest::prelude::*;

fn sub(s: u8, name: &str, ty: DataType, access: AccessType) -> SubObjectDef {
    SubObjectDef::new(s, name, ty, access)
}

fn od() -> ObjectDictionary {
    ObjectDictionary::new([
        ObjectDef::var(
            0x1000,
            sub(0, "Device type", DataType::Unsigned32, AccessType::Const)
                .with_default(0x0002_0192u32),
        ),
        ObjectDef::var(
            0x1001,
            sub(
                0,
                "Error register",
                DataType::Unsigned8,
                AccessType::ReadOnly,
            )
            .mappable(),
        ),
        ObjectDef::var(
            0x1008,
            sub(0, "Name", DataType::VisibleString, AccessType::Const).with_default_bytes(b"drive"),
        ),
        ObjectDef::var(
            0x1017,
            sub(0, "Heartbeat", DataType::Unsigned16, AccessType::ReadWrite),
        ),
        ObjectDef::var(
            0x2000,
            sub(0, "Secret", DataType::Unsigned32, AccessType::WriteOnly),
        ),
        ObjectDef::var(
            0x2001,
            sub(0, "Ranged", DataType::Integer16, AccessType::ReadWrite)
                .with_default(0i16)
                .with_limits(Some(Value::I16(-100)), Some(Value::I16(100))),
        ),
        ObjectDef::var(
            0x2002,
            sub(0, "Flag", DataType::Boolean, AccessType::ReadWrite),
        ),
        ObjectDef::var(
            0x2003,
            sub(0, "Label", DataType::VisibleString, AccessType::ReadWrite).with_capacity(4),
        ),
        ObjectDef::var(
            0x2004,
            sub(0, "Gain", DataType::Real32, AccessType::ReadWrite)
                .with_default(1.5f32)
                .with_limits(Some(Value::F32(0.0)), Some(Value::F32(10.0))),
        ),
        ObjectDef::record(
            0x2005,
            "Record",
            vec![
                sub(1, "a", DataType::Unsigned8, AccessType::ReadWrite),
                sub(3, "c", DataType::Integer64, AccessType::ReadWrite).with_default(-1i64),
            ],
        ),
        ObjectDef::var(
            0x6040,
            sub(
                0,
                "Controlword",
                DataType::Unsigned16,
                AccessType::ReadWriteWrite,
            )
            .mappable(),
        ),
    ])
    .unwrap()
}

fn read(od: &mut ObjectDictionary, index: u16, sub: u8) -> Result<Vec<u8>, AbortCode> {
    let mut buf = [0u8; 64];
    let n = od.read(index, sub, &mut buf)?;
    Ok(buf[..n].to_vec())
}

#[test]
fn reads_return_little_endian_values() {
    let mut od = od();
    assert_eq!(read(&mut od, 0x1000, 0), Ok(vec![0x92, 0x01, 0x02, 0x00]));
    assert_eq!(read(&mut od, 0x1008, 0), Ok(b"drive".to_vec()));
    assert_eq!(
        read(&mut od, 0x2005, 0),
        Ok(vec![3]),
        "sub-index 0 added: highest sub-index"
    );
    assert_eq!(read(&mut od, 0x2005, 3), Ok(vec![0xFF; 8]));
    let mut small = [0u8; 2];
    assert_eq!(od.read(0x1000, 0, &mut small), Err(AbortCode::OutOfMemory));
}

#[test]
fn missing_objects_and_sub_indices() {
    let mut od = od();
    assert_eq!(read(&mut od, 0x1234, 0), Err(AbortCode::NoObject));
    assert_eq!(od.write(0x1234, 0, &[0]), Err(AbortCode::NoObject));
    assert_eq!(read(&mut od, 0x2005, 2), Err(AbortCode::NoSubIndex));
    assert_eq!(read(&mut od, 0x1017, 1), Err(AbortCode::NoSubIndex));
    assert_eq!(od.write(0x2005, 9, &[0]), Err(AbortCode::NoSubIndex));
    assert_eq!(AbortCode::NoSubIndex.code(), 0x0609_0011);
}

#[test]
fn access_rights() {
    let mut od = od();
    assert_eq!(od.write(0x1000, 0, &[0; 4]), Err(AbortCode::ReadOnly));
    assert_eq!(od.write(0x1001, 0, &[1]), Err(AbortCode::ReadOnly));
    assert_eq!(
        od.write(0x2005, 0, &[1]),
        Err(AbortCode::ReadOnly),
        "generated sub 0 is const"
    );
    assert_eq!(read(&mut od, 0x2000, 0), Err(AbortCode::WriteOnly));
    assert_eq!(od.write(0x2000, 0, &[1, 2, 3, 4]), Ok(()));
    assert_eq!(od.get_u32(0x2000, 0), Ok(0x0403_0201));
    assert_eq!(AbortCode::ReadOnly.code(), 0x0601_0002);
    assert_eq!(AbortCode::WriteOnly.code(), 0x0601_0001);
}

#[test]
fn lengths() {
    let mut od = od();
    assert_eq!(
        od.write(0x1017, 0, &[1, 2, 3]),
        Err(AbortCode::LengthTooHigh)
    );
    assert_eq!(od.write(0x1017, 0, &[1]), Err(AbortCode::LengthTooLow));
    assert_eq!(od.write(0x1017, 0, &[]), Err(AbortCode::LengthTooLow));
    assert_eq!(od.write(0x1017, 0, &[0xE8, 0x03]), Ok(()));
    assert_eq!(od.get_u16(0x1017, 0), Ok(1000));
    // Strings up to their capacity.
    assert_eq!(od.write(0x2003, 0, b"abcd"), Ok(()));
    assert_eq!(od.bytes(0x2003, 0), Ok(&b"abcd"[..]));
    assert_eq!(od.write(0x2003, 0, b"abcde"), Err(AbortCode::LengthTooHigh));
    assert_eq!(od.write(0x2003, 0, b""), Ok(()));
    assert_eq!(read(&mut od, 0x2003, 0), Ok(vec![]));
}

#[test]
fn value_ranges() {
    let mut od = od();
    assert_eq!(
        od.write(0x2001, 0, &101i16.to_le_bytes()),
        Err(AbortCode::ValueTooHigh)
    );
    assert_eq!(
        od.write(0x2001, 0, &(-101i16).to_le_bytes()),
        Err(AbortCode::ValueTooLow)
    );
    assert_eq!(od.write(0x2001, 0, &(-100i16).to_le_bytes()), Ok(()));
    assert_eq!(od.get_i16(0x2001, 0), Ok(-100));
    assert_eq!(od.write(0x2002, 0, &[2]), Err(AbortCode::ValueRange));
    assert_eq!(od.write(0x2002, 0, &[1]), Ok(()));
    assert_eq!(od.get_bool(0x2002, 0), Ok(true));
    assert_eq!(
        od.write(0x2004, 0, &11.0f32.to_le_bytes()),
        Err(AbortCode::ValueTooHigh)
    );
    assert_eq!(
        od.write(0x2004, 0, &f32::NAN.to_le_bytes()),
        Err(AbortCode::ValueRange)
    );
    assert_eq!(od.write(0x2004, 0, &2.5f32.to_le_bytes()), Ok(()));
    assert_eq!(od.get_f32(0x2004, 0), Ok(2.5));
    assert_eq!(
        [
            AbortCode::ValueRange.code(),
            AbortCode::ValueTooHigh.code(),
            AbortCode::ValueTooLow.code()
        ],
        [0x0609_0030, 0x0609_0031, 0x0609_0032]
    );
}

#[test]
fn application_access_is_typed_and_trusted() {
    let mut od = od();
    // The application may update read-only objects.
    od.set_u8(0x1001, 0, 0x81).unwrap();
    assert_eq!(read(&mut od, 0x1001, 0), Ok(vec![0x81]));
    assert_eq!(
        od.get_u32(0x1001, 0),
        Err(OdError::TypeMismatch {
            index: 0x1001,
            sub: 0,
            actual: DataType::Unsigned8,
            requested: DataType::Unsigned32
        })
    );
    assert_eq!(
        od.set_u16(0x1001, 0, 1).unwrap_err().abort_code(),
        AbortCode::LengthMismatch
    );
    assert_eq!(
        od.get_u8(0x9999, 0),
        Err(OdError::NoObject { index: 0x9999 })
    );
    assert_eq!(od.value(0x2005, 3), Ok(Value::I64(-1)));
    od.set_value(0x2005, 3, Value::I64(42)).unwrap();
    assert_eq!(od.get::<i64>(0x2005, 3), Ok(42));
    let h = od.handle(0x6040, 0).unwrap();
    od.set_at(h, 0x000Fu16).unwrap();
    assert_eq!(od.get_at::<u16>(h), Ok(0x000F));
    assert_eq!(od.entry_at(h).index(), 0x6040);
    assert_eq!(od.entry_at(h).name(), "Controlword");
    assert_eq!(
        od.set_bytes(0x2003, 0, b"toolong"),
        Err(OdError::TooLong {
            index: 0x2003,
            sub: 0,
            len: 7,
            capacity: 4
        })
    );
}

#[test]
fn restore_defaults() {
    let mut od = od();
    od.write(0x1017, 0, &[5, 0]).unwrap();
    od.write(0x2001, 0, &[5, 0]).unwrap();
    od.reset_communication();
    assert_eq!(od.get_u16(0x1017, 0), Ok(0));
    assert_eq!(od.get_i16(0x2001, 0), Ok(5));
    od.reset_application();
    assert_eq!(od.get_i16(0x2001, 0), Ok(0));
}

#[derive(Default)]
struct StateGuard {
    operational: bool,
    written: Vec<(u16, u8)>,
}

impl WriteGuard for StateGuard {
    fn check_write(&mut self, r: &WriteRequest<'_>) -> Result<(), AbortCode> {
        if self.operational && r.index == 0x1017 {
            return Err(AbortCode::DeviceState);
        }
        if r.index == 0x2001 && r.value == Some(Value::I16(13)) {
            return Err(AbortCode::LocalControl);
        }
        Ok(())
    }
    fn written(&mut self, index: u16, sub: u8) {
        self.written.push((index, sub));
    }
}

#[test]
fn write_guard_refuses_by_state_and_sees_writes() {
    let mut od = od();
    let mut guard = StateGuard::default();
    {
        let mut access = od.guarded(&mut guard);
        assert_eq!(access.write(0x1017, 0, &[1, 0]), Ok(()));
        assert_eq!(
            access.write(0x2001, 0, &13i16.to_le_bytes()),
            Err(AbortCode::LocalControl)
        );
        // The dictionary's own checks come first.
        assert_eq!(access.write(0x2001, 0, &[1]), Err(AbortCode::LengthTooLow));
        let mut buf = [0u8; 4];
        assert_eq!(access.read(0x1017, 0, &mut buf), Ok(2));
    }
    guard.operational = true;
    assert_eq!(
        od.write_with(0x1017, 0, &[2, 0], &mut guard),
        Err(AbortCode::DeviceState)
    );
    assert_eq!(od.get_u16(0x1017, 0), Ok(1));
    assert_eq!(guard.written, vec![(0x1017, 0)]);
    assert_eq!(od.check_write(0x1017, 0, &[2, 0]), Ok(()));
    assert_eq!(od.write_with(0x1017, 0, &[2, 0], &mut NoGuard), Ok(()));
}

#[test]
fn pdo_lock_guard() {
    let mut od = ObjectDictionary::from_eds_str(
        include_str!("../../../config/drive.eds"),
        canopen::NodeId::new(1).unwrap(),
    )
    .unwrap();
    let mut lock = PdoLock { locked: true };
    assert_eq!(
        od.write_with(0x1800, 2, &[1], &mut lock),
        Err(AbortCode::DeviceState)
    );
    assert_eq!(od.write_with(0x1017, 0, &[1, 0], &mut lock), Ok(()));
    lock.locked = false;
    assert_eq!(od.write_with(0x1800, 2, &[2], &mut lock), Ok(()));
}

#[test]
fn build_errors() {
    use canopen::od::OdBuildError;
    let dup = ObjectDictionary::new([
        ObjectDef::var(
            0x1000,
            sub(0, "a", DataType::Unsigned8, AccessType::ReadOnly),
        ),
        ObjectDef::var(
            0x1000,
            sub(0, "b", DataType::Unsigned8, AccessType::ReadOnly),
        ),
    ]);
    assert_eq!(
        dup.unwrap_err(),
        OdBuildError::DuplicateObject { index: 0x1000 }
    );
    let wrong = ObjectDictionary::new([ObjectDef::var(
        0x1000,
        sub(0, "a", DataType::Unsigned8, AccessType::ReadOnly).with_default(1u16),
    )]);
    assert!(matches!(
        wrong.unwrap_err(),
        OdBuildError::DefaultType { .. }
    ));
    let inverted = ObjectDictionary::new([ObjectDef::var(
        0x1000,
        sub(0, "a", DataType::Unsigned8, AccessType::ReadOnly)
            .with_limits(Some(Value::U8(5)), Some(Value::U8(1))),
    )]);
    assert!(matches!(
        inverted.unwrap_err(),
        OdBuildError::LimitsInverted { .. }
    ));
    let unsupported = ObjectDictionary::new([ObjectDef::var(
        0x1000,
        sub(0, "a", DataType::Unknown(0x10), AccessType::ReadOnly),
    )]);
    assert!(matches!(
        unsupported.unwrap_err(),
        OdBuildError::UnsupportedDataType { .. }
    ));
}

proptest! {
    /// Random network writes and reads never panic; an accepted write reads back.
    #[test]
    fn random_writes_never_panic(
        ops in prop::collection::vec(
            (prop::sample::select(vec![0x1000u16, 0x1001, 0x1008, 0x1017, 0x1234, 0x2000, 0x2001, 0x2002, 0x2003, 0x2004, 0x2005, 0x6040]),
             0u8..5,
             prop::collection::vec(any::<u8>(), 0..10)),
            1..60)
    ) {
        let mut od = od();
        for (index, s, data) in ops {
            if od.write(index, s, &data).is_ok() {
                let mut buf = [0u8; 64];
                if let Ok(n) = od.read(index, s, &mut buf) {
                    let stored = &buf[..n];
                    if od.entry(index, s).unwrap().data_type() == DataType::Real32 {
                        prop_assert_eq!(stored.len(), 4);
                    } else {
                        prop_assert_eq!(stored, &data[..]);
                    }
                }
            }
        }
    }

    /// Random writes to the PDO parameters of the drive dictionary never panic, and the
    /// PDO engine copes with whatever configuration results.
    #[test]
    fn random_pdo_parameter_writes_never_panic(
        ops in prop::collection::vec(
            (prop::sample::select(vec![0x1400u16, 0x1401, 0x1600, 0x1601, 0x1800, 0x1802, 0x1A00, 0x1A02, 0x1A03]),
             0u8..10,
             prop::sample::select(vec![
                 vec![0u8], vec![2], vec![9], vec![254], vec![1, 0], vec![100, 0],
                 0x8000_0181u32.to_le_bytes().to_vec(), 0x181u32.to_le_bytes().to_vec(), 0x182u32.to_le_bytes().to_vec(),
                 0x6041_0010u32.to_le_bytes().to_vec(), 0x6064_0020u32.to_le_bytes().to_vec(),
                 0x6040_0010u32.to_le_bytes().to_vec(), 0x0005_0008u32.to_le_bytes().to_vec(),
                 0x1000_0020u32.to_le_bytes().to_vec(), vec![1, 2, 3, 4, 5],
             ])),
            1..80)
    ) {
        let mut od = ObjectDictionary::from_eds_str(include_str!("../../../config/drive.eds"), canopen::NodeId::new(1).unwrap()).unwrap();
        let mut engine = canopen::pdo::PdoEngine::new(&od);
        engine.set_operational(true, &od);
        let mut t = canopen::Instant::ZERO;
        for (index, s, data) in ops {
            let _ = od.write(index, s, &data);
            t += canopen::Duration::from_millis(1);
            engine.handle_sync(t, None, &mut od);
            while let Some(f) = engine.poll_transmit(t, &od) {
                prop_assert!(f.data().len() <= 8);
            }
            while engine.poll_event().is_some() {}
        }
    }
}
