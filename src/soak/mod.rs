//! `hilgate soak`: short lockstep runs against the in-process hil-sim, each with one fault
//! drawn from the soak's seed, until the wall-time budget is spent; after each run the checks
//! of [`check`] (drives safe, the MCAP accounts for the fault, the outcome is the fault's),
//! a caught panic reported as a failure naming the seed and the run, and the process's
//! resident memory sampled ([`memory`]). docs/soak.md.
//!
//! Why short runs and wall time: most faults end a run (the gateway stops the drives), so
//! one fault a run, each from a fresh gateway and simulator, is what a long run cannot give;
//! the memory of the process across hundreds of runs is what shows a leak. The budget is wall
//! time because a soak is about the process over time (memory, no panic, every run's log
//! finished), and is given as the time one is ready to wait; everything inside a run is in
//! simulated time (lockstep), so the sequence of faults and every outcome depend on the seed
//! alone: only how many runs fit in the budget depends on the machine (`max_runs` fixes it).

pub mod check;
pub mod exec;
pub mod fault;
pub mod memory;

use std::collections::BTreeMap;
use std::path::PathBuf;

use hilgate_config::Config;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

pub use fault::SoakFaultKind;

use crate::gateway::Pacing;
use crate::run::{RunPlan, Target};

/// A soak request.
#[derive(Debug, Clone)]
pub struct SoakPlan {
    /// The configuration every run starts from (its seed is replaced per run).
    pub config: Config,
    /// Wall-time budget: no run starts after it is spent.
    pub duration: std::time::Duration,
    pub seed: u64,
    /// The soak's folder: a run's folder is kept there when the run fails.
    pub folder: PathBuf,
    /// Stop after this many runs even if time is left.
    pub max_runs: Option<u64>,
    /// The kinds drawn from, each round a shuffle of them all.
    pub kinds: Vec<SoakFaultKind>,
    /// Motion per run (s), after the vision calibration's hold.
    pub motion_s: f64,
    /// Keep every run's folder, not only the failed ones'.
    pub keep_runs: bool,
}

/// Why a soak could not start.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    #[error("{0}")]
    Setup(#[from] crate::run::RunError),
    #[error("soak folder {path}: {source}")]
    Folder {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the soak has no fault kind to draw from")]
    NoKinds,
}

/// One run of the soak.
#[derive(Debug, Clone, Serialize)]
pub struct RunRecord {
    /// 1-based.
    pub run: u64,
    /// The run's `simulation.seed`.
    pub seed: u64,
    pub kind: SoakFaultKind,
    pub fault: String,
    pub at_sync: u64,
    pub outcome: String,
    pub fault_text: Option<String>,
    /// SYNC periods from the gateway's SYNC the fault starts after to its first reaction
    /// (its safe stop, a warning, its fault): the SYNCs it sent in between; `None`: no
    /// reaction.
    pub reaction_syncs: Option<u64>,
    /// The same on the gateway's clock (ms). In lockstep a cycle whose TPDOs are missing
    /// waits for them before the next SYNC, so this can be far longer than the SYNCs times
    /// the cycle.
    pub reaction_ms: Option<f64>,
    /// Failed checks, a harness error or a panic; empty: the run passed.
    pub failures: Vec<String>,
    /// Where the run's folder is (kept when it failed).
    pub folder: Option<String>,
}

/// One line of the report: a fault kind.
#[derive(Debug, Clone, Serialize)]
pub struct KindLine {
    pub kind: SoakFaultKind,
    pub runs: u64,
    pub failed: u64,
    pub faulted: u64,
    pub completed: u64,
    /// Reaction in SYNC periods: min, median, max over the runs that reacted.
    pub reaction_min: Option<u64>,
    pub reaction_median: Option<u64>,
    pub reaction_max: Option<u64>,
    /// The median reaction on the gateway's clock (ms).
    pub reaction_median_ms: Option<f64>,
}

/// The soak's report: `--json` prints it, the table renders it.
#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub seed: u64,
    pub duration_s: f64,
    pub wall_s: f64,
    pub runs: u64,
    pub failed_runs: u64,
    /// Simulated time of all runs (s): the gateway's SYNCs times the cycle.
    pub simulated_s: f64,
    pub kinds: Vec<KindLine>,
    pub memory: Option<memory::MemoryReport>,
    pub memory_samples: Vec<memory::Sample>,
    pub folder: String,
    pub run_list: Vec<RunRecord>,
}

impl SoakReport {
    pub fn passed(&self) -> bool {
        self.failed_runs == 0
    }
}

/// The SYNC window faults are drawn in: from 0.1 s into the motion to 0.1 s before its end
/// (the motion starts after the vision calibration's hold, `lead_s`).
fn window(config: &Config, lead_s: f64, motion_s: f64) -> fault::Window {
    let cycle_s = config.canopen.cycle().as_secs_f64();
    let first = ((lead_s + 0.1) / cycle_s).ceil() as u64;
    let last = ((lead_s + motion_s - 0.1) / cycle_s).floor() as u64;
    fault::Window {
        first_sync: first.max(1),
        last_sync: last.max(first.max(1)),
    }
}

