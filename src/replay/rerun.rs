//! A fresh gateway driven through a recording's steps, with the exact call sequence of the
//! shell that made the run.

use std::path::PathBuf;

use canbus::Routes;
use canopen::{Frame, Instant};
use hilgate_config::{Config, ControllerKind};
use runlog::{Call, Direction, TraceItem, TracedFrame};

use super::ReplayError;
use super::source::Recording;
use crate::gateway::GatewayEvent;
use crate::gateway::{Gateway, GatewayStats, Outcome, Pacing, Phase};
use crate::harness::lockstep::{Ignore, Observer};
use crate::run::{ControlLaw, RunPlan, RunSink, Target};

/// What to change before replaying.
#[derive(Debug, Clone, Default)]
pub struct RerunOptions {
    /// Replaces the recorded configuration (e.g. other gains).
    pub config: Option<Config>,
    /// Replaces the controller kind.
    pub controller: Option<ControllerKind>,
    /// Write the replayed gateway's frames, calls, cycles and controller state here (MCAP).
    pub out: Option<PathBuf>,
}

/// A replayed run.
#[derive(Debug)]
pub struct Rerun {
    /// The configuration the replayed gateway ran.
    pub config: Config,
    /// The configuration or the controller differ from the recording's.
    pub changed: bool,
    pub pacing: Pacing,
    /// Every frame the replayed gateway sent, stamped with the recorded time of the drain
    /// that took it (the `now` of the call before, in lockstep).
    pub sent: Vec<TracedFrame>,
    /// Recorded steps fed to the gateway (received frames and calls).
    pub inputs: u64,
    /// The replayed gateway finished before the recorded inputs ran out.
    pub done_early: bool,
    pub outcome: Option<Outcome>,
    pub stats: GatewayStats,
    /// The `--out` log, if written.
    pub log: Option<runlog::RunStats>,
    /// The slider offsets the replayed vision calibration found (mm), if it ran.
    pub vision_calibration_mm: Option<[f64; 3]>,
}

/// The recording's configuration, with `options` applied.
fn configuration(rec: &Recording, options: &RerunOptions) -> Result<Config, ReplayError> {
    let mut config = match &options.config {
        Some(c) => c.clone(),
        None => hilgate_config::from_toml_str(&rec.config_toml, "the run log's `config`")
            .map_err(|e| ReplayError::Config(e.to_string()))?,
    };
    if let Some(kind) = options.controller {
        config.controller.kind = kind;
    }
    Ok(config)
}

fn metadata_error(rec: &Recording, what: String) -> ReplayError {
    ReplayError::Metadata {
        path: rec.path.clone(),
        what,
    }
}

/// The plan the recorded run was made with, as far as the gateway is concerned.
pub(crate) fn plan(rec: &Recording, config: Config) -> Result<RunPlan, ReplayError> {
    let pacing = match (rec.run_key("pacing"), rec.run_key("time_base")) {
        (Some("lockstep"), _) | (None, Some("sync")) => Pacing::Lockstep,
        (Some("realtime"), _) => Pacing::RealTime,
        (p, _) => {
            return Err(metadata_error(
                rec,
                format!("pacing {p:?}: expected `lockstep` or `realtime`"),
            ));
        }
    };
    let duration_s = rec
        .run_key("duration_s")
        .map(|d| {
            d.parse::<f64>()
                .ok()
                .filter(|d| d.is_finite() && *d > 0.0)
                .ok_or_else(|| metadata_error(rec, format!("duration_s `{d}`")))
        })
        .transpose()?;
    let steady_after_s = match rec.run_key("steady_after_s") {
        Some(v) => v
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| metadata_error(rec, format!("steady_after_s `{v}`")))?,
        None => 2.0,
    };
    Ok(RunPlan {
        config,
        // Where the run's drives were (the summary says it); the replay itself opens no bus.
        target: match rec.run_key("target").and_then(|t| t.strip_prefix("bus:")) {
            Some(iface) => Target::Bus(iface.to_string()),
            None => Target::InProcess,
        },
        pacing,
        duration_s,
        steady_after_s,
        folder: PathBuf::new(),
        mcap: false,
        quiet: true,
        trajectory_name: rec.run_key("trajectory").unwrap_or("").to_string(),
        require_rt: false,
    })
}

