//! Heartbeat producer timing (0x1017) and the master-heartbeat consumer (0x1016) with the
//! drive's abort connection option (0x6007).

mod sim_support;

use canopen::cia402::State;
use canopen::nmt::{Command, NmtState};
use canopen::{CanId, Duration, Frame, Instant};
use sim_support::*;

fn master_heartbeat() -> Frame {
    Frame::from_array(CanId::std(0x77F), [0x05])
}

#[test]
fn heartbeat_producer_follows_0x1017() {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    m.boot();
    let mark = m.mark();
    m.advance(Duration::from_millis(500));
    assert!(
        m.frames_with_id(mark, 0x701).is_empty(),
        "0x1017 = 0: no heartbeat"
    );

    m.sdo_write(1, 0x1017, 0, &50u16.to_le_bytes()).unwrap();
    let written = m.now;
    let mark = m.mark();
    m.advance(Duration::from_millis(1000));
    let beats = m.frames_with_id(mark, 0x701);
    assert_eq!(beats.len(), 20, "every 50 ms for 1 s: {beats:?}");
    for (i, (t, f)) in beats.iter().enumerate() {
        assert_eq!(*t - written, Duration::from_millis(50 * (i as u64 + 1)));
        assert_eq!(f.data(), [0x7F], "pre-operational");
    }
    m.nmt(Command::Start, 1);
    let mark = m.mark();
    m.advance(Duration::from_millis(100));
    let beats = m.frames_with_id(mark, 0x701);
    assert!(!beats.is_empty() && beats.iter().all(|(_, f)| f.data() == [0x05]));
    m.nmt(Command::Stop, 1);
    let mark = m.mark();
    m.advance(Duration::from_millis(100));
    let beats = m.frames_with_id(mark, 0x701);
    assert!(!beats.is_empty() && beats.iter().all(|(_, f)| f.data() == [0x04]));
    // Other nodes keep their own 0x1017.
    assert!(
        m.frames_with_id(0, 0x702)
            .iter()
            .all(|(_, f)| f.data() == [0x00])
    );
}

#[test]
fn reset_communication_restores_0x1017_and_boots_again() {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    m.boot();
    m.sdo_write(3, 0x1017, 0, &20u16.to_le_bytes()).unwrap();
    m.nmt(Command::ResetCommunication, 3);
    let reset = m.now;
    let mark = m.mark();
    m.advance(Duration::from_millis(400));
    let frames = m.frames_with_id(mark, 0x703);
    assert_eq!(frames.len(), 1, "only the boot-up: {frames:?}");
    assert_eq!(frames[0].1.data(), [0x00]);
    assert_eq!(frames[0].0 - reset, Duration::from_millis(200));
    assert_eq!(m.read_u16(3, 0x1017, 0), 0);
}

/// Drive 1 enabled in CSV, consuming the master's heartbeat with 100 ms, 0x6007 = `option`;
/// the master's heartbeat runs for 300 ms, then stops. Returns the master and when the
/// last heartbeat was sent.
fn lose_master(option: i16) -> (Master, Instant) {
    let config = config_with(&[]);
    let mut m = commissioned(&config);
    m.sdo_write(1, 0x6007, 0, &option.to_le_bytes()).unwrap();
    m.sdo_write(1, 0x1016, 1, &0x007F_0064u32.to_le_bytes())
        .unwrap();
    let rpdos = rpdos_for(&config, 0x0F, 10_000, 0);
    let mut last = m.now;
    for k in 0..150 {
        if k % 25 == 0 {
            m.send(master_heartbeat());
            last = m.now;
        }
        m.cycle(&rpdos);
    }
    assert_eq!(m.state(1), State::OperationEnabled);
    (m, last)
}

fn emcys(m: &Master, mark: usize, node: u16) -> Vec<(Instant, u16)> {
    m.frames_with_id(mark, 0x080 + node)
        .into_iter()
        .map(|(t, f)| (t, u16::from_le_bytes([f.data()[0], f.data()[1]])))
        .collect()
}

