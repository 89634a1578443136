//! Start-up against hil-sim drives emulated from a vendor-like EDS (`config/vendor-drive.eds`:
//! read-only 0x6076, a fixed TPDO1 mapping, 131 072 increments per revolution, velocity in
//! 0.1 rpm, a 3:1 gear (0x6091) with its feed constant (0x6092), homing from an unreferenced
//! power-on), in lockstep over the in-memory bus
//! (docs/canopen.md "Real drives", docs/hil-sim.md "A vendor drive").

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use canopen::Frame;
use canopen::cia402::State;
use hilgate::gateway::{CycleLaw, GatewayFault, HomingFailure, LawInput, LawOutput, Outcome};
use hilgate_config::{Config, DriveEmulation, MapEntry, Reference, SpeedLoop, VelocityUnit};
use testkit::lockstep as kit;

const VENDOR_EDS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/vendor-drive.eds");

/// Holds still for `cycles` motion cycles.
#[derive(Debug, Default)]
struct Hold {
    cycles: u64,
}

impl CycleLaw for Hold {
    /// Holding still never fails.
    type Error = std::convert::Infallible;

    fn start(&mut self, _input: &LawInput) -> Result<(), Self::Error> {
        Ok(())
    }
    fn compute(&mut self, _input: &LawInput, out: &mut LawOutput) -> Result<(), Self::Error> {
        *out = LawOutput::default();
        Ok(())
    }
    fn finished(&self, cycle: u64) -> bool {
        cycle >= self.cycles
    }
    fn request_stop(&mut self, cycle: u64, _ramp_s: f64) {
        self.cycles = cycle + 10;
    }
}

/// The default configuration with every drive the vendor drive: described by its EDS to the
/// gateway (units, identity with revision, homing), emulated from it by hil-sim (away from
/// home at power-on).
fn vendor_config() -> Config {
    let mut config = kit::config();
    for d in &mut config.canopen.drive {
        d.eds = Some(VENDOR_EDS.into());
        d.vendor_id = 0x0000_0E7A;
        d.product_code = 0x0000_5202;
        d.revision = Some(0x0003_0007);
        d.increments_per_rev = Some(131_072);
        d.velocity_unit = Some(VelocityUnit::Rpm);
        d.velocity_factor = Some(0.1);
        d.reference = Some(Reference::Homing);
        d.homing_method = Some(35);
        d.gear_motor_revs = Some(3);
    }
    for chain in 1..=4 {
        config.simulation.emulation.push(DriveEmulation {
            chain,
            speed_loop: SpeedLoop::Eq14,
            speed_pi_kp: hilgate_config::DEFAULT_SPEED_PI_KP,
            speed_pi_ki_per_s: hilgate_config::DEFAULT_SPEED_PI_KI_PER_S,
            eds: Some(VENDOR_EDS.into()),
            power_on_position_increments: 70_000 + i32::from(chain) * 1000,
            homing_time_ms: 50,
            homing_error: false,
        });
    }
    config
}

/// SDO downloads (expedited or not) the gateway sent, as (node, index, sub, first data u32).
fn sdo_downloads(tx: &[Frame]) -> Vec<(u8, u16, u8, u32)> {
    tx.iter()
        .filter(|f| (0x601..=0x67F).contains(&f.id().raw()))
        .filter(|f| f.data().len() == 8 && f.data()[0] >> 5 == 1)
        .map(|f| {
            let d = f.data();
            (
                (f.id().raw() - 0x600) as u8,
                u16::from_le_bytes([d[1], d[2]]),
                d[3],
                u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
            )
        })
        .collect()
}

/// Whether the gateway sent an NMT start (to any node) or any RPDO (COB-IDs 0x200..0x57F).
fn nmt_start_or_rpdo(tx: &[Frame]) -> Option<Frame> {
    tx.iter()
        .find(|f| {
            let id = f.id().raw();
            (id == 0 && f.data().first() == Some(&0x01)) || (0x200..0x580).contains(&id)
        })
        .copied()
}

