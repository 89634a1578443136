//! `hilgate run`: the main job (see `crate::run`).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Args;
use hilgate_config::{ControllerKind, TrajectoryKind};

use super::CliError;
use super::config_cmd;
use crate::gateway::Pacing;
use crate::run::{self, RunPlan, Target};

#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    /// Configuration file (default: the embedded config/default.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Controller of chains 1-3: bio (default), smc, paper, pd, biosat.
    #[arg(long)]
    controller: Option<String>,
    /// circle, table1, or a waypoint file (TOML, [[waypoint]] y_mm z_mm beta_deg dwell_s).
    #[arg(long, value_name = "circle|table1|FILE")]
    trajectory: Option<String>,
    /// Follow the trajectory at this fraction of its speed, 0 < S <= 1 (its time stretched
    /// by 1/S): a first enable on the rig at e.g. 0.1; sets `trajectory.speed_scale`.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    speed_scale: Option<f64>,
    /// Stop (ramped) after this much motion (s); default: the whole trajectory.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    duration_s: Option<f64>,
    /// Seed of the simulation (disturbance, noise, faults).
    #[arg(long)]
    seed: Option<u64>,
    /// Lockstep: the next SYNC waits for the commands (default without --bus).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Paced real time: SYNC strictly every cycle (default with --bus).
    #[arg(long)]
    realtime: bool,
    /// Parent folder of the run folder.
    #[arg(long, value_name = "DIR", default_value = "runs")]
    out: PathBuf,
    /// Name of the run folder (default: controller-trajectory-seed-time).
    #[arg(long)]
    name: Option<String>,
    /// SocketCAN interface with real drives or `hil-sim --bus IFACE`. With several
    /// `[[canopen.bus]]`: `--bus` alone opens the interfaces the configuration names, or give
    /// it once per bus, in `[[canopen.bus]]` order, to open these instead.
    #[arg(long, value_name = "IFACE", num_args = 0..=1, default_missing_value = "")]
    bus: Vec<String>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// Check the whole path (the gateway built, every pose of the trajectory through the
    /// inverse kinematics against the workspace and the limits) and move nothing: no bus is
    /// opened, no folder written.
    #[arg(long)]
    dry_run: bool,
    /// Start of the steady part of the run for the summary (s after motion starts).
    #[arg(long, default_value_t = 2.0, value_name = "S")]
    steady_after_s: f64,
    /// Do not write run.mcap (and so no figures).
    #[arg(long)]
    no_mcap: bool,
    /// Do not write the figures (SVG, docs/plots.md) or make their comparison run.
    #[arg(long)]
    no_plots: bool,
    /// Paced runs: the real-time thread's SCHED_FIFO priority, 1..=99 (0: SCHED_OTHER);
    /// overrides `[realtime] priority`.
    #[arg(long, value_name = "N")]
    rt_priority: Option<u8>,
    /// Paced runs: pin the real-time thread to this CPU; overrides `[realtime] cpu`.
    #[arg(long, value_name = "CPU")]
    rt_cpu: Option<usize>,
    /// Paced runs: no mlockall; overrides `[realtime] mlockall`.
    #[arg(long)]
    no_mlockall: bool,
    /// Paced runs: refuse to run (exit 2) when anything the real-time set-up asks is refused.
    #[arg(long)]
    require_rt: bool,
    /// Serve the run live over the Foxglove WebSocket protocol (default address
    /// 127.0.0.1:8765; docs/live.md). The cycle never waits on a client.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "")]
    foxglove: Option<String>,
}

