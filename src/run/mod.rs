//! `hilgate run`: the product's main job.
//!
//! With no `--bus` the gateway runs against the in-process hil-sim over the in-memory bus:
//! in lockstep (the default: simulated time, bit-for-bit reproducible) or paced in real time
//! (`--realtime`: the gateway on its real-time thread, the simulator on another). With
//! `--bus IFACE` it runs on SocketCAN against real drives or `hil-sim --bus IFACE`, paced in
//! real time, or in lockstep with `--lockstep` (the next SYNC waits for the commands).
//!
//! Every run writes a folder: `summary.json`, `summary.txt`, `config.toml` (resolved) and
//! `run.mcap` (docs/mcap.md); `hilgate run` then adds the figures (docs/plots.md), for which
//! [`comparison_plan`] gives the second run.

pub mod dry_run;
mod sink;
pub mod summary;
pub mod timing;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use canbus::{Bus, MemoryBus, MonotonicClock};
use canopen::{Duration, Instant};
use hilgate_config::Config;
use serde::Serialize;

pub use crate::control::ControlLaw;
use crate::control::CycleController;
use crate::control::calibrate::CalibrationSettings;
use crate::gateway::{Gateway, GatewayStats, Outcome, Pacing, Settings};
use crate::harness::{lockstep, realtime};
pub use sink::{NOT_SENT_CODE, RunSink, TRACE_GAP_CODE};
use summary::{ChainStats, PoseErrors, SummaryBuilder};

/// Where the drives are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// The in-process simulator over the in-memory bus.
    InProcess,
    /// A SocketCAN interface; with several `[[canopen.bus]]`, one per bus in their order,
    /// joined by `,`.
    Bus(String),
}

/// A resolved run request.
#[derive(Debug, Clone)]
pub struct RunPlan {
    pub config: Config,
    pub target: Target,
    pub pacing: Pacing,
    /// Stop (ramped) after this much motion; `None`: the trajectory's own length.
    pub duration_s: Option<f64>,
    /// Start of the steady part for the summary (s after motion start).
    pub steady_after_s: f64,
    /// The run folder.
    pub folder: PathBuf,
    /// Write `run.mcap`.
    pub mcap: bool,
    /// No progress lines on stderr.
    pub quiet: bool,
    /// The trajectory's name for the summary (circle, table1, a file).
    pub trajectory_name: String,
    /// Paced runs: refuse to run (a set-up error) when anything `[realtime]` asks is refused.
    pub require_rt: bool,
}

/// The run's summary, as `summary.json` and `--json` print it.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub controller: String,
    pub trajectory: String,
    pub cycle_us: u32,
    pub seed: u64,
    pub pacing: String,
    pub target: String,
    pub outcome: String,
    pub fault: Option<String>,
    pub motion_s: f64,
    /// The steady part: from `steady_after_s` to `steady_until_s` of motion (the start of the
    /// final move home).
    pub steady_after_s: f64,
    pub steady_until_s: f64,
    /// Where the errors below come from: the simulator's truth, or the encoders.
    pub pose_source: String,
    /// y, z in mm, beta in deg.
    pub y: summary::AxisStats,
    pub z: summary::AxisStats,
    pub beta: summary::AxisStats,
    /// The same from forward kinematics of the encoders (identical across transports).
    pub encoder: PoseErrors,
    pub chains: [ChainStats; 4],
    pub syncs: u64,
    pub missed_tpdos: u64,
    pub saturations: u64,
    /// Frames the gateway ignored: of nodes the configuration does not name, extended and
    /// remote frames (docs/canopen.md, safety reactions).
    pub foreign_frames: u64,
    /// Vision frames not used after the node's first valid one: status 0x2001 not valid, or
    /// occluded.
    pub vision_rejected: u64,
    /// Vision frames not used before the node's first valid one (it had measured nothing yet).
    pub vision_not_ready: u64,
    /// The slider offsets of chains 1-3 found by the vision calibration before the motion
    /// (mm), if it ran (docs/control.md section 10c).
    pub vision_calibration_mm: Option<[f64; 3]>,
    pub log_records: Option<u64>,
    pub log_dropped: Option<u64>,
    /// What the real-time thread asked for and was granted (paced runs; null in lockstep,
    /// which has no real-time thread).
    pub realtime: Option<crate::harness::rt::RtReport>,
    /// The same for the in-process simulator's thread (paced in-process runs only).
    pub simulator_realtime: Option<crate::harness::rt::RtReport>,
    /// Runs on several buses through the real-time loop: how far apart each SYNC went out
    /// over the buses (null on one bus and in an in-process lockstep run, in virtual time).
    pub sync_skew: Option<SyncSkewSummary>,
    /// The cycle timing the real-time loop measured (paced runs; null in lockstep, where
    /// nothing keeps time): docs/realtime.md.
    pub timing: Option<timing::TimingSummary>,
    /// Bus events and frames not sent; absent when there were none (docs/realtime.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bus: Option<BusSummary>,
    /// The live view (`--foxglove`, docs/live.md): clients and what its tap dropped; null
    /// when no live server ran.
    pub live: Option<LiveSummary>,
    /// The online identification at the end of the run, chains 1-3
    /// (`controller.identification`; absent when off). docs/control.md section 10d.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identification: Option<[IdentificationSummary; 3]>,
    pub run_folder: String,
}