/// No controlword written by SDO either (the homing's power-stage enable comes after the
/// identity and unit checks).
fn no_controlword_by_sdo(tx: &[Frame]) {
    let cw: Vec<_> = sdo_downloads(tx)
        .into_iter()
        .filter(|w| w.1 == 0x6040)
        .collect();
    assert!(cw.is_empty(), "controlwords by SDO: {cw:?}");
}

fn nothing_enabled(sim: &hil_sim::sim::Simulator) {
    for chain in 1..=4 {
        assert_ne!(
            sim.drive_state(chain),
            Some(State::OperationEnabled),
            "chain {chain}"
        );
    }
}

#[test]
fn a_vendor_drive_is_homed_configured_without_writing_read_only_objects_and_cycles() {
    let config = vendor_config();
    let (gw, sim, log) = kit::run(&config, Hold { cycles: 200 });
    assert_eq!(
        gw.outcome(),
        Some(&Outcome::Completed),
        "{:?}",
        gw.outcome()
    );
    let writes = sdo_downloads(&log.tx);
    for (node, index, sub, _) in writes.iter().filter(|w| w.0 <= 4) {
        assert!(
            !matches!(index, 0x6076 | 0x1A00 | 0x608F | 0x60A9 | 0x6091 | 0x6092),
            "node {node}: wrote 0x{index:04X}:{sub:02X}, read-only in the EDS"
        );
    }
    // The gear and feed were read (SDO upload requests 0x40) from every drive.
    for node in 1..=4u32 {
        for (index, sub) in [(0x6091u16, 1u8), (0x6091, 2), (0x6092, 1), (0x6092, 2)] {
            let [lo, hi] = index.to_le_bytes();
            assert!(
                log.tx
                    .iter()
                    .any(|f| f.id().raw() == 0x600 + node && f.data()[..4] == [0x40, lo, hi, sub]),
                "node {node}: 0x{index:04X}:{sub:02X} read"
            );
        }
    }
    // The rated torque is the drive's (2000 mN m), not `[motor]`'s.
    for chain in 1..=4 {
        assert_eq!(gw.units(chain).gear, Some(3.0), "chain {chain}");
        assert_eq!(gw.units(chain).rated_torque_nm, 2.0, "chain {chain}");
        assert!(sim.drive(chain).unwrap().homed(), "chain {chain} homed");
    }
    // Homing started (controlword 0x1F by SDO) before any NMT start or RPDO.
    let homing_start = log
        .tx
        .iter()
        .position(|f| {
            f.id().raw() == 0x601
                && f.data()[0] >> 5 == 1
                && f.data()[1..4] == [0x40, 0x60, 0]
                && f.data()[4] == 0x1F
        })
        .expect("homing start of node 1");
    let first_motion = log
        .tx
        .iter()
        .position(|f| nmt_start_or_rpdo(std::slice::from_ref(f)).is_some())
        .expect("NMT start");
    assert!(homing_start < first_motion);
}

/// Max |e| of y (mm), z (mm), beta (deg) over a 2 s lockstep circle of `config`.
fn circle(config: Config) -> [f64; 3] {
    let mut plan = kit::in_process_plan(config, "circle", 1.0);
    plan.duration_s = Some(2.0);
    let s = hilgate::run::execute(&plan, Arc::new(AtomicBool::new(false))).expect("run");
    assert_eq!(s.outcome, "completed", "{:?}", s.fault);
    [s.y.max_abs, s.z.max_abs, s.beta.max_abs]
}

#[test]
fn a_short_circle_on_vendor_drives_with_pi_speed_loops_tracks_within_a_loose_bound() {
    let mut config = vendor_config();
    for e in config
        .simulation
        .emulation
        .iter_mut()
        .filter(|e| e.chain <= 3)
    {
        e.speed_loop = SpeedLoop::Pi;
    }
    // Measured: max |e| y 0.205 mm, z 0.0645 mm, beta 0.0117 deg (the law's model is
    // eq. 14, which the PI loop is not: z suffers most). Bounds: 2x each.
    let [y, z, beta] = circle(config);
    assert!(y < 0.41, "y max {y} mm");
    assert!(z < 0.13, "z max {z} mm");
    assert!(beta < 0.024, "beta max {beta} deg");
}