pub(crate) fn run(args: RunArgs) -> Result<(), CliError> {
    let mut config = config_cmd::load(args.config.as_deref())?;
    if let Some(c) = &args.controller {
        config.controller.kind = c
            .parse::<ControllerKind>()
            .map_err(|e| CliError::bad_input(format!("--controller: {e}")))?;
    }
    let trajectory_name = match args.trajectory.as_deref() {
        None => format!("{:?}", config.trajectory.kind).to_lowercase(),
        Some("circle") => {
            config.trajectory.kind = TrajectoryKind::Circle;
            "circle".to_string()
        }
        Some("table1") => {
            config.trajectory.kind = TrajectoryKind::Table1;
            "table1".to_string()
        }
        Some(file) => {
            if !std::path::Path::new(file).is_file() {
                return Err(CliError::bad_input(format!(
                    "--trajectory `{file}` is neither circle, table1 nor a readable waypoint file"
                )));
            }
            config.trajectory.kind = TrajectoryKind::Waypoints;
            config.trajectory.waypoints_file = Some(file.to_string());
            file.to_string()
        }
    };
    if let Some(s) = args.speed_scale {
        if !(s.is_finite() && s > 0.0 && s <= 1.0) {
            return Err(CliError::bad_input(format!(
                "--speed-scale {s}: give a fraction 0 < S <= 1 of the planned speed (0.1: a tenth)"
            )));
        }
        config.trajectory.speed_scale = Some(s);
    }
    if let Some(p) = args.rt_priority {
        if p > 99 {
            return Err(CliError::bad_input(format!(
                "--rt-priority {p}: give 1..=99 (SCHED_FIFO) or 0 (SCHED_OTHER)"
            )));
        }
        config.realtime.priority = p;
    }
    if let Some(c) = args.rt_cpu {
        if c > hilgate_config::MAX_CPU {
            return Err(CliError::bad_input(format!(
                "--rt-cpu {c}: give a CPU index 0..={}",
                hilgate_config::MAX_CPU
            )));
        }
        config.realtime.cpu = Some(c);
    }
    if args.no_mlockall {
        config.realtime.mlockall = false;
    }
    if let Some(seed) = args.seed {
        config.simulation.seed = seed;
    }
    if let Some(d) = args.duration_s
        && !(d.is_finite() && d > 0.0)
    {
        return Err(CliError::bad_input(format!(
            "--duration-s {d}: give a positive number of seconds"
        )));
    }
    if !(args.steady_after_s.is_finite() && args.steady_after_s >= 0.0) {
        return Err(CliError::bad_input(
            "--steady-after-s: give a non-negative number of seconds",
        ));
    }
    let live_addr = match &args.foxglove {
        Some(a) => {
            if args.no_mcap {
                return Err(CliError::bad_input(
                    "--foxglove serves what the run logs: drop --no-mcap",
                ));
            }
            Some(crate::live::parse_addr(a).map_err(|e| CliError::bad_input(e.to_string()))?)
        }
        None => None,
    };
    let target = match bus_interfaces(&args.bus, &config)? {
        Some(ifaces) => Target::Bus(ifaces),
        None => Target::InProcess,
    };
    let pacing = match (args.lockstep, args.realtime, &target) {
        (true, _, _) => Pacing::Lockstep,
        (_, true, _) => Pacing::RealTime,
        (_, _, Target::InProcess) => Pacing::Lockstep,
        (_, _, Target::Bus(_)) => Pacing::RealTime,
    };
    let name = args.name.clone().unwrap_or_else(|| {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        let traj = std::path::Path::new(&trajectory_name)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        format!(
            "{}-{}-seed{}-{}",
            config.controller.kind.name(),
            traj,
            config.simulation.seed,
            t
        )
    });
    let plan = RunPlan {
        target,
        pacing,
        duration_s: args.duration_s,
        steady_after_s: args.steady_after_s,
        folder: args.out.join(name),
        mcap: !args.no_mcap,
        quiet: args.json,
        trajectory_name,
        config,
        require_rt: args.require_rt,
    };
    warn_switching_gain(&plan.config);
    if args.dry_run {
        let d = run::dry_run::dry_run(&plan).map_err(|e| CliError::bad_input(e.to_string()))?;
        if args.json {
            say!("{}", serde_json::to_string(&d).unwrap_or_default());
        } else {
            say_raw!("{}", run::dry_run::render(&d));
        }
        return Ok(());
    }
    let supervisor =
        crate::supervisor::Supervisor::start().map_err(|e| CliError::failure(e.to_string()))?;
    let stop = supervisor.stop_flag();
    // The live server binds before the run starts (on the supervisor's runtime): a port in
    // use is exit 2 with the drives untouched.
    let live = match live_addr {
        Some(addr) => Some(
            crate::live::LiveServer::start_on(supervisor.handle(), addr)
                .map_err(|e| CliError::bad_input(e.to_string()))?,
        ),
        None => None,
    };
    let result = match &live {
        Some(server) => run::execute_live(&plan, Arc::clone(&stop), server.attach()).map(|r| r.0),
        None => run::execute(&plan, Arc::clone(&stop)),
    };
    if let Some(server) = live {
        server.stop();
    }
    let summary = result.map_err(|e| match e {
        run::RunError::Setup(m) => CliError::bad_input(m),
        other => CliError::failure(other.to_string()),
    })?;
    if args.json {
        say!("{}", serde_json::to_string(&summary).unwrap_or_default());
    } else {
        say_raw!("{}", run::render(&summary));
    }
    if plan.mcap && !args.no_plots {
        figures(&plan, &stop)?;
    }
    match summary.fault {
        Some(f) => Err(CliError::failure(format!("run faulted: {f}"))),
        None => Ok(()),
    }
}

