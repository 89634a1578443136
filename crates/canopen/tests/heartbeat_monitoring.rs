//! Heartbeat producer (0x1017) and consumer (0x1016) after CiA 301, 7.2.8.3.2.2, and the
//! boot timeout for a node that never speaks.

use canopen::frame::{CanId, Frame};
use canopen::heartbeat::{
    HeartbeatConfigError, HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer, MonitorStatus,
};
use canopen::nmt::NmtState;
use canopen::wire::heartbeat::HeartbeatState;
use canopen::{Duration, Instant, NodeId};
use proptest::prelude::*;

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

fn ms(v: u64) -> Instant {
    Instant::from_millis(v)
}

fn hb(id: u8, state: u8) -> Frame {
    Frame::from_array(CanId::Standard(0x700 + u16::from(id)), [state])
}

fn events<const N: usize>(c: &mut HeartbeatConsumer<N>) -> Vec<HeartbeatEvent> {
    std::iter::from_fn(|| c.poll_event()).collect()
}

#[test]
fn producer_sends_boot_up_first_then_every_period() {
    let mut p = HeartbeatProducer::new(node(3), Duration::from_millis(100));
    assert_eq!(p.poll_timeout(), None);
    p.boot(ms(0));
    assert_eq!(p.poll_transmit().unwrap().to_string(), "703#00");
    assert_eq!(p.poll_transmit(), None);
    let mut sent = Vec::new();
    for t in [50, 100, 150, 200, 250, 300] {
        p.handle_timeout(ms(t));
        if t == 150 {
            p.set_state(NmtState::Operational);
        }
        while let Some(f) = p.poll_transmit() {
            sent.push((t, f.to_string()));
        }
    }
    assert_eq!(
        sent,
        [
            (100, "703#7F".to_string()),
            (200, "703#05".to_string()),
            (300, "703#05".to_string())
        ]
    );
}

#[test]
fn a_late_producer_sends_one_heartbeat_and_restarts_the_schedule() {
    let mut p = HeartbeatProducer::new(node(3), Duration::from_millis(100));
    p.boot(ms(0));
    p.poll_transmit();
    p.handle_timeout(ms(450));
    assert!(p.poll_transmit().is_some());
    assert_eq!(p.poll_transmit(), None);
    assert_eq!(p.poll_timeout(), Some(ms(550)));
}

#[test]
fn boot_up_is_sent_even_without_heartbeat() {
    let mut p = HeartbeatProducer::new(node(1), Duration::ZERO);
    p.boot(ms(0));
    assert_eq!(p.poll_transmit().unwrap().to_string(), "701#00");
    assert_eq!(p.poll_timeout(), None);
}

#[test]
fn monitoring_starts_with_the_first_heartbeat() {
    let mut c = HeartbeatConsumer::<4>::new();
    c.monitor(node(2), Duration::from_millis(150)).unwrap();
    assert_eq!(c.poll_timeout(), None);
    c.handle_timeout(ms(10_000));
    assert!(events(&mut c).is_empty());
    assert_eq!(c.status(node(2)), Some(MonitorStatus::Waiting));
    c.handle_frame(ms(10_000), &hb(2, 0x7F));
    assert_eq!(
        events(&mut c),
        [HeartbeatEvent::Started {
            node: node(2),
            state: HeartbeatState::PreOperational
        }]
    );
    assert_eq!(c.poll_timeout(), Some(ms(10_150)));
}

#[test]
fn timeout_is_detected_within_the_consumer_time_once_then_resumes() {
    let mut c = HeartbeatConsumer::<4>::new();
    c.monitor(node(2), Duration::from_millis(150)).unwrap();
    c.handle_frame(ms(0), &hb(2, 0x05));
    c.handle_frame(ms(100), &hb(2, 0x05));
    events(&mut c);
    // Deadline = last heartbeat + consumer time, exactly.
    assert_eq!(c.poll_timeout(), Some(ms(250)));
    c.handle_timeout(Instant::from_micros(249_999));
    assert!(events(&mut c).is_empty());
    c.handle_timeout(ms(250));
    assert_eq!(
        events(&mut c),
        [HeartbeatEvent::TimedOut {
            node: node(2),
            timeout: Duration::from_millis(150),
            last_state: HeartbeatState::Operational,
        }]
    );
    assert_eq!(c.status(node(2)), Some(MonitorStatus::Lost));
    // Reported once.
    c.handle_timeout(ms(1_000));
    assert!(events(&mut c).is_empty());
    assert_eq!(c.poll_timeout(), None);
    c.handle_frame(ms(1_200), &hb(2, 0x7F));
    assert_eq!(
        events(&mut c),
        [HeartbeatEvent::Resumed {
            node: node(2),
            state: HeartbeatState::PreOperational
        }]
    );
    assert_eq!(c.status(node(2)), Some(MonitorStatus::Alive));
    assert_eq!(c.poll_timeout(), Some(ms(1_350)));
}

