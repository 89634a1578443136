//! A run log (`run.mcap`, docs/mcap.md) as time series: the chain states, the three poses,
//! and what the metadata says about the run.
//!
//! One pass over the file, one record at a time, decoded with the mcap crate (`parse_record`,
//! `ChunkReader`), as `crates/runlog` reads; CAN frames, cycle records and events are
//! skipped without decoding their JSON.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use serde::Deserialize;

use super::ReportError;

/// One chain's state per cycle (`/chain/N`, `hilgate.ChainState`). NaN where the log has
/// `null`.
#[derive(Debug, Clone, Default)]
pub struct ChainSeries {
    /// Time from motion start (s).
    pub t_s: Vec<f64>,
    pub theta_d_rad: Vec<f64>,
    pub theta_rad: Vec<f64>,
    pub u: Vec<f64>,
    pub s: Vec<f64>,
    pub dhat: Vec<f64>,
    pub force_n: Vec<f64>,
    pub following_error_rad: Vec<f64>,
}

/// One pose topic (`/pose/desired`, `/pose/actual`, `/pose/measured`).
#[derive(Debug, Clone, Default)]
pub struct PoseSeries {
    /// Time from motion start (s).
    pub t_s: Vec<f64>,
    pub y_mm: Vec<f64>,
    pub z_mm: Vec<f64>,
    pub beta_deg: Vec<f64>,
}

/// What the figures need from one run log.
#[derive(Debug, Clone)]
pub struct RunData {
    pub path: PathBuf,
    /// The `run` metadata's `controller` (bio, smc, paper, pd), or "run" if absent.
    pub controller: String,
    /// The `run` metadata's `trajectory`, if any.
    pub trajectory: Option<String>,
    /// The `run` metadata's `seed`, if any.
    pub seed: Option<String>,
    /// Ball-screw pitch from the `config` metadata (`geometry.pitch_mm`), for slider
    /// displacements (eq. 9: theta = 2 pi z / p); `None` if the log has no readable config.
    pub pitch_mm: Option<f64>,
    /// `t_us` of the first chain or pose record: motion start (time 0 of the series).
    pub t0_us: u64,
    /// Chains 1..4 (index 0..3).
    pub chains: [ChainSeries; 4],
    pub desired: PoseSeries,
    pub actual: PoseSeries,
    pub measured: PoseSeries,
}

#[derive(Deserialize)]
struct ChainMsg {
    t_us: u64,
    theta_d_rad: Option<f64>,
    theta_rad: Option<f64>,
    u: Option<f64>,
    s: Option<f64>,
    dhat: Option<f64>,
    force_n: Option<f64>,
    following_error_rad: Option<f64>,
}

#[derive(Deserialize)]
struct PoseMsg {
    t_us: u64,
    y_mm: Option<f64>,
    z_mm: Option<f64>,
    beta_deg: Option<f64>,
}

#[derive(Debug, Clone, Copy)]
enum Topic {
    Chain(usize),
    Desired,
    Actual,
    Measured,
}

fn topic(name: &str) -> Option<Topic> {
    Some(match name {
        "/chain/1" => Topic::Chain(0),
        "/chain/2" => Topic::Chain(1),
        "/chain/3" => Topic::Chain(2),
        "/chain/4" => Topic::Chain(3),
        "/pose/desired" => Topic::Desired,
        "/pose/actual" => Topic::Actual,
        "/pose/measured" => Topic::Measured,
        _ => return None,
    })
}

/// Raw samples with `t_us` still absolute.
#[derive(Default)]
struct Raw {
    chains: [(Vec<u64>, ChainSeries); 4],
    poses: [(Vec<u64>, PoseSeries); 3],
}

impl Raw {
    fn add(&mut self, t: Topic, data: &[u8]) -> Result<(), serde_json::Error> {
        match t {
            Topic::Chain(i) => {
                let m: ChainMsg = serde_json::from_slice(data)?;
                let (ts, c) = &mut self.chains[i];
                ts.push(m.t_us);
                c.theta_d_rad.push(nan(m.theta_d_rad));
                c.theta_rad.push(nan(m.theta_rad));
                c.u.push(nan(m.u));
                c.s.push(nan(m.s));
                c.dhat.push(nan(m.dhat));
                c.force_n.push(nan(m.force_n));
                c.following_error_rad.push(nan(m.following_error_rad));
            }
            Topic::Desired | Topic::Actual | Topic::Measured => {
                let m: PoseMsg = serde_json::from_slice(data)?;
                let i = match t {
                    Topic::Desired => 0,
                    Topic::Actual => 1,
                    _ => 2,
                };
                let (ts, p) = &mut self.poses[i];
                ts.push(m.t_us);
                p.y_mm.push(nan(m.y_mm));
                p.z_mm.push(nan(m.z_mm));
                p.beta_deg.push(nan(m.beta_deg));
            }
        }
        Ok(())
    }
}

