//! The real-time loop allocates nothing once the cycle runs, its fault and warning paths
//! included: the counting allocator of `testkit` around `harness::realtime::run_traced` from
//! the run phase to the end, over a fault bus that injects an error-passive state, a flood of
//! protocol errors, ENOBUFS on sends, foreign frames (extended, remote, a foreign node's EMCY)
//! and finally a bus-off, which ends the run.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use canbus::event::{CAN_ERR_CNT, CAN_ERR_CRTL, CAN_ERR_PROT};
use canbus::{
    Bus, BusEventKind, ErrorFrame, FaultBus, FaultConfig, FaultSpec, MemoryBus, MonotonicClock,
};
use canopen::{CanId, Duration, Frame};
use hilgate::gateway::{BusLoss, GatewayFault, Outcome, Pacing, Phase};
use hilgate::harness::realtime::{self, RtCounters, TraceItem, TraceProducer};
use testkit::alloc::{Counting, allocations_in, installed};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_real_time_loop_allocates_nothing_through_warnings_refused_frames_and_a_bus_off() {
    assert!(installed(), "the counting allocator counts");
    let mut config = testkit::lockstep::config();
    config.safety.max_missed_tpdo_cycles = 50;
    let mut plan = testkit::lockstep::in_process_plan(config.clone(), "circle", 0.0);
    plan.pacing = Pacing::RealTime;
    let mut gw = hilgate::run::gateway(&plan).expect("gateway");
    let clock = MonotonicClock::new();
    let hub = MemoryBus::realtime(clock);
    let sim = testkit::lockstep::PacedSim::start(&config, hub.endpoint());
    let mut bus = FaultBus::new(hub.endpoint(), FaultConfig::new(11));
    let (mut events, mut events_rx) = rtrb::RingBuffer::new(1 << 15);
    let (mut trace, mut trace_rx) = TraceProducer::new(1 << 18);
    let counters = RtCounters::default();
    let stop = AtomicBool::new(false);

    // Start-up (it may allocate: SDO plans, enable bookkeeping) until the cycle runs.
    let limit = bus.now() + Duration::from_secs(20);
    while gw.phase() != Phase::Run {
        assert!(bus.now() < limit, "no run phase: {:?}", gw.phase());
        while let Some(f) = gw.poll_transmit() {
            bus.send(&f).expect("send");
        }
        while let Some(event) = gw.poll_event() {
            let _ = events.push(realtime::RtEvent {
                event,
                timing: None,
            });
        }
        let now = bus.now();
        match gw.poll_timeout() {
            Some(t) if t <= now => gw.handle_timeout(now),
            t => {
                let wait = t.map(|t| t.saturating_duration_since(now));
                if let Some(r) = bus.recv(wait).expect("recv") {
                    gw.handle_frame(r.at, &r.frame);
                }
            }
        }
    }

    // The faults, from now on.
    let t0 = bus.now();
    let ms = |n: u64| t0 + Duration::from_millis(n);
    {
        let cfg = bus.config_mut();
        cfg.tx_queue_full = FaultSpec::with_probability(0.02);
        let passive = ErrorFrame::new(CAN_ERR_CRTL | CAN_ERR_CNT, [0, 0x30, 0, 0, 0, 0, 130, 4]);
        cfg.error_frames.push((ms(200), passive));
        let prot = ErrorFrame::new(CAN_ERR_PROT, [0, 0, 0x08, 0x19, 0, 0, 0, 0]);
        for k in 0..50 {
            cfg.error_frames.push((ms(300 + k * 4), prot));
        }
        cfg.bus_off.push(canbus::fault::Window {
            start: ms(900),
            duration: Duration::from_secs(5),
        });
    }
    // Foreign traffic from another node on the bus.
    let foreign_bus = hub.endpoint();
    let foreign_stop = Arc::new(AtomicBool::new(false));
    let fs = Arc::clone(&foreign_stop);
    let foreign = std::thread::spawn(move || {
        let mut b = foreign_bus;
        let frames = [
            Frame::new(CanId::Extended(0x18FF_0042), &[1, 2, 3]).unwrap(),
            Frame::remote(CanId::std(0x181), 8),
            Frame::new(CanId::std(0x0AA), &[0x10, 0x82, 0x11, 0, 0, 0, 0, 0]).unwrap(),
            Frame::new(CanId::std(0x1AA), &[9; 8]).unwrap(),
        ];
        let mut k = 0;
        while !fs.load(Ordering::Relaxed) {
            let _ = b.send(&frames[k % frames.len()]);
            k += 1;
            std::thread::sleep(std::time::Duration::from_millis(7));
        }
    });

    let mut result = None;
    let n = allocations_in(|| {
        result = Some(realtime::run_traced(
            &mut gw,
            &mut bus,
            clock,
            &stop,
            &mut events,
            &counters,
            &mut trace,
        ));
    });
    foreign_stop.store(true, Ordering::Relaxed);
    let _ = foreign.join();
    sim.stop();
    result
        .expect("ran")
        .expect("the loop ends with the gateway");
    assert_eq!(n, 0, "the real-time loop allocated {n} times");

    // Every injected fault was on the path measured.
    match gw.outcome() {
        Some(Outcome::Faulted(GatewayFault::BusLost { loss, .. })) => {
            assert_eq!(*loss, BusLoss::BusOff)
        }
        other => panic!("{other:?}"),
    }
    let stats = gw.stats();
    assert!(stats.foreign_frames > 10, "{stats:?}");
    assert!(stats.bus_errors >= 1, "{stats:?}");
    assert!(counters.tx_not_sent.load(Ordering::Relaxed) > 0);
    let mut kinds = Vec::new();
    let mut not_sent = 0;
    while let Ok(item) = trace_rx.pop() {
        match item {
            TraceItem::Call {
                call: runlog::Call::Bus(b),
                at,
            } => kinds.push(realtime::bus_event_of(at, &b).2.kind),
            TraceItem::Frame(f) if f.not_sent.is_some() => not_sent += 1,
            _ => {}
        }
    }
    assert!(not_sent > 0);
    assert!(kinds.contains(&BusEventKind::State(canbus::BusState::ErrorPassive)));
    assert!(
        kinds
            .iter()
            .any(|k| matches!(k, BusEventKind::BusError { .. }))
    );
    let mut warnings = 0;
    while let Ok(ev) = events_rx.pop() {
        warnings += usize::from(matches!(
            ev.event,
            hilgate::gateway::GatewayEvent::Warning { .. }
        ));
    }
    assert!(warnings >= 3, "{warnings}");
}
