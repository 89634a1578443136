//! The NMT master: command frames (CiA 301, 7.2.8.3.1) and state tracking from heartbeats
//! and boot-ups (7.2.8.3.2).

use canopen::frame::{CanId, Frame};
use canopen::nmt::{
    Command, NmtCommandError, NmtMaster, NmtMasterError, NmtMasterEvent, NmtSlave, NmtState, Target,
};
use canopen::{Duration, Instant, NodeId};
use proptest::prelude::*;

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

fn hb(id: u8, state: u8) -> Frame {
    Frame::from_array(CanId::Standard(0x700 + u16::from(id)), [state])
}

fn events<const N: usize>(m: &mut NmtMaster<N>) -> Vec<NmtMasterEvent> {
    std::iter::from_fn(|| m.poll_event()).collect()
}

#[test]
fn every_command_has_its_golden_frame() {
    let mut m = NmtMaster::<4>::new();
    m.start(Target::Node(node(1))).unwrap();
    m.stop(Target::Node(node(2))).unwrap();
    m.enter_pre_operational(Target::All).unwrap();
    m.reset_node(Target::Node(node(127))).unwrap();
    m.reset_communication(Target::All).unwrap();
    m.command(Command::Unknown(0x42), Target::Node(node(3)))
        .unwrap();
    let sent: Vec<String> = std::iter::from_fn(|| m.poll_transmit())
        .map(|f| f.to_string())
        .collect();
    assert_eq!(
        sent,
        [
            "000#0101", "000#0202", "000#8000", "000#817F", "000#8200", "000#4203"
        ]
    );
}

#[test]
fn the_command_queue_is_bounded() {
    let mut m = NmtMaster::<1>::new();
    for _ in 0..8 {
        m.start(Target::All).unwrap();
    }
    assert_eq!(
        m.start(Target::All),
        Err(NmtCommandError::QueueFull { pending: 8 })
    );
    assert!(m.poll_transmit().is_some());
    assert!(m.start(Target::All).is_ok());
}

#[test]
fn tracks_states_from_heartbeats() {
    let mut m = NmtMaster::<4>::new();
    m.track(node(1)).unwrap();
    let t = Instant::from_millis(5);
    assert_eq!(m.state(node(1)), None);
    m.handle_frame(t, &hb(1, 0x7F));
    m.handle_frame(t, &hb(1, 0x7F));
    m.handle_frame(t, &hb(1, 0x05));
    m.handle_frame(t, &hb(1, 0x04));
    m.handle_frame(t, &hb(1, 0x33));
    assert_eq!(
        events(&mut m),
        [
            NmtMasterEvent::StateChanged {
                node: node(1),
                from: None,
                to: NmtState::PreOperational
            },
            NmtMasterEvent::StateChanged {
                node: node(1),
                from: Some(NmtState::PreOperational),
                to: NmtState::Operational
            },
            NmtMasterEvent::StateChanged {
                node: node(1),
                from: Some(NmtState::Operational),
                to: NmtState::Stopped
            },
            NmtMasterEvent::InvalidState {
                node: node(1),
                raw: 0x33
            },
        ]
    );
    assert_eq!(m.state(node(1)), Some(NmtState::Stopped));
    assert_eq!(m.last_seen(node(1)), Some(t));
}

#[test]
fn boot_up_detection() {
    let mut m = NmtMaster::<4>::new();
    m.track(node(2)).unwrap();
    m.track(node(3)).unwrap();
    let t = Instant::ZERO;
    // First boot.
    m.handle_frame(t, &hb(2, 0x00));
    assert_eq!(
        events(&mut m),
        [NmtMasterEvent::BootUp {
            node: node(2),
            previous: None
        }]
    );
    assert_eq!(m.state(node(2)), Some(NmtState::PreOperational));
    // Operational, then a boot-up nobody asked for: rebooted.
    m.handle_frame(t, &hb(2, 0x05));
    events(&mut m);
    m.handle_frame(t, &hb(2, 0x00));
    assert_eq!(events(&mut m), [NmtMasterEvent::Rebooted { node: node(2) }]);
    // Operational, reset commanded: a plain boot-up.
    m.handle_frame(t, &hb(2, 0x05));
    events(&mut m);
    m.reset_node(Target::All).unwrap();
    assert_eq!(m.state(node(2)), Some(NmtState::Initialising));
    assert_eq!(m.state(node(3)), Some(NmtState::Initialising));
    m.handle_frame(t, &hb(2, 0x00));
    assert_eq!(
        events(&mut m),
        [NmtMasterEvent::BootUp {
            node: node(2),
            previous: Some(NmtState::Initialising)
        }]
    );
    // A restart from stopped is a boot-up with its previous state.
    m.handle_frame(t, &hb(2, 0x04));
    events(&mut m);
    m.handle_frame(t, &hb(2, 0x00));
    assert_eq!(
        events(&mut m),
        [NmtMasterEvent::BootUp {
            node: node(2),
            previous: Some(NmtState::Stopped)
        }]
    );
}

#[test]
fn untracked_nodes_and_other_frames_are_ignored() {
    let mut m = NmtMaster::<1>::new();
    m.track(node(1)).unwrap();
    m.track(node(1)).unwrap();
    assert_eq!(m.track(node(2)), Err(NmtMasterError::Full { capacity: 1 }));
    m.handle_frame(Instant::ZERO, &hb(9, 0x00));
    m.handle_frame(Instant::ZERO, &Frame::remote(CanId::Standard(0x701), 1));
    m.handle_frame(
        Instant::ZERO,
        &Frame::from_array(CanId::Standard(0x701), [5, 5]),
    );
    assert!(events(&mut m).is_empty());
    assert_eq!(m.nodes().collect::<Vec<_>>(), [(node(1), None)]);
}

#[test]
fn master_and_slave_agree() {
    let mut m = NmtMaster::<2>::new();
    let mut s = NmtSlave::new(node(7), Duration::from_millis(10));
    m.track(node(7)).unwrap();
    let mut now = Instant::ZERO;
    s.boot(now).unwrap();
    let pump = |m: &mut NmtMaster<2>, s: &mut NmtSlave, now: Instant| {
        s.handle_timeout(now);
        while let Some(f) = s.poll_transmit() {
            m.handle_frame(now, &f);
        }
        while let Some(f) = m.poll_transmit() {
            s.handle_frame(now, &f);
        }
    };
    pump(&mut m, &mut s, now);
    assert_eq!(m.state(node(7)), Some(NmtState::PreOperational));
    m.start(Target::All).unwrap();
    pump(&mut m, &mut s, now);
    assert_eq!(s.state(), NmtState::Operational);
    now += Duration::from_millis(10);
    pump(&mut m, &mut s, now);
    assert_eq!(m.state(node(7)), Some(NmtState::Operational));
}

proptest! {
    #[test]
    fn no_frame_sequence_panics(
        input in prop::collection::vec((0u16..0x800, prop::collection::vec(any::<u8>(), 0..=8), any::<bool>()), 0..64)
    ) {
        let mut m = NmtMaster::<4>::new();
        for id in [1, 2, 3, 4] {
            m.track(node(id)).unwrap();
        }
        for (i, (id, data, remote)) in input.into_iter().enumerate() {
            let f = if remote {
                Frame::remote(CanId::Standard(id), data.len() as u8)
            } else {
                Frame::new(CanId::Standard(id), &data).unwrap()
            };
            m.handle_frame(Instant::from_millis(i as u64), &f);
            while m.poll_event().is_some() {}
        }
    }
}
