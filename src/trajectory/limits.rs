//! Motion and drive limits in SI units (from `[trajectory.limits]`).

use core::f64::consts::PI;

use hilgate_config::MotionLimitsConfig;

use super::error::TrajectoryError;

/// Motion and drive limits (SI). See `docs/control.md` for which apply where.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// Translational speed `|(y', z')|` of point-to-point moves (m/s).
    pub max_speed_m_s: f64,
    /// Rotation rate `|beta'|` of point-to-point moves (rad/s).
    pub max_rate_rad_s: f64,
    /// Acceleration of every slider (m/s^2).
    pub max_drive_accel_m_s2: f64,
    /// Translational jerk of planned profiles (m/s^3).
    pub max_jerk_m_s3: f64,
    /// Speed of every motor (rad/s).
    pub max_motor_speed_rad_s: f64,
    /// Smallest `L_i - |d_i|` (m).
    pub min_workspace_margin_m: f64,
    /// Largest scaled condition number of `J`.
    pub max_condition: f64,
    /// Software position limits of sliders 1-4 (m; `[safety]`, see
    /// [`with_slider_limits`](Self::with_slider_limits)); unbounded by default.
    pub slider_min_m: [f64; 4],
    pub slider_max_m: [f64; 4],
}

impl Default for MotionLimits {
    /// The paper's experiment (section 5): 6 m/min, 12 deg/s, 1 g per drive; 100 m/s^3 jerk,
    /// 6000 rpm, 30 mm workspace margin, condition 6 (the defaults of
    /// `config/default.toml`).
    fn default() -> Self {
        Self {
            max_speed_m_s: 0.1,
            max_rate_rad_s: 12f64.to_radians(),
            max_drive_accel_m_s2: mechanism::STANDARD_GRAVITY,
            max_jerk_m_s3: 100.0,
            max_motor_speed_rad_s: 6000.0 * 2.0 * PI / 60.0,
            min_workspace_margin_m: 0.030,
            max_condition: 6.0,
            slider_min_m: [f64::NEG_INFINITY; 4],
            slider_max_m: [f64::INFINITY; 4],
        }
    }
}

impl MotionLimits {
    /// From the configuration section (units converted).
    #[must_use]
    pub fn from_config(c: &MotionLimitsConfig) -> Self {
        Self {
            max_speed_m_s: c.max_speed_mm_s * 1e-3,
            max_rate_rad_s: c.max_rate_deg_s.to_radians(),
            max_drive_accel_m_s2: c.max_drive_accel_m_s2,
            max_jerk_m_s3: c.max_jerk_m_s3,
            max_motor_speed_rad_s: c.max_motor_speed_rpm * 2.0 * PI / 60.0,
            min_workspace_margin_m: c.min_workspace_margin_mm * 1e-3,
            max_condition: c.max_condition,
            slider_min_m: [f64::NEG_INFINITY; 4],
            slider_max_m: [f64::INFINITY; 4],
        }
    }

    /// With the sliders' software limits of `[safety]` (mm there), which the gateway also
    /// checks every motion cycle.
    #[must_use]
    pub fn with_slider_limits(mut self, s: &hilgate_config::SafetyConfig) -> Self {
        self.slider_min_m = s.slider_min_mm.map(|x| x * 1e-3);
        self.slider_max_m = s.slider_max_mm.map(|x| x * 1e-3);
        self
    }

    /// Checks that every limit is positive and finite (the margin may be 0).
    ///
    /// # Errors
    /// [`TrajectoryError::InvalidParameter`] naming the first bad limit.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let positive = [
            ("max_speed", self.max_speed_m_s),
            ("max_rate", self.max_rate_rad_s),
            ("max_drive_accel", self.max_drive_accel_m_s2),
            ("max_jerk", self.max_jerk_m_s3),
            ("max_motor_speed", self.max_motor_speed_rad_s),
            ("max_condition", self.max_condition),
        ];
        for (what, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(TrajectoryError::InvalidParameter { what, value });
            }
        }
        let m = self.min_workspace_margin_m;
        if !(m.is_finite() && m >= 0.0) {
            return Err(TrajectoryError::InvalidParameter {
                what: "min_workspace_margin",
                value: m,
            });
        }
        Ok(())
    }
}
