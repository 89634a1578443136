//! PDO reconfiguration: the client's SDO write sequence, and the server's answers through
//! `ObjectAccess` (exactly what an SDO server would send back).

use canopen::od::{DataType, ObjectDictionary};
use canopen::pdo::{
    CompiledMapping, ConfigError, MappingEntry, PdoCobId, PdoConfig, PdoEngine, PdoId, SdoWrite,
    TransmissionType,
};
use canopen::{AbortCode, CanId, Instant, NodeId, ObjectAccess};

fn drive() -> ObjectDictionary {
    ObjectDictionary::from_eds_str(
        include_str!("../../../config/drive.eds"),
        NodeId::new(1).unwrap(),
    )
    .unwrap()
}

fn u32le(v: u32) -> [u8; 4] {
    v.to_le_bytes()
}

/// TPDO1: statusword, velocity actual, torque actual; synchronous every SYNC.
fn tpdo1_config() -> PdoConfig {
    let mut c = PdoConfig::new(
        PdoId::tpdo(1),
        PdoCobId::from_raw(0x181),
        TransmissionType::SyncCyclic(1),
    )
    .with_mapping(&[
        MappingEntry::new(0x6041, 0, 16),
        MappingEntry::new(0x606C, 0, 32),
        MappingEntry::new(0x6077, 0, 16),
    ])
    .unwrap();
    c.inhibit_time = Some(0);
    c.event_timer = Some(0);
    c.sync_start = Some(0);
    c
}

#[test]
fn the_sequence_is_in_the_standard_order() {
    let writes: Vec<SdoWrite> = tpdo1_config().writes().collect();
    let text: Vec<String> = writes.iter().map(|w| format!("{w:?}")).collect();
    assert_eq!(
        text,
        [
            "1800:01 <- 0x80000181",
            "1A00:00 <- 0x00",
            "1A00:01 <- 0x60410010",
            "1A00:02 <- 0x606C0020",
            "1A00:03 <- 0x60770010",
            "1A00:00 <- 0x03",
            "1800:02 <- 0x01",
            "1800:03 <- 0x0000",
            "1800:05 <- 0x0000",
            "1800:06 <- 0x00",
            "1800:01 <- 0x00000181",
        ]
    );
    assert_eq!(writes[0].data(), &[0x81, 0x01, 0x00, 0x80]);
    assert_eq!(writes[5].data(), &[3]);
    // Optional parameters are skipped when None; a disabled PDO is not re-created.
    let mut c = tpdo1_config();
    c.inhibit_time = None;
    c.event_timer = None;
    c.sync_start = None;
    c.cob_id = c.cob_id.with_valid(false);
    assert_eq!(c.writes().count(), 7);
    assert_eq!(
        PdoConfig::destroy(PdoId::rpdo(2), PdoCobId::from_raw(0x301)),
        SdoWrite::u32(0x1401, 1, 0x8000_0301)
    );
}

#[test]
fn a_conforming_server_accepts_the_sequence() {
    let mut od = drive();
    let cfg = tpdo1_config();
    for w in cfg.writes() {
        assert_eq!(od.write(w.index, w.sub, w.data()), Ok(()), "{w:?}");
    }
    let m = CompiledMapping::read(&od, PdoId::tpdo(1)).unwrap();
    assert_eq!(m.entries().collect::<Vec<_>>(), cfg.mapping.to_vec());
    // The master's compiled form equals the device's, field for field.
    let master = cfg.compile(&drive()).unwrap();
    assert_eq!(master.byte_len(), 8);
    let typed = cfg
        .compile_typed(|e| match e.index {
            0x6041 => Some(DataType::Unsigned16),
            0x606C => Some(DataType::Integer32),
            0x6077 => Some(DataType::Integer16),
            _ => None,
        })
        .unwrap();
    assert_eq!(
        typed.entries().collect::<Vec<_>>(),
        m.entries().collect::<Vec<_>>()
    );

    // And the device engine now produces the new layout.
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    od.set_u16(0x6041, 0, 0x0627).unwrap();
    od.set_i32(0x606C, 0, -5).unwrap();
    od.set_i16(0x6077, 0, 250).unwrap();
    engine.handle_sync(Instant::ZERO, None, &mut od);
    let f = engine.poll_transmit(Instant::ZERO, &od).unwrap();
    assert_eq!(f.id(), CanId::std(0x181));
    assert_eq!(f.data(), &[0x27, 0x06, 0xFB, 0xFF, 0xFF, 0xFF, 0xFA, 0x00]);
    let mut values = [canopen::od::Value::U8(0); 3];
    master.decode(f.data(), &mut values).unwrap();
    assert_eq!(values[2], canopen::od::Value::I16(250));
}

