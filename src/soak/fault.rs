//! The soak's fault catalogue: what each run injects, drawn from the soak's seed, and the
//! reaction the gateway must show for it (docs/soak.md, "Faults").
//!
//! Two sources, as in the fault HIL suite: hil-sim's own faults (`[[simulation.fault]]`,
//! `hilgate_config::faults`), and the fault-injection bus between the gateway and the
//! in-memory bus (`canbus::FaultBus`: the gateway's controller going bus-off, its link lost,
//! error frames, frames lost on the way in, a full TX queue). Every fault starts right after
//! a SYNC of the gateway's (`at_sync`, counted from the first): hil-sim's on its SYNC clock
//! (`at_s = at_sync * cycle`), the bus's armed by the soak's harness when it sends that SYNC,
//! so both are placed in simulated time and a seed gives the same faults at the same SYNCs.

use std::fmt;

use canopen::Duration;
use hilgate_config::{Config, FaultKind as SimKind, SimFault};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// What a soak run injects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SoakFaultKind {
    /// hil-sim: a drive faults with an EMCY code.
    DriveFault,
    /// hil-sim: a drive stops its heartbeat.
    HeartbeatStop,
    /// hil-sim: a drive power-cycles (boot-up mid-run, PDO configuration lost).
    DriveReboot,
    /// hil-sim: every frame a drive sends is lost for a while.
    FrameLoss,
    /// hil-sim: a drive's TPDOs are dropped at every SYNC.
    LateTpdo,
    /// hil-sim: the vision node's marker is occluded for a while.
    VisionOccluded,
    /// hil-sim: the simulated nodes' own bus-off (nothing in or out, then EMCY 0x8140).
    SimBusOff,
    /// Fault bus: the gateway's controller goes bus-off for a while.
    BusOff,
    /// Fault bus: the gateway's interface goes down for a while.
    LinkDown,
    /// Fault bus: an error-passive error frame, then error-active again.
    ErrorPassive,
    /// Fault bus: the drives' TPDOs lost on the way to the gateway, with a probability.
    TpdoLoss,
    /// Fault bus: RPDO sends refused as by a full TX queue (`ENOBUFS`), with a probability.
    TxQueueFull,
}

impl SoakFaultKind {
    /// Every kind, in the order of the soak's report.
    pub const ALL: [SoakFaultKind; 12] = [
        SoakFaultKind::DriveFault,
        SoakFaultKind::HeartbeatStop,
        SoakFaultKind::DriveReboot,
        SoakFaultKind::FrameLoss,
        SoakFaultKind::LateTpdo,
        SoakFaultKind::VisionOccluded,
        SoakFaultKind::SimBusOff,
        SoakFaultKind::BusOff,
        SoakFaultKind::LinkDown,
        SoakFaultKind::ErrorPassive,
        SoakFaultKind::TpdoLoss,
        SoakFaultKind::TxQueueFull,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SoakFaultKind::DriveFault => "drive_fault",
            SoakFaultKind::HeartbeatStop => "heartbeat_stop",
            SoakFaultKind::DriveReboot => "drive_reboot",
            SoakFaultKind::FrameLoss => "frame_loss",
            SoakFaultKind::LateTpdo => "late_tpdo",
            SoakFaultKind::VisionOccluded => "vision_occluded",
            SoakFaultKind::SimBusOff => "sim_bus_off",
            SoakFaultKind::BusOff => "bus_off",
            SoakFaultKind::LinkDown => "link_down",
            SoakFaultKind::ErrorPassive => "error_passive",
            SoakFaultKind::TpdoLoss => "tpdo_loss",
            SoakFaultKind::TxQueueFull => "tx_queue_full",
        }
    }

    /// The kind named `name` ([`SoakFaultKind::name`]).
    pub fn from_name(name: &str) -> Option<SoakFaultKind> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Whether it comes from the fault-injection bus (else from hil-sim).
    pub fn on_fault_bus(self) -> bool {
        matches!(
            self,
            SoakFaultKind::BusOff
                | SoakFaultKind::LinkDown
                | SoakFaultKind::ErrorPassive
                | SoakFaultKind::TpdoLoss
                | SoakFaultKind::TxQueueFull
        )
    }
}

