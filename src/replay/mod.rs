//! `hilgate replay`: a recorded run's inputs fed to a fresh gateway, and its frames played
//! back onto a bus.
//!
//! Every run log (docs/mcap.md) holds every input of the gateway: the frames it received
//! (`/can/frames`, `dir = rx`, stamped with the `now` passed to `handle_frame`) and every
//! other call (`/gateway/calls`: `handle_timeout` and `request_stop` with their `now` and
//! their place among the frames). The gateway is a sans-IO state machine, so making the same
//! calls in the same order on a gateway built from the same configuration gives the same
//! frames, whatever shell made the run (lockstep, real time, vcan):
//!
//! - [`source`]: the recorded steps, read from the MCAP file;
//! - [`rerun`]: a fresh [`Gateway`](crate::gateway::Gateway) driven through them, draining its
//!   transmissions where the shell drained them (the order of frames from different
//!   services depends on it);
//! - [`compare`]: the replayed transmissions against the recorded ones, byte for byte, and
//!   the commands (RPDO targets) per chain in drive and physical units;
//! - [`playback`]: the recorded frames onto any [`canbus::Bus`] at their recorded timing.
//!
//! With another configuration (`--config`, e.g. other gains) or controller (`--controller`)
//! the gateway gets the same inputs, open loop: the comparison says what it would have
//! commanded in the same situation, not how the closed loop would have gone.

pub mod compare;
pub mod playback;
pub mod report;
pub mod rerun;
pub mod source;

use std::path::PathBuf;

pub use compare::{
    ChainDiff, Command, Comparison, FrameView, LayoutError, Mismatch, RpdoLayout, compare,
};
pub use playback::{FrameSelection, PlaybackOptions, PlaybackStats, UnknownSelection, play};
pub use report::{ReportFiles, report};
pub use rerun::{Rerun, RerunOptions, rerun, rerun_observed};
pub use runlog::{TraceItem, TracedFrame};
pub use source::Recording;

/// Why a replay could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Missing file, not an MCAP file, unreadable.
    #[error("{source}")]
    Read { source: runlog::ReadError },
    /// The file stops before its end (a killed run).
    #[error(
        "{} is truncated: readable up to byte {valid_up_to} ({reason}); make a readable copy with `hilgate mcap recover {} OUT` and replay that",
        path.display(),
        path.display()
    )]
    Truncated {
        path: PathBuf,
        valid_up_to: u64,
        reason: String,
    },
    /// No `config` metadata: the gateway cannot be rebuilt.
    #[error(
        "{} has no `config` metadata (not a hilgate run log?); a run log written by `hilgate run` has one",
        path.display()
    )]
    NoConfig { path: PathBuf },
    /// No `/gateway/calls`: written before logs carried every input.
    #[error(
        "{} has no /gateway/calls messages: it was written by a hilgate without replay support; record the run again",
        path.display()
    )]
    NoCalls { path: PathBuf },
    /// Records were lost while the run was logged.
    #[error("{} is incomplete ({what}): it cannot be replayed exactly", path.display())]
    Incomplete { path: PathBuf, what: String },
    /// A `/can/frames` record that is no CAN frame (its identifier does not fit, its length
    /// is not a DLC).
    #[error(
        "{}: the /can/frames record at t_us {t_us} is no CAN frame: {source}; the log is damaged \
         or was not written by hilgate",
        path.display()
    )]
    Frame {
        path: PathBuf,
        t_us: u64,
        source: runlog::FrameRecordError,
    },
    /// `/gateway/calls` places a call before one that came earlier.
    #[error(
        "{}: the /gateway/calls record at t_us {t_us} says {to} frames came before it, the one \
         before it said {from}: the calls are out of order, the log is damaged",
        path.display()
    )]
    CallOrder {
        path: PathBuf,
        t_us: u64,
        from: u64,
        to: u64,
    },
    /// The `run` metadata lacks or garbles what the gateway needs (pacing, duration).
    #[error("{}: `run` metadata: {what}", path.display())]
    Metadata { path: PathBuf, what: String },
    /// The configuration (recorded or given) is not valid.
    #[error("configuration: {0}")]
    Config(String),
    /// The configuration's PDOs do not carry the chains' commands where the comparison looks.
    #[error("configuration: {0}")]
    Layout(#[from] LayoutError),
    /// The gateway cannot be built from the configuration (trajectory, controller, PDOs).
    #[error("{0}")]
    Setup(String),
    /// Writing the replay's own log (`--out`).
    #[error("{0}")]
    Out(String),
    /// The bus refused a frame during playback.
    #[error("CAN bus: {0}")]
    Bus(#[from] canbus::BusError),
    /// `--report`: the replay does not reproduce the run, so its figures would not be the
    /// run's; nothing was written.
    #[error(
        "the replay's frames differ from the recorded ones ({differing} of {compared}): no report written; `hilgate replay FILE` shows where"
    )]
    NotIdentical { differing: usize, compared: usize },
}

impl ReplayError {
    /// The user's input is at fault (file, arguments, configuration): exit status 2.
    pub fn is_bad_input(&self) -> bool {
        !matches!(
            self,
            ReplayError::Bus(_) | ReplayError::Out(_) | ReplayError::NotIdentical { .. }
        )
    }
}
