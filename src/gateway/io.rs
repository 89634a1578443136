//! What goes in and out of the gateway besides frames: how it is paced and configured
//! ([`Pacing`], [`Settings`]), where it is ([`Phase`]), what it reports ([`GatewayEvent`],
//! [`CycleRecord`], [`GatewayStats`]) and how the run ended ([`Outcome`]).

use canopen::sdo::ClientConfig;
use canopen::wire::emcy::ErrorCode;
use canopen::{Duration, Instant, NodeId};
use hilgate_config::{Config, ForeignEmcy};

use canbus::{BusState, ErrorCounters, IfaceName};

use super::fault::{BusLoss, ChainSet, GatewayFault};
use super::law_seam::{LawInput, LawOutput};

/// How the cycle is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// SYNC strictly every period; the law runs at 3/4 of the period with whatever arrived.
    RealTime,
    /// The law waits for every drive's TPDOs; the next SYNC waits for the commands.
    Lockstep,
}

/// Where the gateway is (see the [gateway](super) docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Boot,
    Configure,
    Start,
    Enable,
    Run,
    Ramp,
    SafeStop,
    Done,
}

impl Phase {
    /// The phases in which SYNC runs (enable, run, the controlled and the safe stop): the
    /// real-time loop sleeps to its deadlines then, and measures its timing.
    pub const fn is_cyclic(self) -> bool {
        matches!(
            self,
            Phase::Enable | Phase::Run | Phase::Ramp | Phase::SafeStop
        )
    }
}

/// Why the run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The trajectory (or the configured number of cycles) is complete.
    Completed,
    /// A stop was requested (SIGINT/SIGTERM); the drives were ramped down and disabled.
    Stopped,
    /// A fault; the drives were quick-stopped (or never enabled).
    Faulted(GatewayFault),
}

/// One cycle, as the shell logs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// Motion cycle index (0 at the first cycle of Run), or `None` while enabling/stopping.
    pub motion_cycle: Option<u64>,
    /// SYNC count since the cycle began.
    pub sync: u64,
    pub sync_at: Instant,
    pub computed_at: Instant,
    pub input: LawInput,
    pub output: LawOutput,
    /// Targets sent: velocities (increments/s) of chains 1..3, torque (per mille) of chain 4.
    pub target_velocity: [i32; 3],
    pub target_torque: i16,
    pub controlword: [u16; 4],
    pub statusword: [u16; 4],
    /// Drives whose TPDOs were missing this cycle (bit per chain).
    pub missed: u8,
    pub saturated: bool,
}

/// What the gateway reports.
// `Cycle` is large, and it is the one event of every cycle: boxing it would allocate there.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum GatewayEvent {
    PhaseChanged {
        at: Instant,
        phase: Phase,
    },
    NodeSeen {
        at: Instant,
        node: NodeId,
    },
    NodeConfigured {
        at: Instant,
        node: NodeId,
    },
    DriveEnabled {
        at: Instant,
        chain: u8,
    },
    Cycle(CycleRecord),
    /// Something worth a line in the log that does not stop the run.
    Warning {
        at: Instant,
        warning: Warning,
    },
    Finished {
        at: Instant,
        outcome: Outcome,
    },
}

