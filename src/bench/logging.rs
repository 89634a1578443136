//! Does MCAP logging lengthen the real-time cycle, and does compressing it? The same paced
//! run without `run.mcap`, with zstd chunks (the default) and with uncompressed ones, timed by
//! the real-time loop itself.
//!
//! Each round runs `hilgate run --realtime` in process (the gateway on its real-time thread
//! against the in-process simulator over the in-memory bus) once in each of the three modes;
//! the order rotates between rounds so slow drift of the machine's load hits all alike. The
//! loop's own timing of every cycle ([`crate::harness::realtime::LoopTiming`]: wake-up
//! latency, compute, SYNC to the last RPDO; docs/realtime.md) is pooled per mode.
//!
//! With logging, the real-time thread pushes the same events and frame copies as without
//! (both go through wait-free queues either way); what differs is the non-real-time side
//! turning them into records, the writer thread serialising JSON, compressing and writing the
//! file, and so the load the real-time thread competes with.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use hilgate_config::{Config, LogCompression};
use serde::Serialize;

use crate::gateway::Pacing;
use crate::run::timing::{RtCounterValues, Spread, TimingBuilder};
use crate::run::{self, RunError, RunPlan, Target};

/// What to measure.
#[derive(Debug, Clone)]
pub struct Options {
    pub config: Config,
    /// Rounds; each runs every mode once.
    pub rounds: u32,
    /// Motion per run (s).
    pub duration_s: f64,
    /// Parent folder of the runs' folders (`round-N-{off,zstd,none}`).
    pub folder: PathBuf,
}

/// One mode's pooled figures.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ModeFigures {
    pub logging: bool,
    /// With logging: the chunk compression (`"zstd"`, `"none"`).
    pub compression: Option<&'static str>,
    /// Cycles the loop timed.
    pub cycles: u64,
    /// `None`: nothing measured.
    pub wake_latency: Option<Spread>,
    pub compute: Option<Spread>,
    pub sync_to_last_rpdo: Option<Spread>,
    /// Deadline overruns and skipped SYNC periods, summed over rounds.
    pub overruns: u64,
    pub skipped_syncs: u64,
    /// With logging: records written and dropped by the log queue, summed over rounds.
    pub log_records: u64,
    pub log_dropped: u64,
    /// With logging: the logs' sizes, summed over rounds (bytes).
    pub log_bytes: u64,
    /// Runs that ended in a fault (their cycles up to it are counted), with the fault.
    pub faults: Vec<String>,
}

/// The three modes and their ratios.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub rounds: u32,
    pub duration_s: f64,
    pub cycle_us: u32,
    pub without: ModeFigures,
    /// Logging with zstd chunks (the default).
    pub with: ModeFigures,
    /// Logging with uncompressed chunks.
    pub with_uncompressed: ModeFigures,
    /// Ratios with (zstd) / without of p50 and p99: [wake latency, compute, SYNC to last
    /// RPDO]; `None` where a mode measured nothing.
    pub p50_ratio: [Option<f64>; 3],
    pub p99_ratio: [Option<f64>; 3],
    /// Ratios with zstd / with uncompressed chunks, the same figures: what compression costs.
    pub zstd_p50_ratio: [Option<f64>; 3],
    pub zstd_p99_ratio: [Option<f64>; 3],
}

/// What one run of a round logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Off,
    Zstd,
    Uncompressed,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Off => "off",
            Mode::Zstd => "zstd",
            Mode::Uncompressed => "none",
        }
    }
}

#[derive(Default)]
struct Pool {
    timing: TimingBuilder,
    figures: ModeFigures,
}

impl Pool {
    fn add(&mut self, summary: run::Summary, timing: TimingBuilder, log_bytes: u64) {
        self.timing.merge(timing);
        let f = &mut self.figures;
        if let Some(t) = &summary.timing {
            f.overruns += t.overruns;
            f.skipped_syncs += t.skipped_syncs;
        }
        f.log_records += summary.log_records.unwrap_or(0);
        f.log_dropped += summary.log_dropped.unwrap_or(0);
        f.log_bytes += log_bytes;
        f.faults.extend(summary.fault);
    }

    fn finish(mut self, mode: Mode) -> ModeFigures {
        let t = self.timing.summary(&RtCounterValues::default(), 0);
        self.figures.logging = mode != Mode::Off;
        self.figures.compression = (mode != Mode::Off).then(|| mode.name());
        self.figures.cycles = t.cycles;
        self.figures.wake_latency = t.wake_latency_us;
        self.figures.compute = t.compute_us;
        self.figures.sync_to_last_rpdo = t.sync_to_last_rpdo_us;
        self.figures
    }
}

fn one_run(
    opts: &Options,
    mode: Mode,
    name: String,
) -> Result<(run::Summary, TimingBuilder, u64), RunError> {
    let mut config = opts.config.clone();
    config.log.compression = match mode {
        Mode::Uncompressed => LogCompression::None,
        Mode::Off | Mode::Zstd => LogCompression::Zstd,
    };
    let folder = opts.folder.join(name);
    let plan = RunPlan {
        config,
        target: Target::InProcess,
        pacing: Pacing::RealTime,
        duration_s: Some(opts.duration_s),
        steady_after_s: 0.0,
        folder: folder.clone(),
        mcap: mode != Mode::Off,
        quiet: true,
        trajectory_name: "bench".to_string(),
        require_rt: false,
    };
    // A faulted run (on a loaded machine: TPDOs late past the safety limit) still timed the
    // cycles up to its fault; it is counted and said.
    let (summary, timing) = run::execute_timed(&plan, Arc::new(AtomicBool::new(false)))?;
    let bytes = std::fs::metadata(folder.join("run.mcap")).map_or(0, |m| m.len());
    Ok((summary, timing, bytes))
}