#[test]
fn a_short_circle_on_vendor_drives_tracks_within_a_loose_bound() {
    // Measured: max |e| y 0.218 mm, z 0.0203 mm, beta 0.0114 deg, as with the default drives
    // (tests/cli_run.rs): the approach dominates; the coarser units (8x fewer increments,
    // 0.1 rpm velocity steps) do not show. Bounds: 2x each.
    let [y, z, beta] = circle(vendor_config());
    assert!(y < 0.44, "y max {y} mm");
    assert!(z < 0.041, "z max {z} mm");
    assert!(beta < 0.023, "beta max {beta} deg");
}

#[test]
fn an_absolute_encoder_offset_references_the_drive_without_homing() {
    let mut config = vendor_config();
    for d in &mut config.canopen.drive {
        d.reference = Some(Reference::Absolute);
        d.homing_method = None;
        d.encoder_offset_increments = Some(70_000 + i32::from(d.chain) * 1000);
    }
    let [y, z, beta] = circle(config.clone());
    assert!(y < 0.44 && z < 0.041 && beta < 0.023, "{y} {z} {beta}");

    // The wrong offset: the measured start pose is far from the trajectory's, and the
    // pre-motion check refuses (nothing moves). The offset is off by 3 x 71 000 motor
    // increments: 71 000 of the screw's 131 072 per revolution behind the 3:1 gear.
    config.canopen.drive[0].encoder_offset_increments = Some(71_000 - 3 * 71_000);
    let mut plan = kit::in_process_plan(config, "circle", 1.0);
    plan.duration_s = Some(2.0);
    let s = hilgate::run::execute(&plan, Arc::new(AtomicBool::new(false))).expect("run");
    let fault = s.fault.expect("a refused start");
    assert!(fault.contains("move it to the start pose first"), "{fault}");
}

#[test]
fn a_units_mismatch_stops_before_enable_naming_the_object() {
    let config = vendor_config();
    let mut gw_config = config.clone();
    gw_config.canopen.drive[2].increments_per_rev = Some(1 << 20);
    let (gw, sim, log) = kit::run_with(&gw_config, &config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Units {
                index: 0x608F,
                sub: 1,
                drive: 131_072,
                config: 1_048_576,
                ..
            },
        )) => {
            let text = f.to_string();
            assert!(text.contains("(0x608F:01) is 131072"), "{text}");
            assert!(text.contains("the configuration gives 1048576"), "{text}");
        }
        other => panic!("expected a units fault, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
    no_controlword_by_sdo(&log.tx);
    nothing_enabled(&sim);
}