#[test]
fn boot_timeout_names_the_silent_node() {
    let mut c = HeartbeatConsumer::<4>::new();
    c.monitor(node(2), Duration::from_millis(150)).unwrap();
    c.monitor(node(4), Duration::from_millis(150)).unwrap();
    c.expect_boot(ms(0), node(2), Duration::from_secs(2))
        .unwrap();
    c.expect_boot(ms(0), node(4), Duration::from_secs(2))
        .unwrap();
    assert_eq!(
        c.expect_boot(ms(0), node(9), Duration::from_secs(2)),
        Err(HeartbeatConfigError::NotMonitored { node: node(9) })
    );
    // Node 4 boots; node 2 never says anything.
    c.handle_frame(ms(800), &hb(4, 0x00));
    assert_eq!(c.poll_timeout(), Some(ms(2_000)));
    c.handle_timeout(ms(1_999));
    assert!(events(&mut c).is_empty());
    c.handle_timeout(ms(2_000));
    assert_eq!(
        events(&mut c),
        [HeartbeatEvent::BootTimeout {
            node: node(2),
            waited: Duration::from_secs(2)
        }]
    );
    c.handle_timeout(ms(5_000));
    assert!(events(&mut c).is_empty());
}

#[test]
fn a_boot_up_suspends_monitoring_until_the_next_heartbeat() {
    let mut c = HeartbeatConsumer::<2>::new();
    c.monitor(node(2), Duration::from_millis(150)).unwrap();
    c.handle_frame(ms(0), &hb(2, 0x05));
    events(&mut c);
    c.handle_frame(ms(50), &hb(2, 0x00));
    assert_eq!(c.status(node(2)), Some(MonitorStatus::Waiting));
    assert_eq!(c.last_state(node(2)), Some(HeartbeatState::BootUp));
    c.handle_timeout(ms(1_000));
    assert!(events(&mut c).is_empty());
    c.handle_frame(ms(1_100), &hb(2, 0x7F));
    assert_eq!(
        events(&mut c),
        [HeartbeatEvent::Started {
            node: node(2),
            state: HeartbeatState::PreOperational
        }]
    );
}

#[test]
fn configuration_follows_0x1016() {
    let mut c = HeartbeatConsumer::<2>::new();
    c.monitor_entry(0x0002_0096).unwrap();
    c.monitor_entry(0x0000_0096).unwrap(); // unused entry
    c.monitor(node(3), Duration::from_millis(10)).unwrap();
    assert_eq!(
        c.monitor(node(4), Duration::from_millis(10)),
        Err(HeartbeatConfigError::Full { capacity: 2 })
    );
    let raw: Vec<u32> = c.entries().map(|e| e.raw()).collect();
    assert_eq!(raw, [0x0002_0096, 0x0003_000A]);
    c.monitor(node(3), Duration::ZERO).unwrap();
    assert_eq!(c.status(node(3)), None);
    // Heartbeats of unmonitored nodes are ignored.
    c.handle_frame(ms(0), &hb(3, 0x05));
    assert!(events(&mut c).is_empty());
}

#[test]
fn producer_and_consumer_over_a_lossy_link() {
    let mut p = HeartbeatProducer::new(node(6), Duration::from_millis(100));
    let mut c = HeartbeatConsumer::<1>::new();
    c.monitor(node(6), Duration::from_millis(250)).unwrap();
    p.boot(ms(0));
    let mut seen = Vec::new();
    for t in (0..=2_000).step_by(10) {
        let now = ms(t);
        p.handle_timeout(now);
        while let Some(f) = p.poll_transmit() {
            // The link drops everything between 500 ms and 1 s.
            if !(500..1_000).contains(&t) {
                c.handle_frame(now, &f);
            }
        }
        c.handle_timeout(now);
        while let Some(e) = c.poll_event() {
            seen.push((t, e));
        }
    }
    let t = |e: &HeartbeatEvent| match e {
        HeartbeatEvent::Started { .. } => "started",
        HeartbeatEvent::TimedOut { .. } => "timeout",
        HeartbeatEvent::Resumed { .. } => "resumed",
        HeartbeatEvent::BootTimeout { .. } => "boot",
    };
    let summary: Vec<(u64, &str)> = seen.iter().map(|(at, e)| (*at, t(e))).collect();
    // Last heartbeat before the gap at 400 ms: timeout at 650 ms; back at 1000 ms.
    assert_eq!(
        summary,
        [(100, "started"), (650, "timeout"), (1_000, "resumed")]
    );
}

proptest! {
    #[test]
    fn no_frame_sequence_panics(
        input in prop::collection::vec((0u16..0x800, prop::collection::vec(any::<u8>(), 0..=8), 0u64..400_000), 0..64)
    ) {
        let mut c = HeartbeatConsumer::<3>::new();
        for id in [1, 2, 3] {
            c.monitor(node(id), Duration::from_millis(100 * u64::from(id))).unwrap();
            c.expect_boot(Instant::ZERO, node(id), Duration::from_millis(500)).unwrap();
        }
        let mut now = Instant::ZERO;
        for (id, data, dt) in input {
            now += Duration::from_micros(dt);
            c.handle_frame(now, &Frame::new(CanId::Standard(id), &data).unwrap());
            c.handle_timeout(now);
            while c.poll_event().is_some() {}
            if let Some(t) = c.poll_timeout() {
                prop_assert!(t > now);
            }
        }
    }
}
