//! A model-based observer per chain: estimates `theta, theta', theta''` (and the lumped
//! disturbance `D`) from the applied command and the measured angle (and optionally the
//! measured velocity), predicting to the instant the next command takes effect.
//!
//! Model: eq. 16 with `D` as a random walk, `X = (theta, theta', theta'', D)`,
//!
//! ```text
//! X' = A X + B u + G n,   A = [0 1 0 0; 0 0 1 0; 0 a2 a1 1; 0 0 0 0],   B = (0, 0, b, 0),
//! ```
//!
//! `n = (n_jerk, n_D)` white with densities `q_jerk`, `q_D`. Discretised exactly for the
//! command held over a cycle (zero-order hold: `Phi = exp(A T)`, `Gamma = int exp(A s) B ds`
//! from the exponential of the augmented matrix) and the noise by Van Loan's method (on a
//! sub-interval short against the fastest mode, then doubled: `process_noise`). The
//! steady-state Kalman gain is computed once at construction (iterating the Riccati
//! difference equation to convergence); the per-cycle update is two small matrix-vector
//! products, no allocation.
//!
//! Timing (docs/control.md): in cycle `k` the observer holds the prediction `X(t_k | k-1)`;
//! it corrects it with `theta(t_k)` (sampled by the drive at SYNC `k`), then propagates it
//! through `[t_k, t_{k+1}]` with `u_{k-1}`, the command in effect over that interval. The
//! result `X(t_{k+1} | k)` is the state at the instant `u_k` takes effect; it is the
//! controller's input and the next cycle's prior.

use mechanism::MotorParams;
use mechanism::nalgebra::{Matrix1, Matrix2, Matrix4, SMatrix, Vector4};

use super::error::ControlError;

/// Noise model and options of the observer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverSettings {
    /// Standard deviation of the measured angle (rad). A 17-bit encoder's quantisation is
    /// `2 pi / 2^17 / sqrt(12) = 1.4e-5 rad`.
    pub position_noise_rad: f64,
    /// Standard deviation of the measured velocity (rad/s), when it is used.
    pub velocity_noise_rad_s: f64,
    /// Density of the white noise on `theta'''` ((rad/s^3)^2 s): unmodelled fast
    /// disturbance. The paper's `d = 2000 rand` held 1 ms has a variance of `2000^2 / 12`,
    /// i.e. a density of about `3.3e5 * 1e-3 = 333`.
    pub jerk_noise_density: f64,
    /// Density of the random walk of `D` ((rad/s^3)^2 / s): how fast the lumped disturbance
    /// may drift. The default, 1e6, treats `D` as slowly varying (the paper's Assumption 1)
    /// and leaves its fast part to the law (docs/control.md).
    pub disturbance_density: f64,
    /// Estimate `D` (otherwise the model has three states and `D = 0`).
    pub estimate_disturbance: bool,
}

impl Default for ObserverSettings {
    /// Tuned on the paper's setup (docs/control.md): 17-bit encoder, `d = 2000 rand` held
    /// 1 ms, `D` estimated.
    fn default() -> Self {
        Self {
            position_noise_rad: 1.4e-5,
            velocity_noise_rad_s: 0.05,
            jerk_noise_density: 333.0,
            disturbance_density: 1e6,
            estimate_disturbance: true,
        }
    }
}

impl ObserverSettings {
    fn validate(&self) -> Result<(), ControlError> {
        for (what, value) in [
            ("observer position noise", self.position_noise_rad),
            ("observer velocity noise", self.velocity_noise_rad_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::InvalidParameter { what, value });
            }
        }
        for (what, value) in [
            ("observer jerk noise density", self.jerk_noise_density),
            ("observer disturbance density", self.disturbance_density),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ControlError::InvalidParameter { what, value });
            }
        }
        Ok(())
    }
}

/// The observer's estimate of the state at the instant the next command takes effect.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObserverEstimate {
    /// `theta` (rad).
    pub theta: f64,
    /// `theta'` (rad/s).
    pub omega: f64,
    /// `theta''` (rad/s^2).
    pub alpha: f64,
    /// Lumped disturbance `D` (rad/s^3; 0 when not estimated).
    pub disturbance: f64,
    /// The angle innovation of the last correction, measurement minus prediction (rad).
    pub innovation: f64,
}

