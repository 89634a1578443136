//! The device-side PDO engine: TPDO timing (SYNC every n-th, SYNC start, inhibit, event
//! timer, RTR) and RPDO reception (latched until SYNC, immediate, length errors, deadline).

use canopen::od::{ObjectDictionary, Value};
use canopen::pdo::{FieldMask, MappingError, PdoEngine, PdoEvent, PdoId};
use canopen::{CanId, Duration, Frame, Instant, NodeId, ObjectAccess};

fn drive() -> ObjectDictionary {
    ObjectDictionary::from_eds_str(
        include_str!("../../../config/drive.eds"),
        NodeId::new(1).unwrap(),
    )
    .unwrap()
}

fn ms(v: u64) -> Instant {
    Instant::from_millis(v)
}

/// Reconfigure TPDO1 (6041 + 6064) to transmission type `tt` and SYNC start `start`.
fn tpdo1_type(od: &mut ObjectDictionary, tt: u8, start: u8) {
    od.write(0x1800, 1, &0x8000_0181u32.to_le_bytes()).unwrap();
    od.write(0x1800, 2, &[tt]).unwrap();
    od.write(0x1800, 6, &[start]).unwrap();
    od.write(0x1800, 1, &0x181u32.to_le_bytes()).unwrap();
}

fn destroy_tpdo2(od: &mut ObjectDictionary) {
    od.write(0x1801, 1, &0x8000_0281u32.to_le_bytes()).unwrap();
}

/// Which SYNCs (1-based) produce TPDO1, for the given SYNC counters.
fn tx_pattern(od: &mut ObjectDictionary, counters: &[Option<u8>]) -> Vec<usize> {
    let mut engine = PdoEngine::new(od);
    engine.set_operational(true, od);
    let mut out = Vec::new();
    for (i, &c) in counters.iter().enumerate() {
        let now = ms(i as u64 * 2);
        engine.handle_sync(now, c, od);
        while let Some(f) = engine.poll_transmit(now, od) {
            if f.id() == CanId::std(0x181) {
                out.push(i + 1);
            }
        }
    }
    out
}

#[test]
fn synchronous_every_sync_and_every_nth_sync() {
    let mut od = drive();
    assert_eq!(
        tx_pattern(&mut od, &[None; 4]),
        vec![1, 2, 3, 4],
        "default type 1"
    );
    tpdo1_type(&mut od, 3, 0);
    assert_eq!(tx_pattern(&mut od, &[None; 8]), vec![1, 4, 7]);
}

#[test]
fn sync_start_value_waits_for_the_counter() {
    let mut od = drive();
    tpdo1_type(&mut od, 2, 3);
    let counters: Vec<Option<u8>> = (1..=8).map(Some).collect();
    assert_eq!(tx_pattern(&mut od, &counters), vec![3, 5, 7]);
    // Counting continues across the counter overflow (0x1019 = 4: 1, 2, 3, 4, 1, ...).
    let wrapped: Vec<Option<u8>> = (0..8).map(|i| Some(i % 4 + 1)).collect();
    assert_eq!(tx_pattern(&mut od, &wrapped), vec![3, 5, 7]);
    // A SYNC without counter ignores the start value.
    assert_eq!(tx_pattern(&mut od, &[None; 4]), vec![1, 3]);
}

#[test]
fn acyclic_synchronous_sends_at_the_sync_after_an_event() {
    let mut od = drive();
    destroy_tpdo2(&mut od);
    tpdo1_type(&mut od, 0, 0);
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    engine.handle_sync(ms(0), None, &mut od);
    assert_eq!(engine.poll_transmit(ms(0), &od), None);
    od.set_u16(0x6041, 0, 0x0237).unwrap();
    engine.notify_changed(0x6041, 0);
    assert_eq!(engine.poll_transmit(ms(1), &od), None, "waits for the SYNC");
    engine.handle_sync(ms(2), None, &mut od);
    let f = engine.poll_transmit(ms(2), &od).unwrap();
    assert_eq!(f.data()[..2], [0x37, 0x02]);
    engine.handle_sync(ms(4), None, &mut od);
    assert_eq!(engine.poll_transmit(ms(4), &od), None);
    assert!(engine.request_transmit(1));
    engine.handle_sync(ms(6), None, &mut od);
    assert!(engine.poll_transmit(ms(6), &od).is_some());
}

