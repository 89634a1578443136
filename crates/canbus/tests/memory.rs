//! In-memory bus: vcan-like broadcast, global order, kernel-style filters, lockstep and
//! threaded use.

use canbus::memory::TraceEntry;
use canbus::{
    Advance, Bus, BusEventKind, BusState, ErrorFrame, Filter, MemoryBus, MonotonicClock,
    VirtualClock,
};
use canopen::{CanId, Duration, Frame, Instant, NodeId};

fn f(id: u16, data: &[u8]) -> Frame {
    Frame::new(CanId::std(id), data).unwrap()
}

fn drain(bus: &mut impl Bus) -> Vec<Frame> {
    let mut out = vec![];
    while let Some(r) = bus.try_recv().unwrap() {
        out.push(r.frame);
    }
    out
}

#[test]
fn broadcast_reaches_every_other_endpoint_but_not_the_sender() {
    let hub = MemoryBus::lockstep(VirtualClock::default());
    let mut a = hub.endpoint();
    let mut b = hub.endpoint();
    let mut c = hub.endpoint();
    a.send(&f(0x181, &[1])).unwrap();
    assert_eq!(drain(&mut a), vec![], "no own frames by default");
    assert_eq!(drain(&mut b), vec![f(0x181, &[1])]);
    assert_eq!(drain(&mut c), vec![f(0x181, &[1])]);
    assert_eq!(a.stats().tx, 1);
    assert_eq!(b.stats().rx, 1);

    let mut own = hub.endpoint_with(vec![Filter::ALL], true);
    own.send(&f(0x701, &[5])).unwrap();
    assert_eq!(
        drain(&mut own),
        vec![f(0x701, &[5])],
        "recv_own delivers to the sender too"
    );
    assert_eq!(drain(&mut a), vec![f(0x701, &[5])]);
}

#[test]
fn every_endpoint_sees_the_single_global_order() {
    let hub = MemoryBus::lockstep(VirtualClock::default()).with_trace(16);
    let mut a = hub.endpoint();
    let mut b = hub.endpoint();
    let mut obs1 = hub.endpoint();
    let mut obs2 = hub.endpoint();
    let sends = [
        (0usize, 0x080u16),
        (1, 0x181),
        (0, 0x201),
        (1, 0x182),
        (1, 0x183),
        (0, 0x000),
    ];
    for (who, id) in sends {
        let frame = f(id, &[id as u8]);
        if who == 0 {
            a.send(&frame)
        } else {
            b.send(&frame)
        }
        .unwrap();
    }
    let expected: Vec<Frame> = sends.iter().map(|&(_, id)| f(id, &[id as u8])).collect();
    assert_eq!(drain(&mut obs1), expected);
    assert_eq!(drain(&mut obs2), expected);
    // a sees b's frames and b sees a's, each in that same order.
    assert_eq!(
        drain(&mut a),
        vec![f(0x181, &[0x81]), f(0x182, &[0x82]), f(0x183, &[0x83])]
    );
    assert_eq!(
        drain(&mut b),
        vec![f(0x080, &[0x80]), f(0x201, &[0x01]), f(0x000, &[0x00])]
    );
    let trace = hub.take_trace();
    let seqs: Vec<u64> = trace.iter().map(|t| t.seq).collect();
    assert_eq!(seqs, [1, 2, 3, 4, 5, 6]);
    assert_eq!(
        trace[1],
        TraceEntry {
            seq: 2,
            at: Instant::ZERO,
            from: 1,
            segment: 0,
            frame: expected[1]
        }
    );
    assert_eq!(hub.sequence(), 6);
}

#[test]
fn per_endpoint_filters_behave_like_the_kernel() {
    let hub = MemoryBus::lockstep(VirtualClock::default());
    let mut master = hub.endpoint();
    let node5 = Filter::canopen_node(NodeId::new(5).unwrap());
    let mut drive5 = hub.endpoint_with(vec![node5, Filter::id(CanId::std(0x000))], false);
    let mut deaf = hub.endpoint_with(vec![], false);
    let mut not_sync = hub.endpoint_with(vec![Filter::id(CanId::std(0x080)).inverted()], false);
    for id in [0x000, 0x080, 0x205, 0x206, 0x605, 0x705] {
        master.send(&f(id, &[0])).unwrap();
    }
    master
        .send(&Frame::from_array(CanId::Extended(0x605), [0]))
        .unwrap();
    let ids = |v: Vec<Frame>| v.iter().map(|f| f.id()).collect::<Vec<_>>();
    assert_eq!(
        ids(drain(&mut drive5)),
        [
            CanId::std(0x000),
            CanId::std(0x205),
            CanId::std(0x605),
            CanId::std(0x705)
        ],
        "extended 0x605 is another identifier"
    );
    assert_eq!(
        drain(&mut deaf),
        vec![],
        "an empty filter list receives nothing"
    );
    assert_eq!(ids(drain(&mut not_sync)).len(), 6, "everything but SYNC");
    drive5.set_filters(vec![Filter::ALL]);
    master.send(&f(0x123, &[])).unwrap();
    assert_eq!(ids(drain(&mut drive5)), [CanId::std(0x123)]);
}

