//! Foreign traffic and the vision status, end to end in lockstep over the in-memory bus with
//! the configuration's control law (issue 11, items 5 and 8):
//!
//! - frames of a node the configuration does not name (EMCY, heartbeat, boot-up), extended
//!   frames and remote frames carrying a configured node's COB-ID bits, injected from the
//!   start through the motion: the run's cycles are identical to a clean run's, the EMCY is a
//!   warning; under `safety.foreign_emcy = "stop"` the run stops safely;
//! - vision frames the simulator flags occluded (`vision_occluded` fault): never the measured
//!   pose, counted, one warning at the first and a count at the end; during the calibration,
//!   beyond `controller.vision_calibration_max_invalid_fraction`, the run stops before motion.

use std::collections::BTreeSet;

use canopen::{CanId, Frame, Instant};
use hil_sim::sim::Simulator;
use hilgate::control::ControlLaw;
use hilgate::gateway::{
    CycleRecord, Gateway, GatewayEvent, GatewayFault, GatewayStats, Outcome, Phase, Warning,
};
use hilgate::harness::lockstep::{self, SimNetwork};
use hilgate_config::{Config, FaultKind, ForeignEmcy, SimFault};
use testkit::lockstep::{LIMIT, Recorder};

/// A node ID the default configuration does not name (drives 1-4, vision 10, master 127).
const FOREIGN: u8 = 42;
/// Inject every this many SYNCs: through boot, enable, calibration hold and motion.
const EVERY_SYNCS: u64 = 97;

/// The simulator, plus foreign frames after every `EVERY_SYNCS`-th SYNC it receives.
struct Injecting {
    sim: Simulator,
    frames: Vec<Frame>,
    syncs: u64,
    queue: Vec<Frame>,
}

impl Injecting {
    fn new(sim: Simulator, frames: Vec<Frame>) -> Self {
        Injecting {
            sim,
            frames,
            syncs: 0,
            queue: Vec::new(),
        }
    }
}

impl SimNetwork for Injecting {
    fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        self.sim.handle_frame(now, frame);
        if frame.id() == CanId::std(0x080) && !frame.is_remote() {
            self.syncs += 1;
            if self.syncs.is_multiple_of(EVERY_SYNCS) {
                self.queue.extend(self.frames.iter().rev());
            }
        }
    }
    fn handle_timeout(&mut self, now: Instant) {
        self.sim.handle_timeout(now);
    }
    fn poll_transmit(&mut self) -> Option<Frame> {
        // The simulator's own frames first: the foreign ones come after this SYNC's TPDOs.
        self.sim.poll_transmit().or_else(|| self.queue.pop())
    }
    fn poll_timeout(&self) -> Option<Instant> {
        self.sim.poll_timeout()
    }
    fn true_pose(&self) -> Option<[f64; 3]> {
        let p = self.sim.true_pose();
        Some([p.y, p.z, p.beta])
    }
}

/// What a foreign device, and frames a configured node's bits in the wrong format, put on
/// the bus: each would change the run were it taken in.
fn foreign_frames() -> Vec<Frame> {
    let f = u16::from(FOREIGN);
    let std = |id: u16, data: &[u8]| Frame::new(CanId::std(id), data).unwrap();
    let ext = |id: u32, data: &[u8]| Frame::new(CanId::extended(id).unwrap(), data).unwrap();
    vec![
        // The foreign node: EMCY 0x2310 (over-current), heartbeat operational, boot-up.
        std(0x080 + f, &[0x10, 0x23, 0x02, 0, 0, 0, 0, 0]),
        std(0x700 + f, &[0x05]),
        std(0x700 + f, &[0x00]),
        // A TPDO and an SDO response of the foreign node.
        std(0x180 + f, &[0xFF; 8]),
        std(0x580 + f, &[0x60, 0, 0, 0, 0, 0, 0, 0]),
        // Extended frames with drive 2's EMCY, boot-up and TPDO 1 bits, and the vision
        // node's TPDO bits.
        ext(0x082, &[0x10, 0x23, 0x02, 0, 0, 0, 0, 0]),
        ext(0x702, &[0x00]),
        ext(0x182, &[0xFF; 8]),
        ext(0x18A, &[0xFF; 8]),
        // Remote frames on drive 1's TPDO 1, drive 3's heartbeat and EMCY COB-IDs.
        Frame::remote(CanId::std(0x181), 8),
        Frame::remote(CanId::std(0x703), 1),
        Frame::remote(CanId::std(0x083), 8),
    ]
}

fn config() -> Config {
    testkit::lockstep::config()
}

