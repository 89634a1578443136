//! `hilgate replay FILE`: the recorded run's inputs through a fresh gateway, its commands
//! compared bit for bit with the recorded ones; `--to IFACE` plays the recorded frames onto
//! a bus instead (see `crate::replay`).
//!
//! Exit status: 0 when the replay sends exactly the recorded frames, 1 when it does not.
//! With `--config` or `--controller` the comparison is informational (what another
//! configuration would have commanded on the same inputs): 0 once it is made. Bad input
//! (missing, cut or foreign file, unknown controller, bad `--speed`) gives 2.

use std::path::PathBuf;

use clap::Args;
use hilgate_config::ControllerKind;
use serde::Serialize;

use super::CliError;
use super::config_cmd;
use crate::replay::{
    self, Comparison, FrameSelection, PlaybackOptions, PlaybackStats, Recording, ReplayError,
    RerunOptions, RpdoLayout,
};

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("paced").args(["to", "foxglove"]).multiple(false)))]
pub(crate) struct ReplayArgs {
    /// The run log (`runs/<name>/run.mcap`).
    file: PathBuf,
    /// Replay with this configuration instead of the recorded one (e.g. other gains).
    #[arg(long, value_name = "FILE", conflicts_with = "to")]
    config: Option<PathBuf>,
    /// Replay with this controller of chains 1-3: bio, smc, paper, pd, biosat.
    #[arg(long, conflicts_with = "to")]
    controller: Option<String>,
    /// Also write the replayed gateway's log (frames, calls, cycles, controller state) here.
    #[arg(long, value_name = "FILE", conflicts_with = "to")]
    out: Option<PathBuf>,
    /// Play the recorded frames onto this SocketCAN interface at their recorded timing; a log
    /// of several buses onto one interface per bus, `IFACE,IFACE` in `[[canopen.bus]]` order.
    #[arg(long, value_name = "IFACE")]
    to: Option<String>,
    /// Serve the file over the Foxglove WebSocket protocol at its recorded pace (default
    /// address 127.0.0.1:8765; docs/live.md): playback starts when a client subscribes.
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = "",
        conflicts_with_all = ["config", "controller", "out", "report"]
    )]
    foxglove: Option<String>,
    /// Playback time scale: 2 plays twice as fast (with --to or --foxglove).
    #[arg(long, value_name = "X", requires = "paced", allow_hyphen_values = true)]
    speed: Option<String>,
    /// Which recorded frames to play: tx (what the gateway sent, default), rx, all.
    #[arg(long, value_name = "tx|rx|all", requires = "to")]
    frames: Option<String>,
    /// Regenerate the run's tables (summary; Table 1 for a table1 run) and figures from the
    /// log, into `--report-dir` (default: `report/` next to the log).
    #[arg(long, conflicts_with_all = ["to", "config", "controller", "out"])]
    report: bool,
    /// Where `--report` writes.
    #[arg(long, value_name = "DIR", requires = "report")]
    report_dir: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

fn replay_error(e: ReplayError) -> CliError {
    if e.is_bad_input() {
        CliError::bad_input(e.to_string())
    } else {
        CliError::failure(e.to_string())
    }
}

