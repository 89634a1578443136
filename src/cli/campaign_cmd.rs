//! `hilgate campaign`: the paper's Table 1 experiment (see `crate::campaign`).

use std::path::PathBuf;

use clap::Args;

use super::CliError;
use super::config_cmd;
use crate::campaign::{self, CampaignPlan};

#[derive(Debug, Args)]
pub(crate) struct CampaignArgs {
    /// Repetitions of the path per controller (the paper: 20).
    #[arg(long, default_value_t = 20, value_name = "N")]
    reps: u32,
    /// Controllers, one run each: bio, smc, paper, pd, biosat.
    #[arg(long, default_value = "bio,smc", value_name = "LIST")]
    controllers: String,
    /// Configuration file (default: the embedded config/default.toml); its
    /// [trajectory.table1] dwell_s is the dwell.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Seed of the simulation (disturbance, noise), the same for every controller.
    #[arg(long)]
    seed: Option<u64>,
    /// Settling margin skipped at the start of each dwell (s).
    #[arg(long, default_value_t = campaign::DEFAULT_SETTLE_S, value_name = "S", allow_hyphen_values = true)]
    settle_s: f64,
    /// The campaign folder (default: runs/campaign-<unix time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Print the result as one JSON object (campaign.json).
    #[arg(long)]
    json: bool,
    /// Do not write the runs' run.mcap (about 680 MB per controller for 20 repetitions).
    #[arg(long)]
    no_mcap: bool,
    /// Do not write the figures (SVG, docs/plots.md) of the first controller's run (against
    /// the second's) into the campaign folder.
    #[arg(long)]
    no_plots: bool,
    /// Run on the rig: the SocketCAN interface (as `hilgate run --bus`: alone, the interfaces
    /// the configuration names; or once per `[[canopen.bus]]`). The runs go one after the
    /// other, paced in real time; the table comes from the vision node's TPDOs.
    #[arg(long, value_name = "IFACE", num_args = 0..=1, default_missing_value = "")]
    bus: Vec<String>,
    /// With --bus: lockstep pacing (the next SYNC waits for the commands), against
    /// `hil-sim --bus IFACE`.
    #[arg(long, requires = "bus")]
    lockstep: bool,
    /// Check the whole path (every pose of the repeated Table 1 path through the inverse
    /// kinematics against the workspace and the limits, the dwell windows) and move nothing.
    #[arg(long)]
    dry_run: bool,
}

pub(crate) fn run(args: CampaignArgs) -> Result<(), CliError> {
    let bad = |e: campaign::CampaignError| CliError::bad_input(e.to_string());
    let controllers = campaign::parse_controllers(&args.controllers).map_err(bad)?;
    let mut config = config_cmd::load(args.config.as_deref())?;
    if let Some(seed) = args.seed {
        config.simulation.seed = seed;
    }
    let folder = args.out.clone().unwrap_or_else(|| {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        PathBuf::from("runs").join(format!("campaign-{t}"))
    });
    let ifaces = super::run_cmd::bus_interfaces(&args.bus, &config)?;
    let mut plan = CampaignPlan::new(
        config,
        controllers.clone(),
        args.reps,
        args.settle_s,
        folder,
        !args.no_mcap,
    )
    .map_err(bad)?;
    if let Some(ifaces) = ifaces {
        let pacing = if args.lockstep {
            crate::gateway::Pacing::Lockstep
        } else {
            crate::gateway::Pacing::RealTime
        };
        plan = plan.on_bus(ifaces, pacing);
    }
    if args.dry_run {
        return dry_run(&plan, args.json);
    }
    let supervisor =
        crate::supervisor::Supervisor::start().map_err(|e| CliError::failure(e.to_string()))?;
    let stop = supervisor.stop_flag();
    let result = campaign::execute(&plan, stop, true).map_err(|e| {
        if e.is_bad_input() {
            CliError::bad_input(e.to_string())
        } else {
            CliError::failure(e.to_string())
        }
    })?;
    if !(args.no_mcap || args.no_plots) {
        let folder = std::path::Path::new(&result.folder);
        let log = |k: &hilgate_config::ControllerKind| folder.join(k.name()).join("run.mcap");
        let main = log(&controllers[0]);
        let compare = controllers.get(1).map(log);
        let (files, took) = super::plot_cmd::write(&main, compare.as_deref(), folder)
            .map_err(|e| CliError::failure(format!("figures: {e}")))?;
        tracing::info!(
            figures = files.len(),
            run = controllers[0].name(),
            against = controllers.get(1).map(|k| k.name()),
            folder = %folder.display(),
            ms = took.as_millis() as u64,
            "figures written"
        );
    }
    if args.json {
        say!("{}", serde_json::to_string(&result).unwrap_or_default());
    } else {
        say_raw!("{}", campaign::table::markdown(&result));
        say!(
            "\ncampaign: {} controllers in {:.1} s; table.md, table.csv, campaign.json in {}",
            result.controllers.len(),
            result.wall_s,
            result.folder
        );
    }
    Ok(())
}

/// `--dry-run`: each controller's run checked as `hilgate run --dry-run` does, and the dwell
/// windows of the path; nothing opened or written.
fn dry_run(plan: &CampaignPlan, json: bool) -> Result<(), CliError> {
    let mut runs = Vec::new();
    for &kind in &plan.controllers {
        let run_plan = plan.run_plan(kind);
        campaign::averager(&run_plan.config, plan.settle_s)
            .map_err(|e| CliError::bad_input(e.to_string()))?;
        runs.push(
            crate::run::dry_run::dry_run(&run_plan)
                .map_err(|e| CliError::bad_input(format!("{}: {e}", kind.name())))?,
        );
    }
    if json {
        say!("{}", serde_json::to_string(&runs).unwrap_or_default());
    } else {
        for d in &runs {
            say_raw!("{}", crate::run::dry_run::render(d));
        }
        say!(
            "campaign dry run: {} controller(s), {} repetition(s) of P1..P13, dwell windows \
             checked; nothing moved",
            plan.controllers.len(),
            plan.reps
        );
    }
    Ok(())
}
