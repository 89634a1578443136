//! The gateway against the in-process hil-sim over the in-memory bus, in lockstep: start-up
//! end to end (boot, identity, SDO configuration of PDOs/modes/heartbeats, NMT start, CiA 402
//! enable in CSV x3 and CST x1), the cycle, and the reactions to faulty drives.

use canopen::Instant;
use hilgate::gateway::{
    CycleLaw, Gateway, GatewayEvent, GatewayFault, LawInput, LawOutput, Outcome, Pacing, Phase,
    Settings,
};
use hilgate::harness::lockstep::{self, Observer};
use hilgate_config::Config;
use testkit::lockstep::{self as kit, Recorder};

/// Holds still for `cycles` motion cycles: zero velocity, zero torque (or, from motion cycle
/// `kick_at`, the `kick` output, to trip a safety limit).
#[derive(Debug, Default)]
struct Hold {
    cycles: u64,
    started: Option<LawInput>,
    stop_at: Option<u64>,
    kick_at: Option<u64>,
    kick: LawOutput,
}

impl CycleLaw for Hold {
    /// Holding still never fails.
    type Error = std::convert::Infallible;

    fn start(&mut self, input: &LawInput) -> Result<(), Self::Error> {
        self.started = Some(*input);
        Ok(())
    }
    fn compute(&mut self, input: &LawInput, out: &mut LawOutput) -> Result<(), Self::Error> {
        *out = if self.kick_at.is_some_and(|k| input.cycle >= k) {
            self.kick
        } else {
            LawOutput::default()
        };
        Ok(())
    }
    fn finished(&self, cycle: u64) -> bool {
        cycle >= self.stop_at.unwrap_or(self.cycles)
    }
    fn request_stop(&mut self, cycle: u64, _ramp_s: f64) {
        self.stop_at = Some(cycle + 10);
    }
}

fn run(config: &Config, law: Hold) -> (Gateway<Hold>, hil_sim::sim::Simulator, Recorder) {
    kit::run(config, law)
}

/// The gateway configured by `gw_config` against a simulator configured by `sim_config`.
fn run_with(
    gw_config: &Config,
    sim_config: &Config,
    law: Hold,
) -> (Gateway<Hold>, hil_sim::sim::Simulator, Recorder) {
    kit::run_with(gw_config, sim_config, law)
}

#[test]
fn boots_configures_enables_and_cycles() {
    let config = kit::config();
    let (gw, sim, log) = run(
        &config,
        Hold {
            cycles: 200,
            ..Hold::default()
        },
    );
    assert_eq!(
        gw.outcome(),
        Some(&Outcome::Completed),
        "events: {:?}",
        log.events.iter().rev().take(5).collect::<Vec<_>>()
    );
    assert_eq!(gw.phase(), Phase::Done);
    let stats = gw.stats();
    assert_eq!(stats.motion_cycles, 200);
    assert_eq!(stats.missed_tpdos, 0);
    // Every drive answered each SYNC with both TPDOs, and got an RPDO back in the same period.
    let cycles: Vec<_> = log
        .events
        .iter()
        .filter_map(|e| match e {
            GatewayEvent::Cycle(c) => Some(*c),
            _ => None,
        })
        .collect();
    assert!(cycles.len() >= 200);
    for c in cycles.iter().filter(|c| c.motion_cycle.is_some()) {
        assert_eq!(c.missed, 0);
        for sw in c.statusword {
            assert_eq!(sw & 0x6F, 0x27, "operation enabled: 0x{sw:04X}");
        }
    }
    // The drives are in the modes the gateway configured, and ended disabled.
    for chain in 1..=4 {
        let state = sim.drive_state(chain).unwrap();
        assert!(
            !matches!(state, canopen::cia402::State::OperationEnabled),
            "chain {chain} left enabled: {state:?}"
        );
    }
    let enabled = log
        .events
        .iter()
        .filter(|e| matches!(e, GatewayEvent::DriveEnabled { .. }))
        .count();
    assert_eq!(enabled, 4);
    assert_eq!(sim.late_targets(), [0; 4], "no late targets in lockstep");
}

