//! The `[trajectory]` section: which reference the gateway runs, the limits every plan is
//! checked against before any motion starts, and the parameters of the paper's two
//! experiments (the simulated circle of section 4 and the Table 1 path of section 5). The
//! planner and the check live in `hilgate::trajectory`; `docs/control.md` explains the limits.

use serde::{Deserialize, Serialize};

use crate::error::Issue;
use crate::schema::Config;

/// Which reference trajectory runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrajectoryKind {
    /// The paper's simulated circle (section 4): `y = R cos(2 pi t / T)`, `z = R sin(...)`.
    Circle,
    /// The paper's experiment (section 5): Table 1 points P1..P13, repeated.
    Table1,
    /// A waypoint list from a TOML file (`waypoints_file`).
    Waypoints,
}

impl TrajectoryKind {
    /// The name used in the configuration file.
    pub fn name(self) -> &'static str {
        match self {
            TrajectoryKind::Circle => "circle",
            TrajectoryKind::Table1 => "table1",
            TrajectoryKind::Waypoints => "waypoints",
        }
    }
}

/// `[trajectory]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// circle | table1 | waypoints.
    pub kind: TrajectoryKind,
    /// For `kind = "waypoints"`: a TOML file of `[[waypoint]]` tables (`y_mm`, `z_mm`,
    /// `beta_deg`, `dwell_s`, optional `speed_mm_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints_file: Option<String>,
    /// Time scale of the trajectory, 0 < s <= 1 (`hilgate run --speed-scale`): the path is
    /// followed at `s` times its speed (its time stretched by 1/s: speeds times s,
    /// accelerations s^2, jerks s^3). Absent: as planned. For a first enable on the rig.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_scale: Option<f64>,
    /// Sampling step of the pre-motion check (ms).
    pub check_step_ms: f64,
    pub limits: MotionLimitsConfig,
    pub circle: CircleConfig,
    pub table1: Table1Config,
}

/// `[trajectory.limits]`: motion and drive limits (paper section 5: 6 m/min, 12 deg/s, 1 g
/// per drive). The speed and rate limits bind point-to-point moves (Table 1, waypoint lists,
/// the circle's approach); the circle itself is checked against the drive limits only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionLimitsConfig {
    /// Translational speed `|(y', z')|` of point-to-point moves (100 mm/s = 6 m/min).
    pub max_speed_mm_s: f64,
    /// Rotation rate `|beta'|` of point-to-point moves.
    pub max_rate_deg_s: f64,
    /// Acceleration of every slider (1 g).
    pub max_drive_accel_m_s2: f64,
    /// Translational jerk `|(y''', z''')|` of the planned profiles.
    pub max_jerk_m_s3: f64,
    /// Speed of every motor.
    pub max_motor_speed_rpm: f64,
    /// Smallest allowed `L_i - |d_i|` (how far each leg is from horizontal).
    pub min_workspace_margin_mm: f64,
    /// Largest allowed scaled condition number of the Jacobian.
    pub max_condition: f64,
}

/// `[trajectory.circle]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleConfig {
    pub radius_mm: f64,
    /// One revolution (the paper: 2 s, i.e. `pi t`).
    pub period_s: f64,
    /// Revolutions at full speed (between the run-in and the run-out).
    pub revolutions: u32,
    /// Start and end at the zero pose with jerk-limited moves to and from the circle.
    pub approach: bool,
    /// Duration of the run-in (phase rate from 0 to full) and of the run-out (s); 0 starts
    /// the circle at full speed (the paper's reference, only without `approach`).
    pub ramp_s: f64,
}

/// `[trajectory.table1]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table1Config {
    /// Stay at each test point (s).
    pub dwell_s: f64,
    /// Counter-clockwise runs through P1..P13 (the paper: 20).
    pub repetitions: u32,
}

fn range(issues: &mut Vec<Issue>, key: &str, v: f64, min: f64, max: f64) {
    if !v.is_finite() || v < min || v > max {
        issues.push(Issue {
            key: key.to_string(),
            message: format!("{v} is outside the allowed range {min} ..= {max}"),
        });
    }
}

fn positive(issues: &mut Vec<Issue>, key: &str, v: f64, max: f64) {
    if !v.is_finite() || v <= 0.0 || v > max {
        issues.push(Issue {
            key: key.to_string(),
            message: format!("{v} must be greater than 0 and at most {max}"),
        });
    }
}