/// TPDO3 of the drive: type 255, inhibit 10 ms, event timer 1000 ms; created here.
fn with_tpdo3() -> (ObjectDictionary, PdoEngine) {
    let mut od = drive();
    od.write(0x1802, 1, &0x383u32.to_le_bytes()).unwrap();
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    (od, engine)
}

#[test]
fn event_driven_inhibit_time() {
    let (mut od, mut engine) = with_tpdo3();
    // Entering operational sends once.
    let f = engine.poll_transmit(ms(0), &od).unwrap();
    assert_eq!((f.id(), f.data()), (CanId::std(0x383), &[0u8, 0, 0, 0][..]));
    assert_eq!(engine.poll_transmit(ms(0), &od), None);
    // An event 1 ms later waits for the inhibit time (100 x 100 us).
    od.set_u16(0x603F, 0, 0x8130).unwrap();
    engine.notify_changed(0x603F, 0);
    assert_eq!(engine.poll_transmit(ms(1), &od), None);
    assert_eq!(engine.poll_timeout(), Some(ms(10)));
    engine.handle_timeout(ms(10), &od);
    let f = engine.poll_transmit(ms(10), &od).unwrap();
    assert_eq!(f.data(), &[0x30, 0x81, 0, 0]);
    // Unrelated objects do not trigger it.
    engine.notify_changed(0x6064, 0);
    assert_eq!(engine.poll_transmit(ms(30), &od), None);
    let _ = od.handle(0x1001, 0);
}

#[test]
fn event_timer_restarts_with_each_transmission() {
    let (od, mut engine) = with_tpdo3();
    assert!(engine.poll_transmit(ms(0), &od).is_some());
    assert_eq!(engine.poll_timeout(), Some(ms(1000)));
    engine.handle_timeout(ms(999), &od);
    assert_eq!(engine.poll_transmit(ms(999), &od), None);
    engine.handle_timeout(ms(1000), &od);
    assert!(engine.poll_transmit(ms(1000), &od).is_some());
    // An application event at 1500 ms restarts the timer.
    assert!(engine.request_transmit(3));
    assert!(engine.poll_transmit(ms(1500), &od).is_some());
    assert_eq!(engine.poll_timeout(), Some(ms(2500)));
}

#[test]
fn rtr_requests() {
    let mut od = drive();
    destroy_tpdo2(&mut od);
    let rtr = Frame::remote(CanId::std(0x181), 6);
    // 253: sampled and sent on RTR.
    tpdo1_type(&mut od, 253, 0);
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    engine.handle_sync(ms(0), None, &mut od);
    assert_eq!(engine.poll_transmit(ms(0), &od), None);
    od.set_i32(0x6064, 0, 7).unwrap();
    assert!(engine.handle_frame(ms(1), &rtr, &mut od));
    assert_eq!(
        engine.poll_transmit(ms(1), &od).unwrap().data(),
        &[0, 0, 7, 0, 0, 0]
    );
    // 252: sampled at SYNC, sent on RTR.
    tpdo1_type(&mut od, 252, 0);
    engine.handle_sync(ms(2), None, &mut od);
    od.set_i32(0x6064, 0, 8).unwrap();
    assert_eq!(engine.poll_transmit(ms(2), &od), None);
    assert!(engine.handle_frame(ms(3), &rtr, &mut od));
    assert_eq!(
        engine.poll_transmit(ms(3), &od).unwrap().data(),
        &[0, 0, 7, 0, 0, 0]
    );
    // COB-ID bit 30: no RTR allowed.
    od.write(0x1800, 1, &0x4000_0181u32.to_le_bytes()).unwrap();
    tpdo1_type(&mut od, 253, 0);
    od.write(0x1800, 1, &0x4000_0181u32.to_le_bytes()).unwrap();
    assert!(engine.handle_frame(ms(4), &rtr, &mut od));
    assert_eq!(engine.poll_transmit(ms(4), &od), None);
}

