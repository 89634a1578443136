//! The Grossberg shunting neuron (paper eq. 38-39) and its exact discretisation.
//!
//! `x' = -A x + (B - x) f(s) - (D + x) g(s)`, `f(s) = max(s, 0)`, `g(s) = max(-s, 0)`
//! (the standard form; the paper prints `-(D - x)` and `min(-e, 0)`, which lose the bound, see
//! `docs/control.md`). For a fixed input `s` the right-hand side is linear in `x`:
//!
//! `x' = -(A + |s|) x + c(s)`, `c(s) = B max(s, 0) - D max(-s, 0)`,
//!
//! so with `s` held over a step `T` the exact solution is
//!
//! `x(T) = x_inf + (x(0) - x_inf) exp(-(A + |s|) T)`, `x_inf = c(s) / (A + |s|)`.
//!
//! `x_inf` lies in `(-D, B)` and the update is a convex combination of `x(0)` and `x_inf`, so
//! `x` stays in `[-D, B]` for any input and any step: unconditionally stable. With `B = D` the
//! output `w = x / B` is `s / (A + |s|)` at equilibrium: linear (`s / A`) near the sliding
//! surface and `sgn(s)` far from it, a smooth replacement for `sgn(s)`.

use super::error::ControlError;

/// Parameters `A` (passive decay rate, 1/s, `>= 0`), `B` (upper bound, `> 0`), `D` (lower
/// bound magnitude, `> 0`) of eq. 39.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShuntingParams {
    /// `A` (1/s).
    pub a: f64,
    /// `B`.
    pub b: f64,
    /// `D`.
    pub d: f64,
}

impl ShuntingParams {
    /// The paper's values (section 4): `A = 10`, `B = D = 15`.
    pub const PAPER: Self = Self {
        a: 10.0,
        b: 15.0,
        d: 15.0,
    };

    /// Checks `A >= 0`, `B > 0`, `D > 0`, all finite.
    ///
    /// # Errors
    /// [`ControlError::InvalidParameter`].
    pub fn validate(&self) -> Result<(), ControlError> {
        if !(self.a.is_finite() && self.a >= 0.0) {
            return Err(ControlError::InvalidParameter {
                what: "shunting_a",
                value: self.a,
            });
        }
        for (what, value) in [("shunting_b", self.b), ("shunting_d", self.d)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::InvalidParameter { what, value });
            }
        }
        Ok(())
    }
}

/// One shunting neuron with state `x` in `[-D, B]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShuntingNeuron {
    params: ShuntingParams,
    x: f64,
}

impl ShuntingNeuron {
    /// A neuron at rest (`x = 0`).
    ///
    /// # Errors
    /// As [`ShuntingParams::validate`].
    pub fn new(params: ShuntingParams) -> Result<Self, ControlError> {
        params.validate()?;
        Ok(Self { params, x: 0.0 })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &ShuntingParams {
        &self.params
    }

    /// The activity `x` (in `[-D, B]`).
    #[must_use]
    pub fn state(&self) -> f64 {
        self.x
    }

    /// The normalised output `w = x / B` (in `[-D/B, 1]`), used in place of `sgn(s)`.
    #[must_use]
    pub fn output(&self) -> f64 {
        self.x / self.params.b
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.x = 0.0;
    }

    /// The continuous right-hand side of eq. 39 at state `x` and input `s`.
    #[must_use]
    pub fn derivative(&self, x: f64, s: f64) -> f64 {
        let p = &self.params;
        -p.a * x + (p.b - x) * s.max(0.0) - (p.d + x) * (-s).max(0.0)
    }

    /// Advances the state by `dt` (s, `>= 0`) with the input `s` held, exactly (module doc),
    /// and returns the new state. A NaN input or step leaves the state unchanged; an infinite
    /// input drives it to the bound.
    pub fn step(&mut self, s: f64, dt: f64) -> f64 {
        if s.is_nan() || dt.is_nan() || dt < 0.0 {
            return self.x;
        }
        let p = &self.params;
        let rate = p.a + s.abs();
        if rate.is_infinite() {
            self.x = if s > 0.0 { p.b } else { -p.d };
            return self.x;
        }
        if rate > 0.0 {
            // x_inf = c(s) / (A + |s|), written so that no intermediate overflows.
            let share = s.abs() / rate;
            let x_inf = if s >= 0.0 { p.b * share } else { -p.d * share };
            let decay = (-rate * dt).exp();
            let next = x_inf + (self.x - x_inf) * decay;
            if next.is_finite() {
                self.x = next;
            }
        }
        self.x = self.x.clamp(-p.d, p.b);
        self.x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_step_matches_a_fine_integration() {
        let mut n = ShuntingNeuron::new(ShuntingParams::PAPER).unwrap();
        for s in [-40.0, -1.0, 0.3, 7.0, 120.0] {
            n.x = 2.0;
            let mut x = n.x;
            let h = 1e-7;
            for _ in 0..20_000 {
                // RK4 of the continuous equation over 2 ms.
                let k1 = n.derivative(x, s);
                let k2 = n.derivative(x + 0.5 * h * k1, s);
                let k3 = n.derivative(x + 0.5 * h * k2, s);
                let k4 = n.derivative(x + h * k3, s);
                x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            }
            let exact = n.step(s, 2e-3);
            assert!((exact - x).abs() < 1e-9, "s = {s}: {exact} vs {x}");
        }
    }

    #[test]
    fn equilibrium_is_s_over_a_plus_abs_s() {
        let mut n = ShuntingNeuron::new(ShuntingParams::PAPER).unwrap();
        for _ in 0..1000 {
            n.step(5.0, 0.01);
        }
        assert!((n.output() - 5.0 / 15.0).abs() < 1e-12);
        n.step(f64::INFINITY, 1e-3);
        assert_eq!(n.state(), 15.0);
        n.step(f64::NEG_INFINITY, 1e-3);
        assert_eq!(n.state(), -15.0);
        n.step(f64::NAN, 1e-3);
        assert_eq!(n.state(), -15.0);
    }
}