/// Runs the rounds; `progress` hears each finished run (round, logging).
pub fn measure(opts: &Options, mut progress: impl FnMut(u32, bool)) -> Result<Report, RunError> {
    let mut pools: [Pool; 3] = Default::default();
    let modes = [Mode::Off, Mode::Zstd, Mode::Uncompressed];
    for round in 0..opts.rounds {
        // Rotate the order: each mode runs first, second and third alike.
        for k in 0..modes.len() {
            let i = (k + round as usize) % modes.len();
            let mode = modes[i];
            let name = format!("round-{round}-{}", mode.name());
            let (summary, timing, bytes) = one_run(opts, mode, name)?;
            pools[i].add(summary, timing, bytes);
            progress(round, mode != Mode::Off);
        }
    }
    let [off, zstd, plain] = pools;
    let without = off.finish(Mode::Off);
    let with = zstd.finish(Mode::Zstd);
    let with_uncompressed = plain.finish(Mode::Uncompressed);
    let ratio = |a: Option<&Spread>, b: Option<&Spread>, q: fn(&Spread) -> f64| match (a, b) {
        (Some(a), Some(b)) if q(b) > 0.0 => Some(q(a) / q(b)),
        _ => None,
    };
    let figs = |f: &ModeFigures| {
        [
            f.wake_latency.clone(),
            f.compute.clone(),
            f.sync_to_last_rpdo.clone(),
        ]
    };
    let (w, o, u) = (figs(&with), figs(&without), figs(&with_uncompressed));
    Ok(Report {
        rounds: opts.rounds,
        duration_s: opts.duration_s,
        cycle_us: opts.config.canopen.cycle_us,
        p50_ratio: [0, 1, 2].map(|i| ratio(w[i].as_ref(), o[i].as_ref(), |s| s.p50)),
        p99_ratio: [0, 1, 2].map(|i| ratio(w[i].as_ref(), o[i].as_ref(), |s| s.p99)),
        zstd_p50_ratio: [0, 1, 2].map(|i| ratio(w[i].as_ref(), u[i].as_ref(), |s| s.p50)),
        zstd_p99_ratio: [0, 1, 2].map(|i| ratio(w[i].as_ref(), u[i].as_ref(), |s| s.p99)),
        without,
        with,
        with_uncompressed,
    })
}

/// The report as a table.
pub fn render(r: &Report) -> String {
    let mut out = format!(
        "hilgate bench logging: {} rounds x {} s of motion per mode, paced in-process run \
         (memory bus), {} us cycle\n",
        r.rounds, r.duration_s, r.cycle_us
    );
    out += &format!("cycles timed: {} without logging\n", r.without.cycles);
    for f in [&r.with, &r.with_uncompressed] {
        out += &format!(
            "cycles timed: {} logging with {} chunks (log records {}, dropped {}, {} bytes)\n",
            f.cycles,
            f.compression.unwrap_or("-"),
            f.log_records,
            f.log_dropped,
            f.log_bytes
        );
    }
    for (mode, f) in [
        ("without logging", &r.without),
        ("with zstd logging", &r.with),
        ("with uncompressed logging", &r.with_uncompressed),
    ] {
        for fault in &f.faults {
            out += &format!("note: a run {mode} faulted: {fault}\n");
        }
    }
    out += "figure (us)          without:  p50     p99     max |  zstd:  p50     p99     max |  none:  p50     p99     max | zstd/without p50  p99 | zstd/none p50  p99\n";
    let rows = [
        (
            "wake-up latency",
            &r.without.wake_latency,
            &r.with.wake_latency,
            &r.with_uncompressed.wake_latency,
        ),
        (
            "compute",
            &r.without.compute,
            &r.with.compute,
            &r.with_uncompressed.compute,
        ),
        (
            "SYNC to last RPDO",
            &r.without.sync_to_last_rpdo,
            &r.with.sync_to_last_rpdo,
            &r.with_uncompressed.sync_to_last_rpdo,
        ),
    ];
    let three = |s: &Option<Spread>| {
        s.as_ref().map_or_else(
            || format!("{:>23}", "not measured"),
            |s| format!("{:>7.1} {:>7.1} {:>7.1}", s.p50, s.p99, s.max),
        )
    };
    let num = |x: Option<f64>| x.map_or_else(|| "-".to_string(), |x| format!("{x:.3}"));
    for (i, (name, a, b, c)) in rows.into_iter().enumerate() {
        out += &format!(
            "{name:<20} {:>16} | {:>13} | {:>13} | {:>16} {:>5} | {:>13} {:>5}\n",
            three(a),
            three(b),
            three(c),
            num(r.p50_ratio[i]),
            num(r.p99_ratio[i]),
            num(r.zstd_p50_ratio[i]),
            num(r.zstd_p99_ratio[i])
        );
    }
    out
}