#[test]
fn an_rpdo_sequence_is_accepted_too() {
    let mut od = drive();
    let mut cfg = PdoConfig::new(
        PdoId::rpdo(1),
        PdoCobId::from_raw(0x201),
        TransmissionType::SyncCyclic(1),
    )
    .with_mapping(&[
        MappingEntry::new(0x6040, 0, 16),
        MappingEntry::new(0x6071, 0, 16),
    ])
    .unwrap();
    cfg.event_timer = Some(10);
    cfg.validate().unwrap();
    for w in cfg.writes() {
        assert_eq!(od.write(w.index, w.sub, w.data()), Ok(()), "{w:?}");
    }
    assert_eq!(od.get_u16(0x1400, 5), Ok(10));
    assert_eq!(
        CompiledMapping::read(&od, PdoId::rpdo(1))
            .unwrap()
            .byte_len(),
        4
    );
}

#[test]
fn mapping_writes_while_the_pdo_exists_are_refused() {
    let mut od = drive();
    // TPDO1 exists by default (0x181, valid).
    assert_eq!(
        od.write(0x1A00, 1, &u32le(0x6041_0010)),
        Err(AbortCode::DeviceState)
    );
    assert_eq!(od.write(0x1A00, 0, &[0]), Err(AbortCode::DeviceState));
    assert_eq!(od.write(0x1A00, 0, &[1]), Err(AbortCode::DeviceState));
    assert_eq!(AbortCode::DeviceState.code(), 0x0800_0022);
}

#[test]
fn entries_need_the_count_at_zero() {
    let mut od = drive();
    od.write(0x1800, 1, &u32le(0x8000_0181)).unwrap();
    // Destroyed, but the mapping is still enabled (count 2).
    assert_eq!(
        od.write(0x1A00, 1, &u32le(0x6041_0010)),
        Err(AbortCode::DeviceState)
    );
    od.write(0x1A00, 0, &[0]).unwrap();
    assert_eq!(od.write(0x1A00, 1, &u32le(0x6041_0010)), Ok(()));
}

#[test]
fn entries_and_counts_are_validated() {
    let mut od = drive();
    od.write(0x1800, 1, &u32le(0x8000_0181)).unwrap();
    od.write(0x1A00, 0, &[0]).unwrap();
    // Entry: missing object, not mappable, wrong length, wrong direction.
    assert_eq!(
        od.write(0x1A00, 1, &u32le(0x6099_0020)),
        Err(AbortCode::NoObject)
    );
    assert_eq!(
        od.write(0x1A00, 1, &u32le(0x6041_0120)),
        Err(AbortCode::NoObject),
        "no sub-index 1"
    );
    assert_eq!(
        od.write(0x1A00, 1, &u32le(0x6502_0020)),
        Err(AbortCode::CannotMap)
    );
    assert_eq!(
        od.write(0x1A00, 1, &u32le(0x6041_0020)),
        Err(AbortCode::CannotMap)
    );
    assert_eq!(
        od.write(0x1A00, 1, &u32le(0x0006_0010)),
        Err(AbortCode::NoObject),
        "no dummies in TPDOs"
    );
    assert_eq!(AbortCode::CannotMap.code(), 0x0604_0041);
    // Zero entries may be written; they fail when counted.
    assert_eq!(od.write(0x1A00, 3, &u32le(0)), Ok(()));
    // Count: total > 64 bits.
    od.write(0x1A00, 1, &u32le(0x6064_0020)).unwrap();
    od.write(0x1A00, 2, &u32le(0x606C_0020)).unwrap();
    od.write(0x1A00, 3, &u32le(0x6041_0010)).unwrap();
    assert_eq!(od.write(0x1A00, 0, &[3]), Err(AbortCode::MappingTooLong));
    assert_eq!(AbortCode::MappingTooLong.code(), 0x0604_0042);
    // Count above the entries present: the EDS HighLimit (8) answers first.
    assert_eq!(od.write(0x1A00, 0, &[9]), Err(AbortCode::ValueTooHigh));
    // A count reaching a zero entry.
    od.write(0x1A00, 3, &u32le(0)).unwrap();
    assert_eq!(od.write(0x1A00, 0, &[3]), Err(AbortCode::NoObject));
    assert_eq!(od.write(0x1A00, 0, &[2]), Ok(()));
    assert_eq!(od.get_u8(0x1A00, 0), Ok(2));
}

