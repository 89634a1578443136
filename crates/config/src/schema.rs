//! The configuration schema. Every key carries its unit in its name; every struct denies
//! unknown keys, so a typo is an error, not a silently ignored default.

use serde::{Deserialize, Serialize};

use crate::trajectory::TrajectoryConfig;

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub geometry: GeometryConfig,
    pub masses: MassConfig,
    pub motor: MotorConfig,
    /// The redundant chain's drive and motor, in torque mode. Eq. 14 (and so `[motor]`)
    /// describes the speed-mode drives of chains 1-3; without `[motor4]` chain 4 uses `[motor]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motor4: Option<MotorConfig>,
    pub controller: ControllerConfig,
    pub canopen: CanopenConfig,
    pub simulation: SimulationConfig,
    pub trajectory: TrajectoryConfig,
    pub safety: SafetyConfig,
    /// The paced runs' real-time thread; absent: [`RealtimeConfig::default`].
    #[serde(default)]
    pub realtime: crate::realtime::RealtimeConfig,
    /// How `run.mcap` is written; absent: [`crate::LogSection::default`] (zstd chunks).
    /// Written back out only when it is not the default.
    #[serde(default, skip_serializing_if = "crate::LogSection::is_default")]
    pub log: crate::LogSection,
}

/// The gateway's reactions: limits that trigger a quick stop of every drive, and the
/// controlled stop on SIGINT/SIGTERM.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Largest |theta_d - theta| of any chain, as slider travel (mm).
    pub max_following_error_mm: f64,
    /// Largest slider speed measured or commanded (mm/s).
    pub max_slider_speed_mm_s: f64,
    /// Consecutive cycles a drive's TPDO may be missing before the gateway stops.
    pub max_missed_tpdo_cycles: u32,
    /// Controlled stop: time to ramp the reference to rest (s).
    pub stop_ramp_s: f64,
    /// How long the drives may take to reach a safe state after a stop command (ms).
    pub safe_state_timeout_ms: u32,
    /// Largest distance between the measured pose and the trajectory's start (mm).
    pub max_start_offset_mm: f64,
    /// What an emergency (EMCY) of a node the configuration does not name does: a logged
    /// warning (default), or a stop of the run (docs/canopen.md, safety reactions).
    #[serde(default)]
    pub foreign_emcy: ForeignEmcy,
    /// Software position limits of sliders 1-4 (mm, the slider positions `hilgate kinematics
    /// ik` prints, home offset included): the whole trajectory is checked against them before
    /// the motion, and the measured sliders every motion cycle; outside is a quick stop.
    #[serde(default = "default_slider_min_mm")]
    pub slider_min_mm: [f64; 4],
    #[serde(default = "default_slider_max_mm")]
    pub slider_max_mm: [f64; 4],
    /// The smallest workspace margin `L_i - |d_i|` of the measured pose (mm), every motion
    /// cycle: less is a quick stop. Below the planning margin
    /// (`trajectory.limits.min_workspace_margin_mm`), which leaves room for the tracking
    /// error and the stop.
    #[serde(default = "default_runtime_margin_mm")]
    pub min_workspace_margin_mm: f64,
}

fn default_slider_min_mm() -> [f64; 4] {
    [150.0, 150.0, 150.0, -150.0]
}

fn default_slider_max_mm() -> [f64; 4] {
    [370.0, 370.0, 370.0, 150.0]
}

fn default_runtime_margin_mm() -> f64 {
    15.0
}

/// The reaction to an EMCY of a node the configuration does not name (`safety.foreign_emcy`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForeignEmcy {
    /// A warning in the log; the run goes on.
    #[default]
    Warn,
    /// A fault: the drives are quick-stopped, as for an EMCY of a configured drive.
    Stop,
}

/// Mechanism dimensions (paper Fig. 2), in mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct GeometryConfig {
    pub R_mm: f64,
    pub r_mm: f64,
    pub R3_mm: f64,
    pub r3_mm: f64,
    pub L1_mm: f64,
    pub L2_mm: f64,
    pub L3_mm: f64,
    pub pitch_mm: f64,
    pub screw_efficiency: f64,
    /// The pose at which every drive's position actual is zero (after homing).
    pub home_y_mm: f64,
    pub home_z_mm: f64,
    pub home_beta_deg: f64,
}

