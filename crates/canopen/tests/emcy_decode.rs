//! EMCY producer, consumer and the standard's texts (CiA 301, 7.2.7; CiA 402 drive codes).

use canopen::emcy::{
    EmcyConsumer, EmcyError, EmcyEvent, EmcyProducer, EmcyRepr, ErrorCode, ErrorRegister,
    class_description,
};
use canopen::frame::{CanId, Frame};
use canopen::wire::emcy::ParseError;
use canopen::{Duration, Instant, NodeId};
use proptest::prelude::*;

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

#[test]
fn the_common_codes_have_the_standard_texts() {
    let table = [
        (0x0000, "error reset or no error"),
        (0x1000, "generic error"),
        (0x2310, "continuous over-current"),
        (0x3210, "DC link over-voltage"),
        (0x4310, "excess temperature drive"),
        (0x5000, "device hardware"),
        (0x6100, "internal software"),
        (0x7300, "sensor error"),
        (0x8110, "CAN overrun (objects lost)"),
        (0x8120, "CAN in error passive mode"),
        (0x8130, "life guard error or heartbeat error"),
        (0x8140, "recovered from bus off"),
        (0x8210, "PDO not processed due to length error"),
        (0x8220, "PDO length exceeded"),
        (0x8611, "following error"),
        (0xFF00, "device specific (manufacturer)"),
    ];
    for (raw, text) in table {
        let code = ErrorCode::from_raw(raw);
        assert!(
            !matches!(code, ErrorCode::Unknown(_)),
            "{raw:#06X} has a name"
        );
        assert_eq!(code.description(), text, "{raw:#06X}");
        assert_eq!(code.raw(), raw);
    }
    assert_eq!(
        ErrorCode::ContinuousOverCurrent.to_string(),
        "0x2310 (continuous over-current)"
    );
}

#[test]
fn other_codes_fall_back_to_their_class_text() {
    let table = [
        (0x2100, "current, device input side"),
        (0x2250, "current inside the device"),
        (0x2399, "current, device output side"),
        (0x2400, "current"),
        (0x3110, "mains voltage"),
        (0x3220, "voltage inside the device"),
        (0x4210, "device temperature"),
        (0x4320, "drive temperature"),
        (0x5530, "device hardware"),
        (0x6320, "data set"),
        (0x7305, "sensor"),
        (0x8150, "CAN-ID collision"),
        (0x8160, "communication"),
        (0x8260, "protocol error"),
        (0x8612, "positioning controller"),
        (0x8400, "monitoring"),
        (0x9000, "external error"),
        (0xF001, "additional functions"),
        (0xFF42, "device specific"),
        (0xA000, "unknown error class"),
    ];
    for (raw, text) in table {
        assert_eq!(ErrorCode::from_raw(raw).description(), text, "{raw:#06X}");
    }
    assert_eq!(class_description(0x81), "communication");
    assert_eq!(ErrorCode::CanOverrun.class_description(), "communication");
}

#[test]
fn consumer_decodes_and_tracks_active_errors() {
    let mut c = EmcyConsumer::new();
    let t = Instant::from_millis(7);
    let overcurrent = Frame::from_array(CanId::Standard(0x082), [0x10, 0x23, 0x03, 1, 2, 3, 4, 5]);
    c.handle_frame(t, &overcurrent);
    let Some(EmcyEvent::Emergency { at, emcy }) = c.poll_event() else {
        panic!("no emergency")
    };
    assert_eq!(at, t);
    assert_eq!(emcy.node, node(2));
    assert_eq!(emcy.code, ErrorCode::ContinuousOverCurrent);
    assert!(
        emcy.register
            .contains(ErrorRegister::CURRENT | ErrorRegister::GENERIC)
    );
    assert_eq!(emcy.manufacturer, [1, 2, 3, 4, 5]);
    assert_eq!(
        emcy.to_string(),
        "EMCY from node 2: 0x2310 (continuous over-current) register 0x03 data 01 02 03 04 05"
    );
    assert_eq!(
        c.active(node(2)),
        Some((ErrorCode::ContinuousOverCurrent, ErrorRegister(3)))
    );

    c.handle_frame(t, &Frame::from_array(CanId::Standard(0x082), [0; 8]));
    assert_eq!(
        c.poll_event(),
        Some(EmcyEvent::ErrorReset {
            at: t,
            node: node(2),
            register: ErrorRegister::NONE
        })
    );
    assert_eq!(c.active(node(2)), None);

    c.handle_frame(t, &Frame::from_array(CanId::Standard(0x082), [0x10, 0x23]));
    assert_eq!(
        c.poll_event(),
        Some(EmcyEvent::Malformed {
            id: CanId::Standard(0x082),
            error: ParseError::Length {
                expected: 8,
                actual: 2
            }
        })
    );
    // SYNC (0x080) and other services are not EMCY.
    c.handle_frame(t, &Frame::from_array(CanId::Standard(0x080), []));
    c.handle_frame(t, &Frame::from_array(CanId::Standard(0x182), [0; 8]));
    assert_eq!(c.poll_event(), None);
}

