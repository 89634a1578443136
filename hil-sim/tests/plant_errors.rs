//! Typed errors: leaving the workspace names the chain and the time; non-finite inputs and
//! going back in time are refused without a change; a failure is latched; an integration
//! that would be unstable is refused at construction. The plant never holds a NaN.

mod plant_support;

use core::f64::consts::PI;

use hil_sim::plant::{Chain, DriveInput, Plant, PlantError};
use mechanism::Pose;
use mechanism::nalgebra::Vector3;
use plant_support::{CYCLE_US, config, quiet_config};

#[test]
fn driving_out_of_the_workspace_names_the_chain_and_the_time() {
    let c = quiet_config();
    let g = c.geometry_si();
    let mut plant = Plant::new(&c).expect("plant");
    // All four chains move the platform along +y at 0.2 m/s: leg 1 (offset y + R - r)
    // reaches the horizontal at y = 150 mm.
    let rate = Vector3::new(0.2, 0.0, 0.0);
    let mut failure = None;
    for k in 0..1000u64 {
        let t = (k * CYCLE_US) as f64 * 1e-6;
        let pose = Pose::new((0.2 * t).min(0.149), 0.0, 0.0);
        let j = g.jacobian(&pose).expect("commanded pose inside");
        let w = j * rate * (2.0 * PI / g.pitch);
        for ch in Chain::ALL {
            plant
                .set_drive_input(
                    ch,
                    DriveInput::Velocity {
                        rad_s: w[ch.index()],
                    },
                )
                .unwrap();
        }
        if let Err(e) = plant.advance_by(CYCLE_US) {
            failure = Some(e);
            break;
        }
    }
    let e = failure.expect("the platform leaves the workspace");
    println!("{e}");
    match e {
        PlantError::OutOfWorkspace {
            chain,
            t_us,
            offset_m,
            leg_length_m,
        } => {
            assert_eq!(chain, 1);
            assert!(offset_m >= leg_length_m);
            assert!(t_us > 500_000 && t_us < 2_000_000, "{t_us}");
            assert!(e.to_string().contains("chain 1"));
        }
        other => panic!("expected OutOfWorkspace, got {other:?}"),
    }
    // The state is the last good one, finite; the failure is latched.
    let s = plant.state();
    assert!(s.bits().iter().all(|b| f64::from_bits(*b).is_finite()));
    assert!(plant.pose().y > 0.14, "{:?}", plant.pose());
    assert_eq!(plant.advance_by(CYCLE_US), Err(e));
    assert_eq!(plant.step(), Err(e));
    assert_eq!(plant.failure(), Some(e));
}

#[test]
fn non_finite_inputs_are_refused_without_a_change() {
    let mut plant = Plant::new(&config()).expect("plant");
    plant
        .set_drive_input(Chain::Two, DriveInput::Velocity { rad_s: 1.0 })
        .unwrap();
    let before = plant.state();
    let e = plant
        .set_drive_input(Chain::Two, DriveInput::Torque { nm: f64::NAN })
        .unwrap_err();
    assert!(
        matches!(e, PlantError::NonFiniteInput { chain: 2, .. }),
        "{e:?}"
    );
    assert_eq!(
        plant.drive_input(Chain::Two),
        DriveInput::Velocity { rad_s: 1.0 }
    );
    let e = plant
        .set_external_wrench(Vector3::new(0.0, f64::INFINITY, 0.0))
        .unwrap_err();
    assert!(
        matches!(e, PlantError::NonFiniteInput { chain: 0, .. }),
        "{e:?}"
    );
    assert_eq!(plant.state(), before);
}

#[test]
fn time_only_moves_forward_on_the_sub_step_grid() {
    let mut plant = Plant::new(&config()).expect("plant");
    plant.advance_to(1050).unwrap();
    assert_eq!(plant.now_us(), 1000);
    assert_eq!(plant.clock_us(), 1050);
    assert_eq!(plant.steps(), 10);
    let e = plant.advance_to(1000).unwrap_err();
    assert_eq!(
        e,
        PlantError::TimeWentBackwards {
            now_us: 1050,
            requested_us: 1000
        }
    );
    plant.advance_by(50).unwrap();
    assert_eq!(plant.now_us(), 1100);
    plant.step().unwrap();
    assert_eq!(plant.now_us(), 1200);
    assert!(plant.failure().is_none());
}

#[test]
fn a_sub_step_too_long_for_the_chain_stiffness_is_refused() {
    let mut c = config();
    c.simulation.chain.stiffness_n_per_m = 5e9;
    let e = Plant::new(&c).unwrap_err();
    println!("{e}");
    assert!(matches!(e, PlantError::Unstable { .. }), "{e:?}");
    assert!(e.to_string().contains("stiffness_n_per_m"), "{e}");

    let mut c = config();
    c.simulation.friction.tanh_width_m_s = 1e-5;
    c.simulation.friction.coulomb_n = [1000.0; 4];
    let e = Plant::new(&c).unwrap_err();
    assert!(matches!(e, PlantError::Unstable { .. }), "{e:?}");
}

#[test]
fn an_initial_pose_outside_the_workspace_is_refused() {
    let e = Plant::at_pose(&config(), Pose::from_mm_deg(400.0, 0.0, 0.0)).unwrap_err();
    assert!(matches!(e, PlantError::InitialPose(_)), "{e:?}");
}
