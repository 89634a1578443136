//! Why a gateway run stopped short: every reason names the node or chain and what to check.

use core::fmt;

use canbus::IfaceName;
use canopen::cia402::State;
use canopen::sdo::SdoError;

use super::law_seam::LawFault;

/// A fault that ended (or prevented) a run. Start-up faults leave every drive disabled; faults
/// in the cycle quick-stop every drive first.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GatewayFault {
    #[error(
        "no boot-up or heartbeat from node(s) {nodes:?} within {waited_ms} ms: check power, \
         wiring, termination, bit rate and node IDs (canopen.drive[].node_id, canopen.vision.node_id)"
    )]
    MissingNodes { nodes: Vec<u8>, waited_ms: u64 },
    #[error(
        "node {node}: {what} (0x{index:04X}:{sub:02X}) is 0x{actual:08X}, the configuration expects 0x{expected:08X}"
    )]
    Identity {
        node: u8,
        what: &'static str,
        index: u16,
        sub: u8,
        expected: u32,
        actual: u32,
    },
    #[error("node {node}: {what} (0x{index:04X}:{sub:02X}) failed: {error}")]
    Configure {
        node: u8,
        what: &'static str,
        index: u16,
        sub: u8,
        error: SdoError,
    },
    #[error(
        "node {node}: modes of operation display is {actual}, {expected} was requested (waited {waited_ms} ms)"
    )]
    ModeDisplay {
        node: u8,
        expected: i8,
        actual: i8,
        waited_ms: u64,
    },
    /// A unit object of a drive (0x608F, 0x60A9, 0x6091 gear, 0x6092 feed) differs from the
    /// configuration's.
    #[error(
        "node {node}: {what} (0x{index:04X}:{sub:02X}) is {drive} (0x{drive:08X}) on the drive, \
         the configuration gives {config} (0x{config:08X}): set canopen.drive's units \
         (increments_per_rev, velocity_unit, velocity_factor, gear_motor_revs, gear_shaft_revs) \
         to the drive's, or the drive's parameter to the configuration's"
    )]
    Units {
        node: u8,
        what: &'static str,
        index: u16,
        sub: u8,
        drive: u32,
        config: u32,
    },
    /// A fixed PDO mapping of a drive is not the one the configuration's layout needs.
    #[error(
        "node {node}: PDO mapping 0x{index:04X} is fixed (read-only in its EDS) and maps {}, \
         the configuration's [canopen.pdo] maps {}: make the layout's PDO equal to the \
         drive's fixed one",
        mapping_text(.actual), mapping_text(.expected)
    )]
    FixedMapping {
        node: u8,
        index: u16,
        /// Raw entries (index << 16 | sub << 8 | bits) the configuration maps.
        expected: Vec<u32>,
        /// What the drive maps.
        actual: Vec<u32>,
    },
    /// The drive read 0x6076 as 0: no unit for its torque objects.
    #[error(
        "node {node}: motor rated torque (0x6076:00) reads 0 mN m: set it on the drive (its \
         torque objects are per mille of it)"
    )]
    RatedTorque { node: u8 },
    /// Homing (reference = "homing") did not establish the reference.
    #[error(
        "node {node}: homing with method {method} (0x6098) {failure} (statusword 0x{statusword:04X}) \
         after {waited_ms} ms: nothing was enabled; check the home switch and canopen.drive's \
         homing_method / homing_timeout_ms"
    )]
    Homing {
        node: u8,
        method: i8,
        failure: HomingFailure,
        statusword: u16,
        waited_ms: u64,
    },
    /// The drive did not reach a CiA 402 state the start-up asked of it by SDO (homing).
    #[error(
        "node {node}: {what}: statusword 0x{statusword:04X} does not show the state within \
         {waited_ms} ms (mask 0x{mask:04X}, want 0x{value:04X}); check the drive for faults"
    )]
    SdoState {
        node: u8,
        what: &'static str,
        statusword: u16,
        mask: u16,
        value: u16,
        waited_ms: u64,
    },
    #[error("node {node} did not become operational after NMT start within {waited_ms} ms")]
    NotOperational { node: u8, waited_ms: u64 },
    #[error("chain {chain} (node {node}) could not be enabled: {reason}")]
    Enable { chain: u8, node: u8, reason: String },
    #[error(
        "node {node} rebooted during the run (boot-up received): its PDO configuration is lost"
    )]
    NodeRebooted { node: u8 },
    #[error("heartbeat of node {node} lost (no heartbeat for {timeout_ms} ms)")]
    HeartbeatLost { node: u8, timeout_ms: u64 },
    #[error("emergency from node {node}: 0x{code:04X} {text}")]
    Emergency {
        node: u8,
        code: u16,
        text: &'static str,
    },
    #[error(
        "emergency from node {node}, which the configuration does not name: 0x{code:04X} {text} \
         (safety.foreign_emcy = \"stop\")"
    )]
    ForeignEmergency {
        node: u8,
        code: u16,
        text: &'static str,
    },
    #[error("chain {chain} (node {node}) left operation enabled: it is in {state:?}")]
    DriveLeftOperation { chain: u8, node: u8, state: State },
    #[error(
        "chain {chain}: following error {error_mm:.3} mm exceeds safety.max_following_error_mm = {limit_mm} mm"
    )]
    FollowingError {
        chain: u8,
        error_mm: f64,
        limit_mm: f64,
    },
    #[error(
        "chain {chain}: slider speed {speed_mm_s:.1} mm/s exceeds safety.max_slider_speed_mm_s = {limit_mm_s} mm/s"
    )]
    Speed {
        chain: u8,
        speed_mm_s: f64,
        limit_mm_s: f64,
    },
    #[error(
        "slider {chain} at {position_mm:.3} mm is outside its software limits \
         {min_mm} ..= {max_mm} mm (safety.slider_min_mm / slider_max_mm)"
    )]
    SliderLimit {
        chain: u8,
        position_mm: f64,
        min_mm: f64,
        max_mm: f64,
    },
    #[error(
        "the measured pose (y {y_mm:.3} mm, z {z_mm:.3} mm, beta {beta_deg:.4} deg) leaves the \
         workspace: margin {margin_mm:.3} mm, safety.min_workspace_margin_mm = {limit_mm} mm"
    )]
    Workspace {
        y_mm: f64,
        z_mm: f64,
        beta_deg: f64,
        /// The smallest `L_i - |d_i|`; NaN when the pose has no configuration at all.
        margin_mm: f64,
        limit_mm: f64,
    },
    #[error("node {node}: no TPDO for {cycles} consecutive cycles (safety.max_missed_tpdo_cycles)")]
    MissedTpdo { node: u8, cycles: u32 },
    /// The control law refused to start or to go on (its own error, behind the seam).
    #[error("{0}")]
    Law(#[from] LawFault),
    #[error("node {node}: drive did not reach a safe state within {waited_ms} ms")]
    SafeStateTimeout { node: u8, waited_ms: u64 },
    /// The bus went bus-off or its link down mid-run (`Gateway::handle_bus_event`): the
    /// drives the shell could still reach were quick-stopped, the others are left to their
    /// heartbeat consumers (0x1016, the abort-connection reaction 0x6007 = quick stop).
    #[error(
        "CAN {iface} {loss}: quick stop sent to {reached}; {left} left to their heartbeat \
         consumers"
    )]
    BusLost {
        iface: IfaceName,
        loss: BusLoss,
        /// Enabled drives that were reachable and got the quick stop.
        reached: ChainSet,
        /// Drives the gateway could not reach.
        left: ChainSet,
    },
}

