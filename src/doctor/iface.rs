//! The CAN interfaces: what the configuration asks of each bus ([`BusSpec`]), what the host
//! has ([`InterfaceFacts`], gathered by [`gather`] from sysfs, `ip -details -statistics -json
//! link show` and `ethtool -T`), and the checks, pure functions of the two ([`check`]).
//!
//! The netlink attributes (IFLA_CAN_BITTIMING, IFLA_CAN_RESTART_MS, IFLA_CAN_STATE,
//! IFLA_CAN_BERR_COUNTER) are read through iproute2's JSON answer ([`parse_ip_link`]): the
//! pinned socketcan 4 has no netlink getters for them without its `netlink` feature and neli,
//! and iproute2 is on every machine that configures a CAN card. The answers under
//! `tests/fixtures/doctor/` (a CAN card's, composed in iproute2's layout, not captured: its
//! README says so) go through the same parser.

use std::path::Path;
use std::process::Command;

use serde::{Deserialize, Serialize};

use super::report::Check;

/// `ARPHRD_CAN` (`<linux/if_arp.h>`): `/sys/class/net/IF/type` of a CAN interface (real or
/// virtual).
pub const ARPHRD_CAN: u32 = 280;

/// What the configuration asks of one bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusSpec {
    /// The bus's `[[canopen.bus]]` name, or `bus` without any.
    pub name: String,
    /// The SocketCAN interface.
    pub interface: String,
    /// `bitrate_bps` of the bus.
    pub bitrate_bps: u32,
    /// The most frames the gateway hands this interface at once ([`frames_per_cycle`]).
    pub frames_per_cycle: u32,
}

/// The buses of `config` on the interfaces `ifaces` (one per bus in `[[canopen.bus]]` order,
/// as `hilgate run --bus` takes them; empty: the interfaces the configuration names, or
/// `default_iface` for a configuration without `[[canopen.bus]]`).
#[must_use]
pub fn bus_specs(
    config: &hilgate_config::Config,
    ifaces: &[String],
    default_iface: &str,
) -> Vec<BusSpec> {
    let co = &config.canopen;
    (0..co.bus_count())
        .map(|i| {
            let configured = co
                .bus
                .get(i)
                .map_or(default_iface, hilgate_config::BusConfig::interface);
            BusSpec {
                name: co.bus_name(i).to_string(),
                interface: ifaces
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| configured.to_string()),
                bitrate_bps: co.bus_bitrate(i),
                frames_per_cycle: frames_per_cycle(config, i),
            }
        })
        .collect()
}

/// The most frames the gateway queues on bus `index` at once: in a cycle the SYNC, every
/// RPDO of the drives on that bus (their mode's PDO set, as the bus-load arithmetic of
/// `hilgate_config::BusLoad` counts them) and the gateway's heartbeat; at start-up the NMT
/// command and one SDO request per node on that bus. The larger of the two.
#[must_use]
pub fn frames_per_cycle(config: &hilgate_config::Config, index: usize) -> u32 {
    let co = &config.canopen;
    let on_bus = |node: u8| {
        co.node_buses()
            .iter()
            .any(|&(n, b)| n == node && (co.bus.is_empty() || b == index))
    };
    let mut rpdos = 0u32;
    let mut nodes = 0u32;
    for d in co.drive.iter().filter(|d| on_bus(d.node_id)) {
        nodes += 1;
        let set = match d.mode {
            hilgate_config::DriveMode::Csv => &co.pdo.csv,
            hilgate_config::DriveMode::Cst => &co.pdo.cst,
        };
        rpdos += set.rpdo.len() as u32;
    }
    if on_bus(co.vision.node_id) {
        nodes += 1;
    }
    let cycle = 1 + rpdos + 1;
    let startup = 1 + nodes;
    cycle.max(startup)
}