/// One chain's identification at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IdentificationSummary {
    pub chain: u8,
    /// Identified rotor inertia (kg m^2).
    pub inertia_kg_m2: f64,
    /// Identified torque bias (N m).
    pub torque_bias_nm: f64,
    /// Excited samples that went into it.
    pub excited_samples: u32,
    /// The law used it by the end.
    pub in_use: bool,
}

/// `summary.json` `live`: what the live view served (docs/live.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct LiveSummary {
    /// WebSocket clients that connected during the run.
    pub clients: u64,
    /// Messages the log writer's tap could not hand on to the server (its bounded queue was
    /// full): dropped, never waited for.
    pub dropped: u64,
}

/// A live view attached to a run (`crate::live`): the tap the log writer hands every
/// message to, and what it served, read once the log is finished.
pub struct LiveAttach {
    /// Called by the writer thread (see [`runlog::Tap`]).
    pub tap: Box<dyn runlog::Tap>,
    /// The clients and drops so far.
    pub summary: Box<dyn Fn() -> LiveSummary + Send>,
}

impl std::fmt::Debug for LiveAttach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveAttach").finish_non_exhaustive()
    }
}

/// What the bus did to the run: present in the summary only when something happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct BusSummary {
    /// TX frames the bus refused (`/can/frames` `"sent": false`).
    pub tx_not_sent: u64,
    /// Bus-state events handed to the gateway (states, restarts, link changes, bus errors).
    pub bus_events: u64,
    /// Of those, plain bus errors.
    pub bus_errors: u64,
}

impl BusSummary {
    /// `None` when nothing happened (the summary then has no `bus` key).
    pub fn of(tx_not_sent: u64, stats: &GatewayStats) -> Option<BusSummary> {
        let s = BusSummary {
            tx_not_sent,
            bus_events: stats.bus_events,
            bus_errors: stats.bus_errors,
        };
        (s.tx_not_sent + s.bus_events > 0).then_some(s)
    }
}

/// Why a run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{0}")]
    Setup(String),
    #[error("run folder {path}: {source}")]
    Folder {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Transport(String),
    /// The MCAP log could not be created or finished: a failure at run time (exit 1), not
    /// bad input.
    #[error("{0}")]
    Log(String),
}

/// Builds the gateway (controller, trajectory checked against the workspace and limits).
pub fn gateway(plan: &RunPlan) -> Result<Gateway<ControlLaw>, RunError> {
    let config = &plan.config;
    let (trajectory, _report) = crate::trajectory::checked_from_config(config)
        .map_err(|e| RunError::Setup(format!("trajectory refused before any motion: {e}")))?;
    let controller =
        CycleController::from_config(config).map_err(|e| RunError::Setup(e.to_string()))?;
    let cycle_s = config.canopen.cycle().as_secs_f64();
    let calibration = CalibrationSettings::from_config(config);
    let law = ControlLaw::new(
        controller,
        trajectory,
        cycle_s,
        config.safety.max_start_offset_mm * 1e-3,
        calibration,
    );
    let mut settings = Settings::from_config(config, plan.pacing);
    if plan.target == Target::InProcess {
        settings = settings.in_process();
    }
    // The duration counts trajectory time, after the calibration hold.
    let lead_s = law.lead_s();
    settings.max_motion_cycles = plan
        .duration_s
        .map(|d| ((d + lead_s) / cycle_s).round() as u64);
    Gateway::new(config, settings, law).map_err(|e| RunError::Setup(e.to_string()))
}

pub(crate) fn logger(
    plan: &RunPlan,
    live: Option<Box<dyn runlog::Tap>>,
) -> Result<Option<(runlog::LogProducer, runlog::RunLogger)>, RunError> {
    if !plan.mcap {
        return Ok(None);
    }
    let meta = runlog::RunMetadata {
        config_toml: toml::to_string(&plan.config).unwrap_or_default(),
        controller: plan.config.controller.kind.name().to_string(),
        seed: Some(plan.config.simulation.seed),
        git_describe: option_env!("HILGATE_GIT_DESCRIBE").map(str::to_string),
        hilgate_version: env!("CARGO_PKG_VERSION").to_string(),
        time_base: match plan.pacing {
            Pacing::Lockstep if plan.target == Target::InProcess => runlog::TimeBase::Sync,
            _ => runlog::TimeBase::Monotonic,
        },
        extra: [
            (
                "pacing".to_string(),
                format!("{:?}", plan.pacing).to_lowercase(),
            ),
            ("trajectory".to_string(), plan.trajectory_name.clone()),
            (
                "target".to_string(),
                match &plan.target {
                    Target::InProcess => "in-process".to_string(),
                    Target::Bus(iface) => format!("bus:{iface}"),
                },
            ),
        ]
        .into_iter()
        .chain(
            plan.duration_s
                .map(|d| ("duration_s".to_string(), d.to_string())),
        )
        .chain(std::iter::once((
            "steady_after_s".to_string(),
            plan.steady_after_s.to_string(),
        )))
        .chain(realtime_asked(plan).map(|a| ("realtime_asked".to_string(), a)))
        .collect(),
    };
    let path = plan.folder.join("run.mcap");
    let log_config = runlog::LogConfig {
        compression: match plan.config.log.compression {
            hilgate_config::LogCompression::Zstd => runlog::Compression::Zstd,
            hilgate_config::LogCompression::None => runlog::Compression::None,
        },
        ..runlog::LogConfig::default()
    };
    tracing::debug!(path = %path.display(), "run log opened");
    // The 3D scene (/tf, /scene) is derived on the writer thread, and every message goes on
    // to the live view when there is one (docs/live.md).
    let tap = crate::scene::SceneTap::new(plan.config.geometry_si(), live);
    runlog::RunLogger::create_tapped(&path, &meta, &log_config, Some(Box::new(tap)))
        .map(Some)
        .map_err(|e| RunError::Log(format!("cannot create {}: {e}", path.display())))
}

