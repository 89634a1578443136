//! Parameter variations: the true plant differs from the nominal model the gateway uses
//! (eq. 16's `Delta a1`, `Delta a2`, `Delta b`), plus mass and geometry errors.
//!
//! Every percentage applies as `true = nominal * (1 + pct / 100)` and to all four motors
//! alike. The drive's loop gains (`Kpre`, `Kv`, `Ka`, `Ki`) are electronics and stay nominal;
//! `Rp`, `Lp`, `J` and `Ktp` (torque and back-EMF) vary.

use hilgate_config::PerturbationConfig;
use mechanism::nalgebra::Vector4;
use mechanism::{MassProperties, MotorError, MotorParams};

/// The configured parameter variations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbation {
    /// Winding resistance `Rp` (%).
    pub r_p_pct: f64,
    /// Winding inductance `Lp` (%).
    pub l_p_pct: f64,
    /// Rotor inertia `J` (%).
    pub j_pct: f64,
    /// Torque constant `Ktp` (%).
    pub k_tp_pct: f64,
    /// Every mass and inertia of the mechanism (%).
    pub mass_pct: f64,
    /// Geometry error of each chain (m): true slider position minus the nominal one.
    pub geometry_error: Vector4<f64>,
}

fn scale(value: f64, pct: f64) -> f64 {
    value * (1.0 + pct / 100.0)
}

impl Perturbation {
    /// No variation: the true plant is the nominal model.
    pub const NONE: Self = Self {
        r_p_pct: 0.0,
        l_p_pct: 0.0,
        j_pct: 0.0,
        k_tp_pct: 0.0,
        mass_pct: 0.0,
        geometry_error: Vector4::new(0.0, 0.0, 0.0, 0.0),
    };

    /// From `[simulation.perturbation]` (geometry errors given in mm).
    #[must_use]
    pub fn from_config(c: &PerturbationConfig) -> Self {
        let e = c.geometry_error_mm;
        Self {
            r_p_pct: c.r_p_pct,
            l_p_pct: c.l_p_pct,
            j_pct: c.j_pct,
            k_tp_pct: c.k_tp_pct,
            mass_pct: c.mass_pct,
            geometry_error: Vector4::new(e[0], e[1], e[2], e[3]) * 1e-3,
        }
    }

    /// The true motor for the nominal one.
    #[must_use]
    pub fn actual_motor(&self, nominal: &MotorParams) -> MotorParams {
        MotorParams {
            r_p: scale(nominal.r_p, self.r_p_pct),
            l_p: scale(nominal.l_p, self.l_p_pct),
            j: scale(nominal.j, self.j_pct),
            k_tp: scale(nominal.k_tp, self.k_tp_pct),
            ..*nominal
        }
    }

    /// The true masses and inertias for the nominal ones.
    #[must_use]
    pub fn actual_masses(&self, nominal: &MassProperties) -> MassProperties {
        let s = |v: f64| scale(v, self.mass_pct);
        MassProperties {
            platform_mass: s(nominal.platform_mass),
            platform_inertia: s(nominal.platform_inertia),
            leg_mass: nominal.leg_mass.map(s),
            slider_mass: nominal.slider_mass.map(s),
            carriage_mass: s(nominal.carriage_mass),
        }
    }
}

/// The coefficients of eq. 15, `x3' = a1 x3 + a2 x2 + b u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eq15 {
    /// `a1 = -(Rp + Ka Ki) / Lp` (1/s).
    pub a1: f64,
    /// `a2 = -1.5 Ktp (Ktp + Ka Kv Kpre) / (Lp J)` (1/s^2).
    pub a2: f64,
    /// `b = 1.5 Ktp Ka Kpre / (Lp J)` (rad/s^3 per unit of `u`).
    pub b: f64,
}

impl Eq15 {
    /// The coefficients of a motor.
    ///
    /// # Errors
    /// [`MotorError`] for invalid parameters.
    pub fn of(m: &MotorParams) -> Result<Self, MotorError> {
        Ok(Self {
            a1: m.a1()?,
            a2: m.a2()?,
            b: m.b()?,
        })
    }
}

/// Eq. 16's structured uncertainty: the true coefficients minus the nominal ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorUncertainty {
    /// The nominal coefficients (what the controller assumes).
    pub nominal: Eq15,
    /// The true coefficients.
    pub actual: Eq15,
    /// `Delta a1 = a1_true - a1` (1/s).
    pub delta_a1: f64,
    /// `Delta a2 = a2_true - a2` (1/s^2).
    pub delta_a2: f64,
    /// `Delta b = b_true - b`.
    pub delta_b: f64,
}

impl MotorUncertainty {
    /// The uncertainty of `actual` relative to `nominal`.
    ///
    /// # Errors
    /// [`MotorError`] for invalid parameters.
    pub fn new(nominal: &MotorParams, actual: &MotorParams) -> Result<Self, MotorError> {
        let (n, a) = (Eq15::of(nominal)?, Eq15::of(actual)?);
        Ok(Self {
            nominal: n,
            actual: a,
            delta_a1: a.a1 - n.a1,
            delta_a2: a.a2 - n.a2,
            delta_b: a.b - n.b,
        })
    }
}