#[test]
fn a_missing_node_is_named() {
    let mut config = kit::config();
    // The gateway expects node 9 for chain 3; the simulator has it at 3.
    let mut gw_config = config.clone();
    gw_config.canopen.drive[2].node_id = 9;
    config.canopen.boot_timeout_ms = 500;
    gw_config.canopen.boot_timeout_ms = 500;
    let (gw, sim, _log) = run_with(&gw_config, &config, Hold::default());
    match gw.outcome() {
        Some(Outcome::Faulted(GatewayFault::MissingNodes { nodes, .. })) => {
            assert_eq!(nodes, &vec![9])
        }
        other => panic!("expected missing node 9, got {other:?}"),
    }
    drives_safe(&sim);
}

#[test]
fn a_wrong_identity_stops_start_up_with_nothing_enabled() {
    let config = kit::config();
    let mut gw_config = config.clone();
    gw_config.canopen.drive[1].product_code = 0x0004_0999;
    let (gw, sim, _log) = run_with(&gw_config, &config, Hold::default());
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Identity {
                node: 2,
                expected: 0x0004_0999,
                ..
            },
        )) => {
            assert!(f.to_string().contains("product code"), "{f}");
        }
        other => panic!("expected an identity fault of node 2, got {other:?}"),
    }
    for chain in 1..=4 {
        assert_ne!(
            sim.drive_state(chain),
            Some(canopen::cia402::State::OperationEnabled)
        );
    }
}

fn with_fault(kind: hilgate_config::FaultKind, at_s: f64, node: u8) -> Config {
    let mut config = kit::config();
    let mut f = hilgate_config::SimFault::new(kind, at_s);
    f.node = Some(node);
    config.simulation.fault.push(f);
    config
}

fn drives_safe(sim: &hil_sim::sim::Simulator) {
    for chain in 1..=4 {
        let s = sim.drive_state(chain).unwrap();
        assert!(
            !matches!(s, canopen::cia402::State::OperationEnabled),
            "chain {chain} still enabled after the fault: {s:?}"
        );
    }
}

#[test]
fn a_lost_heartbeat_is_detected_within_its_timeout_and_stops_every_drive() {
    // Node 2 stops its heartbeat 0.3 s into the cycle (simulated SYNC time).
    let config = with_fault(hilgate_config::FaultKind::HeartbeatStop, 0.3, 2);
    let (gw, sim, log) = run(
        &config,
        Hold {
            cycles: 2000,
            ..Hold::default()
        },
    );
    let Some(Outcome::Faulted(GatewayFault::HeartbeatLost {
        node: 2,
        timeout_ms,
    })) = gw.outcome()
    else {
        panic!("expected heartbeat loss of node 2, got {:?}", gw.outcome());
    };
    assert_eq!(
        *timeout_ms,
        u64::from(config.canopen.heartbeat_consumer_timeout_ms)
    );
    // Detected within the consumer timeout after the last heartbeat: the run ends well before
    // the 2000 cycles, no later than fault time + producer period + consumer timeout (+ slack).
    let last = log.events.iter().rev().find_map(|e| match e {
        GatewayEvent::Cycle(c) => c.motion_cycle,
        _ => None,
    });
    let stopped_at_s = last.unwrap() as f64 * 0.002;
    let bound = 0.3 + 0.1 + 0.3 + 0.05;
    assert!(
        stopped_at_s <= bound,
        "detected at {stopped_at_s} s of motion, bound {bound} s"
    );
    drives_safe(&sim);
}

#[test]
fn a_drive_fault_raises_emcy_and_quick_stops_every_drive() {
    let config = with_fault(hilgate_config::FaultKind::DriveFault, 0.2, 3);
    let (gw, sim, _log) = run(
        &config,
        Hold {
            cycles: 2000,
            ..Hold::default()
        },
    );
    match gw.outcome() {
        Some(Outcome::Faulted(GatewayFault::Emergency { node: 3, .. }))
        | Some(Outcome::Faulted(GatewayFault::DriveLeftOperation { node: 3, .. })) => {}
        other => panic!("expected a fault of node 3, got {other:?}"),
    }
    drives_safe(&sim);
}

