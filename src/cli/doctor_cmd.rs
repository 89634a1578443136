//! `hilgate doctor`: the machine and the CAN interfaces checked for the gateway (see
//! `crate::doctor`). Exit 0 when no check fails, 1 otherwise, 2 for bad input (an unreadable
//! configuration, a wrong number of `--bus`).

use std::path::PathBuf;

use canbus::{Filter, SocketCanBus, SocketCanConfig};
use canopen::{Duration, NodeId};
use clap::Args;

use super::CliError;
use super::config_cmd;
use crate::doctor::{self, iface, machine, probe};

/// The interface of a configuration without `[[canopen.bus]]` when `--bus` names none.
const DEFAULT_IFACE: &str = "can0";

#[derive(Debug, Args)]
pub(crate) struct DoctorArgs {
    /// Configuration file (default: the embedded config/default.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The interfaces to check, once per `[[canopen.bus]]` in order (as `hilgate run --bus`);
    /// default: the ones the configuration names, or can0 without `[[canopen.bus]]`.
    #[arg(long, value_name = "IFACE")]
    bus: Vec<String>,
    /// Print `{"checks": [{"name", "status", "detail", "fix"}]}` instead of text.
    #[arg(long)]
    json: bool,
    /// Also scan each bus for the configured nodes and read their identity (0x1018); enables
    /// nothing (no NMT command, no controlword).
    #[arg(long)]
    probe: bool,
    /// Accept a virtual CAN interface (vcan, for hil-sim); its bit timing, restart and
    /// controller state are skipped.
    #[arg(long)]
    allow_vcan: bool,
}

pub(crate) fn run(args: DoctorArgs) -> Result<(), CliError> {
    let config = config_cmd::load(args.config.as_deref())?;
    let want = config.canopen.bus_count();
    if !args.bus.is_empty() && args.bus.len() != want {
        return Err(CliError::bad_input(format!(
            "--bus given {} time(s): the configuration has {want} bus(es); give one interface \
             per [[canopen.bus]] in order, or none for the interfaces it names",
            args.bus.len()
        )));
    }
    let specs = iface::bus_specs(&config, &args.bus, DEFAULT_IFACE);
    let facts: Vec<_> = specs.iter().map(|s| iface::gather(&s.interface)).collect();
    let host = machine::gather(config.realtime.cpu);
    let mut report = doctor::checks(&specs, &facts, &host, &config.realtime, args.allow_vcan);
    if args.probe {
        let ifaces: Vec<String> = specs.iter().map(|s| s.interface.clone()).collect();
        report.checks.extend(probe_nodes(&config, &ifaces, &facts)?);
    }
    if args.json {
        say!("{}", report.json());
    } else {
        say_raw!("{}", report.text());
    }
    if report.failed() {
        return Err(CliError::failure(format!(
            "doctor: {} check(s) failed",
            report.count(doctor::Status::Fail)
        )));
    }
    Ok(())
}

/// `--probe`: each usable interface scanned, then each configured node's 0x1018:01/:02 read.
fn probe_nodes(
    config: &hilgate_config::Config,
    ifaces: &[String],
    facts: &[doctor::InterfaceFacts],
) -> Result<Vec<doctor::Check>, CliError> {
    let expected = probe::expected_nodes(config, ifaces);
    let timeout = Duration::from_millis(u64::from(config.canopen.sdo_timeout_ms));
    let mut out = Vec::new();
    let runtime = super::can_cmd::tools_runtime()?;
    for (iface, f) in ifaces.iter().zip(facts) {
        let nodes: Vec<&probe::ExpectedNode> =
            expected.iter().filter(|n| &n.interface == iface).collect();
        if !(f.exists && f.link.as_ref().is_ok_and(|l| l.up)) {
            for n in nodes {
                out.push(doctor::Check::skip(
                    &format!("node {} ({})", n.node_id, n.role),
                    format!("{iface} is absent or down: not probed"),
                    "",
                ));
            }
            continue;
        }
        let filters = [Filter::new(0x700, 0x780), Filter::new(0x580, 0x780)];
        let seen = runtime
            .block_on(async {
                let cfg = SocketCanConfig::new(iface).with_filters(filters.to_vec());
                let mut b = canbus::TokioCanBus::open(cfg)?;
                super::can_cmd::scan_async(&mut b, Duration::from_millis(1500), true).await
            })
            .map_err(|e| CliError::failure(format!("probe of {iface}: {e}")))?;
        for n in nodes {
            let found = seen.iter().any(|s| s.node.get() == n.node_id);
            let identity = if found {
                Some(read_identity(iface, n.node_id, timeout))
            } else {
                None
            };
            out.push(probe::check(n, &seen, identity.as_ref()));
        }
    }
    Ok(out)
}

/// 0x1018:01 and :02 of `node` by SDO upload.
fn read_identity(iface: &str, node: u8, timeout: Duration) -> probe::Identity {
    let id = NodeId::new(node).ok_or_else(|| format!("{node} is not a node ID"))?;
    let cfg =
        SocketCanConfig::new(iface).with_filters(vec![Filter::new(0x580 + u32::from(node), 0x7FF)]);
    let mut bus = SocketCanBus::open(cfg).map_err(|e| e.to_string())?;
    let mut read = |sub: u8| -> Result<u32, String> {
        let data = crate::commission::sdo_upload(&mut bus, id, 0x1018, sub, timeout, false)
            .map_err(|e| format!("1018:{sub:02X}: {e}"))?;
        let bytes: [u8; 4] = data
            .get(..4)
            .and_then(|b| b.try_into().ok())
            .ok_or_else(|| format!("1018:{sub:02X}: {} bytes, expected 4", data.len()))?;
        Ok(u32::from_le_bytes(bytes))
    };
    Ok((read(1)?, read(2)?))
}