pub(crate) fn run(args: ReplayArgs) -> Result<(), CliError> {
    // Arguments first: a bad flag is reported before the file is read.
    let controller = args
        .controller
        .as_deref()
        .map(|c| {
            c.parse::<ControllerKind>()
                .map_err(|e| CliError::bad_input(format!("--controller: {e}")))
        })
        .transpose()?;
    let playback = match &args.to {
        Some(_) => Some(playback_options(&args)?),
        None => None,
    };
    if let Some(addr) = &args.foxglove {
        let speed = playback_options(&args)?.speed;
        let addr = crate::live::parse_addr(addr).map_err(|e| CliError::bad_input(e.to_string()))?;
        return serve(&args, addr, speed);
    }
    let config = match &args.config {
        Some(path) => Some(config_cmd::load(Some(path))?),
        None => None,
    };
    let rec = Recording::open(&args.file).map_err(replay_error)?;
    if let (Some(iface), Some(options)) = (&args.to, playback) {
        return play(&rec, iface, &options, args.json);
    }
    if args.report {
        return report(&rec, &args);
    }
    let options = RerunOptions {
        config,
        controller,
        out: args.out.clone(),
    };
    let rerun = replay::rerun(&rec, &options).map_err(replay_error)?;
    let layout = RpdoLayout::of(&rerun.config).map_err(|e| CliError::bad_input(e.to_string()))?;
    let recorded: Vec<_> = rec.sent().copied().collect();
    let cmp = replay::compare(&recorded, &rerun.sent, &layout, rec.finished);
    let report = Report {
        file: args.file.display().to_string(),
        recorded_controller: rec.run_key("controller").unwrap_or("?").to_string(),
        controller: rerun.config.controller.kind.name().to_string(),
        changed: rerun.changed,
        pacing: format!("{:?}", rerun.pacing).to_lowercase(),
        time_base: rec.run_key("time_base").unwrap_or("?").to_string(),
        log_finished: rec.finished,
        inputs: rerun.inputs,
        received_frames: rec
            .frames
            .iter()
            .filter(|f| f.dir == crate::harness::lockstep::Direction::Rx)
            .count(),
        calls: rec.calls.len(),
        replay_finished_early: rerun.done_early,
        replay_outcome: outcome_name(rerun.outcome.as_ref()),
        out: args.out.as_ref().map(|p| p.display().to_string()),
        comparison: cmp,
    };
    if args.json {
        say!("{}", serde_json::to_string(&report).unwrap_or_default());
    } else {
        say_raw!("{}", render(&report));
    }
    if report.comparison.identical || report.changed {
        Ok(())
    } else {
        Err(CliError::failure(format!(
            "the replay's commands differ from the recorded ones ({} of {} frames)",
            report.comparison.differing_frames, report.comparison.frames_compared
        )))
    }
}

/// `--report`: the tables and figures regenerated, once the replay is identical (otherwise
/// they would not be the run's, and nothing is written: exit 1).
fn report(rec: &Recording, args: &ReplayArgs) -> Result<(), CliError> {
    let folder = args.report_dir.clone().unwrap_or_else(|| {
        args.file
            .parent()
            .map_or_else(|| PathBuf::from("report"), |p| p.join("report"))
    });
    let files = replay::report(rec, &folder).map_err(replay_error)?;
    if args.json {
        let v = serde_json::json!({
            "file": args.file.display().to_string(),
            "folder": folder.display().to_string(),
            "identical": true,
            "summary": files.summary,
            "table": files.table,
            "figures": files.figures.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        });
        say!("{v}");
    } else {
        say_raw!("{}", crate::run::render(&files.summary));
        if let Some(t) = &files.table {
            say_raw!("{}", crate::campaign::table::markdown(t));
        }
        say!(
            "report: summary.json, summary.txt{}, {} figures in {}; the replay is identical bit for bit",
            if files.table.is_some() {
                ", table.md, table.csv, campaign.json"
            } else {
                ""
            },
            files.figures.len(),
            folder.display(),
        );
    }
    Ok(())
}

/// `--foxglove`: the file served at its recorded pace (`crate::live::play_file`).
fn serve(args: &ReplayArgs, addr: std::net::SocketAddr, speed: f64) -> Result<(), CliError> {
    let supervisor =
        crate::supervisor::Supervisor::start().map_err(|e| CliError::failure(e.to_string()))?;
    let stop = supervisor.stop_flag();
    let server = crate::live::LiveServer::start_on(supervisor.handle(), addr)
        .map_err(|e| CliError::bad_input(e.to_string()))?;
    let stats = crate::live::play_file(&server, &args.file, speed, &stop)
        .map_err(|e| CliError::bad_input(e.to_string()))?;
    server.stop();
    if args.json {
        let v = serde_json::json!({
            "file": args.file.display().to_string(),
            "foxglove": server_url(addr),
            "speed": speed,
            "played": stats,
        });
        say!("{v}");
    } else {
        say!(
            "served {} messages of {} on {} at speed {speed}: recorded span {:.6} s, played in {:.6} s, {} client(s){}",
            stats.published,
            args.file.display(),
            server_url(addr),
            stats.recorded_span_us as f64 * 1e-6,
            stats.played_span_us as f64 * 1e-6,
            stats.clients,
            if stats.stopped { "; stopped early" } else { "" }
        );
    }
    Ok(())
}