/// One chain's observer (module doc). `Copy`, no heap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainObserver {
    phi: Matrix4<f64>,
    gamma: Vector4<f64>,
    /// Gain for the angle alone.
    gain_position: Vector4<f64>,
    /// Gain for angle and velocity.
    gain_both: SMatrix<f64, 4, 2>,
    x: Vector4<f64>,
    innovation: f64,
    started: bool,
}

impl ChainObserver {
    /// An observer for the nominal drive `motor` (eq. 15) at the cycle time `dt` (s).
    ///
    /// # Errors
    /// [`ControlError::InvalidParameter`] for invalid settings or `dt`,
    /// [`ControlError::Motor`] for invalid motor parameters,
    /// [`ControlError::ObserverDesign`] if the Riccati iteration does not converge.
    pub fn new(
        motor: &MotorParams,
        dt: f64,
        settings: &ObserverSettings,
    ) -> Result<Self, ControlError> {
        motor.validate()?;
        settings.validate()?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::InvalidParameter {
                what: "cycle time",
                value: dt,
            });
        }
        let (a1, a2, b) = (motor.a1()?, motor.a2()?, motor.b()?);
        let coupling = if settings.estimate_disturbance {
            1.0
        } else {
            0.0
        };
        #[rustfmt::skip]
        let a = Matrix4::new(
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 1.0, 0.0,
            0.0, a2, a1, coupling,
            0.0, 0.0, 0.0, 0.0,
        );
        let bv = Vector4::new(0.0, 0.0, b, 0.0);

        // Zero-order hold: exp([[A, B], [0, 0]] T).
        let mut aug = SMatrix::<f64, 5, 5>::zeros();
        aug.fixed_view_mut::<4, 4>(0, 0).copy_from(&(a * dt));
        aug.fixed_view_mut::<4, 1>(0, 4).copy_from(&(bv * dt));
        let e = aug.exp();
        let phi: Matrix4<f64> = e.fixed_view::<4, 4>(0, 0).into_owned();
        let gamma: Vector4<f64> = e.fixed_view::<4, 1>(0, 4).into_owned();

        let q_d = if settings.estimate_disturbance {
            settings.disturbance_density
        } else {
            0.0
        };
        let qc = Matrix4::from_diagonal(&Vector4::new(0.0, 0.0, settings.jerk_noise_density, q_d));
        let mut qd = process_noise(&a, &qc, dt, motor_spectral_radius(a1, a2));
        if !settings.estimate_disturbance {
            // Exactly zero, so the decoupled D state keeps zero covariance.
            for i in 0..4 {
                qd[(3, i)] = 0.0;
                qd[(i, 3)] = 0.0;
            }
        }

        let c1 = SMatrix::<f64, 1, 4>::new(1.0, 0.0, 0.0, 0.0);
        let r1 = Matrix1::new(settings.position_noise_rad.powi(2));
        let gain_position: Vector4<f64> = steady_state_gain(&phi, &qd, &c1, &r1)?;
        #[rustfmt::skip]
        let c2 = SMatrix::<f64, 2, 4>::new(
            1.0, 0.0, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0,
        );
        let r2 = Matrix2::new(
            settings.position_noise_rad.powi(2),
            0.0,
            0.0,
            settings.velocity_noise_rad_s.powi(2),
        );
        let gain_both = steady_state_gain(&phi, &qd, &c2, &r2)?;
        Ok(Self {
            phi,
            gamma,
            gain_position,
            gain_both,
            x: Vector4::zeros(),
            innovation: 0.0,
            started: false,
        })
    }

    /// Forgets the state; the next [`ChainObserver::update`] starts from its measurement.
    pub fn reset(&mut self) {
        self.started = false;
        self.x = Vector4::zeros();
        self.innovation = 0.0;
    }

    /// Starts at the angle `theta` at rest (`theta' = theta'' = D = 0`).
    pub fn start_at(&mut self, theta: f64) {
        self.x = Vector4::new(theta, 0.0, 0.0, 0.0);
        self.started = true;
    }

    /// The steady-state gain for the angle alone (for inspection).
    #[must_use]
    pub fn gain(&self) -> Vector4<f64> {
        self.gain_position
    }

    /// One cycle (module doc): corrects with the angle `theta` (rad) measured at `t_k` (and
    /// the velocity `omega` rad/s if given), propagates to `t_{k+1}` with `u_applied`, the
    /// command in effect over `[t_k, t_{k+1}]`, and returns the prediction at `t_{k+1}`.
    /// The first call (or the first after [`ChainObserver::reset`]) starts at the
    /// measurement at rest.
    ///
    /// Non-finite inputs are the caller's to reject; should the state become non-finite it
    /// restarts at the measurement.
    pub fn update(&mut self, theta: f64, omega: Option<f64>, u_applied: f64) -> ObserverEstimate {
        if !self.started {
            self.x = Vector4::new(theta, omega.unwrap_or(0.0), 0.0, 0.0);
            self.started = true;
        }
        let innovation = theta - self.x[0];
        match omega {
            Some(w) => {
                let nu = mechanism::nalgebra::Vector2::new(innovation, w - self.x[1]);
                self.x += self.gain_both * nu;
            }
            None => self.x += self.gain_position * innovation,
        }
        self.x = self.phi * self.x + self.gamma * u_applied;
        if !self.x.iter().all(|v| v.is_finite()) {
            self.x = Vector4::new(theta, 0.0, 0.0, 0.0);
        }
        self.innovation = innovation;
        self.estimate()
    }

    /// A cycle without a measurement (the angle's TPDO missed it): propagates to `t_{k+1}`
    /// with `u_applied` alone, as [`ChainObserver::update`] does after its correction, and
    /// returns the prediction; the innovation is 0 (nothing was measured). Call it only on a
    /// started observer ([`ChainObserver::started`]); an unstarted one stays where it is.
    pub fn predict(&mut self, u_applied: f64) -> ObserverEstimate {
        if self.started {
            let x = self.phi * self.x + self.gamma * u_applied;
            if x.iter().all(|v| v.is_finite()) {
                self.x = x;
            }
        }
        self.innovation = 0.0;
        self.estimate()
    }

    /// Whether the observer has a state: started by [`ChainObserver::start_at`] or the first
    /// [`ChainObserver::update`], until [`ChainObserver::reset`].
    #[must_use]
    pub fn started(&self) -> bool {
        self.started
    }

    /// The current prediction (after the last [`ChainObserver::update`]).
    #[must_use]
    pub fn estimate(&self) -> ObserverEstimate {
        ObserverEstimate {
            theta: self.x[0],
            omega: self.x[1],
            alpha: self.x[2],
            disturbance: self.x[3],
            innovation: self.innovation,
        }
    }
}

