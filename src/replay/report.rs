//! `hilgate replay FILE --report`: a run's tables and figures regenerated from its log.
//!
//! The recorded inputs go through a fresh gateway ([`rerun_observed`]), bit for bit the
//! recorded run, and its events, with the true pose the log holds for each cycle
//! (`/pose/actual`), feed the same accumulators the run itself fed: the summary (tracking
//! errors, chattering, peaks: `summary.json`, `summary.txt`) and, for a Table 1 run (simulated,
//! or on the rig without the true pose),
//! the dwell averages of the vision measurements (`table.md`, `table.csv`, `campaign.json`, one
//! controller against the paper, with the campaign's default settling margin). The figures (docs/plots.md) are drawn from the log itself,
//! against the comparison run's log when the run folder has one (`compare-*/run.mcap`).

use std::path::{Path, PathBuf};

use hilgate_config::TrajectoryKind;

use super::rerun::{Rerun, RerunOptions, rerun_observed};
use super::{Recording, ReplayError};
use crate::campaign::{self, DwellAverager};
use crate::gateway::GatewayEvent;
use crate::harness::lockstep::Observer;
use crate::run::Summary;
use crate::run::summary::SummaryBuilder;

/// What `--report` wrote.
#[derive(Debug)]
pub struct ReportFiles {
    pub folder: PathBuf,
    /// The regenerated summary.
    pub summary: Summary,
    /// The Table 1 of a `table1` run.
    pub table: Option<campaign::CampaignResult>,
    /// The figures (SVG).
    pub figures: Vec<PathBuf>,
    /// The replay itself, for the bit-for-bit comparison.
    pub rerun: Rerun,
}

/// The accumulators of a run, fed by the replayed gateway.
struct Accumulators {
    summary: SummaryBuilder,
    dwell: Option<DwellAverager>,
}

impl Observer for Accumulators {
    fn event(&mut self, ev: &GatewayEvent, truth: Option<[f64; 3]>) {
        if let GatewayEvent::Cycle(c) = ev {
            self.summary.add(c, truth);
        }
        if let Some(d) = &mut self.dwell {
            d.event(ev, truth);
        }
    }
}

/// The comparison run's log next to `run` (`<folder>/compare-*/run.mcap`), if any.
fn comparison_log(run: &Path) -> Option<PathBuf> {
    let folder = run.parent()?;
    let mut found: Vec<PathBuf> = std::fs::read_dir(folder)
        .ok()?
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with("compare-"))
        .map(|e| e.path().join("run.mcap"))
        .filter(|p| p.is_file())
        .collect();
    found.sort();
    found.into_iter().next()
}

fn write(path: &Path, text: &str) -> Result<(), ReplayError> {
    std::fs::write(path, text).map_err(|e| ReplayError::Out(format!("{}: {e}", path.display())))
}

/// Regenerates the tables and figures of `rec` into `folder`.
///
/// # Errors
/// The replay's errors; [`ReplayError::Out`] when the folder or a file cannot be written.
pub fn report(rec: &Recording, folder: &Path) -> Result<ReportFiles, ReplayError> {
    let mut dwell_error = None;
    let (rerun, acc) = rerun_observed(rec, &RerunOptions::default(), |plan, gw| {
        // A run on the rig has no true pose: its table has the measured figures only
        // (`actual` absent), as `hilgate campaign --bus` writes it.
        let dwell = if plan.config.trajectory.kind == TrajectoryKind::Table1 {
            campaign::averager(&plan.config, campaign::DEFAULT_SETTLE_S)
                .map_err(|e| dwell_error = Some(e))
                .ok()
        } else {
            None
        };
        Accumulators {
            summary: crate::run::summary_builder(plan, gw.law()),
            dwell,
        }
    })?;
    if let Some(e) = dwell_error {
        return Err(ReplayError::Setup(format!("Table 1 windows: {e}")));
    }
    let layout = super::RpdoLayout::of(&rerun.config)?;
    let recorded: Vec<_> = rec.sent().copied().collect();
    let cmp = super::compare(&recorded, &rerun.sent, &layout, rec.finished);
    if !cmp.identical {
        return Err(ReplayError::NotIdentical {
            differing: cmp.differing_frames,
            compared: cmp.frames_compared,
        });
    }
    std::fs::create_dir_all(folder)
        .map_err(|e| ReplayError::Out(format!("--report-dir {}: {e}", folder.display())))?;
    let mut plan = super::rerun::plan(rec, rerun.config.clone())?;
    plan.folder = folder.to_path_buf();
    let summary = crate::run::summarize(
        &plan,
        &acc.summary,
        rerun.stats,
        rerun.outcome.clone(),
        None,
        rerun.vision_calibration_mm,
    );
    write(
        &folder.join("summary.json"),
        &serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )?;
    write(&folder.join("summary.txt"), &crate::run::render(&summary))?;
    let table = match acc.dwell {
        Some(averager) => {
            let paper = campaign::PaperTable::embedded()
                .map_err(|e| ReplayError::Setup(format!("the paper's table: {e}")))?;
            let name = plan.config.controller.kind.name();
            let controller = campaign::controller_result(name, averager, &paper, &summary, 0.0)
                .map_err(|e| ReplayError::Setup(format!("Table 1: {e}")))?;
            let result = campaign::CampaignResult {
                settings: campaign::settings(
                    &plan.config,
                    plan.config.trajectory.table1.repetitions,
                    campaign::DEFAULT_SETTLE_S,
                    true,
                ),
                controllers: vec![controller],
                paper,
                paper_stated_max_yz_mm: campaign::paper::PAPER_STATED_MAX_YZ_MM,
                paper_stated_max_beta_deg: campaign::paper::PAPER_STATED_MAX_BETA_DEG,
                wall_s: 0.0,
                folder: folder.display().to_string(),
            };
            campaign::write_tables(&result, folder).map_err(|e| ReplayError::Out(e.to_string()))?;
            Some(result)
        }
        None => None,
    };
    let compare = comparison_log(&rec.path);
    let figures = crate::report::write_run_figures(&rec.path, compare.as_deref(), folder)
        .map_err(|e| ReplayError::Out(format!("figures: {e}")))?;
    Ok(ReportFiles {
        folder: folder.to_path_buf(),
        summary,
        table,
        figures,
        rerun,
    })
}