fn server_url(addr: std::net::SocketAddr) -> String {
    format!("ws://{addr}")
}

fn playback_options(args: &ReplayArgs) -> Result<PlaybackOptions, CliError> {
    let speed = match &args.speed {
        None => 1.0,
        Some(s) => s
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x > 0.0)
            .ok_or_else(|| {
                CliError::bad_input(format!(
                    "--speed {s}: give a positive factor (2 plays twice as fast)"
                ))
            })?,
    };
    let frames = match &args.frames {
        None => FrameSelection::Tx,
        Some(f) => f
            .parse::<FrameSelection>()
            .map_err(|e| CliError::bad_input(format!("--frames {e}")))?,
    };
    Ok(PlaybackOptions { speed, frames })
}

fn play(
    rec: &Recording,
    iface: &str,
    options: &PlaybackOptions,
    json: bool,
) -> Result<(), CliError> {
    // Send only: no data frames in. Several interfaces (`--to vcan0,vcan1`): one per bus of
    // the log, in `[[canopen.bus]]` order, each frame onto the bus it was on.
    let clock = canbus::MonotonicClock::new();
    let mut sockets = Vec::new();
    for one in iface.split(',') {
        let cfg = canbus::SocketCanConfig::new(one)
            .with_filters(Vec::new())
            .with_clock(clock);
        sockets.push(canbus::SocketCanBus::open(cfg).map_err(|e| {
            CliError::bad_input(format!(
                "cannot open CAN interface `{one}`: {e} (check `ip link show {one}`)"
            ))
        })?);
    }
    let stats = if sockets.len() == 1 {
        let mut bus = sockets.remove(0);
        replay::play(&rec.frames, &mut bus, options).map_err(replay_error)?
    } else {
        let n = sockets.len();
        let bad = |e: canbus::RouteError| CliError::bad_input(format!("--to {iface}: {e}"));
        let routes = canbus::Routes::new(n).map_err(bad)?;
        let set = canbus::SocketCanSet::new(sockets).map_err(bad)?;
        let mut bus =
            canbus::BusSet::new(set, routes, canopen::Duration::from_secs(1)).map_err(bad)?;
        replay::play(&rec.frames, &mut bus, options).map_err(replay_error)?
    };
    if json {
        #[derive(Serialize)]
        struct Played<'a> {
            file: String,
            to: &'a str,
            speed: f64,
            played: PlaybackStats,
        }
        let p = Played {
            file: rec.path.display().to_string(),
            to: iface,
            speed: options.speed,
            played: stats,
        };
        say!("{}", serde_json::to_string(&p).unwrap_or_default());
    } else {
        say!(
            "played {} frames of {} onto {iface} at speed {}: recorded span {:.6} s, played in {:.6} s, worst lateness {} us",
            stats.frames,
            rec.path.display(),
            options.speed,
            stats.recorded_span_us as f64 * 1e-6,
            stats.played_span_us as f64 * 1e-6,
            stats.worst_late_us
        );
    }
    Ok(())
}

/// What `hilgate replay` prints (`--json`: this object).
#[derive(Debug, Serialize)]
struct Report {
    file: String,
    recorded_controller: String,
    controller: String,
    /// The configuration or the controller were replaced: an informational comparison.
    changed: bool,
    pacing: String,
    time_base: String,
    log_finished: bool,
    /// Received frames and calls fed to the gateway.
    inputs: u64,
    received_frames: usize,
    calls: usize,
    replay_finished_early: bool,
    replay_outcome: String,
    out: Option<String>,
    comparison: Comparison,
}

