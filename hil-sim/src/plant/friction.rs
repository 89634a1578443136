//! Friction of each slider on its guide, along the slider's axis:
//!
//! ```text
//! F_f,i = -(Fc_i tanh(v_i / w) + b_i v_i),     v_i = z_i' = (J qd)_i
//! ```
//!
//! The tanh ([`tanh`], computed from one `exp`) smooths the Coulomb term over a width `w` (`simulation.friction.tanh_width_m_s`):
//! at `|v| = w` it reaches 76 % of `Fc`, at `3 w` 99.5 %. Near zero velocity it acts as a
//! viscous damper `Fc / w`, which the stability check of the plant includes. There is no
//! stiction: a slider at rest feels no friction. The force enters the mechanism as `J^T F_f`.

use hilgate_config::FrictionConfig;
use mechanism::nalgebra::Vector4;

/// `|v / w|` beyond which `tanh` is exactly `+-1` in `f64` (tanh(19.07) rounds to 1).
const SATURATED: f64 = 20.0;

/// `tanh(x)` as `sign(x) (1 - e) / (1 + e)`, `e = exp(-2 |x|)`: about twice as fast as
/// `f64::tanh` (one `exp`), with an absolute error below 3e-16 (so the Coulomb force errs by
/// less than 1e-15 of `Fc`; the relative error near 0 is larger, which does not matter for a
/// force); exactly `+-1` for `|x| >= 20`.
#[inline]
#[must_use]
pub fn tanh(x: f64) -> f64 {
    let a = x.abs();
    if a >= SATURATED {
        return 1.0f64.copysign(x);
    }
    let e = (-2.0 * a).exp();
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// Friction parameters of the four sliders.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliderFriction {
    /// Coulomb friction `Fc` of each slider (N).
    pub coulomb: [f64; 4],
    /// Viscous friction `b` of each slider (N s/m).
    pub viscous: [f64; 4],
    /// Smoothing width `w` (m/s).
    pub width: f64,
}

impl SliderFriction {
    /// No friction.
    pub const NONE: Self = Self {
        coulomb: [0.0; 4],
        viscous: [0.0; 4],
        width: 1e-3,
    };

    /// From `[simulation.friction]`.
    #[must_use]
    pub fn from_config(c: &FrictionConfig) -> Self {
        Self {
            coulomb: c.coulomb_n,
            viscous: c.viscous_n_s_per_m,
            width: c.tanh_width_m_s,
        }
    }

    /// The friction force on slider index `i` moving at `v` (m/s), in N along `+z_i`
    /// (bit-identical to the entry `i` of [`SliderFriction::forces`]).
    #[must_use]
    pub fn force(&self, i: usize, v: f64) -> f64 {
        let mut speeds = Vector4::zeros();
        speeds[i] = v;
        self.forces(&speeds)[i]
    }

    /// The friction forces of the four sliders moving at `v` (m/s): the four `exp` first,
    /// then the rest on whole vectors.
    #[must_use]
    #[inline]
    pub fn forces(&self, v: &Vector4<f64>) -> Vector4<f64> {
        let x = v / self.width;
        let mut e = Vector4::zeros();
        for i in 0..4 {
            let a = x[i].abs();
            // e = 0 gives tanh = +-1: saturated, or no Coulomb term at all.
            e[i] = if self.coulomb[i] == 0.0 || a >= SATURATED {
                0.0
            } else {
                (-2.0 * a).exp()
            };
        }
        let one = Vector4::repeat(1.0);
        let magnitude = (one - e).component_div(&(one + e));
        let tanh = Vector4::from_fn(|i, _| magnitude[i].copysign(x[i]));
        let coulomb = Vector4::from(self.coulomb).component_mul(&tanh);
        let viscous = Vector4::from(self.viscous).component_mul(v);
        -(coulomb + viscous)
    }

    /// The largest damping the friction adds near zero velocity, `Fc / w + b` (N s/m), of
    /// slider index `i`.
    #[must_use]
    pub fn max_damping(&self, i: usize) -> f64 {
        self.coulomb[i] / self.width + self.viscous[i]
    }
}