/// Paced runs: what the real-time thread will ask for, for the MCAP metadata (what was
/// granted is known only once the thread runs, after the metadata is written: it is in
/// summary.json `realtime`).
fn realtime_asked(plan: &RunPlan) -> Option<String> {
    if plan.pacing == Pacing::Lockstep && plan.target == Target::InProcess {
        return None;
    }
    serde_json::to_string(&crate::harness::rt::RtRequest::from(&plan.config.realtime)).ok()
}

/// The comparison run for the figures (Figs. 4-6, docs/plots.md): the other of bio and smc
/// (smc for biosat) on the same configuration and seed, in lockstep, quiet, into
/// `compare-<controller>/` in the run folder. `None` unless the run is in-process with bio,
/// biosat or smc and writes its log.
pub fn comparison_plan(plan: &RunPlan) -> Option<RunPlan> {
    use hilgate_config::ControllerKind;
    if plan.target != Target::InProcess || !plan.mcap {
        return None;
    }
    let other = match plan.config.controller.kind {
        ControllerKind::Bio | ControllerKind::Biosat => ControllerKind::Smc,
        ControllerKind::Smc => ControllerKind::Bio,
        ControllerKind::Paper | ControllerKind::Pd => return None,
    };
    let mut p = plan.clone();
    p.config.controller.kind = other;
    p.pacing = Pacing::Lockstep;
    p.quiet = true;
    p.folder = plan.folder.join(format!("compare-{}", other.name()));
    Some(p)
}

/// The summary's accumulator for a run of `plan` with `law`. Its times count from the start
/// of the trajectory, after the calibration hold.
pub fn summary_builder(plan: &RunPlan, law: &ControlLaw) -> SummaryBuilder {
    let cycle_s = plan.config.canopen.cycle().as_secs_f64();
    SummaryBuilder::new(
        cycle_s,
        plan.steady_after_s + law.lead_s(),
        law.steady_until_s(),
    )
}

/// Runs the plan; the summary is also written to the run folder.
pub fn execute(plan: &RunPlan, stop: Arc<AtomicBool>) -> Result<Summary, RunError> {
    execute_observed(plan, stop, &mut lockstep::Ignore)
}

/// [`execute`], with `extra` seeing every frame and gateway event too (after the run's own
/// sink; frames only in lockstep, events with the simulator's true pose in lockstep and
/// without it on the real-time paths). `hilgate campaign` averages the vision samples with it.
pub fn execute_observed(
    plan: &RunPlan,
    stop: Arc<AtomicBool>,
    extra: &mut dyn lockstep::Observer,
) -> Result<Summary, RunError> {
    execute_inner(plan, stop, extra, None, None).map(|(summary, _)| summary)
}

/// [`execute`] with a live view: `live.tap` sees every logged message, and the summary's
/// `live` is what `live.summary` reports at the end (`hilgate run --foxglove`).
pub fn execute_live(
    plan: &RunPlan,
    stop: Arc<AtomicBool>,
    live: LiveAttach,
) -> Result<(Summary, timing::TimingBuilder), RunError> {
    execute_inner(plan, stop, &mut lockstep::Ignore, None, Some(live))
}

/// [`execute`], with the real-time loop's timing of every cycle (for `hilgate bench logging`,
/// which pools them over runs; empty in lockstep).
pub fn execute_timed(
    plan: &RunPlan,
    stop: Arc<AtomicBool>,
) -> Result<(Summary, timing::TimingBuilder), RunError> {
    execute_inner(plan, stop, &mut lockstep::Ignore, None, None)
}

/// [`execute`] of an in-process plan through the real-time loop (`harness::realtime`, the
/// simulator on its own thread, whatever the pacing: in lockstep pacing the next SYNC waits
/// for the commands) with `faults` injected between the gateway and the in-memory bus
/// ([`canbus::FaultBus`]; its instants count from the start of the run): the tests of
/// bus-off, error-passive, link down and ENOBUFS, with the run's own log and summary. Plans
/// on a SocketCAN bus run without faults.
pub fn execute_faulted(
    plan: &RunPlan,
    stop: Arc<AtomicBool>,
    faults: canbus::FaultConfig,
) -> Result<Summary, RunError> {
    execute_inner(plan, stop, &mut lockstep::Ignore, Some(faults), None).map(|(summary, _)| summary)
}