#[test]
fn lockstep_stamps_come_from_the_virtual_clock() {
    let clock = VirtualClock::new(Instant::from_millis(10));
    let hub = MemoryBus::lockstep(clock.clone());
    let mut a = hub.endpoint();
    let mut b = hub.endpoint();
    a.send(&f(0x080, &[])).unwrap();
    clock.advance(Duration::from_micros(250));
    a.send(&f(0x181, &[1, 2])).unwrap();
    let r1 = b.try_recv().unwrap().unwrap();
    let r2 = b.try_recv().unwrap().unwrap();
    assert_eq!(r1.at, Instant::from_millis(10));
    assert_eq!(r2.at, Instant::from_micros(10_250));
    assert_eq!(b.now(), Instant::from_micros(10_250));
    // recv never blocks in lockstep, whatever the timeout.
    assert_eq!(b.recv(Some(Duration::from_secs(10))).unwrap(), None);
    assert_eq!(b.recv(None).unwrap(), None);
}

#[test]
fn wire_time_advance_serialises_frames() {
    let clock = VirtualClock::default();
    let hub =
        MemoryBus::lockstep(clock.clone()).with_advance(Advance::WireTime { bitrate: 1_000_000 });
    let mut a = hub.endpoint();
    let mut b = hub.endpoint();
    a.send(&f(0x080, &[])).unwrap(); // 55 bits
    a.send(&f(0x201, &[0; 8])).unwrap(); // 135 bits
    let stamps: Vec<u64> = std::iter::from_fn(|| b.try_recv().unwrap())
        .map(|r| r.at.as_micros())
        .collect();
    assert_eq!(stamps, [55, 190]);
    assert_eq!(clock.now(), Instant::from_micros(190));
}

#[test]
fn full_queue_drops_and_counts_closed_endpoint_gets_nothing() {
    let hub = MemoryBus::lockstep(VirtualClock::default()).with_queue_capacity(2);
    let mut a = hub.endpoint();
    let mut b = hub.endpoint();
    let c = hub.endpoint();
    for i in 0..5u8 {
        a.send(&f(0x100, &[i])).unwrap();
    }
    assert_eq!(drain(&mut b), vec![f(0x100, &[0]), f(0x100, &[1])]);
    assert_eq!(b.stats().drops, 3);
    assert_eq!(hub.pending(), 2, "c's queue is full too");
    drop(c);
    assert_eq!(hub.pending(), 0);
    a.send(&f(0x100, &[9])).unwrap();
    assert_eq!(drain(&mut b), vec![f(0x100, &[9])]);
}

#[test]
fn injected_events_wake_recv_once() {
    let hub = MemoryBus::lockstep(VirtualClock::default());
    let mut a = hub.endpoint();
    let mut b = hub.endpoint();
    a.send(&f(0x181, &[1])).unwrap();
    hub.inject_error_frame(ErrorFrame::for_state(BusState::ErrorPassive));
    // Frames queued before the event still come first.
    assert!(b.try_recv().unwrap().is_some());
    assert_eq!(b.try_recv().unwrap(), None);
    let ev = b.poll_event().unwrap();
    assert_eq!(ev.kind, BusEventKind::State(BusState::ErrorPassive));
    assert_eq!(ev.state(), Some(BusState::ErrorPassive));
    assert_eq!(b.poll_event(), None);
    assert_eq!(b.stats().error_frames, 1);
    // An undrained event does not block later frames.
    hub.inject(BusEventKind::LinkDown);
    assert_eq!(b.try_recv().unwrap(), None);
    a.send(&f(0x181, &[2])).unwrap();
    assert_eq!(b.try_recv().unwrap().map(|r| r.frame), Some(f(0x181, &[2])));
}

#[test]
fn realtime_bus_serves_two_threads() {
    let clock = MonotonicClock::new();
    let hub = MemoryBus::realtime(clock);
    let mut gateway = hub.endpoint();
    let mut sim = hub.endpoint();
    let timeout = Some(Duration::from_secs(5));
    let sim_thread = std::thread::spawn(move || {
        // Echo every SYNC as a TPDO carrying the SYNC's counter.
        for _ in 0..100 {
            let r = sim.recv(timeout).unwrap().expect("SYNC within 5 s");
            sim.send(&f(0x181, r.frame.data())).unwrap();
        }
        sim.stats()
    });
    let mut last = Instant::ZERO;
    for i in 0..100u8 {
        gateway.send(&f(0x080, &[i])).unwrap();
        let r = gateway.recv(timeout).unwrap().expect("TPDO within 5 s");
        assert_eq!(r.frame, f(0x181, &[i]));
        assert!(r.at >= last, "stamps are non-decreasing");
        last = r.at;
    }
    let sim_stats = sim_thread.join().unwrap();
    assert_eq!((sim_stats.rx, sim_stats.tx), (100, 100));
    // A real wait that ends without a frame.
    assert_eq!(gateway.recv(Some(Duration::from_millis(5))).unwrap(), None);
    assert!(hub.virtual_clock().is_none());
}
