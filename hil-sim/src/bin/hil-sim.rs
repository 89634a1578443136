//! `hil-sim`: the four virtual CiA 402 drives, the vision node and the plant on a SocketCAN
//! bus (`docs/hil-sim.md`).
//!
//! ```text
//! hil-sim --bus vcan0 [--config FILE] [--fault SPEC]... [-v]
//! hil-sim --config two-buses.toml [--bus vcan0 --bus vcan1] ...
//! ```
//!
//! With several `[[canopen.bus]]` in the configuration, hil-sim opens every bus (their
//! `interface`s, or the `--bus` given once per bus in `[[canopen.bus]]` order), puts each node
//! on its bus and waits on all of them with one `ppoll(2)`.
//!
//! Exit status: 0 after SIGINT/SIGTERM, 1 when the bus fails, 2 for bad input (arguments,
//! configuration, fault specs, an interface that does not exist).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use canbus::{Bus, BusError, BusSet, MonotonicClock, SocketCanBus, SocketCanConfig, SocketCanSet};
use clap::Parser;
use hil_sim::sim::{RunReport, Simulator};
use hilgate_config::{Config, ConfigError, SimFault};
use nix::sys::signal::{SigSet, Signal};

/// Emulate the hilgate drives, vision node and mechanism on a CAN bus.
#[derive(Debug, Parser)]
#[command(name = "hil-sim", version)]
struct Args {
    /// SocketCAN interface, e.g. vcan0 or can0. With several [[canopen.bus]]: once per bus in
    /// their order (default: the interfaces the configuration names).
    #[arg(long, value_name = "IFACE")]
    bus: Vec<String>,
    /// Configuration file (default: the embedded config/default.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// A fault to inject: KIND,KEY=VALUE,... as in [[simulation.fault]], e.g.
    /// drive_fault,at_s=2,node=2,code=0x2310 (repeatable).
    #[arg(long = "fault", value_name = "SPEC")]
    faults: Vec<String>,
    /// Diagnostics on stderr: -v the start, a status line every second and the stop (info),
    /// -vv debug. Without -v, RUST_LOG chooses (e.g. RUST_LOG=info); default: warnings.
    #[arg(long, short, action = clap::ArgAction::Count)]
    verbose: u8,
}

/// The stderr subscriber: `hil-sim: <LEVEL> <message> key=value ...`, one line per event.
fn install_diagnostics(verbose: u8) -> Result<(), Failure> {
    use tracing_subscriber::filter::{EnvFilter, LevelFilter};
    let filter = match (
        verbose,
        std::env::var("RUST_LOG")
            .ok()
            .filter(|s| !s.trim().is_empty()),
    ) {
        (0, Some(text)) => EnvFilter::builder().parse(&text).map_err(|e| {
            bad_input(format!(
                "RUST_LOG `{text}` is not a tracing filter ({e}); give a level (`info`) or unset it"
            ))
        })?,
        (0, None) => EnvFilter::default().add_directive(LevelFilter::WARN.into()),
        (1, _) => EnvFilter::default().add_directive(LevelFilter::INFO.into()),
        _ => EnvFilter::default().add_directive(LevelFilter::DEBUG.into()),
    };
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .without_time()
        .with_target(false)
        .with_env_filter(filter)
        .try_init()
        .map_err(|e| Failure {
            status: 1,
            message: format!("cannot install the diagnostics subscriber: {e}"),
        })
}

/// A failure and its exit status.
struct Failure {
    status: u8,
    message: String,
}

fn bad_input(message: String) -> Failure {
    Failure { status: 2, message }
}

fn config_error(e: &ConfigError) -> String {
    match e {
        ConfigError::Invalid { origin, issues } => {
            let list: Vec<String> = issues.iter().map(ToString::to_string).collect();
            format!("{origin}: {}", list.join("; "))
        }
        other => other.to_string(),
    }
}

fn load(args: &Args) -> Result<Config, Failure> {
    let mut config = match &args.config {
        Some(path) => hilgate_config::load_file(path),
        None => hilgate_config::load_default(),
    }
    .map_err(|e| {
        bad_input(format!(
            "{} (fix the file, or check it with `hilgate config check`)",
            config_error(&e)
        ))
    })?;
    for spec in &args.faults {
        let fault: SimFault = spec
            .parse()
            .map_err(|e: hilgate_config::SimFaultParseError| bad_input(format!("--fault: {e}")))?;
        if let Some((key, message)) = fault.problems(&config).into_iter().next() {
            return Err(bad_input(format!("--fault `{spec}`: {key}: {message}")));
        }
        config.simulation.fault.push(fault);
    }
    Ok(config)
}

/// SIGINT and SIGTERM set `stop`: blocked in every thread, taken by a waiting thread.
fn catch_signals(stop: Arc<AtomicBool>) -> Result<(), Failure> {
    let mut set = SigSet::empty();
    set.add(Signal::SIGINT);
    set.add(Signal::SIGTERM);
    set.thread_block().map_err(|e| Failure {
        status: 1,
        message: format!("cannot block SIGINT/SIGTERM: {e}"),
    })?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            if set.wait().is_ok() {
                stop.store(true, Ordering::Relaxed);
            }
        })
        .map_err(|e| Failure {
            status: 1,
            message: format!("cannot start the signal thread: {e}"),
        })?;
    Ok(())
}