#[test]
fn a_velocity_unit_mismatch_names_0x60a9() {
    let config = vendor_config();
    let mut gw_config = config.clone();
    gw_config.canopen.drive[0].velocity_factor = Some(1.0);
    let (gw, _sim, log) = kit::run_with(&gw_config, &config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(f @ GatewayFault::Units { index: 0x60A9, .. })) => {
            assert!(
                f.to_string().contains("SI unit velocity (0x60A9:00)"),
                "{f}"
            );
        }
        other => panic!("expected a units fault of 0x60A9, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
}

#[test]
fn a_gear_mismatch_stops_before_enable_naming_0x6091() {
    let config = vendor_config();
    let mut gw_config = config.clone();
    gw_config.canopen.drive[1].gear_motor_revs = Some(4);
    let (gw, sim, log) = kit::run_with(&gw_config, &config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Units {
                node: 2,
                index: 0x6091,
                sub: 1,
                drive: 3,
                config: 4,
                ..
            },
        )) => {
            let text = f.to_string();
            assert!(
                text.contains("gear ratio, motor revolutions (gear_motor_revs) (0x6091:01) is 3"),
                "{text}"
            );
            assert!(text.contains("the configuration gives 4"), "{text}");
            assert!(text.contains("gear_motor_revs, gear_shaft_revs"), "{text}");
        }
        other => panic!("expected a gear fault, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
    no_controlword_by_sdo(&log.tx);
    nothing_enabled(&sim);
    // Without the gear keys the drive's 3:1 is refused too (the default is 1:1).
    let mut gw_config = config.clone();
    gw_config.canopen.drive[0].gear_motor_revs = None;
    let (gw, _sim, log) = kit::run_with(&gw_config, &config, Hold { cycles: 10 });
    assert!(
        matches!(
            gw.outcome(),
            Some(Outcome::Faulted(GatewayFault::Units {
                node: 1,
                index: 0x6091,
                drive: 3,
                config: 1,
                ..
            }))
        ),
        "{:?}",
        gw.outcome()
    );
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
    no_controlword_by_sdo(&log.tx);
}

#[test]
fn a_feed_mismatch_stops_before_enable_naming_0x6092() {
    // The drive's feed constant in micrometres (4000 um per screw revolution) instead of
    // motor increments: its position objects would not be increments.
    let text = std::fs::read_to_string(VENDOR_EDS).unwrap();
    let feed = "ParameterName=Feed\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00060000";
    assert!(text.contains(feed), "vendor-drive.eds layout");
    let d = support::scratch("vendor_drive", "feed");
    std::fs::create_dir_all(&d).unwrap();
    let eds = d.join("feed-um.eds");
    std::fs::write(
        &eds,
        text.replace(feed, &feed.replace("0x00060000", "0x00000FA0")),
    )
    .unwrap();
    let mut config = vendor_config();
    config.canopen.drive[3].eds = Some(eds.clone());
    config.simulation.emulation[3].eds = Some(eds);
    let (gw, sim, log) = kit::run(&config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Units {
                node: 4,
                index: 0x6092,
                sub: 1,
                drive: 4000,
                config: 393_216,
                ..
            },
        )) => {
            let text = f.to_string();
            assert!(text.contains("feed constant"), "{text}");
            assert!(text.contains("(0x6092:01) is 4000"), "{text}");
            assert!(text.contains("the configuration gives 393216"), "{text}");
        }
        other => panic!("expected a feed fault, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
    no_controlword_by_sdo(&log.tx);
    nothing_enabled(&sim);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn an_identity_mismatch_stops_before_enable_naming_the_object() {
    let config = vendor_config();
    let mut gw_config = config.clone();
    gw_config.canopen.drive[1].revision = Some(0x0003_0008);
    let (gw, sim, log) = kit::run_with(&gw_config, &config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Identity {
                index: 0x1018,
                sub: 3,
                ..
            },
        )) => {
            let text = f.to_string();
            assert!(
                text.contains("revision number (0x1018:03) is 0x00030007"),
                "{text}"
            );
        }
        other => panic!("expected an identity fault, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
    no_controlword_by_sdo(&log.tx);
    nothing_enabled(&sim);

    // Without `revision` any revision is accepted; vendor and product are still checked.
    let mut gw_config = config.clone();
    gw_config.canopen.drive[1].revision = None;
    gw_config.canopen.drive[1].product_code = 0x0000_5203;
    let (gw, _sim, log) = kit::run_with(&gw_config, &config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Identity {
                index: 0x1018,
                sub: 2,
                ..
            },
        )) => {
            assert!(f.to_string().contains("product code (0x1018:02)"), "{f}");
        }
        other => panic!("expected an identity fault, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
}

#[test]
fn a_fixed_mapping_the_layout_does_not_match_stops_naming_both_mappings() {
    let config = vendor_config();
    let mut gw_config = config.clone();
    let tpdo1 = gw_config
        .canopen
        .pdo
        .csv
        .tpdo
        .iter_mut()
        .find(|p| p.number == 1)
        .expect("TPDO1 in the layout");
    tpdo1.map.push(MapEntry {
        index: 0x6061,
        sub: 0,
        bits: 8,
    });
    let (gw, _sim, log) = kit::run_with(&gw_config, &config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(f @ GatewayFault::FixedMapping { index: 0x1A00, .. })) => {
            let text = f.to_string();
            assert!(text.contains("PDO mapping 0x1A00 is fixed"), "{text}");
            assert!(
                text.contains("maps [6041:00/16, 6064:00/32], the configuration"),
                "{text}"
            );
            assert!(
                text.contains("[6041:00/16, 6064:00/32, 6061:00/8]"),
                "{text}"
            );
        }
        other => panic!("expected a fixed-mapping fault, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
}

#[test]
fn a_homing_error_stops_before_enable_with_the_power_stage_off() {
    let mut config = vendor_config();
    config.simulation.emulation[1].homing_error = true;
    // The others are still homing, power stage on, when drive 2 fails.
    for e in config
        .simulation
        .emulation
        .iter_mut()
        .filter(|e| e.chain != 2)
    {
        e.homing_time_ms = 2_000;
    }
    let (gw, sim, log) = kit::run(&config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Homing {
                node: 2,
                method: 35,
                failure: HomingFailure::Error,
                ..
            },
        )) => {
            assert!(
                f.to_string().contains("homing error (statusword bit 13)"),
                "{f}"
            );
        }
        other => panic!("expected a homing fault of node 2, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
    nothing_enabled(&sim);
    assert!(!sim.drive(2).unwrap().homed());
    let writes = sdo_downloads(&log.tx);
    for node in 1..=4u8 {
        assert!(
            writes.contains(&(node, 0x6040, 0, 0x0006)),
            "power stage of node {node} switched off"
        );
        assert!(
            !sim.drive(node).unwrap().homed(),
            "node {node}: homing interrupted"
        );
    }
}

#[test]
fn homing_that_is_not_attained_in_time_stops_before_enable() {
    let mut config = vendor_config();
    config.simulation.emulation[2].homing_time_ms = 5_000;
    let mut gw_config = config.clone();
    gw_config.canopen.drive[2].homing_timeout_ms = Some(300);
    let (gw, sim, log) = kit::run_with(&gw_config, &config, Hold { cycles: 10 });
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Homing {
                node: 3,
                failure: HomingFailure::Timeout,
                waited_ms,
                ..
            },
        )) => {
            assert!((300..400).contains(waited_ms), "{f}");
            assert!(
                f.to_string()
                    .contains("was not attained (statusword bit 12)"),
                "{f}"
            );
        }
        other => panic!("expected a homing timeout of node 3, got {other:?}"),
    }
    assert_eq!(nmt_start_or_rpdo(&log.tx), None);
    // The power stage was switched off again after the failed homing.
    assert!(
        sdo_downloads(&log.tx).contains(&(3, 0x6040, 0, 0x0006)),
        "shutdown sent to node 3"
    );
    nothing_enabled(&sim);
}

