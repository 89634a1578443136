//! `hilgate campaign`: the paper's Table 1 experiment (section 5) on the in-process
//! simulator.
//!
//! The platform runs the Table 1 path (P1 .. P13 with a dwell at each,
//! [`crate::trajectory::table1`]) `reps` times counter-clockwise, once per controller; the
//! vision node's measurements are averaged over each dwell ([`dwell`]) and the dwell means
//! over the repetitions ([`stats`]). The result is the paper's table layout with errors,
//! maxima and spread, next to the paper's own values ([`paper`], print errors corrected),
//! as Markdown and CSV ([`table`]) and JSON.
//!
//! Each controller's run is a [`crate::run::execute_observed`] run (in-process, lockstep,
//! seeded by `simulation.seed`, the same seed for every controller: the same disturbance and
//! vision-noise streams), with its own folder (`summary.json`, `config.toml`, `run.mcap`);
//! the runs go concurrently, one thread each. On the rig (`hilgate campaign --bus`,
//! [`CampaignPlan::on_bus`]) the runs go one after the other over SocketCAN, the dwell means
//! come from the vision node's TPDOs as the gateway receives them, and there is no true pose
//! (`actual`, `actual_max` are absent).

pub mod dwell;
pub mod paper;
pub mod plan;
pub mod stats;
pub mod table;

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant as WallInstant;

use hilgate_config::ControllerKind;
use serde::Serialize;

use crate::run::{self, RunError};
pub use dwell::{DwellAverager, DwellError, Window, Windows};
pub use paper::{PaperError, PaperTable};
pub use plan::{CampaignPlan, DEFAULT_SETTLE_S, parse_controllers};
pub use stats::{EmptyDwell, Maxima, PointResult, PoseError, PoseMm};