/// A lockstep run of `config`'s circle with its control law, 1 s of trajectory, against the
/// simulator with `frames` injected.
fn run(config: &Config, frames: Vec<Frame>) -> (Gateway<ControlLaw>, Recorder) {
    let mut plan = testkit::lockstep::in_process_plan(config.clone(), "circle", 0.0);
    plan.duration_s = Some(1.0);
    let mut gw = hilgate::run::gateway(&plan).expect("gateway");
    let sim = Simulator::new(config, Instant::ZERO).expect("simulator");
    let mut net = Injecting::new(sim, frames);
    let mut log = Recorder::default();
    lockstep::run(&mut gw, &mut net, Instant::ZERO + LIMIT, &mut log).expect("lockstep run");
    (gw, log)
}

fn cycles(log: &Recorder) -> Vec<CycleRecord> {
    log.events
        .iter()
        .filter_map(|e| match e {
            GatewayEvent::Cycle(c) => Some(*c),
            _ => None,
        })
        .collect()
}

fn warnings(log: &Recorder) -> Vec<Warning> {
    log.events
        .iter()
        .filter_map(|e| match e {
            GatewayEvent::Warning { warning, .. } => Some(*warning),
            _ => None,
        })
        .collect()
}

#[test]
fn foreign_traffic_never_changes_the_run() {
    let config = config();
    let (clean_gw, clean) = run(&config, Vec::new());
    assert_eq!(clean_gw.outcome(), Some(&Outcome::Completed));
    assert_eq!(clean_gw.stats().foreign_frames, 0);

    let (gw, log) = run(&config, foreign_frames());
    assert_eq!(
        gw.outcome(),
        Some(&Outcome::Completed),
        "{:?}",
        warnings(&log)
    );
    // Every cycle the same, to the bit: inputs, law, targets.
    let (a, b) = (cycles(&clean), cycles(&log));
    assert!(a.iter().any(|c| c.motion_cycle.is_some_and(|k| k > 1300)));
    assert_eq!(a.len(), b.len());
    assert!(a == b, "the cycles differ from the clean run's");
    // The stats too, but for the frames ignored: all of them counted.
    let stats = gw.stats();
    let injected = log.rx.len() - clean.rx.len();
    assert!(injected > 0);
    assert_eq!(stats.foreign_frames, injected as u64);
    assert_eq!(
        GatewayStats {
            foreign_frames: 0,
            ..stats
        },
        clean_gw.stats()
    );
    // The foreign EMCY is a warning (each time); the extended and remote frames with a
    // configured node's EMCY bits are not emergencies at all.
    let w = warnings(&log);
    let foreign: Vec<_> = w
        .iter()
        .filter(|w| matches!(w, Warning::ForeignEmergency { .. }))
        .collect();
    assert_eq!(foreign.len() as u64, injected as u64 / 12, "{w:?}");
    assert!(
        foreign[0]
            .to_string()
            .starts_with("EMCY from node 42, which the configuration does not name: 0x2310"),
        "{}",
        foreign[0]
    );
    assert!(
        !w.iter().any(|w| matches!(w, Warning::Emergency { .. })),
        "{w:?}"
    );
}

#[test]
fn a_foreign_emcy_stops_the_run_under_the_stop_policy() {
    let mut config = config();
    config.safety.foreign_emcy = ForeignEmcy::Stop;
    let (gw, log) = run(&config, foreign_frames());
    match gw.outcome() {
        Some(Outcome::Faulted(f @ GatewayFault::ForeignEmergency { node: 42, code, .. })) => {
            assert_eq!(*code, 0x2310);
            assert!(f.to_string().contains("safety.foreign_emcy"), "{f}");
        }
        other => panic!("expected the foreign EMCY fault, got {other:?}"),
    }
    assert_eq!(gw.phase(), Phase::Done);
    // The first injection (SYNC 97) is in the enable phase or before: a stop with nothing
    // moving; the drives end disabled either way (the last controlwords are not "enable
    // operation").
    let last = cycles(&log).last().copied().expect("a cycle ran");
    for cw in last.controlword {
        assert_ne!(
            cw & 0x000F,
            0x000F,
            "a drive left enabled: {:?}",
            last.controlword
        );
    }
}

fn with_occlusion(at_s: f64, duration_s: f64) -> Config {
    let mut config = config();
    let mut f = SimFault::new(FaultKind::VisionOccluded, at_s);
    f.duration_s = Some(duration_s);
    config.simulation.fault.push(f);
    config
}

/// The distinct vision frames the law was given, in order.
fn frames_used(log: &Recorder) -> Vec<u16> {
    let mut seen = Vec::new();
    for c in cycles(log) {
        if let Some(v) = c.input.vision
            && seen.last() != Some(&v.frame)
        {
            seen.push(v.frame);
        }
    }
    seen
}

