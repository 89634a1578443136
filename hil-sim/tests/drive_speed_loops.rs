//! The emulated drives' speed loops (`[[simulation.emulation]] speed_loop`) and the drive
//! emulated from the vendor-like EDS (`config/vendor-drive.eds`): read-only objects, fixed
//! TPDO mapping, its units, homing from an unreferenced power-on (docs/hil-sim.md).

mod sim_support;

use canopen::Duration;
use hilgate_config::{DriveEmulation, SpeedLoop};
use sim_support::*;

/// Encoder increments per motor revolution of the default configuration.
const REV: f64 = (1u32 << 20) as f64;

fn emulation(chain: u8) -> DriveEmulation {
    DriveEmulation {
        chain,
        speed_loop: SpeedLoop::Eq14,
        speed_pi_kp: hilgate_config::DEFAULT_SPEED_PI_KP,
        speed_pi_ki_per_s: hilgate_config::DEFAULT_SPEED_PI_KI_PER_S,
        eds: None,
        power_on_position_increments: 0,
        homing_time_ms: hilgate_config::DEFAULT_HOMING_TIME_MS,
        homing_error: false,
    }
}

/// Drive 1's mean speed (increments/s) from 0.8 s to 1 s of a CSV target of `target` inc/s
/// (the mean over the disturbance d(t) of eq. 16), the other drives holding still.
fn settled_speed(config: &hilgate_config::Config, target: i32) -> f64 {
    let mut m = commissioned(config);
    let mut rpdos = rpdos_for(config, 0x0F, 0, 0);
    rpdos[0] = csv_rpdo(1, 0x0F, target);
    let mut sum = 0.0;
    for k in 0..500 {
        m.cycle(&rpdos);
        if k >= 400 {
            let w = m
                .sim
                .drive_by_node(node(1))
                .unwrap()
                .actuals()
                .velocity_rad_s;
            sum += w / core::f64::consts::TAU * REV;
        }
    }
    sum / 100.0
}

#[test]
fn the_eq14_loop_settles_a_csv_target_of_100000_at_about_108000() {
    let config = config_with(&[]);
    let v = settled_speed(&config, 100_000);
    // Type 0 (paper eq. 14): the steady state is the loop's DC gain times the target
    // (measured 107 931).
    assert!(
        (v - 108_000.0).abs() < 1_000.0,
        "eq. 14 steady speed {v} inc/s"
    );
}

#[test]
fn the_pi_loop_reaches_the_csv_target_in_steady_state() {
    let mut config = config_with(&[]);
    let mut e = emulation(1);
    e.speed_loop = SpeedLoop::Pi;
    config.simulation.emulation.push(e);
    let v = settled_speed(&config, 100_000);
    // Measured 100 117 with the default gains.
    assert!((v - 100_000.0).abs() < 500.0, "PI steady speed {v} inc/s");
}