/// What `ip -details -statistics -json link show dev IF` says of a link.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkFacts {
    /// `linkinfo.info_kind`: `can` for a controller, `vcan` for a virtual bus.
    pub kind: Option<String>,
    /// `link_type` (`can`).
    pub link_type: Option<String>,
    /// `UP` among the flags (administratively up).
    pub up: bool,
    /// `operstate` (`UP`, `DOWN`, `UNKNOWN`).
    pub operstate: Option<String>,
    /// `txqlen`: the qdisc's queue in frames.
    pub txqlen: Option<u32>,
    /// IFLA_CAN_STATE: `ERROR-ACTIVE`, `ERROR-WARNING`, `ERROR-PASSIVE`, `BUS-OFF`,
    /// `STOPPED`, `SLEEPING`.
    pub state: Option<String>,
    /// IFLA_CAN_BERR_COUNTER (TX, RX error counters).
    pub berr_tx: Option<u32>,
    pub berr_rx: Option<u32>,
    /// IFLA_CAN_RESTART_MS.
    pub restart_ms: Option<u32>,
    /// IFLA_CAN_BITTIMING bitrate (bit/s).
    pub bitrate: Option<u32>,
    /// `info_xstats.bus_off`: bus-off events since the interface came up.
    pub bus_off_events: Option<u64>,
    /// `info_xstats.restarts`.
    pub restarts: Option<u64>,
}

/// Why an `ip -j` answer could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpParseError {
    #[error("not JSON: {0}")]
    Json(String),
    #[error("no link in the answer (expected a one-element array)")]
    NoLink,
}

/// Parses iproute2's `ip -details [-statistics] -json link show dev IF` answer.
///
/// # Errors
/// [`IpParseError`] when it is not the JSON array of one link.
pub fn parse_ip_link(json: &str) -> Result<LinkFacts, IpParseError> {
    let v: serde_json::Value =
        serde_json::from_str(json).map_err(|e| IpParseError::Json(e.to_string()))?;
    let link = v
        .as_array()
        .and_then(|a| a.first())
        .ok_or(IpParseError::NoLink)?;
    let text = |v: &serde_json::Value| v.as_str().map(str::to_string);
    let num = |v: &serde_json::Value| v.as_u64();
    let small = |v: &serde_json::Value| v.as_u64().and_then(|n| u32::try_from(n).ok());
    let info = &link["linkinfo"];
    let data = &info["info_data"];
    let xstats = &info["info_xstats"];
    Ok(LinkFacts {
        kind: text(&info["info_kind"]),
        link_type: text(&link["link_type"]),
        up: link["flags"]
            .as_array()
            .is_some_and(|f| f.iter().any(|x| x == "UP")),
        operstate: text(&link["operstate"]),
        txqlen: small(&link["txqlen"]),
        state: text(&data["state"]),
        berr_tx: small(&data["berr_counter"]["tx"]),
        berr_rx: small(&data["berr_counter"]["rx"]),
        restart_ms: small(&data["restart_ms"]),
        bitrate: small(&data["bittiming"]["bitrate"]),
        bus_off_events: num(&xstats["bus_off"]),
        restarts: num(&xstats["restarts"]),
    })
}

/// What `ethtool -T IF` says about transmit timestamps.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum TxTimestamps {
    /// The capabilities listed (SOF_TIMESTAMPING_TX_HARDWARE / _TX_SOFTWARE).
    Capable { hardware: bool, software: bool },
    /// Could not be asked; why.
    Unknown(String),
}

/// Parses `ethtool -T IF`: the `hardware-transmit` and `software-transmit` capabilities.
#[must_use]
pub fn parse_ethtool_ts(text: &str) -> TxTimestamps {
    let has = |cap: &str| {
        text.lines()
            .any(|l| l.trim_start().starts_with(cap) && l.contains("SOF_TIMESTAMPING"))
    };
    TxTimestamps::Capable {
        hardware: has("hardware-transmit"),
        software: has("software-transmit"),
    }
}

/// Everything the checks of one interface look at.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InterfaceFacts {
    pub interface: String,
    /// The kernel has CAN sockets (`/proc/net/can` exists: can.ko loaded or built in).
    pub can_in_kernel: bool,
    /// `/sys/class/net/IF` exists.
    pub exists: bool,
    /// `/sys/class/net/IF/type`.
    pub arphrd: Option<u32>,
    /// The parsed `ip -j` answer, or why there is none.
    pub link: Result<LinkFacts, String>,
    /// `ethtool -T`.
    pub tx_timestamps: TxTimestamps,
}

