//! SYNC producer and consumer (CiA 301, 7.2.5; 0x1005, 0x1006, 0x1007, 0x1019).

use canopen::frame::{CanId, Frame};
use canopen::sync::{
    DEFAULT_COB_ID, SyncConfigError, SyncConsumer, SyncConsumerConfig, SyncConsumerEvent,
    SyncProducer, SyncProducerEvent,
};
use canopen::wire::sync::ParseError;
use canopen::{Duration, Instant};
use proptest::prelude::*;

fn us(v: u64) -> Instant {
    Instant::from_micros(v)
}

fn sync(counter: Option<u8>) -> Frame {
    match counter {
        None => Frame::from_array(DEFAULT_COB_ID, []),
        Some(c) => Frame::from_array(DEFAULT_COB_ID, [c]),
    }
}

fn events(c: &mut SyncConsumer) -> Vec<SyncConsumerEvent> {
    std::iter::from_fn(|| c.poll_event()).collect()
}

/// Run the producer from 0 to `until` us, stepping to each deadline; the frames with times.
fn produce(p: &mut SyncProducer, until: u64) -> Vec<(u64, String)> {
    let mut out = Vec::new();
    while let Some(t) = p.poll_timeout() {
        if t.as_micros() > until {
            break;
        }
        p.handle_timeout(t);
        while let Some(f) = p.poll_transmit() {
            out.push((t.as_micros(), f.to_string()));
        }
    }
    out
}

#[test]
fn producer_without_counter_keeps_the_period() {
    let mut p = SyncProducer::new(DEFAULT_COB_ID, Duration::from_micros(2_000), 0).unwrap();
    assert_eq!(p.poll_timeout(), None);
    p.start(us(500));
    let sent = produce(&mut p, 6_500);
    assert_eq!(
        sent,
        [
            (500, "080#".to_string()),
            (2_500, "080#".to_string()),
            (4_500, "080#".to_string()),
            (6_500, "080#".to_string())
        ]
    );
    assert_eq!(p.next_counter(), None);
}

#[test]
fn counter_runs_from_one_to_overflow_and_restarts_at_one() {
    let mut p = SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(1), 4).unwrap();
    p.start(Instant::ZERO);
    let sent: Vec<String> = produce(&mut p, 9_000).into_iter().map(|(_, f)| f).collect();
    assert_eq!(
        sent,
        [
            "080#01", "080#02", "080#03", "080#04", "080#01", "080#02", "080#03", "080#04",
            "080#01", "080#02"
        ]
    );
    // Restarting the producer restarts the counter.
    p.start(us(20_000));
    assert_eq!(p.next_counter(), Some(1));
    let mut p = SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(1), 240).unwrap();
    p.start(Instant::ZERO);
    let sent = produce(&mut p, 240_000);
    assert_eq!(sent[239].1, "080#F0");
    assert_eq!(sent[240].1, "080#01");
}

#[test]
fn a_late_producer_reports_the_skipped_cycles() {
    let mut p = SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(2), 0).unwrap();
    p.start(Instant::ZERO);
    p.handle_timeout(Instant::ZERO);
    p.poll_transmit();
    // Deadline at 2 ms; called at 7.5 ms: one SYNC now, 4 and 6 ms were skipped, next at 8.
    p.handle_timeout(us(7_500));
    assert!(p.poll_transmit().is_some());
    assert_eq!(p.poll_transmit(), None);
    assert_eq!(p.poll_event(), Some(SyncProducerEvent::Late { missed: 2 }));
    assert_eq!(p.poll_timeout(), Some(us(8_000)));
}

#[test]
fn invalid_configurations_are_refused() {
    assert_eq!(
        SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(1), 1).unwrap_err(),
        SyncConfigError::CounterOverflow { value: 1 }
    );
    assert_eq!(
        SyncConsumer::new(SyncConsumerConfig {
            overflow: 250,
            ..Default::default()
        })
        .unwrap_err(),
        SyncConfigError::CounterOverflow { value: 250 }
    );
    let mut p = SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(1), 0).unwrap();
    assert_eq!(
        p.set_period(Instant::ZERO, Duration::ZERO),
        Err(SyncConfigError::ZeroPeriod)
    );
}

#[test]
fn consumer_tracks_the_counter_across_the_wrap() {
    let mut c = SyncConsumer::new(SyncConsumerConfig {
        overflow: 3,
        ..Default::default()
    })
    .unwrap();
    for (i, counter) in [2u8, 3, 1, 2, 3, 1].into_iter().enumerate() {
        c.handle_frame(us(i as u64 * 1_000), &sync(Some(counter)));
        assert_eq!(
            events(&mut c),
            [SyncConsumerEvent::Sync {
                counter: Some(counter)
            }]
        );
    }
    // Counter 2 lost: 3 arrives where 2 was expected.
    c.handle_frame(us(7_000), &sync(Some(3)));
    assert_eq!(
        events(&mut c),
        [
            SyncConsumerEvent::CounterMismatch {
                expected: 2,
                received: 3
            },
            SyncConsumerEvent::Sync { counter: Some(3) }
        ]
    );
    c.handle_frame(us(8_000), &sync(Some(1)));
    assert_eq!(
        events(&mut c),
        [SyncConsumerEvent::Sync { counter: Some(1) }]
    );
}

