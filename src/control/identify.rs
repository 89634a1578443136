//! Online identification of each chain's rotor inertia (issue 15, docs/control.md section 10d).
//!
//! The rotor of eq. 14 obeys `J theta'' = T - T_load` with `T = 1.5 Ktp i` the motor torque,
//! which every drive reports as its torque actual value (0x6077, in TPDO2). The load torque
//! of the mechanism is small against the rotor's own inertia torque (the printed
//! `J = 0.318 kg m^2` reflects to 7.8e5 kg at the screw, docs/control.md section 10), so the
//! regression
//!
//! `T(t_k) = J theta''(t_k) + T0`,
//!
//! with `theta''(t_k) = (w(t_{k+1}) - w(t_{k-1})) / (2 T)` from the drives' velocity actual
//! values (second-order accurate; one cycle late) and a bias `T0` that takes up gravity and
//! the friction's mean, identifies `J` by recursive least squares with exponential
//! forgetting:
//!
//! `K = P phi / (lambda + phi^T P phi)`, `theta += K (T - phi^T theta)`,
//! `P = (P - K phi^T P) / lambda`, `phi = (theta'' / ALPHA_REF, 1)`.
//!
//! * Excitation: a sample updates only when `|theta''| >= min_acceleration_rad_s2` (at rest,
//!   in the calibration hold, during a constant-speed stretch the estimate is frozen and `P`
//!   does not grow: no covariance windup), and `P` is capped at its initial value.
//! * Bounds: `J` is kept in `[j_min_ratio, j_max_ratio] * J_nominal`.
//! * The estimate is handed to the law only once `min_excited_samples` excited samples went
//!   in ([`InertiaEstimate::in_use`]); until then the law keeps the nominal `J`.
//!
//! Since `a2` and `b` of eq. 15 are both proportional to `1 / J`, the identified inertia
//! scales the law's model by `r = J_nominal / J_hat` ([`InertiaEstimate::model_scale`]).

use super::error::ControlError;

/// Acceleration that scales the regressor (rad/s^2): keeps `P`'s two entries of one order.
const ALPHA_REF: f64 = 1000.0;

/// Settings of the identification (the defaults are documented in docs/control.md 10d).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentificationSettings {
    /// Forgetting time constant (s): `lambda = exp(-T / tau)` per excited sample.
    pub forgetting_s: f64,
    /// Smallest `|theta''|` that counts as excitation (rad/s^2).
    pub min_acceleration_rad_s2: f64,
    /// Excited samples before the estimate is used.
    pub min_excited_samples: u32,
    /// Lower bound of `J_hat / J_nominal`.
    pub j_min_ratio: f64,
    /// Upper bound of `J_hat / J_nominal`.
    pub j_max_ratio: f64,
    /// Initial covariance of both parameters (N m)^2.
    pub initial_covariance: f64,
}

impl Default for IdentificationSettings {
    fn default() -> Self {
        Self {
            forgetting_s: 5.0,
            min_acceleration_rad_s2: 100.0,
            min_excited_samples: 250,
            j_min_ratio: 0.5,
            j_max_ratio: 2.0,
            initial_covariance: 1e6,
        }
    }
}

/// What the identification of one chain holds after a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InertiaEstimate {
    /// Identified rotor inertia `J_hat` (kg m^2).
    pub inertia_kg_m2: f64,
    /// Identified torque bias `T0` (N m).
    pub bias_nm: f64,
    /// Excited samples so far.
    pub excited_samples: u32,
    /// The last sample was excited (the estimate moved).
    pub excited: bool,
    /// The law uses `J_hat` (enough excited samples).
    pub in_use: bool,
    /// `J_nominal / J_hat` when in use, else 1.
    pub model_scale: f64,
}

/// Recursive least squares of one chain's `J` and `T0` (module doc). `Copy`, no heap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertiaEstimator {
    settings: IdentificationSettings,
    j_nominal: f64,
    cycle_s: f64,
    lambda: f64,
    /// `(J ALPHA_REF, T0)` (N m).
    theta: [f64; 2],
    p: [[f64; 2]; 2],
    /// `(w(t_{k-1}), T(t_{k-1}))` and `w(t_{k-2})`, the last fresh samples.
    prev: Option<(f64, f64)>,
    prev2: Option<f64>,
    excited_samples: u32,
    excited: bool,
}

