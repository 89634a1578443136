//! The per-cycle paths allocate nothing: object dictionary access (application and SDO), the
//! PDO engine's SYNC / RPDO / TPDO cycle, SDO-driven reconfiguration, and the master-side
//! codec. Checked with the counting global allocator of `testkit` (this test binary only).

use canopen::od::{ObjectDictionary, Value};
use canopen::pdo::{
    CompiledMapping, MappingEntry, PdoCobId, PdoConfig, PdoEngine, PdoId, TransmissionType,
};
use canopen::{CanId, Frame, Instant, NodeId, ObjectAccess};

use testkit::alloc::{Counting, allocations_in, installed};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn cyclic_paths_do_not_allocate() {
    let mut od = ObjectDictionary::from_eds_str(
        include_str!("../../../config/drive.eds"),
        NodeId::new(1).unwrap(),
    )
    .unwrap();
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    let cfg = PdoConfig::new(
        PdoId::tpdo(1),
        PdoCobId::from_raw(0x181),
        TransmissionType::SyncCyclic(1),
    )
    .with_mapping(&[
        MappingEntry::new(0x6041, 0, 16),
        MappingEntry::new(0x606C, 0, 32),
    ])
    .unwrap();
    let master_tpdo1 = cfg.compile(&od).unwrap();
    let default_tpdo1 = CompiledMapping::read(&od, PdoId::tpdo(1)).unwrap();
    let h_pos = od.handle(0x6064, 0).unwrap();
    let rpdo = Frame::new(CanId::std(0x201), &[0x0F, 0x00, 0x10, 0x27, 0x00, 0x00]).unwrap();
    let mut values = [Value::U8(0); 2];
    let mut buf = [0u8; 64];

    assert!(installed(), "the counting allocator counts");
    let n = allocations_in(|| {
        for cycle in 0..100u64 {
            let now = Instant::from_micros(cycle * 2000);
            od.set_at(h_pos, cycle as i32).unwrap();
            od.set_i32(0x606C, 0, -(cycle as i32)).unwrap();
            od.set_u16(0x6041, 0, 0x0637).unwrap();
            engine.handle_frame(now, &rpdo, &mut od);
            engine.handle_sync(now, None, &mut od);
            while let Some(f) = engine.poll_transmit(now, &od) {
                if f.id() == CanId::std(0x181) {
                    default_tpdo1.decode(f.data(), &mut values).unwrap();
                }
            }
            engine.handle_timeout(now, &od);
            let _ = engine.poll_timeout();
            while engine.poll_event().is_some() {}
            // SDO traffic, including refused writes and a string read.
            od.write(0x1017, 0, &[100, 0]).unwrap();
            let _ = od.write(0x1A00, 1, &[0; 4]);
            od.read(0x1008, 0, &mut buf).unwrap();
            od.read(0x6064, 0, &mut buf).unwrap();
        }
        // Reconfiguration through the SDO path, then the engine recompiles.
        for w in cfg.writes() {
            od.write(w.index, w.sub, w.data()).unwrap();
        }
        assert_eq!(values[1], Value::I32(99));
        engine.handle_sync(Instant::from_millis(500), None, &mut od);
        while let Some(f) = engine.poll_transmit(Instant::from_millis(500), &od) {
            if f.id() == CanId::std(0x181) {
                master_tpdo1.decode(f.data(), &mut values).unwrap();
            }
        }
    });
    assert_eq!(n, 0, "allocations on the cyclic path");
    assert_eq!(values[1], Value::I32(-99));
}
