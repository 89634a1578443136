//! Geometric parameters of the mechanism (paper section 2.1, eq. 1-2, Fig. 2).

use core::f64::consts::PI;

use nalgebra::Vector4;

use crate::error::{GeometryError, GeometryParam, KinematicsError, Quantity};

/// Geometric parameters, all in metres.
///
/// Frames (paper section 2.1): the base frame `O-XYZ` has `X` normal to the plane of legs 1
/// and 2, `Y` along `B1 B2` and `Z` up (gravity along `-Z`). The slider joints are
/// `B1 = (0, -R, z1)`, `B2 = (0, R, z2)`, `B3 = (-R3, y, z3)` (eq. 1); the platform joints in
/// the platform frame are `P1' = (0, -r, 0)`, `P2' = (0, r, 0)`, `P3' = (-r3, 0, 0)` (eq. 2).
///
/// The fields are public; call [`Geometry::validate`] once after building one by hand. The
/// per-cycle functions do not re-validate but still never return NaN: a geometry that makes
/// a result non-finite yields an error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// `R = R1 = R2` (m): distance from `O` to the guides of sliders 1 and 2, along `Y`.
    pub big_r: f64,
    /// `r = r1 = r2` (m): distance from `O'` to the platform joints `P1`, `P2`.
    pub r: f64,
    /// `R3` (m): distance from the Y-Z plane to the guide of slider 3, along `-X`.
    pub big_r3: f64,
    /// `r3` (m): distance from `O'` to the platform joint `P3`.
    pub r3: f64,
    /// `L1` (m): length of leg 1 (joint `B1` to joint `P1`).
    pub l1: f64,
    /// `L2` (m): length of leg 2.
    pub l2: f64,
    /// `L3` (m): length of leg 3.
    pub l3: f64,
    /// `p` (m): lead of the four ball screws (eq. 9 uses 4 mm).
    pub pitch: f64,
}

impl Default for Geometry {
    fn default() -> Self {
        Self::default_prototype()
    }
}

impl Geometry {
    /// The prototype used throughout the project: `R = R3 = 250 mm`, `r = r3 = 100 mm`,
    /// `L1 = L2 = L3 = 300 mm`, pitch 4 mm.
    ///
    /// At the zero pose every leg is 30 deg from the vertical and the sliders sit
    /// `sqrt(300^2 - 150^2) = 259.8 mm` above the platform. Over `y, z` in `[-60, 60] mm` and
    /// `beta` in `[-10, 10] deg` the worst leg is 44.4 deg from the vertical (its offset
    /// 90 mm short of its length) and the scaled condition number of `J` stays between 2.28
    /// and 2.85 (see `docs/model.md`).
    #[must_use]
    pub const fn default_prototype() -> Self {
        Self {
            big_r: 0.250,
            r: 0.100,
            big_r3: 0.250,
            r3: 0.100,
            l1: 0.300,
            l2: 0.300,
            l3: 0.300,
            pitch: 0.004,
        }
    }

    /// Checks the parameters: all finite and positive, each leg longer than the horizontal
    /// offset it spans at the zero pose, and `R != r` (legs 1 and 2 not parallel there).
    ///
    /// # Errors
    /// The first problem found, naming the parameter or chain.
    pub fn validate(&self) -> Result<(), GeometryError> {
        let params = [
            (GeometryParam::BigR, self.big_r),
            (GeometryParam::R, self.r),
            (GeometryParam::BigR3, self.big_r3),
            (GeometryParam::R3, self.r3),
            (GeometryParam::L1, self.l1),
            (GeometryParam::L2, self.l2),
            (GeometryParam::L3, self.l3),
            (GeometryParam::Pitch, self.pitch),
        ];
        for (param, value) in params {
            if !value.is_finite() {
                return Err(GeometryError::NonFinite { param });
            }
            if value <= 0.0 {
                return Err(GeometryError::NonPositive { param, value });
            }
        }
        let offset12 = (self.big_r - self.r).abs();
        let offset3 = (self.big_r3 - self.r3).abs();
        for (chain, leg_length, offset) in [
            (1, self.l1, offset12),
            (2, self.l2, offset12),
            (3, self.l3, offset3),
        ] {
            if leg_length <= offset {
                return Err(GeometryError::LegTooShort {
                    chain,
                    leg_length,
                    offset,
                });
            }
        }
        // Legs 1 and 2 vertical at y = 0 would make rows 1 and 2 of J parallel in y.
        if offset12 < 1e-6 * self.l1.max(self.l2) {
            return Err(GeometryError::ParallelLegs {
                offset: self.big_r - self.r,
            });
        }
        Ok(())
    }

    /// Characteristic length (m) that scales the `beta` column of the Jacobian in
    /// [`crate::condition`]: `r3`, the lever arm of the platform rotation at joint `P3`.
    #[must_use]
    pub fn characteristic_length(&self) -> f64 {
        self.r3
    }

    /// Motor radians per metre of slider travel, `2 pi / p` (eq. 9): the one factor between
    /// a slider's position, speed or acceleration and its motor's.
    #[must_use]
    pub fn rad_per_m(&self) -> f64 {
        2.0 * PI / self.pitch
    }

    /// Metres of slider travel per motor radian, `p / (2 pi)` (eq. 9): the inverse of
    /// [`Geometry::rad_per_m`].
    #[must_use]
    pub fn m_per_rad(&self) -> f64 {
        self.pitch / (2.0 * PI)
    }

    /// Motor angles `theta_i = 2 pi z_i / p` (rad) for slider positions `z_i` (m), eq. 9.
    ///
    /// # Errors
    /// [`KinematicsError::NonFinite`] for non-finite positions or an invalid pitch.
    pub fn motor_angles(&self, sliders: &Vector4<f64>) -> Result<Vector4<f64>, KinematicsError> {
        self.scale(sliders, self.rad_per_m())
    }

    /// Slider positions `z_i = p theta_i / (2 pi)` (m) for motor angles `theta_i` (rad), the
    /// inverse of eq. 9.
    ///
    /// # Errors
    /// [`KinematicsError::NonFinite`] for non-finite angles or an invalid pitch.
    pub fn sliders_from_angles(
        &self,
        angles: &Vector4<f64>,
    ) -> Result<Vector4<f64>, KinematicsError> {
        self.scale(angles, self.m_per_rad())
    }

    fn scale(&self, v: &Vector4<f64>, k: f64) -> Result<Vector4<f64>, KinematicsError> {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(KinematicsError::NonFinite {
                quantity: Quantity::SliderPositions,
            });
        }
        if !(self.pitch.is_finite() && self.pitch > 0.0) {
            return Err(KinematicsError::NonFinite {
                quantity: Quantity::Geometry,
            });
        }
        let out = v * k;
        if out.iter().all(|x| x.is_finite()) {
            Ok(out)
        } else {
            Err(KinematicsError::NonFinite {
                quantity: Quantity::SliderPositions,
            })
        }
    }
}
