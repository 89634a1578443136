//! Fault injection: every fault kind, and determinism of the seeded generator.

use canbus::fault::{DirectionFaults, DirectionStats};
use canbus::{
    Bus, BusError, BusEventKind, BusState, FaultBus, FaultConfig, FaultSpec, Filter, MemoryBus,
    MemoryEndpoint, Received, VirtualClock,
};
use canopen::{CanId, Duration, Frame, Instant};

fn f(id: u16, data: &[u8]) -> Frame {
    Frame::new(CanId::std(id), data).unwrap()
}

/// A lockstep bus with a plain "simulator" endpoint and a fault-wrapped "gateway" endpoint.
fn rig(cfg: FaultConfig) -> (VirtualClock, MemoryEndpoint, FaultBus<MemoryEndpoint>) {
    let clock = VirtualClock::default();
    let hub = MemoryBus::lockstep(clock.clone());
    let sim = hub.endpoint();
    let gw = FaultBus::new(hub.endpoint(), cfg);
    (clock, sim, gw)
}

fn drain(bus: &mut impl Bus) -> Vec<Received> {
    std::iter::from_fn(|| bus.try_recv().unwrap()).collect()
}

fn frames(v: &[Received]) -> Vec<Frame> {
    v.iter().map(|r| r.frame).collect()
}

fn only(id: u16) -> Vec<Filter> {
    vec![Filter::id(CanId::std(id))]
}

/// Runs 1000 frames, one every 100 us, through every RX fault at once.
fn mixed_run(seed: u64) -> (Vec<Received>, canbus::FaultStats) {
    let mut cfg = FaultConfig::new(seed);
    cfg.rx = DirectionFaults {
        drop: FaultSpec::with_probability(0.2),
        corrupt: FaultSpec::with_probability(0.1),
        delay: FaultSpec::with_probability(0.1),
        delay_by: Duration::from_micros(450),
        duplicate: FaultSpec::with_probability(0.1),
        reorder: FaultSpec::with_probability(0.1),
    };
    let (clock, mut sim, mut gw) = rig(cfg);
    let mut got = vec![];
    for i in 0..1000u32 {
        sim.send(&f(0x180 + (i % 4) as u16, &i.to_le_bytes()))
            .unwrap();
        got.extend(drain(&mut gw));
        clock.advance(Duration::from_micros(100));
    }
    clock.advance(Duration::from_secs(1));
    got.extend(drain(&mut gw));
    (got, gw.fault_stats())
}

#[test]
fn same_seed_same_faults_different_seed_different_faults() {
    let (a, sa) = mixed_run(42);
    let (b, sb) = mixed_run(42);
    assert_eq!(a, b, "same seed, same frames in, same frames out");
    assert_eq!(sa, sb);
    let (c, sc) = mixed_run(43);
    assert_ne!(sa, sc);
    assert_ne!(a, c);

    let rx = sa.rx;
    assert_eq!(rx.seen, 1000);
    // Each fault fired near its probability (the exact counts are fixed by the seed).
    assert!((150..250).contains(&rx.dropped), "{rx:?}");
    for n in [rx.corrupted, rx.delayed, rx.duplicated, rx.reordered] {
        assert!((50..130).contains(&n), "{rx:?}");
    }
    // Conservation: every frame seen is delivered once, twice (duplicated) or never (dropped).
    assert_eq!(a.len() as u64, rx.seen - rx.dropped + rx.duplicated);
    // Receive stamps never go backwards, whatever was delayed or reordered.
    assert!(a.windows(2).all(|w| w[0].at <= w[1].at));
}

#[test]
fn seeded_statistics_are_golden() {
    // Pinned by the seed and the ChaCha8 stream of rand_chacha 0.9: a change here means the
    // draw order (or the generator) changed, which changes every seeded fault scenario.
    let (_, s) = mixed_run(7);
    let golden = DirectionStats {
        seen: 1000,
        dropped: GOLDEN[0],
        corrupted: GOLDEN[1],
        delayed: GOLDEN[2],
        duplicated: GOLDEN[3],
        reordered: GOLDEN[4],
    };
    assert_eq!(s.rx, golden);
    assert_eq!(s.tx, DirectionStats::default());
}
const GOLDEN: [u64; 5] = [202, 85, 68, 88, 76];

