//! EDS loader: the project's EDS files, and errors that name line, section and key.

use canopen::NodeId;
use canopen::eds::{Eds, EdsErrorKind, ObjectList};
use canopen::od::{AccessType, DataType, ObjectDictionary, ObjectKind, Value};
use canopen::pdo::{CompiledMapping, MappingEntry, MappingError, PdoId};

const DRIVE: &str = include_str!("../../../config/drive.eds");
const VISION: &str = include_str!("../../../config/vision.eds");

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

#[test]
fn drive_eds_loads_with_key_objects() {
    let eds = Eds::parse(DRIVE).unwrap();
    let info = eds.device_info();
    assert_eq!(info.vendor_number, Some(0x0000_0A1C));
    assert_eq!(info.product_number, Some(0x0004_0201));
    assert_eq!((info.nr_of_rx_pdo, info.nr_of_tx_pdo), (4, 4));
    assert_eq!(info.baud_rates_kbit, vec![125, 250, 500, 1000]);
    assert_eq!(eds.get("FileInfo", "EDSVersion"), Some("4.0"));
    assert_eq!(eds.object(0x1018).unwrap().list, ObjectList::Mandatory);
    assert_eq!(eds.object(0x2000).unwrap().list, ObjectList::Manufacturer);
    assert!(eds.dummy_usage(0x0005) && !eds.dummy_usage(0x0001));

    let od = ObjectDictionary::from_eds(&eds, node(3)).unwrap();
    assert_eq!(od.get_u32(0x1000, 0), Ok(0x0002_0192));
    assert_eq!(od.get_u32(0x1014, 0), Ok(0x83));
    assert_eq!(od.get_u32(0x1200, 1), Ok(0x603));
    assert_eq!(od.get_u32(0x1200, 2), Ok(0x583));
    assert_eq!(od.get_u32(0x1018, 1), Ok(0x0000_0A1C));
    assert_eq!(od.get_u32(0x1018, 2), Ok(0x0004_0201));
    assert_eq!(od.object(0x1016).unwrap().kind(), ObjectKind::Array);
    assert_eq!(od.get_u8(0x1016, 0), Ok(4));
    assert_eq!(od.bytes(0x1008, 0).unwrap(), b"hil-sim CiA 402 servo drive");
    assert_eq!(od.get_u32(0x6502, 0), Ok(0x38C));
    assert_eq!(od.get_i8(0x60C2, 2), Ok(-3));
    // As [motor] rated_torque_mnm of config/default.toml (the gateway writes it at start-up).
    assert_eq!(od.get_u32(0x6076, 0), Ok(100_000));
    let tw = od.entry(0x6071, 0).unwrap();
    assert_eq!(
        (tw.data_type(), tw.access(), tw.pdo_mappable()),
        (DataType::Integer16, AccessType::ReadWriteWrite, true)
    );
    assert_eq!(
        od.entry(0x1A00, 0).unwrap().high_limit(),
        Some(Value::U8(8))
    );
    // TPDO3 comm: inhibit :03, event timer :05, SYNC start :06.
    assert_eq!(od.get_u16(0x1802, 3), Ok(100));
    assert_eq!(od.get_u16(0x1802, 5), Ok(1000));
    assert_eq!(od.get_u8(0x1802, 6), Ok(0));
    assert_eq!(od.get_u32(0x1802, 1), Ok(0x8000_0383));
    // Default mappings compile.
    let t1 = CompiledMapping::read(&od, PdoId::tpdo(1)).unwrap();
    assert_eq!(
        t1.entries().collect::<Vec<_>>(),
        vec![
            MappingEntry::new(0x6041, 0, 16),
            MappingEntry::new(0x6064, 0, 32)
        ]
    );
    let r1 = CompiledMapping::read(&od, PdoId::rpdo(1)).unwrap();
    assert_eq!(r1.byte_len(), 6);
    for n in 1..=4 {
        assert!(od.contains(0x1600 + n - 1, 8) && od.contains(0x1A00 + n - 1, 8));
    }
}

