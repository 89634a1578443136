//! Lockstep with TPDOs lost on the way in. The plant moves only with SYNC, so a cycle that
//! waits for a lost TPDO must not eat the enable or the safe-stop deadline: over a bus the
//! wait is 2 s (another process answers, maybe in a slow guest) and the deadlines leave it
//! out; in-process it is one cycle. Before, a wait in the safe stop ran the 1 s safe-state
//! timeout out before the disable commands went out, and the gateway was done with the drives
//! still enabled (docs/soak.md, "Findings").

use canbus::{FaultConfig, FaultSpec, Filter};
use canopen::cia402::State;
use canopen::{CanId, Frame, Instant};
use hil_sim::sim::Simulator;
use hilgate::gateway::{GatewayEvent, GatewayFault, Outcome, Phase};
use hilgate::harness::lockstep::{self, Direction, FaultRig, Observer};
use hilgate::run::Target;

/// The safe stop's start and the SYNCs sent in it.
#[derive(Default)]
struct SafeStop {
    since: Option<Instant>,
    syncs: u64,
}

impl Observer for SafeStop {
    fn frame(&mut self, _at: Instant, dir: Direction, f: &Frame) {
        if dir == Direction::Tx && self.since.is_some() && f.id() == CanId::std(0x80) {
            self.syncs += 1;
        }
    }
    fn event(&mut self, ev: &GatewayEvent, _truth: Option<[f64; 3]>) {
        if let GatewayEvent::PhaseChanged {
            at,
            phase: Phase::SafeStop,
        } = ev
        {
            self.since.get_or_insert(*at);
        }
    }
}

struct Ended {
    outcome: Outcome,
    missed_tpdos: u64,
    /// Virtual time from the safe stop's start to the gateway's end.
    safe_stop_s: f64,
    safe_stop_syncs: u64,
    drives: [Option<State>; 4],
}

/// A short circle in lockstep, each TPDO lost on the way to the gateway with probability `p`.
fn run(target: Target, p: f64, seed: u64) -> Ended {
    let mut config = testkit::lockstep::config();
    config.controller.vision_calibration_s = 0.0;
    let mut plan = testkit::lockstep::in_process_plan(config, "circle", 0.0);
    plan.target = target;
    plan.duration_s = Some(0.2);
    let mut gw = hilgate::run::gateway(&plan).expect("gateway");
    let mut sim = Simulator::new(&plan.config, Instant::ZERO).expect("simulator");
    let tpdos = [0x180u16, 0x280, 0x380, 0x480]
        .into_iter()
        .map(|b| Filter::masked(CanId::std(b), 0x780))
        .collect::<Vec<_>>();
    let mut faults = FaultConfig::new(seed);
    faults.rx.drop = FaultSpec::with_probability(p).only(tpdos);
    let mut rig = FaultRig::new(faults);
    let mut watch = SafeStop::default();
    let limit = Instant::ZERO + canopen::Duration::from_secs(3600);
    let end = lockstep::step(
        &mut gw,
        &mut sim,
        rig.wiring(),
        limit,
        &mut watch,
        None,
        |_, _, _| {},
    )
    .expect("the run ends");
    let since = watch.since.expect("a safe stop");
    Ended {
        outcome: gw.outcome().cloned().expect("an outcome"),
        missed_tpdos: gw.stats().missed_tpdos,
        safe_stop_s: (end - since).as_secs_f64(),
        safe_stop_syncs: watch.syncs,
        drives: [1u8, 2, 3, 4].map(|c| sim.drive_state(c)),
    }
}

fn assert_safe(e: &Ended, what: &str) {
    assert!(
        !matches!(
            e.outcome,
            Outcome::Faulted(GatewayFault::SafeStateTimeout { .. })
        ),
        "{what}: {:?}",
        e.outcome
    );
    for (chain, s) in (1..).zip(e.drives) {
        assert_ne!(
            s,
            Some(State::OperationEnabled),
            "{what}: drive {chain} still enabled when the gateway was done ({:?})",
            e.outcome
        );
    }
}

#[test]
fn over_a_bus_the_waits_for_lost_tpdos_leave_the_safe_stop_its_time() {
    for seed in 1..=3 {
        let e = run(Target::Bus("vcan0".into()), 0.05, seed);
        let what = format!("seed {seed}: {:?}, missed {}", e.outcome, e.missed_tpdos);
        assert_safe(&e, &what);
        assert!(e.missed_tpdos > 0, "{what}: nothing was lost");
        // The waits of 2 s made the safe stop longer in time than the 1 s safe-state timeout,
        // in fewer SYNCs than that timeout has cycles: only the plant's time counted.
        assert!(
            e.safe_stop_s > 1.0 && e.safe_stop_syncs < 500,
            "{what}: safe stop {} s over {} SYNCs",
            e.safe_stop_s,
            e.safe_stop_syncs
        );
    }
}

#[test]
fn in_process_a_lost_tpdo_costs_one_cycle() {
    for seed in 1..=3 {
        let e = run(Target::InProcess, 0.05, seed);
        let what = format!("seed {seed}: {:?}, missed {}", e.outcome, e.missed_tpdos);
        assert_safe(&e, &what);
        assert!(e.missed_tpdos > 0, "{what}: nothing was lost");
        // A cycle is 2 ms at most, lost TPDO or not: the SYNCs keep the clock.
        let cycles_s = e.safe_stop_syncs as f64 * 0.002;
        assert!(
            e.safe_stop_s <= cycles_s + 0.002,
            "{what}: safe stop {} s over {} SYNCs",
            e.safe_stop_s,
            e.safe_stop_syncs
        );
    }
}