#[test]
fn nothing_happens_unless_operational() {
    let mut od = drive();
    let mut engine = PdoEngine::new(&od);
    engine.handle_sync(ms(0), None, &mut od);
    assert_eq!(engine.poll_transmit(ms(0), &od), None);
    let rpdo = Frame::new(CanId::std(0x201), &[0x0F, 0, 1, 0, 0, 0]).unwrap();
    assert!(!engine.handle_frame(ms(0), &rpdo, &mut od));
    assert_eq!(engine.poll_timeout(), None);
    engine.set_operational(true, &od);
    assert!(engine.handle_frame(ms(1), &rpdo, &mut od));
    engine.set_operational(false, &od);
    engine.set_operational(true, &od);
    engine.handle_sync(ms(2), None, &mut od);
    assert_eq!(
        od.get_u16(0x6040, 0),
        Ok(0),
        "leaving operational drops the latched RPDO"
    );
}

#[test]
fn synchronous_rpdo_takes_effect_at_the_next_sync() {
    let mut od = drive();
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    let rx = |v: i32| {
        let mut d = vec![0x0F, 0x00];
        d.extend_from_slice(&v.to_le_bytes());
        Frame::new(CanId::std(0x201), &d).unwrap()
    };
    assert!(engine.handle_frame(ms(0), &rx(1000), &mut od));
    assert!(
        engine.handle_frame(ms(1), &rx(2000), &mut od),
        "the last one before the SYNC wins"
    );
    assert_eq!(od.get_i32(0x60FF, 0), Ok(0));
    assert_eq!(engine.poll_event(), None);
    engine.handle_sync(ms(2), None, &mut od);
    assert_eq!(od.get_i32(0x60FF, 0), Ok(2000));
    assert_eq!(od.get_u16(0x6040, 0), Ok(0x000F));
    let ev = engine.poll_event().unwrap();
    assert_eq!(
        ev,
        PdoEvent::RpdoWritten {
            pdo: PdoId::rpdo(1),
            written: FieldMask(0b11),
            changed: FieldMask(0b11),
            at_sync: true
        }
    );
    // Same controlword, new target: only the target changed.
    engine.handle_frame(ms(3), &rx(3000), &mut od);
    engine.handle_sync(ms(4), None, &mut od);
    let Some(PdoEvent::RpdoWritten { changed, .. }) = engine.poll_event() else {
        panic!()
    };
    assert_eq!(
        engine
            .rpdo_objects(PdoId::rpdo(1), changed)
            .collect::<Vec<_>>(),
        vec![(0x60FF, 0)]
    );
    // Nothing received: the next SYNC writes nothing.
    engine.handle_sync(ms(6), None, &mut od);
    assert_eq!(engine.poll_event(), None);
}

#[test]
fn event_driven_rpdo_takes_effect_at_once() {
    let mut od = drive();
    od.write(0x1401, 2, &[255]).unwrap();
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    let f = Frame::new(CanId::std(0x301), &[0x0F, 0x00, 0xF4, 0x01]).unwrap();
    assert!(engine.handle_frame(ms(0), &f, &mut od));
    assert_eq!(od.get_i16(0x6071, 0), Ok(500));
    assert!(matches!(
        engine.poll_event(),
        Some(PdoEvent::RpdoWritten { at_sync: false, .. })
    ));
}

#[test]
fn rpdo_length_errors() {
    let mut od = drive();
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    let short = Frame::new(CanId::std(0x201), &[0x0F, 0x00, 0x10]).unwrap();
    assert!(engine.handle_frame(ms(0), &short, &mut od));
    let ev = engine.poll_event().unwrap();
    assert_eq!(
        ev,
        PdoEvent::RpdoLength {
            pdo: PdoId::rpdo(1),
            expected: 6,
            received: 3
        }
    );
    assert_eq!(ev.emcy_code(), Some(0x8210));
    engine.handle_sync(ms(1), None, &mut od);
    assert_eq!(
        od.get_u16(0x6040, 0),
        Ok(0),
        "a short RPDO is not processed"
    );
    let long = Frame::new(CanId::std(0x201), &[0x06, 0x00, 0x10, 0, 0, 0, 0xAA, 0xBB]).unwrap();
    assert!(engine.handle_frame(ms(2), &long, &mut od));
    assert_eq!(engine.poll_event().unwrap().emcy_code(), Some(0x8220));
    engine.handle_sync(ms(3), None, &mut od);
    assert_eq!(
        od.get_u16(0x6040, 0),
        Ok(6),
        "a long RPDO is processed from its first bytes"
    );
    assert_eq!(od.get_i32(0x60FF, 0), Ok(16));
}