#[test]
fn drop_honours_the_id_filter() {
    let mut cfg = FaultConfig::new(1);
    cfg.rx.drop = FaultSpec::always().only(only(0x181));
    let (_, mut sim, mut gw) = rig(cfg);
    for id in [0x181, 0x182, 0x181, 0x701] {
        sim.send(&f(id, &[1])).unwrap();
    }
    assert_eq!(frames(&drain(&mut gw)), [f(0x182, &[1]), f(0x701, &[1])]);
    let s = gw.fault_stats().rx;
    assert_eq!((s.seen, s.dropped), (4, 2));
    assert_eq!(gw.stats().rx, 2);
    assert_eq!(gw.stats().drops, 2);
}

#[test]
fn corrupt_flips_exactly_one_payload_bit() {
    let mut cfg = FaultConfig::new(9);
    cfg.rx.corrupt = FaultSpec::always();
    let (_, mut sim, mut gw) = rig(cfg);
    let sent: Vec<Frame> = (0..50u8)
        .map(|i| f(0x281, &[i, 0xFF, 0x00, i ^ 0x5A]))
        .collect();
    for fr in &sent {
        sim.send(fr).unwrap();
    }
    sim.send(&Frame::remote(CanId::std(0x701), 1)).unwrap();
    sim.send(&f(0x080, &[])).unwrap();
    let got = frames(&drain(&mut gw));
    assert_eq!(got.len(), 52);
    for (s, g) in sent.iter().zip(&got) {
        let flipped: u32 = s
            .data()
            .iter()
            .zip(g.data())
            .map(|(a, b)| (a ^ b).count_ones())
            .sum();
        assert_eq!(flipped, 1, "{s} -> {g}");
        assert_eq!((s.id(), s.dlc()), (g.id(), g.dlc()));
    }
    assert_eq!(
        got[50],
        Frame::remote(CanId::std(0x701), 1),
        "remote frames untouched"
    );
    assert_eq!(got[51], f(0x080, &[]), "empty frames untouched");
    assert_eq!(gw.fault_stats().rx.corrupted, 50);
}

#[test]
fn delay_holds_a_frame_and_lets_others_overtake() {
    let mut cfg = FaultConfig::new(3);
    cfg.rx.delay = FaultSpec::always().only(only(0x181));
    cfg.rx.delay_by = Duration::from_millis(1);
    let (clock, mut sim, mut gw) = rig(cfg);
    sim.send(&f(0x181, &[1])).unwrap();
    sim.send(&f(0x182, &[2])).unwrap();
    assert_eq!(frames(&drain(&mut gw)), [f(0x182, &[2])]);
    assert_eq!(gw.next_wakeup(), Some(Instant::from_millis(1)));
    clock.set(Instant::from_micros(999));
    assert_eq!(drain(&mut gw), []);
    clock.set(Instant::from_millis(1));
    let late = drain(&mut gw);
    assert_eq!(
        late,
        [Received {
            at: Instant::from_millis(1),
            frame: f(0x181, &[1])
        }]
    );
    assert_eq!(gw.fault_stats().rx.delayed, 1);
    assert_eq!(gw.next_wakeup(), None);
}

#[test]
fn duplicate_delivers_twice() {
    let mut cfg = FaultConfig::new(4);
    cfg.rx.duplicate = FaultSpec::always();
    let (_, mut sim, mut gw) = rig(cfg);
    sim.send(&f(0x181, &[1])).unwrap();
    sim.send(&f(0x182, &[2])).unwrap();
    assert_eq!(
        frames(&drain(&mut gw)),
        [
            f(0x181, &[1]),
            f(0x181, &[1]),
            f(0x182, &[2]),
            f(0x182, &[2])
        ]
    );
    assert_eq!(gw.fault_stats().rx.duplicated, 2);
}

#[test]
fn reorder_swaps_with_the_next_frame_or_gives_up_after_the_hold() {
    let mut cfg = FaultConfig::new(5);
    cfg.rx.reorder = FaultSpec::always().only(only(0x181));
    cfg.reorder_max_hold = Duration::from_millis(5);
    let (clock, mut sim, mut gw) = rig(cfg);
    sim.send(&f(0x181, &[1])).unwrap();
    clock.set(Instant::from_micros(100));
    sim.send(&f(0x182, &[2])).unwrap();
    let got = drain(&mut gw);
    assert_eq!(frames(&got), [f(0x182, &[2]), f(0x181, &[1])]);
    assert_eq!(
        got[1].at,
        Instant::from_micros(100),
        "stamped no earlier than its successor"
    );

    // Alone, it waits for the hold time.
    sim.send(&f(0x181, &[3])).unwrap();
    assert_eq!(drain(&mut gw), []);
    assert_eq!(gw.next_wakeup(), Some(Instant::from_micros(5100)));
    clock.set(Instant::from_micros(5100));
    assert_eq!(frames(&drain(&mut gw)), [f(0x181, &[3])]);
    assert_eq!(gw.fault_stats().rx.reordered, 2);
}