#[test]
fn vision_eds_loads_with_key_objects() {
    let od = ObjectDictionary::from_eds_str(VISION, node(10)).unwrap();
    assert_eq!(od.get_u32(0x1000, 0), Ok(0));
    assert_eq!(od.get_u32(0x1018, 2), Ok(0x0005_0001));
    assert_eq!(od.get_u32(0x1800, 1), Ok(0x18A));
    assert_eq!(od.get_u8(0x1800, 2), Ok(255));
    assert_eq!(od.object(0x2000).unwrap().kind(), ObjectKind::Record);
    assert_eq!(od.entry(0x2000, 3).unwrap().name(), "beta");
    assert_eq!(od.get_u16(0x2003, 0), Ok(10));
    let t1 = CompiledMapping::read(&od, PdoId::tpdo(1)).unwrap();
    assert_eq!(t1.bits(), 64);
    let t2 = CompiledMapping::read(&od, PdoId::tpdo(2)).unwrap();
    assert_eq!(
        t2.entries().collect::<Vec<_>>(),
        vec![
            MappingEntry::new(0x2000, 3, 32),
            MappingEntry::new(0x2001, 0, 8),
            MappingEntry::new(0x2002, 0, 16)
        ]
    );
    assert!(!od.contains(0x1400, 1), "the vision node has no RPDO");
}

/// A minimal valid EDS; `extra` is appended, `replace` edits it.
fn minimal(extra: &str) -> String {
    format!(
        "[FileInfo]\nFileName=t.eds\n\n[DeviceInfo]\nVendorNumber=0x1\n\n\
         [MandatoryObjects]\nSupportedObjects=3\n1=0x1000\n2=0x1001\n3=0x1018\n\n\
         [1000]\nParameterName=Device type\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0\n\n\
         [1001]\nParameterName=Error register\nDataType=0x0005\nAccessType=ro\nDefaultValue=0\nPDOMapping=1\n\n\
         [1018]\nParameterName=Identity\nObjectType=0x9\nSubNumber=2\n\n\
         [1018sub0]\nParameterName=Highest\nDataType=0x0005\nAccessType=const\nDefaultValue=1\n\n\
         [1018sub1]\nParameterName=Vendor\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x1\n\n{extra}"
    )
}