fn outcome_name(o: Option<&crate::gateway::Outcome>) -> String {
    use crate::gateway::Outcome;
    match o {
        Some(Outcome::Completed) => "completed".into(),
        Some(Outcome::Stopped) => "stopped".into(),
        Some(Outcome::Faulted(f)) => format!("faulted: {f}"),
        None => "unfinished".into(),
    }
}

fn frame_text(f: &replay::FrameView) -> String {
    let data: Vec<String> = f.data.iter().map(|b| format!("{b:02X}")).collect();
    let rtr = if f.rtr { " RTR" } else { "" };
    format!("0x{:03X}{rtr} [{}] {}", f.id, f.len, data.join(" "))
}

fn command_text(c: &replay::Command) -> String {
    format!(
        "{} {} ({:.6} {}), controlword 0x{:04X}",
        c.target, c.target_unit, c.target_si, c.target_si_unit, c.controlword
    )
}

fn render(r: &Report) -> String {
    let c = &r.comparison;
    let mut out = String::new();
    let how = if r.changed {
        format!(
            "controller {} (recorded: {}), configuration as given: informational comparison",
            r.controller, r.recorded_controller
        )
    } else {
        format!("controller {} as recorded", r.controller)
    };
    out += &format!("hilgate replay {}: {how}\n", r.file);
    out += &format!(
        "inputs: {} received frames and {} calls ({} pacing, time base {}){}\n",
        r.received_frames,
        r.calls,
        r.pacing,
        r.time_base,
        if r.log_finished {
            ""
        } else {
            "; the log was not finished: compared up to its end"
        }
    );
    out += &format!(
        "sent: {} frames recorded, {} replayed; {} cycles, {} commands compared\n",
        c.recorded_frames, c.replayed_frames, c.cycles, c.commands
    );
    if r.replay_finished_early {
        out += &format!(
            "the replayed gateway finished before the recorded inputs ran out ({})\n",
            r.replay_outcome
        );
    }
    match &c.first_mismatch {
        None => out += "result: identical bit for bit\n",
        Some(m) => {
            out += &format!(
                "result: {} of {} frames differ, {} of {} commands; first at frame {} (t = {:.6} s, cycle {}):\n",
                c.differing_frames,
                c.frames_compared,
                c.differing_commands,
                c.commands,
                m.frame,
                m.t_us as f64 * 1e-6,
                m.cycle
            );
            let side = |f: &Option<replay::FrameView>, cmd: &Option<replay::Command>| {
                let frame = f.as_ref().map_or("(none)".to_string(), frame_text);
                match cmd {
                    Some(cmd) => {
                        format!("{frame}: chain {} target {}", cmd.chain, command_text(cmd))
                    }
                    None => frame,
                }
            };
            out += &format!("  recorded {}\n", side(&m.recorded, &m.recorded_command));
            out += &format!("  replayed {}\n", side(&m.replayed, &m.replayed_command));
        }
    }
    out += "chain  mode  commands  differing  max |diff|                       rms diff\n";
    for d in &c.chains {
        out += &format!(
            "{:>5}  {:<4}  {:>8}  {:>9}  {:>10.0} {:<9} {:>10.6} {:<5}  {:>10.1} {:<9} {:>10.6} {}\n",
            d.chain,
            d.mode,
            d.commands,
            d.differing,
            d.max_abs_diff,
            d.unit,
            d.max_abs_diff_si,
            d.si_unit,
            d.rms_diff,
            d.unit,
            d.rms_diff_si,
            d.si_unit
        );
    }
    if c.unpaired_commands > 0 {
        out += &format!(
            "{} commands have no counterpart in the same cycle on the other side\n",
            c.unpaired_commands
        );
    }
    if let Some(o) = &r.out {
        out += &format!("replayed log: {o}\n");
    }
    out
}
