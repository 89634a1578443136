//! A planned trajectory: a sequence of segments (holds, straight jerk-limited moves, circular
//! arcs), each a closed-form function of time.

use core::f64::consts::PI;
use core::fmt;

use mechanism::nalgebra::Vector3;

use super::jet::PoseJet;
use super::scurve::SCurve;

/// A reference trajectory: the desired pose and its first three derivatives as a pure,
/// deterministic function of time, with no allocation when sampled.
pub trait Trajectory {
    /// The desired pose jet at `t` (s from the start of the trajectory). Outside
    /// `[0, duration]` the trajectory is at rest at its first or last pose.
    fn sample(&self, t: f64) -> PoseJet;

    /// Duration (s).
    fn duration(&self) -> f64;
}

/// What a segment is, for messages: the check names the segment a violation occurs in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentLabel {
    /// The circle's jerk-limited move from the start pose to the circle.
    Approach,
    /// The circle's run-in: the phase rate rises from 0 to full speed.
    RunIn,
    /// Full-speed revolutions of the circle.
    Circle,
    /// The circle's run-out: the phase rate falls to 0.
    RunOut,
    /// A move to point `to` (1-based) in run `run` (1-based).
    Move {
        /// `"P"` (Table 1) or `"waypoint "`.
        prefix: &'static str,
        /// The target point, 1-based.
        to: usize,
        /// The repetition, 1-based.
        run: u32,
    },
    /// A stay at point `at` in run `run`.
    Dwell {
        /// `"P"` (Table 1) or `"waypoint "`.
        prefix: &'static str,
        /// The point, 1-based.
        at: usize,
        /// The repetition, 1-based.
        run: u32,
    },
    /// The move back to the start pose at the end.
    Home,
}

impl fmt::Display for SegmentLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Approach => write!(f, "approach to the circle"),
            Self::RunIn => write!(f, "circle run-in"),
            Self::Circle => write!(f, "circle"),
            Self::RunOut => write!(f, "circle run-out"),
            Self::Move { prefix, to, run } => write!(f, "move to {prefix}{to} in run {run}"),
            Self::Dwell { prefix, at, run } => write!(f, "dwell at {prefix}{at} in run {run}"),
            Self::Home => write!(f, "move home"),
        }
    }
}

/// Phase law of a circular arc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Phase {
    /// `phi' = omega` from `phi0`.
    Steady { phi0: f64, omega: f64 },
    /// `phi'` from 0 to `omega` over `duration` with a raised-cosine acceleration
    /// `phi'' = (omega / T) (1 - cos(2 pi tau / T))` (continuous acceleration and jerk).
    RampUp {
        phi0: f64,
        omega: f64,
        duration: f64,
    },
    /// The mirror image: `phi'` from `omega` to 0.
    RampDown {
        phi0: f64,
        omega: f64,
        duration: f64,
    },
}

impl Phase {
    /// `[phi, phi', phi'', phi''']` at `tau` seconds into the arc.
    pub(crate) fn sample_at(&self, tau: f64) -> [f64; 4] {
        match *self {
            Self::Steady { phi0, omega } => [phi0 + omega * tau, omega, 0.0, 0.0],
            Self::RampUp {
                phi0,
                omega,
                duration,
            } => {
                let r = ramp(omega, duration, tau);
                [phi0 + r[0], r[1], r[2], r[3]]
            }
            Self::RampDown {
                phi0,
                omega,
                duration,
            } => {
                let r = ramp(omega, duration, tau);
                [phi0 + omega * tau - r[0], omega - r[1], -r[2], -r[3]]
            }
        }
    }

    /// The phase advance over `duration`.
    pub(crate) fn advance(&self, duration: f64) -> f64 {
        let end = self.sample_at(duration)[0];
        let start = self.sample_at(0.0)[0];
        end - start
    }
}

