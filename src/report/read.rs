//! A run log (`run.mcap`, docs/mcap.md) as time series: the chain states, the three poses,
//! and what the metadata says about the run.
//!
//! One pass over the file, one record at a time, through the types that wrote it
//! ([`runlog::RecordReader`]); CAN frames, cycle timing, events and calls are skipped without
//! decoding their JSON.

use std::path::{Path, PathBuf};

use runlog::{ChainRecord, PoseRecord, PoseSource, ReadError, Record, RecordKind, RecordReader};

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

/// Raw samples with `t_us` still absolute.
#[derive(Default)]
struct Raw {
    chains: [(Vec<u64>, ChainSeries); 4],
    poses: [(Vec<u64>, PoseSeries); 3],
}

impl Raw {
    fn chain(&mut self, m: &ChainRecord) {
        // The writer puts only chains 1..=4 on a topic.
        let Some((ts, c)) = self.chains.get_mut(usize::from(m.chain).wrapping_sub(1)) else {
            return;
        };
        ts.push(m.t_us);
        c.theta_d_rad.push(m.theta_d_rad);
        c.theta_rad.push(m.theta_rad);
        c.u.push(m.u);
        c.s.push(m.s);
        c.dhat.push(m.dhat);
        c.force_n.push(m.force_n);
        c.following_error_rad.push(m.following_error_rad);
    }

    fn pose(&mut self, m: &PoseRecord) {
        let i = match m.which {
            PoseSource::Desired => 0,
            PoseSource::Actual => 1,
            PoseSource::Measured => 2,
        };
        let (ts, p) = &mut self.poses[i];
        ts.push(m.t_us);
        p.y_mm.push(m.y_mm);
        p.z_mm.push(m.z_mm);
        p.beta_deg.push(m.beta_deg);
    }
}

/// A run log that cannot be read, as the report says it.
fn read_error(path: &Path, e: ReadError) -> ReportError {
    match e {
        ReadError::Open { source, .. } | ReadError::Io { source, .. } => ReportError::Read {
            path: path.to_path_buf(),
            source,
        },
        ReadError::NotMcap { why, .. } => ReportError::Mcap {
            path: path.to_path_buf(),
            why: why.to_string(),
        },
        e => ReportError::Decode(e),
    }
}

/// Reads the series of `path`. A missing, unreadable, truncated or non-MCAP file, a
/// message that does not decode, and a log with no chain state are errors.
pub fn read_run(path: &Path) -> Result<RunData, ReportError> {
    let mut raw = Raw::default();
    let mut reader = RecordReader::open(path)
        .map_err(|e| read_error(path, e))?
        .only(&[RecordKind::Chain, RecordKind::Pose]);
    while let Some(m) = reader.next_record().map_err(|e| read_error(path, e))? {
        match &m.record {
            Record::Chain(c) => raw.chain(c),
            Record::Pose(p) => raw.pose(p),
            _ => {}
        }
    }
    let contents = reader.finish();
    if let Some(t) = contents.truncated {
        return Err(ReportError::Mcap {
            path: path.to_path_buf(),
            why: format!("readable up to byte {}: {}", t.valid_up_to, t.reason),
        });
    }
    let run_meta = contents.metadata(runlog::META_RUN);
    let meta = |key: &str| run_meta.and_then(|m| m.get(key)).cloned();
    let config = contents
        .metadata(runlog::META_CONFIG)
        .and_then(|m| m.get("toml"))
        .cloned();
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
        controller: meta("controller").unwrap_or_else(|| "run".to_string()),
        trajectory: meta("trajectory"),
        seed: meta("seed"),
        pitch_mm,
        t0_us,
        chains,
        desired,
        actual,
        measured,
    })
}