impl InertiaEstimator {
    /// An estimator starting at `j_nominal` (kg m^2), updated every `cycle_s` seconds.
    ///
    /// # Errors
    /// [`ControlError::InvalidParameter`] for non-positive or non-finite values.
    pub fn new(
        j_nominal: f64,
        cycle_s: f64,
        settings: IdentificationSettings,
    ) -> Result<Self, ControlError> {
        for (what, value) in [
            ("nominal rotor inertia", j_nominal),
            ("cycle time", cycle_s),
            ("identification forgetting_s", settings.forgetting_s),
            ("identification j_min_ratio", settings.j_min_ratio),
            (
                "identification initial_covariance",
                settings.initial_covariance,
            ),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::InvalidParameter { what, value });
            }
        }
        if !(settings.j_max_ratio.is_finite() && settings.j_max_ratio >= settings.j_min_ratio) {
            return Err(ControlError::InvalidParameter {
                what: "identification j_max_ratio",
                value: settings.j_max_ratio,
            });
        }
        if !(settings.min_acceleration_rad_s2.is_finite()
            && settings.min_acceleration_rad_s2 >= 0.0)
        {
            return Err(ControlError::InvalidParameter {
                what: "identification min_acceleration_rad_s2",
                value: settings.min_acceleration_rad_s2,
            });
        }
        let mut e = Self {
            settings,
            j_nominal,
            cycle_s,
            lambda: (-cycle_s / settings.forgetting_s).exp(),
            theta: [0.0; 2],
            p: [[0.0; 2]; 2],
            prev: None,
            prev2: None,
            excited_samples: 0,
            excited: false,
        };
        e.reset();
        Ok(e)
    }

    /// Back to the nominal inertia and the initial covariance.
    pub fn reset(&mut self) {
        let p0 = self.settings.initial_covariance;
        self.theta = [self.j_nominal * ALPHA_REF, 0.0];
        self.p = [[p0, 0.0], [0.0, p0]];
        self.prev = None;
        self.prev2 = None;
        self.excited_samples = 0;
        self.excited = false;
    }

    /// One cycle with the drive's velocity actual `omega` (rad/s) and torque actual `torque`
    /// (N m) sampled at `t_k`; `None` (not fresh) breaks the difference chain. Non-finite
    /// samples are ignored.
    pub fn update(&mut self, sample: Option<(f64, f64)>) -> InertiaEstimate {
        self.excited = false;
        let Some((w, t)) = sample.filter(|(w, t)| w.is_finite() && t.is_finite()) else {
            self.prev = None;
            self.prev2 = None;
            return self.estimate();
        };
        if let (Some((_, t1)), Some(w2)) = (self.prev, self.prev2) {
            let alpha = (w - w2) / (2.0 * self.cycle_s);
            if alpha.abs() >= self.settings.min_acceleration_rad_s2 {
                self.rls(alpha / ALPHA_REF, t1);
            }
        }
        self.prev2 = self.prev.map(|(w1, _)| w1);
        self.prev = Some((w, t));
        self.estimate()
    }

    fn rls(&mut self, x: f64, y: f64) {
        let [[p00, p01], [p10, p11]] = self.p;
        // P phi with phi = (x, 1).
        let pp = [p00 * x + p01, p10 * x + p11];
        let denom = self.lambda + x * pp[0] + pp[1];
        if !(denom.is_finite() && denom > 0.0) {
            return;
        }
        let k = [pp[0] / denom, pp[1] / denom];
        let residual = y - (self.theta[0] * x + self.theta[1]);
        let mut theta = [
            self.theta[0] + k[0] * residual,
            self.theta[1] + k[1] * residual,
        ];
        let jr = self.j_nominal * ALPHA_REF;
        theta[0] = theta[0].clamp(
            self.settings.j_min_ratio * jr,
            self.settings.j_max_ratio * jr,
        );
        // phi^T P = pp^T (P symmetric).
        let p0 = self.settings.initial_covariance;
        let mut p = [
            [
                (p00 - k[0] * pp[0]) / self.lambda,
                (p01 - k[0] * pp[1]) / self.lambda,
            ],
            [
                (p10 - k[1] * pp[0]) / self.lambda,
                (p11 - k[1] * pp[1]) / self.lambda,
            ],
        ];
        // Symmetric, and no larger than at the start (windup guard).
        let off = 0.5 * (p[0][1] + p[1][0]);
        p[0][1] = off;
        p[1][0] = off;
        let trace = p[0][0] + p[1][1];
        if trace > 2.0 * p0 {
            let s = 2.0 * p0 / trace;
            for row in &mut p {
                for v in row.iter_mut() {
                    *v *= s;
                }
            }
        }
        if theta
            .iter()
            .chain(p.iter().flatten())
            .all(|v| v.is_finite())
        {
            self.theta = theta;
            self.p = p;
            self.excited = true;
            self.excited_samples = self.excited_samples.saturating_add(1);
        }
    }

    /// The current estimate.
    #[must_use]
    pub fn estimate(&self) -> InertiaEstimate {
        let j = self.theta[0] / ALPHA_REF;
        let in_use = self.excited_samples >= self.settings.min_excited_samples;
        InertiaEstimate {
            inertia_kg_m2: j,
            bias_nm: self.theta[1],
            excited_samples: self.excited_samples,
            excited: self.excited,
            in_use,
            model_scale: if in_use { self.j_nominal / j } else { 1.0 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The printed rotor inertia (kg m^2).
    fn j_paper() -> f64 {
        mechanism::MotorParams::paper().j
    }

    /// A rotor with J = 0.4 on a sinusoidal speed, with torque quantised to 0.1 N m: the
    /// estimate converges to J and is frozen at constant speed.
    #[test]
    fn converges_on_a_sine_and_freezes_at_constant_speed() {
        let dt = 2e-3;
        let mut e =
            InertiaEstimator::new(j_paper(), dt, IdentificationSettings::default()).unwrap();
        let j = 0.4;
        let mut w_last = 0.0;
        // Up to the speed's peak at t = 5.5 s, where the acceleration is 0.
        for k in 0..=2750 {
            let t = f64::from(k) * dt;
            let w = 300.0 * (core::f64::consts::PI * t).sin();
            let a = 300.0 * core::f64::consts::PI * (core::f64::consts::PI * t).cos();
            let torque = ((j * a + 2.0) * 10.0).round() / 10.0;
            e.update(Some((w, torque)));
            w_last = w;
        }
        let est = e.estimate();
        assert!(est.in_use);
        assert!((est.inertia_kg_m2 - j).abs() < 1e-3 * j, "{est:?}");
        assert!((est.bias_nm - 2.0).abs() < 0.1, "{est:?}");
        let before = e.estimate();
        for _ in 0..1000 {
            e.update(Some((w_last, 2.0)));
        }
        let after = e.estimate();
        assert!(!after.excited);
        assert_eq!(before.inertia_kg_m2, after.inertia_kg_m2);
        assert_eq!(e.p, {
            let mut f = e;
            f.update(Some((w_last, 2.0)));
            f.p
        });
    }

    /// A torque far off the model cannot push the estimate past its bounds.
    #[test]
    fn the_estimate_stays_in_its_bounds() {
        let dt = 2e-3;
        let mut e =
            InertiaEstimator::new(j_paper(), dt, IdentificationSettings::default()).unwrap();
        for k in 0..2000 {
            let t = f64::from(k) * dt;
            let w = 300.0 * (core::f64::consts::PI * t).sin();
            e.update(Some((w, 1e9 * (core::f64::consts::PI * t).cos())));
            let j = e.estimate().inertia_kg_m2;
            assert!(
                (0.5 * j_paper() - 1e-12..=2.0 * j_paper() + 1e-12).contains(&j),
                "{j}"
            );
        }
        e.update(Some((f64::NAN, 0.0)));
        assert!(e.estimate().inertia_kg_m2.is_finite());
    }
}