/// The largest `|lambda|` of the motor block `[[0, 1], [a2, a1]]` of `A` (1/s), the roots of
/// `s^2 - a1 s - a2 = 0` (eq. 15): the rate of the fastest mode.
fn motor_spectral_radius(a1: f64, a2: f64) -> f64 {
    let disc = a1 * a1 + 4.0 * a2;
    if disc >= 0.0 {
        let r = disc.sqrt();
        ((a1 + r) / 2.0).abs().max(((a1 - r) / 2.0).abs())
    } else {
        // A complex pair: |lambda|^2 is the product of the roots, -a2.
        (-a2).sqrt()
    }
}

/// `Qd = int_0^T exp(A s) Qc exp(A^T s) ds`, the covariance that one cycle of white noise of
/// density `Qc` adds: Van Loan's method on a sub-interval `h = T / 2^n`, then `n` doublings
/// `Q(2h) = Q(h) + Phi(h) Q(h) Phi(h)^T`, `Phi(2h) = Phi(h)^2`.
///
/// Van Loan's exponential `exp([[-A, Qc], [0, A^T]] h) = [[., Phi^-1 Qd], [0, Phi^T]]`
/// holds `exp(-A h)`, which grows as `exp(rho h)` (`rho` the fastest mode's rate): over a
/// whole cycle of 50 ms with the paper's motor that is `exp(44)`, `Qd` came out as rounding
/// noise and the Riccati iteration did not converge. `n` is the smallest with `rho h <= 2`
/// (a growth of at most `e^2`), so the default 2 ms cycle (`rho T = 1.76`) is one interval,
/// computed exactly as before.
fn process_noise(a: &Matrix4<f64>, qc: &Matrix4<f64>, dt: f64, rho: f64) -> Matrix4<f64> {
    let mut h = dt;
    let mut doublings = 0;
    while rho * h > 2.0 && doublings < 64 {
        h *= 0.5;
        doublings += 1;
    }
    let mut vl = SMatrix::<f64, 8, 8>::zeros();
    vl.fixed_view_mut::<4, 4>(0, 0).copy_from(&(-a * h));
    vl.fixed_view_mut::<4, 4>(0, 4).copy_from(&(qc * h));
    vl.fixed_view_mut::<4, 4>(4, 4)
        .copy_from(&(a.transpose() * h));
    let ev = vl.exp();
    let phi_t: Matrix4<f64> = ev.fixed_view::<4, 4>(4, 4).into_owned();
    let upper: Matrix4<f64> = ev.fixed_view::<4, 4>(0, 4).into_owned();
    let mut qd = phi_t.transpose() * upper;
    qd = (qd + qd.transpose()) * 0.5;
    let mut phi = phi_t.transpose();
    for _ in 0..doublings {
        qd += phi * qd * phi.transpose();
        qd = (qd + qd.transpose()) * 0.5;
        phi *= phi;
    }
    qd
}

