//! `hilgate soak`: random faults in short lockstep runs for a wall-time budget (see
//! `crate::soak`, docs/soak.md).

use std::path::PathBuf;

use clap::Args;

use super::CliError;
use super::config_cmd;
use crate::soak::{self, SoakFaultKind, SoakPlan};

#[derive(Debug, Args)]
pub(crate) struct SoakArgs {
    /// Wall-time budget (s): no run starts after it is spent.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    duration_s: f64,
    /// Seed of the soak: the faults, their instants and each run's simulation seed.
    #[arg(long, value_name = "N")]
    seed: u64,
    /// The soak's folder (failed runs' folders are kept there); default
    /// runs/soak-<seed>-<time>.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
    /// Configuration file (default: the embedded config/default.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Stop after this many runs even if time is left.
    #[arg(long, value_name = "N")]
    max_runs: Option<u64>,
    /// The fault kinds to draw from, comma-separated (default: all of them).
    #[arg(long, value_name = "KIND,...", value_delimiter = ',')]
    faults: Vec<String>,
    /// Motion per run (s), after the vision calibration's hold.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 1.0,
        allow_hyphen_values = true
    )]
    motion_s: f64,
    /// Keep every run's folder (default: only the failed runs').
    #[arg(long)]
    keep_runs: bool,
}

fn kinds(names: &[String]) -> Result<Vec<SoakFaultKind>, CliError> {
    if names.is_empty() {
        return Ok(SoakFaultKind::ALL.to_vec());
    }
    names
        .iter()
        .map(|n| {
            SoakFaultKind::from_name(n.trim()).ok_or_else(|| {
                let all: Vec<&str> = SoakFaultKind::ALL.iter().map(|k| k.name()).collect();
                CliError::bad_input(format!(
                    "--faults: unknown fault kind `{n}`; use one of {}",
                    all.join(", ")
                ))
            })
        })
        .collect()
}

pub(crate) fn run(args: SoakArgs) -> Result<(), CliError> {
    if !args.duration_s.is_finite() || args.duration_s <= 0.0 || args.duration_s > 1e7 {
        return Err(CliError::bad_input(format!(
            "--duration-s: {} must be greater than 0 and at most 1e7 s",
            args.duration_s
        )));
    }
    if !args.motion_s.is_finite() || args.motion_s < 0.3 || args.motion_s > 600.0 {
        return Err(CliError::bad_input(format!(
            "--motion-s: {} must be 0.3 ..= 600 s (faults are drawn from 0.1 s into the motion \
             to 0.1 s before its end)",
            args.motion_s
        )));
    }
    if args.max_runs == Some(0) {
        return Err(CliError::bad_input("--max-runs: must be at least 1"));
    }
    let kinds = kinds(&args.faults)?;
    let config = config_cmd::load(args.config.as_deref())?;
    let folder = args.out.clone().unwrap_or_else(|| {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        PathBuf::from("runs").join(format!("soak-{}-{t}", args.seed))
    });
    let plan = SoakPlan {
        config,
        duration: std::time::Duration::from_secs_f64(args.duration_s),
        seed: args.seed,
        folder,
        max_runs: args.max_runs,
        kinds,
        motion_s: args.motion_s,
        keep_runs: args.keep_runs,
    };
    let report = soak::execute(&plan).map_err(|e| match e {
        soak::SoakError::Setup(crate::run::RunError::Setup(m)) => CliError::bad_input(m),
        soak::SoakError::NoKinds => CliError::bad_input(format!("--faults: {e}")),
        other => CliError::failure(other.to_string()),
    })?;
    if args.json {
        say!("{}", serde_json::to_string(&report).unwrap_or_default());
    } else {
        say_raw!("{}", soak::render(&report));
    }
    if report.passed() {
        Ok(())
    } else {
        let names: Vec<String> = report
            .run_list
            .iter()
            .filter(|r| !r.failures.is_empty())
            .map(|r| format!("run {} ({})", r.run, r.kind))
            .collect();
        Err(CliError::failure(format!(
            "soak with seed {} failed: {} of {} run(s): {}",
            report.seed,
            report.failed_runs,
            report.runs,
            names.join(", ")
        )))
    }
}