fn execute_inner(
    plan: &RunPlan,
    stop: Arc<AtomicBool>,
    extra: &mut dyn lockstep::Observer,
    faults: Option<canbus::FaultConfig>,
    live: Option<LiveAttach>,
) -> Result<(Summary, timing::TimingBuilder), RunError> {
    let (live_tap, live_summary) = match live {
        Some(l) => (Some(l.tap), Some(l.summary)),
        None => (None, None),
    };
    std::fs::create_dir_all(&plan.folder).map_err(|source| RunError::Folder {
        path: plan.folder.clone(),
        source,
    })?;
    let config_text = toml::to_string(&plan.config).unwrap_or_default();
    write(&plan.folder.join("config.toml"), &config_text)?;
    let mut gw = gateway(plan)?;
    tracing::debug!(
        folder = %plan.folder.display(),
        controller = plan.config.controller.kind.name(),
        trajectory = %plan.trajectory_name,
        pacing = ?plan.pacing,
        target = ?plan.target,
        seed = plan.config.simulation.seed,
        cycle_us = plan.config.canopen.cycle().as_micros(),
        "run set up"
    );
    let (producer, writer) = match logger(plan, live_tap)? {
        Some((p, w)) => (Some(p), Some(w)),
        None => (None, None),
    };
    let mut sink = RunSink::new(producer, summary_builder(plan, gw.law()), plan.quiet);
    // This thread's diagnostics (and the simulator thread's) go to the run's /log too.
    let log_tap = writer.as_ref().map(|w| (w.sender(), sink.clock()));
    let scope = log_tap
        .clone()
        .map(|(log, clock)| crate::diag::RunLogScope::enter(log, clock));
    if plan.target == Target::InProcess && plan.pacing == Pacing::Lockstep {
        // No real-time thread here: a full log queue waits rather than loses records.
        sink = sink.wait_when_full();
    }
    let mut realtime_report = None;
    let mut simulator_report = None;
    let mut sync_skew = None;
    match (&plan.target, plan.pacing) {
        (Target::InProcess, Pacing::Lockstep) if faults.is_none() => {
            let mut sim = hil_sim::sim::Simulator::new(&plan.config, Instant::ZERO)
                .map_err(|e| RunError::Setup(format!("simulator: {e}")))?;
            let limit = Instant::ZERO + Duration::from_secs(24 * 3600);
            let mut tee = Tee {
                sink: &mut sink,
                extra,
            };
            let routes = hil_sim::sim::bus_routes(&plan.config)
                .map_err(|e| RunError::Setup(format!("canopen.bus: {e}")))?;
            let run =
                lockstep::run_on_buses(&mut gw, &mut sim, limit, &mut tee, Some(&stop), &routes);
            if let Err(e) = run {
                return Err(RunError::Transport(e.to_string()));
            }
        }
        (Target::InProcess, Pacing::RealTime)
            if plan.config.canopen.bus_count() > 1 && faults.is_none() =>
        {
            // Several buses: a hub segment per bus, each side a BusSet (docs/realtime.md).
            let routes = hil_sim::sim::bus_routes(&plan.config)
                .map_err(|e| RunError::Setup(format!("canopen.bus: {e}")))?;
            let clock = MonotonicClock::new();
            let hub = MemoryBus::realtime(clock);
            let segments = u32::MAX >> (32 - routes.bus_count());
            let side = || {
                let ep = hub.endpoint_on_segments(segments, vec![canbus::Filter::ALL], false);
                canbus::BusSet::new(ep, routes.clone(), plan.config.canopen.max_sync_skew())
                    .map_err(|e| RunError::Setup(format!("canopen.bus: {e}")))
            };
            let mut gw_bus = side()?;
            let sim = SimThread::start(&plan.config, side()?, log_tap.clone())?;
            let result = run_rt(
                &mut gw,
                &mut gw_bus,
                clock,
                &stop,
                &mut sink,
                extra,
                &rt_policy(plan),
            );
            simulator_report = sim.stop();
            sync_skew = Some(sync_skew_summary(&plan.config, gw_bus.sync_skew()));
            realtime_report = Some(result?);
        }
        // Paced, or with faults injected: the real-time loop (in lockstep pacing the next SYNC
        // still waits for the commands, as over vcan).
        (Target::InProcess, _) => {
            let clock = MonotonicClock::new();
            let hub = MemoryBus::realtime(clock);
            let mut gw_bus = hub.endpoint();
            let sim_bus = hub.endpoint();
            let sim = SimThread::start(&plan.config, sim_bus, log_tap.clone())?;
            let result = match faults {
                None => run_rt(
                    &mut gw,
                    &mut gw_bus,
                    clock,
                    &stop,
                    &mut sink,
                    extra,
                    &rt_policy(plan),
                ),
                Some(f) => run_rt(
                    &mut gw,
                    &mut canbus::FaultBus::new(gw_bus, f),
                    clock,
                    &stop,
                    &mut sink,
                    extra,
                    &rt_policy(plan),
                ),
            };
            simulator_report = sim.stop();
            realtime_report = Some(result?);
        }
        (Target::Bus(ifaces), _) if ifaces.contains(',') => {
            // Several buses: every interface on one clock, one BusSet (docs/realtime.md).
            let routes = hil_sim::sim::bus_routes(&plan.config)
                .map_err(|e| RunError::Setup(format!("canopen.bus: {e}")))?;
            let clock = MonotonicClock::new();
            let mut sockets = Vec::new();
            for iface in ifaces.split(',') {
                // As on one bus: no retry of a full TX queue (docs/realtime.md, "The TX path").
                let cfg = canbus::SocketCanConfig::new(iface)
                    .with_filters(gw.kernel_filters())
                    .with_tx_retry(canbus::TxRetry::NONE)
                    .with_clock(clock);
                sockets.push(canbus::SocketCanBus::open(cfg).map_err(|e| {
                    RunError::Setup(format!(
                        "cannot open CAN interface `{iface}`: {e} (check `ip link show {iface}`)"
                    ))
                })?);
            }
            let set = canbus::SocketCanSet::new(sockets)
                .map_err(|e| RunError::Setup(format!("canopen.bus: {e}")))?;
            let mut bus = canbus::BusSet::new(set, routes, plan.config.canopen.max_sync_skew())
                .map_err(|e| RunError::Setup(format!("--bus {ifaces}: {e}")))?;
            realtime_report = Some(run_rt(
                &mut gw,
                &mut bus,
                clock,
                &stop,
                &mut sink,
                extra,
                &rt_policy(plan),
            )?);
            sync_skew = Some(sync_skew_summary(&plan.config, bus.sync_skew()));
        }
        (Target::Bus(iface), _) => {
            // The kernel passes only what the gateway takes in (its COB-IDs, data frames) and
            // every EMCY, so the foreign-EMCY policy still sees a foreign node's.
            // The real-time thread never retries a full TX queue: the frame is logged as not
            // sent (docs/realtime.md, "The TX path").
            let cfg = canbus::SocketCanConfig::new(iface)
                .with_filters(gw.kernel_filters())
                .with_tx_retry(canbus::TxRetry::NONE);
            let mut bus = canbus::SocketCanBus::open(cfg).map_err(|e| {
                RunError::Setup(format!(
                    "cannot open CAN interface `{iface}`: {e} (check `ip link show {iface}`)"
                ))
            })?;
            let clock = bus.clock();
            let burst = tx_burst(&plan.config);
            for w in bus.tx_capacity().check(burst) {
                tracing::warn!(iface = %iface, burst, "{w}");
            }
            realtime_report = Some(run_rt(
                &mut gw,
                &mut bus,
                clock,
                &stop,
                &mut sink,
                extra,
                &rt_policy(plan),
            )?);
        }
    }
    let timing_summary = realtime_report
        .as_ref()
        .map(|(_, counters)| sink.timing.summary(counters, gw.stats().skipped_syncs));
    drop(scope);
    // What is known only now: what the real-time set-up was granted, the cycle timing.
    let mut end = std::collections::BTreeMap::new();
    if let Some((report, _)) = &realtime_report {
        end.insert(
            "realtime_granted".to_string(),
            serde_json::to_string(report).unwrap_or_default(),
        );
    }
    if let Some(r) = &simulator_report {
        end.insert(
            "simulator_realtime_granted".to_string(),
            serde_json::to_string(r).unwrap_or_default(),
        );
    }
    if let Some(t) = &timing_summary {
        end.insert(
            "timing".to_string(),
            serde_json::to_string(t).unwrap_or_default(),
        );
    }
    let summary = conclude(plan, &gw, &mut sink, writer, end, |summary| {
        summary.simulator_realtime = simulator_report;
        summary.sync_skew = sync_skew;
        summary.realtime = realtime_report.map(|(report, _)| report);
        summary.timing = timing_summary;
        summary.live = live_summary.map(|f| f());
    })?;
    Ok((summary, sink.timing))
}

