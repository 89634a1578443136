//! The redundant chain 4 in force mode (paper section 3.1, Fig. 3): the cyclic synchronous
//! torque (CST) target of its drive.
//!
//! The drive must (a) push slider 4 with the desired force `f4` and (b) accelerate its own
//! rotor and screw along the motion that chains 1-3 impose (`z4 = -y`, eq. 8). With the
//! paper's force-to-current factor `i = Kc F`, `Kc = p / (2 pi eta Kt)`, `Kt = 1.5 Ktp`:
//!
//! `T = Kt i = J theta4_d'' + p f4 / (2 pi eta)`,   `theta4_d = 2 pi z4_d / p` (eq. 9).
//!
//! The paper's Fig. 3 feeds only `Kc f4`; without the inertia term the other chains would have
//! to drag the chain-4 rotor through the mechanism, an internal force of
//! `J (2 pi / p)^2 z4''` on slider 4. With the paper's `J = 0.318 kg m^2` that reflected mass is
//! about 7.8e5 kg: on the circle (`y'' = 0.49 m/s^2`) the inertia term is about 245 N m while a
//! 100 N `f4` needs only 0.07 N m. So the inertia feed-forward dominates, and with the printed
//! `J` it exceeds any plausible rated torque (it saturates the i16 target, flagged). See
//! docs/control.md.
//!
//! CiA 402 target torque (0x6071) is an i16 in per mille of the rated torque (0x6076).

use mechanism::{MotorParams, Screw};

use super::error::ControlError;

/// The chain-4 drive: rotor inertia, screw, torque constant and rated torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedundantDrive {
    /// Rotor (plus screw) inertia on the motor axis `J` (kg m^2).
    pub inertia_kg_m2: f64,
    /// The ball screw (pitch, efficiency).
    pub screw: Screw,
    /// Torque constant `Kt = 1.5 Ktp` (N m/A).
    pub torque_constant_nm_per_a: f64,
    /// Rated torque (N m), the unit of the CST target (0x6076).
    pub rated_torque_nm: f64,
}

/// The CST command of chain 4 for one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Chain4Command {
    /// Desired slider force `f4` (N).
    pub force_n: f64,
    /// Desired motor acceleration `theta4_d''` (rad/s^2).
    pub alpha_rad_s2: f64,
    /// `J theta4_d''` (N m).
    pub inertia_torque_nm: f64,
    /// `p f4 / (2 pi eta)` (N m).
    pub force_torque_nm: f64,
    /// Total target torque (N m).
    pub torque_nm: f64,
    /// The corresponding winding current `T / Kt = Kc f4 + J theta4_d'' / Kt` (A).
    pub current_a: f64,
    /// Target torque in per mille of the rated torque, saturated to the i16 range.
    pub torque_permille: i16,
    /// The per-mille value was saturated.
    pub saturated: bool,
}

impl RedundantDrive {
    /// The drive of `motor` (its `J` and `Kt = 1.5 Ktp`) with `screw` and the rated torque
    /// (N m).
    ///
    /// # Errors
    /// [`ControlError::Motor`] for invalid motor or screw parameters,
    /// [`ControlError::InvalidParameter`] for a non-positive rated torque.
    pub fn new(
        motor: &MotorParams,
        screw: Screw,
        rated_torque_nm: f64,
    ) -> Result<Self, ControlError> {
        motor.validate()?;
        screw.validate()?;
        if !(rated_torque_nm.is_finite() && rated_torque_nm > 0.0) {
            return Err(ControlError::InvalidParameter {
                what: "rated torque",
                value: rated_torque_nm,
            });
        }
        Ok(Self {
            inertia_kg_m2: motor.j,
            screw,
            torque_constant_nm_per_a: motor.torque_constant()?,
            rated_torque_nm,
        })
    }

