//! The per-chain control laws on the motor angle (paper section 3.2-3.3, corrected; the
//! derivation is in `docs/control.md`).
//!
//! Plant (eq. 15-16): `x1 = theta`, `x2 = theta'`, `x3 = theta''`,
//! `x3' = a1 x3 + a2 x2 + b u + D`, with the nominal `a1`, `a2`, `b` of the drive.
//!
//! Backstepping errors (eq. 18, 22, 26, 28):
//! `e1 = x1 - xd`, `alpha1 = xd' - c1 e1`, `e2 = x2 - alpha1`,
//! `alpha2 = alpha1' - e1 - c2 e2 = xd'' + (c1^2 - 1) e1 - (c1 + c2) e2`, `e3 = x3 - alpha2`,
//! `s = k1 e1 + k2 e2 + e3`.
//!
//! * [`ControllerKind::Bio`] (default): the corrected law (eq. 35 re-derived)
//!
//!   `b u = xd''' + (k1 c1 + k2 + 2 c1 + c2 - c1^3) e1 + (c1^2 + c1 c2 + c2^2 + k2 c2 - k1 - 1) e2
//!          - (k2 + c1 + c2) e3 - a1 x3 - a2 x2 - Dhat - h (s + beta w)`,
//!
//!   `Dhat' = gamma s`, with `w = x / B` the output of a shunting neuron driven by `s`
//!   ([`ShuntingNeuron`], eq. 39) in place of `sgn(s)`.
//! * [`ControllerKind::Smc`]: the same law with `w = sgn(s)`.
//! * [`ControllerKind::Biosat`]: the same law with `w = x / B + k_s sat(s / phi)`, the neuron
//!   plus a bounded boundary-layer term (docs/control.md section 4a).
//! * [`ControllerKind::Paper`]: eq. 35 as printed (coefficients `(k1 c1 - k2)`,
//!   `-(k1 + k2 c2 + 1)`, `-(k2 + c1 + c2)`, no `xd'''`; `beta sin(s)` read as `beta sgn(s)`),
//!   its output filtered by eq. 40 as printed ([`PaperFilter`]). For comparison only: it
//!   cannot track (see [`PaperFilter`]).
//! * [`ControllerKind::Pd`]: `u = Kv (xd' + kp (xd - x1) + kd (xd' - x2))`, a PD on the angle
//!   through the drive's velocity command with velocity feed-forward.
//!
//! Discretisation (one call per cycle, `dt` apart): the neuron is advanced exactly with the
//! newest `s` held over the last step ([`ShuntingNeuron::step`]); `Dhat` by the trapezoid
//! rule over the last step (`Dhat += gamma dt (s_prev + s) / 2`). The command is limited to
//! `|u| <= u_limit` and `|Dhat| <= dhat_limit`; while the command saturates `Dhat` is not
//! integrated (conditional-integration anti-windup).

use hilgate_config::ControllerKind;
use mechanism::MotorParams;

use super::error::ControlError;
use super::shunting::{ShuntingNeuron, ShuntingParams};

/// Gains and limits of one chain's law (the paper's names; units for `u` in "Kv-scaled speed",
/// `theta` in rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainGains {
    /// `c1` (1/s).
    pub c1: f64,
    /// `c2` (1/s), not given in the paper (`docs/control.md`: 5).
    pub c2: f64,
    /// `k1` (1/s^2).
    pub k1: f64,
    /// `k2` (1/s).
    pub k2: f64,
    /// `h` (1/s).
    pub h: f64,
    /// `beta`: weight of the switching term (units of `s`, rad/s^2).
    pub beta: f64,
    /// `gamma`: adaptation gain of `Dhat' = gamma s` (1/s).
    pub gamma: f64,
    /// The shunting neuron (bio).
    pub shunting: ShuntingParams,
    /// `biosat`: weight `k_s` of `sat(s / phi)` in `w` (dimensionless, `>= 0`).
    pub switching_k: f64,
    /// `biosat`: boundary-layer width `phi` (units of `s`, `> 0`).
    pub switching_phi: f64,
    /// PD: proportional gain (1/s).
    pub pd_kp_per_s: f64,
    /// PD: derivative gain (dimensionless).
    pub pd_kd: f64,
    /// Bound on `|u|` (the drive's speed limit times `Kv`).
    pub u_limit: f64,
    /// Bound on `|Dhat|` (rad/s^3).
    pub dhat_limit: f64,
}