/// Something worth a line in the log that does not stop the run; its [`Display`] is that
/// line (the shell formats it, outside the cycle).
///
/// [`Display`]: std::fmt::Display
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Warning {
    /// An emergency outside the motion (start-up, enable, stopping): no fault, only logged.
    Emergency { node: NodeId, code: ErrorCode },
    /// An emergency of a node the configuration does not name (`safety.foreign_emcy = "warn"`).
    ForeignEmergency { node: NodeId, code: ErrorCode },
    /// The first vision frame of the run whose status (0x2001) is not valid, or occluded, after
    /// a valid one: it and every later such frame are not used (counted in
    /// [`GatewayStats::vision_rejected`]).
    VisionRejected { frame: u16, status: VisionStatus },
    /// At the end of a run with rejected vision frames: how many.
    VisionRejectedTotal { frames: u64 },
    /// The bus's controller changed fault-confinement state without losing the bus
    /// (error-active, warning, passive): the run goes on.
    BusState {
        iface: IfaceName,
        state: BusState,
        counters: Option<ErrorCounters>,
    },
    /// The controller lost frames in its RX and/or TX buffer.
    BusOverflow {
        iface: IfaceName,
        rx: bool,
        tx: bool,
    },
    /// Bus errors (protocol violations, lost arbitration, TX timeouts, transceiver): `count`
    /// since the last such warning, at most one a second; `classes` the `CAN_ERR_*` bits seen.
    BusErrors {
        iface: IfaceName,
        count: u64,
        classes: u32,
        counters: Option<ErrorCounters>,
    },
    /// The controller restarted after bus-off, or the link is up again: the run is not
    /// resumed (motion never resumes by itself).
    BusRecovered { iface: IfaceName, link: bool },
    /// A bus was lost: which enabled drives got the quick stop and which are left to their
    /// heartbeat consumers.
    BusLost {
        iface: IfaceName,
        loss: BusLoss,
        reached: ChainSet,
        left: ChainSet,
    },
}

impl Warning {
    /// The `/events` code of the warning (docs/mcap.md): 10 for the node and vision warnings,
    /// 40..=44 for the bus's (state, overflow, bus errors, recovered, lost), so a reader can
    /// pick them without parsing the text.
    pub const fn code(&self) -> u16 {
        match self {
            Warning::Emergency { .. }
            | Warning::ForeignEmergency { .. }
            | Warning::VisionRejected { .. }
            | Warning::VisionRejectedTotal { .. } => 10,
            Warning::BusState { .. } => 40,
            Warning::BusOverflow { .. } => 41,
            Warning::BusErrors { .. } => 42,
            Warning::BusRecovered { .. } => 43,
            Warning::BusLost { .. } => 44,
        }
    }
}

/// The vision node's status byte (object 0x2001, `config/vision.eds`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VisionStatus(pub u8);

impl VisionStatus {
    /// Bit 0: the pose is valid.
    pub const VALID: u8 = 1 << 0;
    /// Bit 1: the left camera works.
    pub const LEFT_OK: u8 = 1 << 1;
    /// Bit 2: the right camera works.
    pub const RIGHT_OK: u8 = 1 << 2;
    /// Bit 3: the marker is occluded.
    pub const OCCLUDED: u8 = 1 << 3;

    /// Whether the frame's pose may be used: valid and not occluded.
    pub fn usable(self) -> bool {
        self.0 & Self::VALID != 0 && self.0 & Self::OCCLUDED == 0
    }
}