/// The raised-cosine run-in: `[phi - phi0, phi', phi'', phi''']` at `tau` in `[0, T]`.
fn ramp(omega: f64, t_r: f64, tau: f64) -> [f64; 4] {
    let w = 2.0 * PI / t_r;
    let (s, c) = (w * tau).sin_cos();
    [
        omega * (tau * tau / (2.0 * t_r) + (c - 1.0) / (w * w * t_r)),
        omega * (tau / t_r - s / (w * t_r)),
        omega / t_r * (1.0 - c),
        omega / t_r * w * s,
    ]
}

/// The geometric shape of a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
// The S-curve makes `Line` the largest variant; segments live in one `Vec` built at planning
// time and sampling must not allocate, so no `Box`.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Shape {
    /// At rest at `q`.
    Hold { q: Vector3<f64> },
    /// `q = q0 + dq sigma(t)` with `sigma` a rest-to-rest S-curve from 0 to 1.
    Line {
        q0: Vector3<f64>,
        dq: Vector3<f64>,
        profile: SCurve,
    },
    /// `y = cy + R cos(phi)`, `z = cz + R sin(phi)`, `beta` constant.
    Arc {
        center: [f64; 2],
        radius: f64,
        beta: f64,
        phase: Phase,
    },
}

impl Shape {
    fn sample(&self, tau: f64) -> PoseJet {
        match *self {
            Self::Hold { q } => PoseJet::at_rest(q),
            Self::Line { q0, dq, profile } => {
                let [s, sd, sdd, sddd] = profile.sample(tau);
                PoseJet {
                    q: q0 + dq * s,
                    qd: dq * sd,
                    qdd: dq * sdd,
                    qddd: dq * sddd,
                }
            }
            Self::Arc {
                center,
                radius,
                beta,
                phase,
            } => {
                let [p, p1, p2, p3] = phase.sample_at(tau);
                let (s, c) = p.sin_cos();
                let r = radius;
                let p1s = p1 * p1;
                PoseJet {
                    q: Vector3::new(center[0] + r * c, center[1] + r * s, beta),
                    qd: Vector3::new(-r * s * p1, r * c * p1, 0.0),
                    qdd: Vector3::new(-r * (c * p1s + s * p2), r * (-s * p1s + c * p2), 0.0),
                    qddd: Vector3::new(
                        r * (s * p1s * p1 - 3.0 * c * p1 * p2 - s * p3),
                        r * (-c * p1s * p1 - 3.0 * s * p1 * p2 + c * p3),
                        0.0,
                    ),
                }
            }
        }
    }
}

/// One segment of a [`Plan`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// What the segment is.
    pub label: SegmentLabel,
    /// Start time (s).
    pub t0: f64,
    /// Duration (s).
    pub duration: f64,
    /// Whether the translational speed and rotation-rate limits apply (point-to-point moves
    /// and holds); the circle is checked against the drive limits only (docs/control.md).
    pub speed_limited: bool,
    pub(crate) shape: Shape,
}

impl Segment {
    /// The pose jet `tau` seconds into the segment (clamped to `[0, duration]`).
    #[must_use]
    pub fn sample_local(&self, tau: f64) -> PoseJet {
        self.shape.sample(tau.clamp(0.0, self.duration))
    }
}

/// A request the planner could not honour and replaced by the limit (see
/// [`Plan::adjustments`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adjustment {
    /// Index of the segment in [`Plan::segments`].
    pub segment: usize,
    /// The segment.
    pub label: SegmentLabel,
    /// The requested translational cruise speed (m/s).
    pub requested_m_s: f64,
    /// The speed limit used instead (m/s).
    pub limit_m_s: f64,
}

/// A planned trajectory: contiguous segments from `t = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub(crate) segments: Vec<Segment>,
    pub(crate) adjustments: Vec<Adjustment>,
    pub(crate) start: Vector3<f64>,
    pub(crate) end: Vector3<f64>,
    /// The time scale `s` of [`Plan::time_scaled`]: sampled at `t`, the plan is its unscaled
    /// self at `s t`. `None`: as planned (and sampled by exactly the unscaled code).
    pub(crate) time_scale: Option<f64>,
}

impl Plan {
    /// The segments, in time order.
    #[must_use]
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Requested speeds above the limits that were replaced by the limit when planning.
    #[must_use]
    pub fn adjustments(&self) -> &[Adjustment] {
        &self.adjustments
    }