#[test]
fn a_drive_stuck_in_fault_fails_enabling_and_names_it() {
    // Node 1 faults at power-on (protocol clock) with a cause that persists: the emulated
    // drive refuses fault reset, as a real one does, so enabling must fail and name it.
    let mut config = with_fault(hilgate_config::FaultKind::DriveFault, 0.0, 1);
    config.simulation.fault[0].clock = hilgate_config::FaultClock::Protocol;
    config.simulation.fault[0].duration_s = Some(1000.0);
    config.canopen.enable_timeout_ms = 300;
    let (gw, sim, _log) = run(
        &config,
        Hold {
            cycles: 100,
            ..Hold::default()
        },
    );
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Enable {
                chain: 1, node: 1, ..
            },
        )) => {
            assert!(f.to_string().contains("chain 1"), "{f}");
        }
        other => panic!("expected chain 1 stuck, got {other:?}"),
    }
    drives_safe(&sim);
}

#[test]
fn an_sdo_abort_during_configuration_names_node_and_object() {
    // A layout without the target velocity is refused before anything is sent.
    let mut config = kit::config();
    config.canopen.pdo.csv.rpdo[0].map[1] = "0x6041:0x00:16".parse().unwrap();
    let settings = Settings::from_config(&config, Pacing::Lockstep);
    assert!(Gateway::new(&config, settings, Hold::default()).is_err());
    // The statusword (read-only) mapped into an RPDO: the drive aborts the mapping write
    // (0x06040041, cannot map) and the gateway stops start-up naming node and object.
    let mut config = kit::config();
    config.canopen.pdo.csv.rpdo[0]
        .map
        .push("0x6041:0x00:16".parse().unwrap());
    let (gw, sim, _log) = run_with(&config, &kit::config(), Hold::default());
    match gw.outcome() {
        Some(Outcome::Faulted(
            f @ GatewayFault::Configure {
                node: 1,
                index: 0x1600,
                ..
            },
        )) => {
            let text = f.to_string();
            assert!(text.contains("node 1") && text.contains("0x1600"), "{text}");
        }
        other => panic!("expected an SDO abort from node 1 on 0x1600, got {other:?}"),
    }
    drives_safe(&sim);
}

#[test]
fn a_stop_request_ramps_down_and_disables_every_drive() {
    // SIGINT/SIGTERM set the flag; in lockstep the gateway gets the request at the next step.
    let config = kit::config();
    let mut gw = kit::gateway(
        &config,
        Hold {
            cycles: 1_000_000,
            ..Hold::default()
        },
    );
    let mut sim = kit::simulator(&config);
    let stop = std::sync::atomic::AtomicBool::new(false);
    struct StopAfter<'a>(&'a std::sync::atomic::AtomicBool, u64);
    impl Observer for StopAfter<'_> {
        fn event(&mut self, ev: &GatewayEvent, _truth: Option<[f64; 3]>) {
            if let GatewayEvent::Cycle(c) = ev
                && c.motion_cycle == Some(self.1)
            {
                self.0.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
    }
    let limit = Instant::ZERO + kit::LIMIT;
    lockstep::run_until(
        &mut gw,
        &mut sim,
        limit,
        &mut StopAfter(&stop, 100),
        Some(&stop),
    )
    .unwrap();
    assert_eq!(gw.outcome(), Some(&Outcome::Stopped));
    // The law's ramp (10 cycles here) and nothing more ran after the request.
    assert!(gw.stats().motion_cycles < 120, "{:?}", gw.stats());
    drives_safe(&sim);
}