/// The end of every run, once the gateway is done: the log finished with the metadata known
/// only now (`end`, the `run_end` record), the summary made (`fill` adds what the caller
/// measured) and written into the run folder as `summary.json` and `summary.txt`.
pub(crate) fn conclude(
    plan: &RunPlan,
    gw: &Gateway<ControlLaw>,
    sink: &mut RunSink,
    writer: Option<runlog::RunLogger>,
    end: std::collections::BTreeMap<String, String>,
    fill: impl FnOnce(&mut Summary),
) -> Result<Summary, RunError> {
    let mut log_stats = None;
    if let (Some(p), Some(w)) = (sink.take_log(), writer) {
        drop(p);
        log_stats = Some(
            w.finish_with(end)
                .map_err(|e| RunError::Log(format!("run.mcap: {e}")))?,
        );
    }
    let calibration = gw
        .law()
        .calibration()
        .offsets_m()
        .map(|o| o.map(|x| x * 1e3));
    let mut summary = summarize(
        plan,
        &sink.summary,
        gw.stats(),
        gw.outcome().cloned(),
        log_stats,
        calibration,
    );
    summary.bus = BusSummary::of(sink.tx_not_sent, &gw.stats());
    summary.identification = gw
        .law()
        .controller()
        .last_output()
        .identification
        .map(|ids| {
            std::array::from_fn(|i| IdentificationSummary {
                chain: i as u8 + 1,
                inertia_kg_m2: ids[i].inertia_kg_m2,
                torque_bias_nm: ids[i].bias_nm,
                excited_samples: ids[i].excited_samples,
                in_use: ids[i].in_use,
            })
        });
    fill(&mut summary);
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
    write(&plan.folder.join("summary.json"), &json)?;
    write(&plan.folder.join("summary.txt"), &render(&summary))?;
    Ok(summary)
}