impl fmt::Display for SoakFaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// How a fault is injected.
#[derive(Debug, Clone, PartialEq)]
pub enum Injection {
    /// A `[[simulation.fault]]` of hil-sim (its `at_s` on the SYNC clock).
    Sim(SimFault),
    /// A bus-off window of the gateway's controller.
    BusOff { duration: Duration },
    /// A link-down window of the gateway's interface.
    LinkDown { duration: Duration },
    /// An error-passive error frame, error-active again `recover_after` later.
    ErrorPassive { recover_after: Duration },
    /// Each TPDO (TPDO1..4: 0x180, 0x280, 0x380, 0x480 + node) lost on the way in with this
    /// probability, to the end of the run.
    TpdoLoss { probability: f64 },
    /// Each RPDO send (RPDO1..4: 0x200, 0x300, 0x400, 0x500 + node) refused with `ENOBUFS`
    /// with this probability, to the end of the run.
    TxQueueFull { probability: f64 },
}

/// How the gateway must react, seen in its summary and its log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "outcome")]
pub enum Expected {
    /// The run faults; the summary's fault text starts with one of `fault_prefixes`; the
    /// log's `/events` has the fault (code 20, `fault: ...`).
    Faulted { fault_prefixes: Vec<String> },
    /// The run goes on to its end (or, with `or_fault_prefixes`, may fault that way); the
    /// log's `/events` has an event with `event_code` (0: the check is on the summary and
    /// the cycle records instead).
    Survived {
        event_code: u16,
        or_fault_prefixes: Vec<String>,
    },
}

/// One drawn fault.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnFault {
    pub kind: SoakFaultKind,
    /// The gateway's SYNC (counted from 1) right after which it starts.
    pub at_sync: u64,
    /// The drive it hits (`None`: no single node).
    pub node: Option<u8>,
    pub injection: Injection,
    pub expected: Expected,
    /// Chains (bit `chain - 1`) the fault makes unreachable for the gateway (a lost bus, a
    /// silent node): left to their heartbeat consumers, they may still be enabled when the
    /// gateway is done and must not be once the consumer time has passed.
    pub left_to_consumers: u8,
}

impl DrawnFault {
    /// One line: the kind, its SYNC and its parameters.
    pub fn describe(&self) -> String {
        let node = self.node.map(|n| format!(" node {n}")).unwrap_or_default();
        let what = match &self.injection {
            Injection::Sim(f) => {
                let mut s = String::new();
                if let Some(c) = f.code {
                    s += &format!(" code 0x{c:04X}");
                }
                if let Some(d) = f.duration_s {
                    s += &format!(" for {:.3} s", d);
                }
                if let Some(x) = f.fraction {
                    s += &format!(" fraction {x}");
                }
                if let Some(e) = f.every {
                    s += &format!(" every {e}");
                }
                s
            }
            Injection::BusOff { duration } | Injection::LinkDown { duration } => {
                format!(" for {} ms", duration.as_millis())
            }
            Injection::ErrorPassive { recover_after } => {
                format!(" for {} ms", recover_after.as_millis())
            }
            Injection::TpdoLoss { probability } | Injection::TxQueueFull { probability } => {
                format!(" probability {probability}")
            }
        };
        format!("{} at SYNC {}{node}{what}", self.kind, self.at_sync)
    }
}

/// The SYNC window faults are drawn in: after the vision calibration's hold, in the motion.
#[derive(Debug, Clone, Copy)]
pub struct Window {
    pub first_sync: u64,
    pub last_sync: u64,
}

fn node_of(config: &Config, chain: u8) -> u8 {
    config.drive(chain).map(|d| d.node_id).unwrap_or(chain)
}

fn prefixes(items: &[String]) -> Vec<String> {
    items.to_vec()
}

/// What names node `n` as the reason a run faulted when it went silent (heartbeat, TPDOs).
fn silent_node(n: u8) -> Vec<String> {
    prefixes(&[
        format!("node {n}: no TPDO for "),
        format!("heartbeat of node {n} lost"),
    ])
}