/// The text of a caught panic's payload.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic with no message".to_string())
}

/// Runs `body`; a panic in it is caught and returned as a failure naming the soak's seed and
/// the run, not unwound through the soak.
pub fn guarded<T>(seed: u64, run: u64, body: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)).map_err(|p| {
        format!(
            "panic in run {run} of the soak with seed {seed}: {}",
            panic_text(&*p)
        )
    })
}

/// Runs the soak.
pub fn execute(plan: &SoakPlan) -> Result<SoakReport, SoakError> {
    if plan.kinds.is_empty() {
        return Err(SoakError::NoKinds);
    }
    std::fs::create_dir_all(&plan.folder).map_err(|source| SoakError::Folder {
        path: plan.folder.clone(),
        source,
    })?;
    let base = |seed: u64, folder: PathBuf| RunPlan {
        config: {
            let mut c = plan.config.clone();
            c.simulation.seed = seed;
            c
        },
        target: Target::InProcess,
        pacing: Pacing::Lockstep,
        duration_s: Some(plan.motion_s),
        steady_after_s: 0.0,
        folder,
        mcap: true,
        quiet: true,
        trajectory_name: plan.config.trajectory.kind.name().to_string(),
        require_rt: false,
    };
    // The configuration and trajectory checked once, before any run (a bad one is bad input).
    let probe = crate::run::gateway(&base(plan.config.simulation.seed, plan.folder.clone()))?;
    let window = window(&plan.config, probe.law().lead_s(), plan.motion_s);
    drop(probe);
    let cycle_s = plan.config.canopen.cycle().as_secs_f64();
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed);
    let mut round: Vec<SoakFaultKind> = Vec::new();
    let started = std::time::Instant::now();
    let mut runs = Vec::new();
    let mut samples = Vec::new();
    let mut syncs_total = 0u64;
    while started.elapsed() < plan.duration && plan.max_runs.is_none_or(|m| (runs.len() as u64) < m)
    {
        let n = runs.len() as u64 + 1;
        if round.is_empty() {
            round = plan.kinds.clone();
            // Fisher-Yates, drawn from the soak's generator; popped from the back.
            for i in (1..round.len()).rev() {
                round.swap(i, rng.random_range(0..=i));
            }
        }
        let kind = round.pop().unwrap_or(plan.kinds[0]);
        let run_seed: u64 = rng.random();
        let bus_seed: u64 = rng.random();
        let drawn = fault::draw(kind, &plan.config, window, &mut rng);
        let folder = plan.folder.join(format!("run-{n:05}-{kind}"));
        let run_plan = base(run_seed, folder.clone());
        tracing::debug!(run = n, seed = run_seed, fault = %drawn.describe(), "soak run");
        let result = guarded(plan.seed, n, || {
            let executed = exec::execute(&run_plan, &drawn, bus_seed)?;
            let failures = check::check(&drawn, &executed, &folder);
            Ok::<_, exec::ExecError>((executed, failures))
        });
        let mut rec = RunRecord {
            run: n,
            seed: run_seed,
            kind,
            fault: drawn.describe(),
            at_sync: drawn.at_sync,
            outcome: "none".into(),
            fault_text: None,
            reaction_syncs: None,
            reaction_ms: None,
            failures: Vec::new(),
            folder: None,
        };
        match result {
            Err(panic) => rec.failures.push(panic),
            Ok(Err(e)) => rec.failures.push(format!("the run did not finish: {e}")),
            Ok(Ok((executed, failures))) => {
                syncs_total += executed.syncs;
                rec.outcome = executed.summary.outcome.clone();
                rec.fault_text = executed.summary.fault.clone();
                if let (Some(i), Some((at, syncs))) = (executed.injected_at, executed.reacted_at) {
                    rec.reaction_syncs = Some(syncs.saturating_sub(drawn.at_sync));
                    rec.reaction_ms =
                        Some(at.saturating_duration_since(i).as_micros() as f64 / 1e3);
                }
                rec.failures = failures.iter().map(|f| f.to_string()).collect();
            }
        }
        if rec.failures.is_empty() && !plan.keep_runs {
            let _ = std::fs::remove_dir_all(&folder);
        } else {
            rec.folder = Some(folder.display().to_string());
        }
        for f in &rec.failures {
            tracing::error!(
                run = n,
                soak_seed = plan.seed,
                run_seed,
                fault = %rec.fault,
                folder = %folder.display(),
                "soak run {n} failed: {f}"
            );
        }
        if let Some((rss_kib, hwm_kib)) = memory::read() {
            samples.push(memory::Sample {
                runs: n,
                wall_s: started.elapsed().as_secs_f64(),
                rss_kib,
                hwm_kib,
            });
        }
        runs.push(rec);
    }
    Ok(SoakReport {
        seed: plan.seed,
        duration_s: plan.duration.as_secs_f64(),
        wall_s: started.elapsed().as_secs_f64(),
        runs: runs.len() as u64,
        failed_runs: runs.iter().filter(|r| !r.failures.is_empty()).count() as u64,
        simulated_s: syncs_total as f64 * cycle_s,
        kinds: kind_lines(&runs),
        memory: memory::report(&samples),
        memory_samples: samples,
        folder: plan.folder.display().to_string(),
        run_list: runs,
    })
}

