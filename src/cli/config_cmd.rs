//! `hilgate config check [FILE]`.

use std::path::{Path, PathBuf};

use clap::Subcommand;
use hilgate_config::Config;

use super::CliError;

#[derive(Debug, Subcommand)]
pub(crate) enum ConfigCmd {
    /// Print the resolved configuration, or every error found (exit 2).
    Check {
        /// The file to check; without it, the embedded config/default.toml.
        file: Option<PathBuf>,
    },
}

pub(crate) fn run(cmd: ConfigCmd) -> Result<(), CliError> {
    match cmd {
        ConfigCmd::Check { file } => {
            let config = load(file.as_deref())?;
            let text = toml::to_string(&config)
                .map_err(|e| CliError::failure(format!("cannot print the configuration: {e}")))?;
            let origin = file
                .map(|f| f.display().to_string())
                .unwrap_or_else(|| "embedded config/default.toml".to_string());
            let load = hilgate_config::BusLoad::of(&config);
            say!(
                "# {origin}: valid\n# cyclic bus load {:.1} % of {} bit/s at {} us (worst case, budget {} %)\n{text}",
                load.load_pct,
                config.canopen.bitrate_bps,
                config.canopen.cycle_us,
                config.canopen.bus_load_budget_pct
            );
            Ok(())
        }
    }
}

/// Load `file`, or the embedded default without one.
pub(crate) fn load(file: Option<&Path>) -> Result<Config, CliError> {
    Ok(match file {
        Some(path) => hilgate_config::load_file(path)?,
        None => hilgate_config::load_default()?,
    })
}
