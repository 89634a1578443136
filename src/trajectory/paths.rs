//! The planners: the paper's circle (section 4), the Table 1 path (section 5) and waypoint
//! lists, all built from holds, jerk-limited straight moves and arcs.

use core::f64::consts::PI;

use mechanism::Geometry;
use mechanism::nalgebra::Vector3;
use serde::Deserialize;

use super::error::TrajectoryError;
use super::jet::{PoseJet, slider_jets_at};
use super::limits::MotionLimits;
use super::plan::{Adjustment, Phase, Plan, Segment, SegmentLabel, Shape, Trajectory};
use super::scurve::SCurve;

/// Share of the drive-acceleration limit the planner uses (the rest absorbs the variation of
/// `J` between the points where the planner samples it; the check samples every 1 ms).
const ACCEL_SHARE: f64 = 0.98;
/// Points along a straight move at which the planner samples `J` and its derivative.
const PLAN_SAMPLES: u32 = 64;

/// Builds a [`Plan`] segment by segment.
#[derive(Debug)]
struct Builder<'a> {
    geometry: &'a Geometry,
    limits: &'a MotionLimits,
    plan: Plan,
    t: f64,
    q: Vector3<f64>,
}

impl<'a> Builder<'a> {
    fn new(
        geometry: &'a Geometry,
        limits: &'a MotionLimits,
        start: Vector3<f64>,
    ) -> Result<Self, TrajectoryError> {
        limits.validate()?;
        Ok(Self {
            geometry,
            limits,
            plan: Plan {
                segments: Vec::new(),
                adjustments: Vec::new(),
                start,
                end: start,
                time_scale: None,
            },
            t: 0.0,
            q: start,
        })
    }

    fn push(&mut self, label: SegmentLabel, duration: f64, speed_limited: bool, shape: Shape) {
        self.plan.segments.push(Segment {
            label,
            t0: self.t,
            duration,
            speed_limited,
            shape,
        });
        self.t += duration;
        let last = self.plan.segments[self.plan.segments.len() - 1];
        self.q = last.sample_local(duration).q;
    }

    fn hold(&mut self, duration: f64, label: SegmentLabel) -> Result<(), TrajectoryError> {
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(TrajectoryError::InvalidParameter {
                what: "dwell_s",
                value: duration,
            });
        }
        if duration > 0.0 {
            self.push(label, duration, true, Shape::Hold { q: self.q });
        }
        Ok(())
    }

    /// `max_i max_sigma |J_i dq|` and `max_i max_sigma |d^2 z_i / d sigma^2|` along the line.
    fn drive_bounds(&self, q0: &Vector3<f64>, dq: &Vector3<f64>) -> (f64, f64) {
        let (mut g, mut k) = (0.0f64, 0.0f64);
        for n in 0..=PLAN_SAMPLES {
            let q = q0 + dq * (f64::from(n) / f64::from(PLAN_SAMPLES));
            let Ok(cfg) = self.geometry.configure(&mechanism::Pose::from_vector(&q)) else {
                continue; // the check reports it, with the time
            };
            let jet = PoseJet {
                q,
                qd: *dq,
                ..PoseJet::default()
            };
            let s = slider_jets_at(self.geometry, &cfg, &jet);
            g = g.max(s.zd.amax());
            k = k.max(s.zdd.amax());
        }
        (g, k)
    }

    /// A rest-to-rest jerk-limited straight move to `q1`, within the limits (see
    /// `docs/control.md`); `requested_speed` (m/s) is honoured up to the speed limit.
    fn line_to(
        &mut self,
        q1: Vector3<f64>,
        label: SegmentLabel,
        requested_speed: Option<f64>,
    ) -> Result<(), TrajectoryError> {
        if !q1.iter().all(|v| v.is_finite()) {
            return Err(TrajectoryError::InvalidParameter {
                what: "waypoint",
                value: f64::NAN,
            });
        }
        let q0 = self.q;
        let dq = q1 - q0;
        if dq.norm() == 0.0 {
            return Ok(());
        }
        let l = self.limits;
        let lyz = dq[0].hypot(dq[1]);
        let lb = dq[2].abs();
        let mut v = f64::INFINITY;
        if lyz > 0.0 {
            let mut cap = l.max_speed_m_s;
            if let Some(r) = requested_speed {
                if !(r.is_finite() && r > 0.0) {
                    return Err(TrajectoryError::InvalidParameter {
                        what: "speed_mm_s",
                        value: r * 1e3,
                    });
                }
                if r > l.max_speed_m_s {
                    self.plan.adjustments.push(Adjustment {
                        segment: self.plan.segments.len(),
                        label,
                        requested_m_s: r,
                        limit_m_s: l.max_speed_m_s,
                    });
                }
                cap = r.min(l.max_speed_m_s);
            }
            v = cap / lyz;
        }
        if lb > 0.0 {
            v = v.min(l.max_rate_rad_s / lb);
        }
        let (mut g, k) = self.drive_bounds(&q0, &dq);
        if g.is_nan() || g <= 0.0 {
            g = dq.norm();
        }
        let pitch = self.geometry.pitch;
        v = v.min(l.max_motor_speed_rad_s * pitch / (2.0 * PI * g));
        let a_drive = ACCEL_SHARE * l.max_drive_accel_m_s2;
        if k > 0.0 {
            v = v.min((0.5 * a_drive / k).sqrt());
        }
        let a = (a_drive - k * v * v) / g;
        let j = l.max_jerk_m_s3 / lyz.max(g);
        let profile = SCurve::plan(1.0, v, a, j).ok_or(TrajectoryError::InvalidParameter {
            what: "profile limits",
            value: v.min(a).min(j),
        })?;
        self.push(
            label,
            profile.duration(),
            true,
            Shape::Line { q0, dq, profile },
        );
        Ok(())
    }

    fn arc(
        &mut self,
        label: SegmentLabel,
        center: [f64; 2],
        radius: f64,
        phase: Phase,
        duration: f64,
    ) {
        let beta = self.q[2];
        self.push(
            label,
            duration,
            false,
            Shape::Arc {
                center,
                radius,
                beta,
                phase,
            },
        );
    }

    fn finish(mut self) -> Plan {
        self.plan.end = self.plan.sample(self.t).q;
        self.plan
    }
}

