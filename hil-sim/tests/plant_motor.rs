//! The simulated drive follows eq. 14: the decoupled motor (a single `DriveMotor`, no load)
//! against the analytic response of the transfer function, computed here independently by
//! partial fractions from the raw parameters.

use hil_sim::plant::{DriveInput, DriveMotor, DriveMotorParams, DriveRegime};
use mechanism::nalgebra::{Complex, Vector3};
use mechanism::{CurrentLoop, MotorParams};

const DT: f64 = 100e-6;
/// The paper's printed rotor inertia (kg m^2), close to but not `1 / pi`.
#[allow(clippy::approx_constant)]
const J_PAPER: f64 = 0.318;

fn params(actual: MotorParams) -> DriveMotorParams {
    DriveMotorParams {
        nominal: MotorParams::paper(),
        actual,
        current_loop: CurrentLoop { bandwidth: 2000.0 },
        brake_when_disabled: false,
        quick_stop_decel_rad_s2: 1000.0,
    }
}

fn motor() -> DriveMotor {
    DriveMotor::new(&params(MotorParams::paper()), DT).expect("valid drive")
}

/// Eq. 15's coefficients and the two non-zero poles, from the printed parameters.
struct Analytic {
    b: f64,
    p1: f64,
    p2: f64,
    kv: f64,
}

impl Analytic {
    fn paper() -> Self {
        let (kpre, kv, ka, ki, ktp, rp, lp, j): (f64, f64, f64, f64, f64, f64, f64, f64) =
            (11.0, 2.6, 2.0, 2.6, 0.67, 3.7, 0.0099, J_PAPER);
        let a1 = -(rp + ka * ki) / lp;
        let a2 = -1.5 * ktp * (ktp + ka * kv * kpre) / (lp * j);
        let b = 1.5 * ktp * ka * kpre / (lp * j);
        // s^2 - a1 s - a2 = 0.
        let disc = (a1 * a1 + 4.0 * a2).sqrt();
        Self {
            b,
            p1: 0.5 * (a1 + disc),
            p2: 0.5 * (a1 - disc),
            kv,
        }
    }

    /// `(theta, w, theta'')` for the step `u = u0` from rest at `t = 0`:
    /// `theta(s) = b u0 / (s^2 (s - p1)(s - p2))`.
    fn step(&self, u0: f64, t: f64) -> Vector3<f64> {
        let (p1, p2, k) = (self.p1, self.p2, self.b * u0);
        let (e1, e2) = ((p1 * t).exp(), (p2 * t).exp());
        let theta = k
            * ((p1 + p2) / (p1 * p2).powi(2)
                + t / (p1 * p2)
                + e1 / (p1 * p1 * (p1 - p2))
                + e2 / (p2 * p2 * (p2 - p1)));
        let w = k * (1.0 / (p1 * p2) + e1 / (p1 * (p1 - p2)) + e2 / (p2 * (p2 - p1)));
        let acc = k * (e1 / (p1 - p2) + e2 / (p2 - p1));
        Vector3::new(theta, w, acc)
    }

    /// `(theta, w)` for `u = u0 sin(om t)` from rest at `t = 0`, by residues of
    /// `G(s) u0 om / (s^2 + om^2)`, `G(s) = b / (s (s - p1)(s - p2))`.
    fn sine(&self, u0: f64, om: f64, t: f64) -> (f64, f64) {
        let (p1, p2, b) = (self.p1, self.p2, self.b);
        let s = Complex::new(0.0, om);
        let g = b / (s * (s - p1) * (s - p2));
        let rot = Complex::new(0.0, om * t).exp();
        let mut theta = b / (p1 * p2 * om) + (g * rot).im;
        let mut w = om * (g * rot).re;
        for (pk, po) in [(p1, p2), (p2, p1)] {
            let c = b * om * (pk * t).exp() / ((pk - po) * (pk * pk + om * om));
            theta += c / pk;
            w += c;
        }
        (u0 * theta, u0 * w)
    }
}

#[test]
fn poles_are_those_of_the_printed_parameters() {
    let a = Analytic::paper();
    assert!((a.p1 + 21.04).abs() < 0.01, "{}", a.p1);
    assert!((a.p2 + 877.95).abs() < 0.01, "{}", a.p2);
}