/// Range and consistency checks of `[trajectory]`, appended to `issues` (called from
/// `validate::check`).
pub(crate) fn check_trajectory(config: &Config, issues: &mut Vec<Issue>) {
    let t = &config.trajectory;
    range(
        issues,
        "trajectory.check_step_ms",
        t.check_step_ms,
        0.01,
        100.0,
    );
    if let Some(scale) = t.speed_scale
        && !(scale.is_finite() && scale > 0.0 && scale <= 1.0)
    {
        issues.push(Issue {
            key: "trajectory.speed_scale".to_string(),
            message: format!(
                "{scale}: give a time scale 0 < s <= 1 (0.1: a tenth of the planned speed)"
            ),
        });
    }
    if t.kind == TrajectoryKind::Waypoints
        && t.waypoints_file
            .as_deref()
            .is_none_or(|f| f.trim().is_empty())
    {
        issues.push(Issue {
            key: "trajectory.waypoints_file".to_string(),
            message: "kind = \"waypoints\" needs waypoints_file = \"PATH\" (a TOML file of \
                      [[waypoint]] tables)"
                .to_string(),
        });
    }

    let l = &t.limits;
    positive(
        issues,
        "trajectory.limits.max_speed_mm_s",
        l.max_speed_mm_s,
        10_000.0,
    );
    positive(
        issues,
        "trajectory.limits.max_rate_deg_s",
        l.max_rate_deg_s,
        3600.0,
    );
    positive(
        issues,
        "trajectory.limits.max_drive_accel_m_s2",
        l.max_drive_accel_m_s2,
        1000.0,
    );
    positive(
        issues,
        "trajectory.limits.max_jerk_m_s3",
        l.max_jerk_m_s3,
        1e6,
    );
    positive(
        issues,
        "trajectory.limits.max_motor_speed_rpm",
        l.max_motor_speed_rpm,
        100_000.0,
    );
    range(
        issues,
        "trajectory.limits.min_workspace_margin_mm",
        l.min_workspace_margin_mm,
        0.0,
        5000.0,
    );
    range(
        issues,
        "trajectory.limits.max_condition",
        l.max_condition,
        1.0,
        1e6,
    );

    let c = &t.circle;
    positive(issues, "trajectory.circle.radius_mm", c.radius_mm, 5000.0);
    positive(issues, "trajectory.circle.period_s", c.period_s, 3600.0);
    if !(1..=100_000).contains(&c.revolutions) {
        issues.push(Issue {
            key: "trajectory.circle.revolutions".to_string(),
            message: format!(
                "{} is outside the allowed range 1 ..= 100000",
                c.revolutions
            ),
        });
    }
    range(issues, "trajectory.circle.ramp_s", c.ramp_s, 0.0, 3600.0);
    if c.approach && c.ramp_s <= 0.0 {
        issues.push(Issue {
            key: "trajectory.circle.ramp_s".to_string(),
            message: "approach = true starts the circle from rest: ramp_s must be greater than 0 \
                      (the run-in from rest to full speed), or set approach = false"
                .to_string(),
        });
    }

    let p = &t.table1;
    range(issues, "trajectory.table1.dwell_s", p.dwell_s, 0.0, 3600.0);
    if !(1..=10_000).contains(&p.repetitions) {
        issues.push(Issue {
            key: "trajectory.table1.repetitions".to_string(),
            message: format!("{} is outside the allowed range 1 ..= 10000", p.repetitions),
        });
    }
}

#[cfg(test)]
mod tests {
    use crate::{ConfigError, DEFAULT_TOML, TrajectoryKind, from_toml_str};

    fn issues(text: &str) -> Vec<String> {
        match from_toml_str(text, "test.toml") {
            Err(ConfigError::Invalid { issues, .. }) => {
                issues.iter().map(ToString::to_string).collect()
            }
            other => panic!("expected validation issues, got {other:?}"),
        }
    }

    fn with(replace: &str, by: &str) -> String {
        assert!(
            DEFAULT_TOML.contains(replace),
            "default.toml has no `{replace}`"
        );
        DEFAULT_TOML.replacen(replace, by, 1)
    }

    #[test]
    fn default_trajectory_section() {
        let c = from_toml_str(DEFAULT_TOML, "default").unwrap();
        let t = &c.trajectory;
        assert_eq!(t.kind, TrajectoryKind::Circle);
        assert_eq!(t.limits.max_speed_mm_s, 100.0);
        assert_eq!(t.limits.max_rate_deg_s, 12.0);
        assert_eq!(t.limits.max_drive_accel_m_s2, 9.80665);
        assert_eq!(t.circle.radius_mm, 50.0);
        assert_eq!(t.circle.period_s, 2.0);
        assert_eq!(t.table1.repetitions, 20);
    }

    #[test]
    fn trajectory_issues_name_the_key() {
        let found = issues(&with("max_speed_mm_s = 100.0", "max_speed_mm_s = -1.0"));
        assert_eq!(found.len(), 1, "{found:?}");
        assert!(
            found[0].starts_with("trajectory.limits.max_speed_mm_s: -1"),
            "{found:?}"
        );

        let found = issues(&with("kind = \"circle\"", "kind = \"waypoints\""));
        assert!(
            found[0].starts_with("trajectory.waypoints_file"),
            "{found:?}"
        );

        let found = issues(&with("ramp_s = 1.0", "ramp_s = 0.0"));
        assert!(
            found[0].starts_with("trajectory.circle.ramp_s"),
            "{found:?}"
        );
        let ok =
            with("ramp_s = 1.0", "ramp_s = 0.0").replacen("approach = true", "approach = false", 1);
        assert!(from_toml_str(&ok, "t").is_ok());

        let found = issues(&with("max_condition = 6.0", "max_condition = 0.5"));
        assert!(
            found[0].starts_with("trajectory.limits.max_condition"),
            "{found:?}"
        );
    }

    #[test]
    fn unknown_trajectory_key_is_rejected() {
        let text = with(
            "check_step_ms = 1.0",
            "check_step_ms = 1.0\ncheck_step_s = 1.0",
        );
        let err = from_toml_str(&text, "t").unwrap_err();
        assert!(err.to_string().contains("check_step_s"), "{err}");
    }
}