impl std::fmt::Display for VisionStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "0x{:02X} (", self.0)?;
        let mut sep = "";
        for (bit, name) in [
            (Self::VALID, "valid"),
            (Self::LEFT_OK, "left ok"),
            (Self::RIGHT_OK, "right ok"),
            (Self::OCCLUDED, "occluded"),
        ] {
            if self.0 & bit != 0 {
                write!(f, "{sep}{name}")?;
                sep = ", ";
            }
        }
        if self.0 & Self::VALID == 0 {
            write!(f, "{sep}not valid")?;
        }
        f.write_str(")")
    }
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Warning::Emergency { node, code } => write!(f, "EMCY from node {node}: {code}"),
            Warning::ForeignEmergency { node, code } => write!(
                f,
                "EMCY from node {node}, which the configuration does not name: {code} \
                 (ignored, safety.foreign_emcy = \"warn\")"
            ),
            Warning::VisionRejected { frame, status } => write!(
                f,
                "vision frame {frame} has status {status}: not used; later such frames are \
                 counted, not logged"
            ),
            Warning::BusState {
                iface,
                state,
                counters,
            } => {
                write!(f, "CAN {iface}: controller {}", state_name(*state))?;
                if let Some(c) = counters {
                    write!(f, " (TX errors {}, RX errors {})", c.tx, c.rx)?;
                }
                f.write_str("; the run goes on")
            }
            Warning::BusOverflow { iface, rx, tx } => write!(
                f,
                "CAN {iface}: controller {} buffer overflow, frames lost",
                match (rx, tx) {
                    (true, true) => "RX and TX",
                    (false, true) => "TX",
                    _ => "RX",
                }
            ),
            Warning::BusErrors {
                iface,
                count,
                classes,
                counters,
            } => {
                write!(
                    f,
                    "CAN {iface}: {count} bus error(s), classes 0x{classes:X}"
                )?;
                if let Some(c) = counters {
                    write!(f, " (TX errors {}, RX errors {})", c.tx, c.rx)?;
                }
                f.write_str("; at most one line a second")
            }
            Warning::BusRecovered { iface, link } => write!(
                f,
                "CAN {iface}: {}; the run is not resumed",
                if *link {
                    "link up again"
                } else {
                    "controller restarted after bus-off"
                }
            ),
            Warning::BusLost {
                iface,
                loss,
                reached,
                left,
            } => write!(
                f,
                "CAN {iface} {loss}: quick stop sent to {reached}; {left} left to their \
                 heartbeat consumers"
            ),
            Warning::VisionRejectedTotal { frames } => {
                write!(
                    f,
                    "{frames} vision frame(s) not used (status not valid or occluded)"
                )
            }
        }
    }
}

/// The name of a fault-confinement state in the log.
pub(super) fn state_name(s: BusState) -> &'static str {
    match s {
        BusState::ErrorActive => "error-active",
        BusState::ErrorWarning => "error-warning",
        BusState::ErrorPassive => "error-passive",
        BusState::BusOff => "bus-off",
    }
}

/// Counters of the whole run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GatewayStats {
    pub syncs: u64,
    pub motion_cycles: u64,
    pub missed_tpdos: u64,
    pub saturations: u64,
    pub sdo_operations: u64,
    /// Frames ignored: of nodes the configuration does not name, extended and remote frames.
    pub foreign_frames: u64,
    /// Vision frames not used after the node's first valid one: status (0x2001) not valid, or
    /// occluded.
    pub vision_rejected: u64,
    /// Vision frames not used before the node's first valid one (it had measured nothing yet).
    pub vision_not_ready: u64,
    /// Bus-state events handed to the gateway (`handle_bus_event`).
    pub bus_events: u64,
    /// Of those, plain bus errors (protocol, arbitration, TX timeout, transceiver).
    pub bus_errors: u64,
    /// Paced: SYNC periods skipped because the gateway woke more than a period late (the
    /// grid is kept; see docs/realtime.md). Always 0 in lockstep.
    pub skipped_syncs: u64,
}

/// Settings derived from the configuration and the run's options.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub cycle: Duration,
    pub pacing: Pacing,
    pub boot_timeout: Duration,
    pub sdo: ClientConfig,
    pub enable_timeout: Duration,
    pub heartbeat_period: Duration,
    pub heartbeat_timeout: Duration,
    pub safe_state_timeout: Duration,
    pub max_following_error_rad: f64,
    pub max_speed_rad_s: f64,
    pub max_missed_cycles: u32,
    pub stop_ramp_s: f64,
    /// Send NMT reset communication to all nodes first (a clean, known start).
    pub reset_at_start: bool,
    /// Stop (controlled) after this many motion cycles.
    pub max_motion_cycles: Option<u64>,
    /// The master's own node ID (its heartbeat).
    pub master_node: NodeId,
    /// Lockstep: how long a cycle waits for its TPDOs before it computes with what came.
    /// Over a bus (another process answers, maybe in a slow guest) 2 s; in-process, where the
    /// simulator answers a SYNC at its instant of virtual time, one cycle
    /// ([`Settings::in_process`]): a TPDO not there by then is lost, and waiting longer would
    /// only move the clock on while the plant stands still. Fault-free runs never reach it, so
    /// it changes none of their frames.
    pub lockstep_tpdo_timeout: Duration,
    /// An EMCY of a node the configuration does not name: warn or stop.
    pub foreign_emcy: ForeignEmcy,
}

