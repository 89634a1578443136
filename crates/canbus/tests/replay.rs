//! Replay of candump logs, and recording any bus into one.

use canbus::replay::{Expect, Pacing};
use canbus::{
    Bus, BusError, BusEventKind, BusState, MemoryBus, MonotonicClock, Recorder, ReplayBus,
    ReplayConfig, VirtualClock,
};
use canopen::{CanId, Duration, Frame, Instant};

fn f(id: u16, data: &[u8]) -> Frame {
    Frame::new(CanId::std(id), data).unwrap()
}

/// An SDO upload of 0x6041 from node 1, recorded with direction marks, plus a heartbeat and an
/// error frame from another interface's point of view.
const SDO_LOG: &str = "\
(1700000000.000000) can0 701#05 R
(1700000000.001000) can0 601#4041600000000000 T
(1700000000.001400) can0 581#4B41600037020000 R
(1700000000.002000) can1 7FF#00 R
(1700000000.005000) can0 20000040#0000000000000000 R
(1700000000.010000) can0 701#05 R
";

#[test]
fn playback_delivers_lines_at_their_rebased_time() {
    let cfg = ReplayConfig {
        start_at: Instant::from_millis(100),
        iface: Some("can0".into()),
        ..ReplayConfig::default()
    };
    let mut bus = ReplayBus::from_reader(SDO_LOG.as_bytes(), cfg).unwrap();
    assert_eq!(bus.now(), Instant::from_millis(100));
    let r = bus.recv(None).unwrap().unwrap();
    assert_eq!((r.at, r.frame), (Instant::from_millis(100), f(0x701, &[5])));
    // The next line is 1 ms later: a shorter wait lets virtual time pass without a frame.
    assert_eq!(bus.recv(Some(Duration::from_micros(600))).unwrap(), None);
    assert_eq!(bus.now(), Instant::from_micros(100_600));
    let r = bus.recv(Some(Duration::from_micros(400))).unwrap().unwrap();
    assert_eq!(
        (r.at, r.frame),
        (
            Instant::from_millis(101),
            f(0x601, &[0x40, 0x41, 0x60, 0, 0, 0, 0, 0])
        )
    );
    assert_eq!(
        bus.recv(None).unwrap().unwrap().frame.id(),
        CanId::std(0x581)
    );
    // can1's line is skipped; the error frame becomes an event.
    assert_eq!(bus.recv(None).unwrap(), None);
    let ev = bus.poll_event().unwrap();
    assert_eq!(
        (ev.at, ev.kind),
        (
            Instant::from_millis(105),
            BusEventKind::State(BusState::BusOff)
        )
    );
    assert_eq!(
        bus.recv(None).unwrap().unwrap().at,
        Instant::from_millis(110)
    );
    assert!(bus.is_finished());
    assert_eq!(bus.recv(Some(Duration::from_millis(1))).unwrap(), None);
    // Without expectations, whatever is sent is accepted and kept.
    bus.send(&f(0x080, &[])).unwrap();
    assert_eq!(bus.sent(), [(Instant::from_millis(111), f(0x080, &[]))]);
    assert_eq!(bus.stats().rx, 4);
    assert_eq!(bus.stats().error_frames, 1);
}

#[test]
fn expected_transmissions_gate_the_replies() {
    let cfg = ReplayConfig {
        iface: Some("can0".into()),
        expect: Expect::MarkedTx,
        ..Default::default()
    };
    let mut bus = ReplayBus::from_reader(SDO_LOG.as_bytes(), cfg).unwrap();
    assert_eq!(bus.remaining_expected(), 1);
    assert_eq!(bus.recv(None).unwrap().unwrap().frame, f(0x701, &[5]));
    // The SDO response must wait for our request.
    assert_eq!(bus.recv(Some(Duration::from_millis(50))).unwrap(), None);
    let wrong = f(0x601, &[0x40, 0x42, 0x60, 0, 0, 0, 0, 0]);
    match bus.send(&wrong) {
        Err(BusError::ReplayMismatch {
            line,
            expected,
            sent,
        }) => {
            assert_eq!(line, 2);
            assert_eq!(expected, f(0x601, &[0x40, 0x41, 0x60, 0, 0, 0, 0, 0]));
            assert_eq!(sent, wrong);
        }
        other => panic!("{other:?}"),
    }
    bus.send(&f(0x601, &[0x40, 0x41, 0x60, 0, 0, 0, 0, 0]))
        .unwrap();
    assert_eq!(bus.remaining_expected(), 0);
    let reply = bus.recv(None).unwrap().unwrap();
    assert_eq!(
        reply.frame,
        f(0x581, &[0x4B, 0x41, 0x60, 0, 0x37, 0x02, 0, 0])
    );
    assert!(matches!(
        bus.send(&f(0x000, &[1, 0])),
        Err(BusError::ReplayUnexpected { .. })
    ));
}