#[test]
fn consumer_reports_unexpected_lengths() {
    let mut c = SyncConsumer::new(SyncConsumerConfig {
        overflow: 3,
        ..Default::default()
    })
    .unwrap();
    c.handle_frame(us(0), &sync(None));
    assert_eq!(
        events(&mut c),
        [
            SyncConsumerEvent::UnexpectedLength {
                expected: 1,
                actual: 0
            },
            SyncConsumerEvent::Sync { counter: None }
        ]
    );
    c.handle_frame(us(1), &Frame::from_array(DEFAULT_COB_ID, [1, 2]));
    assert_eq!(
        events(&mut c),
        [SyncConsumerEvent::UnexpectedLength {
            expected: 1,
            actual: 2
        }]
    );
    c.handle_frame(us(2), &sync(Some(0)));
    assert_eq!(
        events(&mut c),
        [SyncConsumerEvent::Invalid {
            error: ParseError::CounterOutOfRange { counter: 0 }
        }]
    );
    // A counter above the configured overflow is no valid counter either.
    c.handle_frame(us(3), &sync(Some(7)));
    assert_eq!(
        events(&mut c),
        [
            SyncConsumerEvent::Invalid {
                error: ParseError::CounterOutOfRange { counter: 7 }
            },
            SyncConsumerEvent::Sync { counter: Some(7) }
        ]
    );
    // Other COB-IDs are not SYNC.
    c.handle_frame(us(4), &Frame::from_array(CanId::Standard(0x081), [1]));
    assert!(events(&mut c).is_empty());
}

#[test]
fn missed_sync_is_detected_against_period_and_half_period_tolerance() {
    let cfg = SyncConsumerConfig {
        period: Some(Duration::from_micros(2_000)),
        ..Default::default()
    };
    let mut c = SyncConsumer::new(cfg).unwrap();
    assert_eq!(c.poll_timeout(), None);
    c.handle_frame(us(0), &sync(None));
    events(&mut c);
    assert_eq!(c.poll_timeout(), Some(us(3_000)));
    c.handle_timeout(us(2_999));
    assert!(events(&mut c).is_empty());
    c.handle_timeout(us(3_000));
    assert_eq!(
        events(&mut c),
        [SyncConsumerEvent::Missed { consecutive: 1 }]
    );
    assert_eq!(c.poll_timeout(), Some(us(5_000)));
    c.handle_timeout(us(5_000));
    assert_eq!(
        events(&mut c),
        [SyncConsumerEvent::Missed { consecutive: 2 }]
    );
    c.handle_frame(us(5_500), &sync(None));
    assert_eq!(events(&mut c), [SyncConsumerEvent::Sync { counter: None }]);
    assert_eq!(c.poll_timeout(), Some(us(8_500)));
}

#[test]
fn the_window_sets_tolerance_and_closes() {
    let cfg = SyncConsumerConfig {
        period: Some(Duration::from_micros(2_000)),
        window: Some(Duration::from_micros(400)),
        ..Default::default()
    };
    let mut c = SyncConsumer::new(cfg).unwrap();
    assert!(!c.in_window(us(0)));
    c.handle_frame(us(1_000), &sync(None));
    events(&mut c);
    assert!(c.in_window(us(1_399)));
    assert!(!c.in_window(us(1_400)));
    assert_eq!(c.poll_timeout(), Some(us(1_400)));
    c.handle_timeout(us(1_400));
    assert_eq!(events(&mut c), [SyncConsumerEvent::WindowClosed]);
    // Missed deadline: period + window.
    assert_eq!(c.poll_timeout(), Some(us(3_400)));
    c.handle_timeout(us(3_400));
    assert_eq!(
        events(&mut c),
        [SyncConsumerEvent::Missed { consecutive: 1 }]
    );
}

#[test]
fn producer_feeds_consumer_without_complaints() {
    let mut p = SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(2), 5).unwrap();
    let mut c = SyncConsumer::new(SyncConsumerConfig {
        period: Some(Duration::from_millis(2)),
        window: Some(Duration::from_micros(800)),
        overflow: 5,
        ..Default::default()
    })
    .unwrap();
    p.start(Instant::ZERO);
    let mut syncs = 0;
    for t in (0..100_000).step_by(100) {
        let now = us(t);
        p.handle_timeout(now);
        while let Some(f) = p.poll_transmit() {
            c.handle_frame(now, &f);
        }
        c.handle_timeout(now);
        while let Some(e) = c.poll_event() {
            match e {
                SyncConsumerEvent::Sync { .. } => syncs += 1,
                SyncConsumerEvent::WindowClosed => {}
                other => panic!("unexpected {other:?} at {now}"),
            }
        }
    }
    assert_eq!(syncs, 50);
}

proptest! {
    #[test]
    fn no_frame_sequence_panics(
        overflow in prop_oneof![Just(0u8), 2u8..=240],
        period in 1u64..10_000,
        input in prop::collection::vec((0x7Eu16..0x83, prop::collection::vec(any::<u8>(), 0..=8), 0u64..20_000, any::<bool>()), 0..64)
    ) {
        let mut c = SyncConsumer::new(SyncConsumerConfig {
            period: Some(Duration::from_micros(period)),
            window: Some(Duration::from_micros(period / 3)),
            overflow,
            ..Default::default()
        }).unwrap();
        let mut p = SyncProducer::new(DEFAULT_COB_ID, Duration::from_micros(period), overflow).unwrap();
        let mut now = Instant::ZERO;
        p.start(now);
        for (id, data, dt, remote) in input {
            now += Duration::from_micros(dt);
            let f = if remote {
                Frame::remote(CanId::Standard(id), data.len() as u8)
            } else {
                Frame::new(CanId::Standard(id), &data).unwrap()
            };
            c.handle_frame(now, &f);
            c.handle_timeout(now);
            p.handle_timeout(now);
            while let Some(f) = p.poll_transmit() {
                c.handle_frame(now, &f);
            }
            while c.poll_event().is_some() {}
            while p.poll_event().is_some() {}
            if let Some(t) = c.poll_timeout() {
                prop_assert!(t > now);
            }
            prop_assert!(p.poll_timeout().unwrap() > now);
        }
    }
}