impl ChainGains {
    /// The paper's gains (section 4) with `c2 = 5`: `c1 = 5`, `k1 = 300`, `k2 = 100`, `h = 600`,
    /// `beta = 2`, `gamma = 2`, `A = 10`, `B = D = 15`; biosat `k_s = 2`, `phi = 3` (not the
    /// paper's: docs/control.md section 4a); PD `kp = 60/s`, `kd = 0.5`; `u_limit`
    /// for 6000 rpm with `Kv = 2.6`, `dhat_limit = b u_limit` of the paper's motor.
    #[must_use]
    pub fn paper() -> Self {
        let motor = MotorParams::paper();
        let u_limit = motor.k_v * 6000.0 * core::f64::consts::PI / 30.0;
        Self {
            c1: 5.0,
            c2: 5.0,
            k1: 300.0,
            k2: 100.0,
            h: 600.0,
            beta: 2.0,
            gamma: 2.0,
            shunting: ShuntingParams::PAPER,
            switching_k: 2.0,
            switching_phi: 3.0,
            pd_kp_per_s: 60.0,
            pd_kd: 0.5,
            u_limit,
            // NaN for invalid motor parameters: rejected by `validate`.
            dhat_limit: motor.b().map_or(f64::NAN, |b| b * u_limit),
        }
    }

    /// From `[controller]`, with `u_limit = Kv * max_motor_speed` and `dhat_limit = b u_limit`.
    #[must_use]
    pub fn from_config(
        c: &hilgate_config::ControllerConfig,
        motor: &MotorParams,
        max_motor_speed_rad_s: f64,
    ) -> Self {
        let u_limit = motor.k_v * max_motor_speed_rad_s;
        Self {
            c1: c.c1,
            c2: c.c2,
            k1: c.k1,
            k2: c.k2,
            h: c.h,
            beta: c.beta,
            gamma: c.gamma,
            shunting: ShuntingParams {
                a: c.shunting_a,
                b: c.shunting_b,
                d: c.shunting_d,
            },
            switching_k: c.switching_k,
            switching_phi: c.switching_phi,
            pd_kp_per_s: c.pd_kp_per_s,
            pd_kd: c.pd_kd,
            u_limit,
            // NaN for invalid motor parameters: rejected by `validate`.
            dhat_limit: motor.b().map_or(f64::NAN, |b| b * u_limit),
        }
    }

    /// Checks the ranges (`c1, c2, k1, k2, h, u_limit, dhat_limit > 0`; `beta, gamma, kp,
    /// kd >= 0`; the neuron).
    ///
    /// # Errors
    /// [`ControlError::InvalidParameter`] naming the first bad value.
    pub fn validate(&self) -> Result<(), ControlError> {
        for (what, value) in [
            ("c1", self.c1),
            ("c2", self.c2),
            ("k1", self.k1),
            ("k2", self.k2),
            ("h", self.h),
            ("u_limit", self.u_limit),
            ("dhat_limit", self.dhat_limit),
            ("switching_phi", self.switching_phi),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::InvalidParameter { what, value });
            }
        }
        for (what, value) in [
            ("beta", self.beta),
            ("gamma", self.gamma),
            ("pd_kp_per_s", self.pd_kp_per_s),
            ("pd_kd", self.pd_kd),
            ("switching_k", self.switching_k),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ControlError::InvalidParameter { what, value });
            }
        }
        self.shunting.validate()
    }
}

/// The reference of one chain at one instant: `xd, xd', xd'', xd'''` (rad, rad/s, rad/s^2,
/// rad/s^3).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChainReference {
    /// `theta_d` (rad).
    pub theta: f64,
    /// `theta_d'` (rad/s).
    pub omega: f64,
    /// `theta_d''` (rad/s^2).
    pub alpha: f64,
    /// `theta_d'''` (rad/s^3).
    pub jerk: f64,
}

/// The (estimated) state of eq. 15: `x1 = theta`, `x2 = theta'`, `x3 = theta''`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChainState {
    /// `theta` (rad).
    pub theta: f64,
    /// `theta'` (rad/s).
    pub omega: f64,
    /// `theta''` (rad/s^2).
    pub alpha: f64,
    /// An estimate of the lumped disturbance `D` (rad/s^3) to compensate in addition to the
    /// adaptive `Dhat` (the observer's, see
    /// [`crate::control::CycleSettings::disturbance_feedforward`]); 0 for none. Used by `bio`
    /// and `smc` only.
    pub disturbance: f64,
}

