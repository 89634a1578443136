//! The pre-motion check: the whole trajectory sampled against the workspace and the limits.

use mechanism::Geometry;
use mechanism::nalgebra::Vector4;

use super::error::{LimitQuantity, TrajectoryError};
use super::jet::slider_jets_at;
use super::limits::MotionLimits;
use super::plan::{Plan, Segment};

/// Relative slack on the limits for rounding (a profile planned exactly at a limit passes).
const SLACK: f64 = 1e-9;

/// The peaks found by [`check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckReport {
    /// Samples evaluated.
    pub samples: usize,
    /// Duration checked (s).
    pub duration_s: f64,
    /// Peak translational speed over the speed-limited segments (m/s).
    pub peak_speed_m_s: f64,
    /// Peak translational speed over the whole trajectory (m/s).
    pub peak_speed_any_m_s: f64,
    /// Peak rotation rate (rad/s).
    pub peak_rate_rad_s: f64,
    /// Peak slider acceleration per drive (m/s^2).
    pub peak_drive_accel_m_s2: Vector4<f64>,
    /// Peak motor speed per drive (rad/s).
    pub peak_motor_speed_rad_s: Vector4<f64>,
    /// Peak translational jerk (m/s^3).
    pub peak_jerk_m_s3: f64,
    /// Smallest workspace margin (m).
    pub min_margin_m: f64,
    /// Largest condition number.
    pub max_condition: f64,
}

/// Samples every segment of `plan` at `step_s` (and at both ends of each segment) and checks
/// at each sample:
///
/// * the inverse kinematics succeeds (eq. 7), each leg's margin `L_i - |d_i|` is at least
///   `min_workspace_margin`, every slider is within its software limits, and the scaled
///   condition number of `J` is at most `max_condition`;
/// * on speed-limited segments (moves and holds, not the circle): `|(y', z')|` and `|beta'|`
///   within `max_speed` and `max_rate`;
/// * everywhere: every slider's acceleration within `max_drive_accel`, every motor's speed
///   within `max_motor_speed`, the translational jerk within `max_jerk`.
///
/// # Errors
/// The first violation, naming the segment, the time, the quantity (and the chain), the
/// value and the limit.
pub fn check(
    plan: &Plan,
    geometry: &Geometry,
    limits: &MotionLimits,
    step_s: f64,
) -> Result<CheckReport, TrajectoryError> {
    limits.validate()?;
    if !(step_s.is_finite() && step_s > 0.0) {
        return Err(TrajectoryError::InvalidParameter {
            what: "check step",
            value: step_s,
        });
    }
    let mut report = CheckReport {
        samples: 0,
        duration_s: 0.0,
        peak_speed_m_s: 0.0,
        peak_speed_any_m_s: 0.0,
        peak_rate_rad_s: 0.0,
        peak_drive_accel_m_s2: Vector4::zeros(),
        peak_motor_speed_rad_s: Vector4::zeros(),
        peak_jerk_m_s3: 0.0,
        min_margin_m: f64::INFINITY,
        max_condition: 0.0,
    };
    for (index, seg) in plan.segments().iter().enumerate() {
        // Truncation is intended: the count of whole steps, at least one.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let n = ((seg.duration / step_s).ceil() as usize).max(1);
        for k in 0..=n {
            #[allow(clippy::cast_precision_loss)]
            let tau = seg.duration * (k as f64) / (n as f64);
            check_sample(index, seg, tau, geometry, limits, &mut report)?;
        }
        report.duration_s = seg.t0 + seg.duration;
    }
    Ok(report)
}

