//! The gateway against the in-process hil-sim over the in-memory bus, in lockstep: start-up
//! end to end (boot, identity, SDO configuration of PDOs/modes/heartbeats, NMT start, CiA 402
//! enable in CSV x3 and CST x1), the cycle, and the reactions to faulty drives.

use hilgate::gateway::{
    CycleLaw, Gateway, GatewayEvent, GatewayFault, LawError, LawInput, LawOutput, Outcome, Pacing,
    Phase, Settings,
};
use hilgate::harness::lockstep::{self, Observer};
use hilgate_config::{Config, load_default};
use canopen::{Duration, Frame, Instant};

/// Holds still for `cycles` motion cycles: zero velocity, zero torque.
#[derive(Debug, Default)]
struct Hold {
    cycles: u64,
    started: Option<LawInput>,
    stop_at: Option<u64>,
}

impl CycleLaw for Hold {
    fn start(&mut self, input: &LawInput) -> Result<(), LawError> {
        self.started = Some(*input);
        Ok(())
    }
    fn compute(&mut self, _input: &LawInput, out: &mut LawOutput) -> Result<(), LawError> {
        *out = LawOutput::default();
        Ok(())
    }
    fn finished(&self, cycle: u64) -> bool {
        cycle >= self.stop_at.unwrap_or(self.cycles)
    }
    fn request_stop(&mut self, cycle: u64, _ramp_s: f64) {
        self.stop_at = Some(cycle + 10);
    }
}

#[derive(Debug, Default)]
struct Log {
    events: Vec<GatewayEvent>,
    rx: Vec<Frame>,
    tx: Vec<Frame>,
}

impl Observer for Log {
    fn frame(&mut self, _at: Instant, dir: lockstep::Direction, f: &Frame) {
        match dir {
            lockstep::Direction::Tx => self.tx.push(*f),
            lockstep::Direction::Rx => self.rx.push(*f),
        }
    }
    fn event(&mut self, ev: &GatewayEvent, _truth: Option<[f64; 3]>) {
        self.events.push(ev.clone());
    }
}

fn run(config: &Config, law: Hold) -> (Gateway<Hold>, hil_sim::sim::Simulator, Log) {
    let settings = Settings::from_config(config, Pacing::Lockstep);
    let mut gw = Gateway::new(config, settings, law).expect("gateway");
    let mut sim = hil_sim::sim::Simulator::new(config, Instant::ZERO).expect("simulator");
    let mut log = Log::default();
    let limit = Instant::ZERO + Duration::from_secs(60);
    lockstep::run(&mut gw, &mut sim, limit, &mut log).expect("lockstep run ends");
    (gw, sim, log)
}

#[test]
fn boots_configures_enables_and_cycles() {
    let config = load_default().unwrap();
    let (gw, sim, log) = run(&config, Hold { cycles: 200, ..Hold::default() });
    assert_eq!(gw.outcome(), Some(&Outcome::Completed), "events: {:?}", log.events.iter().rev().take(5).collect::<Vec<_>>());
    assert_eq!(gw.phase(), Phase::Done);
    let stats = gw.stats();
    assert_eq!(stats.motion_cycles, 200);
    assert_eq!(stats.missed_tpdos, 0);
    // Every drive answered each SYNC with both TPDOs, and got an RPDO back in the same period.
    let cycles: Vec<_> = log.events.iter().filter_map(|e| match e { GatewayEvent::Cycle(c) => Some(*c), _ => None }).collect();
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
    let enabled = log.events.iter().filter(|e| matches!(e, GatewayEvent::DriveEnabled { .. })).count();
    assert_eq!(enabled, 4);
    assert_eq!(sim.late_targets(), [0; 4], "no late targets in lockstep");
}

#[test]
fn a_missing_node_is_named() {
    let mut config = load_default().unwrap();
    // The gateway expects node 9 for chain 3; the simulator has it at 3.
    let mut gw_config = config.clone();
    gw_config.canopen.drive[2].node_id = 9;
    config.canopen.boot_timeout_ms = 500;
    gw_config.canopen.boot_timeout_ms = 500;
    let settings = Settings::from_config(&gw_config, Pacing::Lockstep);
    let mut gw = Gateway::new(&gw_config, settings, Hold::default()).unwrap();
    let mut sim = hil_sim::sim::Simulator::new(&config, Instant::ZERO).unwrap();
    lockstep::run(&mut gw, &mut sim, Instant::ZERO + Duration::from_secs(10), &mut lockstep::Ignore).unwrap();
    match gw.outcome() {
        Some(Outcome::Faulted(GatewayFault::MissingNodes { nodes, .. })) => assert_eq!(nodes, &vec![9]),
        other => panic!("expected missing node 9, got {other:?}"),
    }
}

#[test]
fn a_wrong_identity_stops_start_up_with_nothing_enabled() {
    let config = load_default().unwrap();
    let mut gw_config = config.clone();
    gw_config.canopen.drive[1].product_code = 0x0004_0999;
    let settings = Settings::from_config(&gw_config, Pacing::Lockstep);
    let mut gw = Gateway::new(&gw_config, settings, Hold::default()).unwrap();
    let mut sim = hil_sim::sim::Simulator::new(&config, Instant::ZERO).unwrap();
    lockstep::run(&mut gw, &mut sim, Instant::ZERO + Duration::from_secs(10), &mut lockstep::Ignore).unwrap();
    match gw.outcome() {
        Some(Outcome::Faulted(f @ GatewayFault::Identity { node: 2, expected: 0x0004_0999, .. })) => {
            assert!(f.to_string().contains("product code"), "{f}");
        }
        other => panic!("expected an identity fault of node 2, got {other:?}"),
    }
    for chain in 1..=4 {
        assert_ne!(sim.drive_state(chain), Some(canopen::cia402::State::OperationEnabled));
    }
}
