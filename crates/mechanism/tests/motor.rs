//! The servo motor model: eq. 14/15 coefficients and poles with the printed parameters, the
//! ZOH discretisation against the analytic step response of eq. 14 and against a fine RK4
//! integration with load torque, the torque mode, and the screw.

use mechanism::nalgebra::{Matrix3, Matrix3x2, Matrix4, Matrix4x2, Vector2, Vector3, Vector4};
use mechanism::{CurrentLoop, MotorError, MotorParams, MotorState, Screw, TorqueMotorState};

fn paper() -> MotorParams {
    MotorParams::paper()
}

#[test]
fn eq15_coefficients() {
    let m = paper();
    assert!(
        (m.a1().unwrap() + 898.99).abs() < 0.005,
        "a1 {}",
        m.a1().unwrap()
    );
    assert!(
        (m.a2().unwrap() + 18473.8).abs() < 0.05,
        "a2 {}",
        m.a2().unwrap()
    );
    assert!(
        (m.b().unwrap() - 7023.06).abs() < 0.005,
        "b {}",
        m.b().unwrap()
    );
    // Eq. 14 normalised by its leading coefficient gives s^3 - a1 s^2 - a2 s and b.
    let tf = m.transfer_function().unwrap();
    let d0 = tf.denominator[0];
    assert!((tf.denominator[1] / d0 + m.a1().unwrap()).abs() < 1e-9);
    assert!((tf.denominator[2] / d0 + m.a2().unwrap()).abs() < 1e-7);
    assert_eq!(tf.denominator[3], 0.0);
    assert!((tf.numerator / d0 - m.b().unwrap()).abs() < 1e-9);
}

#[test]
fn poles_and_dc_gain_with_the_printed_parameters() {
    let m = paper();
    let p = m.poles().unwrap();
    for (got, want) in p.iter().zip([0.0, -21.04, -877.95]) {
        assert!(
            got.im == 0.0 && (got.re - want).abs() < 0.01,
            "{got} vs {want}"
        );
    }
    // The poles are the eigenvalues of the state-space A.
    let (a, _) = m.state_space().unwrap();
    let mut eig: Vec<f64> = a.complex_eigenvalues().iter().map(|c| c.re).collect();
    eig.sort_by(|x, y| y.partial_cmp(x).unwrap());
    for (e, pole) in eig.iter().zip(p) {
        assert!((e - pole.re).abs() < 1e-6 * (1.0 + e.abs()));
    }
    assert_eq!(format!("{:.3}", m.dc_speed_gain().unwrap()), "0.380");
    assert!((m.dc_speed_gain().unwrap() - 1.0 / m.k_v).abs() < 0.006);
}

/// Analytic step response of eq. 14 (`u = 1` from rest) by partial fractions of
/// `b / (s^2 (s - p1)(s - p2))`: returns `(theta, theta', theta'')`.
fn analytic_step(m: &MotorParams, t: f64) -> Vector3<f64> {
    let b = m.b().unwrap();
    let p = m.poles().unwrap();
    let (p1, p2) = (p[1].re, p[2].re);
    let q = p1 * p2;
    let (c1, c2) = (1.0 / (p1 * p1 * (p1 - p2)), 1.0 / (p2 * p2 * (p2 - p1)));
    let (e1, e2) = ((p1 * t).exp(), (p2 * t).exp());
    Vector3::new(
        b * (t / q + (p1 + p2) / (q * q) + c1 * e1 + c2 * e2),
        b * (1.0 / q + c1 * p1 * e1 + c2 * p2 * e2),
        b * (c1 * p1 * p1 * e1 + c2 * p2 * p2 * e2),
    )
}

#[test]
fn discrete_step_response_matches_eq14() {
    let m = paper();
    for dt in [0.002, 0.001, 0.0001] {
        let dm = m.discretize(dt).unwrap();
        let mut x = MotorState::default();
        let steps = (1.0 / dt) as usize; // 1 s, 21 time constants of the slow pole
        let mut worst: f64 = 0.0;
        for k in 1..=steps {
            dm.step(&mut x, 1.0, 0.0).unwrap();
            let t = k as f64 * dt;
            let want = analytic_step(&m, t);
            let got = m.canonical_state(&x, 0.0).unwrap();
            for i in 0..3 {
                // Relative error. theta'' decays to zero like exp(-21 t), so it is compared
                // relative to max(|theta''|, 1e-3 rad/s^2) (its peak is 7.3 rad/s^2); the
                // floors of theta and theta' (1e-6) never bind after the first step.
                let floor = [1e-6, 1e-6, 1e-3][i];
                let rel = (got[i] - want[i]).abs() / want[i].abs().max(floor);
                worst = worst.max(rel);
            }
        }
        assert!(worst < 1e-9, "dt {dt}: worst relative error {worst}");
    }
}

