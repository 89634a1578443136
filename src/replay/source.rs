//! The recorded inputs of a run, read from its `run.mcap`: the configuration and run
//! metadata, every frame of `/can/frames` in order, and every call of `/gateway/calls`.
//!
//! Read through the types that wrote them ([`runlog::RecordReader`]), as the gateway's trace
//! ([`TraceItem`]): what the harnesses emitted is what replay makes again.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use canopen::Instant;
use runlog::{
    Call, Direction, PoseSource, Record, RecordKind, RecordReader, TraceItem, TracedFrame,
};

use super::ReplayError;

/// A run log, read for replay.
#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    /// The resolved configuration the run used (metadata `config`, key `toml`).
    pub config_toml: String,
    /// The `run` metadata (controller, pacing, duration_s, time_base, ...).
    pub run: BTreeMap<String, String>,
    /// The run finished its log (`run_stats` present); `false` for a recovered copy of a
    /// killed run, whose last inputs may be missing.
    pub finished: bool,
    /// Every frame of `/can/frames`, both directions, in file order.
    pub frames: Vec<TracedFrame>,
    /// Calls with the number of frames logged before each.
    pub calls: Vec<(u64, Instant, Call)>,
    /// The simulator's true pose at each cycle's SYNC (`/pose/actual`: t_us; y, z in m, beta
    /// in rad), in time order; empty for runs on real drives.
    pub truth: Vec<(u64, [f64; 3])>,
}

impl Recording {
    /// The simulator's true pose logged at `t_us`, if any.
    pub fn truth_at(&self, t_us: u64) -> Option<[f64; 3]> {
        self.truth
            .binary_search_by_key(&t_us, |(t, _)| *t)
            .ok()
            .map(|i| self.truth[i].1)
    }

    /// Reads `path`. Refuses what cannot be replayed exactly: a cut file (recover it first),
    /// a log with no configuration or no gateway calls, a log that lost records.
    pub fn open(path: &Path) -> Result<Recording, ReplayError> {
        let mut frames = Vec::new();
        let mut calls = Vec::new();
        let mut truth = Vec::new();
        let mut trace_gap = false;
        // Chains and cycle timing are the replay's outputs, not its inputs: not decoded.
        let mut reader = RecordReader::open(path)
            .map_err(|source| ReplayError::Read { source })?
            .only(&[
                RecordKind::Frame,
                RecordKind::Call,
                RecordKind::Pose,
                RecordKind::Event,
            ]);
        while let Some(m) = reader
            .next_record()
            .map_err(|source| ReplayError::Read { source })?
        {
            match m.record {
                Record::Frame(f) => {
                    let frame = f.traced().map_err(|source| ReplayError::Frame {
                        path: path.to_path_buf(),
                        t_us: f.t_us,
                        source,
                    })?;
                    frames.push(frame);
                }
                Record::Call(c) => {
                    calls.push((c.frames_before, Instant::from_micros(c.t_us), c.call));
                }
                Record::Pose(p) if p.which == PoseSource::Actual => truth.push((
                    p.t_us,
                    [p.y_mm * 1e-3, p.z_mm * 1e-3, p.beta_deg.to_radians()],
                )),
                Record::Event(e) if e.code == crate::run::TRACE_GAP_CODE => trace_gap = true,
                _ => {}
            }
        }
        let contents = reader.finish();
        if let Some(t) = contents.truncated {
            return Err(ReplayError::Truncated {
                path: path.to_path_buf(),
                valid_up_to: t.valid_up_to,
                reason: t.reason,
            });
        }
        let config_toml = contents
            .metadata(runlog::META_CONFIG)
            .and_then(|m| m.get("toml"))
            .filter(|t| !t.trim().is_empty())
            .cloned()
            .ok_or_else(|| ReplayError::NoConfig {
                path: path.to_path_buf(),
            })?;
        let run = contents
            .metadata(runlog::META_RUN)
            .cloned()
            .unwrap_or_default();
        let stats = contents.metadata(runlog::META_RUN_STATS);
        let dropped = stats
            .and_then(|s| s.get("queue_dropped"))
            .and_then(|d| d.parse::<u64>().ok())
            .unwrap_or(0);
        if dropped > 0 || trace_gap {
            let what = if trace_gap {
                "the real-time trace queue dropped frames or calls".to_string()
            } else {
                format!("the log queue dropped {dropped} records")
            };
            return Err(ReplayError::Incomplete {
                path: path.to_path_buf(),
                what,
            });
        }
        if calls.is_empty() {
            return Err(ReplayError::NoCalls {
                path: path.to_path_buf(),
            });
        }
        if let Some(w) = calls.windows(2).find(|w| w[1].0 < w[0].0) {
            return Err(ReplayError::CallOrder {
                path: path.to_path_buf(),
                t_us: w[1].1.as_micros(),
                from: w[0].0,
                to: w[1].0,
            });
        }
        truth.sort_by_key(|(t, _)| *t);
        Ok(Recording {
            path: path.to_path_buf(),
            config_toml,
            run,
            finished: stats.is_some(),
            frames,
            calls,
            truth,
        })
    }

    /// The run's steps in the order they happened: each call just before the frame that
    /// followed it in the log. Calls placed after frames the file does not hold (a recovered
    /// copy) are left out.
    pub fn steps(&self) -> impl Iterator<Item = TraceItem> + '_ {
        let mut calls = self.calls.iter().peekable();
        let n = self.frames.len() as u64;
        (0..=n).flat_map(move |i| {
            let mut out = Vec::new();
            while let Some(&&(before, at, call)) = calls.peek() {
                if before != i {
                    break;
                }
                out.push(TraceItem::Call { at, call });
                calls.next();
            }
            if let Some(f) = self.frames.get(i as usize) {
                out.push(TraceItem::Frame(*f));
            }
            out
        })
    }

    /// The frames the gateway sent.
    pub fn sent(&self) -> impl Iterator<Item = &TracedFrame> {
        self.frames.iter().filter(|f| f.dir == Direction::Tx)
    }

    /// A `run` metadata value.
    pub fn run_key(&self, key: &str) -> Option<&str> {
        self.run.get(key).map(String::as_str)
    }
}