/// The most frames the gateway hands the socket at once: a cycle's SYNC, one RPDO per drive
/// and its heartbeat; the start-up's NMT command and one SDO request per node (the drives and
/// the vision node) come to the same.
fn tx_burst(config: &Config) -> u32 {
    config.canopen.drive.len() as u32 + 2
}

/// hil-sim paced in real time on its own thread, on an endpoint of a real-time in-memory bus,
/// set up by `[realtime] simulator_priority` / `simulator_cpu` (what was refused is a
/// warning on stderr, as for the gateway's thread).
pub(crate) struct SimThread {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<crate::harness::rt::RtReport>,
}

/// `summary.json` `sync_skew`: how far apart the SYNCs of a multi-bus run went out
/// (first to last send call of each broadcast; docs/canopen.md, several buses).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SyncSkewSummary {
    /// SYNC broadcasts sent.
    pub syncs: u64,
    /// The widest one (us).
    pub worst_us: u64,
    /// Broadcasts wider than `limit_us` (`canopen.max_sync_skew_us`).
    pub late: u64,
    pub limit_us: u64,
}

/// The skew of a multi-bus run for the summary, and a warning on stderr when SYNC broadcasts
/// went out further apart than `canopen.max_sync_skew_us`.
fn sync_skew_summary(config: &Config, skew: canbus::SyncSkew) -> SyncSkewSummary {
    warn_sync_skew(config, skew);
    SyncSkewSummary {
        syncs: skew.syncs,
        worst_us: skew.worst.as_micros(),
        late: skew.late,
        limit_us: config.canopen.max_sync_skew().as_micros(),
    }
}

/// A warning when SYNC broadcasts of a multi-bus run went out further apart than
/// `canopen.max_sync_skew_us`.
fn warn_sync_skew(config: &Config, skew: canbus::SyncSkew) {
    if skew.late > 0 {
        tracing::warn!(
            late = skew.late,
            syncs = skew.syncs,
            limit_us = config.canopen.max_sync_skew().as_micros(),
            worst_us = skew.worst.as_micros(),
            "SYNC broadcasts went out further apart over the buses than \
             canopen.max_sync_skew_us"
        );
    }
}

impl SimThread {
    /// Builds the simulator of `config` and starts it on `bus`.
    /// `log`: the run's log and clock, for the thread's diagnostics ([`crate::diag`]).
    pub(crate) fn start(
        config: &Config,
        bus: impl Bus + Send + 'static,
        log: Option<(runlog::LogSender, crate::diag::RunClock)>,
    ) -> Result<Self, RunError> {
        let mut sim = hil_sim::sim::Simulator::new(config, bus.now())
            .map_err(|e| RunError::Setup(format!("simulator: {e}")))?;
        let request = crate::harness::rt::RtRequest::simulator(&config.realtime);
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("hil-sim".into())
            .spawn(move || {
                let _scope = log.map(|(log, clock)| crate::diag::RunLogScope::enter(log, clock));
                let report = crate::harness::rt::apply(&request);
                report.warn_refused("hil-sim");
                let _ = sim.run_realtime(bus, &flag);
                report
            })
            .map_err(|e| RunError::Setup(format!("cannot start the simulator thread: {e}")))?;
        Ok(Self { stop, thread })
    }

    /// Stops the simulator and waits for its thread; what its set-up was granted.
    pub(crate) fn stop(self) -> Option<crate::harness::rt::RtReport> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().ok()
    }
}

/// How the real-time thread is set up, and whether a refusal stops the run.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RtPolicy {
    pub(crate) request: crate::harness::rt::RtRequest,
    /// `--require-rt`: anything refused is a set-up error, before the gateway starts.
    pub(crate) require: bool,
}

pub(crate) fn rt_policy(plan: &RunPlan) -> RtPolicy {
    RtPolicy {
        request: crate::harness::rt::RtRequest::from(&plan.config.realtime),
        require: plan.require_rt,
    }
}

/// The message of a `--require-rt` refusal: every refused item and how to grant it.
fn refused_message(report: &crate::harness::rt::RtReport) -> String {
    format!(
        "--require-rt: the real-time set-up was refused, not running:\n  {}",
        report.warnings().join("\n  ")
    )
}