#[test]
fn rpdo_deadline_monitoring() {
    let mut od = drive();
    od.write(0x1400, 5, &20u16.to_le_bytes()).unwrap();
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    assert_eq!(
        engine.poll_timeout(),
        None,
        "armed by the first reception only"
    );
    let f = Frame::new(CanId::std(0x201), &[0; 6]).unwrap();
    engine.handle_frame(ms(0), &f, &mut od);
    engine.handle_frame(ms(10), &f, &mut od);
    assert_eq!(engine.poll_timeout(), Some(ms(30)));
    engine.handle_timeout(ms(29), &od);
    assert_eq!(engine.poll_event(), None);
    engine.handle_timeout(ms(30), &od);
    let ev = engine.poll_event().unwrap();
    assert_eq!(
        ev,
        PdoEvent::RpdoTimeout {
            pdo: PdoId::rpdo(1)
        }
    );
    assert_eq!(ev.emcy_code(), Some(0x8250));
    engine.handle_timeout(ms(100), &od);
    assert_eq!(engine.poll_event(), None, "reported once");
}

#[test]
fn sdo_reconfiguration_is_picked_up() {
    let mut od = drive();
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    engine.handle_sync(ms(0), None, &mut od);
    assert_eq!(engine.poll_transmit(ms(0), &od).unwrap().data().len(), 6);
    while engine.poll_transmit(ms(0), &od).is_some() {}
    // Destroy TPDO1 and TPDO2: no more frames.
    od.write(0x1800, 1, &0x8000_0181u32.to_le_bytes()).unwrap();
    od.write(0x1801, 1, &0x8000_0281u32.to_le_bytes()).unwrap();
    engine.handle_sync(ms(2), None, &mut od);
    assert_eq!(engine.poll_transmit(ms(2), &od), None);
    // Remap TPDO1 to the statusword alone and create it again.
    od.write(0x1A00, 0, &[0]).unwrap();
    od.write(0x1A00, 1, &0x6041_0010u32.to_le_bytes()).unwrap();
    od.write(0x1A00, 0, &[1]).unwrap();
    od.write(0x1800, 1, &0x181u32.to_le_bytes()).unwrap();
    od.set_u16(0x6041, 0, 0x0631).unwrap();
    engine.handle_sync(ms(4), None, &mut od);
    assert_eq!(
        engine.poll_transmit(ms(4), &od).unwrap().data(),
        &[0x31, 0x06]
    );
    assert_eq!(engine.tpdo_mapping(1).unwrap().len(), 1);
}

#[test]
fn misconfiguration_is_reported() {
    let mut od = drive();
    let mut engine = PdoEngine::new(&od);
    // The application bypasses the rules: count 3 with a zero third entry.
    od.set_u8(0x1A00, 0, 3).unwrap();
    engine.set_operational(true, &od);
    assert_eq!(
        engine.poll_event(),
        Some(PdoEvent::Misconfigured {
            pdo: PdoId::tpdo(1),
            error: MappingError::NoObject { index: 0, sub: 0 }
        })
    );
    assert!(engine.tpdo_mapping(1).is_none());
    assert_eq!(engine.poll_event(), None);
}

#[test]
fn vision_node_sends_both_tpdos_per_frame() {
    let mut od = ObjectDictionary::from_eds_str(
        include_str!("../../../config/vision.eds"),
        NodeId::new(10).unwrap(),
    )
    .unwrap();
    let mut engine = PdoEngine::new(&od);
    engine.set_operational(true, &od);
    while engine.poll_transmit(ms(0), &od).is_some() {}
    od.set_value(0x2000, 1, Value::I32(-12_345)).unwrap();
    od.set_value(0x2000, 2, Value::I32(250_000)).unwrap();
    od.set_value(0x2000, 3, Value::I32(1_000_000)).unwrap();
    od.set_u8(0x2001, 0, 0x07).unwrap();
    od.set_u16(0x2002, 0, 42).unwrap();
    assert!(engine.request_transmit(1) && engine.request_transmit(2));
    let now = ms(10);
    let f1 = engine.poll_transmit(now, &od).unwrap();
    let f2 = engine.poll_transmit(now, &od).unwrap();
    assert_eq!(f1.to_string(), "18A#C7CFFFFF90D00300");
    assert_eq!(f2.to_string(), "28A#40420F00072A00");
    assert_eq!(
        engine.poll_transmit(now + Duration::from_millis(1), &od),
        None
    );
}