/// Draws the fault of `kind` for a run of `config`, from `rng`.
pub fn draw(
    kind: SoakFaultKind,
    config: &Config,
    window: Window,
    rng: &mut ChaCha8Rng,
) -> DrawnFault {
    let at_sync = rng.random_range(window.first_sync..=window.last_sync);
    let cycle_s = config.canopen.cycle().as_secs_f64();
    let at_s = at_sync as f64 * cycle_s;
    let chain = rng.random_range(1..=4u8);
    let n = node_of(config, chain);
    let ms =
        |lo: u64, hi: u64, rng: &mut ChaCha8Rng| Duration::from_millis(rng.random_range(lo..=hi));
    let sim = |k: SimKind| SimFault::new(k, at_s);
    let (node, injection, expected) = match kind {
        SoakFaultKind::DriveFault => {
            const CODES: [u16; 4] = [0x2310, 0x3210, 0x4310, 0x7121];
            let code = CODES[rng.random_range(0..CODES.len())];
            let mut f = sim(SimKind::DriveFault);
            f.node = Some(n);
            f.code = Some(code);
            let expected = Expected::Faulted {
                fault_prefixes: vec![format!("emergency from node {n}: 0x{code:04X}")],
            };
            (Some(n), Injection::Sim(f), expected)
        }
        SoakFaultKind::HeartbeatStop => {
            let mut f = sim(SimKind::HeartbeatStop);
            f.node = Some(n);
            let expected = Expected::Faulted {
                fault_prefixes: vec![format!("heartbeat of node {n} lost")],
            };
            (Some(n), Injection::Sim(f), expected)
        }
        SoakFaultKind::DriveReboot => {
            let mut f = sim(SimKind::DriveReboot);
            f.node = Some(n);
            let mut p = silent_node(n);
            p.push(format!("node {n} rebooted during the run"));
            (
                Some(n),
                Injection::Sim(f),
                Expected::Faulted { fault_prefixes: p },
            )
        }
        SoakFaultKind::FrameLoss => {
            let mut f = sim(SimKind::FrameLoss);
            f.node = Some(n);
            f.fraction = Some(1.0);
            f.duration_s = Some(ms(100, 400, rng).as_secs_f64());
            // In lockstep the next SYNC waits for the cycle's TPDOs: a silence shorter than
            // the heartbeat consumer time can cost a single cycle, within
            // `safety.max_missed_tpdo_cycles`. Then the run completes with the loss counted.
            (
                Some(n),
                Injection::Sim(f),
                Expected::Survived {
                    event_code: 0,
                    or_fault_prefixes: silent_node(n),
                },
            )
        }
        SoakFaultKind::LateTpdo => {
            let mut f = sim(SimKind::LateTpdo);
            f.node = Some(n);
            f.every = Some(1);
            (
                Some(n),
                Injection::Sim(f),
                Expected::Faulted {
                    fault_prefixes: vec![format!("node {n}: no TPDO for ")],
                },
            )
        }
        SoakFaultKind::VisionOccluded => {
            let mut f = sim(SimKind::VisionOccluded);
            f.duration_s = Some(ms(50, 300, rng).as_secs_f64());
            let expected = Expected::Survived {
                event_code: 10,
                or_fault_prefixes: Vec::new(),
            };
            (None, Injection::Sim(f), expected)
        }
        SoakFaultKind::SimBusOff => {
            let mut f = sim(SimKind::BusOff);
            f.duration_s = Some(ms(50, 300, rng).as_secs_f64());
            let expected = Expected::Faulted {
                fault_prefixes: prefixes(&[
                    "node ".into(),
                    "heartbeat of node ".into(),
                    "emergency from node ".into(),
                ]),
            };
            (None, Injection::Sim(f), expected)
        }
        SoakFaultKind::BusOff => (
            None,
            Injection::BusOff {
                duration: ms(200, 1000, rng),
            },
            Expected::Faulted {
                fault_prefixes: vec!["CAN memory bus-off: ".into()],
            },
        ),
        SoakFaultKind::LinkDown => (
            None,
            Injection::LinkDown {
                duration: ms(100, 500, rng),
            },
            Expected::Faulted {
                fault_prefixes: vec!["CAN memory link down: ".into()],
            },
        ),
        SoakFaultKind::ErrorPassive => (
            None,
            Injection::ErrorPassive {
                recover_after: ms(50, 300, rng),
            },
            Expected::Survived {
                event_code: 40,
                or_fault_prefixes: Vec::new(),
            },
        ),
        SoakFaultKind::TpdoLoss => (
            None,
            Injection::TpdoLoss {
                probability: rng.random_range(1..=10) as f64 / 100.0,
            },
            Expected::Survived {
                event_code: 0,
                or_fault_prefixes: vec!["node ".into()],
            },
        ),
        SoakFaultKind::TxQueueFull => (
            None,
            Injection::TxQueueFull {
                probability: rng.random_range(1..=5) as f64 / 100.0,
            },
            Expected::Survived {
                event_code: crate::run::NOT_SENT_CODE,
                or_fault_prefixes: prefixes(&["node ".into(), "emergency from node ".into()]),
            },
        ),
    };
    let left_to_consumers = match kind {
        SoakFaultKind::HeartbeatStop | SoakFaultKind::DriveReboot | SoakFaultKind::FrameLoss => {
            1 << (chain - 1)
        }
        SoakFaultKind::SimBusOff | SoakFaultKind::BusOff | SoakFaultKind::LinkDown => 0b1111,
        _ => 0,
    };
    DrawnFault {
        kind,
        at_sync,
        node,
        injection,
        expected,
        left_to_consumers,
    }
}