fn positive(what: &'static str, value: f64) -> Result<(), TrajectoryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TrajectoryError::InvalidParameter { what, value })
    }
}

/// The paper's circle (section 4): `y = cy + R cos(phi)`, `z = cz + R sin(phi)`, `beta`
/// constant, `phi' = 2 pi / T` at full speed (the paper: `R = 50 mm`, `T = 2 s`, `phi = pi t`,
/// centre 0, `beta = 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircleSpec {
    /// Radius `R` (m).
    pub radius_m: f64,
    /// Period `T` (s).
    pub period_s: f64,
    /// Full-speed revolutions.
    pub revolutions: u32,
    /// Start at the zero pose, move to `(cy + R, cz, beta)` with a jerk-limited move, and
    /// return to the zero pose at the end.
    pub approach: bool,
    /// Run-in and run-out duration (s): the phase rate rises from 0 to `2 pi / T` (and falls
    /// back) with a raised-cosine acceleration. 0: the circle starts at full speed (only
    /// meaningful without approach: the paper's reference).
    pub ramp_s: f64,
    /// Centre `(cy, cz)` (m).
    pub center: [f64; 2],
    /// Platform rotation (rad).
    pub beta: f64,
}

impl CircleSpec {
    /// The paper's circle with the default run-in: radius 50 mm, period 2 s, 3 revolutions,
    /// approach from the zero pose, 1 s run-in and run-out.
    #[must_use]
    pub fn paper() -> Self {
        Self {
            radius_m: 0.05,
            period_s: 2.0,
            revolutions: 3,
            approach: true,
            ramp_s: 1.0,
            center: [0.0, 0.0],
            beta: 0.0,
        }
    }

    /// From `[trajectory.circle]` (centre 0, `beta = 0`).
    #[must_use]
    pub fn from_config(c: &hilgate_config::CircleConfig) -> Self {
        Self {
            radius_m: c.radius_mm * 1e-3,
            period_s: c.period_s,
            revolutions: c.revolutions,
            approach: c.approach,
            ramp_s: c.ramp_s,
            center: [0.0, 0.0],
            beta: 0.0,
        }
    }
}