mod support;

#[test]
fn a_rig_configuration_file_with_vendor_drives_runs_and_replays_bit_for_bit() {
    // The EDS next to the configuration file, named relative to it.
    let d = support::scratch("vendor_drive", "rig");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::copy(VENDOR_EDS, d.join("vendor-drive.eds")).unwrap();
    let keys = "eds = \"vendor-drive.eds\"\nrevision = 0x00030007\nincrements_per_rev = 131072\n\
                velocity_unit = \"rpm\"\nvelocity_factor = 0.1\nreference = \"homing\"\nhoming_method = 35\n\
                gear_motor_revs = 3\n";
    let mut text = hilgate_config::DEFAULT_TOML.replace(
        "vendor_id = 0x00000A1C\nproduct_code = 0x00040201\n",
        &format!("vendor_id = 0x00000E7A\nproduct_code = 0x00005202\n{keys}"),
    );
    assert_eq!(text.matches("homing_method").count(), 4, "four drives");
    for chain in 1..=4 {
        text += &format!(
            "\n[[simulation.emulation]]\nchain = {chain}\neds = \"vendor-drive.eds\"\n\
             power_on_position_increments = {}\n",
            70_000 + chain * 1000
        );
    }
    let config = d.join("rig.toml");
    std::fs::write(&config, text).unwrap();
    let p = |p: &std::path::Path| p.to_str().unwrap().to_owned();
    let o = support::hilgate(&[
        "run",
        "--config",
        &p(&config),
        "--duration-s",
        "0.4",
        "--json",
        "--out",
        &p(&d),
        "--name",
        "v",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).expect("summary JSON");
    assert_eq!(s["outcome"], "completed", "{s}");
    let o = support::hilgate(&["replay", &p(&d.join("v").join("run.mcap")), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("replay JSON");
    assert_eq!(v["comparison"]["identical"], true, "{v}");
}
