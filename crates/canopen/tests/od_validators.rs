//! Write hooks of the object dictionary: validators registered by a higher layer run after
//! the dictionary's own checks and before the application's guard; the PDO rules are one.

use canopen::AbortCode;
use canopen::ObjectAccess;
use canopen::od::{
    AccessType, DataType, ObjectDef, ObjectDictionary, SubObjectDef, WriteGuard, WriteRequest,
    WriteValidator,
};

fn od() -> ObjectDictionary {
    ObjectDictionary::new([
        ObjectDef::var(
            0x2000,
            SubObjectDef::new(0, "Even", DataType::Unsigned8, AccessType::ReadWrite)
                .with_limits(None, Some(canopen::od::Value::U8(100))),
        ),
        ObjectDef::var(
            0x2001,
            SubObjectDef::new(0, "Free", DataType::Unsigned8, AccessType::ReadWrite),
        ),
    ])
    .unwrap()
}

fn even(_: &ObjectDictionary, r: &WriteRequest<'_>) -> Result<(), AbortCode> {
    match r.value.and_then(|v| v.as_u64()) {
        Some(v) if v % 2 == 1 => Err(AbortCode::ValueRange),
        _ => Ok(()),
    }
}

struct Refuse;
impl WriteGuard for Refuse {
    fn check_write(&mut self, _: &WriteRequest<'_>) -> Result<(), AbortCode> {
        Err(AbortCode::DeviceState)
    }
}

#[test]
fn a_validator_refuses_only_within_its_indices() {
    let mut od = od();
    od.add_validator(WriteValidator {
        indices: 0x2000..=0x2000,
        check: even,
    });
    assert_eq!(od.write(0x2000, 0, &[4]), Ok(()));
    assert_eq!(od.write(0x2000, 0, &[5]), Err(AbortCode::ValueRange));
    assert_eq!(
        od.get_u8(0x2000, 0),
        Ok(4),
        "a refused write stores nothing"
    );
    assert_eq!(od.write(0x2001, 0, &[5]), Ok(()));
    assert_eq!(od.check_write(0x2000, 0, &[7]), Err(AbortCode::ValueRange));
}

#[test]
fn the_dictionary_checks_first_and_the_guard_comes_last() {
    let mut od = od();
    od.add_validator(WriteValidator {
        indices: 0x2000..=0x2001,
        check: even,
    });
    // Above the high limit: the dictionary's own code, not the validator's.
    assert_eq!(od.write(0x2000, 0, &[101]), Err(AbortCode::ValueTooHigh));
    // The validator refuses before the guard is asked.
    assert_eq!(
        od.write_with(0x2000, 0, &[3], &mut Refuse),
        Err(AbortCode::ValueRange)
    );
    assert_eq!(
        od.write_with(0x2000, 0, &[2], &mut Refuse),
        Err(AbortCode::DeviceState)
    );
}

#[test]
fn an_eds_dictionary_has_the_pdo_rules_and_a_bare_one_does_not() {
    let eds = include_str!("../../../config/drive.eds");
    let mut loaded = ObjectDictionary::from_eds_str(eds, canopen::NodeId::new(1).unwrap()).unwrap();
    // TPDO 1 exists: its mapping is locked (0x08000022).
    assert_eq!(loaded.write(0x1A00, 0, &[0]), Err(AbortCode::DeviceState));
    let defs = canopen::eds::Eds::parse(eds)
        .unwrap()
        .object_defs(canopen::NodeId::new(1).unwrap())
        .unwrap();
    let mut bare = ObjectDictionary::new(defs).unwrap();
    assert_eq!(bare.write(0x1A00, 0, &[0]), Ok(()));
    let mut bare_with_rules = ObjectDictionary::new(
        canopen::eds::Eds::parse(eds)
            .unwrap()
            .object_defs(canopen::NodeId::new(1).unwrap())
            .unwrap(),
    )
    .unwrap();
    bare_with_rules.add_validator(canopen::pdo::rules::VALIDATOR);
    assert_eq!(
        bare_with_rules.write(0x1A00, 0, &[0]),
        Err(AbortCode::DeviceState)
    );
}