/// Gathers the facts of `interface` (sysfs, `ip`, `ethtool`).
#[must_use]
pub fn gather(interface: &str) -> InterfaceFacts {
    let sys = Path::new("/sys/class/net").join(interface);
    let exists = sys.is_dir();
    let arphrd = std::fs::read_to_string(sys.join("type"))
        .ok()
        .and_then(|t| t.trim().parse().ok());
    let link = if exists {
        run(
            "ip",
            &[
                "-details",
                "-statistics",
                "-json",
                "link",
                "show",
                "dev",
                interface,
            ],
        )
        .and_then(|out| parse_ip_link(&out).map_err(|e| format!("`ip -j link show`: {e}")))
    } else {
        Err("no such interface".to_string())
    };
    let tx_timestamps = if exists {
        match run("ethtool", &["-T", interface]) {
            Ok(out) => parse_ethtool_ts(&out),
            Err(why) => TxTimestamps::Unknown(why),
        }
    } else {
        TxTimestamps::Unknown("no such interface".to_string())
    };
    InterfaceFacts {
        interface: interface.to_string(),
        can_in_kernel: Path::new("/proc/net/can").exists(),
        exists,
        arphrd,
        link,
        tx_timestamps,
    }
}

/// Runs `program args`, its stdout, or why not.
fn run(program: &str, args: &[&str]) -> Result<String, String> {
    match Command::new(program).args(args).output() {
        Ok(o) if o.status.success() => Ok(String::from_utf8_lossy(&o.stdout).into_owned()),
        Ok(o) => Err(format!(
            "`{program} {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => Err(format!("`{program}` not runnable ({e})")),
    }
}

/// The command that sets bit rate and restart of a real controller (it must be down).
fn set_can_command(iface: &str, bitrate: u32) -> String {
    format!(
        "ip link set {iface} down && ip link set {iface} type can bitrate {bitrate} restart-ms 100 \
         && ip link set {iface} up"
    )
}

/// The checks of one bus, in order: exists, is CAN, up, bitrate, restart-ms, controller
/// state and error counters, txqueuelen, TX timestamps. A check whose premise failed is a
/// skip that names it. `allow_vcan`: a virtual bus passes as CAN, and what it cannot have
/// (bit timing, restart, controller state) is a skip, not a failure.
#[must_use]
pub fn check(spec: &BusSpec, facts: &InterfaceFacts, allow_vcan: bool) -> Vec<Check> {
    let iface = spec.interface.as_str();
    let name = |what: &str| format!("{iface} {what}");
    let mut out = Vec::new();
    let rest = [
        "is CAN",
        "up",
        "bitrate",
        "restart-ms",
        "controller state",
        "txqueuelen",
        "tx timestamps",
    ];
    let skip_rest = |out: &mut Vec<Check>, from: usize, why: &str| {
        for what in &rest[from..] {
            out.push(Check::skip(&name(what), why.to_string(), ""));
        }
    };
    if !facts.exists {
        if facts.can_in_kernel {
            out.push(Check::fail(
                &name("exists"),
                format!(
                    "bus `{}` wants interface {iface}, which does not exist (no such device in \
                     /sys/class/net)",
                    spec.name
                ),
                format!(
                    "check the card's driver is loaded (`ip -details link show`, `dmesg | grep -i can`); \
                     for a virtual bus: ip link add dev {iface} type vcan && ip link set {iface} up"
                ),
            ));
        } else {
            out.push(Check::fail(
                &name("exists"),
                format!(
                    "no CAN support in this kernel (no /proc/net/can): bus `{}` wants {iface}, \
                     which does not exist",
                    spec.name
                ),
                "modprobe can-raw vcan (missing modules: apt install linux-modules-extra-$(uname -r), \
                 or a kernel with CONFIG_CAN, e.g. Debian's linux-image-amd64)",
            ));
        }
        skip_rest(&mut out, 0, &format!("{iface} does not exist"));
        return out;
    }
    out.push(Check::pass(
        &name("exists"),
        format!("/sys/class/net/{iface}"),
    ));
    let link = match &facts.link {
        Ok(l) => l,
        Err(why) => {
            out.push(Check::fail(
                &name("is CAN"),
                format!("cannot read the link: {why}"),
                "apt install iproute2",
            ));
            skip_rest(&mut out, 1, "the link could not be read");
            return out;
        }
    };
    let is_vcan = link.kind.as_deref() == Some("vcan");
    if facts.arphrd != Some(ARPHRD_CAN) {
        out.push(Check::fail(
            &name("is CAN"),
            format!(
                "{iface} is not a CAN interface (type {} in /sys/class/net/{iface}/type, CAN is \
                 {ARPHRD_CAN})",
                facts
                    .arphrd
                    .map_or_else(|| "unknown".to_string(), |t| t.to_string())
            ),
            "give the CAN interface: `ip -details link show type can` lists them",
        ));
        skip_rest(&mut out, 1, &format!("{iface} is not CAN"));
        return out;
    }
    if is_vcan && !allow_vcan {
        out.push(Check::fail(
            &name("is CAN"),
            format!(
                "{iface} is a virtual CAN bus (vcan): no drive can be on it; pass --allow-vcan \
                 to check it against hil-sim"
            ),
            "hilgate doctor --allow-vcan (for hil-sim), or name the card's interface",
        ));
    } else if is_vcan {
        out.push(Check::pass(
            &name("is CAN"),
            "virtual CAN (vcan), allowed by --allow-vcan",
        ));
    } else {
        out.push(Check::pass(
            &name("is CAN"),
            format!(
                "CAN controller ({})",
                link.kind.as_deref().unwrap_or("kind unknown")
            ),
        ));
    }
    if link.up {
        out.push(Check::pass(
            &name("up"),
            format!(
                "up (operstate {})",
                link.operstate.as_deref().unwrap_or("unknown")
            ),
        ));
    } else {
        out.push(Check::fail(
            &name("up"),
            format!("{iface} is down"),
            if is_vcan {
                format!("ip link set {iface} up")
            } else {
                set_can_command(iface, spec.bitrate_bps)
            },
        ));
    }
    if is_vcan {
        let why = "vcan has no controller: no bit timing, restart or error state";
        out.push(Check::skip(
            &name("bitrate"),
            format!(
                "{why}; the configuration's {} bit/s only counts in the bus-load arithmetic",
                spec.bitrate_bps
            ),
            "",
        ));
        out.push(Check::skip(&name("restart-ms"), why, ""));
        out.push(Check::skip(&name("controller state"), why, ""));
    } else {
        out.extend(controller_checks(spec, link));
    }
    out.push(txqueuelen_check(spec, link, is_vcan));
    out.push(match &facts.tx_timestamps {
        TxTimestamps::Capable { hardware: true, .. } => Check::pass(
            &name("tx timestamps"),
            "hardware transmit timestamps (SOF_TIMESTAMPING_TX_HARDWARE)",
        ),
        TxTimestamps::Capable { software: true, .. } => Check::pass(
            &name("tx timestamps"),
            "software transmit timestamps (SOF_TIMESTAMPING_TX_SOFTWARE); no hardware ones",
        ),
        TxTimestamps::Capable { .. } => Check::warn(
            &name("tx timestamps"),
            "no transmit timestamps (ethtool -T lists neither hardware- nor software-transmit): \
             when a frame left the queue cannot be measured",
            "a driver with SO_TIMESTAMPING support (e.g. a newer kernel for this card)",
        ),
        TxTimestamps::Unknown(why) => Check::skip(
            &name("tx timestamps"),
            format!("not measured: {why}"),
            "apt install ethtool",
        ),
    });
    out
}

/// Bit rate, restart-ms and controller state of a real controller.
fn controller_checks(spec: &BusSpec, link: &LinkFacts) -> Vec<Check> {
    let iface = spec.interface.as_str();
    let name = |what: &str| format!("{iface} {what}");
    let want = spec.bitrate_bps;
    let fix = set_can_command(iface, want);
    let mut out = Vec::new();
    out.push(match link.bitrate {
        Some(b) if b == want => Check::pass(&name("bitrate"), format!("{b} bit/s, as configured")),
        Some(b) => Check::fail(
            &name("bitrate"),
            format!(
                "{iface} runs at {b} bit/s, bus `{}` is configured for {want} bit/s (canopen \
                 bitrate_bps): every node on a bus must use the same bit rate",
                spec.name
            ),
            &fix,
        ),
        None => Check::fail(
            &name("bitrate"),
            format!("{iface} has no bit timing set"),
            &fix,
        ),
    });
    out.push(match link.restart_ms {
        Some(ms) if ms > 0 => Check::pass(
            &name("restart-ms"),
            format!("{ms} ms: the controller restarts by itself after a bus-off"),
        ),
        Some(_) => Check::fail(
            &name("restart-ms"),
            format!(
                "restart-ms is 0 on {iface}: after a bus-off the controller stays off until \
                 `ip link set {iface} type can restart`"
            ),
            &fix,
        ),
        None => Check::fail(
            &name("restart-ms"),
            format!("{iface} reports no restart-ms"),
            &fix,
        ),
    });
    let counters = format!(
        "tx errors {}, rx errors {}, bus-off events {}, restarts {}",
        opt(link.berr_tx),
        opt(link.berr_rx),
        opt(link.bus_off_events),
        opt(link.restarts)
    );
    let state = link.state.as_deref().unwrap_or("unknown");
    out.push(match state {
        "ERROR-ACTIVE" => Check::pass(
            &name("controller state"),
            format!("ERROR-ACTIVE ({counters})"),
        ),
        "ERROR-WARNING" | "ERROR-PASSIVE" => Check::warn(
            &name("controller state"),
            format!(
                "{state} ({counters}): frames are failing on the bus (termination, wiring, a node \
                 at another bit rate)"
            ),
            format!(
                "check both 120 ohm terminations and the wiring, then `ip -details -statistics link \
                 show {iface}` again"
            ),
        ),
        "BUS-OFF" => Check::fail(
            &name("controller state"),
            format!(
                "BUS-OFF ({counters}): the controller has left the bus (wiring, termination, or a \
                 bit rate other than the nodes')"
            ),
            format!(
                "fix the wiring or bit rate, then ip link set {iface} type can restart (or set \
                 restart-ms: {fix})"
            ),
        ),
        "STOPPED" => Check::fail(
            &name("controller state"),
            format!("STOPPED: {iface} is down ({counters})"),
            &fix,
        ),
        other => Check::warn(
            &name("controller state"),
            format!("{other} ({counters})"),
            format!("ip -details -statistics link show {iface}"),
        ),
    });
    out
}

/// The qdisc queue against the frames the gateway queues at once.
fn txqueuelen_check(spec: &BusSpec, link: &LinkFacts, is_vcan: bool) -> Check {
    let iface = spec.interface.as_str();
    let name = format!("{iface} txqueuelen");
    let need = spec.frames_per_cycle;
    let fix = format!("ip link set {iface} txqueuelen 100");
    match link.txqlen {
        Some(0) if is_vcan => Check::pass(
            &name,
            "0 (vcan has no queue: frames go straight to the receivers)",
        ),
        Some(q) if q >= need => Check::pass(
            &name,
            format!("{q} frames, at least the {need} the gateway queues at once"),
        ),
        Some(q) => Check::fail(
            &name,
            format!(
                "{q} frames: the gateway queues up to {need} at once on bus `{}` (SYNC, RPDOs and \
                 heartbeat of a cycle, or the start-up's NMT and SDO requests); a full queue \
                 loses frames (ENOBUFS)",
                spec.name
            ),
            fix,
        ),
        None => Check::warn(&name, "txqlen not reported", fix),
    }
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(|| "?".to_string(), |x| x.to_string())
}