/// The gateway on a real-time thread over `bus`, set up by `policy` first
/// ([`crate::harness::rt::apply`]; each refusal is a warning on stderr saying how to grant it,
/// or, with `policy.require`, a set-up error before the gateway runs). Its events, and the
/// frames and calls it traces (`realtime::run_traced`, for `/can/frames` and
/// `/gateway/calls`), stream to `sink` on this thread. `clock` is the bus's clock. Returns
/// what the set-up was granted and the loop's counters.
pub(crate) fn run_rt<B: Bus + Send>(
    gw: &mut Gateway<ControlLaw>,
    bus: &mut B,
    clock: MonotonicClock,
    stop: &Arc<AtomicBool>,
    sink: &mut RunSink,
    extra: &mut dyn lockstep::Observer,
    policy: &RtPolicy,
) -> Result<(crate::harness::rt::RtReport, timing::RtCounterValues), RunError> {
    let (mut tx, mut rx) = rtrb::RingBuffer::new(1 << 14);
    // About 10 frames and calls per 2 ms cycle: 1 << 16 items is 13 s of slack.
    let (mut trace, mut trace_rx) = realtime::TraceProducer::new(1 << 16);
    let counters = realtime::RtCounters::default();
    let done = AtomicBool::new(false);
    let granted = std::sync::OnceLock::new();
    let mut result = Ok(());
    std::thread::scope(|s| {
        let rt = std::thread::Builder::new()
            .name("hilgate-rt".into())
            .stack_size(policy.request.stack_size())
            .spawn_scoped(s, || {
                let report = crate::harness::rt::apply(&policy.request);
                let refused = policy.require && !report.all_granted();
                let _ = granted.set(report);
                let r = if refused {
                    Ok(None)
                } else {
                    realtime::run_traced(gw, bus, clock, stop, &mut tx, &counters, &mut trace)
                        .map(Some)
                };
                done.store(true, Ordering::Release);
                r
            });
        let rt = match rt {
            Ok(h) => h,
            Err(e) => {
                result = Err(RunError::Setup(format!(
                    "cannot start the real-time thread: {e}"
                )));
                return;
            }
        };
        let mut warned = false;
        loop {
            let finished = done.load(Ordering::Acquire);
            if !warned && let Some(report) = granted.get() {
                warned = true;
                tracing::debug!(thread = "hilgate-rt", granted = %report.render_line(), "real-time set-up");
                if !policy.require {
                    report.warn_refused("hilgate-rt");
                }
            }
            while let Ok(item) = trace_rx.pop() {
                match item {
                    realtime::TraceItem::Frame(f) => sink.traced_frame(&f),
                    realtime::TraceItem::Call { at, call } => sink.call(at, call),
                }
            }
            while let Ok(ev) = rx.pop() {
                sink.rt_event(&ev);
                extra.event(&ev.event, None);
            }
            if finished {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        match rt.join() {
            Ok(Err(e)) => result = Err(RunError::Transport(e.to_string())),
            Ok(Ok(None)) => {
                if let Some(report) = granted.get() {
                    result = Err(RunError::Setup(refused_message(report)));
                }
            }
            _ => {}
        }
    });
    if trace.dropped() > 0 {
        sink.trace_gap(bus.now(), trace.dropped());
    }
    result?;
    let report = granted
        .into_inner()
        .ok_or_else(|| RunError::Setup("the real-time thread ended before its set-up".into()))?;
    Ok((report, timing::RtCounterValues::from(&counters)))
}

/// The run's sink first, then the caller's observer.
struct Tee<'a> {
    sink: &'a mut RunSink,
    extra: &'a mut dyn lockstep::Observer,
}

impl lockstep::Observer for Tee<'_> {
    fn frame(&mut self, at: Instant, dir: lockstep::Direction, frame: &canopen::Frame) {
        self.frame_on(at, dir, None, frame);
    }
    fn frame_on(
        &mut self,
        at: Instant,
        dir: lockstep::Direction,
        bus: Option<u8>,
        frame: &canopen::Frame,
    ) {
        self.sink.frame_on(at, dir, bus, frame);
        self.extra.frame_on(at, dir, bus, frame);
    }
    fn event(&mut self, event: &crate::gateway::GatewayEvent, truth: Option<[f64; 3]>) {
        self.sink.event(event, truth);
        self.extra.event(event, truth);
    }
    fn call(&mut self, at: Instant, call: lockstep::Call) {
        lockstep::Observer::call(self.sink, at, call);
        self.extra.call(at, call);
    }
    fn not_sent(&mut self, at: Instant, frame: &canopen::Frame, errno: Option<i32>) {
        lockstep::Observer::not_sent(self.sink, at, frame, errno);
        self.extra.not_sent(at, frame, errno);
    }
}

fn write(path: &Path, text: &str) -> Result<(), RunError> {
    std::fs::write(path, text).map_err(|source| RunError::Folder {
        path: path.to_path_buf(),
        source,
    })
}

