//! `hilgate plot RUN.mcap [--compare OTHER.mcap] [--out DIR]`: the paper's Figs. 4-12 of a
//! run as SVG files (docs/plots.md).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;

use super::CliError;
use crate::report::{self, ReportError};

#[derive(Debug, Args)]
pub(crate) struct PlotArgs {
    /// The run log (runs/<name>/run.mcap).
    #[arg(value_name = "RUN.mcap")]
    run: PathBuf,
    /// The other controller's run log, drawn with this one in Figs. 4-6 (s, u, dhat).
    #[arg(long, value_name = "OTHER.mcap")]
    compare: Option<PathBuf>,
    /// Folder for the SVG files (default: the run log's folder).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Print the files written as one JSON object.
    #[arg(long)]
    json: bool,
}

/// Reading or writing failed: the user named the file or folder, so it is bad input.
pub(crate) fn report_error(e: ReportError) -> CliError {
    CliError::bad_input(e.to_string())
}

/// Writes the figures of `run` into `out`; returns the files and the time it took.
pub(crate) fn write(
    run: &Path,
    compare: Option<&Path>,
    out: &Path,
) -> Result<(Vec<PathBuf>, std::time::Duration), CliError> {
    let start = Instant::now();
    let files = report::write_run_figures(run, compare, out).map_err(report_error)?;
    Ok((files, start.elapsed()))
}

pub(crate) fn run(args: PlotArgs) -> Result<(), CliError> {
    let out = match &args.out {
        Some(d) => d.clone(),
        None => args
            .run
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    let out = if out.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        out
    };
    let (files, took) = write(&args.run, args.compare.as_deref(), &out)?;
    if args.json {
        let v = serde_json::json!({
            "run": args.run.display().to_string(),
            "compare": args.compare.as_ref().map(|p| p.display().to_string()),
            "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
            "seconds": took.as_secs_f64(),
        });
        say!("{v}");
    } else {
        for f in &files {
            say!("{}", f.display());
        }
        tracing::info!(
            figures = files.len(),
            folder = %out.display(),
            ms = took.as_millis() as u64,
            "figures written"
        );
    }
    Ok(())
}
