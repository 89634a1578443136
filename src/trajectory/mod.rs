//! Reference trajectories for the platform pose `q = (y, z, beta)` and their pre-motion check
//! (see `docs/control.md`, "Trajectories and limits").
//!
//! * [`circle`]: the paper's simulated circle (section 4), `y = 50 cos(pi t)` mm,
//!   `z = 50 sin(pi t)` mm, `beta = 0`, with an optional jerk-limited approach from the zero
//!   pose and a smooth run-in and run-out of the phase rate.
//! * [`table1`]: the paper's experiment (section 5): the 13 test points of Table 1
//!   ([`TABLE1_POINTS_MM`], print errors corrected) with a dwell at each, repeated.
//! * [`waypoints`]: a list from a TOML file ([`WaypointFile`]).
//!
//! Every plan is a [`Plan`] implementing [`Trajectory`]: `q, q', q'', q'''` at any `t` as a
//! pure function of time (no allocation when sampling: a binary search over the segments and
//! closed-form polynomials or trigonometric functions). Point-to-point moves are rest-to-rest
//! 7-segment S-curves ([`SCurve`]) along the straight line in `(y, z, beta)`, planned within
//! [`MotionLimits`]; [`check`] then samples the whole plan (every 1 ms by default) against the
//! workspace and the limits before any motion starts.
//!
//! ```
//! use hilgate::trajectory::{self, CircleSpec, MotionLimits, Trajectory};
//! let geometry = mechanism::Geometry::default_prototype();
//! let limits = MotionLimits::default();
//! let plan = trajectory::circle(&geometry, &limits, &CircleSpec::paper())?;
//! let report = trajectory::check(&plan, &geometry, &limits, 1e-3)?;
//! assert!(report.peak_speed_any_m_s > 0.157 - 1e-6); // the circle itself: 9.4 m/min
//! let jet = plan.sample(2.0);
//! assert!(jet.is_finite());
//! # Ok::<(), trajectory::TrajectoryError>(())
//! ```

mod check;
mod error;
mod jet;
mod limits;
mod paths;
mod plan;
mod scurve;
mod stop;

pub use check::{CheckReport, check};
pub use error::{LimitQuantity, TrajectoryError};
pub use jet::{PoseJet, SliderJets, slider_jets, slider_jets_at};
pub use limits::MotionLimits;
pub use paths::{
    CircleSpec, PathPoint, TABLE1_POINTS_MM, Waypoint, WaypointFile, circle, path, table1,
    waypoints,
};
pub use plan::{Adjustment, Plan, Segment, SegmentLabel, Trajectory};
pub use scurve::SCurve;
pub use stop::Stoppable;

use hilgate_config::{Config, TrajectoryKind};

/// The plan `config.trajectory` selects, with the mechanism geometry of `config`. A waypoint
/// file path is taken as given (relative to the working directory).
///
/// # Errors
/// Planning errors, or [`TrajectoryError::Waypoints`] for an unreadable waypoint file.
pub fn from_config(config: &Config) -> Result<Plan, TrajectoryError> {
    let geometry = config.geometry_si();
    let t = &config.trajectory;
    let limits = MotionLimits::from_config(&t.limits);
    match t.kind {
        TrajectoryKind::Circle => circle(&geometry, &limits, &CircleSpec::from_config(&t.circle)),
        TrajectoryKind::Table1 => {
            table1(&geometry, &limits, t.table1.dwell_s, t.table1.repetitions)
        }
        TrajectoryKind::Waypoints => {
            let path = t
                .waypoints_file
                .as_deref()
                .ok_or_else(|| TrajectoryError::Waypoints {
                    origin: "[trajectory]".to_string(),
                    message: "kind = \"waypoints\" needs waypoints_file".to_string(),
                })?;
            let file = WaypointFile::load(std::path::Path::new(path))?;
            waypoints(&geometry, &limits, &file)
        }
    }
}

/// [`from_config`] followed by [`check`] at `config.trajectory.check_step_ms`: the plan the
/// gateway may run, or the first violation.
///
/// # Errors
/// As [`from_config`] and [`check`].
pub fn checked_from_config(config: &Config) -> Result<(Plan, CheckReport), TrajectoryError> {
    let plan = from_config(config)?;
    let report = check(
        &plan,
        &config.geometry_si(),
        &MotionLimits::from_config(&config.trajectory.limits).with_slider_limits(&config.safety),
        config.trajectory.check_step_ms * 1e-3,
    )?;
    Ok((plan, report))
}
