//! The whole start-up of the network against the simulator, over frames: boot-up, PDO
//! configuration by SDO, NMT start, enable in CSV (chains 1-3) and CST (chain 4), SYNC
//! cycles, TPDOs with moving actual values.

mod sim_support;

use canopen::cia402::State;
use canopen::nmt::NmtState;
use canopen::{CanId, Duration};
use sim_support::*;

/// Encoder increments per motor revolution of the default configuration (checked below).
const REV: i32 = 1 << 20;

#[test]
fn boot_up_frames_come_after_the_boot_delay() {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    let start = m.now;
    m.advance(Duration::from_millis(199));
    assert!(
        m.log.is_empty(),
        "nothing before the 200 ms boot delay: {:?}",
        m.log
    );
    m.advance(Duration::from_millis(2));
    let boot_ups: Vec<_> = m
        .log
        .iter()
        .filter(|(_, f)| f.data() == [0x00])
        .map(|(t, f)| (*t - start, f.id()))
        .collect();
    let ids: Vec<CanId> = boot_ups.iter().map(|(_, id)| *id).collect();
    for n in [1u16, 2, 3, 4, 10] {
        assert!(
            ids.contains(&CanId::std(0x700 + n)),
            "boot-up of node {n}: {ids:?}"
        );
    }
    assert!(
        boot_ups
            .iter()
            .all(|(d, _)| *d == Duration::from_millis(200))
    );
    for d in m.sim.drives() {
        assert_eq!(d.nmt_state(), NmtState::PreOperational);
        assert_eq!(d.state(), State::SwitchOnDisabled);
    }
}

#[test]
fn identity_comes_from_the_configuration() {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    m.boot();
    for n in [1u8, 2, 3, 4] {
        assert_eq!(m.read_u32(n, 0x1018, 1), 0x0000_0A1C);
        assert_eq!(m.read_u32(n, 0x1018, 2), 0x0004_0201);
        assert_eq!(m.read_u32(n, 0x2000, 0), REV as u32, "encoder resolution");
        assert_eq!(
            m.read_u32(n, 0x6076, 0),
            config.motor_of(n).rated_torque_mnm,
            "rated torque"
        );
    }
    assert_eq!(m.read_u32(10, 0x1018, 2), 0x0005_0001);
    assert_eq!(
        m.read_u16(10, 0x2003, 0),
        10,
        "camera period from rate_hz = 100"
    );
}

#[test]
fn full_commissioning_moves_the_motors() {
    let config = config_with(&[]);
    let mut m = commissioned(&config);
    for n in [1u8, 2, 3, 4] {
        assert_eq!(m.state(n), State::OperationEnabled, "drive {n}");
        assert_eq!(
            m.sim.drive_by_node(node(n)).unwrap().nmt_state(),
            NmtState::Operational
        );
    }
    // 1 rev/s = REV inc/s on the CSV drives, 10 % rated torque on the CST drive.
    let velocity = REV;
    let rpdos = rpdos_for(&config, 0x0F, velocity, 100);
    let mut positions = Vec::new();
    for _ in 0..300 {
        let frames = m.cycle(&rpdos);
        let t1: Vec<_> = frames
            .iter()
            .filter(|f| f.id() == CanId::std(0x181))
            .map(tpdo1)
            .collect();
        assert_eq!(t1.len(), 1, "one TPDO1 of node 1 per SYNC: {frames:?}");
        let (sw, pos) = t1[0];
        assert_eq!(sw & 0x6F, 0x27, "operation enabled: 0x{sw:04X}");
        assert_ne!(sw & 0x1000, 0, "bit 12: follows the command value");
        positions.push(pos);
        for n in [1u16, 2, 3, 4] {
            assert!(
                frames.iter().any(|f| f.id() == CanId::std(0x280 + n)),
                "TPDO2 of node {n}"
            );
        }
    }
    // The speed loop of eq. 14 brings the motor up to 1 rev/s (time constant about
    // 0.1 s with the paper's inertia): position actual rises, ever faster.
    assert!(
        positions.windows(2).skip(10).all(|w| w[1] > w[0]),
        "position rises"
    );
    let moved = i64::from(positions[299]) - i64::from(positions[0]);
    assert!(
        moved > i64::from(REV / 4),
        "moved {moved} increments in 0.6 s, expected more than 1/4 rev"
    );
    let frames = m.cycle(&rpdos);
    let (v, _) = tpdo2(frames.iter().find(|f| f.id() == CanId::std(0x281)).unwrap());
    // The plant's speed loop, not the CANopen layer, decides how well it tracks: only
    // check that velocity actual reports a motor turning at about the target speed.
    assert!(
        (f64::from(v) - f64::from(REV)).abs() < f64::from(REV) * 0.5,
        "velocity actual {v} inc/s"
    );
    let (_, t) = tpdo2(frames.iter().find(|f| f.id() == CanId::std(0x284)).unwrap());
    assert!(
        (t - 100).abs() <= 30,
        "torque actual {t} per mille follows the CST target"
    );
    assert_eq!(m.sim.late_targets(), [0; 4], "every SYNC had its RPDOs");
    assert!(m.sim.plant_error().is_none());
}
