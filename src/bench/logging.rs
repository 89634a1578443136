//! Does MCAP logging lengthen the real-time cycle? The same paced run, with and without
//! `run.mcap`, timed from the gateway's side of the bus.
//!
//! Each round runs the gateway on its real-time thread against the in-process simulator over
//! the in-memory bus (paced: SYNC every cycle), once without logging and once with it; the
//! order alternates between rounds so slow drift of the machine's load hits both alike.
//! A [`TimingBus`] under the run times every cycle (wake latency, SYNC to the last RPDO, last
//! wake-up to the last RPDO); the figures of all rounds of one mode are pooled.
//!
//! With logging, the real-time thread pushes the same events and frame copies as without
//! (both go through wait-free queues either way); what differs is the non-real-time side
//! turning them into records, the writer thread serialising JSON and writing the file, and so
//! the load the real-time thread competes with.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use canbus::{MemoryBus, MonotonicClock};
use hilgate_config::{Config, DriveMode};
use serde::Serialize;

use super::timing_bus::{CycleTiming, TimingBus};
use crate::gateway::{Outcome, Pacing};
use crate::run::summary::SummaryBuilder;
use crate::run::{self, RunError, RunPlan, RunSink, Target};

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

/// Median, 99th percentile and maximum of one figure (us).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Spread {
    pub median_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl Spread {
    fn of(mut ns: Vec<i64>) -> Spread {
        if ns.is_empty() {
            return Spread::default();
        }
        ns.sort_unstable();
        let at = |q: f64| ns[((ns.len() - 1) as f64 * q).round() as usize] as f64 * 1e-3;
        Spread {
            median_us: at(0.5),
            p99_us: at(0.99),
            max_us: at(1.0),
        }
    }
}

/// One mode's pooled figures.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ModeFigures {
    pub logging: bool,
    pub cycles: u64,
    /// Cycles past the timing buffer's capacity (not in the figures); 0 normally.
    pub untimed_cycles: u64,
    pub wake_latency: Spread,
    pub sync_to_tx: Spread,
    pub compute: Spread,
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
    /// Ratios with / without of median and p99: [wake latency, sync to tx, compute].
    pub median_ratio: [f64; 3],
    pub p99_ratio: [f64; 3],
}

struct RunTimings {
    cycles: Vec<CycleTiming>,
    /// Cycles past the timing buffer's capacity, not timed.
    untimed: u64,
    log: Option<runlog::RunStats>,
    fault: Option<String>,
}

fn one_run(opts: &Options, logging: bool, name: String) -> Result<RunTimings, RunError> {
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
    std::fs::create_dir_all(&plan.folder).map_err(|source| RunError::Folder {
        path: plan.folder.clone(),
        source,
    })?;
    let mut gw = run::gateway(&plan)?;
    let (producer, writer) = match run::logger(&plan)? {
        Some((p, w)) => (Some(p), Some(w)),
        None => (None, None),
    };
    let cycle_s = plan.config.canopen.cycle().as_secs_f64();
    let summary = SummaryBuilder::new(cycle_s, 0.0, gw.law().steady_until_s());
    let mut sink = RunSink::new(producer, summary, true);

    let clock = MonotonicClock::new();
    let hub = MemoryBus::realtime(clock);
    let sim = run::SimThread::start(&plan.config, hub.endpoint())?;
    let rpdo_cobs: Vec<u32> = plan
        .config
        .canopen
        .drive
        .iter()
        .flat_map(|d| {
            let set = match d.mode {
                DriveMode::Csv => &plan.config.canopen.pdo.csv,
                DriveMode::Cst => &plan.config.canopen.pdo.cst,
            };
            set.rpdo
                .iter()
                .map(move |p| u32::from(hilgate_config::default_cob_id(p.number, d.node_id, false)))
        })
        .collect();
    // Start-up, approach and stop ramp come on top of the motion: room for a minute more.
    let capacity = ((opts.duration_s + 60.0) / cycle_s) as usize;
    let mut bus = TimingBus::new(hub.endpoint(), 0x080, &rpdo_cobs, capacity);

    let stop = Arc::new(AtomicBool::new(false));
    let result = run::run_rt(
        &mut gw,
        &mut bus,
        &stop,
        &mut sink,
        &mut crate::harness::lockstep::Ignore,
        &run::rt_policy(&plan),
    );
    sim.stop();
    result?;
    // A faulted run (on a loaded machine: TPDOs late past the safety limit) still timed the
    // cycles up to its fault; it is counted and said.
    let fault = match gw.outcome() {
        Some(Outcome::Faulted(f)) => Some(f.to_string()),
        _ => None,
    };
    let mut log = None;
    if let (Some(p), Some(w)) = (sink.take_log(), writer) {
        drop(p);
        log = Some(
            w.finish()
                .map_err(|e| RunError::Log(format!("run.mcap: {e}")))?,
        );
    }
    let (cycles, untimed) = bus.finish();
    Ok(RunTimings {
        cycles,
        untimed,
        log,
        fault,
    })
}