#[test]
fn creating_an_empty_pdo_is_refused() {
    let mut od = drive();
    // TPDO4 is destroyed with nothing mapped.
    assert_eq!(od.get_u8(0x1A03, 0), Ok(0));
    assert_eq!(
        od.write(0x1803, 1, &u32le(0x481)),
        Err(AbortCode::ParameterIncompatible)
    );
    assert_eq!(AbortCode::ParameterIncompatible.code(), 0x0604_0043);
    // Writing it invalid (again) is fine.
    assert_eq!(od.write(0x1803, 1, &u32le(0x8000_0482)), Ok(()));
}

#[test]
fn cob_id_rules() {
    let mut od = drive();
    // Changing the CAN-ID of an existing PDO.
    assert_eq!(
        od.write(0x1800, 1, &u32le(0x182)),
        Err(AbortCode::ValueRange)
    );
    assert_eq!(
        od.write(0x1800, 1, &u32le(0x2000_0181)),
        Err(AbortCode::ValueRange),
        "frame format"
    );
    // Rewriting the same value, or toggling "no RTR", is fine.
    assert_eq!(od.write(0x1800, 1, &u32le(0x181)), Ok(()));
    assert_eq!(od.write(0x1800, 1, &u32le(0x4000_0181)), Ok(()));
    // Destroy with a new ID, then create with it.
    assert_eq!(od.write(0x1800, 1, &u32le(0x8000_0191)), Ok(()));
    assert_eq!(od.write(0x1800, 1, &u32le(0x191)), Ok(()));
    // Restricted and malformed identifiers.
    od.write(0x1800, 1, &u32le(0x8000_0191)).unwrap();
    assert_eq!(
        od.write(0x1800, 1, &u32le(0x601)),
        Err(AbortCode::ValueRange)
    );
    assert_eq!(
        od.write(0x1800, 1, &u32le(0x701)),
        Err(AbortCode::ValueRange)
    );
    assert_eq!(
        od.write(0x1800, 1, &u32le(0x8000_0901)),
        Err(AbortCode::ValueRange)
    );
    // 29-bit identifiers are accepted.
    assert_eq!(od.write(0x1800, 1, &u32le(0x2012_3456)), Ok(()));
    let engine = PdoEngine::new(&od);
    assert!(
        engine
            .params(PdoId::tpdo(1))
            .is_some_and(|p| p.cob_id.can_id() == Some(CanId::Extended(0x12_3456)))
    );
}