fn kind_lines(runs: &[RunRecord]) -> Vec<KindLine> {
    let mut by: BTreeMap<SoakFaultKind, Vec<&RunRecord>> = BTreeMap::new();
    for r in runs {
        by.entry(r.kind).or_default().push(r);
    }
    by.into_iter()
        .map(|(kind, rs)| {
            let mut reactions: Vec<u64> = rs.iter().filter_map(|r| r.reaction_syncs).collect();
            reactions.sort_unstable();
            let mut ms: Vec<f64> = rs.iter().filter_map(|r| r.reaction_ms).collect();
            ms.sort_by(f64::total_cmp);
            KindLine {
                kind,
                runs: rs.len() as u64,
                failed: rs.iter().filter(|r| !r.failures.is_empty()).count() as u64,
                faulted: rs.iter().filter(|r| r.outcome == "faulted").count() as u64,
                completed: rs.iter().filter(|r| r.outcome == "completed").count() as u64,
                reaction_min: reactions.first().copied(),
                reaction_median: reactions.get(reactions.len() / 2).copied(),
                reaction_max: reactions.last().copied(),
                reaction_median_ms: ms.get(ms.len() / 2).copied(),
            }
        })
        .collect()
}

/// The report as a table and totals.
pub fn render(r: &SoakReport) -> String {
    let opt = |v: Option<u64>| v.map(|x| x.to_string()).unwrap_or_else(|| "-".into());
    let mut out = format!(
        "hilgate soak: seed {}, {} run(s) in {:.1} s of wall time ({:.1} s simulated), {} failed\n",
        r.seed, r.runs, r.wall_s, r.simulated_s, r.failed_runs
    );
    out += "fault kind       runs  failed  faulted  completed  reaction: SYNC periods min / median / max, median ms\n";
    for k in &r.kinds {
        out += &format!(
            "{:<16} {:>4}  {:>6}  {:>7}  {:>9}  {} / {} / {}, {} ms\n",
            k.kind.name(),
            k.runs,
            k.failed,
            k.faulted,
            k.completed,
            opt(k.reaction_min),
            opt(k.reaction_median),
            opt(k.reaction_max),
            k.reaction_median_ms
                .map(|x| format!("{x:.1}"))
                .unwrap_or_else(|| "-".into())
        );
    }
    let total = |f: fn(&KindLine) -> u64| r.kinds.iter().map(f).sum::<u64>();
    out += &format!(
        "{:<16} {:>4}  {:>6}  {:>7}  {:>9}\n",
        "total",
        total(|k| k.runs),
        total(|k| k.failed),
        total(|k| k.faulted),
        total(|k| k.completed)
    );
    match &r.memory {
        Some(m) => {
            let slope =
                |v: Option<f64>| v.map(|x| format!("{x:+.1}")).unwrap_or_else(|| "-".into());
            out += &format!(
                "memory (VmRSS, KiB): first {}, last {}, min {}, max {}; VmHWM {}; slope {} KiB \
                 per 100 runs, {} KiB per hour; floor drift {} KiB per 100 runs\n",
                m.first_rss_kib,
                m.last_rss_kib,
                m.min_rss_kib,
                m.max_rss_kib,
                m.hwm_kib,
                slope(m.slope_kib_per_100_runs),
                slope(m.slope_kib_per_hour),
                slope(m.floor_drift_kib_per_100_runs)
            );
        }
        None => out += "memory: not sampled (no /proc/self/status)\n",
    }
    for run in r.run_list.iter().filter(|x| !x.failures.is_empty()) {
        out += &format!(
            "FAILED run {} (seed {}, {}): {}{}\n",
            run.run,
            run.seed,
            run.fault,
            run.failures.join("; "),
            run.folder
                .as_ref()
                .map(|f| format!(" [{f}]"))
                .unwrap_or_default()
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_in_a_run_is_a_failure_naming_the_seed_and_the_run() {
        let r = guarded(42, 7, || -> u32 { panic!("the simulator broke") });
        assert_eq!(
            r,
            Err("panic in run 7 of the soak with seed 42: the simulator broke".to_string())
        );
        assert_eq!(guarded(42, 8, || 5), Ok(5));
        let formatted = guarded(1, 2, || -> u32 { panic!("node {}", 3) });
        assert!(formatted.unwrap_err().ends_with("node 3"));
    }

    #[test]
    fn every_kind_has_a_name_that_reads_back() {
        for k in SoakFaultKind::ALL {
            assert_eq!(SoakFaultKind::from_name(k.name()), Some(k));
        }
        assert_eq!(SoakFaultKind::from_name("nope"), None);
    }
}
