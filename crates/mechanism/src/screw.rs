//! The ball screw between each motor and its slider: `z = p theta / (2 pi)` (eq. 9), load
//! torque `T = F p / (2 pi eta)`, and the force-to-current factor `Kc = p / (2 pi eta Kt)` of
//! the force-mode chain (paper Fig. 3).

use core::f64::consts::PI;

use crate::error::{MotorError, MotorParam, Quantity};
use crate::geometry::Geometry;

/// A ball screw: lead `pitch` (m per revolution) and efficiency `eta` in `(0, 1]`.
///
/// The efficiency is applied as a driving efficiency whatever the sign of the force (the
/// motor needs `1/eta` more torque than an ideal screw), as in the paper's `Kc`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Screw {
    /// Lead `p` (m): slider travel per motor revolution.
    pub pitch: f64,
    /// Efficiency `eta` (dimensionless, `(0, 1]`).
    pub efficiency: f64,
}

impl Default for Screw {
    /// 4 mm lead, efficiency 0.9 (typical of a ground ball screw).
    fn default() -> Self {
        Self {
            pitch: 0.004,
            efficiency: 0.9,
        }
    }
}

impl Screw {
    /// A validated screw.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for a non-positive or non-finite `pitch`, or an
    /// `efficiency` outside `(0, 1]`.
    pub fn new(pitch: f64, efficiency: f64) -> Result<Self, MotorError> {
        let s = Self { pitch, efficiency };
        s.validate()?;
        Ok(s)
    }

    /// The screw of `geometry` (its `pitch`) with efficiency `efficiency`.
    ///
    /// # Errors
    /// As [`Screw::new`].
    pub fn from_geometry(geometry: &Geometry, efficiency: f64) -> Result<Self, MotorError> {
        Self::new(geometry.pitch, efficiency)
    }

    /// Motor radians per metre of slider travel, `2 pi / p` (eq. 9), as
    /// [`Geometry::rad_per_m`].
    #[must_use]
    pub fn rad_per_m(&self) -> f64 {
        2.0 * PI / self.pitch
    }

    /// Checks the parameters.
    ///
    /// # Errors
    /// As [`Screw::new`].
    pub fn validate(&self) -> Result<(), MotorError> {
        if !(self.pitch.is_finite() && self.pitch > 0.0) {
            return Err(MotorError::InvalidParameter {
                param: MotorParam::Pitch,
                value: self.pitch,
            });
        }
        if !(self.efficiency > 0.0 && self.efficiency <= 1.0) {
            return Err(MotorError::InvalidParameter {
                param: MotorParam::Efficiency,
                value: self.efficiency,
            });
        }
        Ok(())
    }

    /// Motor load torque `T = F p / (2 pi eta)` (N m) for a slider force `F` (N).
    ///
    /// # Errors
    /// [`MotorError::NonFinite`] for a non-finite force, [`MotorError::InvalidParameter`] for
    /// an invalid screw (as for every method here).
    pub fn load_torque(&self, force: f64) -> Result<f64, MotorError> {
        self.validate()?;
        finite(
            force * self.pitch / (2.0 * PI * self.efficiency),
            force,
            Quantity::ScrewForce,
        )
    }

    /// Slider force `F = 2 pi eta T / p` (N) for a motor torque `T` (N m), the inverse of
    /// [`Screw::load_torque`].
    ///
    /// # Errors
    /// [`MotorError::NonFinite`] for a non-finite torque.
    pub fn force(&self, torque: f64) -> Result<f64, MotorError> {
        self.validate()?;
        finite(
            torque * 2.0 * PI * self.efficiency / self.pitch,
            torque,
            Quantity::ScrewTorque,
        )
    }

    /// `Kc = p / (2 pi eta Kt)` (A/N): motor current per newton of slider force, for the
    /// torque constant `kt` (N m/A; use [`crate::MotorParams::torque_constant`], `1.5 Ktp`).
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for a non-positive or non-finite `kt`.
    pub fn kc(&self, kt: f64) -> Result<f64, MotorError> {
        self.validate()?;
        if !(kt.is_finite() && kt > 0.0) {
            return Err(MotorError::InvalidParameter {
                param: MotorParam::TorqueConstant,
                value: kt,
            });
        }
        Ok(self.pitch / (2.0 * PI * self.efficiency * kt))
    }

    /// The rotor inertia `j` (kg m^2) seen at the slider as a mass `j (2 pi / p)^2` (kg,
    /// lossless). The paper's `J = 0.318 kg m^2` at 4 mm gives about 7.8e5 kg.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for a negative or non-finite `j` (or an invalid
    /// screw).
    pub fn reflected_mass(&self, j: f64) -> Result<f64, MotorError> {
        self.validate()?;
        if !(j.is_finite() && j >= 0.0) {
            return Err(MotorError::InvalidParameter {
                param: MotorParam::J,
                value: j,
            });
        }
        let k = self.rad_per_m();
        finite(j * k * k, j, Quantity::ScrewTorque)
    }
}

fn finite(value: f64, input: f64, quantity: Quantity) -> Result<f64, MotorError> {
    if input.is_finite() && value.is_finite() {
        Ok(value)
    } else {
        Err(MotorError::NonFinite { quantity })
    }
}