#[test]
fn communication_parameter_rules() {
    let mut od = drive();
    // Transmission type: reserved values, and RTR types on an RPDO.
    assert_eq!(od.write(0x1800, 2, &[241]), Err(AbortCode::ValueRange));
    assert_eq!(od.write(0x1800, 2, &[252]), Ok(()));
    assert_eq!(od.write(0x1400, 2, &[252]), Err(AbortCode::ValueRange));
    assert_eq!(od.write(0x1400, 2, &[254]), Ok(()));
    // Inhibit time and SYNC start value are frozen while the PDO exists; the event timer is not.
    assert_eq!(od.write(0x1800, 3, &[10, 0]), Err(AbortCode::ValueRange));
    assert_eq!(od.write(0x1800, 3, &[0, 0]), Ok(()), "unchanged value");
    assert_eq!(od.write(0x1800, 6, &[3]), Err(AbortCode::ValueRange));
    assert_eq!(od.write(0x1800, 5, &[100, 0]), Ok(()));
    od.write(0x1800, 1, &u32le(0x8000_0181)).unwrap();
    assert_eq!(od.write(0x1800, 3, &[10, 0]), Ok(()));
    assert_eq!(od.write(0x1800, 6, &[3]), Ok(()));
    // Sub-index 0 of the communication record is const.
    assert_eq!(od.write(0x1800, 0, &[6]), Err(AbortCode::ReadOnly));
    assert_eq!(od.write(0x1800, 4, &[0]), Err(AbortCode::NoSubIndex));
}

#[test]
fn config_validation() {
    let empty = PdoConfig::new(
        PdoId::tpdo(4),
        PdoCobId::from_raw(0x481),
        TransmissionType::EventProfile,
    );
    assert_eq!(
        empty.validate(),
        Err(ConfigError::EmptyValidPdo {
            pdo: PdoId::tpdo(4)
        })
    );
    let mut rpdo = PdoConfig::new(
        PdoId::rpdo(1),
        PdoCobId::from_raw(0x201),
        TransmissionType::SyncRtr,
    )
    .with_mapping(&[MappingEntry::new(0x6040, 0, 16)])
    .unwrap();
    assert_eq!(
        rpdo.validate(),
        Err(ConfigError::TransmissionType {
            pdo: PdoId::rpdo(1),
            tt: 252
        })
    );
    rpdo.transmission_type = TransmissionType::SyncCyclic(1);
    rpdo.inhibit_time = Some(1);
    assert!(matches!(rpdo.validate(), Err(ConfigError::TpdoOnly { .. })));
    rpdo.inhibit_time = None;
    rpdo.cob_id = PdoCobId::from_raw(0x581);
    assert!(matches!(rpdo.validate(), Err(ConfigError::CobId { .. })));
    assert_eq!(
        PdoId::rpdo(3).default_cob_id(NodeId::new(5).unwrap()),
        Some(PdoCobId::from_raw(0x405))
    );
    assert_eq!(
        PdoId::tpdo(2).default_cob_id(NodeId::new(5).unwrap()),
        Some(PdoCobId::from_raw(0x285))
    );
    assert_eq!(
        PdoId::from_index(0x1A02),
        Some((PdoId::tpdo(3), canopen::pdo::PdoParam::Mapping))
    );
}

#[test]
fn reconfiguring_in_the_wrong_order_fails_at_the_first_wrong_step() {
    let mut od = drive();
    let cfg = tpdo1_config();
    // Skipping "destroy": the first mapping write is refused.
    let mut writes = cfg.writes().skip(1);
    let w = writes.next().unwrap();
    assert_eq!(
        od.write(w.index, w.sub, w.data()),
        Err(AbortCode::DeviceState)
    );
    // Skipping "count 0": the first entry is refused.
    let mut od = drive();
    let ws: Vec<_> = cfg.writes().collect();
    od.write(ws[0].index, ws[0].sub, ws[0].data()).unwrap();
    assert_eq!(
        od.write(ws[2].index, ws[2].sub, ws[2].data()),
        Err(AbortCode::DeviceState)
    );
    // Creating before the count is set: refused as empty.
    od.write(ws[1].index, ws[1].sub, ws[1].data()).unwrap();
    let last = ws.last().unwrap();
    assert_eq!(
        od.write(last.index, last.sub, last.data()),
        Err(AbortCode::ParameterIncompatible)
    );
}
