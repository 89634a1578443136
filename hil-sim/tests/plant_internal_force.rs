//! Paper section 3.1: with a small kinematic error, four chains in position control fight
//! each other and build up large internal forces; chain 4 in force (torque) mode does not.
//!
//! The internal force is the component `n . F` of the chain forces along the null space `n`
//! of `J^T` (it produces no motion); `F - n (n . F)` is what the motion (here: gravity) needs.

mod plant_support;

use core::f64::consts::PI;

use hil_sim::plant::{Chain, DriveInput, Plant};
use mechanism::Pose;
use plant_support::{CYCLE_US, KP, nominal_angles, position_loop, quiet_config};

const POSITION: [Chain; 3] = [Chain::One, Chain::Two, Chain::Three];

/// Seconds over which the targets move from the assembled motor angles to the nominal ones
/// (and chain 4's force ramps in), with a smooth (cosine) profile: slowly compared with the
/// torque-mode rotor's swing on its chain (0.8 Hz, practically undamped with the paper's
/// `J`), so as not to excite it.
const RAMP_S: f64 = 8.0;
/// Total run and the window at its end over which the forces are taken (s).
const RUN_S: f64 = 10.0;
const WINDOW_S: f64 = 1.0;

/// Largest internal force `|n . F|` and largest `|F_i - F_motion,i|` (N) over the last second
/// of a hold at the zero pose, with the geometry error `err_mm`, chain 4 either in position
/// control (`f4 = None`) or in torque mode holding `f4` newtons. The position targets are the
/// nominal inverse kinematics, as the gateway would command.
fn hold(err_mm: [f64; 4], f4: Option<f64>) -> (f64, f64) {
    let mut config = quiet_config();
    config.simulation.perturbation.geometry_error_mm = err_mm;
    let mut plant = Plant::new(&config).expect("plant");
    let nominal = nominal_angles(&config, &Pose::ZERO);
    let start = Chain::ALL.map(|c| plant.drive(c).position_rad);
    let screw = config.screw();
    let (mut internal, mut excess) = (0.0f64, 0.0f64);
    let cycles = (RUN_S * 1e6) as u64 / CYCLE_US;
    for k in 0..cycles {
        let t = (k * CYCLE_US) as f64 * 1e-6;
        let ramp = if t < RAMP_S {
            0.5 * (1.0 - (PI * t / RAMP_S).cos())
        } else {
            1.0
        };
        let targets = [0, 1, 2, 3].map(|i| start[i] + ramp * (nominal[i] - start[i]));
        match f4 {
            None => position_loop(&mut plant, &Chain::ALL, &targets, KP),
            Some(f) => {
                position_loop(&mut plant, &POSITION, &targets, KP);
                let nm = screw.load_torque(ramp * f).expect("finite");
                plant
                    .set_drive_input(Chain::Four, DriveInput::Torque { nm })
                    .expect("finite");
            }
        }
        plant.advance_by(CYCLE_US).expect("plant runs");
        if t >= RUN_S - WINDOW_S {
            let lambda = plant.internal_force().expect("regular pose");
            let n = mechanism::internal_force_direction(&plant.jacobian()).expect("regular");
            internal = internal.max(lambda.abs());
            excess = excess.max((n * lambda).amax());
        }
    }
    let pose = plant.pose();
    assert!(pose.y.abs() < 1e-3 && pose.z.abs() < 1e-3, "{pose:?}");
    (internal, excess)
}

#[test]
fn four_position_chains_build_up_internal_forces() {
    for err in [[0.0, 0.0, 0.0, 0.1], [0.1, -0.1, 0.1, 0.1]] {
        let (all_pos, all_pos_excess) = hold(err, None);
        let (force_mode, force_mode_excess) = hold(err, Some(10.0));
        let ratio = all_pos / force_mode;
        println!(
            "geometry error {err:?} mm: internal force |n.F| with 4 chains in position \
             control {all_pos:.1} N (max |F_i - F_motion,i| {all_pos_excess:.1} N); chain 4 \
             in torque mode at 10 N: {force_mode:.1} N ({force_mode_excess:.1} N); ratio \
             {ratio:.1}"
        );
        assert!(ratio >= 10.0, "ratio {ratio}");
    }
}

#[test]
fn without_geometry_error_position_control_builds_little_preload() {
    let (internal, _) = hold([0.0; 4], None);
    println!("no geometry error, 4 chains in position control: |n.F| = {internal:.2} N");
    assert!(internal < 20.0, "{internal}");
}
