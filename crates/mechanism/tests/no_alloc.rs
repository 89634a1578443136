//! The per-cycle functions do not allocate: the counting global allocator of `testkit` (this
//! test binary only) sees zero allocations on the test thread while they run.

use mechanism::nalgebra::{Vector3, Vector4};
use mechanism::{
    CurrentLoop, Dynamics, Geometry, MassProperties, MotorParams, MotorState, Pose, Screw,
    TorqueMotorState, chain4_force_mode, internal_force_direction, min_norm,
};

use testkit::alloc::{Counting, allocations_in, installed};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn per_cycle_functions_do_not_allocate() {
    let geometry = Geometry::default_prototype();
    let dynamics = Dynamics::new(geometry, MassProperties::default()).unwrap();
    let motor = MotorParams::paper();
    let speed = motor.discretize(0.002).unwrap();
    let torque = motor
        .discretize_torque_mode(&CurrentLoop::default(), 0.002)
        .unwrap();
    let screw = Screw::default();
    let mut m = MotorState::default();
    let mut mt = TorqueMotorState::default();

    assert!(installed(), "the counting allocator counts");
    let mut sink = 0.0;
    let n = allocations_in(|| {
        for k in 0..1000 {
            let t = f64::from(k) * 0.002;
            let pose = Pose::from_mm_deg(50.0 * t.cos(), 50.0 * t.sin(), 5.0 * t.sin());
            let qd = Vector3::new(-0.05 * t.sin(), 0.05 * t.cos(), 0.1);
            let cfg = geometry.configure(&pose).unwrap();
            let jd = cfg.jacobian_dot(&qd).unwrap();
            let terms = dynamics.evaluate_at(&cfg, &qd).unwrap();
            let tau = terms
                .inverse_dynamics(&Vector3::new(0.1, 0.2, 0.3))
                .unwrap();
            let f = chain4_force_mode(&terms.jacobian, &tau, 40.0).unwrap();
            let f0 = min_norm(&terms.jacobian, &tau).unwrap();
            let n = internal_force_direction(&terms.jacobian).unwrap();
            let qdd = terms.forward_dynamics_from_forces(&f).unwrap();
            let p = cfg.sliders();
            let back = geometry
                .forward_kinematics(&Vector3::new(p[0], p[1], p[2]))
                .unwrap();
            let kappa = geometry.condition(&cfg.jacobian());
            let tl = screw.load_torque(f[0]).unwrap();
            speed.step(&mut m, 1.0, tl).unwrap();
            torque.step(&mut mt, 0.5, tl).unwrap();
            let angles = geometry.motor_angles(&Vector4::from(p)).unwrap();
            // Errors are Copy values, built without allocating too.
            let err = geometry.configure(&Pose::new(1.0, 0.0, 0.0)).unwrap_err();
            sink += jd[(0, 0)] + f0[0] + n[0] + qdd[0] + back.y + kappa + angles[0];
            sink += err.margin().unwrap_or(0.0);
        }
    });
    assert!(sink.is_finite());
    assert_eq!(n, 0, "allocations in 1000 cycles");
}