/// What one chain's law computed, for logging.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChainInternals {
    /// The command sent (after the limit; for `paper`, the filter's output `u'`).
    pub u: f64,
    /// The law's value before the limit (for `paper`, before the filter).
    pub u_law: f64,
    /// The model-inverse feed-forward part `(xd''' - a1 xd'' - a2 xd') / b` (PD: `Kv xd'`).
    pub u_ff: f64,
    /// Sliding variable `s` (eq. 28; 0 for PD).
    pub s: f64,
    /// `e1 = x1 - xd` (rad).
    pub e1: f64,
    /// `e2` (rad/s; PD: `x2 - xd'`).
    pub e2: f64,
    /// `e3` (rad/s^2; 0 for PD).
    pub e3: f64,
    /// Adaptive estimate `Dhat` (rad/s^3).
    pub dhat: f64,
    /// The switching term `h beta w` (rad/s^3, in units of `b u`).
    pub switching: f64,
    /// `w`, what stands in for `sgn(s)`: `sgn(s)` (smc, paper) or the shunting neuron's output
    /// `x / B` (bio), in `[-D/B, 1]`; `x / B + k_s sat(s / phi)` (biosat); 0 for PD.
    pub w: f64,
    /// The neuron's activity `x` (bio), or the printed filter's state `u'` (paper).
    pub neuron_x: f64,
    /// `|u|` hit `u_limit`.
    pub saturated: bool,
    /// `|Dhat|` hit `dhat_limit`.
    pub dhat_clamped: bool,
}

/// Eq. 40 as printed: `u'' = -A u' + (B - u') f(e) - (D - u') g(e)`, `e = u - u'`,
/// `f = max(e, 0)`, `g = min(-e, 0)`, filtering the law's `u` into the command `u'`.
///
/// For `e > 0` it reads `u'' = -A u' + (B + D - 2 u') e` (equilibrium below `(B + D)/2`), for
/// `e <= 0` only the decay `-A u'` is left. So `u'` is confined to roughly
/// `[0, (B + D)/2] = [0, 15]` while the circle needs `|u|` of hundreds in both signs: the loop
/// cannot track and the errors grow until a safety limit stops the motion (docs/control.md).
/// Integrated with 16 frozen-coefficient exponential sub-steps per cycle (each sub-step is
/// linear in `u'` for a frozen `e`, so it is unconditionally stable); the state stays finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperFilter {
    params: ShuntingParams,
    u_prime: f64,
}

impl PaperFilter {
    const SUB_STEPS: u32 = 16;

    /// A filter at `u' = 0`.
    #[must_use]
    pub fn new(params: ShuntingParams) -> Self {
        Self {
            params,
            u_prime: 0.0,
        }
    }

    /// The output `u'`.
    #[must_use]
    pub fn output(&self) -> f64 {
        self.u_prime
    }

    /// Advances by `dt` with `u` held; returns `u'`.
    pub fn step(&mut self, u: f64, dt: f64) -> f64 {
        if !u.is_finite() || dt.is_nan() || dt <= 0.0 {
            return self.u_prime;
        }
        let p = &self.params;
        let h = dt / f64::from(Self::SUB_STEPS);
        for _ in 0..Self::SUB_STEPS {
            let e = u - self.u_prime;
            let (rate, target) = if e > 0.0 {
                // (B + D) e / (A + 2 e), written so that no intermediate overflows.
                (p.a + 2.0 * e, (p.b + p.d) / (p.a / e + 2.0))
            } else {
                (p.a, 0.0)
            };
            if rate > 0.0 {
                let next = target + (self.u_prime - target) * (-rate * h).exp();
                if next.is_finite() {
                    self.u_prime = next;
                }
            }
        }
        self.u_prime
    }

    fn reset(&mut self) {
        self.u_prime = 0.0;
    }
}

/// One chain's controller (module doc). `Copy`, no heap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainController {
    kind: ControllerKind,
    gains: ChainGains,
    a1: f64,
    a2: f64,
    b: f64,
    /// The nominal `a2`, `b` (the identification scales them, [`Self::set_model_scale`]).
    a2_nominal: f64,
    b_nominal: f64,
    k_v: f64,
    dt: f64,
    /// Coefficients of `e1`, `e2`, `e3` in `b u` (corrected or printed).
    coeff: [f64; 3],
    neuron: ShuntingNeuron,
    filter: PaperFilter,
    dhat: f64,
    s_prev: Option<f64>,
}