/// The `--out` log of the replay.
fn out_log(
    rec: &Recording,
    plan: &RunPlan,
    gw: &Gateway<ControlLaw>,
    path: &std::path::Path,
) -> Result<(RunSink, runlog::RunLogger), ReplayError> {
    let c = &plan.config;
    let mut extra = rec.run.clone();
    for k in [
        "controller",
        "seed",
        "git_describe",
        "hilgate_version",
        "runlog_version",
        "time_base",
        "started_unix_ms",
    ] {
        extra.remove(k);
    }
    extra.insert("replay_of".into(), rec.path.display().to_string());
    let meta = runlog::RunMetadata {
        config_toml: toml::to_string(c).unwrap_or_default(),
        controller: c.controller.kind.name().to_string(),
        seed: Some(c.simulation.seed),
        git_describe: option_env!("HILGATE_GIT_DESCRIBE").map(str::to_string),
        hilgate_version: env!("CARGO_PKG_VERSION").to_string(),
        time_base: match rec.run_key("time_base") {
            Some("sync") => runlog::TimeBase::Sync,
            _ => runlog::TimeBase::Monotonic,
        },
        extra,
    };
    let (producer, logger) = runlog::RunLogger::create(path, &meta)
        .map_err(|e| ReplayError::Out(format!("--out: {e}")))?;
    let summary = crate::run::summary_builder(plan, gw.law());
    let sink = RunSink::new(Some(producer), summary, true).wait_when_full();
    Ok((sink, logger))
}

/// Replays `rec` on a fresh gateway: every recorded input in order, the transmissions
/// drained where the recorded shell drained them.
pub fn rerun(rec: &Recording, options: &RerunOptions) -> Result<Rerun, ReplayError> {
    rerun_observed(rec, options, |_, _| Ignore).map(|(r, _)| r)
}

/// [`rerun`], with an observer made from the replayed run's plan and gateway: it gets every
/// event of the replayed gateway, with the true pose the recording logged at that cycle's
/// SYNC (`/pose/actual`), as the run's own observers got it.
pub fn rerun_observed<O: Observer>(
    rec: &Recording,
    options: &RerunOptions,
    make: impl FnOnce(&RunPlan, &Gateway<ControlLaw>) -> O,
) -> Result<(Rerun, O), ReplayError> {
    let config = configuration(rec, options)?;
    let changed = options.config.is_some()
        || options
            .controller
            .is_some_and(|k| Some(k.name()) != rec.run_key("controller"));
    let plan = plan(rec, config)?;
    let mut gw = crate::run::gateway(&plan).map_err(|e| ReplayError::Setup(e.to_string()))?;
    let mut out = match &options.out {
        Some(path) => Some(out_log(rec, &plan, &gw, path)?),
        None => None,
    };
    let mut obs = make(&plan, &gw);
    // The buses the replayed gateway's frames go on, as the shells routed them.
    let routes = hil_sim::sim::bus_routes(&plan.config).unwrap_or_else(|_| Routes::single());
    let mut hub = Events {
        rec,
        obs: &mut obs,
        routes: &routes,
    };
    let mut sent = Vec::new();
    let recorded_tx: Vec<TracedFrame> = rec.sent().copied().collect();
    let mut inputs = 0u64;
    let mut last = Instant::ZERO;
    let mut done_early = false;
    let mut steps = rec.steps().peekable();
    while let Some(step) = steps.next() {
        let sink = out.as_mut().map(|(s, _)| s);
        match step {
            TraceItem::Frame(f) if f.dir == Direction::Rx => {
                inputs += 1;
                if let Some(s) = sink {
                    s.frame_on(f.at, Direction::Rx, f.bus, &f.frame);
                }
                gw.handle_frame(f.at, &f.frame);
                last = f.at;
            }
            TraceItem::Frame(f) => {
                drain(&mut gw, f.at, &mut sent, &recorded_tx, sink, &mut hub);
                last = f.at;
            }
            TraceItem::Call { at, call } => {
                inputs += 1;
                if let Some(s) = sink {
                    s.call(at, call);
                }
                match call {
                    Call::Timeout => gw.handle_timeout(at),
                    Call::Stop => gw.request_stop(at),
                    Call::Bus(b) => {
                        let (iface, bus, ev) = crate::harness::realtime::bus_event_of(at, &b);
                        gw.handle_bus_event(at, iface, bus, &ev);
                    }
                }
                last = at;
            }
        }
        let sink = out.as_mut().map(|(s, _)| s);
        drain_events(&mut gw, sink, &mut hub);
        if gw.phase() == Phase::Done {
            // As the shells do: nothing more goes to a finished gateway. What it sent last
            // is taken at the next recorded drain (or now, if the log has none left).
            let at = steps
                .find_map(|s| match s {
                    TraceItem::Frame(f) if f.dir == Direction::Tx => Some(f.at),
                    _ => None,
                })
                .unwrap_or(last);
            let sink = out.as_mut().map(|(s, _)| s);
            drain(&mut gw, at, &mut sent, &recorded_tx, sink, &mut hub);
            done_early = inputs < recorded_inputs(rec);
            break;
        }
    }
    let sink = out.as_mut().map(|(s, _)| s);
    drain(&mut gw, last, &mut sent, &recorded_tx, sink, &mut hub);
    let log = match out {
        Some((mut sink, logger)) => {
            drop(sink.take_log());
            Some(
                logger
                    .finish()
                    .map_err(|e| ReplayError::Out(format!("--out: {e}")))?,
            )
        }
        None => None,
    };
    let rerun = Rerun {
        config: plan.config,
        changed,
        pacing: plan.pacing,
        sent,
        inputs,
        done_early,
        outcome: gw.outcome().cloned(),
        stats: gw.stats(),
        log,
        vision_calibration_mm: gw
            .law()
            .calibration()
            .offsets_m()
            .map(|o| o.map(|x| x * 1e3)),
    };
    Ok((rerun, obs))
}