/// Masses and inertias of the rigid bodies of eq. 11.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassConfig {
    pub platform_kg: f64,
    pub platform_inertia_kg_m2: f64,
    pub leg_kg: f64,
    pub slider_kg: f64,
    pub slider4_kg: f64,
    pub carriage_kg: f64,
    pub gravity_m_s2: f64,
}

/// The servo drive and motor of eq. 14.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorConfig {
    pub k_pre: f64,
    pub k_v: f64,
    pub k_a: f64,
    pub k_i: f64,
    pub k_tp_nm_per_a: f64,
    pub r_p_ohm: f64,
    pub l_p_h: f64,
    pub j_kg_m2: f64,
    pub rated_torque_mnm: u32,
    pub encoder_increments_per_rev: u32,
    pub current_loop_bandwidth_rad_s: f64,
}

/// Which control law runs the non-redundant chains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// Backstepping adaptive SMC with the shunting (bio-inspired) term: the default.
    Bio,
    /// The same with sgn(s): the conventional baseline.
    Smc,
    /// The law exactly as printed (eq. 35/40), for comparison only.
    Paper,
    /// A PD baseline.
    Pd,
    /// `bio` plus a bounded boundary-layer switching term `k_s sat(s / phi)` (issue 15,
    /// docs/control.md section 4a): sgn(s)'s push near the surface, the neuron's smoothness
    /// away from it.
    Biosat,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 5] = [
        ControllerKind::Bio,
        ControllerKind::Smc,
        ControllerKind::Paper,
        ControllerKind::Pd,
        ControllerKind::Biosat,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Bio => "bio",
            ControllerKind::Smc => "smc",
            ControllerKind::Paper => "paper",
            ControllerKind::Pd => "pd",
            ControllerKind::Biosat => "biosat",
        }
    }
}

/// A controller name that is none of [`ControllerKind::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller `{name}`: use one of bio, smc, paper, pd, biosat")]
pub struct UnknownController {
    /// The name as given.
    pub name: String,
}

impl std::str::FromStr for ControllerKind {
    type Err = UnknownController;
    fn from_str(s: &str) -> Result<Self, UnknownController> {
        ControllerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownController { name: s.to_owned() })
    }
}

/// Controller gains (paper section 3, with c2 chosen: docs/control.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub kind: ControllerKind,
    pub c1: f64,
    pub c2: f64,
    pub k1: f64,
    pub k2: f64,
    pub h: f64,
    pub beta: f64,
    pub gamma: f64,
    pub shunting_a: f64,
    pub shunting_b: f64,
    pub shunting_d: f64,
    pub pd_kp_per_s: f64,
    pub pd_kd: f64,
    /// Evaluate the feed-forward for the middle of the interval the command is held over
    /// (docs/control.md section 7).
    #[serde(default = "default_true")]
    pub hold_compensation: bool,
    /// `bio` and `smc` also subtract the observer's estimate of the lumped disturbance D
    /// (docs/control.md section 6).
    #[serde(default = "default_true")]
    pub disturbance_feedforward: bool,
    /// Preload added to the chain-4 force of the minimum-norm distribution (N).
    #[serde(default)]
    pub f4_preload_n: f64,
    /// Observer noise model (docs/control.md section 6): standard deviation of the measured
    /// motor angle (rad).
    #[serde(default = "default_observer_position_noise_rad")]
    pub observer_position_noise_rad: f64,
    /// Standard deviation of the drives' velocity actual value (rad/s).
    #[serde(default = "default_observer_velocity_noise_rad_s")]
    pub observer_velocity_noise_rad_s: f64,
    /// Density of the white noise on theta''' ((rad/s^3)^2 s).
    #[serde(default = "default_observer_jerk_density")]
    pub observer_jerk_density: f64,
    /// Density of the random walk of D ((rad/s^3)^2 / s): how fast the lumped disturbance
    /// may drift.
    #[serde(default = "default_observer_disturbance_density")]
    pub observer_disturbance_density: f64,
    /// Hold at the start pose before the motion while the vision node's measurements
    /// calibrate the slider offsets of chains 1-3 (s); 0: no calibration
    /// (docs/control.md section 10c). Default 2 s.
    #[serde(default = "default_vision_calibration_s")]
    pub vision_calibration_s: f64,
    /// Largest slider offset the calibration accepts (mm).
    #[serde(default = "default_vision_calibration_max_mm")]
    pub vision_calibration_max_mm: f64,
    /// Largest fraction of the vision frames in the calibration's window that may be invalid
    /// or occluded (status 0x2001); more, and the calibration refuses. Default 0.2.
    #[serde(default = "default_vision_calibration_max_invalid_fraction")]
    pub vision_calibration_max_invalid_fraction: f64,
    // ---- issue 15: online identification and the `biosat` switching term ----
    /// Identify each chain's rotor inertia online from the drives' torque actual value
    /// (0x6077) and velocity, and use it in the law and the observer (docs/control.md
    /// section 10d). Default off.
    #[serde(default)]
    pub identification: bool,
    /// `biosat`: weight `k_s` of the boundary-layer term `k_s sat(s / phi)` in `w`
    /// (dimensionless; docs/control.md section 4a).
    #[serde(default = "default_switching_k")]
    pub switching_k: f64,
    /// `biosat`: boundary-layer width `phi` (rad/s^2, units of `s`).
    #[serde(default = "default_switching_phi")]
    pub switching_phi: f64,
}

