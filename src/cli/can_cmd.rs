//! `hilgate can ...`: the commissioning commands an engineer uses on the IPC.

use std::io::Write as _;
use std::path::PathBuf;

use canbus::{Filter, SocketCanBus, SocketCanConfig, TokioCanBus};
use canopen::eds::Eds;
use canopen::nmt::{Command as NmtCommand, Target};
use canopen::{Duration, NodeId};
use clap::{Args, Subcommand, ValueEnum};

use super::CliError;
use super::config_cmd;
use crate::commission::{self, Decoder, SdoFailure, ValueType};

#[derive(Debug, Subcommand)]
pub(crate) enum CanCmd {
    /// List the nodes seen on the bus (boot-up, heartbeat, SDO probe) and their NMT states.
    Scan {
        #[command(flatten)]
        bus: BusArgs,
        /// How long to listen (ms).
        #[arg(long, default_value_t = 1500)]
        listen_ms: u64,
        /// Do not probe node IDs 1..127 by SDO (listen only).
        #[arg(long)]
        no_probe: bool,
    },
    /// Read or write an object by SDO.
    #[command(subcommand)]
    Sdo(SdoCmd),
    /// Send an NMT command to one node or all.
    Nmt {
        #[command(flatten)]
        bus: BusArgs,
        /// The command.
        command: NmtArg,
        /// Node ID 1..127, or `all`.
        node: String,
    },
    /// Print live frames decoded as CANopen until interrupted (or --count / --duration-ms).
    Dump {
        #[command(flatten)]
        bus: BusArgs,
        /// Configuration whose PDO mappings decode the PDOs (default: embedded).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Stop after this many frames.
        #[arg(long)]
        count: Option<u64>,
        /// Stop after this long (ms).
        #[arg(long)]
        duration_ms: Option<u64>,
    },
}

#[derive(Debug, Subcommand)]
pub(crate) enum SdoCmd {
    /// Upload (read) INDEX:SUB of NODE.
    Read {
        #[command(flatten)]
        bus: BusArgs,
        node: u8,
        /// Object as INDEX:SUB in hex, e.g. 1018:01.
        object: String,
        /// How to print the value (default: hex bytes and unsigned reading).
        #[arg(long = "type", value_enum)]
        ty: Option<ValueType>,
        #[command(flatten)]
        sdo: SdoArgs,
    },
    /// Download (write) VALUE to INDEX:SUB of NODE.
    Write {
        #[command(flatten)]
        bus: BusArgs,
        node: u8,
        object: String,
        #[arg(allow_hyphen_values = true)]
        value: String,
        #[arg(long = "type", value_enum)]
        ty: ValueType,
        #[command(flatten)]
        sdo: SdoArgs,
    },
}

#[derive(Debug, Args)]
pub(crate) struct BusArgs {
    /// SocketCAN interface, e.g. can0 or vcan0.
    #[arg(long, value_name = "IFACE")]
    bus: String,
}

