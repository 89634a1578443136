//! The per-cycle path allocates nothing: the counting global allocator of `testkit` around
//! `CycleController::step_trajectory` (trajectory sampling, IK, observers, laws, dynamics,
//! force distribution, chain-4 torque), for every law.

use hilgate::control::{
    ControllerKind, CycleController, CycleInput, CycleSettings, IdentificationSettings,
};
use hilgate::trajectory::{self, CircleSpec, MotionLimits, Trajectory};
use mechanism::{Dynamics, MassProperties, MotorParams, Screw};
use testkit::alloc::{Counting, allocations_in, installed};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn cycle_controller_never_allocates() {
    assert!(installed(), "the counting allocator counts");
    let config = testkit::lockstep::config();
    let geometry = config.geometry_si();
    let plan = trajectory::circle(&geometry, &MotionLimits::default(), &CircleSpec::paper())
        .expect("plan");
    // Every law, and bio and biosat with the online identification (issue 15) on.
    let cases = ControllerKind::ALL.into_iter().map(|k| (k, None)).chain(
        [ControllerKind::Bio, ControllerKind::Biosat]
            .map(|k| (k, Some(IdentificationSettings::default()))),
    );
    for (kind, identification) in cases {
        let settings = CycleSettings {
            kind,
            identification,
            ..CycleSettings::from_config(&config)
        };
        let dynamics = Dynamics::new(geometry, MassProperties::default()).unwrap();
        let mut ctl =
            CycleController::new(dynamics, MotorParams::paper(), Screw::default(), settings)
                .unwrap();
        let dt = settings.cycle_s;
        let pitch = geometry.pitch;
        let mut faults = 0u32;
        let n = allocations_in(|| {
            for k in 0..2000u32 {
                let t = f64::from(k) * dt;
                // "Measured" angles: the reference with a small offset.
                let th = trajectory::slider_jets(&geometry, &plan.sample(t))
                    .map(|s| s.motor_angles(pitch))
                    .unwrap_or_default();
                let input = CycleInput {
                    theta: [th.z[0] + 1e-3, th.z[1] - 1e-3, th.z[2]],
                    omega: (k % 2 == 0).then_some([th.zd[0], th.zd[1], th.zd[2]]),
                    // The rotor's inertia torque: excites the identification.
                    torque_nm: (k % 2 == 0).then_some(
                        [th.zdd[0], th.zdd[1], th.zdd[2]].map(|a| MotorParams::paper().j * a),
                    ),
                    // Every 7th cycle chain 2's TPDO is missing: the prediction alone.
                    missing: [false, k % 7 == 3, false],
                };
                if ctl.step_trajectory(&input, &plan, t + dt).is_err() {
                    faults += 1; // errors are Copy values: no allocation either
                }
            }
        });
        assert_eq!(
            n,
            0,
            "{} (identification {}) allocated {n} times in 2000 cycles",
            kind.name(),
            identification.is_some()
        );
        // The printed law cannot follow (its output is bounded to ~15); the others do.
        if kind != ControllerKind::Paper {
            assert_eq!(faults, 0, "{}", kind.name());
        }
    }
}

/// The law the gateway runs, `control::ControlLaw` (trajectory, vision calibration, the cycle
/// controller, forward kinematics for the log), allocates nothing per cycle either: through the
/// calibration hold with a new vision frame every 10th cycle, the ramp, and the motion.
#[test]
fn the_gateways_law_never_allocates() {
    use hilgate::gateway::{CycleLaw, DriveSample, LawInput, LawOutput, PoseSample};
    let config = testkit::lockstep::config();
    let plan = testkit::lockstep::in_process_plan(config.clone(), "circle", 2.0);
    let mut gw = hilgate::run::gateway(&plan).expect("gateway");
    let law = gw.law_mut();
    let geometry = config.geometry_si();
    let home = geometry
        .inverse_kinematics(&mechanism::Pose::new(0.0, 0.0, 0.0))
        .unwrap();
    let to_rad = std::f64::consts::TAU / geometry.pitch;
    let mut theta: [f64; 4] = std::array::from_fn(|i| home[i] * to_rad);
    let input = |k: u64, theta: &[f64; 4]| LawInput {
        cycle: k,
        drives: std::array::from_fn(|i| DriveSample {
            position_rad: theta[i],
            fresh: true,
            ..DriveSample::default()
        }),
        vision: Some(PoseSample {
            frame: (k / 10) as u16,
            cycle: k,
            ..PoseSample::default()
        }),
        vision_rejected: 0,
    };
    law.start(&input(0, &theta)).expect("start");
    let mut out = LawOutput::default();
    // 2.5 s of calibration, then 2.5 s of the circle's approach and run-in.
    let cycles = 2500u64;
    let mut failed = None;
    let n = allocations_in(|| {
        for k in 0..cycles {
            if let Err(e) = law.compute(&input(k, &theta), &mut out) {
                failed = Some((k, e));
                break;
            }
            // The drives follow perfectly: next cycle they are where the law wanted them.
            for (t, c) in theta.iter_mut().zip(out.chains.iter()) {
                *t = c.theta_d;
            }
        }
    });
    assert!(failed.is_none(), "{failed:?}");
    assert_eq!(n, 0, "ControlLaw allocated {n} times in {cycles} cycles");
    assert!(law.calibration().offsets_m().is_some(), "the hold ended");
    let moved = out.desired_pose.y.hypot(out.desired_pose.z);
    assert!(moved > 1e-3, "in motion by the end: {:?}", out.desired_pose);
}