fn default_switching_k() -> f64 {
    2.0
}
fn default_switching_phi() -> f64 {
    3.0
}

fn default_vision_calibration_s() -> f64 {
    2.0
}
fn default_vision_calibration_max_mm() -> f64 {
    0.5
}
fn default_vision_calibration_max_invalid_fraction() -> f64 {
    0.2
}

fn default_true() -> bool {
    true
}
fn default_observer_position_noise_rad() -> f64 {
    1.4e-5
}
fn default_observer_velocity_noise_rad_s() -> f64 {
    0.05
}
fn default_observer_jerk_density() -> f64 {
    333.0
}
fn default_observer_disturbance_density() -> f64 {
    1e8
}

/// Operation mode of a drive in the cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DriveMode {
    /// Cyclic synchronous velocity (CiA 402 mode 9).
    Csv,
    /// Cyclic synchronous torque (CiA 402 mode 10).
    Cst,
}

/// One drive on the bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveConfig {
    /// Kinematic chain 1..4 (4 is the redundant one).
    pub chain: u8,
    pub node_id: u8,
    pub mode: DriveMode,
    /// Expected identity (0x1018:01 and :02), checked at start-up.
    pub vendor_id: u32,
    pub product_code: u32,
    /// The `[[canopen.bus]]` this drive is on (its `name`); absent: the only bus.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bus: Option<String>,
    // ---- a real drive (crates/config/src/drive.rs, docs/canopen.md "Real drives") ----
    /// The vendor's EDS (relative to the configuration file): objects it marks read-only or
    /// lacks are never written, 0x6076 is read, fixed PDO mappings are verified.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eds: Option<std::path::PathBuf>,
    /// Expected revision number (0x1018:03); absent: any revision.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<u32>,
    /// Position actual increments per motor revolution (0x608F); absent:
    /// `encoder_increments_per_rev` of the drive's motor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub increments_per_rev: Option<u32>,
    /// The unit of 0x606C / 0x60FF; absent: increments per second.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_unit: Option<crate::drive::VelocityUnit>,
    /// One velocity unit of the drive in `velocity_unit` (0.1 for 0.1 rpm); absent: 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_factor: Option<f64>,
    /// The start reference; absent: the drive reads 0 at the home pose at power-on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<crate::drive::Reference>,
    /// 0x6098 homing method (`reference = "homing"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub homing_method: Option<i8>,
    /// How long homing may take (ms); absent: 30 000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub homing_timeout_ms: Option<u32>,
    /// Position actual at the home pose (`reference = "absolute"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_offset_increments: Option<i32>,
    /// Gear between motor and screw (CiA 402 0x6091:01): motor revolutions per
    /// `gear_shaft_revs` screw revolutions; absent with `gear_shaft_revs`: no gear (1:1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gear_motor_revs: Option<u32>,
    /// 0x6091:02: screw (driving shaft) revolutions per `gear_motor_revs`; absent: 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gear_shaft_revs: Option<u32>,
}