#[test]
fn velocity_step_matches_eq14() {
    let an = Analytic::paper();
    let w_ref = 10.0;
    let u0 = an.kv * w_ref;
    let mut m = motor();
    m.set_input(DriveInput::Velocity { rad_s: w_ref }).unwrap();
    assert_eq!(m.regime(), DriveRegime::SpeedLoop);
    let steps = 20_000; // 2 s: 40 time constants of the slow pole
    let mut max_err = Vector3::zeros();
    let mut scale = Vector3::zeros();
    for k in 1..=steps {
        m.step(0.0, 0.0).unwrap();
        let t = k as f64 * DT;
        let want = an.step(u0, t);
        let kt = 1.5 * 0.67;
        let got = Vector3::new(m.theta(), m.omega(), kt * m.current() / J_PAPER);
        for i in 0..3 {
            max_err[i] = f64::max(max_err[i], (got[i] - want[i]).abs());
            scale[i] = f64::max(scale[i], want[i].abs());
        }
    }
    let rel = max_err.component_div(&scale);
    println!("velocity step: max error / max |response| (theta, w, theta'') = {rel:?}");
    assert!(rel.max() < 1e-3, "{rel:?}");
    // The speed settles at the DC gain b / (-a2) of eq. 14 times u0 (about 1 / Kv).
    let dc = an.b / (an.p1 * an.p2) * u0;
    assert!((m.omega() - dc).abs() < 1e-6 * dc, "{} vs {dc}", m.omega());
}

fn sine_case(hz: f64, periods: f64) -> (f64, f64) {
    let an = Analytic::paper();
    let om = 2.0 * core::f64::consts::PI * hz;
    let amp = 20.0; // rad/s
    let u0 = an.kv * amp;
    let mut m = motor();
    let steps = (periods / hz / DT).round() as usize;
    let (mut err_theta, mut err_w, mut max_theta, mut max_w) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..steps {
        // The target sampled at the middle of the sub-step and held over it.
        let t_mid = (k as f64 + 0.5) * DT;
        m.set_input(DriveInput::Velocity {
            rad_s: amp * (om * t_mid).sin(),
        })
        .unwrap();
        m.step(0.0, 0.0).unwrap();
        let t = (k + 1) as f64 * DT;
        let (theta, w) = an.sine(u0, om, t);
        err_theta = err_theta.max((m.theta() - theta).abs());
        err_w = err_w.max((m.omega() - w).abs());
        max_theta = max_theta.max(theta.abs());
        max_w = max_w.max(w.abs());
    }
    (err_theta / max_theta, err_w / max_w)
}

#[test]
fn velocity_sine_matches_eq14_including_the_transient() {
    // The paper's circle (0.5 Hz) and a fast one (20 Hz, past both poles).
    for (hz, periods) in [(0.5, 4.0), (5.0, 6.0), (20.0, 10.0)] {
        let (rel_theta, rel_w) = sine_case(hz, periods);
        println!(
            "velocity sine {hz} Hz over {periods} periods: max error / amplitude: \
             theta {rel_theta:.2e}, w {rel_w:.2e}"
        );
        assert!(
            rel_theta < 1e-3 && rel_w < 1e-3,
            "{hz} Hz: {rel_theta} {rel_w}"
        );
    }
}