/// Plans the circle of `spec` (see [`CircleSpec`]): approach (speed-limited S-curve), run-in,
/// `revolutions` at full speed, run-out, move home.
///
/// # Errors
/// [`TrajectoryError::InvalidParameter`] for invalid parameters or limits.
pub fn circle(
    geometry: &Geometry,
    limits: &MotionLimits,
    spec: &CircleSpec,
) -> Result<Plan, TrajectoryError> {
    positive("radius", spec.radius_m)?;
    positive("period", spec.period_s)?;
    if !(spec.ramp_s.is_finite() && spec.ramp_s >= 0.0) {
        return Err(TrajectoryError::InvalidParameter {
            what: "ramp_s",
            value: spec.ramp_s,
        });
    }
    if spec.approach && spec.ramp_s == 0.0 {
        // A rest-to-rest approach followed by a full-speed circle jumps in velocity.
        return Err(TrajectoryError::InvalidParameter {
            what: "ramp_s (must be > 0 with approach)",
            value: 0.0,
        });
    }
    let [cy, cz] = spec.center;
    let on_circle = Vector3::new(cy + spec.radius_m, cz, spec.beta);
    let home = Vector3::zeros();
    let mut b = Builder::new(
        geometry,
        limits,
        if spec.approach { home } else { on_circle },
    )?;
    if spec.approach {
        b.line_to(on_circle, SegmentLabel::Approach, None)?;
    }
    let omega = 2.0 * PI / spec.period_s;
    let mut phi = 0.0;
    if spec.ramp_s > 0.0 {
        let p = Phase::RampUp {
            phi0: phi,
            omega,
            duration: spec.ramp_s,
        };
        phi += p.advance(spec.ramp_s);
        b.arc(
            SegmentLabel::RunIn,
            spec.center,
            spec.radius_m,
            p,
            spec.ramp_s,
        );
    }
    let steady = f64::from(spec.revolutions) * spec.period_s;
    let p = Phase::Steady { phi0: phi, omega };
    phi += p.advance(steady);
    b.arc(SegmentLabel::Circle, spec.center, spec.radius_m, p, steady);
    if spec.ramp_s > 0.0 {
        let p = Phase::RampDown {
            phi0: phi,
            omega,
            duration: spec.ramp_s,
        };
        b.arc(
            SegmentLabel::RunOut,
            spec.center,
            spec.radius_m,
            p,
            spec.ramp_s,
        );
        if spec.approach {
            b.line_to(home, SegmentLabel::Home, None)?;
        }
    }
    Ok(b.finish())
}

/// The 13 desired test points of the paper's Table 1 as `(y, z)` in mm (`beta = 0`).
///
/// Corrected from the printed table (`shared/data/paper-table1.csv`): P12's `z_d` is printed
/// 530.00 and is 30.00 (the path runs along `z = 30` from P9 to P13); P7's `-0.00` is 0; P13 is
/// missing from the printed table although the text names thirteen points, and from the path
/// (P9 to P13 along `z = 30` in steps of 15 mm) it is `(-30, 30)`. The measured columns are
/// not used here.
pub const TABLE1_POINTS_MM: [[f64; 2]; 13] = [
    [30.0, -30.0],
    [15.0, -30.0],
    [0.0, -30.0],
    [-15.0, -30.0],
    [-30.0, -30.0],
    [-15.0, -15.0],
    [0.0, 0.0],
    [15.0, 15.0],
    [30.0, 30.0],
    [15.0, 30.0],
    [0.0, 30.0],
    [-15.0, 30.0],
    [-30.0, 30.0],
];

/// One point of a path: a pose, a stay, and optionally the cruise speed of the move that
/// reaches it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// `q = (y, z, beta)` (m, m, rad).
    pub q: Vector3<f64>,
    /// Stay at the point (s).
    pub dwell_s: f64,
    /// Requested translational cruise speed of the move to this point (m/s); above the limit
    /// it is replaced by the limit and recorded in [`Plan::adjustments`].
    pub speed_m_s: Option<f64>,
}

/// A path through `points` from `start`: move to point 1, dwell, move to point 2, dwell, ...,
/// repeated `repetitions` times with a straight move from the last point back to the first
/// between runs, then (if `home`) a move back to `start`. Every move is a rest-to-rest
/// jerk-limited straight line within `limits`. `prefix` names the points in messages.
///
/// # Errors
/// [`TrajectoryError::InvalidParameter`] for an empty list, non-finite points, a negative
/// dwell or a non-positive speed.
pub fn path(
    geometry: &Geometry,
    limits: &MotionLimits,
    start: Vector3<f64>,
    points: &[PathPoint],
    prefix: &'static str,
    repetitions: u32,
    home: bool,
) -> Result<Plan, TrajectoryError> {
    if points.is_empty() || repetitions == 0 {
        return Err(TrajectoryError::InvalidParameter {
            what: "number of points or repetitions",
            value: 0.0,
        });
    }
    let mut b = Builder::new(geometry, limits, start)?;
    for run in 1..=repetitions {
        for (i, p) in points.iter().enumerate() {
            let to = i + 1;
            b.line_to(p.q, SegmentLabel::Move { prefix, to, run }, p.speed_m_s)?;
            b.hold(
                p.dwell_s,
                SegmentLabel::Dwell {
                    prefix,
                    at: to,
                    run,
                },
            )?;
        }
    }
    if home {
        b.line_to(start, SegmentLabel::Home, None)?;
    }
    Ok(b.finish())
}

