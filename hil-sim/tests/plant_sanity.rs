//! Energy and sanity: with no disturbance and no friction the plant settles and does not
//! drift; with no damping at all its energy is conserved; the initial state is an
//! equilibrium with the chains carrying gravity and no internal force.

mod plant_support;

use hil_sim::plant::{Chain, DriveInput, Plant};
use mechanism::nalgebra::Vector3;
use mechanism::{Pose, min_norm};
use plant_support::{CYCLE_US, KP, config, position_loop, quiet_config};

#[test]
fn initial_state_is_a_preload_free_equilibrium() {
    for pose in [Pose::ZERO, Pose::from_mm_deg(30.0, -20.0, 5.0)] {
        let plant = Plant::at_pose(&config(), pose).expect("plant");
        let f = plant.chain_forces();
        // J^T F = G: the chains carry gravity (min-norm share, no internal force).
        let g = plant
            .dynamics()
            .evaluate(&pose, &Vector3::zeros())
            .unwrap()
            .g;
        let want = min_norm(&plant.jacobian(), &g).unwrap();
        assert!((f - want).amax() < 1e-6, "{f:?} vs {want:?}");
        assert!(plant.internal_force().unwrap().abs() < 1e-6);
        assert!(
            plant.pose_acceleration().amax() < 1e-6,
            "{:?}",
            plant.pose_acceleration()
        );
        // Static deflection F / k of each chain.
        let k = plant.chain_compliance().stiffness;
        let defl = plant.nut_positions() - plant.slider_positions();
        assert!((defl - f / k).amax() < 1e-12, "{defl:?}");
    }
}

#[test]
fn held_platform_settles_without_drift() {
    let config = quiet_config();
    let mut plant = Plant::new(&config).expect("plant");
    let targets = Chain::ALL.map(|c| plant.drive(c).position_rad);
    // A 20 ms push of 200 N along y and z, then hands off.
    plant
        .set_external_wrench(Vector3::new(200.0, 200.0, 5.0))
        .unwrap();
    let mut pose_at_1s = Pose::ZERO;
    for k in 0..1500u64 {
        if k == 10 {
            plant.set_external_wrench(Vector3::zeros()).unwrap();
        }
        position_loop(&mut plant, &Chain::ALL, &targets, KP);
        plant.advance_by(CYCLE_US).expect("plant runs");
        if plant.now_us() == 2_000_000 {
            pose_at_1s = plant.pose();
        }
        let s = plant.state();
        assert!(s.bits().iter().all(|b| f64::from_bits(*b).is_finite()));
    }
    let end = plant.pose();
    let qd = plant.pose_velocity();
    let drift = (end.to_vector() - pose_at_1s.to_vector()).amax();
    println!(
        "after 3 s: |qd| = {:.2e}, drift over the last second {drift:.2e}",
        qd.amax()
    );
    assert!(qd.amax() < 1e-9, "{qd:?}");
    assert!(drift < 1e-9, "{drift}");
    // The P loops hold the motor angles they were given.
    for c in Chain::ALL {
        let err = plant.drive(c).position_rad - targets[c.index()];
        assert!(err.abs() < 1e-3, "{c}: {err}");
    }
}

fn undamped_energy_drift(dynamics_update_us: u32) -> f64 {
    let mut config = quiet_config();
    config.simulation.chain.damping_ratio = 0.0;
    config.simulation.dynamics_update_us = dynamics_update_us;
    config.simulation.drive.brake_when_disabled = true;
    let mut plant = Plant::new(&config).expect("plant");
    for c in Chain::ALL {
        plant.set_drive_input(c, DriveInput::Disabled).unwrap();
    }
    // Kick it, then let it ring on its springs against the braked rotors.
    plant
        .set_external_wrench(Vector3::new(500.0, -500.0, 20.0))
        .unwrap();
    plant.advance_to(2_000).unwrap();
    plant.set_external_wrench(Vector3::zeros()).unwrap();
    let e0 = plant.energy().unwrap();
    let reference = e0.total();
    let mut worst = 0.0f64;
    let vibration = e0.mechanism_kinetic + e0.springs;
    for k in 1..=2000u64 {
        plant.advance_to(2_000 + k * 1000).unwrap();
        let e = plant.energy().unwrap();
        assert_eq!(e.rotors, 0.0);
        worst = worst.max((e.total() - reference).abs());
    }
    println!(
        "undamped, dynamics_update_us = {dynamics_update_us}: vibration energy {vibration:.4} J, \
         worst |E - E0| over 2 s {worst:.2e} J"
    );
    worst / vibration
}

#[test]
fn undamped_vibration_conserves_energy() {
    // Exact terms at every sub-step: velocity Verlet's bounded energy error, no drift. With
    // the default window the held terms add a slight numerical dissipation (about 0.5 % of
    // the vibration energy per second, an equivalent damping ratio of 2e-6 against the
    // chains' 0.1).
    let default = config().simulation.dynamics_update_us;
    for (update, tolerance) in [(100, 5e-3), (default, 2e-2)] {
        let rel = undamped_energy_drift(update);
        assert!(rel < tolerance, "update {update}: {rel}");
    }
}

#[test]
fn modes_and_uncertainty_of_the_default_plant() {
    let plant = Plant::new(&config()).expect("plant");
    let m = plant.modes();
    let ch = plant.chain_compliance();
    println!(
        "chain stiffness {:.3e} N/m, damping {:.1} N s/m",
        ch.stiffness, ch.damping
    );
    for j in 0..3 {
        println!(
            "slider-side mode {}: {:.1} rad/s ({:.1} Hz), zeta {:.3}, shape (y, z, beta) {:?}",
            j + 1,
            m.frequencies_rad_s[j],
            m.frequencies_rad_s[j] / (2.0 * core::f64::consts::PI),
            m.damping_ratios[j],
            m.shapes[j].normalize()
        );
    }
    println!("largest damping rate {:.0} 1/s", m.max_damping_rate);
    let r = m.rotors[0];
    println!(
        "rotor on its chain: m_r {:.3e} kg, {:.2} rad/s ({:.3} Hz), zeta {:.2e}",
        r.effective_mass_kg,
        r.frequency_rad_s,
        r.frequency_rad_s / (2.0 * core::f64::consts::PI),
        r.damping_ratio
    );
    let u = plant.motor_uncertainty();
    println!("eq. 15 nominal {:?}", u.nominal);
    println!("eq. 15 true    {:?}", u.actual);
    println!(
        "delta a1 {:.3} 1/s, delta a2 {:.3} 1/s^2, delta b {:.3}",
        u.delta_a1, u.delta_a2, u.delta_b
    );
    println!("initial chain forces {:?} N", plant.chain_forces());
    assert!(m.damping_ratios[0] > 0.099 && m.damping_ratios[0] < 0.101);
    assert!(u.delta_b < 0.0);
}
