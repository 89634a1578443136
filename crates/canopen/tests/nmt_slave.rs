//! The NMT slave against the CiA 301 NMT state graph (7.3.2.2) and the boot-up protocol.

use canopen::frame::{CanId, Frame};
use canopen::nmt::{BootError, Command, NmtRepr, NmtSlave, NmtSlaveEvent, NmtState, Target};
use canopen::{Duration, Instant, NodeId};
use proptest::prelude::*;

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

fn nmt(command: u8, target: u8) -> Frame {
    Frame::from_array(CanId::Standard(0x000), [command, target])
}

fn events(slave: &mut NmtSlave) -> Vec<NmtSlaveEvent> {
    std::iter::from_fn(|| slave.poll_event()).collect()
}

fn frames(slave: &mut NmtSlave) -> Vec<String> {
    std::iter::from_fn(|| slave.poll_transmit())
        .map(|f| f.to_string())
        .collect()
}

/// A booted slave (node 5, heartbeat 100 ms) moved to `state`, outputs drained.
fn slave_in(state: NmtState) -> NmtSlave {
    let mut s = NmtSlave::new(node(5), Duration::from_millis(100));
    s.boot(Instant::ZERO).unwrap();
    match state {
        NmtState::Initialising => s.apply(Command::ResetCommunication),
        NmtState::PreOperational => {}
        NmtState::Operational => s.apply(Command::Start),
        NmtState::Stopped => s.apply(Command::Stop),
    }
    events(&mut s);
    frames(&mut s);
    assert_eq!(s.state(), state);
    s
}

#[test]
fn boot_sends_boot_up_first_then_enters_pre_operational() {
    let mut s = NmtSlave::new(node(5), Duration::from_millis(100));
    assert_eq!(s.state(), NmtState::Initialising);
    assert_eq!(s.poll_transmit(), None);
    assert_eq!(s.poll_timeout(), None);
    s.boot(Instant::from_millis(3)).unwrap();
    assert_eq!(frames(&mut s), ["705#00"]);
    assert_eq!(s.state(), NmtState::PreOperational);
    assert_eq!(
        events(&mut s),
        [NmtSlaveEvent::StateChanged {
            from: NmtState::Initialising,
            to: NmtState::PreOperational
        }]
    );
    assert_eq!(s.poll_timeout(), Some(Instant::from_millis(103)));
    s.handle_timeout(Instant::from_millis(103));
    assert_eq!(frames(&mut s), ["705#7F"]);
    assert_eq!(
        s.boot(Instant::from_millis(104)),
        Err(BootError::NotInitialising {
            state: NmtState::PreOperational
        })
    );
}

#[test]
fn every_command_from_every_state() {
    use NmtState::*;
    // (from, command, resulting state, reset event)
    let table = [
        (PreOperational, 0x01, Operational, None),
        (PreOperational, 0x02, Stopped, None),
        (PreOperational, 0x80, PreOperational, None),
        (
            PreOperational,
            0x81,
            Initialising,
            Some(NmtSlaveEvent::ResetNode),
        ),
        (
            PreOperational,
            0x82,
            Initialising,
            Some(NmtSlaveEvent::ResetCommunication),
        ),
        (Operational, 0x01, Operational, None),
        (Operational, 0x02, Stopped, None),
        (Operational, 0x80, PreOperational, None),
        (
            Operational,
            0x81,
            Initialising,
            Some(NmtSlaveEvent::ResetNode),
        ),
        (
            Operational,
            0x82,
            Initialising,
            Some(NmtSlaveEvent::ResetCommunication),
        ),
        (Stopped, 0x01, Operational, None),
        (Stopped, 0x02, Stopped, None),
        (Stopped, 0x80, PreOperational, None),
        (Stopped, 0x81, Initialising, Some(NmtSlaveEvent::ResetNode)),
        (
            Stopped,
            0x82,
            Initialising,
            Some(NmtSlaveEvent::ResetCommunication),
        ),
    ];
    for (from, cs, to, reset) in table {
        for target in [5u8, 0] {
            let mut s = slave_in(from);
            s.handle_frame(Instant::from_millis(1), &nmt(cs, target));
            assert_eq!(s.state(), to, "{from} + {cs:#04X} to {target}");
            let mut expected = Vec::new();
            if from != to {
                expected.push(NmtSlaveEvent::StateChanged { from, to });
            }
            expected.extend(reset);
            assert_eq!(events(&mut s), expected, "{from} + {cs:#04X}");
        }
    }
}