/// How homing failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HomingFailure {
    /// Statusword bit 13: homing error.
    Error,
    /// Neither attained (bit 12) nor an error within the timeout.
    Timeout,
}

impl fmt::Display for HomingFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            HomingFailure::Error => "ended in a homing error (statusword bit 13)",
            HomingFailure::Timeout => "was not attained (statusword bit 12) in time",
        })
    }
}

/// A PDO mapping as `[6041:00/16, 6064:00/32]`.
fn mapping_text(raw: &[u32]) -> String {
    let entries: Vec<String> = raw
        .iter()
        .map(|r| format!("{:04X}:{:02X}/{}", r >> 16, (r >> 8) & 0xFF, r & 0xFF))
        .collect();
    format!("[{}]", entries.join(", "))
}

/// How a bus was lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusLoss {
    /// The controller went bus-off (TX error counter past 255).
    BusOff,
    /// The interface went down or away (`ENETDOWN`, `ENODEV`).
    LinkDown,
}

impl fmt::Display for BusLoss {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BusLoss::BusOff => "bus-off",
            BusLoss::LinkDown => "link down",
        })
    }
}

/// A set of chains (1..=4), bit `chain - 1`; displayed "chains 1, 2" or "no drive", without
/// allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChainSet(pub u8);

impl ChainSet {
    /// Adds `chain` (1..=8).
    pub fn insert(&mut self, chain: u8) {
        self.0 |= 1 << (chain.clamp(1, 8) - 1);
    }
    /// Whether `chain` is in the set.
    pub fn contains(self, chain: u8) -> bool {
        (1..=8).contains(&chain) && self.0 & (1 << (chain - 1)) != 0
    }
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

impl fmt::Display for ChainSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("no drive");
        }
        let one = self.0.count_ones() == 1;
        f.write_str(if one { "chain " } else { "chains " })?;
        let mut sep = "";
        for c in (1..=8).filter(|&c| self.contains(c)) {
            write!(f, "{sep}{c}")?;
            sep = ", ";
        }
        Ok(())
    }
}