/// The vision node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionConfig {
    pub node_id: u8,
    pub vendor_id: u32,
    pub product_code: u32,
    /// The `[[canopen.bus]]` the vision node is on (its `name`); absent: the only bus.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bus: Option<String>,
}

/// One CAN bus of the network (`[[canopen.bus]]`): the gateway serves every configured bus
/// from its one real-time loop (docs/canopen.md, "Several buses").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// What `bus = "NAME"` of a drive or of the vision node refers to.
    pub name: String,
    /// The SocketCAN interface (e.g. `can1`, `vcan1`); absent: the same as `name`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interface: Option<String>,
    /// This bus's bit rate (bit/s); its cyclic load is checked against it and
    /// `canopen.bus_load_budget_pct`.
    pub bitrate_bps: u32,
}

impl BusConfig {
    /// The interface to open: `interface`, or the bus's `name`.
    pub fn interface(&self) -> &str {
        self.interface.as_deref().unwrap_or(&self.name)
    }
}

/// The default `canopen.max_sync_skew_us`.
pub const DEFAULT_MAX_SYNC_SKEW_US: u32 = 200;

/// The bus and the CANopen network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanopenConfig {
    pub bitrate_bps: u32,
    /// The SYNC period (us); use [`CanopenConfig::cycle`] for it as a duration.
    pub cycle_us: u32,
    pub bus_load_budget_pct: f64,
    pub heartbeat_producer_ms: u16,
    pub heartbeat_consumer_timeout_ms: u16,
    pub boot_timeout_ms: u32,
    pub sdo_timeout_ms: u32,
    pub sdo_retries: u8,
    pub enable_timeout_ms: u32,
    /// The gateway's own node ID: its heartbeat is what the drives consume (0x1016).
    pub master_node_id: u8,
    pub drive: Vec<DriveConfig>,
    pub vision: VisionConfig,
    /// The PDO mappings the gateway configures by SDO at start-up.
    pub pdo: crate::pdo::PdoLayout,
    /// The CAN buses (`[[canopen.bus]]`); none: one bus at `bitrate_bps`, on the interface
    /// the command line names, as before buses could be configured.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bus: Vec<BusConfig>,
    /// With several buses: how far apart (us) the SYNCs of one cycle may be sent, first to
    /// last bus. The gateway sends them back to back; a cycle whose SYNCs went out further
    /// apart is counted (`BusSet::late_syncs`). Absent: [`DEFAULT_MAX_SYNC_SKEW_US`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_sync_skew_us: Option<u32>,
}

impl CanopenConfig {
    /// The SYNC period, the control cycle (`cycle_us`).
    #[must_use]
    pub fn cycle(&self) -> canopen::Duration {
        canopen::Duration::from_micros(u64::from(self.cycle_us))
    }

    /// How many buses the network has: the `[[canopen.bus]]` entries, or one without any.
    pub fn bus_count(&self) -> usize {
        self.bus.len().max(1)
    }

    /// The index (in `[[canopen.bus]]` order) of the bus named `name`; `None` names the only
    /// bus (index 0). `Some` of a name no entry has gives `None`.
    pub fn bus_index(&self, name: Option<&str>) -> Option<usize> {
        match name {
            None => Some(0),
            Some(n) => self.bus.iter().position(|b| b.name == n),
        }
    }

    /// The bit rate of bus `index` (`canopen.bitrate_bps` without `[[canopen.bus]]`).
    pub fn bus_bitrate(&self, index: usize) -> u32 {
        self.bus
            .get(index)
            .map_or(self.bitrate_bps, |b| b.bitrate_bps)
    }

    /// The bus name of bus `index` for messages (`"bus"` without `[[canopen.bus]]`).
    pub fn bus_name(&self, index: usize) -> &str {
        self.bus.get(index).map_or("bus", |b| b.name.as_str())
    }

