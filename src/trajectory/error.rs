//! Planning and checking errors.

use core::f64::consts::PI;
use core::fmt;

use mechanism::KinematicsError;

use super::plan::SegmentLabel;

/// A limited quantity, for [`TrajectoryError::Limit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitQuantity {
    /// Translational speed `|(y', z')|`.
    Speed,
    /// Rotation rate `|beta'|`.
    RotationRate,
    /// Slider acceleration `|z_i''|`.
    DriveAcceleration,
    /// Motor speed `|theta_i'|`.
    MotorSpeed,
    /// Translational jerk `|(y''', z''')|`.
    Jerk,
    /// `L_i - |d_i|`, how far leg `i` is from horizontal (a lower bound).
    WorkspaceMargin,
    /// Scaled condition number of `J`.
    Condition,
    /// Slider position below its software limit (`safety.slider_min_mm`).
    SliderBelowMin,
    /// Slider position above its software limit (`safety.slider_max_mm`).
    SliderAboveMax,
}

impl LimitQuantity {
    /// Display unit and the factor from SI to it.
    #[must_use]
    pub fn unit(self) -> (&'static str, f64) {
        match self {
            Self::Speed => ("mm/s", 1e3),
            Self::RotationRate => ("deg/s", 180.0 / PI),
            Self::DriveAcceleration => ("m/s^2", 1.0),
            Self::MotorSpeed => ("rpm", 60.0 / (2.0 * PI)),
            Self::Jerk => ("m/s^3", 1.0),
            Self::WorkspaceMargin => ("mm", 1e3),
            Self::Condition => ("", 1.0),
            Self::SliderBelowMin | Self::SliderAboveMax => ("mm", 1e3),
        }
    }

    /// Whether the limit is a lower bound.
    #[must_use]
    pub fn is_lower_bound(self) -> bool {
        matches!(self, Self::WorkspaceMargin | Self::SliderBelowMin)
    }
}

impl fmt::Display for LimitQuantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Speed => "translational speed",
            Self::RotationRate => "rotation rate",
            Self::DriveAcceleration => "drive acceleration",
            Self::MotorSpeed => "motor speed",
            Self::Jerk => "translational jerk",
            Self::WorkspaceMargin => "workspace margin",
            Self::Condition => "condition number of J",
            Self::SliderBelowMin => "slider position (safety.slider_min_mm)",
            Self::SliderAboveMax => "slider position (safety.slider_max_mm)",
        })
    }
}

/// Displays `value` of `quantity` in its unit.
struct Shown(LimitQuantity, f64);

impl fmt::Display for Shown {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (unit, k) = self.0.unit();
        if unit.is_empty() {
            write!(f, "{:.4}", self.1 * k)
        } else {
            write!(f, "{:.4} {unit}", self.1 * k)
        }
    }
}

/// " of chain N" or nothing.
struct OfChain(Option<u8>);

impl fmt::Display for OfChain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(c) => write!(f, " of chain {c}"),
            None => Ok(()),
        }
    }
}

/// Why a trajectory could not be planned or fails its check.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TrajectoryError {
    /// The pose at `t` is outside the workspace (inverse kinematics fails; the source names
    /// the chain).
    #[error("{label} (segment {index}) at t = {t:.4} s: {source}")]
    Workspace {
        /// Index of the segment.
        index: usize,
        /// The segment.
        label: SegmentLabel,
        /// Time (s).
        t: f64,
        /// The inverse-kinematics failure.
        #[source]
        source: KinematicsError,
    },
    /// A limit is exceeded at `t`.
    #[error(
        "{label} (segment {index}) at t = {t:.4} s: {quantity}{} is {}, {} the limit {}",
        OfChain(*chain),
        Shown(*quantity, *value),
        if quantity.is_lower_bound() { "below" } else { "above" },
        Shown(*quantity, *limit)
    )]
    Limit {
        /// Index of the segment.
        index: usize,
        /// The segment.
        label: SegmentLabel,
        /// Time (s).
        t: f64,
        /// The quantity.
        quantity: LimitQuantity,
        /// The chain (1..4) for per-drive or per-leg quantities.
        chain: Option<u8>,
        /// The value (SI).
        value: f64,
        /// The limit (SI).
        limit: f64,
    },
    /// A limit or a planning parameter is not positive and finite.
    #[error("invalid trajectory parameter {what} = {value}: it must be positive and finite")]
    InvalidParameter {
        /// The parameter.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// A waypoint file could not be read or parsed.
    #[error("waypoint file {origin}: {message}")]
    Waypoints {
        /// The file (or "text").
        origin: String,
        /// What is wrong.
        message: String,
    },
}