#[test]
fn bus_off_window_refuses_sends_hides_frames_and_reports_events() {
    let cfg = FaultConfig::new(6).with_bus_off(Instant::from_millis(1), Duration::from_millis(2));
    let (clock, mut sim, mut gw) = rig(cfg);
    sim.send(&f(0x181, &[0])).unwrap();
    assert_eq!(frames(&drain(&mut gw)), [f(0x181, &[0])]);
    assert_eq!(gw.next_wakeup(), Some(Instant::from_millis(1)));

    clock.set(Instant::from_micros(1500));
    sim.send(&f(0x181, &[1])).unwrap();
    assert!(matches!(gw.send(&f(0x201, &[1])), Err(BusError::BusOff)));
    assert!(gw.is_bus_off());
    assert_eq!(drain(&mut gw), [], "nothing is received while bus-off");
    let ev = gw.poll_event().unwrap();
    assert_eq!(ev.kind, BusEventKind::State(BusState::BusOff));
    assert_eq!(ev.at, Instant::from_micros(1500));
    assert_eq!(gw.poll_event(), None);
    assert_eq!(
        sim.try_recv().unwrap(),
        None,
        "the refused frame never reached the bus"
    );

    clock.set(Instant::from_millis(3));
    sim.send(&f(0x181, &[2])).unwrap();
    assert_eq!(
        gw.try_recv().unwrap(),
        None,
        "recv returns once for the restart event"
    );
    assert_eq!(
        gw.poll_event().map(|e| e.kind),
        Some(BusEventKind::Restarted)
    );
    assert_eq!(frames(&drain(&mut gw)), [f(0x181, &[2])]);
    gw.send(&f(0x201, &[2])).unwrap();
    assert_eq!(
        sim.try_recv().unwrap().map(|r| r.frame),
        Some(f(0x201, &[2]))
    );

    let s = gw.fault_stats();
    assert_eq!(
        (s.bus_off_windows, s.bus_off_rejected, s.bus_off_discarded),
        (1, 1, 1)
    );

    gw.bus_off_for(Duration::from_millis(1));
    assert!(gw.is_bus_off());
    assert_eq!(
        gw.poll_event().map(|e| e.kind),
        Some(BusEventKind::State(BusState::BusOff))
    );
}

#[test]
fn tx_faults_apply_to_sent_frames() {
    let mut cfg = FaultConfig::new(8);
    cfg.tx.drop = FaultSpec::always().only(only(0x000));
    cfg.tx.duplicate = FaultSpec::always().only(only(0x080));
    cfg.tx.delay = FaultSpec::always().only(only(0x201));
    cfg.tx.delay_by = Duration::from_micros(300);
    cfg.tx.corrupt = FaultSpec::always().only(only(0x202));
    let (clock, mut sim, mut gw) = rig(cfg);
    gw.send(&f(0x000, &[1, 0])).unwrap();
    gw.send(&f(0x080, &[])).unwrap();
    gw.send(&f(0x201, &[7])).unwrap();
    gw.send(&f(0x202, &[0, 0])).unwrap();
    let got = frames(&drain(&mut sim));
    assert_eq!(got.len(), 3);
    assert_eq!(&got[..2], [f(0x080, &[]), f(0x080, &[])]);
    assert_eq!(got[2].id(), CanId::std(0x202));
    assert_eq!(got[2].data().iter().map(|b| b.count_ones()).sum::<u32>(), 1);

    // The delayed frame leaves on the first call at or after its release time.
    clock.set(Instant::from_micros(300));
    assert_eq!(gw.try_recv().unwrap(), None);
    assert_eq!(frames(&drain(&mut sim)), [f(0x201, &[7])]);
    let s = gw.fault_stats().tx;
    assert_eq!(
        (s.seen, s.dropped, s.duplicated, s.delayed, s.corrupted),
        (4, 1, 1, 1, 1)
    );
}