    /// `Kc = p / (2 pi eta Kt)` (A/N).
    ///
    /// # Errors
    /// [`ControlError::Motor`] for an invalid screw or torque constant (a drive built by
    /// [`new`](Self::new) has neither, unless its public fields were changed since).
    pub fn kc(&self) -> Result<f64, ControlError> {
        Ok(self.screw.kc(self.torque_constant_nm_per_a)?)
    }

    /// The CST command for the force `f4` (N) and the desired motor acceleration
    /// `theta4_d''` (rad/s^2) (module doc).
    ///
    /// # Errors
    /// [`ControlError::NonFinite`] (chain 4) for non-finite inputs.
    pub fn command(&self, f4_n: f64, alpha_rad_s2: f64) -> Result<Chain4Command, ControlError> {
        if !(f4_n.is_finite() && alpha_rad_s2.is_finite()) {
            return Err(ControlError::NonFinite {
                chain: 4,
                quantity: "force or acceleration",
            });
        }
        let inertia_torque_nm = self.inertia_kg_m2 * alpha_rad_s2;
        let force_torque_nm = self.screw.load_torque(f4_n)?;
        let torque_nm = inertia_torque_nm + force_torque_nm;
        let (torque_permille, saturated) = torque_permille(torque_nm, self.rated_torque_nm);
        Ok(Chain4Command {
            force_n: f4_n,
            alpha_rad_s2,
            inertia_torque_nm,
            force_torque_nm,
            torque_nm,
            current_a: torque_nm / self.torque_constant_nm_per_a,
            torque_permille,
            saturated,
        })
    }
}

/// `torque / rated * 1000`, rounded and saturated to the i16 range (CiA 402 0x6071); the flag
/// says whether it saturated. A non-finite torque gives `(0, true)`.
#[must_use]
pub fn torque_permille(torque_nm: f64, rated_torque_nm: f64) -> (i16, bool) {
    let v = (torque_nm / rated_torque_nm * 1000.0).round();
    if !v.is_finite() {
        return (0, true);
    }
    if v > f64::from(i16::MAX) {
        (i16::MAX, true)
    } else if v < f64::from(i16::MIN) {
        (i16::MIN, true)
    } else {
        // In range by the checks above.
        #[allow(clippy::cast_possible_truncation)]
        let p = v as i16;
        (p, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kc_and_torque_follow_the_paper() {
        let motor = MotorParams::paper();
        let drive = RedundantDrive::new(&motor, Screw::default(), 3.0).unwrap();
        // Kc = 0.004 / (2 pi 0.9 1.005) = 7.04e-4 A/N.
        let kc = drive.kc().unwrap();
        assert!((kc - 7.038e-4).abs() < 1e-6, "{kc}");
        let c = drive.command(100.0, 0.0).unwrap();
        assert!((c.current_a - 100.0 * kc).abs() < 1e-12);
        assert_eq!(c.torque_permille, 24); // 0.0707 N m of 3 N m
        let c = drive.command(0.0, 771.0).unwrap();
        assert!((c.inertia_torque_nm - 245.2).abs() < 0.1);
        // 245 N m is 81.7 times the 3 N m rating: beyond the i16 per-mille range.
        assert!(c.saturated && c.torque_permille == i16::MAX);
        let c = drive.command(0.0, 10.0).unwrap();
        assert!(!c.saturated && c.torque_permille == 1060);
        let c = drive.command(0.0, 1e6).unwrap();
        assert!(c.saturated && c.torque_permille == i16::MAX);
        assert_eq!(torque_permille(f64::NAN, 3.0), (0, true));
        assert_eq!(torque_permille(-1e9, 3.0), (i16::MIN, true));
    }

    #[test]
    fn kc_of_a_drive_with_a_broken_torque_constant_is_an_error_not_nan() {
        let motor = MotorParams::paper();
        let mut drive = RedundantDrive::new(&motor, Screw::default(), 3.0).unwrap();
        drive.torque_constant_nm_per_a = 0.0;
        let e = drive.kc().unwrap_err();
        assert!(matches!(e, ControlError::Motor(_)), "{e:?}");
        assert!(e.to_string().starts_with("motor model: "), "{e}");
    }
}