fn check_sample(
    index: usize,
    seg: &Segment,
    tau: f64,
    geometry: &Geometry,
    limits: &MotionLimits,
    report: &mut CheckReport,
) -> Result<(), TrajectoryError> {
    let t = seg.t0 + tau;
    let jet = seg.sample_local(tau);
    let label = seg.label;
    let limit = |quantity, chain: Option<u8>, value: f64, limit: f64| TrajectoryError::Limit {
        index,
        label,
        t,
        quantity,
        chain,
        value,
        limit,
    };
    let cfg = geometry
        .configure(&jet.pose())
        .map_err(|source| TrajectoryError::Workspace {
            index,
            label,
            t,
            source,
        })?;
    report.samples += 1;

    let offsets = cfg.leg_offsets();
    let legs = [geometry.l1, geometry.l2, geometry.l3];
    for (i, (offset, leg)) in offsets.iter().zip(legs).enumerate() {
        let margin = leg - offset;
        report.min_margin_m = report.min_margin_m.min(margin);
        if margin < limits.min_workspace_margin_m * (1.0 - SLACK) {
            return Err(limit(
                LimitQuantity::WorkspaceMargin,
                Some(chain_no(i)),
                margin,
                limits.min_workspace_margin_m,
            ));
        }
    }
    let sliders = cfg.sliders();
    for i in 0..4 {
        let (z, lo, hi) = (sliders[i], limits.slider_min_m[i], limits.slider_max_m[i]);
        if z < lo {
            return Err(limit(
                LimitQuantity::SliderBelowMin,
                Some(chain_no(i)),
                z,
                lo,
            ));
        }
        if z > hi {
            return Err(limit(
                LimitQuantity::SliderAboveMax,
                Some(chain_no(i)),
                z,
                hi,
            ));
        }
    }
    let cond = geometry.condition(&cfg.jacobian());
    report.max_condition = report.max_condition.max(cond);
    if cond.is_nan() || cond > limits.max_condition {
        return Err(limit(
            LimitQuantity::Condition,
            None,
            cond,
            limits.max_condition,
        ));
    }

    let speed = jet.qd[0].hypot(jet.qd[1]);
    let rate = jet.qd[2].abs();
    report.peak_speed_any_m_s = report.peak_speed_any_m_s.max(speed);
    if seg.speed_limited {
        report.peak_speed_m_s = report.peak_speed_m_s.max(speed);
        report.peak_rate_rad_s = report.peak_rate_rad_s.max(rate);
        if speed > limits.max_speed_m_s * (1.0 + SLACK) {
            return Err(limit(
                LimitQuantity::Speed,
                None,
                speed,
                limits.max_speed_m_s,
            ));
        }
        if rate > limits.max_rate_rad_s * (1.0 + SLACK) {
            return Err(limit(
                LimitQuantity::RotationRate,
                None,
                rate,
                limits.max_rate_rad_s,
            ));
        }
    }
    let jerk = jet.qddd[0].hypot(jet.qddd[1]);
    report.peak_jerk_m_s3 = report.peak_jerk_m_s3.max(jerk);
    if jerk > limits.max_jerk_m_s3 * (1.0 + SLACK) {
        return Err(limit(LimitQuantity::Jerk, None, jerk, limits.max_jerk_m_s3));
    }

    let sliders = slider_jets_at(geometry, &cfg, &jet);
    let k = geometry.rad_per_m();
    for i in 0..4 {
        let accel = sliders.zdd[i].abs();
        let motor = sliders.zd[i].abs() * k;
        report.peak_drive_accel_m_s2[i] = report.peak_drive_accel_m_s2[i].max(accel);
        report.peak_motor_speed_rad_s[i] = report.peak_motor_speed_rad_s[i].max(motor);
        if accel.is_nan() || accel > limits.max_drive_accel_m_s2 * (1.0 + SLACK) {
            return Err(limit(
                LimitQuantity::DriveAcceleration,
                Some(chain_no(i)),
                accel,
                limits.max_drive_accel_m_s2,
            ));
        }
        if motor.is_nan() || motor > limits.max_motor_speed_rad_s * (1.0 + SLACK) {
            return Err(limit(
                LimitQuantity::MotorSpeed,
                Some(chain_no(i)),
                motor,
                limits.max_motor_speed_rad_s,
            ));
        }
    }
    Ok(())
}

/// Chain number (1-based) of a 0-based index below 4.
fn chain_no(i: usize) -> u8 {
    // i < 4 by construction.
    u8::try_from(i + 1).unwrap_or(u8::MAX)
}
