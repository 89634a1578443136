//! The real-time loop's timing measures (issue 11, item 2): a paced run of the gateway on the
//! real-time loop against the in-process simulator over the real-time in-memory bus, with one
//! injected stall (the bus's send call of one SYNC blocks for [`STALL`]). The stall must show
//! up where it happened: as the compute wake-up latency of that cycle (the compute deadline,
//! 3/4 of a period after the SYNC was due, passes while the loop is stuck), as a deadline
//! overrun with skipped SYNC periods, and in the run's percentiles. Nothing else is timed: a
//! loaded machine adds latency but cannot take this one away.

use std::sync::atomic::AtomicBool;

use canbus::{Bus, BusError, BusEvent, BusStats, MemoryBus, MonotonicClock, Received};
use canopen::{CanId, Duration, Frame, Instant};
use hilgate::gateway::{GatewayEvent, Pacing};
use hilgate::harness::realtime::{self, RtCounters, RtEvent};
use hilgate::run::timing::{RtCounterValues, TimingBuilder};

/// How long the send call of SYNC number [`STALL_AT`] blocks.
const STALL: std::time::Duration = std::time::Duration::from_millis(25);
const STALL_AT: u64 = 100;
/// The cycle: long enough for a debug build of the simulator to answer each SYNC in time.
const CYCLE_US: u32 = 10_000;

/// A bus whose send call of the `STALL_AT`-th SYNC blocks for `STALL` after sending it.
struct Stalling<B> {
    inner: B,
    syncs: u64,
}

impl<B: Bus> Bus for Stalling<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let r = self.inner.send(frame);
        if frame.id() == CanId::std(0x080) {
            self.syncs += 1;
            if self.syncs == STALL_AT {
                std::thread::sleep(STALL);
            }
        }
        r
    }
    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        self.inner.recv(timeout)
    }
    fn poll_event(&mut self) -> Option<BusEvent> {
        self.inner.poll_event()
    }
    fn now(&self) -> Instant {
        self.inner.now()
    }
    fn stats(&self) -> BusStats {
        self.inner.stats()
    }
}

#[test]
fn an_injected_late_wake_up_appears_in_the_cycle_timing() {
    let mut plan = testkit::lockstep::in_process_plan(testkit::lockstep::config(), "circle", 0.0);
    plan.pacing = Pacing::RealTime;
    plan.config.canopen.cycle_us = CYCLE_US;
    plan.duration_s = Some(0.5);
    let mut gw = hilgate::run::gateway(&plan).expect("gateway");
    let clock = MonotonicClock::new();
    let hub = MemoryBus::realtime(clock);
    let mut bus = Stalling {
        inner: hub.endpoint(),
        syncs: 0,
    };
    let sim = testkit::lockstep::PacedSim::start(&plan.config, hub.endpoint());
    let (mut tx, mut rx) = rtrb::RingBuffer::<RtEvent>::new(1 << 16);
    let counters = RtCounters::default();
    let stop = AtomicBool::new(false);
    let result = realtime::run(&mut gw, &mut bus, clock, &stop, &mut tx, &counters);
    sim.stop();
    result.expect("the loop ends with the gateway");
    assert!(
        bus.syncs > STALL_AT,
        "the run reached the stall: {} SYNCs, outcome {:?}",
        bus.syncs,
        gw.outcome()
    );

    let mut timing = TimingBuilder::default();
    let mut stalled = None;
    while let Ok(ev) = rx.pop() {
        if let (GatewayEvent::Cycle(c), Some(t)) = (&ev.event, ev.timing) {
            timing.add(&t);
            if c.sync == STALL_AT {
                stalled = Some(t);
            }
        }
    }
    let t = stalled.expect("the stalled cycle has the loop's timing");
    let stall_ns = STALL.as_nanos() as i64;
    // The compute deadline is 3/4 of a period after the SYNC was due: the stall after the
    // SYNC's send call makes that wake-up at least 25 - 7.5 ms late.
    let late = t.compute_wake_ns.expect("compute wake-up measured");
    let three_quarters = i64::from(CYCLE_US) * 750;
    assert!(
        late >= stall_ns - three_quarters,
        "compute wake-up {late} ns"
    );
    assert!(
        t.overrun,
        "the stalled cycle's RPDOs went out after the next SYNC was due"
    );
    let sync_to_last = t.sync_to_last_rpdo_ns.expect("SYNC to last RPDO measured");
    assert!(sync_to_last >= stall_ns as u64, "{sync_to_last} ns");

    let skipped = gw.stats().skipped_syncs;
    // SYNC k+1 (due 10 ms after SYNC k) goes out late, at the end of the stall; the grid
    // point at 20 ms has passed by then and is skipped.
    assert!(
        skipped >= 1,
        "a 25 ms stall skips a 10 ms SYNC period: {skipped}"
    );
    let summary = timing.summary(&RtCounterValues::from(&counters), skipped);
    let wake = summary.wake_latency_us.clone().expect("wake-ups measured");
    assert!(wake.max >= late as f64 / 1e3, "{wake:?}");
    assert!(summary.worst_wake_us >= late as f64 / 1e3, "{summary:?}");
    assert!(summary.overruns >= 1);
    assert!(
        wake.samples > 2 * STALL_AT,
        "every cycle's SYNC and compute wake-ups are measured: {}",
        wake.samples
    );
}