fn err(text: &str) -> canopen::eds::EdsError {
    match Eds::parse(text) {
        Err(e) => e,
        Ok(eds) => ObjectDictionary::from_eds(&eds, node(1)).expect_err("expected an error"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.trim() == needle).expect(needle) + 1
}

#[test]
fn minimal_eds_is_valid() {
    let od = ObjectDictionary::from_eds_str(&minimal(""), node(1)).unwrap();
    assert_eq!(od.get_u32(0x1018, 1), Ok(1));
}

#[test]
fn syntax_error_names_the_line() {
    let text = minimal("[OptionalObjects]\nSupportedObjects=0\nthis is not a key\n");
    let e = err(&text);
    assert_eq!(e.line, line_of(&text, "this is not a key"));
    assert!(matches!(e.kind, EdsErrorKind::Syntax { .. }));
    assert_eq!(e.section.as_deref(), Some("OptionalObjects"));
    assert!(
        e.to_string()
            .starts_with(&format!("line {}, [OptionalObjects]", e.line)),
        "{e}"
    );
}

#[test]
fn duplicate_key_and_section() {
    let text = minimal("[OptionalObjects]\nSupportedObjects=0\nSupportedObjects=1\n");
    let e = err(&text);
    assert!(matches!(e.kind, EdsErrorKind::DuplicateKey { .. }), "{e}");
    assert_eq!(e.key.as_deref(), Some("SupportedObjects"));
    let text = minimal("[DeviceInfo]\nVendorNumber=2\n");
    let e = err(&text);
    assert!(
        matches!(e.kind, EdsErrorKind::DuplicateSection { first_line: 4 }),
        "{e}"
    );
}

#[test]
fn missing_key_names_section_and_key() {
    let text = minimal(
        "[OptionalObjects]\nSupportedObjects=1\n1=0x1017\n\n[1017]\nParameterName=Heartbeat\nAccessType=rw\n",
    );
    let e = err(&text);
    assert_eq!(e.section.as_deref(), Some("1017"));
    assert_eq!(e.key.as_deref(), Some("DataType"));
    assert_eq!(e.line, line_of(&text, "[1017]"));
    assert!(matches!(
        e.kind,
        EdsErrorKind::MissingKey { key: "DataType" }
    ));
    assert!(e.to_string().contains("add `DataType=...`"), "{e}");
}

fn with_1017(default: &str, more: &str) -> String {
    minimal(&format!(
        "[OptionalObjects]\nSupportedObjects=1\n1=0x1017\n\n[1017]\nParameterName=Heartbeat\n\
         DataType=0x0006\nAccessType=rw\nDefaultValue={default}\n{more}"
    ))
}

#[test]
fn invalid_number_names_the_key_line() {
    let text = with_1017("0x12G", "");
    let e = err(&text);
    assert_eq!(e.line, line_of(&text, "DefaultValue=0x12G"));
    assert_eq!(e.key.as_deref(), Some("DefaultValue"));
    assert!(matches!(e.kind, EdsErrorKind::InvalidNumber { .. }), "{e}");
    assert!(e.to_string().contains("hexadecimal (0x0A)"), "{e}");
}

#[test]
fn value_forms() {
    for (text, want) in [
        ("100", 100u16),
        ("0x64", 100),
        ("0144", 100),
        ("$NODEID+0x10", 0x15),
        ("0x10+$NODEID", 0x15),
        ("", 0),
    ] {
        let od = ObjectDictionary::from_eds_str(&with_1017(text, ""), node(5)).unwrap();
        assert_eq!(od.get_u16(0x1017, 0), Ok(want), "{text:?}");
    }
    let e = err(&with_1017("70000", ""));
    assert!(matches!(e.kind, EdsErrorKind::InvalidValue { .. }), "{e}");
    // Signed types accept two's complement hexadecimal.
    let text = minimal(
        "[OptionalObjects]\nSupportedObjects=1\n1=0x605A\n\n[605A]\nParameterName=Quick stop\n\
         DataType=0x0003\nAccessType=rw\nDefaultValue=0xFFFE\n",
    );
    let od = ObjectDictionary::from_eds_str(&text, node(1)).unwrap();
    assert_eq!(od.get_i16(0x605A, 0), Ok(-2));
}

#[test]
fn limits_are_checked_against_the_default() {
    let text = with_1017("5", "LowLimit=10\nHighLimit=20\n");
    let e = err(&text);
    assert_eq!(e.section.as_deref(), Some("1017"));
    assert!(matches!(e.kind, EdsErrorKind::Build { .. }), "{e}");
    let od =
        ObjectDictionary::from_eds_str(&with_1017("15", "LowLimit=10\nHighLimit=20\n"), node(1))
            .unwrap();
    assert_eq!(
        od.entry(0x1017, 0).unwrap().low_limit(),
        Some(Value::U16(10))
    );
}

#[test]
fn bad_access_and_data_type() {
    let e = err(&with_1017("0", "").replace("AccessType=rw", "AccessType=readwrite"));
    assert!(matches!(e.kind, EdsErrorKind::AccessType { .. }), "{e}");
    assert_eq!(e.key.as_deref(), Some("AccessType"));
    let e = err(&with_1017("0", "").replace("DataType=0x0006", "DataType=0x0010"));
    assert!(
        matches!(
            e.kind,
            EdsErrorKind::UnsupportedDataType {
                data_type: DataType::Unknown(0x10)
            }
        ),
        "{e}"
    );
    let e = err(&with_1017("0", "ObjectType=0x5\n"));
    assert!(matches!(e.kind, EdsErrorKind::ObjectType { .. }), "{e}");
}

#[test]
fn object_lists_must_match_sections() {
    let e = err(&minimal(
        "[1017]\nParameterName=Heartbeat\nDataType=0x0006\nAccessType=rw\n",
    ));
    assert!(
        matches!(e.kind, EdsErrorKind::NotListed { index: 0x1017 }),
        "{e}"
    );
    assert!(e.to_string().contains("[OptionalObjects]"), "{e}");
    let e = err(&minimal(
        "[OptionalObjects]\nSupportedObjects=1\n1=0x1017\n",
    ));
    assert!(
        matches!(e.kind, EdsErrorKind::ListedWithoutSection { index: 0x1017 }),
        "{e}"
    );
    let e = err(&minimal(
        "[OptionalObjects]\nSupportedObjects=2\n1=0x1017\n",
    ));
    assert!(
        matches!(
            e.kind,
            EdsErrorKind::SupportedObjects {
                declared: 2,
                found: 1
            }
        ),
        "{e}"
    );
}

#[test]
fn sub_number_must_match() {
    let text = minimal("").replace("SubNumber=2", "SubNumber=3");
    let e = err(&text);
    assert!(
        matches!(
            e.kind,
            EdsErrorKind::SubNumber {
                declared: 3,
                found: 2
            }
        ),
        "{e}"
    );
    assert_eq!(e.line, line_of(&text, "SubNumber=3"));
    assert_eq!(e.section.as_deref(), Some("1018"));
}

#[test]
fn missing_sub0_and_orphans() {
    let text = minimal("").replace("[1018sub0]", "[1018sub2]");
    let e = err(&text);
    assert!(
        matches!(e.kind, EdsErrorKind::MissingSub0 { index: 0x1018 }),
        "{e}"
    );
    let e = err(&minimal(
        "[1019sub1]\nParameterName=x\nDataType=0x0005\nAccessType=rw\n",
    ));
    assert!(
        matches!(e.kind, EdsErrorKind::OrphanSub { index: 0x1019 }),
        "{e}"
    );
    assert_eq!(e.section.as_deref(), Some("1019sub1"));
}

#[test]
fn mandatory_objects_required() {
    let text = minimal("")
        .replace("SupportedObjects=3\n1=0x1000\n2=0x1001\n3=0x1018", "SupportedObjects=2\n1=0x1000\n2=0x1018")
        .replace(
            "[1001]\nParameterName=Error register\nDataType=0x0005\nAccessType=ro\nDefaultValue=0\nPDOMapping=1\n",
            "",
        );
    let e = err(&text);
    assert!(
        matches!(e.kind, EdsErrorKind::MandatoryObject { index: 0x1001 }),
        "{e}"
    );
    let e = err("[DeviceInfo]\n");
    assert!(
        matches!(e.kind, EdsErrorKind::MissingSection { name: "FileInfo" }),
        "{e}"
    );
}

#[test]
fn compact_sub_objects_are_refused_with_a_fix() {
    let text = minimal(
        "[OptionalObjects]\nSupportedObjects=1\n1=0x1016\n\n[1016]\nParameterName=HB\nObjectType=0x8\n\
         DataType=0x0007\nAccessType=rw\nCompactSubObj=4\n",
    );
    let e = err(&text);
    assert!(matches!(e.kind, EdsErrorKind::CompactUnsupported), "{e}");
    assert!(e.to_string().contains("expand into [XXXXsubN]"), "{e}");
}

#[test]
fn default_pdo_mapping_is_checked() {
    // 0x1001 is mappable, 0x1000 is not.
    let mapping = |entry: &str| {
        minimal(&format!(
            "[OptionalObjects]\nSupportedObjects=2\n1=0x1800\n2=0x1A00\n\n\
             [1800]\nParameterName=TPDO1\nObjectType=0x9\nSubNumber=3\n\n\
             [1800sub0]\nParameterName=n\nDataType=0x0005\nAccessType=const\nDefaultValue=2\n\n\
             [1800sub1]\nParameterName=COB-ID\nDataType=0x0007\nAccessType=rw\nDefaultValue=$NODEID+0x180\n\n\
             [1800sub2]\nParameterName=Type\nDataType=0x0005\nAccessType=rw\nDefaultValue=254\n\n\
             [1A00]\nParameterName=TPDO1 map\nObjectType=0x9\nSubNumber=2\n\n\
             [1A00sub0]\nParameterName=n\nDataType=0x0005\nAccessType=rw\nDefaultValue=1\n\n\
             [1A00sub1]\nParameterName=e1\nDataType=0x0007\nAccessType=rw\nDefaultValue={entry}\n"
        ))
    };
    let od = ObjectDictionary::from_eds_str(&mapping("0x10010008"), node(1)).unwrap();
    assert_eq!(
        CompiledMapping::read(&od, PdoId::tpdo(1)).unwrap().bits(),
        8
    );
    let text = mapping("0x10000020");
    let e = err(&text);
    assert_eq!(e.section.as_deref(), Some("1A00sub1"));
    assert_eq!(
        e.kind,
        EdsErrorKind::Mapping {
            error: MappingError::CannotMap {
                index: 0x1000,
                sub: 0
            }
        }
    );
    let e = err(&mapping("0x10010010"));
    assert!(
        matches!(
            e.kind,
            EdsErrorKind::Mapping {
                error: MappingError::Length { .. }
            }
        ),
        "{e}"
    );
    let e = err(&mapping("0x10020008"));
    assert!(
        matches!(
            e.kind,
            EdsErrorKind::Mapping {
                error: MappingError::NoObject { .. }
            }
        ),
        "{e}"
    );
    let e = err(&mapping("0x10010008").replace("DefaultValue=254", "DefaultValue=245"));
    assert!(
        matches!(e.kind, EdsErrorKind::TransmissionType { tt: 245 }),
        "{e}"
    );
    assert_eq!(e.section.as_deref(), Some("1800sub2"));
}

#[test]
fn crlf_comments_and_case_are_tolerated() {
    let text = minimal("; trailing comment\n")
        .replace('\n', "\r\n")
        .replace("ParameterName", "parametername");
    assert!(ObjectDictionary::from_eds_str(&text, node(1)).is_ok());
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// Mutated EDS files (lines dropped, duplicated, or overwritten with noise) give an
        /// error or a dictionary, never a panic.
        #[test]
        fn mutated_eds_never_panics(
            edits in prop::collection::vec((0usize..2000, 0u8..3, "[ -~]{0,24}"), 1..6)
        ) {
            let mut lines: Vec<String> = DRIVE.lines().map(str::to_owned).collect();
            for (at, op, noise) in edits {
                let i = at % lines.len();
                match op {
                    0 => { lines.remove(i); }
                    1 => { let l = lines[i].clone(); lines.insert(i, l); }
                    _ => lines[i] = noise,
                }
            }
            let text = lines.join("\n");
            if let Ok(eds) = Eds::parse(&text) {
                let _ = ObjectDictionary::from_eds(&eds, node(1));
            }
        }

        /// Arbitrary text never panics the parser.
        #[test]
        fn arbitrary_text_never_panics(text in "(\\[[0-9A-Fa-fsubSUB]{0,9}\\]\n|[A-Za-z$+0-9x]{0,12}=[ -~]{0,12}\n|;[ -~]{0,10}\n){0,40}") {
            let _ = Eds::parse(&text);
            let _ = ObjectDictionary::from_eds_str(&text, node(1));
        }
    }
}