    /// The first pose (the mechanism must be here, at rest, when the trajectory starts).
    #[must_use]
    pub fn start_pose(&self) -> Vector3<f64> {
        self.start
    }

    /// The last pose.
    #[must_use]
    pub fn end_pose(&self) -> Vector3<f64> {
        self.end
    }

    /// This plan followed at `scale` (0 < scale <= 1) times its speed: the pose at `t` is the
    /// planned pose at `scale * t`, its derivatives times `scale`, `scale^2`, `scale^3`, and
    /// the duration is the planned one over `scale` (`hilgate run --speed-scale`). The
    /// segments keep their planned times.
    #[must_use]
    pub fn time_scaled(mut self, scale: f64) -> Plan {
        self.time_scale = Some(scale);
        self
    }

    /// The time scale of [`Plan::time_scaled`], if any.
    #[must_use]
    pub fn time_scale(&self) -> Option<f64> {
        self.time_scale
    }

    /// The jet of the plan as planned (no time scale) at `t`.
    fn sample_planned(&self, t: f64) -> PoseJet {
        if t.is_nan() || t < 0.0 || self.segments.is_empty() {
            return PoseJet::at_rest(self.start);
        }
        if t >= self.planned_duration() {
            let last = self.segments[self.segments.len() - 1];
            // The last segment ends at rest except for a circle without run-out.
            let mut jet = last.sample_local(last.duration);
            if matches!(last.shape, Shape::Arc { .. }) {
                jet.qd = Vector3::zeros();
                jet.qdd = Vector3::zeros();
                jet.qddd = Vector3::zeros();
            }
            return jet;
        }
        let seg = &self.segments[self.segment_at(t)];
        seg.sample_local(t - seg.t0)
    }

    /// The duration as planned (no time scale).
    fn planned_duration(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.t0 + s.duration)
    }

    /// Index of the segment active at `t` (the first for `t < 0`, the last after the end).
    #[must_use]
    pub fn segment_at(&self, t: f64) -> usize {
        self.segments
            .partition_point(|s| s.t0 <= t)
            .saturating_sub(1)
    }
}

impl Trajectory for Plan {
    fn sample(&self, t: f64) -> PoseJet {
        match self.time_scale {
            None => self.sample_planned(t),
            Some(s) => {
                let j = self.sample_planned(t * s);
                PoseJet {
                    q: j.q,
                    qd: j.qd * s,
                    qdd: j.qdd * (s * s),
                    qddd: j.qddd * (s * s * s),
                }
            }
        }
    }

    fn duration(&self) -> f64 {
        match self.time_scale {
            None => self.planned_duration(),
            Some(s) => self.planned_duration() / s,
        }
    }
}

impl<T: Trajectory + ?Sized> Trajectory for &T {
    fn sample(&self, t: f64) -> PoseJet {
        (**self).sample(t)
    }

    fn duration(&self) -> f64 {
        (**self).duration()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_time_scaled_plan_is_the_plan_slowed_down() {
        let config = hilgate_config::load_default().unwrap();
        let plan = crate::trajectory::from_config(&config).unwrap();
        let slow = plan.clone().time_scaled(0.25);
        assert_eq!(slow.time_scale(), Some(0.25));
        assert_eq!(slow.duration(), plan.duration() / 0.25);
        for t in [0.0, 0.3, 1.7, 4.0, plan.duration()] {
            let a = plan.sample(t);
            let b = slow.sample(t / 0.25);
            assert_eq!(a.q, b.q, "t = {t}");
            assert_eq!(a.qd * 0.25, b.qd, "t = {t}");
            assert_eq!(a.qdd * (0.25 * 0.25), b.qdd, "t = {t}");
            assert_eq!(a.qddd * (0.25 * 0.25 * 0.25), b.qddd, "t = {t}");
        }
        // Unscaled, nothing changes.
        assert_eq!(plan.time_scale(), None);
        assert_eq!(plan.sample(1.0), plan.clone().sample(1.0));
    }
}