/// Why a campaign could not be made or finished.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error("--reps 0: give at least one repetition (the paper: 20)")]
    Reps,
    #[error("--settle-s {0}: give a non-negative number of seconds")]
    Settle(f64),
    #[error("--controllers: `{name}`: {reason}")]
    Controller { name: String, reason: String },
    #[error("{0}")]
    Dwell(#[from] DwellError),
    #[error("trajectory refused before any motion: {0}")]
    Trajectory(String),
    #[error("{controller}: {source}")]
    Run {
        controller: &'static str,
        source: RunError,
    },
    #[error("{controller}: the run did not complete ({outcome}{})", fault.as_ref().map(|f| format!(": {f}")).unwrap_or_default())]
    Incomplete {
        controller: &'static str,
        outcome: String,
        fault: Option<String>,
    },
    #[error("{controller}: {source}")]
    Empty {
        controller: &'static str,
        source: EmptyDwell,
    },
    #[error("{controller}: the run thread could not start or panicked")]
    Thread { controller: &'static str },
    #[error("{0}")]
    Paper(#[from] PaperError),
    #[error("campaign folder {path}: {source}")]
    Folder {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl CampaignError {
    /// Whether the user's input (arguments, configuration) is to blame: exit status 2.
    #[must_use]
    pub fn is_bad_input(&self) -> bool {
        match self {
            Self::Reps
            | Self::Settle(_)
            | Self::Controller { .. }
            | Self::Dwell(_)
            | Self::Trajectory(_) => true,
            Self::Run { source, .. } => matches!(source, RunError::Setup(_)),
            _ => false,
        }
    }
}

/// One controller's part of the campaign.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerResult {
    pub controller: String,
    /// P1 .. P13.
    pub points: Vec<PointResult>,
    /// Maxima of the measured errors.
    pub max: Maxima,
    /// Maxima of the true-pose errors (no vision noise or bias); `None` over a bus (no true
    /// pose there).
    pub actual_max: Option<Maxima>,
    /// The paper's maxima for this controller, from its table (corrected); none for
    /// controllers the paper does not have.
    pub paper_max: Option<Maxima>,
    pub outcome: String,
    /// Simulated motion (s).
    pub motion_s: f64,
    /// Wall time of the run (s).
    pub wall_s: f64,
    pub run_folder: String,
}

/// The campaign's settings as run.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    pub reps: u32,
    pub dwell_s: f64,
    pub settle_s: f64,
    pub vision_rate_hz: f64,
    pub vision_latency_ms: f64,
    pub vision_noise_std: PoseMm,
    pub cycle_us: u32,
    pub seed: u64,
    pub mcap: bool,
}

/// The campaign: what `campaign.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct CampaignResult {
    pub settings: Settings,
    /// In the order asked for.
    pub controllers: Vec<ControllerResult>,
    /// The paper's Table 1, print errors corrected.
    pub paper: PaperTable,
    /// The maxima the paper states in its text (bio-inspired SMC).
    pub paper_stated_max_yz_mm: f64,
    pub paper_stated_max_beta_deg: f64,
    /// Wall time of the whole campaign (s).
    pub wall_s: f64,
    pub folder: String,
}

impl CampaignResult {
    /// The result of controller `name`.
    #[must_use]
    pub fn controller(&self, name: &str) -> Option<&ControllerResult> {
        self.controllers.iter().find(|c| c.controller == name)
    }
}

/// What one run thread hands back.
type RunOutcome = Result<ControllerResult, CampaignError>;

fn run_one(
    plan: &CampaignPlan,
    kind: ControllerKind,
    mut averager: DwellAverager,
    stop: Arc<AtomicBool>,
    paper: &PaperTable,
) -> RunOutcome {
    let controller = kind.name();
    let started = WallInstant::now();
    let run_plan = plan.run_plan(kind);
    let summary = run::execute_observed(&run_plan, stop, &mut averager)
        .map_err(|source| CampaignError::Run { controller, source })?;
    if summary.outcome != "completed" {
        return Err(CampaignError::Incomplete {
            controller,
            outcome: summary.outcome,
            fault: summary.fault,
        });
    }
    controller_result(
        controller,
        averager,
        paper,
        &summary,
        started.elapsed().as_secs_f64(),
    )
}

/// One controller's figures from its run's dwell averages (`summary`: the run's summary).
///
/// # Errors
/// [`CampaignError::Empty`] or [`CampaignError::Dwell`] when a dwell has no sample.
pub fn controller_result(
    controller: &'static str,
    averager: DwellAverager,
    paper: &PaperTable,
    summary: &run::Summary,
    wall_s: f64,
) -> RunOutcome {
    let (windows, sums) = averager.finish();
    let points = stats::points(&windows, &sums)
        .map_err(|source| CampaignError::Empty { controller, source })?;
    let max = Maxima::of(points.iter().map(|p| (p.point.as_str(), p.error)));
    let actual_max = if points.iter().all(|p| p.actual_error.is_some()) {
        Maxima::of(
            points
                .iter()
                .filter_map(|p| Some((p.point.as_str(), p.actual_error?))),
        )
    } else {
        None
    };
    let Some(max) = max else {
        return Err(CampaignError::Dwell(DwellError::NoDwells));
    };
    Ok(ControllerResult {
        controller: controller.to_string(),
        points,
        max,
        actual_max,
        paper_max: paper.maxima(controller),
        outcome: summary.outcome.clone(),
        motion_s: summary.motion_s,
        wall_s,
        run_folder: summary.run_folder.clone(),
    })
}

/// The averager of a Table 1 run of `config` (its trajectory, vision latency, cycle).
///
/// # Errors
/// [`CampaignError::Trajectory`], [`CampaignError::Dwell`].
pub fn averager(
    config: &hilgate_config::Config,
    settle_s: f64,
) -> Result<DwellAverager, CampaignError> {
    if let Some(s) = config.trajectory.speed_scale {
        return Err(CampaignError::Trajectory(format!(
            "trajectory.speed_scale = {s}: the campaign runs the Table 1 path at its planned \
             speed (the paper's dwell windows); drop speed_scale"
        )));
    }
    let trajectory = crate::trajectory::from_config(config)
        .map_err(|e| CampaignError::Trajectory(e.to_string()))?;
    let lead_s = crate::control::calibrate::CalibrationSettings::from_config(config).lead_s();
    let windows = Windows::from_plan(&trajectory, settle_s, lead_s)?;
    let latency_us = (config.simulation.vision.latency_ms * 1000.0)
        .round()
        .max(0.0) as u64;
    Ok(DwellAverager::new(
        windows,
        config.canopen.cycle(),
        latency_us,
    ))
}

/// The campaign's settings for `config`.
#[must_use]
pub fn settings(config: &hilgate_config::Config, reps: u32, settle_s: f64, mcap: bool) -> Settings {
    let v = &config.simulation.vision;
    Settings {
        reps,
        dwell_s: config.trajectory.table1.dwell_s,
        settle_s,
        vision_rate_hz: v.rate_hz,
        vision_latency_ms: v.latency_ms,
        vision_noise_std: PoseMm {
            y_mm: v.noise_std_y_mm,
            z_mm: v.noise_std_z_mm,
            beta_deg: v.noise_std_beta_deg,
        },
        cycle_us: config.canopen.cycle_us,
        seed: config.simulation.seed,
        mcap,
    }
}

/// Writes `table.md`, `table.csv` and `campaign.json` of `result` into `folder`.
///
/// # Errors
/// [`CampaignError::Folder`].
pub fn write_tables(
    result: &CampaignResult,
    folder: &std::path::Path,
) -> Result<(), CampaignError> {
    let write = |name: &str, text: &str| {
        let path = folder.join(name);
        std::fs::write(&path, text).map_err(|source| CampaignError::Folder { path, source })
    };
    write("table.md", &table::markdown(result))?;
    write("table.csv", &table::csv(result))?;
    write(
        "campaign.json",
        &serde_json::to_string_pretty(result).unwrap_or_default(),
    )
}

/// A progress bar in simulated seconds over all runs, on stderr; hidden when stderr is not
/// a terminal or `show` is false.
fn progress_bar(total_s: u64, names: &str, show: bool) -> indicatif::ProgressBar {
    let target = if show && std::io::stderr().is_terminal() {
        indicatif::ProgressDrawTarget::stderr()
    } else {
        indicatif::ProgressDrawTarget::hidden()
    };
    let bar = indicatif::ProgressBar::with_draw_target(Some(total_s), target);
    let style = indicatif::ProgressStyle::with_template(
        "campaign {msg} [{bar:24}] {pos}/{len} simulated s, eta {eta}",
    )
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
    .progress_chars("=> ");
    bar.set_style(style);
    bar.set_message(names.to_string());
    bar
}

/// Runs the campaign (every controller concurrently) and writes `table.md`, `table.csv` and
/// `campaign.json` into the campaign folder. `progress`: show the progress bar (when stderr
/// is a terminal).
///
/// # Errors
/// [`CampaignError`]: bad settings (before any run), or a run that failed or did not complete
/// (the first in the plan's order).
pub fn execute(
    plan: &CampaignPlan,
    stop: Arc<AtomicBool>,
    progress: bool,
) -> Result<CampaignResult, CampaignError> {
    let started = WallInstant::now();
    let paper = PaperTable::embedded()?;
    let cycle = plan.config.canopen.cycle();
    let mut averagers = Vec::new();
    let mut total_cycles = 0u64;
    for &kind in &plan.controllers {
        let config = plan.controller_config(kind);
        let averager = averager(&config, plan.settle_s)?;
        total_cycles += averager.windows_end_us() / cycle.as_micros();
        averagers.push(averager);
    }
    std::fs::create_dir_all(&plan.folder).map_err(|source| CampaignError::Folder {
        path: plan.folder.clone(),
        source,
    })?;
    let counters: Vec<Arc<AtomicU64>> = averagers.iter().map(DwellAverager::progress).collect();
    let names: Vec<&str> = plan.controllers.iter().map(|k| k.name()).collect();
    let cycle_s = cycle.as_secs_f64();
    let total_s = (total_cycles as f64 * cycle_s).ceil() as u64;
    let bar = progress_bar(total_s, &names.join(", "), progress);
    let outcomes: Vec<RunOutcome> = if plan.target != run::Target::InProcess {
        // One rig: the runs one after the other, each stopping at the first failure.
        let mut outcomes = Vec::new();
        for (&kind, averager) in plan.controllers.iter().zip(averagers) {
            let outcome = run_one(plan, kind, averager, Arc::clone(&stop), &paper);
            let failed = outcome.is_err();
            outcomes.push(outcome);
            if failed || stop.load(Ordering::Relaxed) {
                break;
            }
        }
        outcomes
    } else {
        std::thread::scope(|s| {
            let handles: Vec<_> = plan
                .controllers
                .iter()
                .zip(averagers)
                .map(|(&kind, averager)| {
                    let stop = Arc::clone(&stop);
                    let paper = &paper;
                    std::thread::Builder::new()
                        .name(format!("campaign-{}", kind.name()))
                        .spawn_scoped(s, move || run_one(plan, kind, averager, stop, paper))
                })
                .collect();
            while handles
                .iter()
                .any(|h| h.as_ref().is_ok_and(|h| !h.is_finished()))
            {
                let done: u64 = counters.iter().map(|c| c.load(Ordering::Relaxed)).sum();
                bar.set_position(((done as f64 * cycle_s) as u64).min(total_s));
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            handles
                .into_iter()
                .zip(&plan.controllers)
                .map(|(h, kind)| {
                    let controller = kind.name();
                    let panicked = || CampaignError::Thread { controller };
                    h.map_err(|_| panicked())?.join().map_err(|_| panicked())?
                })
                .collect()
        })
    };
    bar.finish_and_clear();
    let controllers = outcomes.into_iter().collect::<Result<Vec<_>, _>>()?;
    let result = CampaignResult {
        settings: settings(&plan.config, plan.reps, plan.settle_s, plan.mcap),
        controllers,
        paper,
        paper_stated_max_yz_mm: paper::PAPER_STATED_MAX_YZ_MM,
        paper_stated_max_beta_deg: paper::PAPER_STATED_MAX_BETA_DEG,
        wall_s: started.elapsed().as_secs_f64(),
        folder: plan.folder.display().to_string(),
    };
    write_tables(&result, &plan.folder)?;
    Ok(result)
}
