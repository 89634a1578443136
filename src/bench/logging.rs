//! Does MCAP logging lengthen the real-time cycle? The same paced run, with and without
//! `run.mcap`, timed by the real-time loop itself.
//!
//! Each round runs `hilgate run --realtime` in process (the gateway on its real-time thread
//! against the in-process simulator over the in-memory bus) once without logging and once
//! with it; the order alternates between rounds so slow drift of the machine's load hits both
//! alike. The loop's own timing of every cycle ([`crate::harness::realtime::LoopTiming`]:
//! wake-up latency, compute, SYNC to the last RPDO; docs/realtime.md) is pooled per mode.
//!
//! With logging, the real-time thread pushes the same events and frame copies as without
//! (both go through wait-free queues either way); what differs is the non-real-time side
//! turning them into records, the writer thread serialising JSON and writing the file, and so
//! the load the real-time thread competes with.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use hilgate_config::Config;
use serde::Serialize;

use crate::gateway::Pacing;
use crate::run::timing::{RtCounterValues, Spread, TimingBuilder};
use crate::run::{self, RunError, RunPlan, Target};

/// What to measure.
#[derive(Debug, Clone)]
pub struct Options {
    pub config: Config,
    /// Rounds; each runs both modes once.
    pub rounds: u32,
    /// Motion per run (s).
    pub duration_s: f64,
    /// Parent folder of the runs' folders (`round-N-{off,on}`).
    pub folder: PathBuf,
}

/// One mode's pooled figures.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ModeFigures {
    pub logging: bool,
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
    /// Runs that ended in a fault (their cycles up to it are counted), with the fault.
    pub faults: Vec<String>,
}

/// Both modes and their ratios (with / without).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub rounds: u32,
    pub duration_s: f64,
    pub cycle_us: u32,
    pub without: ModeFigures,
    pub with: ModeFigures,
    /// Ratios with / without of p50 and p99: [wake latency, compute, SYNC to last RPDO];
    /// `None` where a mode measured nothing.
    pub p50_ratio: [Option<f64>; 3],
    pub p99_ratio: [Option<f64>; 3],
}

#[derive(Default)]
struct Pool {
    timing: TimingBuilder,
    figures: ModeFigures,
}

impl Pool {
    fn add(&mut self, summary: run::Summary, timing: TimingBuilder) {
        self.timing.merge(timing);
        let f = &mut self.figures;
        if let Some(t) = &summary.timing {
            f.overruns += t.overruns;
            f.skipped_syncs += t.skipped_syncs;
        }
        f.log_records += summary.log_records.unwrap_or(0);
        f.log_dropped += summary.log_dropped.unwrap_or(0);
        f.faults.extend(summary.fault);
    }

    fn finish(mut self, logging: bool) -> ModeFigures {
        let t = self.timing.summary(&RtCounterValues::default(), 0);
        self.figures.logging = logging;
        self.figures.cycles = t.cycles;
        self.figures.wake_latency = t.wake_latency_us;
        self.figures.compute = t.compute_us;
        self.figures.sync_to_last_rpdo = t.sync_to_last_rpdo_us;
        self.figures
    }
}

fn one_run(
    opts: &Options,
    logging: bool,
    name: String,
) -> Result<(run::Summary, TimingBuilder), RunError> {
    let plan = RunPlan {
        config: opts.config.clone(),
        target: Target::InProcess,
        pacing: Pacing::RealTime,
        duration_s: Some(opts.duration_s),
        steady_after_s: 0.0,
        folder: opts.folder.join(name),
        mcap: logging,
        quiet: true,
        trajectory_name: "bench".to_string(),
        require_rt: false,
    };
    // A faulted run (on a loaded machine: TPDOs late past the safety limit) still timed the
    // cycles up to its fault; it is counted and said.
    run::execute_timed(&plan, Arc::new(AtomicBool::new(false)))
}

/// Runs the rounds; `progress` hears each finished run (round, logging).
pub fn measure(opts: &Options, mut progress: impl FnMut(u32, bool)) -> Result<Report, RunError> {
    let mut off = Pool::default();
    let mut on = Pool::default();
    for round in 0..opts.rounds {
        let order = if round % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        };
        for logging in order {
            let name = format!("round-{round}-{}", if logging { "on" } else { "off" });
            let (summary, timing) = one_run(opts, logging, name)?;
            if logging { &mut on } else { &mut off }.add(summary, timing);
            progress(round, logging);
        }
    }
    let without = off.finish(false);
    let with = on.finish(true);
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
    let (w, o) = (figs(&with), figs(&without));
    Ok(Report {
        rounds: opts.rounds,
        duration_s: opts.duration_s,
        cycle_us: opts.config.canopen.cycle_us,
        p50_ratio: [0, 1, 2].map(|i| ratio(w[i].as_ref(), o[i].as_ref(), |s| s.p50)),
        p99_ratio: [0, 1, 2].map(|i| ratio(w[i].as_ref(), o[i].as_ref(), |s| s.p99)),
        without,
        with,
    })
}

/// The report as a table.
pub fn render(r: &Report) -> String {
    let mut out = format!(
        "hilgate bench logging: {} rounds x {} s of motion per mode, paced in-process run \
         (memory bus), {} us cycle\n",
        r.rounds, r.duration_s, r.cycle_us
    );
    out += &format!(
        "cycles timed: {} without logging, {} with (log records {}, dropped {})\n",
        r.without.cycles, r.with.cycles, r.with.log_records, r.with.log_dropped
    );
    for (mode, f) in [("without", &r.without), ("with", &r.with)] {
        for fault in &f.faults {
            out += &format!("note: a run {mode} logging faulted: {fault}\n");
        }
    }
    out += "figure (us)              without:    p50     p99     max | with:    p50     p99     max | ratio p50   p99\n";
    let rows = [
        (
            "wake-up latency",
            &r.without.wake_latency,
            &r.with.wake_latency,
        ),
        ("compute", &r.without.compute, &r.with.compute),
        (
            "SYNC to last RPDO",
            &r.without.sync_to_last_rpdo,
            &r.with.sync_to_last_rpdo,
        ),
    ];
    let three = |s: &Option<Spread>| {
        s.as_ref().map_or_else(
            || format!("{:>23}", "not measured"),
            |s| format!("{:>7.1} {:>7.1} {:>7.1}", s.p50, s.p99, s.max),
        )
    };
    let num = |x: Option<f64>| x.map_or_else(|| "-".to_string(), |x| format!("{x:.3}"));
    for (i, (name, a, b)) in rows.into_iter().enumerate() {
        out += &format!(
            "{name:<24} {:>16} | {:>13} | {:>9} {:>5}\n",
            three(a),
            three(b),
            num(r.p50_ratio[i]),
            num(r.p99_ratio[i])
        );
    }
    out
}