/// `sgn` with `sgn(0) = 0`.
fn sgn(s: f64) -> f64 {
    if s > 0.0 {
        1.0
    } else if s < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl ChainController {
    /// A controller of `kind` for the nominal drive `motor`, called every `dt` seconds.
    ///
    /// # Errors
    /// [`ControlError::InvalidParameter`] for invalid gains or `dt`, [`ControlError::Motor`]
    /// for invalid motor parameters.
    pub fn new(
        kind: ControllerKind,
        gains: ChainGains,
        motor: &MotorParams,
        dt: f64,
    ) -> Result<Self, ControlError> {
        gains.validate()?;
        motor.validate()?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::InvalidParameter {
                what: "cycle time",
                value: dt,
            });
        }
        let g = &gains;
        let (c1, c2, k1, k2) = (g.c1, g.c2, g.k1, g.k2);
        let coeff = if kind == ControllerKind::Paper {
            // Eq. 35 as printed.
            [k1 * c1 - k2, -(k1 + k2 * c2 + 1.0), -(k2 + c1 + c2)]
        } else {
            // Re-derived (docs/control.md).
            [
                k1 * c1 + k2 + 2.0 * c1 + c2 - c1 * c1 * c1,
                c1 * c1 + c1 * c2 + c2 * c2 + k2 * c2 - k1 - 1.0,
                -(k2 + c1 + c2),
            ]
        };
        Ok(Self {
            kind,
            gains,
            a1: motor.a1()?,
            a2: motor.a2()?,
            b: motor.b()?,
            a2_nominal: motor.a2()?,
            b_nominal: motor.b()?,
            k_v: motor.k_v,
            dt,
            coeff,
            neuron: ShuntingNeuron::new(gains.shunting)?,
            filter: PaperFilter::new(gains.shunting),
            dhat: 0.0,
            s_prev: None,
        })
    }

    /// The law.
    #[must_use]
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// The gains.
    #[must_use]
    pub fn gains(&self) -> &ChainGains {
        &self.gains
    }

    /// The current adaptive estimate `Dhat` (rad/s^3).
    #[must_use]
    pub fn dhat(&self) -> f64 {
        self.dhat
    }

    /// Scales the model's `a2` and `b` (both `~ 1/J`) by `r = J_nominal / J_hat`, the
    /// identified rotor inertia (`crate::control::InertiaEstimator`); `r = 1` is the nominal
    /// model. Non-finite or non-positive `r` is ignored.
    pub fn set_model_scale(&mut self, r: f64) {
        if r.is_finite() && r > 0.0 {
            self.a2 = self.a2_nominal * r;
            self.b = self.b_nominal * r;
        }
    }

    /// The model's `(a2, b)` in use.
    #[must_use]
    pub fn model(&self) -> (f64, f64) {
        (self.a2, self.b)
    }

    /// Back to the initial state (`Dhat = 0`, neuron and filter at rest).
    pub fn reset(&mut self) {
        self.dhat = 0.0;
        self.s_prev = None;
        self.neuron.reset();
        self.filter.reset();
    }

    /// The feed-forward part of the law for the reference `r`: the model inverse
    /// `(xd''' - a1 xd'' - a2 xd') / b` (bio, smc), the printed law's `(- a1 xd'' - a2 xd') / b`
    /// (paper, which lacks `xd'''`), `Kv xd'` (PD).
    #[must_use]
    pub fn feedforward(&self, r: &ChainReference) -> f64 {
        match self.kind {
            ControllerKind::Bio | ControllerKind::Smc | ControllerKind::Biosat => {
                (r.jerk - self.a1 * r.alpha - self.a2 * r.omega) / self.b
            }
            ControllerKind::Paper => (-self.a1 * r.alpha - self.a2 * r.omega) / self.b,
            ControllerKind::Pd => self.k_v * r.omega,
        }
    }

    /// One cycle: the command for the state `x` and the reference `r` (both at the instant
    /// the command takes effect), plus `ff_correction` added to the command before the limit
    /// (the cycle's hold compensation, [`crate::control::CycleSettings::hold_compensation`]).
    ///
    /// # Errors
    /// [`ControlError::NonFinite`] (chain 0: the caller names the chain) for non-finite
    /// inputs; the internal state is then unchanged.
    pub fn update(
        &mut self,
        x: &ChainState,
        r: &ChainReference,
        ff_correction: f64,
    ) -> Result<ChainInternals, ControlError> {
        let inputs = [
            x.theta,
            x.omega,
            x.alpha,
            x.disturbance,
            r.theta,
            r.omega,
            r.alpha,
            r.jerk,
            ff_correction,
        ];
        if !inputs.iter().all(|v| v.is_finite()) {
            return Err(ControlError::NonFinite {
                chain: 0,
                quantity: "controller input",
            });
        }
        let out = if self.kind == ControllerKind::Pd {
            self.pd(x, r, ff_correction)
        } else {
            self.sliding(x, r, ff_correction)
        };
        if [out.u, out.u_law, out.s, out.dhat]
            .iter()
            .all(|v| v.is_finite())
        {
            Ok(out)
        } else {
            Err(ControlError::NonFinite {
                chain: 0,
                quantity: "controller output",
            })
        }
    }

    fn limit(&self, u: f64) -> (f64, bool) {
        let lim = self.gains.u_limit;
        if u > lim {
            (lim, true)
        } else if u < -lim {
            (-lim, true)
        } else {
            (u, false)
        }
    }

    fn pd(&mut self, x: &ChainState, r: &ChainReference, ff_correction: f64) -> ChainInternals {
        let g = &self.gains;
        let e1 = x.theta - r.theta;
        let e2 = x.omega - r.omega;
        let u_ff = self.k_v * r.omega;
        let u_law = u_ff - self.k_v * (g.pd_kp_per_s * e1 + g.pd_kd * e2) + ff_correction;
        let (u, saturated) = self.limit(u_law);
        ChainInternals {
            u,
            u_law,
            u_ff,
            e1,
            e2,
            saturated,
            ..ChainInternals::default()
        }
    }

    fn sliding(
        &mut self,
        x: &ChainState,
        r: &ChainReference,
        ff_correction: f64,
    ) -> ChainInternals {
        let g = self.gains;
        let (c1, c2) = (g.c1, g.c2);
        let e1 = x.theta - r.theta;
        let alpha1 = r.omega - c1 * e1;
        let e2 = x.omega - alpha1;
        let alpha2 = r.alpha + (c1 * c1 - 1.0) * e1 - (c1 + c2) * e2;
        let e3 = x.alpha - alpha2;
        let s = g.k1 * e1 + g.k2 * e2 + e3;

        let (w, neuron_x) = match self.kind {
            ControllerKind::Bio => {
                let xn = self.neuron.step(s, self.dt);
                (xn / g.shunting.b, xn)
            }
            ControllerKind::Biosat => {
                let xn = self.neuron.step(s, self.dt);
                let sat = (s / g.switching_phi).clamp(-1.0, 1.0);
                (xn / g.shunting.b + g.switching_k * sat, xn)
            }
            _ => (sgn(s), 0.0),
        };
        let switching = g.h * g.beta * w;

        let dhat_old = self.dhat;
        let s_prev = self.s_prev.unwrap_or(s);
        let mut dhat = dhat_old + g.gamma * self.dt * 0.5 * (s_prev + s);
        let dhat_clamped = dhat.abs() > g.dhat_limit;
        dhat = dhat.clamp(-g.dhat_limit, g.dhat_limit);

        let (xd3, d_ff) = if self.kind == ControllerKind::Paper {
            (0.0, 0.0)
        } else {
            (r.jerk, x.disturbance)
        };
        let [k_e1, k_e2, k_e3] = self.coeff;
        let bu_without_dhat = xd3 + k_e1 * e1 + k_e2 * e2 + k_e3 * e3
            - self.a1 * x.alpha
            - self.a2 * x.omega
            - g.h * s
            - switching
            - d_ff;
        let u_ff = self.feedforward(r);
        // Bounded so that a diverging `paper` run stays finite.
        let big = 1e6 * g.u_limit;
        let law = |dhat: f64| ((bu_without_dhat - dhat) / self.b + ff_correction).clamp(-big, big);
        let mut u_law = law(dhat);

        let (u, saturated, neuron_x) = if self.kind == ControllerKind::Paper {
            let up = self.filter.step(u_law, self.dt);
            let (u, sat) = self.limit(up);
            (u, sat, up)
        } else {
            let (u, sat) = self.limit(u_law);
            (u, sat, neuron_x)
        };
        if saturated {
            // Conditional integration: no adaptation while the command is limited.
            dhat = dhat_old;
            u_law = law(dhat);
        }
        self.dhat = dhat;
        self.s_prev = Some(s);
        ChainInternals {
            u,
            u_law,
            u_ff,
            s,
            e1,
            e2,
            e3,
            dhat,
            switching,
            w,
            neuron_x,
            saturated,
            dhat_clamped,
        }
    }
}

