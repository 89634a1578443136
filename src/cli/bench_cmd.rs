//! `hilgate bench logging`: the real-time cycle's timing with and without MCAP logging
//! (see `crate::bench::logging`). It prints figures; it asserts nothing about them.

use std::path::PathBuf;

use clap::Subcommand;

use super::CliError;
use super::config_cmd;
use crate::bench::logging;

#[derive(Debug, Subcommand)]
pub(crate) enum BenchCmd {
    /// Cycle timing (wake latency, SYNC to last RPDO, wake-up to last RPDO) of paced
    /// in-process runs with and without run.mcap, measured in the same invocation.
    Logging {
        /// Configuration file (default: the embedded config/default.toml).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Rounds; each runs once without and once with logging (alternating order).
        #[arg(long, default_value_t = 3)]
        rounds: u32,
        /// Motion per run (s), at most 3600.
        #[arg(long, default_value_t = 4.0, value_name = "S")]
        duration_s: f64,
        /// Folder for the runs (round-N-off, round-N-on).
        #[arg(long, value_name = "DIR", default_value = "runs/bench-logging")]
        out: PathBuf,
        /// Print the report as one JSON object.
        #[arg(long)]
        json: bool,
    },
}

pub(crate) fn run(cmd: BenchCmd) -> Result<(), CliError> {
    let BenchCmd::Logging {
        config,
        rounds,
        duration_s,
        out,
        json,
    } = cmd;
    if rounds == 0 {
        return Err(CliError::bad_input("--rounds 0: give at least one round"));
    }
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 3600.0) {
        return Err(CliError::bad_input(format!(
            "--duration-s {duration_s}: give a positive number of seconds, at most 3600"
        )));
    }
    let opts = logging::Options {
        config: config_cmd::load(config.as_deref())?,
        rounds,
        duration_s,
        folder: out,
    };
    let report = logging::measure(&opts, |round, on| {
        if !json {
            eprintln!(
                "hilgate: round {} {} logging done",
                round + 1,
                if on { "with" } else { "without" }
            );
        }
    })
    .map_err(|e| match e {
        crate::run::RunError::Setup(m) => CliError::bad_input(m),
        other => CliError::failure(other.to_string()),
    })?;
    if json {
        say!("{}", serde_json::to_string(&report).unwrap_or_default());
    } else {
        say_raw!("{}", logging::render(&report));
    }
    Ok(())
}