#[test]
fn occluded_frames_during_motion_are_never_the_measured_pose() {
    let (clean_gw, clean) = run(&config(), Vec::new());
    // The motion starts after the 2.5 s of calibration; enable and start-up come first.
    let (gw, log) = run(&with_occlusion(3.2, 0.2), Vec::new());
    assert_eq!(gw.outcome(), Some(&Outcome::Completed));
    let rejected = gw.stats().vision_rejected;
    // The frames published in the 0.2 s window (protocol time) are rejected.
    assert!(rejected >= 5, "{rejected}");
    assert_eq!(clean_gw.stats().vision_rejected, 0);
    // hil-sim's first TPDOs come before its first capture: not valid, not used, no warning.
    assert_eq!(clean_gw.stats().vision_not_ready, 1);
    assert!(!warnings(&clean).iter().any(|w| matches!(
        w,
        Warning::VisionRejected { .. } | Warning::VisionRejectedTotal { .. }
    )));
    // The frames used are the clean run's but for one gap of the rejected ones.
    let (all, used) = (frames_used(&clean), frames_used(&log));
    let used_set: BTreeSet<u16> = used.iter().copied().collect();
    let skipped: Vec<u16> = all
        .iter()
        .copied()
        .filter(|f| !used_set.contains(f))
        .collect();
    assert_eq!(skipped.len() as u64, rejected, "{skipped:?}");
    // One run of consecutive frames of the clean run (the occlusion's window).
    let at = all
        .iter()
        .position(|f| *f == skipped[0])
        .expect("in the clean run");
    assert_eq!(&all[at..at + skipped.len()], &skipped[..]);
    // Every cycle during the occlusion holds the last frame before it.
    let before = all[at - 1];
    for c in cycles(&log) {
        let f = c.input.vision.map(|v| v.frame);
        assert!(
            !f.is_some_and(|f| skipped.contains(&f)),
            "cycle {:?}",
            c.motion_cycle
        );
    }
    assert!(used.contains(&before));
    // One warning at the first, the count at the end.
    let w = warnings(&log);
    let first: Vec<_> = w
        .iter()
        .filter(|w| matches!(w, Warning::VisionRejected { .. }))
        .collect();
    assert_eq!(first.len(), 1, "{w:?}");
    assert!(
        matches!(first[0], Warning::VisionRejected { frame, status } if *frame == skipped[0] && !status.usable())
    );
    assert!(first[0].to_string().contains("occluded"), "{}", first[0]);
    assert!(
        w.contains(&Warning::VisionRejectedTotal { frames: rejected }),
        "{w:?}"
    );
}

#[test]
fn occlusion_in_the_calibration_beyond_the_fraction_stops_before_motion() {
    // The hold is 2 s from the first motion cycle, after some 0.1-0.2 s of enabling: an
    // occlusion of 1 s from 0.6 s takes half of its frames.
    let config = with_occlusion(0.6, 1.0);
    let (gw, log) = run(&config, Vec::new());
    let msg = match gw.outcome() {
        Some(Outcome::Faulted(f @ GatewayFault::Law(_))) => f.to_string(),
        other => panic!("expected the calibration to refuse, got {other:?}"),
    };
    assert!(
        msg.contains("controller.vision_calibration_max_invalid_fraction = 0.2"),
        "{msg}"
    );
    // Refused at the end of the hold (motion cycle 1000 of 2 ms), before the trajectory's
    // start (after the 0.5 s ramp, cycle 1250): nothing commanded a motion.
    let last = cycles(&log)
        .iter()
        .filter_map(|c| c.motion_cycle)
        .max()
        .expect("the hold ran");
    assert!((1000..1250).contains(&last), "{last}");
    assert!(gw.stats().vision_rejected > 0);
}

#[test]
fn the_kernel_filters_pass_the_configured_cob_ids_and_every_emcy_only() {
    let plan = testkit::lockstep::in_process_plan(config(), "circle", 0.0);
    let gw = hilgate::run::gateway(&plan).expect("gateway");
    let filters = gw.kernel_filters();
    let pass = |f: &Frame| canbus::filter::matches_any(&filters, f);
    let std = |id: u16| Frame::new(CanId::std(id), &[0; 8]).unwrap();
    // Drive 1's TPDO 1, SDO response, heartbeat; the vision node's TPDO 1 and heartbeat.
    for id in [0x181, 0x581, 0x701, 0x18A, 0x70A] {
        assert!(gw.cob_ids().contains(&id), "{id:03X}");
        assert!(pass(&std(id)), "{id:03X}");
    }
    // Every EMCY, a foreign one included (safety.foreign_emcy decides).
    assert!(pass(&std(0x081)) && pass(&std(0x080 + u16::from(FOREIGN))));
    // The foreign node's heartbeat and TPDO, a configured node's unused COB-ID, extended and
    // remote frames with configured bits: blocked.
    for id in [
        0x700 + u16::from(FOREIGN),
        0x180 + u16::from(FOREIGN),
        0x601,
    ] {
        assert!(!pass(&std(id)), "{id:03X}");
    }
    for f in foreign_frames()
        .into_iter()
        .filter(|f| f.is_remote() || !matches!(f.id(), CanId::Standard(_)))
    {
        assert!(!pass(&f), "{f:?}");
    }
}
