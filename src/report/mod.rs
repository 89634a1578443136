//! Plots of a run as SVG: the paper's Figs. 4-12 from a `run.mcap` (docs/plots.md).
//!
//! - [`chart`]: the chart primitives ([`Chart`], [`Panel`], [`Series`]): stacked line
//!   panels with nice ticks, legends and a zoomed inset, or an equal-aspect XY plot, drawn
//!   by the `plotters` crate's SVG backend: no font files, no system libraries,
//!   deterministic output.
//! - [`series`]: what a chart draws ([`Series`] in [`Panel`]s, an [`Inset`]).
//! - [`read`]: a run log as time series ([`read_run`]).
//! - [`figures`]: Figs. 4-12 from one run, and for Figs. 4-6 optionally a second run with the
//!   other controller ([`write_run_figures`]).

pub mod chart;
pub mod decimate;
pub mod figures;
pub mod read;
pub mod series;
pub mod ticks;

use std::path::PathBuf;

pub use chart::{Aspect, Chart, Inset, LineStyle, PALETTE, Panel, Scale, Series};
pub use figures::{FIGURES, FigureSpec, run_figures, write_run_figures};
pub use read::{ChainSeries, PoseSeries, RunData, read_run};
pub use ticks::AxisRange;

/// Why the figures of a run could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// The run log could not be read (missing, unreadable).
    #[error("cannot read run log {}: {source} (give the run.mcap of a run folder)", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The file is not a complete MCAP file.
    #[error(
        "{} is not a complete MCAP run log ({why}); `hilgate mcap info` says where a log \
         stops, `hilgate mcap recover` makes a readable copy of a cut one",
        path.display()
    )]
    Mcap { path: PathBuf, why: String },
    /// A message does not decode as its topic's record ([`runlog::ReadError::Decode`]: the
    /// file, the topic, the message).
    #[error("{0}")]
    Decode(runlog::ReadError),
    /// The log has no chain state: the run never reached motion.
    #[error("{} has no /chain/1 messages: the run never reached motion, nothing to plot", path.display())]
    Empty { path: PathBuf },
    /// plotters could not draw a figure.
    #[error("cannot draw figure {figure}: {why}")]
    Draw { figure: String, why: String },
    /// The output folder or a figure file could not be written.
    #[error("cannot write {}: {source} (choose a writable folder with --out)", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}