impl Settings {
    pub fn from_config(c: &Config, pacing: Pacing) -> Settings {
        let co = &c.canopen;
        let mm_to_rad = std::f64::consts::TAU / c.geometry.pitch_mm;
        Settings {
            cycle: co.cycle(),
            pacing,
            boot_timeout: Duration::from_millis(co.boot_timeout_ms.into()),
            sdo: ClientConfig {
                timeout: Duration::from_millis(co.sdo_timeout_ms.into()),
                retries: co.sdo_retries,
                ..ClientConfig::default()
            },
            enable_timeout: Duration::from_millis(co.enable_timeout_ms.into()),
            heartbeat_period: Duration::from_millis(co.heartbeat_producer_ms.into()),
            heartbeat_timeout: Duration::from_millis(co.heartbeat_consumer_timeout_ms.into()),
            safe_state_timeout: Duration::from_millis(c.safety.safe_state_timeout_ms.into()),
            max_following_error_rad: c.safety.max_following_error_mm * mm_to_rad,
            max_speed_rad_s: c.safety.max_slider_speed_mm_s * mm_to_rad,
            max_missed_cycles: c.safety.max_missed_tpdo_cycles,
            stop_ramp_s: c.safety.stop_ramp_s,
            reset_at_start: true,
            max_motion_cycles: None,
            master_node: NodeId::new(co.master_node_id).unwrap_or(NodeId::new(127).expect("127")),
            lockstep_tpdo_timeout: Duration::from_secs(2),
            foreign_emcy: c.safety.foreign_emcy,
        }
    }

    /// The settings for a lockstep run against the in-process simulator on a virtual clock:
    /// a cycle waits at most one period for its TPDOs (see
    /// [`lockstep_tpdo_timeout`](Self::lockstep_tpdo_timeout)).
    #[must_use]
    pub fn in_process(mut self) -> Settings {
        if self.pacing == Pacing::Lockstep {
            self.lockstep_tpdo_timeout = self.cycle;
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_emergency_warning_reads_as_the_log_line() {
        let node = NodeId::new(3).unwrap();
        let w = Warning::Emergency {
            node,
            code: ErrorCode::from(0x2310),
        };
        // The /events text of the log, as it was when the cycle formatted it.
        assert_eq!(
            w.to_string(),
            "EMCY from node 3: 0x2310 (continuous over-current)"
        );
    }

    #[test]
    fn the_vision_status_decodes_bit_by_bit() {
        // hil-sim's frames: valid with both cameras; occluded (bit 0 cleared, bit 3 set).
        let ok = VisionStatus(0x07);
        assert!(ok.usable());
        assert_eq!(ok.to_string(), "0x07 (valid, left ok, right ok)");
        let occluded = VisionStatus(0x0E);
        assert!(!occluded.usable());
        assert_eq!(
            occluded.to_string(),
            "0x0E (left ok, right ok, occluded, not valid)"
        );
        // Valid but occluded, and not valid though nothing is occluded: neither is used.
        assert!(!VisionStatus(0x09).usable());
        assert!(!VisionStatus(0x06).usable());
        assert!(VisionStatus(0x01).usable());
        let w = Warning::VisionRejected {
            frame: 12,
            status: occluded,
        };
        assert_eq!(
            w.to_string(),
            "vision frame 12 has status 0x0E (left ok, right ok, occluded, not valid): not \
             used; later such frames are counted, not logged"
        );
    }

    #[test]
    fn a_foreign_emergency_warning_names_the_node_code_and_key() {
        let w = Warning::ForeignEmergency {
            node: NodeId::new(42).unwrap(),
            code: ErrorCode::from(0x2310),
        };
        assert_eq!(
            w.to_string(),
            "EMCY from node 42, which the configuration does not name: 0x2310 (continuous \
             over-current) (ignored, safety.foreign_emcy = \"warn\")"
        );
    }
}