#[test]
fn expectations_by_filter() {
    use canbus::Filter;
    let cfg = ReplayConfig {
        iface: Some("can0".into()),
        expect: Expect::Matching(vec![Filter::masked(CanId::std(0x600), 0x780)]),
        ..Default::default()
    };
    let bus = ReplayBus::from_reader(SDO_LOG.as_bytes(), cfg).unwrap();
    assert_eq!(
        bus.next_expected(),
        Some((2, f(0x601, &[0x40, 0x41, 0x60, 0, 0, 0, 0, 0])))
    );
}

#[test]
fn real_time_pacing_sleeps_until_each_line() {
    let log = "(5.000000) can0 080#\n(5.020000) can0 080#\n";
    let clock = MonotonicClock::new();
    let cfg = ReplayConfig {
        pacing: Pacing::RealTime(clock),
        ..Default::default()
    };
    let mut bus = ReplayBus::from_reader(log.as_bytes(), cfg).unwrap();
    let a = bus.recv(None).unwrap().unwrap();
    let b = bus.recv(None).unwrap().unwrap();
    assert_eq!(b.at - a.at, Duration::from_millis(20));
    assert!(clock.now() >= b.at, "delivered no earlier than its time");
}

#[test]
fn a_recorded_session_replays_with_its_transmissions_checked() {
    // Record a little master/drive exchange on the in-memory bus...
    let clock = VirtualClock::new(Instant::from_millis(1));
    let hub = MemoryBus::lockstep(clock.clone());
    let mut drive = hub.endpoint();
    let mut master = Recorder::new(hub.endpoint(), Vec::new(), "vcan0");
    for cycle in 0..3u8 {
        master.send(&f(0x080, &[])).unwrap();
        let sync = drive.try_recv().unwrap().unwrap();
        assert_eq!(sync.frame, f(0x080, &[]));
        drive.send(&f(0x181, &[cycle, 0x27])).unwrap();
        assert!(master.try_recv().unwrap().is_some());
        clock.advance(Duration::from_millis(2));
    }
    hub.inject_error_frame(canbus::ErrorFrame::for_state(BusState::ErrorWarning));
    assert_eq!(master.try_recv().unwrap(), None);
    assert!(master.poll_event().is_some());
    let (_, log) = master.into_parts();
    let text = String::from_utf8(log).unwrap();
    assert_eq!(
        text,
        "\
(0000000000.001000) vcan0 080# T
(0000000000.001000) vcan0 181#0027 R
(0000000000.003000) vcan0 080# T
(0000000000.003000) vcan0 181#0127 R
(0000000000.005000) vcan0 080# T
(0000000000.005000) vcan0 181#0227 R
(0000000000.007000) vcan0 20000004#000C000000000000 R
"
    );

    // ...and replay it against the same master behaviour: every SYNC must be sent, in order,
    // before the drive's reply is handed back.
    let cfg = ReplayConfig {
        expect: Expect::MarkedTx,
        start_at: Instant::from_millis(1),
        ..Default::default()
    };
    let mut bus = ReplayBus::from_reader(text.as_bytes(), cfg).unwrap();
    for cycle in 0..3u8 {
        bus.send(&f(0x080, &[])).unwrap();
        let r = bus.recv(Some(Duration::from_millis(2))).unwrap().unwrap();
        assert_eq!(r.frame, f(0x181, &[cycle, 0x27]));
        assert_eq!(r.at, Instant::from_millis(1 + 2 * u64::from(cycle)));
    }
    assert_eq!(bus.recv(Some(Duration::from_millis(2))).unwrap(), None);
    assert_eq!(
        bus.poll_event().unwrap().kind,
        BusEventKind::State(BusState::ErrorWarning)
    );
    assert!(bus.is_finished());
}
