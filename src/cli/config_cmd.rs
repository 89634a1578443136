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
            let co = &config.canopen;
            let mut loads = String::new();
            for (i, load) in hilgate_config::BusLoad::per_bus(&config).iter().enumerate() {
                let bus = match co.bus.get(i) {
                    Some(b) => format!(" on bus `{}` ({})", b.name, b.interface()),
                    None => String::new(),
                };
                loads.push_str(&format!(
                    "# cyclic bus load{bus} {:.1} % of {} bit/s at {} us (worst case, budget {} %)\n",
                    load.load_pct,
                    co.bus_bitrate(i),
                    co.cycle_us,
                    co.bus_load_budget_pct
                ));
            }
            say!("# {origin}: valid\n{loads}{text}");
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