/// A rebooting drive is silent for its boot delay (200 ms), then sends its boot-up message.
/// The gateway stops on whichever it sees first: with the default tolerance of 3 missed
/// cycles the silence, as a paced run does (a lost TPDO costs one cycle in-process); with a
/// tolerance longer than the boot delay the boot-up.
#[test]
fn a_drive_that_reboots_during_the_run_stops_it() {
    let run_with = |max_missed: u32| {
        let mut config = with_fault(hilgate_config::FaultKind::DriveReboot, 0.2, 4);
        config.safety.max_missed_tpdo_cycles = max_missed;
        run(
            &config,
            Hold {
                cycles: 2000,
                ..Hold::default()
            },
        )
    };
    let (gw, sim, _log) = run_with(3);
    assert!(
        matches!(
            gw.outcome(),
            Some(Outcome::Faulted(GatewayFault::MissedTpdo { node: 4, .. }))
        ),
        "{:?}",
        gw.outcome()
    );
    drives_safe(&sim);
    let (gw, sim, _log) = run_with(150);
    assert_eq!(
        gw.outcome(),
        Some(&Outcome::Faulted(GatewayFault::NodeRebooted { node: 4 })),
        "{:?}",
        gw.outcome()
    );
    drives_safe(&sim);
}

/// A commanded slider speed above `safety.max_slider_speed_mm_s`, or a following error above
/// `safety.max_following_error_mm`, quick-stops every drive, and the fault names the chain, the
/// value and the key.
#[test]
fn speed_and_following_error_limits_quick_stop_every_drive() {
    let config = kit::config();
    let mm_to_rad = std::f64::consts::TAU / config.geometry.pitch_mm;
    let mut fast = LawOutput::default();
    fast.velocity_rad_s[1] = 1.5 * config.safety.max_slider_speed_mm_s * mm_to_rad;
    let mut lagging = LawOutput::default();
    lagging.following_error_rad[2] = 1.2 * config.safety.max_following_error_mm * mm_to_rad;
    for (kick, chain) in [(fast, 2u8), (lagging, 3u8)] {
        let (gw, sim, log) = run(
            &config,
            Hold {
                cycles: 2000,
                kick_at: Some(50),
                kick,
                ..Hold::default()
            },
        );
        let fault = match gw.outcome() {
            Some(Outcome::Faulted(f)) => f.clone(),
            other => panic!("expected a safety fault, got {other:?}"),
        };
        match &fault {
            GatewayFault::Speed {
                chain: c,
                speed_mm_s,
                ..
            } => {
                assert_eq!(*c, chain);
                assert!((speed_mm_s - 600.0).abs() < 1e-6, "{fault}");
                assert!(fault.to_string().contains("safety.max_slider_speed_mm_s"));
            }
            GatewayFault::FollowingError {
                chain: c, error_mm, ..
            } => {
                assert_eq!(*c, chain);
                assert!((error_mm - 2.4).abs() < 1e-6, "{fault}");
                assert!(fault.to_string().contains("safety.max_following_error_mm"));
            }
            other => panic!("unexpected fault {other}"),
        }
        // The offending command itself never reaches the bus: the limits are checked before
        // the cycle's RPDOs go out. Chain 2's RPDO1 (0x202: controlword, target velocity in
        // increments/s) never carries more than the limit.
        let inc_per_mm = config.motor.encoder_increments_per_rev as f64 / config.geometry.pitch_mm;
        let limit_inc_s = config.safety.max_slider_speed_mm_s * inc_per_mm;
        let mut rpdos = 0;
        for f in log.tx.iter().filter(|f| f.id().raw() == 0x202) {
            let d = f.data();
            let v = i32::from_le_bytes([d[2], d[3], d[4], d[5]]);
            assert!(f64::from(v).abs() <= limit_inc_s, "sent {v} inc/s");
            rpdos += 1;
        }
        assert!(rpdos >= 50, "only {rpdos} RPDOs of chain 2");
        drives_safe(&sim);
    }
}

