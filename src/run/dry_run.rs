//! `--dry-run` of `hilgate run` and `hilgate campaign`: the whole path checked, nothing
//! moved. The gateway is built as for the run (controller, calibration, the trajectory
//! planned and checked: every sample through the inverse kinematics, eq. 7, against the
//! workspace margin, the conditioning of J and the motion limits; `crate::trajectory::check`),
//! the peak slider speed is compared with `safety.max_slider_speed_mm_s` (the cycle's
//! speed stop), and no bus is opened.

use serde::Serialize;

use super::{RunError, RunPlan, Target};

/// What a dry run checked and found.
#[derive(Debug, Clone, Serialize)]
pub struct DryRun {
    pub trajectory: String,
    pub controller: String,
    /// Where the run would go (`in-process` or `bus:can0,can1`); nothing is opened.
    pub target: String,
    /// Samples of the pre-motion check and their step (ms).
    pub samples: usize,
    pub check_step_ms: f64,
    /// The planned duration, and the one run with `speed_scale` (s).
    pub planned_s: f64,
    pub duration_s: f64,
    pub speed_scale: Option<f64>,
    /// Peaks of the path as planned (`speed_scale` brings them down: speeds by s, accelerations
    /// by s^2), against the limits.
    pub peak_speed_mm_s: f64,
    pub max_speed_mm_s: f64,
    pub peak_rate_deg_s: f64,
    pub max_rate_deg_s: f64,
    pub peak_drive_accel_m_s2: f64,
    pub max_drive_accel_m_s2: f64,
    pub peak_motor_speed_rpm: f64,
    pub max_motor_speed_rpm: f64,
    pub peak_jerk_m_s3: f64,
    pub max_jerk_m_s3: f64,
    /// Smallest `L_i - |d_i|` over the path (mm) and its bound.
    pub min_margin_mm: f64,
    pub min_workspace_margin_mm: f64,
    pub max_condition: f64,
    pub max_condition_limit: f64,
    /// The fastest slider as run (mm/s) against the safety stop's bound.
    pub peak_slider_speed_mm_s: f64,
    pub max_slider_speed_mm_s: f64,
}

/// Checks `plan` as [`super::execute`] would before any frame, and opens nothing.
///
/// # Errors
/// [`RunError::Setup`]: the first violation (trajectory, controller, gateway settings), or a
/// path whose sliders would trip the speed stop.
pub fn dry_run(plan: &RunPlan) -> Result<DryRun, RunError> {
    let config = &plan.config;
    // Everything the run builds before its first frame: controller, law, settings.
    super::gateway(plan)?;
    let (trajectory, report) = crate::trajectory::checked_from_config(config)
        .map_err(|e| RunError::Setup(format!("trajectory refused before any motion: {e}")))?;
    let t = &config.trajectory;
    let l = &t.limits;
    let scale = t.speed_scale.unwrap_or(1.0);
    let rpm = 60.0 / std::f64::consts::TAU;
    let pitch_mm = config.geometry.pitch_mm;
    let peak_motor = report.peak_motor_speed_rad_s.max();
    let peak_slider_speed_mm_s = peak_motor * pitch_mm / std::f64::consts::TAU * scale;
    let max_slider_speed_mm_s = config.safety.max_slider_speed_mm_s;
    if peak_slider_speed_mm_s > max_slider_speed_mm_s {
        return Err(RunError::Setup(format!(
            "trajectory refused before any motion: a slider reaches {peak_slider_speed_mm_s:.1} \
             mm/s, over safety.max_slider_speed_mm_s = {max_slider_speed_mm_s} mm/s (the run \
             would quick-stop there); slow it (--speed-scale) or lower the limits"
        )));
    }
    use crate::trajectory::Trajectory as _;
    Ok(DryRun {
        trajectory: plan.trajectory_name.clone(),
        controller: config.controller.kind.name().to_string(),
        target: match &plan.target {
            Target::InProcess => "in-process".to_string(),
            Target::Bus(i) => format!("bus:{i}"),
        },
        samples: report.samples,
        check_step_ms: t.check_step_ms,
        planned_s: report.duration_s,
        duration_s: trajectory.duration(),
        speed_scale: t.speed_scale,
        peak_speed_mm_s: report.peak_speed_m_s * 1e3,
        max_speed_mm_s: l.max_speed_mm_s,
        peak_rate_deg_s: report.peak_rate_rad_s.to_degrees(),
        max_rate_deg_s: l.max_rate_deg_s,
        peak_drive_accel_m_s2: report.peak_drive_accel_m_s2.max(),
        max_drive_accel_m_s2: l.max_drive_accel_m_s2,
        peak_motor_speed_rpm: peak_motor * rpm,
        max_motor_speed_rpm: l.max_motor_speed_rpm,
        peak_jerk_m_s3: report.peak_jerk_m_s3,
        max_jerk_m_s3: l.max_jerk_m_s3,
        min_margin_mm: report.min_margin_m * 1e3,
        min_workspace_margin_mm: l.min_workspace_margin_mm,
        max_condition: report.max_condition,
        max_condition_limit: l.max_condition,
        peak_slider_speed_mm_s,
        max_slider_speed_mm_s,
    })
}

/// The dry run as text: what was checked, peak against limit per line.
#[must_use]
pub fn render(d: &DryRun) -> String {
    let scale = d
        .speed_scale
        .map(|s| format!(" at speed scale {s} ({:.1} s as run)", d.duration_s))
        .unwrap_or_default();
    let row = |what: &str, peak: f64, limit: f64, unit: &str| {
        format!("  {what:<22} {peak:>10.3} {unit:<7} (limit {limit} {unit})\n")
    };
    let mut o = format!(
        "dry run: {} with {}, target {} (not opened), nothing moved\n\
         checked: the gateway built as for the run; {} samples every {} ms over {:.1} s of the \
         path as planned{scale}, each through the inverse kinematics:\n",
        d.trajectory, d.controller, d.target, d.samples, d.check_step_ms, d.planned_s
    );
    o.push_str(&row("speed", d.peak_speed_mm_s, d.max_speed_mm_s, "mm/s"));
    o.push_str(&row(
        "rotation rate",
        d.peak_rate_deg_s,
        d.max_rate_deg_s,
        "deg/s",
    ));
    o.push_str(&row(
        "slider acceleration",
        d.peak_drive_accel_m_s2,
        d.max_drive_accel_m_s2,
        "m/s^2",
    ));
    o.push_str(&row(
        "motor speed",
        d.peak_motor_speed_rpm,
        d.max_motor_speed_rpm,
        "rpm",
    ));
    o.push_str(&row("jerk", d.peak_jerk_m_s3, d.max_jerk_m_s3, "m/s^3"));
    o.push_str(&format!(
        "  {:<22} {:>10.3} mm      (at least {} mm)\n",
        "workspace margin", d.min_margin_mm, d.min_workspace_margin_mm
    ));
    o.push_str(&format!(
        "  {:<22} {:>10.3}         (at most {})\n",
        "condition of J", d.max_condition, d.max_condition_limit
    ));
    o.push_str(&row(
        "slider speed as run",
        d.peak_slider_speed_mm_s,
        d.max_slider_speed_mm_s,
        "mm/s",
    ));
    o.push_str("dry run passed\n");
    o
}
