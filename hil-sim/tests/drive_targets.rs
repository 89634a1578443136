//! When targets take effect, late targets, and the modes beyond CSV/CST (CSP, PV, halt,
//! quick stop).

mod sim_support;

use canopen::cia402::State;
use canopen::nmt::Command;
use canopen::{CanId, Duration};
use hil_sim::drive::DriveCommand;
use sim_support::*;

/// Encoder increments per motor revolution of the default configuration (checked below).
const REV: i32 = 1 << 20;

fn velocity_command(m: &Master, n: u8) -> f64 {
    match m.sim.drive_by_node(node(n)).unwrap().command() {
        DriveCommand::Velocity { rad_s } => rad_s,
        other => panic!("drive {n}: {other:?}"),
    }
}

#[test]
fn a_target_after_a_sync_takes_effect_at_the_next_sync() {
    let config = config_with(&[]);
    let mut m = commissioned(&config);
    let rpdos = rpdos_for(&config, 0x0F, 0, 0);
    m.cycle(&rpdos);
    assert_eq!(velocity_command(&m, 1), 0.0);
    // Just after the SYNC: a new target for drive 1.
    m.send(csv_rpdo(1, 0x0F, REV));
    m.advance(Duration::from_micros(1500));
    assert_eq!(velocity_command(&m, 1), 0.0, "latched, not applied");
    assert_eq!(
        m.read_i32(1, 0x60FF, 0),
        0,
        "not in the dictionary before the SYNC"
    );
    m.advance(Duration::from_micros(500));
    m.sync();
    let w = velocity_command(&m, 1);
    assert!(
        (w - core::f64::consts::TAU).abs() < 1e-9,
        "1 rev/s from this SYNC on: {w}"
    );
}

#[test]
fn late_targets_are_counted() {
    let config = config_with(&[]);
    let mut m = commissioned(&config);
    assert_eq!(m.sim.late_targets(), [0; 4]);
    let all = rpdos_for(&config, 0x0F, 0, 0);
    // Drive 1's RPDO is missing on 5 SYNCs, drive 4's on 2.
    for k in 0..20 {
        let rpdos: Vec<_> = all
            .iter()
            .filter(|f| {
                let n = f.id().raw() - 0x200;
                let skip = (n == 1 && k % 4 == 0) || (n == 4 && k < 2);
                !skip
            })
            .copied()
            .collect();
        m.cycle(&rpdos);
    }
    assert_eq!(m.sim.late_targets(), [5, 0, 0, 2]);
    // A drive that is not enabled does not count.
    m.cycle(&[csv_rpdo(2, 0x06, 0)]);
    m.cycle(&[]);
    assert_eq!(m.sim.late_targets(), [7, 0, 2, 4]);
    assert_eq!(m.state(2), State::ReadyToSwitchOn);
}

#[test]
fn csp_follows_a_position_ramp() {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    m.boot();
    // RPDO3 of the EDS: controlword + target position.
    m.sdo_write(1, 0x1402, 1, &0x0000_0401u32.to_le_bytes())
        .unwrap();
    m.sdo_write(1, 0x6060, 0, &[8]).unwrap();
    m.nmt(Command::Start, 1);
    let start = m.read_i32(1, 0x6064, 0);
    let rpdo = |cw: u16, p: i32| {
        let mut d = [0u8; 6];
        d[..2].copy_from_slice(&cw.to_le_bytes());
        d[2..].copy_from_slice(&p.to_le_bytes());
        canopen::Frame::new(CanId::std(0x401), &d).unwrap()
    };
    for cw in [0x06, 0x07, 0x0F] {
        m.cycle(&[rpdo(cw, start)]);
    }
    assert_eq!(m.state(1), State::OperationEnabled);
    // 0.5 rev/s ramp for 0.4 s.
    let step = REV / 2 / 500;
    let mut target = start;
    for _ in 0..200 {
        target += step;
        m.cycle(&[rpdo(0x0F, target)]);
    }
    let actual = m.read_i32(1, 0x6064, 0);
    let error = f64::from(target - actual) / f64::from(REV);
    // Measured: 0.00056 rev behind on the 0.2 rev ramp. Bound: 2x, rounded up.
    assert!(error.abs() < 0.0012, "following error {error} rev");
    assert_eq!(m.state(1), State::OperationEnabled);
    // A jump of one revolution: following error fault.
    for _ in 0..10 {
        m.cycle(&[rpdo(0x0F, target + REV)]);
    }
    assert_eq!(m.state(1), State::Fault);
    assert_eq!(m.read_u16(1, 0x603F, 0), 0x8611);
}

#[test]
fn profile_velocity_ramps_and_halt_stops() {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    m.boot();
    m.configure_pdos(&config);
    m.sdo_write(1, 0x6060, 0, &[3]).unwrap();
    m.nmt(Command::Start, 1);
    for cw in [0x06, 0x07, 0x0F] {
        m.cycle(&[csv_rpdo(1, cw, 0)]);
    }
    let target = REV; // 1 rev/s = 2 pi rad/s; ramp 500 rad/s^2: 1 rad/s per cycle
    let mut refs = Vec::new();
    for _ in 0..10 {
        m.cycle(&[csv_rpdo(1, 0x0F, target)]);
        refs.push(velocity_command(&m, 1));
    }
    assert!((refs[0] - 1.0).abs() < 1e-9, "{refs:?}");
    assert!(refs.windows(2).all(|w| w[1] >= w[0]));
    assert!(
        (refs[9] - core::f64::consts::TAU).abs() < 1e-9,
        "reached: {refs:?}"
    );
    // Halt (bit 8): ramps back to zero.
    for _ in 0..10 {
        m.cycle(&[csv_rpdo(1, 0x010F, target)]);
    }
    assert_eq!(velocity_command(&m, 1), 0.0);
    let sw = m.read_u16(1, 0x6041, 0);
    assert_eq!(sw & 0x1000, 0, "not following while halted");
}

#[test]
fn quick_stop_ramps_down_then_switch_on_disabled() {
    let config = config_with(&[]);
    let mut m = commissioned(&config);
    for _ in 0..200 {
        m.cycle(&rpdos_for(&config, 0x0F, REV, 0));
    }
    // Quick stop on every drive (a drive alone would be dragged along by the others).
    let stop = rpdos_for(&config, 0x02, REV, 0);
    m.cycle(&stop);
    assert_eq!(m.state(1), State::QuickStopActive);
    assert_eq!(
        m.sim.drive(1).unwrap().command(),
        DriveCommand::QuickStop,
        "the plant's quick-stop ramp"
    );
    let mut k = 0;
    while m.state(1) == State::QuickStopActive && k < 1000 {
        m.cycle(&stop);
        k += 1;
    }
    assert_eq!(
        m.state(1),
        State::SwitchOnDisabled,
        "0x605A = 2: then switch on disabled"
    );
    assert!(
        k < 500,
        "stopped by the ramp, not the 5 s fallback: {k} cycles"
    );
    let frames = m.cycle(&[csv_rpdo(1, 0x00, 0)]);
    let (v, _) = tpdo2(frames.iter().find(|f| f.id() == CanId::std(0x281)).unwrap());
    assert_eq!(v, 0);
}
