//! The recorded inputs of a run, read from its `run.mcap`: the configuration and run
//! metadata, every frame of `/can/frames` in order, and every call of `/gateway/calls`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use canopen::{CanId, Frame, Instant};
use serde::Deserialize;

use super::ReplayError;
use crate::harness::lockstep::{Call, Direction};

/// One frame of `/can/frames`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoggedFrame {
    /// The record's `t_us`: when it was received, or handed to the bus.
    pub at: Instant,
    pub dir: Direction,
    pub frame: Frame,
}

/// One step of the recorded run, in the order it happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// A frame: received (an input of the gateway) or sent (a point where the shell drained
    /// the gateway's transmissions).
    Frame(LoggedFrame),
    /// A call on the gateway with the `now` it got.
    Call { at: Instant, call: Call },
}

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
    pub frames: Vec<LoggedFrame>,
    /// Calls with the number of frames logged before each.
    pub calls: Vec<(u64, Instant, Call)>,
    /// The simulator's true pose at each cycle's SYNC (`/pose/actual`: t_us; y, z in m, beta
    /// in rad), in time order; empty for runs on real drives.
    pub truth: Vec<(u64, [f64; 3])>,
}

#[derive(Deserialize)]
struct PoseJson {
    t_us: u64,
    y_mm: Option<f64>,
    z_mm: Option<f64>,
    beta_deg: Option<f64>,
}

#[derive(Deserialize)]
struct FrameJson {
    t_us: u64,
    dir: String,
    id: u32,
    extended: bool,
    rtr: bool,
    len: u8,
    data: Vec<u8>,
}

#[derive(Deserialize)]
struct CallJson {
    t_us: u64,
    call: String,
    frames_before: u64,
}

#[derive(Deserialize)]
struct EventJson {
    code: u16,
}

impl FrameJson {
    fn decode(self) -> Result<LoggedFrame, String> {
        let dir = match self.dir.as_str() {
            "rx" => Direction::Rx,
            "tx" => Direction::Tx,
            d => return Err(format!("direction `{d}`")),
        };
        let id = if self.extended {
            CanId::extended(self.id)
        } else {
            u16::try_from(self.id).ok().and_then(CanId::standard)
        }
        .ok_or_else(|| format!("identifier 0x{:X} out of range", self.id))?;
        let frame = if self.rtr {
            Frame::remote(id, self.len)
        } else {
            if usize::from(self.len) != self.data.len() {
                return Err(format!(
                    "len {} with {} data bytes",
                    self.len,
                    self.data.len()
                ));
            }
            Frame::new(id, &self.data).map_err(|e| e.to_string())?
        };
        Ok(LoggedFrame {
            at: Instant::from_micros(self.t_us),
            dir,
            frame,
        })
    }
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
        let mut bad: Option<ReplayError> = None;
        let contents = runlog::read_messages(path, |m| {
            if bad.is_some() {
                return;
            }
            let fail = |why: String| ReplayError::Message {
                path: path.to_path_buf(),
                topic: m.topic.to_string(),
                why,
            };
            match m.topic {
                "/can/frames" => match serde_json::from_slice::<FrameJson>(m.data)
                    .map_err(|e| e.to_string())
                    .and_then(FrameJson::decode)
                {
                    Ok(f) => frames.push(f),
                    Err(why) => bad = Some(fail(why)),
                },
                "/gateway/calls" => match serde_json::from_slice::<CallJson>(m.data) {
                    Ok(c) => {
                        let call = match c.call.as_str() {
                            "timeout" => Call::Timeout,
                            "stop" => Call::Stop,
                            other => {
                                bad = Some(fail(format!("call `{other}`")));
                                return;
                            }
                        };
                        calls.push((c.frames_before, Instant::from_micros(c.t_us), call));
                    }
                    Err(e) => bad = Some(fail(e.to_string())),
                },
                "/pose/actual" => match serde_json::from_slice::<PoseJson>(m.data) {
                    Ok(p) => truth.push((
                        p.t_us,
                        [
                            p.y_mm.unwrap_or(f64::NAN) * 1e-3,
                            p.z_mm.unwrap_or(f64::NAN) * 1e-3,
                            p.beta_deg.unwrap_or(f64::NAN).to_radians(),
                        ],
                    )),
                    Err(e) => bad = Some(fail(e.to_string())),
                },
                "/events"
                    if serde_json::from_slice::<EventJson>(m.data)
                        .is_ok_and(|e| e.code == crate::run::TRACE_GAP_CODE) =>
                {
                    trace_gap = true;
                }
                _ => {}
            }
        })
        .map_err(|source| ReplayError::Read { source })?;
        if let Some(e) = bad {
            return Err(e);
        }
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
            return Err(ReplayError::Message {
                path: path.to_path_buf(),
                topic: "/gateway/calls".into(),
                why: format!("frames_before goes back from {} to {}", w[0].0, w[1].0),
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
    pub fn steps(&self) -> impl Iterator<Item = Step> + '_ {
        let mut calls = self.calls.iter().peekable();
        let n = self.frames.len() as u64;
        (0..=n).flat_map(move |i| {
            let mut out = Vec::new();
            while let Some(&&(before, at, call)) = calls.peek() {
                if before != i {
                    break;
                }
                out.push(Step::Call { at, call });
                calls.next();
            }
            if let Some(f) = self.frames.get(i as usize) {
                out.push(Step::Frame(*f));
            }
            out
        })
    }

    /// The frames the gateway sent.
    pub fn sent(&self) -> impl Iterator<Item = &LoggedFrame> {
        self.frames.iter().filter(|f| f.dir == Direction::Tx)
    }

    /// A `run` metadata value.
    pub fn run_key(&self, key: &str) -> Option<&str> {
        self.run.get(key).map(String::as_str)
    }
}