fn rk4_step(
    a: &Matrix3<f64>,
    b: &Matrix3x2<f64>,
    x: &Vector3<f64>,
    w: &Vector2<f64>,
    h: f64,
) -> Vector3<f64> {
    let f = |x: &Vector3<f64>| a * x + b * w;
    let k1 = f(x);
    let k2 = f(&(x + k1 * (h / 2.0)));
    let k3 = f(&(x + k2 * (h / 2.0)));
    let k4 = f(&(x + k3 * h));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

fn rk4_step4(
    a: &Matrix4<f64>,
    b: &Matrix4x2<f64>,
    x: &Vector4<f64>,
    w: &Vector2<f64>,
    h: f64,
) -> Vector4<f64> {
    let f = |x: &Vector4<f64>| a * x + b * w;
    let k1 = f(x);
    let k2 = f(&(x + k1 * (h / 2.0)));
    let k3 = f(&(x + k2 * (h / 2.0)));
    let k4 = f(&(x + k3 * h));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// Piecewise-constant test inputs (command, load torque) for step k.
fn inputs(k: usize) -> (f64, f64) {
    let t = k as f64;
    (
        100.0 * (0.05 * t).sin() + 30.0 * (0.31 * t).cos(),
        5.0 * (0.07 * t).cos() - 2.0,
    )
}

#[test]
fn discrete_model_with_load_matches_fine_rk4() {
    let m = paper();
    let dt = 0.002;
    let dm = m.discretize(dt).unwrap();
    let (a, b) = m.state_space().unwrap();
    let mut x = MotorState {
        theta: 0.3,
        omega: -2.0,
        current: 1.5,
    };
    let mut xr = x.to_vector();
    // RK4 with h = 2 us: |lambda h| <= 0.002 for the fast pole.
    let sub = 1000;
    for k in 0..500 {
        let (u, tl) = inputs(k);
        dm.step(&mut x, u, tl).unwrap();
        for _ in 0..sub {
            xr = rk4_step(&a, &b, &xr, &Vector2::new(u, tl), dt / sub as f64);
        }
        let xd = x.to_vector();
        for i in 0..3 {
            assert!(
                (xd[i] - xr[i]).abs() <= 1e-9 * xr[i].abs().max(1e-3),
                "step {k} state {i}: {} vs {}",
                xd[i],
                xr[i]
            );
        }
    }
}

#[test]
fn load_torque_decelerates_and_draws_current() {
    // Constant u and load: the speed loop settles with the current carrying the load.
    let m = paper();
    let dm = m.discretize(0.001).unwrap();
    let mut x = MotorState::default();
    for _ in 0..20_000 {
        dm.step(&mut x, 10.0, 2.0).unwrap();
    }
    assert!((x.current - 2.0 / m.torque_constant().unwrap()).abs() < 1e-9);
    let d = m.derivative(&x, 10.0, 2.0).unwrap();
    assert!(d.omega.abs() < 1e-9 && d.current.abs() < 1e-6);
    assert!(x.omega < 10.0 * m.dc_speed_gain().unwrap());
}

#[test]
fn torque_mode_tracks_the_reference() {
    let m = paper();
    let cl = CurrentLoop::default();
    let kt = m.torque_constant().unwrap();
    // Loaded so that the speed settles: the integrator removes the back-EMF error exactly.
    let dm = m.discretize_torque_mode(&cl, 0.0001).unwrap();
    let mut x = TorqueMotorState::default();
    let t_ref = 3.0;
    let mut at_tau = None;
    for k in 1..=200_000 {
        // Load: the reference torque plus viscous friction, so the speed settles at 0.
        let t_load = t_ref + 5.0 * x.omega;
        dm.step(&mut x, t_ref, t_load).unwrap();
        if k == 5 {
            // 0.5 ms = 1 / wc: first-order response reaches 1 - 1/e of the reference.
            at_tau = Some(x.current * kt / t_ref);
        }
    }
    assert!((x.current - t_ref / kt).abs() < 1e-9, "i {}", x.current);
    let r = at_tau.unwrap();
    assert!((r - (1.0 - (-1.0f64).exp())).abs() < 0.01, "63% point {r}");
    // Unloaded, the speed ramps and the back-EMF ramp leaves only a tiny current error.
    let mut x = TorqueMotorState::default();
    for _ in 0..10_000 {
        dm.step(&mut x, t_ref, 0.0).unwrap();
    }
    // Steady ramp: Kic * error = Ktp * dw/dt with dw/dt = Kt i / J.
    let ramp = kt * x.current / m.j; // rad/s^2
    let expected_error = m.k_tp * ramp / m.current_loop_gains(&cl).unwrap().1;
    let error = t_ref / kt - x.current;
    assert!(expected_error > 0.0 && expected_error < 1e-3 * t_ref / kt);
    assert!(
        (error - expected_error).abs() < 1e-6 * expected_error,
        "{error} vs {expected_error}"
    );
}

#[test]
fn torque_mode_discretisation_matches_fine_rk4() {
    let m = paper();
    let cl = CurrentLoop { bandwidth: 2500.0 };
    let dt = 0.002;
    let dm = m.discretize_torque_mode(&cl, dt).unwrap();
    let (a, b) = m.torque_mode_state_space(&cl).unwrap();
    let mut x = TorqueMotorState::default();
    let mut xr = x.to_vector();
    // RK4 with h = 2 us: |lambda h| <= 0.006 for the current-loop poles.
    let sub = 1000;
    for k in 0..200 {
        let (u, tl) = inputs(k);
        let t_ref = u * 0.05;
        dm.step(&mut x, t_ref, tl).unwrap();
        for _ in 0..sub {
            xr = rk4_step4(&a, &b, &xr, &Vector2::new(t_ref, tl), dt / sub as f64);
        }
        let xd = x.to_vector();
        for i in 0..4 {
            assert!(
                (xd[i] - xr[i]).abs() <= 1e-9 * xr[i].abs().max(1e-3),
                "step {k} state {i}: {} vs {}",
                xd[i],
                xr[i]
            );
        }
    }
    let dx = m.torque_mode_derivative(&cl, &x, 1.0, 0.0).unwrap();
    let want = a * x.to_vector() + b * Vector2::new(1.0, 0.0);
    assert!((dx.to_vector() - want).norm() < 1e-9 * want.norm());
}

#[test]
fn canonical_state_round_trip() {
    let m = paper();
    let x = MotorState {
        theta: 1.0,
        omega: 2.0,
        current: 3.0,
    };
    let c = m.canonical_state(&x, 0.7).unwrap();
    let back = m.state_from_canonical(&c, 0.7).unwrap();
    assert!((back.to_vector() - x.to_vector()).norm() < 1e-12);
    // x3 = theta'' obeys eq. 15 with the T_load = 0 model: x3' = a1 x3 + a2 x2 + b u.
    let d = m.derivative(&x, 5.0, 0.0).unwrap();
    let x3dot = m.torque_constant().unwrap() * d.current / m.j;
    let eq15 = m.a1().unwrap() * c[2] + m.a2().unwrap() * c[1] + m.b().unwrap() * 5.0;
    let c = m.canonical_state(&x, 0.0).unwrap();
    let eq15_unloaded = m.a1().unwrap() * c[2] + m.a2().unwrap() * c[1] + m.b().unwrap() * 5.0;
    assert!((x3dot - eq15_unloaded).abs() < 1e-9 * eq15_unloaded.abs());
    assert!((eq15 - eq15_unloaded).abs() > 0.0);
}

#[test]
fn screw_relations() {
    let s = Screw::default();
    let m = paper();
    let t = s.load_torque(1000.0).unwrap();
    assert!((t - 1000.0 * 0.004 / (2.0 * std::f64::consts::PI * 0.9)).abs() < 1e-12);
    assert!((s.force(t).unwrap() - 1000.0).abs() < 1e-9);
    let kc = s.kc(m.torque_constant().unwrap()).unwrap();
    assert!((kc - 7.0e-4).abs() < 0.05e-4, "Kc {kc}");
    let ideal = Screw::new(0.004, 1.0).unwrap();
    assert!((ideal.load_torque(1.0).unwrap() - 6.366e-4).abs() < 1e-7);
    assert!((ideal.reflected_mass(m.j).unwrap() / 7.8e5 - 1.0).abs() < 0.01);
}

#[test]
fn invalid_parameters_and_inputs() {
    let m = paper();
    assert!(matches!(
        m.discretize(0.0),
        Err(MotorError::InvalidStep { .. })
    ));
    assert!(matches!(
        m.discretize(f64::NAN),
        Err(MotorError::InvalidStep { .. })
    ));
    let bad = MotorParams { l_p: -1.0, ..m };
    assert!(matches!(
        bad.discretize(0.001),
        Err(MotorError::InvalidParameter {
            param: mechanism::MotorParam::Lp,
            ..
        })
    ));
    assert!(matches!(
        m.discretize_torque_mode(&CurrentLoop { bandwidth: 0.0 }, 0.001),
        Err(MotorError::InvalidParameter {
            param: mechanism::MotorParam::Bandwidth,
            ..
        })
    ));
    let dm = m.discretize(0.001).unwrap();
    let mut x = MotorState {
        theta: 1.0,
        omega: 0.0,
        current: 0.0,
    };
    assert!(matches!(
        dm.step(&mut x, f64::NAN, 0.0),
        Err(MotorError::NonFinite { .. })
    ));
    assert!(matches!(
        dm.step(&mut x, 0.0, f64::INFINITY),
        Err(MotorError::NonFinite { .. })
    ));
    assert_eq!(x.theta, 1.0, "state untouched on error");
    assert!(Screw::new(0.004, 1.2).is_err());
    assert!(Screw::new(-0.004, 0.9).is_err());
    assert!(Screw::default().load_torque(f64::NAN).is_err());
    assert!(Screw::default().kc(0.0).is_err());
}