#[test]
fn producer_respects_the_inhibit_time() {
    let mut p = EmcyProducer::<4>::new(node(9), Duration::ZERO);
    p.set_inhibit_100us(100); // 10 ms
    assert_eq!(p.inhibit(), Duration::from_millis(10));
    let ms = Instant::from_millis;
    p.signal(
        ms(0),
        ErrorCode::DcLinkOverVoltage,
        ErrorRegister(0x05),
        [0; 5],
    )
    .unwrap();
    assert_eq!(
        p.poll_transmit().unwrap().to_string(),
        "089#1032050000000000"
    );
    p.signal(
        ms(1),
        ErrorCode::DriveTemperature,
        ErrorRegister(0x09),
        [0xAA, 0, 0, 0, 0],
    )
    .unwrap();
    p.reset(ms(2), ErrorRegister::NONE).unwrap();
    assert_eq!(p.poll_transmit(), None);
    assert_eq!(p.pending(), 2);
    assert_eq!(p.poll_timeout(), Some(ms(10)));
    p.handle_timeout(ms(9));
    assert_eq!(p.poll_transmit(), None);
    p.handle_timeout(ms(10));
    assert_eq!(
        p.poll_transmit().unwrap().to_string(),
        "089#104309AA00000000"
    );
    assert_eq!(p.poll_timeout(), Some(ms(20)));
    p.handle_timeout(ms(25));
    let reset = EmcyRepr::parse(&p.poll_transmit().unwrap()).unwrap();
    assert!(reset.is_reset());
    assert_eq!(p.poll_timeout(), None);
}

#[test]
fn producer_queue_is_bounded() {
    let mut p = EmcyProducer::<2>::new(node(1), Duration::from_millis(5));
    let t = Instant::ZERO;
    p.signal(t, ErrorCode::Generic, ErrorRegister(1), [0; 5])
        .unwrap();
    p.signal(t, ErrorCode::Generic, ErrorRegister(1), [0; 5])
        .unwrap();
    p.signal(t, ErrorCode::Generic, ErrorRegister(1), [0; 5])
        .unwrap();
    assert_eq!(
        p.signal(t, ErrorCode::Sensor, ErrorRegister(1), [0; 5]),
        Err(EmcyError::QueueFull {
            code: ErrorCode::Sensor,
            pending: 2
        })
    );
}

proptest! {
    #[test]
    fn no_frame_sequence_panics(
        input in prop::collection::vec((0x070u16..0x110, prop::collection::vec(any::<u8>(), 0..=8), any::<bool>()), 0..64)
    ) {
        let mut c = EmcyConsumer::new();
        for (i, (id, data, remote)) in input.into_iter().enumerate() {
            let f = if remote {
                Frame::remote(CanId::Standard(id), data.len() as u8)
            } else {
                Frame::new(CanId::Standard(id), &data).unwrap()
            };
            c.handle_frame(Instant::from_millis(i as u64), &f);
            while let Some(e) = c.poll_event() {
                if let EmcyEvent::Emergency { emcy, .. } = e {
                    prop_assert_eq!(EmcyRepr::parse(&emcy.emit()), Ok(emcy));
                    prop_assert!(!emcy.code.description().is_empty());
                }
            }
        }
    }

    #[test]
    fn producer_never_sends_within_the_inhibit_time(
        steps in prop::collection::vec((0u64..3_000, any::<bool>()), 0..64)
    ) {
        let mut p = EmcyProducer::<4>::new(node(1), Duration::from_millis(1));
        let mut now = Instant::ZERO;
        let mut last: Option<Instant> = None;
        for (dt, signal) in steps {
            now += Duration::from_micros(dt);
            if signal {
                let _ = p.signal(now, ErrorCode::Generic, ErrorRegister(1), [0; 5]);
            }
            p.handle_timeout(now);
            if p.poll_transmit().is_some() {
                if let Some(prev) = last {
                    prop_assert!(now - prev >= Duration::from_millis(1));
                }
                last = Some(now);
            }
        }
    }
}