/// The replayed gateway's events, to the caller's observer with the recorded truth.
struct Events<'a, O> {
    rec: &'a Recording,
    obs: &'a mut O,
    routes: &'a Routes,
}

impl<O: Observer> Events<'_, O> {
    fn truth(&self, ev: &GatewayEvent) -> Option<[f64; 3]> {
        match ev {
            GatewayEvent::Cycle(c) => self.rec.truth_at(c.sync_at.as_micros()),
            _ => None,
        }
    }
}

/// Received frames plus calls in the recording.
pub fn recorded_inputs(rec: &Recording) -> u64 {
    let rx = rec.frames.iter().filter(|f| f.dir == Direction::Rx).count();
    (rx + rec.calls.len()) as u64
}

fn drain<O: Observer>(
    gw: &mut Gateway<ControlLaw>,
    at: Instant,
    sent: &mut Vec<TracedFrame>,
    recorded_tx: &[TracedFrame],
    mut sink: Option<&mut RunSink>,
    hub: &mut Events<'_, O>,
) {
    while let Some(frame) = gw.poll_transmit() {
        let bus = match hub.routes.bus_count() {
            1 => None,
            _ => hub.routes.route(&frame),
        };
        // A frame the recording says the bus refused is what it was: not on the wire (the
        // replayed gateway sent the same frame at the same place; only the bus differs).
        let mut f = tx(at, frame, bus);
        f.not_sent = recorded_tx
            .get(sent.len())
            .filter(|r| r.frame == frame)
            .and_then(|r| r.not_sent);
        if let Some(s) = sink.as_deref_mut() {
            s.traced_frame(&f);
        }
        sent.push(f);
    }
    drain_events(gw, sink, hub);
}

fn drain_events<O: Observer>(
    gw: &mut Gateway<ControlLaw>,
    mut sink: Option<&mut RunSink>,
    hub: &mut Events<'_, O>,
) {
    while let Some(ev) = gw.poll_event() {
        let truth = hub.truth(&ev);
        if let Some(s) = sink.as_deref_mut() {
            s.event(&ev, truth);
        }
        hub.obs.event(&ev, truth);
    }
}

fn tx(at: Instant, frame: Frame, bus: Option<u8>) -> TracedFrame {
    TracedFrame {
        at,
        dir: Direction::Tx,
        frame,
        bus,
        not_sent: None,
    }
}