/// The run's summary from its accumulated figures.
pub(crate) fn summarize(
    plan: &RunPlan,
    figures: &SummaryBuilder,
    stats: GatewayStats,
    outcome: Option<Outcome>,
    log: Option<runlog::RunStats>,
    vision_calibration_mm: Option<[f64; 3]>,
) -> Summary {
    let (outcome_name, fault) = match &outcome {
        Some(Outcome::Completed) => ("completed", None),
        Some(Outcome::Stopped) => ("stopped", None),
        Some(Outcome::Faulted(f)) => ("faulted", Some(f.to_string())),
        None => ("unfinished", None),
    };
    let encoder = figures.encoder_errors();
    let (source, errors) = match figures.truth_errors() {
        Some(t) => ("simulator truth", t),
        None => ("forward kinematics of the encoders", encoder),
    };
    Summary {
        controller: plan.config.controller.kind.name().to_string(),
        trajectory: plan.trajectory_name.clone(),
        cycle_us: plan.config.canopen.cycle_us,
        seed: plan.config.simulation.seed,
        pacing: format!("{:?}", plan.pacing).to_lowercase(),
        target: match &plan.target {
            Target::InProcess => "in-process hil-sim (in-memory bus)".to_string(),
            Target::Bus(i) => format!("SocketCAN {i}"),
        },
        outcome: outcome_name.to_string(),
        fault,
        motion_s: figures.motion_seconds(),
        steady_after_s: plan.steady_after_s,
        steady_until_s: figures.steady_until_s(),
        pose_source: source.to_string(),
        y: errors.y,
        z: errors.z,
        beta: errors.beta,
        encoder,
        chains: figures.chains(),
        syncs: stats.syncs,
        missed_tpdos: stats.missed_tpdos,
        saturations: stats.saturations,
        foreign_frames: stats.foreign_frames,
        vision_rejected: stats.vision_rejected,
        vision_not_ready: stats.vision_not_ready,
        vision_calibration_mm,
        log_records: log.as_ref().map(|l| l.records),
        log_dropped: log.as_ref().map(|l| l.dropped),
        realtime: None,
        simulator_realtime: None,
        sync_skew: None,
        timing: None,
        bus: None,
        live: None,
        identification: None,
        run_folder: plan.folder.display().to_string(),
    }
}

/// The human-readable summary.
pub fn render(s: &Summary) -> String {
    let mut out = String::new();
    out += &format!(
        "hilgate run: controller {}, trajectory {}, {} us cycle, {} on {}, seed {}\n",
        s.controller, s.trajectory, s.cycle_us, s.pacing, s.target, s.seed
    );
    out += &format!(
        "outcome: {}{}\n",
        s.outcome,
        s.fault
            .as_ref()
            .map(|f| format!(" ({f})"))
            .unwrap_or_default()
    );
    out += &format!(
        "motion {:.3} s, errors from {} (steady part {} s to {:.3} s):\n",
        s.motion_s, s.pose_source, s.steady_after_s, s.steady_until_s
    );
    out += "axis   unit   max |e|     rms e       steady max  steady rms\n";
    for (name, unit, a) in [("y", "mm", s.y), ("z", "mm", s.z), ("beta", "deg", s.beta)] {
        out += &format!(
            "{name:<6} {unit:<5}  {:<10.6}  {:<10.6}  {:<10.6}  {:<10.6}\n",
            a.max_abs, a.rms, a.steady_max_abs, a.steady_rms
        );
    }
    out += "chain  chattering (per s)  peak command        peak drive command\n";
    for c in &s.chains {
        let unit = if c.chain < 4 { "u" } else { "N m" };
        let dunit = if c.chain < 4 { "inc/s" } else { "per mille" };
        out += &format!(
            "{:>5}  {:>18.3}  {:>12.3} {unit:<5}  {:>12.0} {dunit}\n",
            c.chain, c.chattering_index, c.peak_command, c.peak_drive_command
        );
    }
    if let Some(c) = s.vision_calibration_mm {
        out += &format!(
            "vision calibration: slider offsets {:.4} / {:.4} / {:.4} mm (chains 1-3)\n",
            c[0], c[1], c[2]
        );
    }
    out += &format!(
        "SYNCs {}, missed TPDOs {}, saturated commands {}\n",
        s.syncs, s.missed_tpdos, s.saturations
    );
    out += &format!(
        "foreign frames ignored {}, vision frames rejected {} (before the first valid one {})\n",
        s.foreign_frames, s.vision_rejected, s.vision_not_ready
    );
    if let Some(r) = &s.realtime {
        out += &r.render_line();
        out += "\n";
    }
    if let Some(r) = &s.simulator_realtime {
        out += &format!("simulator thread: {}\n", r.render_line());
    }
    if let Some(t) = &s.timing {
        out += &timing::render(t);
    }
    if let Some(k) = &s.sync_skew {
        out += &format!(
            "SYNC skew over the buses: worst {} us, {} of {} broadcasts over the {} us limit\n",
            k.worst_us, k.late, k.syncs, k.limit_us
        );
    }
    if let Some(b) = &s.bus {
        out += &format!(
            "bus: {} frame(s) not sent, {} bus event(s) ({} bus errors)\n",
            b.tx_not_sent, b.bus_events, b.bus_errors
        );
    }
    if let Some(l) = &s.live {
        out += &format!(
            "live view: {} client(s), {} message(s) dropped\n",
            l.clients, l.dropped
        );
    }
    out += &format!("run folder: {}\n", s.run_folder);
    out
}
