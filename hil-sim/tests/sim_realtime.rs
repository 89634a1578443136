//! `Simulator::run_realtime` in a thread of its own on a paced in-memory bus.

mod sim_support;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use canbus::{Bus, MemoryBus, MonotonicClock};
use canopen::{CanId, Duration, Frame};
use hil_sim::sim::Simulator;
use sim_support::*;

#[test]
fn runs_on_a_paced_memory_bus_until_stopped() {
    let config = config_with(&[("boot_delay_ms = 200", "boot_delay_ms = 20")]);
    let clock = MonotonicClock::new();
    let hub = MemoryBus::realtime(clock);
    let mut master = hub.endpoint();
    let stop = Arc::new(AtomicBool::new(false));
    let mut sim = Simulator::new(&config, clock.now()).unwrap();
    let sim_end = hub.endpoint_with(sim.filters(), false);
    let thread_stop = stop.clone();
    let handle = std::thread::spawn(move || {
        let report = sim.run_realtime(sim_end, &thread_stop).unwrap();
        (report, sim.syncs())
    });

    // The five boot-ups, within a generous wall-clock bound.
    let mut boot_ups = Vec::new();
    let deadline = clock.now() + Duration::from_secs(10);
    while boot_ups.len() < 5 && clock.now() < deadline {
        if let Some(r) = master.recv(Some(Duration::from_millis(100))).unwrap()
            && r.frame.data() == [0x00]
        {
            boot_ups.push(r.frame.id());
        }
    }
    assert_eq!(boot_ups.len(), 5, "{boot_ups:?}");

    // An SDO upload of 0x1000 from drive 3.
    let answer = sdo_device_type(&mut master, clock);
    assert_eq!(&answer.data()[4..8], &0x0002_0192u32.to_le_bytes());

    // Three SYNCs advance simulated time by three cycles; the SDO answer after them shows
    // they were handled (frames are handled in order).
    for _ in 0..3 {
        master
            .send(&Frame::from_array(CanId::std(0x080), []))
            .unwrap();
    }
    sdo_device_type(&mut master, clock);
    stop.store(true, Ordering::Relaxed);
    let (report, syncs) = handle.join().unwrap();
    assert_eq!(syncs, 3);
    assert_eq!(report.sim.syncs, 3);
    assert!(report.sim.tx >= 6, "{report:?}");
}

fn sdo_device_type(master: &mut canbus::MemoryEndpoint, clock: MonotonicClock) -> Frame {
    master
        .send(&Frame::from_array(
            CanId::std(0x603),
            [0x40, 0x00, 0x10, 0, 0, 0, 0, 0],
        ))
        .unwrap();
    let deadline = clock.now() + Duration::from_secs(10);
    while clock.now() < deadline {
        if let Some(r) = master.recv(Some(Duration::from_millis(100))).unwrap()
            && r.frame.id() == CanId::std(0x583)
        {
            return r.frame;
        }
    }
    panic!("no SDO answer within 10 s");
}
