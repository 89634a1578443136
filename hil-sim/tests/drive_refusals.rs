//! A virtual drive refuses what a real drive refuses, through a real `SdoClient` over frames.

mod sim_support;

use canopen::cia402::State;
use canopen::nmt::Command;
use canopen::{CanId, Duration};
use sim_support::*;

fn booted() -> Master {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    m.boot();
    m
}

#[test]
fn mapping_write_while_the_pdo_is_valid_is_refused() {
    let mut m = booted();
    // TPDO1 exists by default (0x1800:01 bit 31 clear): its mapping is locked.
    let e = m.sdo_write(1, 0x1A00, 0, &[0]).unwrap_err();
    assert_eq!(abort(e), 0x0800_0022, "{e}");
    let e = m
        .sdo_write(1, 0x1A00, 1, &0x6041_0010u32.to_le_bytes())
        .unwrap_err();
    assert_eq!(abort(e), 0x0800_0022);
    // The standard order works: destroy, count 0, entries, count, create.
    m.sdo_write(1, 0x1800, 1, &(0x8000_0181u32).to_le_bytes())
        .unwrap();
    m.sdo_write(1, 0x1A00, 0, &[0]).unwrap();
    m.sdo_write(1, 0x1A00, 1, &0x6041_0010u32.to_le_bytes())
        .unwrap();
    m.sdo_write(1, 0x1A00, 0, &[1]).unwrap();
    // An entry written while the count is not 0 is refused.
    let e = m
        .sdo_write(1, 0x1A00, 2, &0x6064_0020u32.to_le_bytes())
        .unwrap_err();
    assert_eq!(abort(e), 0x0800_0022);
    m.sdo_write(1, 0x1800, 1, &(0x0000_0181u32).to_le_bytes())
        .unwrap();
}

#[test]
fn enabling_an_empty_pdo_is_refused() {
    let mut m = booted();
    m.sdo_write(2, 0x1800, 1, &(0x8000_0182u32).to_le_bytes())
        .unwrap();
    m.sdo_write(2, 0x1A00, 0, &[0]).unwrap();
    let e = m
        .sdo_write(2, 0x1800, 1, &(0x0000_0182u32).to_le_bytes())
        .unwrap_err();
    assert_eq!(abort(e), 0x0604_0043, "{e}");
    // TPDO4 of the EDS has nothing mapped at all.
    let e = m
        .sdo_write(2, 0x1803, 1, &(0x0000_0482u32).to_le_bytes())
        .unwrap_err();
    assert_eq!(abort(e), 0x0604_0043);
}

#[test]
fn writing_a_read_only_object_is_refused() {
    let mut m = booted();
    for (index, data) in [
        (0x6041u16, vec![0u8, 0]),
        (0x6064, vec![0; 4]),
        (0x1018, vec![0; 4]),
    ] {
        let sub = if index == 0x1018 { 1 } else { 0 };
        let e = m.sdo_write(3, index, sub, &data).unwrap_err();
        assert_eq!(abort(e), 0x0601_0002, "{index:04X}: {e}");
    }
    let e = m.sdo_read(3, 0x6099, 0).unwrap_err();
    assert_eq!(abort(e), 0x0602_0000, "no object");
    let e = m.sdo_write(3, 0x6040, 0, &[0x0F]).unwrap_err();
    assert_eq!(abort(e), 0x0607_0013, "length too low");
}

#[test]
fn an_unsupported_mode_is_refused() {
    let mut m = booted();
    // 0x6502 = 0x38C: PV, PT, CSP, CSV, CST; profile position (1) is not among them.
    let e = m.sdo_write(1, 0x6060, 0, &[1]).unwrap_err();
    assert_eq!(abort(e), 0x0609_0030, "{e}");
    let e = m.sdo_write(1, 0x6060, 0, &[6]).unwrap_err();
    assert_eq!(abort(e), 0x0609_0030, "homing");
    assert_eq!(
        m.sdo_read(1, 0x6060, 0).unwrap(),
        vec![0],
        "0x6060 unchanged"
    );
    m.sdo_write(1, 0x6060, 0, &[9]).unwrap();
    assert_eq!(
        m.sdo_read(1, 0x6061, 0).unwrap(),
        vec![9],
        "display follows"
    );
    m.sdo_write(1, 0x6060, 0, &[10]).unwrap();
    assert_eq!(m.sdo_read(1, 0x6061, 0).unwrap(), vec![10]);
    let e = m.sdo_write(1, 0x605A, 0, &9i16.to_le_bytes()).unwrap_err();
    assert_eq!(abort(e), 0x0609_0031, "quick stop option above 8");
}