/// The paper's experiment (section 5): from the zero pose to P1, then P1..P13 of
/// [`TABLE1_POINTS_MM`] with `dwell_s` at each, `repetitions` times (the paper: 20) with the
/// straight move P13 -> P1 (the other diagonal, through P7) between runs, then home.
///
/// # Errors
/// As [`path`].
pub fn table1(
    geometry: &Geometry,
    limits: &MotionLimits,
    dwell_s: f64,
    repetitions: u32,
) -> Result<Plan, TrajectoryError> {
    let mut points = [PathPoint {
        q: Vector3::zeros(),
        dwell_s,
        speed_m_s: None,
    }; 13];
    for (p, [y, z]) in points.iter_mut().zip(TABLE1_POINTS_MM) {
        p.q = Vector3::new(y * 1e-3, z * 1e-3, 0.0);
    }
    path(
        geometry,
        limits,
        Vector3::zeros(),
        &points,
        "P",
        repetitions,
        true,
    )
}

/// A waypoint file: `[[waypoint]]` tables, optionally `repetitions` (default 1) and `home`
/// (default true: return to the zero pose at the end).
///
/// ```toml
/// repetitions = 2
/// [[waypoint]]
/// y_mm = 30.0
/// z_mm = -30.0
/// beta_deg = 0.0
/// dwell_s = 1.0
/// speed_mm_s = 50.0   # optional: cruise speed of the move to this waypoint
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointFile {
    /// Runs through the list.
    #[serde(default = "one")]
    pub repetitions: u32,
    /// Return to the zero pose at the end.
    #[serde(default = "yes")]
    pub home: bool,
    /// The waypoints, in order.
    pub waypoint: Vec<Waypoint>,
}

fn one() -> u32 {
    1
}

fn yes() -> bool {
    true
}

/// One `[[waypoint]]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// `y` (mm).
    pub y_mm: f64,
    /// `z` (mm).
    pub z_mm: f64,
    /// `beta` (deg).
    pub beta_deg: f64,
    /// Stay at the waypoint (s).
    pub dwell_s: f64,
    /// Cruise speed of the move to this waypoint; default: the speed limit.
    #[serde(default)]
    pub speed_mm_s: Option<f64>,
}

impl WaypointFile {
    /// Parses a waypoint file; `origin` names it in messages.
    ///
    /// # Errors
    /// [`TrajectoryError::Waypoints`] for a syntax error, an unknown key or an empty list.
    pub fn parse(text: &str, origin: &str) -> Result<Self, TrajectoryError> {
        let file: Self = toml::from_str(text).map_err(|e| TrajectoryError::Waypoints {
            origin: origin.to_string(),
            message: e.message().trim().to_string(),
        })?;
        if file.waypoint.is_empty() {
            return Err(TrajectoryError::Waypoints {
                origin: origin.to_string(),
                message: "no [[waypoint]] tables".to_string(),
            });
        }
        Ok(file)
    }

    /// Reads and parses a waypoint file.
    ///
    /// # Errors
    /// [`TrajectoryError::Waypoints`] for an unreadable or invalid file.
    pub fn load(path: &std::path::Path) -> Result<Self, TrajectoryError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| TrajectoryError::Waypoints {
            origin: origin.clone(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &origin)
    }

    /// The points in SI units.
    #[must_use]
    pub fn points(&self) -> Vec<PathPoint> {
        self.waypoint
            .iter()
            .map(|w| PathPoint {
                q: Vector3::new(w.y_mm * 1e-3, w.z_mm * 1e-3, w.beta_deg.to_radians()),
                dwell_s: w.dwell_s,
                speed_m_s: w.speed_mm_s.map(|s| s * 1e-3),
            })
            .collect()
    }
}

/// Plans a waypoint list from the zero pose (see [`path`]).
///
/// # Errors
/// As [`path`].
pub fn waypoints(
    geometry: &Geometry,
    limits: &MotionLimits,
    file: &WaypointFile,
) -> Result<Plan, TrajectoryError> {
    path(
        geometry,
        limits,
        Vector3::zeros(),
        &file.points(),
        "waypoint ",
        file.repetitions,
        file.home,
    )
}