#[test]
fn commands_for_other_nodes_and_unknown_commands_are_ignored() {
    let mut s = slave_in(NmtState::PreOperational);
    s.handle_frame(Instant::ZERO, &nmt(0x01, 6));
    s.handle_frame(Instant::ZERO, &nmt(0x42, 5));
    s.handle_frame(Instant::ZERO, &nmt(0x01, 0x85));
    s.handle_frame(
        Instant::ZERO,
        &Frame::from_array(CanId::Standard(0x000), [0x01]),
    );
    s.handle_frame(
        Instant::ZERO,
        &Frame::from_array(CanId::Standard(0x001), [0x01, 5]),
    );
    assert_eq!(s.state(), NmtState::PreOperational);
    assert!(events(&mut s).is_empty());
}

#[test]
fn commands_are_ignored_while_initialising() {
    let mut s = NmtSlave::new(node(5), Duration::from_millis(100));
    for cs in [0x01, 0x02, 0x80, 0x81, 0x82] {
        s.handle_frame(Instant::ZERO, &nmt(cs, 5));
    }
    assert_eq!(s.state(), NmtState::Initialising);
    assert!(events(&mut s).is_empty());
    assert!(frames(&mut s).is_empty());
}

#[test]
fn reset_stops_the_heartbeat_until_the_application_boots_again() {
    let mut s = slave_in(NmtState::Operational);
    s.handle_frame(Instant::from_millis(50), &nmt(0x81, 0));
    assert_eq!(
        events(&mut s),
        [
            NmtSlaveEvent::StateChanged {
                from: NmtState::Operational,
                to: NmtState::Initialising
            },
            NmtSlaveEvent::ResetNode,
        ]
    );
    assert_eq!(s.poll_timeout(), None);
    s.handle_timeout(Instant::from_millis(500));
    assert!(frames(&mut s).is_empty());
    s.boot(Instant::from_millis(600)).unwrap();
    assert_eq!(frames(&mut s), ["705#00"]);
    s.handle_timeout(Instant::from_millis(700));
    assert_eq!(frames(&mut s), ["705#7F"]);
}

#[test]
fn heartbeats_report_the_current_state() {
    let mut s = slave_in(NmtState::PreOperational);
    let t = |ms| Instant::from_millis(ms);
    s.handle_frame(
        t(10),
        &NmtRepr {
            command: Command::Start,
            target: Target::All,
        }
        .emit(),
    );
    s.handle_timeout(t(100));
    assert_eq!(frames(&mut s), ["705#05"]);
    s.handle_frame(t(110), &nmt(0x02, 5));
    s.handle_timeout(t(200));
    assert_eq!(frames(&mut s), ["705#04"]);
    // 0x1017 := 0 stops the heartbeat; a new period restarts it from the write.
    s.set_heartbeat_period(t(210), Duration::ZERO);
    assert_eq!(s.poll_timeout(), None);
    s.set_heartbeat_period(t(220), Duration::from_millis(50));
    assert_eq!(s.poll_timeout(), Some(t(270)));
}

proptest! {
    #[test]
    fn no_frame_sequence_panics(
        input in prop::collection::vec((0u16..0x800, prop::collection::vec(any::<u8>(), 0..=8), 0u64..300_000), 0..64)
    ) {
        let mut s = NmtSlave::new(node(5), Duration::from_millis(100));
        let mut now = Instant::ZERO;
        s.boot(now).unwrap();
        for (id, data, dt) in input {
            now += Duration::from_micros(dt);
            s.handle_frame(now, &Frame::new(CanId::Standard(id), &data).unwrap());
            if s.state() == NmtState::Initialising && dt % 2 == 0 {
                s.boot(now).unwrap();
            }
            s.handle_timeout(now);
            while s.poll_transmit().is_some() {}
            while s.poll_event().is_some() {}
            if let Some(t) = s.poll_timeout() {
                prop_assert!(t > now);
            }
        }
    }
}