    /// Every configured node (drives in `[[canopen.drive]]` order, then the vision node) with
    /// the index of its bus. Validation guarantees every name resolves; an unresolved one
    /// (only in an unvalidated configuration) is put on bus 0.
    pub fn node_buses(&self) -> Vec<(u8, usize)> {
        let mut nodes: Vec<(u8, usize)> = self
            .drive
            .iter()
            .map(|d| (d.node_id, self.bus_index(d.bus.as_deref()).unwrap_or(0)))
            .collect();
        nodes.push((
            self.vision.node_id,
            self.bus_index(self.vision.bus.as_deref()).unwrap_or(0),
        ));
        nodes
    }

    /// `max_sync_skew_us`, or its default.
    pub fn max_sync_skew(&self) -> canopen::Duration {
        canopen::Duration::from_micros(u64::from(
            self.max_sync_skew_us.unwrap_or(DEFAULT_MAX_SYNC_SKEW_US),
        ))
    }
}

/// The simulated plant (hil-sim) and the run: defined in `simulation.rs` with its sub-tables.
pub use crate::simulation::SimulationConfig;

impl Config {
    /// The drive of a chain (1..4). Validation guarantees each chain has exactly one.
    pub fn drive(&self, chain: u8) -> Option<&DriveConfig> {
        self.canopen.drive.iter().find(|d| d.chain == chain)
    }

    /// The mechanism geometry in SI units.
    pub fn geometry_si(&self) -> mechanism::Geometry {
        let g = &self.geometry;
        mechanism::Geometry {
            big_r: g.R_mm * 1e-3,
            r: g.r_mm * 1e-3,
            big_r3: g.R3_mm * 1e-3,
            r3: g.r3_mm * 1e-3,
            l1: g.L1_mm * 1e-3,
            l2: g.L2_mm * 1e-3,
            l3: g.L3_mm * 1e-3,
            pitch: g.pitch_mm * 1e-3,
        }
    }

    /// The home pose (where every drive reads position zero) in SI units.
    pub fn home_pose(&self) -> mechanism::Pose {
        let g = &self.geometry;
        mechanism::Pose::from_mm_deg(g.home_y_mm, g.home_z_mm, g.home_beta_deg)
    }

    /// Masses and inertias for the dynamics of eq. 11.
    pub fn mass_properties(&self) -> mechanism::MassProperties {
        let m = &self.masses;
        mechanism::MassProperties {
            platform_mass: m.platform_kg,
            platform_inertia: m.platform_inertia_kg_m2,
            leg_mass: [m.leg_kg; 3],
            slider_mass: [m.slider_kg, m.slider_kg, m.slider_kg, m.slider4_kg],
            carriage_mass: m.carriage_kg,
        }
    }

    /// The motor configuration of `chain` (1..4): `[motor4]` for chain 4 when given.
    pub fn motor_of(&self, chain: u8) -> &MotorConfig {
        match (&self.motor4, chain) {
            (Some(m4), 4) => m4,
            _ => &self.motor,
        }
    }

    /// The motor model of `chain` (eq. 14 block diagram).
    pub fn motor_params_of(&self, chain: u8) -> mechanism::MotorParams {
        motor_params(self.motor_of(chain))
    }

    /// The motor of eq. 14 of the speed-mode chains 1-3.
    pub fn motor_params(&self) -> mechanism::MotorParams {
        motor_params(&self.motor)
    }
}

fn motor_params(m: &MotorConfig) -> mechanism::MotorParams {
    {
        mechanism::MotorParams {
            k_pre: m.k_pre,
            k_v: m.k_v,
            k_a: m.k_a,
            k_i: m.k_i,
            k_tp: m.k_tp_nm_per_a,
            r_p: m.r_p_ohm,
            l_p: m.l_p_h,
            j: m.j_kg_m2,
        }
    }
}

impl Config {
    /// The ball screw of every chain.
    pub fn screw(&self) -> mechanism::Screw {
        mechanism::Screw {
            pitch: self.geometry.pitch_mm * 1e-3,
            efficiency: self.geometry.screw_efficiency,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_controller_name_is_a_typed_error_that_lists_the_names() {
        assert_eq!("smc".parse::<ControllerKind>(), Ok(ControllerKind::Smc));
        let err = "pid".parse::<ControllerKind>().unwrap_err();
        assert_eq!(err.name, "pid");
        assert_eq!(
            err.to_string(),
            "unknown controller `pid`: use one of bio, smc, paper, pd, biosat"
        );
    }
}