#[derive(Debug, Args)]
pub(crate) struct SdoArgs {
    /// Timeout per attempt (ms).
    #[arg(long, default_value_t = 500)]
    timeout_ms: u64,
    /// Use the SDO block protocol.
    #[arg(long)]
    block: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum NmtArg {
    Start,
    Stop,
    Preop,
    Reset,
    ResetComm,
}

pub(crate) fn run(cmd: CanCmd) -> Result<(), CliError> {
    match cmd {
        CanCmd::Scan {
            bus,
            listen_ms,
            no_probe,
        } => {
            let filters = [Filter::new(0x700, 0x780), Filter::new(0x580, 0x780)];
            let window = Duration::from_millis(listen_ms);
            let seen = tools_runtime()?.block_on(async {
                let mut b = open_async(&bus, &filters)?;
                scan_async(&mut b, window, !no_probe)
                    .await
                    .map_err(|e| CliError::failure(e.to_string()))
            })?;
            say!("{} node(s) on {}", seen.len(), bus.bus);
            say!("node  nmt state        boot-up  heartbeat  sdo  device type");
            for s in &seen {
                let state = s
                    .state
                    .map(|st| format!("{st:?}"))
                    .unwrap_or_else(|| "-".into());
                let yes = |b: bool| if b { "yes" } else { "-" };
                let dt = s
                    .device_type
                    .map(|d| format!("0x{d:08X}"))
                    .unwrap_or_else(|| "-".into());
                say!(
                    "{:>4}  {:<15}  {:<7}  {:<9}  {:<3}  {dt}",
                    s.node.get(),
                    state,
                    yes(s.seen_by.boot_up),
                    yes(s.seen_by.heartbeat),
                    yes(s.seen_by.sdo)
                );
            }
            Ok(())
        }
        CanCmd::Sdo(SdoCmd::Read {
            bus,
            node,
            object,
            ty,
            sdo,
        }) => {
            let node = node_id(node)?;
            let (index, sub) = parse_object(&object)?;
            let mut b = open(&bus, &[Filter::new(0x580 + u32::from(node.get()), 0x7FF)])?;
            let timeout = Duration::from_millis(sdo.timeout_ms);
            let data = commission::sdo_upload(&mut b, node, index, sub, timeout, sdo.block)
                .map_err(sdo_error)?;
            let text = commission::format_value(&data, ty)
                .map_err(|e| CliError::bad_input(e.to_string()))?;
            say!("{index:04X}:{sub:02X} = {text}");
            Ok(())
        }
        CanCmd::Sdo(SdoCmd::Write {
            bus,
            node,
            object,
            value,
            ty,
            sdo,
        }) => {
            let node = node_id(node)?;
            let (index, sub) = parse_object(&object)?;
            let data = commission::parse_value(&value, ty)
                .map_err(|e| CliError::bad_input(format!("VALUE {e}")))?;
            let mut b = open(&bus, &[Filter::new(0x580 + u32::from(node.get()), 0x7FF)])?;
            let timeout = Duration::from_millis(sdo.timeout_ms);
            commission::sdo_download(&mut b, node, index, sub, &data, timeout, sdo.block)
                .map_err(sdo_error)?;
            say!("{index:04X}:{sub:02X} written ({} bytes)", data.len());
            Ok(())
        }
        CanCmd::Nmt { bus, command, node } => {
            let target = if node == "all" {
                Target::All
            } else {
                let n: u8 = node.parse().map_err(|_| {
                    CliError::bad_input(format!("NODE `{node}` is not a node ID 1..127 or `all`"))
                })?;
                Target::Node(node_id(n)?)
            };
            let command = match command {
                NmtArg::Start => NmtCommand::Start,
                NmtArg::Stop => NmtCommand::Stop,
                NmtArg::Preop => NmtCommand::EnterPreOperational,
                NmtArg::Reset => NmtCommand::ResetNode,
                NmtArg::ResetComm => NmtCommand::ResetCommunication,
            };
            let mut b = open(&bus, &[])?;
            commission::nmt(&mut b, command, target)
                .map_err(|e| CliError::failure(e.to_string()))?;
            say!("NMT {command:?} sent to {target:?}");
            Ok(())
        }
        CanCmd::Dump {
            bus,
            config,
            count,
            duration_ms,
        } => {
            let config = config_cmd::load(config.as_deref())?;
            let decoder = Decoder::new(&config, &drive_eds()?, &vision_eds()?);
            tools_runtime()?.block_on(async {
                let mut b = open_async(&bus, &[Filter::ALL])?;
                dump(&mut b, &decoder, count, duration_ms).await
            })
        }
    }
}

/// The runtime of the tools' async bus I/O (`can scan`, `can dump`).
pub(crate) fn tools_runtime() -> Result<tokio::runtime::Runtime, CliError> {
    crate::supervisor::runtime().map_err(|e| CliError::failure(e.to_string()))
}

/// `can dump`: each frame as a line on stdout until `count` frames, `duration_ms`, Ctrl-C or
/// a closed stdout; bus events as lines too. The totals are an info event at the end.
async fn dump(
    b: &mut TokioCanBus,
    decoder: &Decoder,
    count: Option<u64>,
    duration_ms: Option<u64>,
) -> Result<(), CliError> {
    let start = b.now();
    let end =
        duration_ms.map(|ms| tokio::time::Instant::now() + std::time::Duration::from_millis(ms));
    let until_end = async {
        match end {
            Some(e) => tokio::time::sleep_until(e).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(until_end);
    let interrupted = tokio::signal::ctrl_c();
    tokio::pin!(interrupted);
    let mut n = 0u64;
    let mut out = std::io::stdout().lock();
    let why = loop {
        if count.is_some_and(|c| n >= c) {
            break "count";
        }
        let r = tokio::select! {
            r = b.recv() => r.map_err(|e| CliError::failure(e.to_string()))?,
            () = &mut until_end => break "duration",
            _ = &mut interrupted => break "interrupted",
        };
        let Some(r) = r else {
            while let Some(ev) = b.poll_event() {
                let _ = writeln!(out, "bus event: {ev:?}");
            }
            continue;
        };
        n += 1;
        let t = r.at.saturating_duration_since(start).as_secs_f64();
        let line = decoder.describe(&r.frame);
        if writeln!(out, "{t:>12.6}  {:<13}  {line}", r.frame.to_string()).is_err() {
            break "stdout closed"; // e.g. piped into head
        }
    };
    let _ = out.flush();
    let stats = b.stats();
    tracing::info!(
        iface = b.iface(),
        frames = n,
        error_frames = stats.error_frames,
        filtered = stats.drops,
        state = ?b.bus_state(),
        ended_by = why,
        "dump done"
    );
    Ok(())
}

/// [`commission::Scanner`] over the tokio socket: the probes out, each frame or deadline in.
pub(crate) async fn scan_async(
    b: &mut TokioCanBus,
    window: Duration,
    probe: bool,
) -> Result<Vec<commission::NodeSeen>, canbus::BusError> {
    let mut scanner = commission::Scanner::new(b.now(), window, probe);
    loop {
        while let Some(f) = scanner.poll_transmit() {
            b.send(&f).await?;
        }
        let now = b.now();
        if scanner.is_done(now) {
            return Ok(scanner.finish());
        }
        let wait = scanner
            .poll_timeout()
            .saturating_duration_since(now)
            .max(Duration::from_millis(1));
        match tokio::time::timeout(std::time::Duration::from_micros(wait.as_micros()), b.recv())
            .await
        {
            Ok(Ok(Some(r))) => scanner.handle_frame(r.at, &r.frame),
            Ok(Ok(None)) => {
                while let Some(ev) = b.poll_event() {
                    tracing::warn!(iface = b.iface(), event = ?ev, "bus event during the scan");
                }
            }
            Ok(Err(e)) => return Err(e),
            Err(_elapsed) => scanner.handle_timeout(b.now()),
        }
    }
}

fn open_async(bus: &BusArgs, filters: &[Filter]) -> Result<TokioCanBus, CliError> {
    let cfg = SocketCanConfig::new(&bus.bus).with_filters(filters.to_vec());
    TokioCanBus::open(cfg).map_err(|e| open_error(bus, &e))
}

fn open_error(bus: &BusArgs, e: &canbus::BusError) -> CliError {
    CliError::bad_input(format!(
        "cannot open CAN interface `{}`: {e} (check `ip link show {}`; for a virtual bus: \
         ip link add dev {} type vcan && ip link set {} up)",
        bus.bus, bus.bus, bus.bus, bus.bus
    ))
}

fn open(bus: &BusArgs, filters: &[Filter]) -> Result<SocketCanBus, CliError> {
    let cfg = SocketCanConfig::new(&bus.bus).with_filters(filters.to_vec());
    SocketCanBus::open(cfg).map_err(|e| open_error(bus, &e))
}

fn node_id(n: u8) -> Result<NodeId, CliError> {
    NodeId::new(n).ok_or_else(|| CliError::bad_input(format!("NODE {n} is not a node ID 1..127")))
}

/// `1018:01` (hex, as CANopen tools write it) -> (0x1018, 1).
fn parse_object(text: &str) -> Result<(u16, u8), CliError> {
    let bad = || {
        CliError::bad_input(format!(
            "object `{text}` is not INDEX:SUB in hex, e.g. 1018:01"
        ))
    };
    let (i, s) = text.split_once(':').ok_or_else(bad)?;
    let strip = |t: &str| {
        t.trim_start_matches("0x")
            .trim_start_matches("0X")
            .to_string()
    };
    let index = u16::from_str_radix(&strip(i), 16).map_err(|_| bad())?;
    let sub = u8::from_str_radix(&strip(s), 16).map_err(|_| bad())?;
    Ok((index, sub))
}

fn sdo_error(e: SdoFailure) -> CliError {
    match e {
        SdoFailure::Sdo(e) => CliError::failure(format!("{e}")),
        other => CliError::failure(other.to_string()),
    }
}

/// The drive EDS shipped in config/, embedded.
pub(crate) fn drive_eds() -> Result<Eds, CliError> {
    Eds::parse(include_str!("../../config/drive.eds"))
        .map_err(|e| CliError::failure(format!("config/drive.eds: {e}")))
}

/// The vision-node EDS shipped in config/, embedded.
pub(crate) fn vision_eds() -> Result<Eds, CliError> {
    Eds::parse(include_str!("../../config/vision.eds"))
        .map_err(|e| CliError::failure(format!("config/vision.eds: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_parse_as_hex() {
        assert_eq!(parse_object("1018:01").unwrap(), (0x1018, 1));
        assert_eq!(parse_object("0x6060:0").unwrap(), (0x6060, 0));
        assert!(parse_object("1018").is_err());
        assert!(parse_object("zz:01").is_err());
    }
}