fn status_line(sim: &Simulator, report: &RunReport) {
    let states: Vec<String> = sim
        .drives()
        .iter()
        .map(|d| {
            let nmt = match d.nmt_state() {
                canopen::nmt::NmtState::Initialising => "init",
                canopen::nmt::NmtState::PreOperational => "preop",
                canopen::nmt::NmtState::Operational => "op",
                canopen::nmt::NmtState::Stopped => "stop",
            };
            format!("{}:{nmt}/{}", d.node_id(), d.state().name())
        })
        .collect();
    let pose = sim.true_pose();
    tracing::info!(
        sim_ms = sim.sim_time_us() / 1000,
        syncs = sim.syncs(),
        rx = report.bus.rx,
        tx = report.bus.tx,
        late = ?sim.late_targets(),
        y_mm = %format_args!("{:.3}", pose.y * 1e3),
        z_mm = %format_args!("{:.3}", pose.z * 1e3),
        beta_deg = %format_args!("{:.3}", pose.beta.to_degrees()),
        drives = %states.join(" "),
        "status"
    );
}

/// The interfaces to open, one per bus in `[[canopen.bus]]` order.
fn interfaces(args: &Args, config: &Config) -> Result<Vec<String>, Failure> {
    let buses = &config.canopen.bus;
    match args.bus.as_slice() {
        [] if buses.is_empty() => Err(bad_input(
            "--bus IFACE is needed: the configuration has no [[canopen.bus]]".to_string(),
        )),
        [] => Ok(buses.iter().map(|b| b.interface().to_string()).collect()),
        given if given.len() == config.canopen.bus_count() => Ok(given.to_vec()),
        given => Err(bad_input(format!(
            "--bus given {} time(s): the configuration has {} bus(es); give one per \
             [[canopen.bus]] in order, or none for the interfaces it names",
            given.len(),
            config.canopen.bus_count()
        ))),
    }
}

fn open_error(iface: &str, e: BusError) -> Failure {
    match e {
        BusError::NoDevice { .. } => bad_input(format!(
            "--bus {iface}: no such CAN interface; create it (ip link add dev {iface} type vcan && \
             ip link set {iface} up) or name another"
        )),
        BusError::NetDown { .. } => Failure {
            status: 1,
            message: format!("--bus {iface}: the interface is down; ip link set {iface} up"),
        },
        other => Failure {
            status: 1,
            message: format!(
                "--bus {iface}: cannot open SocketCAN: {other} (does this kernel have CAN? \
                 modprobe vcan can-raw)"
            ),
        },
    }
}

fn run(args: &Args) -> Result<(), Failure> {
    let config = load(args)?;
    let stop = Arc::new(AtomicBool::new(false));
    catch_signals(stop.clone())?;
    let clock = MonotonicClock::new();
    let mut sim = Simulator::new(&config, clock.now()).map_err(|e| {
        bad_input(format!(
            "the configuration does not make a simulator: {e} (check [simulation] and [canopen])"
        ))
    })?;
    let ifaces = interfaces(args, &config)?;
    let open = |iface: &str| {
        let cfg = SocketCanConfig::new(iface)
            .with_filters(sim.filters())
            .with_clock(clock);
        SocketCanBus::open(cfg).map_err(|e| open_error(iface, e))
    };
    let bus: Box<dyn Bus + Send> = if let [iface] = ifaces.as_slice() {
        Box::new(open(iface)?)
    } else {
        let mut sockets = Vec::with_capacity(ifaces.len());
        for iface in &ifaces {
            sockets.push(open(iface)?);
        }
        let routes = hil_sim::sim::bus_routes(&config)
            .map_err(|e| bad_input(format!("[[canopen.bus]]: {e}")))?;
        let set = SocketCanSet::new(sockets).map_err(|e| bad_input(format!("--bus: {e}")))?;
        Box::new(
            BusSet::new(set, routes, config.canopen.max_sync_skew())
                .map_err(|e| bad_input(format!("--bus: {e}")))?,
        )
    };
    let iface = &ifaces.join(",");
    let nodes: Vec<String> = sim.node_ids().map(|n| n.to_string()).collect();
    tracing::info!(
        iface = %iface,
        nodes = %nodes.join(","),
        boot_delay_ms = config.simulation.boot_delay_ms,
        faults = config.simulation.fault.len(),
        "on the bus"
    );
    let status = tracing::enabled!(tracing::Level::INFO);
    let report = sim
        .run_realtime_with(bus, &stop, canopen::Duration::from_secs(1), |s, r| {
            if status {
                status_line(s, r);
            }
        })
        .map_err(|e| Failure {
            status: 1,
            message: format!("--bus {iface}: {e}"),
        })?;
    tracing::info!(
        syncs = report.sim.syncs,
        rx = report.sim.rx,
        tx = report.sim.tx,
        send_failures = report.send_failures,
        "stopped"
    );
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    if let Err(f) = install_diagnostics(args.verbose) {
        eprintln!("hil-sim: {}", f.message);
        return ExitCode::from(f.status);
    }
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            tracing::error!("{}", f.message);
            ExitCode::from(f.status)
        }
    }
}