fn nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// Reads the series of `path`. A missing, unreadable, truncated or non-MCAP file, a
/// message that does not decode, and a log with no chain state are errors.
pub fn read_run(path: &Path) -> Result<RunData, ReportError> {
    let mut channels: HashMap<u16, Topic> = HashMap::new();
    let mut run_meta: HashMap<String, String> = HashMap::new();
    let mut config: Option<String> = None;
    let mut raw = Raw::default();
    for_each_record(path, |rec| {
        match rec {
            Record::Channel(c) => {
                if let Some(t) = topic(&c.topic) {
                    channels.insert(c.id, t);
                }
            }
            Record::Metadata(m) => match m.name.as_str() {
                runlog::META_RUN => run_meta.extend(m.metadata),
                runlog::META_CONFIG => config = m.metadata.get("toml").cloned(),
                _ => {}
            },
            Record::Message { header, data } => {
                if let Some(&t) = channels.get(&header.channel_id) {
                    raw.add(t, &data).map_err(|e| ReportError::Message {
                        path: path.to_path_buf(),
                        topic: topic_name(t),
                        why: e.to_string(),
                    })?;
                }
            }
            _ => {}
        }
        Ok(())
    })?;
    if raw.chains[0].0.is_empty() {
        return Err(ReportError::Empty {
            path: path.to_path_buf(),
        });
    }
    let t0_us = raw
        .chains
        .iter()
        .map(|c| &c.0)
        .chain(raw.poses.iter().map(|p| &p.0))
        .filter_map(|ts| ts.first().copied())
        .min()
        .unwrap_or(0);
    let secs = |ts: &[u64]| -> Vec<f64> {
        ts.iter()
            .map(|&t| (t as f64 - t0_us as f64) * 1e-6)
            .collect()
    };
    let chains = raw.chains.map(|(ts, mut c)| {
        c.t_s = secs(&ts);
        c
    });
    let [desired, actual, measured] = raw.poses.map(|(ts, mut p)| {
        p.t_s = secs(&ts);
        p
    });
    let pitch_mm = config
        .and_then(|t| hilgate_config::from_toml_str(&t, "run.mcap config").ok())
        .map(|c| c.geometry.pitch_mm);
    Ok(RunData {
        path: path.to_path_buf(),
        controller: run_meta
            .get("controller")
            .cloned()
            .unwrap_or_else(|| "run".to_string()),
        trajectory: run_meta.get("trajectory").cloned(),
        seed: run_meta.get("seed").cloned(),
        pitch_mm,
        t0_us,
        chains,
        desired,
        actual,
        measured,
    })
}

/// Calls `f` with every record of the data section, those inside chunks included, up to the
/// Data End record. Reads one record (a chunk: at most about 1 MiB) at a time, so a long
/// run's log is never all in memory; records the figures do not need are skipped unread.
fn for_each_record(
    path: &Path,
    mut f: impl FnMut(Record<'_>) -> Result<(), ReportError>,
) -> Result<(), ReportError> {
    let bad = |why: String| ReportError::Mcap {
        path: path.to_path_buf(),
        why,
    };
    let io = |source: std::io::Error| ReportError::Read {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut r = BufReader::with_capacity(1 << 16, file);
    let mut magic = [0u8; 8];
    if len < 8 || r.read_exact(&mut magic).is_err() || magic[..] != *mcap::MAGIC {
        return Err(bad("it does not start with the MCAP magic".into()));
    }
    let mut pos = 8u64;
    let mut body = Vec::new();
    loop {
        let mut prefix = [0u8; 9];
        if len - pos < 9 {
            return Err(bad(format!(
                "it ends at byte {len} with no Data End record"
            )));
        }
        r.read_exact(&mut prefix).map_err(io)?;
        let op = prefix[0];
        let n = u64::from_le_bytes(prefix[1..].try_into().unwrap_or([0; 8]));
        pos += 9;
        if n > len - pos {
            return Err(bad(format!(
                "it ends inside a record at byte {pos} ({} of {n} bytes present)",
                len - pos
            )));
        }
        let wanted = matches!(
            op,
            op::CHUNK | op::CHANNEL | op::METADATA | op::MESSAGE | op::DATA_END
        );
        if !wanted {
            r.seek_relative(n as i64).map_err(io)?;
            pos += n;
            continue;
        }
        if op == op::DATA_END {
            return Ok(());
        }
        body.resize(n as usize, 0);
        r.read_exact(&mut body).map_err(io)?;
        pos += n;
        match mcap::read::parse_record(op, &body).map_err(|e| bad(e.to_string()))? {
            Record::Chunk { header, data } => {
                let chunk = mcap::read::ChunkReader::new(header, &data)
                    .map_err(|e| bad(format!("chunk at byte {pos}: {e}")))?;
                for rec in chunk {
                    f(rec.map_err(|e| bad(format!("chunk at byte {pos}: {e}")))?)?;
                }
            }
            rec => f(rec)?,
        }
    }
}

fn topic_name(t: Topic) -> String {
    match t {
        Topic::Chain(i) => format!("/chain/{}", i + 1),
        Topic::Desired => "/pose/desired".into(),
        Topic::Actual => "/pose/actual".into(),
        Topic::Measured => "/pose/measured".into(),
    }
}