#[test]
fn an_illegal_transition_leaves_the_drive_in_its_state() {
    let mut m = booted();
    assert_eq!(m.state(1), State::SwitchOnDisabled);
    // Enable operation straight from switch on disabled: no transition.
    m.sdo_write(1, 0x6040, 0, &0x000Fu16.to_le_bytes()).unwrap();
    assert_eq!(m.state(1), State::SwitchOnDisabled);
    assert_eq!(m.read_u16(1, 0x6041, 0) & 0x4F, 0x40, "switch on disabled");
    // Switch on from switch on disabled: no transition either.
    m.sdo_write(1, 0x6040, 0, &0x0007u16.to_le_bytes()).unwrap();
    assert_eq!(m.state(1), State::SwitchOnDisabled);
    assert!(m.sim.drive(1).unwrap().refusals() >= 2);
    // The legal path works.
    for cw in [0x06u16, 0x07, 0x0F] {
        m.sdo_write(1, 0x6040, 0, &cw.to_le_bytes()).unwrap();
    }
    assert_eq!(m.state(1), State::OperationEnabled);
    assert_eq!(m.read_u16(1, 0x6041, 0) & 0x6F, 0x27);
}

#[test]
fn a_target_velocity_without_enable_has_no_effect() {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    m.boot();
    m.configure_pdos(&config);
    m.sdo_write(1, 0x6060, 0, &[9]).unwrap();
    m.nmt(Command::Start, 0);
    let before = m.read_i32(1, 0x6064, 0);
    // Ready to switch on, not enabled, with a large target velocity on RPDO1.
    for _ in 0..100 {
        m.cycle(&[csv_rpdo(1, 0x06, 2_000_000)]);
    }
    assert_eq!(m.state(1), State::ReadyToSwitchOn);
    let frames = m.cycle(&[csv_rpdo(1, 0x06, 2_000_000)]);
    let (v, _) = tpdo2(frames.iter().find(|f| f.id() == CanId::std(0x281)).unwrap());
    assert_eq!(v, 0, "velocity actual stays 0 (brake holds)");
    assert_eq!(m.read_i32(1, 0x6064, 0), before, "position unchanged");
    // Also by SDO in switch on disabled.
    m.sdo_write(2, 0x60FF, 0, &1_000_000i32.to_le_bytes())
        .unwrap();
    let p2 = m.read_i32(2, 0x6064, 0);
    for _ in 0..50 {
        m.advance(Duration::from_millis(2));
        m.sync();
    }
    assert_eq!(m.read_i32(2, 0x6064, 0), p2);
}

#[test]
fn communication_objects_follow_cia301() {
    let mut m = booted();
    // 0x1019 may change only while 0x1006 is 0.
    m.sdo_write(1, 0x1006, 0, &2000u32.to_le_bytes()).unwrap();
    let e = m.sdo_write(1, 0x1019, 0, &[10]).unwrap_err();
    assert_eq!(abort(e), 0x0800_0022);
    m.sdo_write(1, 0x1006, 0, &0u32.to_le_bytes()).unwrap();
    m.sdo_write(1, 0x1019, 0, &[10]).unwrap();
    let e = m.sdo_write(1, 0x1019, 0, &[1]).unwrap_err();
    assert_eq!(abort(e), 0x0609_0030, "overflow 1 is invalid");
    // Two consumer entries for the same producer.
    m.sdo_write(1, 0x1016, 1, &0x007F_012Cu32.to_le_bytes())
        .unwrap();
    let e = m
        .sdo_write(1, 0x1016, 2, &0x007F_0064u32.to_le_bytes())
        .unwrap_err();
    assert_eq!(abort(e), 0x0604_0043);
    // This device does not produce SYNC.
    let e = m
        .sdo_write(1, 0x1005, 0, &0x4000_0080u32.to_le_bytes())
        .unwrap_err();
    assert_eq!(abort(e), 0x0609_0030);
    // The error history may only be cleared.
    let e = m.sdo_write(1, 0x1003, 0, &[3]).unwrap_err();
    assert_eq!(abort(e), 0x0609_0030);
    m.sdo_write(1, 0x1003, 0, &[0]).unwrap();
}

#[test]
fn sdo_is_not_served_while_stopped() {
    let mut m = booted();
    m.nmt(Command::Stop, 4);
    let e = m.sdo_read(4, 0x1000, 0).unwrap_err();
    assert_eq!(abort(e), 0x0504_0000, "no answer: timeout");
    m.nmt(Command::EnterPreOperational, 4);
    assert_eq!(m.read_u32(4, 0x1000, 0), 0x0002_0192);
}