/// The drive's target velocity (rad/s) for the command `u`: `w_ref = u / Kv`. The speed loop
/// of eq. 14 settles at `b / (-a2) u`, within 1.2 % of `u / Kv` for the paper's drive; a
/// CiA 402 drive in cyclic synchronous velocity mode closes that loop itself, so `u` is sent
/// as `u / Kv` (control-law.md, "Kv-scaled speed").
#[must_use]
pub fn target_velocity_rad_s(u: f64, k_v: f64) -> f64 {
    u / k_v
}

/// The inverse of [`target_velocity_rad_s`]: `u = Kv w_ref`.
#[must_use]
pub fn command_from_velocity(w_ref_rad_s: f64, k_v: f64) -> f64 {
    w_ref_rad_s * k_v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the exact continuous plant with exact states, the corrected law makes
    /// `s' = (D - Dhat) - h (s + beta w)`: check the algebra by evaluating `s'` from the
    /// plant and comparing.
    #[test]
    fn corrected_law_gives_the_designed_sliding_dynamics() {
        let motor = MotorParams::paper();
        let gains = ChainGains {
            beta: 0.0,
            gamma: 0.0,
            ..ChainGains::paper()
        };
        let (c1, c2, k1, k2) = (gains.c1, gains.c2, gains.k1, gains.k2);
        let mut ctl = ChainController::new(ControllerKind::Smc, gains, &motor, 1e-3).unwrap();
        let x = ChainState {
            theta: 1.0,
            omega: -3.0,
            alpha: 40.0,
            disturbance: 0.0,
        };
        // A reference with constant jerk, so xd'''' = 0.
        let r = ChainReference {
            theta: 1.01,
            omega: -2.5,
            alpha: 30.0,
            jerk: 700.0,
        };
        let out = ctl.update(&x, &r, 0.0).unwrap();
        let u = out.u_law;
        let d = 123.0;
        let x3d = motor.a1().unwrap() * x.alpha
            + motor.a2().unwrap() * x.omega
            + motor.b().unwrap() * u
            + d;
        // s as a function of (x, r): differentiate along the flows.
        let s_of = |x1: f64, x2: f64, x3: f64, r0: f64, r1: f64, r2: f64| {
            let e1 = x1 - r0;
            let e2 = x2 - (r1 - c1 * e1);
            let e3 = x3 - (r2 + (c1 * c1 - 1.0) * e1 - (c1 + c2) * e2);
            k1 * e1 + k2 * e2 + e3
        };
        let h = 1e-7;
        let sp = s_of(
            x.theta + h * x.omega,
            x.omega + h * x.alpha,
            x.alpha + h * x3d,
            r.theta + h * r.omega,
            r.omega + h * r.alpha,
            r.alpha + h * r.jerk,
        );
        let sm = s_of(
            x.theta - h * x.omega,
            x.omega - h * x.alpha,
            x.alpha - h * x3d,
            r.theta - h * r.omega,
            r.omega - h * r.alpha,
            r.alpha - h * r.jerk,
        );
        let s_dot = (sp - sm) / (2.0 * h);
        let expected = d - gains.h * out.s;
        assert!(
            (s_dot - expected).abs() < 1e-5 * expected.abs().max(1.0),
            "{s_dot} vs {expected}"
        );
    }

    #[test]
    fn paper_filter_stays_bounded() {
        let mut f = PaperFilter::new(ShuntingParams::PAPER);
        for k in 0..10_000 {
            let u = if k % 2 == 0 { 1e12 } else { -1e12 };
            let y = f.step(u, 2e-3);
            assert!(y.is_finite() && (-1e-9..=15.0 + 1e-9).contains(&y), "{y}");
        }
    }
}