/// The steady-state Kalman (filter-form) gain `K = P C^T (C P C^T + R)^-1` with `P` the
/// converged prior covariance of the Riccati difference equation
/// `P+ = Phi ((I - K C) P (I - K C)^T + K R K^T) Phi^T + Qd` (Joseph form).
fn steady_state_gain<const M: usize>(
    phi: &Matrix4<f64>,
    qd: &Matrix4<f64>,
    c: &SMatrix<f64, M, 4>,
    r: &SMatrix<f64, M, M>,
) -> Result<SMatrix<f64, 4, M>, ControlError> {
    let eye = Matrix4::<f64>::identity();
    // Start from a large prior so that the iteration converges from above.
    let d_var = if qd[(3, 3)] > 0.0 { 1e4 } else { 0.0 };
    let mut p = Matrix4::from_diagonal(&Vector4::new(1.0, 1e2, 1e4, d_var)) + qd;
    for _ in 0..200_000 {
        let s = c * p * c.transpose() + r;
        let s_inv = s.try_inverse().ok_or(ControlError::ObserverDesign {
            reason: "singular innovation covariance",
        })?;
        let k = p * c.transpose() * s_inv;
        let ikc = eye - k * c;
        let post = ikc * p * ikc.transpose() + k * r * k.transpose();
        let mut next = phi * post * phi.transpose() + qd;
        next = (next + next.transpose()) * 0.5;
        if !next.iter().all(|v| v.is_finite()) {
            return Err(ControlError::ObserverDesign {
                reason: "covariance not finite",
            });
        }
        let change = (next - p).abs().max();
        let scale = next.abs().max();
        p = next;
        if change <= 1e-13 * scale {
            let s = c * p * c.transpose() + r;
            let s_inv = s.try_inverse().ok_or(ControlError::ObserverDesign {
                reason: "singular innovation covariance",
            })?;
            return Ok(p * c.transpose() * s_inv);
        }
    }
    Err(ControlError::ObserverDesign {
        reason: "Riccati iteration did not converge",
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cycle up to the 100 ms `canopen.cycle_us` allows builds an observer (at 50 ms the
    /// Riccati iteration did not converge: `process_noise`), and the covariance one cycle
    /// adds is the integral it stands for, here by the trapezoid rule on 1 us steps.
    #[test]
    fn long_cycles_build_and_their_process_noise_is_the_integral() {
        let motor = MotorParams::paper();
        let settings = ObserverSettings {
            disturbance_density: 1e8,
            ..ObserverSettings::default()
        };
        for dt in [2e-3, 20e-3, 50e-3, 100e-3] {
            ChainObserver::new(&motor, dt, &settings)
                .unwrap_or_else(|e| panic!("cycle {dt} s: {e}"));
        }
        let (a1, a2) = (motor.a1().unwrap(), motor.a2().unwrap());
        assert!((motor_spectral_radius(a1, a2) - 878.0).abs() < 1.0);
        #[rustfmt::skip]
        let a = Matrix4::new(
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 1.0, 0.0,
            0.0, a2, a1, 1.0,
            0.0, 0.0, 0.0, 0.0,
        );
        let qc = Matrix4::from_diagonal(&Vector4::new(0.0, 0.0, 333.0, 1e8));
        let dt = 50e-3;
        let qd = process_noise(&a, &qc, dt, motor_spectral_radius(a1, a2));
        let h = 1e-6;
        let step = (a * h).exp();
        let mut e = Matrix4::<f64>::identity();
        let mut integral = Matrix4::<f64>::zeros();
        let steps = (dt / h).round() as usize;
        for i in 0..=steps {
            let w = if i == 0 || i == steps { 0.5 } else { 1.0 };
            integral += e * qc * e.transpose() * (w * h);
            e = step * e;
        }
        for i in 0..4 {
            let (got, want) = (qd[(i, i)], integral[(i, i)]);
            assert!(
                (got - want).abs() <= 1e-6 * want.abs(),
                "Qd[{i}][{i}] = {got:e}, the integral {want:e}"
            );
        }
    }

    /// A motor accelerating under a constant command `u` and disturbance `d`, integrated
    /// (RK2, `steps` of `h` per cycle) over `cycles` cycles of `dt`, the observer updated at
    /// each cycle's start: its last estimate (the state it predicts for the end of the last
    /// interval) and the true `theta`, `theta'` there. Every `miss`-th cycle (0: none) has
    /// no measurement: the observer only predicts.
    fn on_the_exact_model(
        dt: f64,
        cycles: usize,
        steps: usize,
        h: f64,
        u: f64,
        d: f64,
        miss: usize,
    ) -> (ObserverEstimate, f64, f64) {
        let motor = MotorParams::paper();
        let mut obs = ChainObserver::new(&motor, dt, &ObserverSettings::default()).unwrap();
        let (a1, a2, b) = (motor.a1().unwrap(), motor.a2().unwrap(), motor.b().unwrap());
        let (mut th, mut w, mut al) = (0.0f64, 0.0f64, 0.0f64);
        let mut est = ObserverEstimate::default();
        for k in 0..cycles {
            est = if miss > 0 && k % miss == miss - 1 {
                obs.predict(u)
            } else {
                obs.update(th, None, u)
            };
            for _ in 0..steps {
                // RK2 on the continuous model over the cycle.
                let f = |w: f64, al: f64| (al, a1 * al + a2 * w + b * u + d);
                let (dw1, dal1) = f(w, al);
                let (dw2, dal2) = f(w + h * dw1, al + h * dal1);
                th += h * w + 0.5 * h * h * dw1;
                w += 0.5 * h * (dw1 + dw2);
                al += 0.5 * h * (dal1 + dal2);
            }
        }
        (est, th, w)
    }

    /// The estimate's angle within 1e-6 and its velocity within 1e-5 of the model's (relative,
    /// or absolute below 1).
    fn assert_on_the_model(est: &ObserverEstimate, th: f64, w: f64) {
        assert!(
            (est.theta - th).abs() < 1e-6 * th.abs().max(1.0),
            "{} {th}",
            est.theta
        );
        assert!(
            (est.omega - w).abs() < 1e-5 * w.abs().max(1.0),
            "{} {w}",
            est.omega
        );
    }

    /// At a 50 ms cycle the prediction still converges to the state of the exact model.
    #[test]
    fn converges_on_the_exact_model_at_a_long_cycle() {
        let (est, th, w) = on_the_exact_model(50e-3, 200, 5_000, 1e-5, 50.0, 1000.0, 0);
        assert_on_the_model(&est, th, w);
    }

    /// A cycle in three without its angle (a missed TPDO): the prediction alone, and the
    /// estimate stays on the exact model, in the last cycle (a prediction) too. The stale
    /// angle taken as a measurement would pull it back by a whole cycle's travel.
    #[test]
    fn missing_measurements_are_predicted_over() {
        let (est, th, w) = on_the_exact_model(50e-3, 201, 5_000, 1e-5, 50.0, 1000.0, 3);
        assert_on_the_model(&est, th, w);
        assert_eq!(est.innovation, 0.0, "nothing measured in the last cycle");
        let mut idle =
            ChainObserver::new(&MotorParams::paper(), 2e-3, &ObserverSettings::default()).unwrap();
        assert!(!idle.started());
        assert_eq!(idle.predict(10.0).theta, 0.0, "an unstarted observer stays");
    }

    /// With no noise and a known command, the prediction of an exact model converges to the
    /// true state (here a motor accelerating under a constant command and disturbance).
    #[test]
    fn converges_on_the_exact_model() {
        let d = 1000.0;
        let (est, th, w) = on_the_exact_model(2e-3, 2000, 2000, 1e-6, 50.0, d, 0);
        assert_on_the_model(&est, th, w);
        assert!((est.disturbance - d).abs() < 1.0, "{}", est.disturbance);
    }
}