#[test]
fn lost_master_heartbeat_faults_the_drive() {
    let (mut m, last) = lose_master(1);
    let config = config_with(&[]);
    let rpdos = rpdos_for(&config, 0x0F, 10_000, 0);
    let mark = m.mark();
    for _ in 0..100 {
        m.cycle(&rpdos);
    }
    let e = emcys(&m, mark, 1);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(e[0].1, 0x8130);
    let after = e[0].0 - last;
    assert!(
        after >= Duration::from_millis(100) && after <= Duration::from_millis(102),
        "EMCY {after} after the last heartbeat"
    );
    assert_eq!(m.state(1), State::Fault);
    assert_eq!(m.read_u16(1, 0x603F, 0), 0x8130);
    assert_ne!(
        m.sdo_read(1, 0x1001, 0).unwrap()[0] & 0x10,
        0,
        "communication error bit"
    );
    assert_eq!(
        m.state(2),
        State::OperationEnabled,
        "drive 2 does not monitor"
    );
    // CiA 301 error behaviour (0x1029:01 = 0): the communication error sends the drive to
    // pre-operational, and its heartbeat says so (SDO still served there); drive 2 stays
    // operational.
    assert_eq!(
        m.sim.drive_by_node(node(1)).unwrap().nmt_state(),
        NmtState::PreOperational
    );
    assert_eq!(
        m.sim.drive_by_node(node(2)).unwrap().nmt_state(),
        NmtState::Operational
    );
    m.sdo_write(1, 0x1017, 0, &50u16.to_le_bytes()).unwrap();
    let mark = m.mark();
    m.advance(Duration::from_millis(200));
    let beats = m.frames_with_id(mark, 0x701);
    assert!(
        !beats.is_empty() && beats.iter().all(|(_, f)| f.data() == [0x7F]),
        "{beats:?}"
    );
    // The master comes back, starts the node again, resets the fault.
    m.send(master_heartbeat());
    m.nmt(Command::Start, 1);
    m.cycle(&[csv_rpdo(1, 0x00, 0)]);
    m.cycle(&[csv_rpdo(1, 0x80, 0)]);
    assert_eq!(m.state(1), State::SwitchOnDisabled);
    assert_eq!(m.read_u16(1, 0x603F, 0), 0);
}

#[test]
fn lost_master_heartbeat_with_quick_stop_option() {
    let (mut m, _) = lose_master(3);
    let config = config_with(&[]);
    let rpdos = rpdos_for(&config, 0x0F, 10_000, 0);
    let mut states = Vec::new();
    for _ in 0..200 {
        m.cycle(&rpdos);
        states.push(m.state(1));
    }
    assert!(states.contains(&State::QuickStopActive), "{states:?}");
    assert_eq!(*states.last().unwrap(), State::SwitchOnDisabled);
    // The quick stop ran its ramp in pre-operational (SYNC goes on there, PDOs do not).
    assert_eq!(
        m.sim.drive_by_node(node(1)).unwrap().nmt_state(),
        NmtState::PreOperational
    );
}

#[test]
fn lost_master_heartbeat_ignored_with_option_0() {
    let (mut m, _) = lose_master(0);
    let config = config_with(&[]);
    let rpdos = rpdos_for(&config, 0x0F, 10_000, 0);
    let mark = m.mark();
    for _ in 0..100 {
        m.cycle(&rpdos);
    }
    assert_eq!(emcys(&m, mark, 1).first().map(|e| e.1), Some(0x8130));
    // 0x6007 = 0 leaves the CiA 402 state alone; the CiA 301 error behaviour still applies.
    assert_eq!(m.state(1), State::OperationEnabled);
    assert_eq!(
        m.sim.drive_by_node(node(1)).unwrap().nmt_state(),
        NmtState::PreOperational
    );
}

#[test]
fn monitoring_starts_with_the_first_heartbeat() {
    let config = config_with(&[]);
    let mut m = commissioned(&config);
    m.sdo_write(1, 0x1016, 1, &0x007F_0064u32.to_le_bytes())
        .unwrap();
    let rpdos = rpdos_for(&config, 0x0F, 0, 0);
    let mark = m.mark();
    for _ in 0..200 {
        m.cycle(&rpdos);
    }
    assert!(
        emcys(&m, mark, 1).is_empty(),
        "no heartbeat yet: nothing to lose"
    );
    assert_eq!(m.state(1), State::OperationEnabled);
}