fn vendor_config() -> hilgate_config::Config {
    let mut config = config_with(&[]);
    for chain in 1..=4 {
        let mut e = emulation(chain);
        e.eds = Some(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/vendor-drive.eds").into());
        e.power_on_position_increments = 70_000;
        config.simulation.emulation.push(e);
    }
    config
}

/// The motor encoder's own count of drive `n` (131 072 per motor revolution, three motor
/// revolutions per screw revolution of the plant: the 3:1 gear 0x6091), without any offset.
fn encoder(m: &Master, n: u8) -> i32 {
    let theta = m.sim.drive_by_node(node(n)).unwrap().actuals().position_rad;
    (theta * (131_072.0 * 3.0) / core::f64::consts::TAU).floor() as i32
}

#[test]
fn the_vendor_drive_refuses_writes_to_its_read_only_objects() {
    let config = vendor_config();
    let mut m = Master::new(&config);
    m.boot();
    // Its identity and units come from its EDS.
    assert_eq!(m.read_u32(1, 0x1018, 1), 0x0000_0E7A);
    assert_eq!(m.read_u32(1, 0x6076, 0), 2000);
    assert_eq!(m.read_u32(1, 0x608F, 1), 131_072);
    assert_eq!(m.read_u32(1, 0x60A9, 0), 0xFFB4_4700);
    assert_eq!(
        (m.read_u32(1, 0x6091, 1), m.read_u32(1, 0x6091, 2)),
        (3, 1),
        "a 3:1 gear"
    );
    assert_eq!(
        (m.read_u32(1, 0x6092, 1), m.read_u32(1, 0x6092, 2)),
        (3 * 131_072, 1),
        "feed in motor increments per screw revolution"
    );
    assert_eq!(
        m.sim.drive_by_node(node(1)).unwrap().gear_ratio(),
        Some(3.0)
    );
    let e = m.sdo_write(1, 0x6091, 1, &1u32.to_le_bytes()).unwrap_err();
    assert_eq!(abort(e), 0x0601_0002, "the gear is read-only");
    let e = m
        .sdo_write(1, 0x6076, 0, &2400u32.to_le_bytes())
        .unwrap_err();
    assert_eq!(abort(e), 0x0601_0002, "0x6076 is read-only");
    let e = m.sdo_write(1, 0x1A00, 0, &[0]).unwrap_err();
    assert_eq!(abort(e), 0x0601_0002, "the TPDO1 mapping is fixed");
    assert_eq!(m.read_u32(1, 0x1A00, 1), 0x6041_0010);
    assert_eq!(m.read_u32(1, 0x1A00, 2), 0x6064_0020);
    // Unreferenced at power-on: away from home by the emulation's offset.
    assert_eq!(m.read_i32(1, 0x6064, 0), 70_000 + encoder(&m, 1));
}

#[test]
fn the_vendor_drive_homes_in_mode_6_to_its_home_offset() {
    let config = vendor_config();
    let mut m = Master::new(&config);
    m.boot();
    m.sdo_write(1, 0x6098, 0, &35i8.to_le_bytes()).unwrap();
    m.sdo_write(1, 0x6060, 0, &6i8.to_le_bytes()).unwrap();
    for cw in [0x06u16, 0x07, 0x0F] {
        m.sdo_write(1, 0x6040, 0, &cw.to_le_bytes()).unwrap();
    }
    assert_eq!(m.read_u16(1, 0x6041, 0) & 0x3400, 0, "not homed yet");
    m.sdo_write(1, 0x6040, 0, &0x1Fu16.to_le_bytes()).unwrap();
    m.advance(Duration::from_millis(60));
    let sw = m.read_u16(1, 0x6041, 0);
    assert_eq!(sw & 0x3400, 0x1400, "attained and reached: 0x{sw:04X}");
    assert_eq!(
        m.read_i32(1, 0x6064, 0),
        encoder(&m, 1),
        "position actual counts from the home offset (0) at the home pose"
    );
    assert!(m.sim.drive_by_node(node(1)).unwrap().homed());
}

#[test]
fn a_vendor_drive_without_home_switch_reports_a_homing_error() {
    let mut config = vendor_config();
    config.simulation.emulation[0].homing_error = true;
    let mut m = Master::new(&config);
    m.boot();
    m.sdo_write(1, 0x6060, 0, &6i8.to_le_bytes()).unwrap();
    for cw in [0x06u16, 0x07, 0x0F, 0x1F] {
        m.sdo_write(1, 0x6040, 0, &cw.to_le_bytes()).unwrap();
    }
    m.advance(Duration::from_millis(60));
    let sw = m.read_u16(1, 0x6041, 0);
    assert_eq!(sw & 0x3000, 0x2000, "homing error: 0x{sw:04X}");
    assert_eq!(
        m.read_i32(1, 0x6064, 0),
        70_000 + encoder(&m, 1),
        "still unreferenced"
    );
}