fn figures(logging: bool, runs: &[RunTimings]) -> ModeFigures {
    let all = || runs.iter().flat_map(|r| r.cycles.iter());
    ModeFigures {
        logging,
        cycles: all().count() as u64,
        untimed_cycles: runs.iter().map(|r| r.untimed).sum(),
        wake_latency: Spread::of(all().map(|c| c.wake_latency_ns).collect()),
        sync_to_tx: Spread::of(all().map(|c| c.sync_to_tx_ns).collect()),
        compute: Spread::of(all().map(|c| c.compute_ns).collect()),
        log_records: runs
            .iter()
            .filter_map(|r| r.log.as_ref())
            .map(|l| l.records)
            .sum(),
        log_dropped: runs
            .iter()
            .filter_map(|r| r.log.as_ref())
            .map(|l| l.dropped)
            .sum(),
        faults: runs.iter().filter_map(|r| r.fault.clone()).collect(),
    }
}

/// Runs the rounds; `progress` hears each finished run (round, logging).
pub fn measure(opts: &Options, mut progress: impl FnMut(u32, bool)) -> Result<Report, RunError> {
    let mut off = Vec::new();
    let mut on = Vec::new();
    for round in 0..opts.rounds {
        let order = if round % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        };
        for logging in order {
            let name = format!("round-{round}-{}", if logging { "on" } else { "off" });
            let t = one_run(opts, logging, name)?;
            if logging { &mut on } else { &mut off }.push(t);
            progress(round, logging);
        }
    }
    let without = figures(false, &off);
    let with = figures(true, &on);
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    let m = |f: &ModeFigures| {
        [
            f.wake_latency.median_us,
            f.sync_to_tx.median_us,
            f.compute.median_us,
        ]
    };
    let p = |f: &ModeFigures| [f.wake_latency.p99_us, f.sync_to_tx.p99_us, f.compute.p99_us];
    let (mw, mo, pw, po) = (m(&with), m(&without), p(&with), p(&without));
    Ok(Report {
        rounds: opts.rounds,
        duration_s: opts.duration_s,
        cycle_us: opts.config.canopen.cycle_us,
        median_ratio: [0, 1, 2].map(|i| ratio(mw[i], mo[i])),
        p99_ratio: [0, 1, 2].map(|i| ratio(pw[i], po[i])),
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
    out += "figure (us)              without: median     p99     max | with: median     p99     max | ratio median   p99\n";
    let rows = [
        ("wake latency", r.without.wake_latency, r.with.wake_latency),
        ("SYNC to last RPDO", r.without.sync_to_tx, r.with.sync_to_tx),
        ("wake-up to last RPDO", r.without.compute, r.with.compute),
    ];
    for (i, (name, a, b)) in rows.into_iter().enumerate() {
        out += &format!(
            "{name:<24} {:>16.1} {:>7.1} {:>7.1} | {:>12.1} {:>7.1} {:>7.1} | {:>12.3} {:>5.3}\n",
            a.median_us,
            a.p99_us,
            a.max_us,
            b.median_us,
            b.p99_us,
            b.max_us,
            r.median_ratio[i],
            r.p99_ratio[i]
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::Spread;

    #[test]
    fn spread_takes_median_p99_and_max_of_the_samples_in_us() {
        let s = Spread::of((1..=1000).map(|k| k * 1000).collect());
        assert_eq!(s.median_us, 501.0);
        assert_eq!(s.p99_us, 990.0);
        assert_eq!(s.max_us, 1000.0);
        assert_eq!(Spread::of(Vec::new()), Spread::default());
    }
}