/// The software position limits and the workspace, every motion cycle on the measured
/// sliders (issue 14 item 5): a slider driven past its limit, and a pose driven out of the
/// workspace margin, each stop every drive with a message that names the key.
#[test]
fn a_slider_past_its_software_limit_or_a_pose_out_of_the_workspace_stops_the_run() {
    let base = kit::config();
    let mm_to_rad = std::f64::consts::TAU / base.geometry.pitch_mm;
    // Slider 1 up at 50 mm/s from motion cycle 50: 1 mm in 10 cycles.
    let mut up = LawOutput::default();
    up.velocity_rad_s[0] = 50.0 * mm_to_rad;
    let home_mm = 259.8076;
    let mut sliders = base.clone();
    sliders.safety.slider_max_mm[0] = 261.0;
    let mut workspace = base.clone();
    // The home pose's margin is 300 - 150 = 150 mm; a limit just under it.
    workspace.safety.min_workspace_margin_mm = 149.9;
    for (config, key) in [
        (sliders, "safety.slider_min_mm / slider_max_mm"),
        (workspace, "safety.min_workspace_margin_mm"),
    ] {
        let (gw, sim, log) = run(
            &config,
            Hold {
                cycles: 2000,
                kick_at: Some(50),
                kick: up,
                ..Hold::default()
            },
        );
        let fault = match gw.outcome() {
            Some(Outcome::Faulted(f)) => f.clone(),
            other => panic!("expected a limit fault, got {other:?}"),
        };
        assert!(fault.to_string().contains(key), "{fault}");
        match &fault {
            GatewayFault::SliderLimit {
                chain: 1,
                position_mm,
                max_mm,
                ..
            } => {
                assert!(
                    *position_mm > *max_mm && *position_mm < max_mm + 0.2,
                    "{fault}"
                );
                assert!(*position_mm > home_mm, "{fault}");
            }
            GatewayFault::Workspace {
                margin_mm,
                limit_mm,
                ..
            } => assert!(
                margin_mm < limit_mm && *margin_mm > limit_mm - 0.2,
                "{fault}"
            ),
            other => panic!("unexpected fault {other}"),
        }
        // Every drive was quick-stopped on the wire (controlword 0x0002 in its RPDO1).
        for node in 1..=4u32 {
            assert!(
                log.tx
                    .iter()
                    .any(|f| f.id().raw() == 0x200 + node && f.data()[..2] == [0x02, 0x00]),
                "no quick stop to node {node}"
            );
        }
        drives_safe(&sim);
    }
}

/// A boot-up stamped before the gateway's NMT reset communication (queued since the node's
/// power-on, as on a paced run whose simulator started first) is not the answer to the reset:
/// the node counts as present only by the boot-up after it, and a heartbeat alone does not
/// make it present, so the reset's boot-up is never taken for a reboot during configuration.
#[test]
fn a_boot_up_from_before_the_reset_does_not_count() {
    use canopen::{CanId, Frame};
    let config = kit::config();
    let mut gw = kit::gateway(&config, Hold::default());
    let t = |ms: u64| Instant::from_millis(ms);
    gw.handle_timeout(t(10));
    let boot_up = |node: u16| Frame::from_array(CanId::std(0x700 + node), [0x00]);
    let heartbeat = |node: u16| Frame::from_array(CanId::std(0x700 + node), [0x7F]);
    gw.handle_frame(t(2), &boot_up(1));
    gw.handle_frame(t(12), &heartbeat(2));
    let mut seen = vec![];
    while let Some(ev) = gw.poll_event() {
        if let GatewayEvent::NodeSeen { node, .. } = ev {
            seen.push(node.get());
        }
    }
    assert!(seen.is_empty(), "neither counts: {seen:?}");
    for node in [1, 2] {
        gw.handle_frame(t(13), &boot_up(node));
    }
    while let Some(ev) = gw.poll_event() {
        if let GatewayEvent::NodeSeen { node, .. } = ev {
            seen.push(node.get());
        }
    }
    assert_eq!(seen, [1, 2], "the boot-ups after the reset count");
    assert_eq!(
        gw.phase(),
        Phase::Boot,
        "nodes 3, 4 and the vision node are still missing"
    );
}
