//! What a run log says about its run: the MCAP metadata records `config`, `run` and, at the
//! end, `run_stats` and (when the caller gives it) `run_end`.

use std::collections::BTreeMap;

/// Metadata record name: the resolved configuration (key `toml`).
pub const META_CONFIG: &str = "config";
/// Metadata record name: who ran what (controller, seed, versions, time base).
pub const META_RUN: &str = "run";
/// Metadata record name: written by `finish`: records, messages, drops, duration.
pub const META_RUN_STATS: &str = "run_stats";
/// Metadata record name: what the caller knows only at the end of the run
/// ([`crate::RunLogger::finish_with`]): in hilgate logs what the real-time set-up was granted
/// (`realtime_granted`) and the measured cycle timing (`timing`), as JSON.
pub const META_RUN_END: &str = "run_end";

/// What the time stamps of a run mean. Every `t_us` (and so every MCAP log_time and
/// publish_time, in ns) is in this base; it is recorded in the `run` metadata as `time_base`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum TimeBase {
    /// Lockstep simulation: simulated time, which advances only with SYNC; 0 at the first
    /// cycle. Runs are reproducible to the microsecond.
    Sync,
    /// Paced run (real time, vcan or hardware): the monotonic clock since the start of the
    /// run.
    #[default]
    Monotonic,
}

impl TimeBase {
    /// The value written in the `run` metadata.
    pub const fn as_str(self) -> &'static str {
        match self {
            TimeBase::Sync => "sync",
            TimeBase::Monotonic => "monotonic",
        }
    }
}

/// Everything the caller knows about the run, written at the start of the file.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RunMetadata {
    /// The resolved configuration as TOML text (metadata `config`, key `toml`).
    pub config_toml: String,
    /// The controller variant (e.g. `asmc`, `asmc-printed`, `pid`).
    pub controller: String,
    /// The simulation seed, if the run has one.
    pub seed: Option<u64>,
    /// `git describe` of the build, if the caller knows it.
    pub git_describe: Option<String>,
    /// The gateway's version; empty means this crate's (the workspace shares one version).
    pub hilgate_version: String,
    /// What the time stamps mean.
    pub time_base: TimeBase,
    /// More `run` keys (e.g. `mode = lockstep`, `bus = vcan0`). The keys above win.
    pub extra: BTreeMap<String, String>,
}

impl RunMetadata {
    /// The `config` metadata map.
    pub(crate) fn config_map(&self) -> BTreeMap<String, String> {
        BTreeMap::from([("toml".to_owned(), self.config_toml.clone())])
    }

    /// The `run` metadata map.
    pub(crate) fn run_map(&self, started_unix_ms: u128) -> BTreeMap<String, String> {
        let mut m = self.extra.clone();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_owned(), v);
        };
        put("controller", self.controller.clone());
        if let Some(seed) = self.seed {
            put("seed", seed.to_string());
        }
        if let Some(g) = &self.git_describe {
            put("git_describe", g.clone());
        }
        let version = if self.hilgate_version.is_empty() {
            env!("CARGO_PKG_VERSION").to_owned()
        } else {
            self.hilgate_version.clone()
        };
        put("hilgate_version", version);
        put("runlog_version", env!("CARGO_PKG_VERSION").to_owned());
        put("time_base", self.time_base.as_str().to_owned());
        put("started_unix_ms", started_unix_ms.to_string());
        m
    }
}