#[test]
fn speed_loop_zoh_is_the_mechanism_crates_discretisation() {
    let m = motor();
    let reference = MotorParams::paper().discretize(DT).unwrap();
    let (speed, _, _) = m.discrete_models();
    for r in 0..3 {
        for c in 0..3 {
            let (a, b) = (speed.ad[(r, c)], reference.ad[(r, c)]);
            assert!(
                (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                "ad[{r},{c}] {a} vs {b}"
            );
        }
        for c in 0..2 {
            let (a, b) = (speed.bd[(r, c)], reference.bd[(r, c)]);
            assert!(
                (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                "bd[{r},{c}] {a} vs {b}"
            );
        }
    }
}

#[test]
fn disturbance_enters_theta_triple_dot_as_in_eq16() {
    // Eq. 16: x3' = a1 x3 + a2 x2 + b u + d. A constant d is the same as u + d / b.
    let an = Analytic::paper();
    let (w_ref, d) = (5.0, 1500.0);
    let mut with_d = motor();
    let mut shifted = motor();
    with_d
        .set_input(DriveInput::Velocity { rad_s: w_ref })
        .unwrap();
    shifted
        .set_input(DriveInput::Velocity {
            rad_s: w_ref + d / (an.b * an.kv),
        })
        .unwrap();
    for _ in 0..20_000 {
        with_d.step(0.0, d).unwrap();
        shifted.step(0.0, 0.0).unwrap();
    }
    let (a, b) = (with_d.state(), shifted.state());
    assert!((a - b).norm() < 1e-9 * b.norm(), "{a:?} vs {b:?}");
    // Steady speed -(b u + d) / a2 (p1 p2 = -a2).
    let want = (an.b * an.kv * w_ref + d) / (an.p1 * an.p2);
    assert!(
        (with_d.omega() - want).abs() < 1e-6 * want,
        "{} vs {want}",
        with_d.omega()
    );
}

#[test]
fn torque_mode_tracks_the_reference_through_the_nominal_kt() {
    // True Ktp 5 % low: the drive converts with the nominal Kt, so the torque is 5 % low.
    let nominal = MotorParams::paper();
    let actual = MotorParams {
        k_tp: nominal.k_tp * 0.95,
        r_p: nominal.r_p * 1.1,
        ..nominal
    };
    let mut m = DriveMotor::new(&params(actual), DT).unwrap();
    m.set_input(DriveInput::Torque { nm: 0.5 }).unwrap();
    let load = 0.2; // N m, constant
    for _ in 0..2000 {
        m.step(load, 0.0).unwrap();
    }
    // The rotor accelerates with (torque - load) / J ...
    let before = m.omega();
    m.step(load, 0.0).unwrap();
    let acc = (m.omega() - before) / DT;
    assert!((acc - (m.torque() - load) / actual.j).abs() < 1e-3, "{acc}");
    // ... and the current lags the reference by the back-EMF ramp, Ktp w' / Kic, with the
    // drive's (nominal) Kic = Rp wc.
    let i_ref = 0.5 / (1.5 * nominal.k_tp);
    let lag = actual.k_tp * acc / (nominal.r_p * 2000.0);
    assert!(
        (m.current() - (i_ref - lag)).abs() < 1e-7,
        "{} vs {i_ref} - {lag}",
        m.current()
    );
    let want_torque = 1.5 * actual.k_tp * (i_ref - lag);
    assert!(
        (m.torque() - want_torque).abs() < 1e-6,
        "{} vs {want_torque}",
        m.torque()
    );
}

#[test]
fn quick_stop_ramps_the_speed_to_zero() {
    let mut m = motor();
    m.set_input(DriveInput::Velocity { rad_s: 100.0 }).unwrap();
    for _ in 0..10_000 {
        m.step(0.0, 0.0).unwrap();
    }
    let w0 = m.omega();
    assert!(w0 > 95.0, "{w0}");
    m.set_input(DriveInput::QuickStop).unwrap();
    m.step(0.0, 0.0).unwrap();
    m.set_input(DriveInput::QuickStop).unwrap(); // setting it again does not restart the ramp
    assert!((m.ramp_reference() - (w0 - 1000.0 * DT)).abs() < 1e-9);
    let mut stopped_at = None;
    for k in 0..20_000 {
        m.step(0.0, 0.0).unwrap();
        if stopped_at.is_none() && m.quick_stop_complete() {
            stopped_at = Some(k);
        }
    }
    // The ramp takes w0 / 1000 s; the speed loop lags it by about 1 / 21 s.
    let t = stopped_at.expect("the quick stop completes") as f64 * DT;
    assert!(t > w0 / 1000.0 && t < w0 / 1000.0 + 0.3, "{t}");
    assert!(m.omega().abs() < 1e-3, "{}", m.omega());
}

#[test]
fn disabled_drive_has_no_current_and_brakes_or_coasts() {
    let mut coast = motor();
    coast
        .set_input(DriveInput::Velocity { rad_s: 10.0 })
        .unwrap();
    for _ in 0..5000 {
        coast.step(0.0, 0.0).unwrap();
    }
    let mut braked = DriveMotor::new(
        &DriveMotorParams {
            brake_when_disabled: true,
            ..params(MotorParams::paper())
        },
        DT,
    )
    .unwrap();
    braked
        .set_input(DriveInput::Velocity { rad_s: 10.0 })
        .unwrap();
    for _ in 0..5000 {
        braked.step(0.0, 0.0).unwrap();
    }
    coast.set_input(DriveInput::Disabled).unwrap();
    braked.set_input(DriveInput::Disabled).unwrap();
    assert_eq!(coast.regime(), DriveRegime::Coasting);
    assert_eq!(braked.regime(), DriveRegime::Braked);
    let (w, theta_b) = (coast.omega(), braked.theta());
    for _ in 0..100 {
        coast.step(0.1, 1000.0).unwrap();
        braked.step(0.1, 1000.0).unwrap();
    }
    assert_eq!(coast.current(), 0.0);
    assert_eq!(braked.current(), 0.0);
    assert_eq!(braked.theta(), theta_b);
    assert_eq!(braked.omega(), 0.0);
    // Coasting: only the load torque decelerates the rotor (0.1 N m over 10 ms).
    let want = w - 0.1 / J_PAPER * 100.0 * DT;
    assert!(
        (coast.omega() - want).abs() < 1e-12,
        "{} vs {want}",
        coast.omega()
    );
}

#[test]
fn non_finite_targets_and_loads_are_refused() {
    let mut m = motor();
    assert!(
        m.set_input(DriveInput::Velocity { rad_s: f64::NAN })
            .is_err()
    );
    assert!(
        m.set_input(DriveInput::Torque { nm: f64::INFINITY })
            .is_err()
    );
    assert_eq!(m.input(), DriveInput::Disabled);
    m.set_input(DriveInput::Velocity { rad_s: 1.0 }).unwrap();
    let before = m.state();
    assert!(m.step(f64::NAN, 0.0).is_err());
    assert_eq!(m.state(), before);
}