/// `h T` (the switching gain times the cycle) above which [`warn_switching_gain`] warns. The
/// loop was measured to lose stability between `h T` = 18 and 21 at cycles of 20 to 50 ms
/// (docs/control.md section 6b); `h T = 10` keeps a gain margin of about 2.
const SWITCHING_GAIN_WARN_HT: f64 = 15.0;

/// A warning when the law's switching gain is too high for the cycle: the paper's gains are
/// for 2 ms, and a long cycle with them oscillates (docs/control.md section 6b). Not for `pd`,
/// which has no switching term.
fn warn_switching_gain(config: &hilgate_config::Config) {
    if config.controller.kind == ControllerKind::Pd {
        return;
    }
    let cycle_s = config.canopen.cycle().as_micros() as f64 * 1e-6;
    let ht = config.controller.h * cycle_s;
    if ht > SWITCHING_GAIN_WARN_HT {
        tracing::warn!(
            h_per_s = config.controller.h,
            cycle_us = config.canopen.cycle_us,
            "controller.h x canopen.cycle_us is h T = {ht:.1}, above 15: near or past the \
             loop's stability edge (h T of 18 to 21, docs/control.md section 6b): set \
             controller.h to about {:.0} /s (h T = 10) for this cycle",
            10.0 / cycle_s
        );
    }
}

/// The figures of the run (docs/plots.md) into its folder; for bio or smc in-process, first
/// the comparison run with the other of the two (`run::comparison_plan`), whose log Figs. 4-6
/// draw too. A comparison run that fails only costs the comparison (a warning).
fn figures(plan: &RunPlan, stop: &Arc<AtomicBool>) -> Result<(), CliError> {
    let started = std::time::Instant::now();
    let mut compare = None;
    if let Some(cp) = run::comparison_plan(plan)
        && !stop.load(Ordering::Relaxed)
    {
        match run::execute(&cp, Arc::clone(stop)) {
            Ok(_) => compare = Some(cp.folder.join("run.mcap")),
            Err(e) => tracing::warn!(
                controller = cp.config.controller.kind.name(),
                error = %e,
                "comparison run failed, figures without it"
            ),
        }
    }
    let compare_s = started.elapsed();
    let log = plan.folder.join("run.mcap");
    let (files, took) = super::plot_cmd::write(&log, compare.as_deref(), &plan.folder)
        .map_err(|e| CliError::failure(format!("figures: {e}")))?;
    tracing::info!(
        figures = files.len(),
        folder = %plan.folder.display(),
        ms = took.as_millis() as u64,
        compare = compare
            .as_deref()
            .and_then(|c| c.parent())
            .and_then(|p| p.file_name())
            .map(|f| f.to_string_lossy().into_owned()),
        compare_ms = compare.is_some().then_some(compare_s.as_millis() as u64),
        "figures written"
    );
    Ok(())
}

/// The interfaces `--bus` asks for, joined by `,` (one per bus, in `[[canopen.bus]]` order);
/// `None` without `--bus` (the in-process simulator).
pub(crate) fn bus_interfaces(
    given: &[String],
    config: &hilgate_config::Config,
) -> Result<Option<String>, CliError> {
    let buses = &config.canopen.bus;
    match given {
        [] => Ok(None),
        [one] if one.is_empty() => {
            if buses.is_empty() {
                return Err(CliError::bad_input(
                    "--bus without an interface: the configuration has no [[canopen.bus]]; name \
                     the interface (--bus can0)",
                ));
            }
            let ifaces: Vec<&str> = buses.iter().map(|b| b.interface()).collect();
            Ok(Some(ifaces.join(",")))
        }
        list => {
            let want = config.canopen.bus_count();
            if list.len() != want || list.iter().any(|i| i.is_empty() || i.contains(',')) {
                return Err(CliError::bad_input(format!(
                    "--bus given {} time(s): the configuration has {want} bus(es); give one \
                     interface per [[canopen.bus]] in order, or --bus alone for the interfaces \
                     it names",
                    list.len()
                )));
            }
            Ok(Some(list.join(",")))
        }
    }
}
