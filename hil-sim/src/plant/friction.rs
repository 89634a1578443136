//! Friction of each slider on its guide, along the slider's axis:
//!
//! ```text
//! F_f,i = -(Fc_i tanh(v_i / w) + b_i v_i),     v_i = z_i' = (J qd)_i
//! ```
//!
//! The tanh ([`tanh`]: a series near 0, one `exp` beyond) smooths the Coulomb term over a
//! width `w` (`simulation.friction.tanh_width_m_s`): at `|v| = w` it reaches 76 % of `Fc`, at
//! `3 w` 99.5 %. Near zero velocity it acts as a viscous damper `Fc / w`, which the stability
//! check of the plant includes. There is no stiction: a slider at rest feels no friction. The
//! force enters the mechanism as `J^T F_f`.

use hilgate_config::FrictionConfig;
use mechanism::nalgebra::Vector4;

/// `|v / w|` beyond which `tanh` is exactly `+-1` in `f64` (tanh(19.07) rounds to 1).
const SATURATED: f64 = 20.0;

/// `|x|` below which [`tanh`] uses its Taylor series (the first omitted term,
/// `62 x^9 / 2835`, is below 1.2e-17 there).
const SERIES: f64 = 0.02;

/// `tanh(x)`, about twice as fast as `f64::tanh` and exactly `+-1` for `|x| >= 20`: the
/// Taylor series `x - x^3/3 + 2 x^5/15 - 17 x^7/315` for `|x| < 0.02`, otherwise
/// `sign(x) (1 - e) / (1 + e)` with `e = exp(-2 |x|)`. The absolute error is below 3e-16, so
/// the Coulomb force errs by less than 1e-15 of `Fc`.
#[inline]
#[must_use]
pub fn tanh(x: f64) -> f64 {
    let a = x.abs();
    if a < SERIES {
        let x2 = x * x;
        x * (1.0 + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 - x2 * (17.0 / 315.0))))
    } else if a >= SATURATED {
        1.0f64.copysign(x)
    } else {
        let e = (-2.0 * a).exp();
        ((1.0 - e) / (1.0 + e)).copysign(x)
    }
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

    /// The friction force on slider index `i` moving at `v` (m/s), in N along `+z_i`.
    #[must_use]
    #[inline]
    pub fn force(&self, i: usize, v: f64) -> f64 {
        let fc = self.coulomb[i];
        let coulomb = if fc == 0.0 {
            0.0
        } else {
            fc * tanh(v / self.width)
        };
        -(coulomb + self.viscous[i] * v)
    }

    /// The friction forces of the four sliders moving at `v` (m/s).
    #[must_use]
    #[inline]
    pub fn forces(&self, v: &Vector4<f64>) -> Vector4<f64> {
        Vector4::new(
            self.force(0, v[0]),
            self.force(1, v[1]),
            self.force(2, v[2]),
            self.force(3, v[3]),
        )
    }

    /// The largest damping the friction adds near zero velocity, `Fc / w + b` (N s/m), of
    /// slider index `i`.
    #[must_use]
    pub fn max_damping(&self, i: usize) -> f64 {
        self.coulomb[i] / self.width + self.viscous[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_matches_the_standard_library() {
        let mut worst = 0.0f64;
        for k in -300_000..=300_000 {
            let x = f64::from(k) * 1e-4;
            worst = worst.max((tanh(x) - x.tanh()).abs());
            let small = x * 1e-3;
            worst = worst.max((tanh(small) - small.tanh()).abs());
        }
        assert!(worst < 3e-16, "{worst:e}");
        assert_eq!(tanh(25.0), 1.0);
        assert_eq!(tanh(-25.0), -1.0);
        assert_eq!(tanh(0.0), 0.0);
    }
}
