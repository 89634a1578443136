//! A virtual CiA 402 servo drive: a [`CanopenNode`] with the object dictionary of
//! `config/drive.eds`, the CiA 402 device state machine ([`Device`]) and the link to one
//! motor of the plant.
//!
//! The drive does not own the plant. The [`Simulator`](crate::sim::Simulator) hands it what
//! the motor measures ([`DriveActuals`]) at each SYNC and takes from it what the power stage
//! does ([`DriveCommand`], held until changed).
//!
//! # At each SYNC
//!
//! 1. [`sample`](VirtualDrive::sample): the actual values go into 0x6064, 0x606C, 0x6077 and
//!    the statusword 0x6041 is brought up to date; the monitoring runs (following error,
//!    overspeed, quick-stop standstill).
//! 2. [`handle_frame`](VirtualDrive::handle_frame) with the SYNC: the PDO engine samples the
//!    TPDOs (so they carry the values of step 1) and writes the RPDOs latched since the
//!    previous SYNC into the dictionary; a controlword among them goes to the device.
//! 3. The targets now in the dictionary (0x60FF, 0x6071, 0x607A) take effect for the next
//!    interval: a target that arrives after a SYNC takes effect at the next SYNC.
//!
//! A SYNC without any RPDO received since the previous one, while operation is enabled in a
//! cyclic mode, counts as a late target ([`late_targets`](VirtualDrive::late_targets)).
//!
//! # Units and scaling
//!
//! | object | unit |
//! |---|---|
//! | 0x6064 position actual, 0x607A target position | encoder increments, 0x2000 per motor revolution (`simulation.drive.encoder_increments_per_rev` at power-on), motor angle 0 at the nominal home pose, wrapping `i32` |
//! | 0x606C velocity actual, 0x60FF target velocity | increments per second (same resolution) |
//! | 0x6071 target torque, 0x6077 torque actual, 0x6072 max torque | per mille of 0x6076 motor rated torque |
//! | 0x6076 motor rated torque | mN m (`motor.rated_torque_mnm` at power-on) |
//! | 0x60C2 interpolation period | 0x60C2:01 * 10^(0x60C2:02) s (CSP feed-forward) |
//!
//! A drive emulated from a vendor EDS ([`Emulation::eds`], e.g. `config/vendor-drive.eds`)
//! has its resolution in 0x608F (:01 increments per :02 revolutions) where it lacks 0x2000,
//! its velocity in the unit of 0x60A9 where it has it, and its identity and 0x6076 from its
//! EDS; 0x6064 adds the power-on offset until homing (mode 6) replaces it by 0x607C. With a
//! gear 0x6091 (r motor revolutions per screw revolution) its objects are the motor's and the
//! plant's values the screw's: `res` below is then `res * r`, the velocity unit is divided by
//! r and the rated torque multiplied by it (an ideal gear, [`VirtualDrive::gear_ratio`]).
//!
//! Position actual is `floor(theta / 2 pi * res)`, velocity actual `round(w / 2 pi * res)`,
//! torque actual `round(T / rated * 1000)`, saturated to `i16`. A write of 0x2000 or 0x6076
//! changes the scaling at once, as on a real drive.
//!
//! # Modes
//!
//! - CSV (9): speed loop on 0x60FF (eq. 14, or with [`Emulation::speed_loop`] `pi` a PI loop
//!   around it at the SYNC rate), clamped to the maximum motor speed (statusword bit 11).
//! - HM (6, vendor EDS only): controlword bit 4 starts homing in operation enabled; after
//!   [`Emulation::homing_time`] statusword bits 12 + 10 (attained) or 13 (homing error).
//! - CST (10), PT (4): current loop on 0x6071, clamped to 0x6072 (bit 11). PT has no torque
//!   slope object in this EDS: the target is applied as a step.
//! - CSP (8): the drive's own position loop, `w = K_p (p_target - p_actual) + v_ff` with
//!   `K_p` = [`DriveTuning::csp_position_gain_per_s`] and `v_ff` the target's difference over
//!   the interpolation period 0x60C2; a following error above
//!   [`DriveTuning::following_error_window_rev`] faults (0x8611, bit 13).
//! - PV (3): the velocity reference ramps to 0x60FF at
//!   [`DriveTuning::profile_acceleration_rad_s2`]; bit 10 when the actual speed is within
//!   [`DriveTuning::velocity_window_rad_s`] of the target.
//! - Halt (controlword bit 8) in any mode: the speed reference ramps to zero at the profile
//!   acceleration and holds.
//! - Quick stop active and fault reaction active: the plant's quick-stop ramp
//!   (`simulation.drive.quick_stop_decel_rad_s2`); every other state: power stage off.
//!
//! # Faults
//!
//! A fault (injected, following error, overspeed above [`DriveTuning::overspeed_factor`]
//! times the maximum motor speed: 0x8400, heartbeat loss with 0x6007 = 1: 0x8130) puts the
//! device through fault reaction active into fault, sets 0x603F and the error register and
//! sends an EMCY; the fault reset edge (controlword bit 7) clears them and sends EMCY 0x0000.
//! 0x6007 (abort connection option) on a lost master heartbeat: 0 nothing, 1 fault,
//! 2 disable voltage, 3 quick stop. Then the CiA 301 error behaviour of a communication
//! error (0x1029:01, which `config/drive.eds` does not have: its default 0 applies): a drive
//! in operational enters pre-operational (its heartbeat says so; PDOs stop, SDO goes on).

use canopen::cia402::{
    Controlword, Device, DeviceConfig, DeviceEvent, Mode, QuickStopOption, State, Statusword,
    SupportedModes,
};
use canopen::nmt::{Command, NmtRepr, NmtState, Target};
use canopen::od::{NoGuard, ObjectDictionary, PdoLock, WriteGuard, WriteRequest};
use canopen::{AbortCode, Duration, Frame, Instant, NodeId};
use hilgate_config::{Config, DriveConfig, SpeedLoop};

use canopen::slave::{
    CanopenNode, Handled, NodeConfig, NodeEvent, Outgoing, ResetKind, WriteSource,
};

/// The drive's object dictionary, `config/drive.eds`.
pub const DRIVE_EDS: &str = include_str!("../../config/drive.eds");

/// EMCY / 0x603F code of an overspeed trip (CiA 402: velocity speed controller).
pub const OVERSPEED_CODE: u16 = 0x8400;
/// EMCY / 0x603F code of a following error (CiA 402).
pub const FOLLOWING_ERROR_CODE: u16 = 0x8611;
/// EMCY / 0x603F code of a lost master heartbeat (CiA 301 heartbeat error).
pub const HEARTBEAT_CODE: u16 = 0x8130;
/// The code an injected fault uses unless given one (CiA 301: device hardware).
pub const DEFAULT_FAULT_CODE: u16 = 0x5000;

/// What one motor measures at a SYNC.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveActuals {
    /// Motor angle (rad), 0 at the nominal home pose.
    pub position_rad: f64,
    /// Motor speed (rad/s).
    pub velocity_rad_s: f64,
    /// Motor torque (N m).
    pub torque_nm: f64,
    /// A quick stop has brought the motor to standstill.
    pub quick_stop_complete: bool,
}

/// What the power stage does, held until changed (the plant's drive input).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveCommand {
    /// Power stage off.
    Disabled,
    /// Speed loop on `rad_s` (motor side).
    Velocity { rad_s: f64 },
    /// Current loop on `nm` (motor side).
    Torque { nm: f64 },
    /// The quick-stop ramp to standstill.
    QuickStop,
}

/// The drive's control parameters that have no object in the EDS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveTuning {
    /// CSP position loop gain `K_p` (1/s). Default 50.
    pub csp_position_gain_per_s: f64,
    /// CSP following error window (motor revolutions). Default 0.5.
    pub following_error_window_rev: f64,
    /// PV and halt ramp (rad/s^2 at the motor). Default 500.
    pub profile_acceleration_rad_s2: f64,
    /// PV "target reached" window (rad/s). Default 1.
    pub velocity_window_rad_s: f64,
    /// Overspeed trip at this multiple of the maximum motor speed. Default 1.2.
    pub overspeed_factor: f64,
    /// Refuse PDO parameter writes with 0x08000022 while NMT operational (CiA 301 allows
    /// either). Default false.
    pub lock_pdo_in_operational: bool,
    /// Fault reaction active -> fault. Default 10 ms.
    pub fault_reaction_time: Duration,
    /// Fallback end of a quick stop if the plant never reports standstill. Default 5 s.
    pub quick_stop_timeout: Duration,
    /// How long 0x6061 takes to follow 0x6060. Default 0.
    pub mode_switch_time: Duration,
}

impl Default for DriveTuning {
    fn default() -> Self {
        Self {
            csp_position_gain_per_s: 50.0,
            following_error_window_rev: 0.5,
            profile_acceleration_rad_s2: 500.0,
            velocity_window_rad_s: 1.0,
            overspeed_factor: 1.2,
            lock_pdo_in_operational: false,
            fault_reaction_time: Duration::from_millis(10),
            quick_stop_timeout: Duration::from_secs(5),
            mode_switch_time: Duration::ZERO,
        }
    }
}

/// Everything a drive takes from the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveParams {
    /// Kinematic chain 1..=4.
    pub chain: u8,
    pub node: NodeId,
    /// 0x1018:01 and :02 reported by the drive (from `[[canopen.drive]]`).
    pub vendor_id: u32,
    pub product_code: u32,
    /// 0x2000 at power-on.
    pub encoder_increments_per_rev: u32,
    /// 0x6076 at power-on (mN m).
    pub rated_torque_mnm: u32,
    /// Velocity commands are clamped to this (rad/s).
    pub max_motor_speed_rad_s: f64,
    /// `canopen.cycle_us`: the SYNC period the ramps advance by.
    pub cycle: Duration,
    pub node_config: NodeConfig,
    pub tuning: DriveTuning,
    /// How this drive is emulated (`[[simulation.emulation]]`): see [`Emulation`].
    pub emulation: Emulation,
}

/// A drive emulated from a vendor-like EDS, with a speed loop and homing (docs/hil-sim.md,
/// "A vendor drive"). The default is the drive of `config/drive.eds` with the eq. 14 loop.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Emulation {
    /// The dictionary's EDS instead of `config/drive.eds`. Its identity (0x1018), rated
    /// torque (0x6076), resolution (0x608F) and velocity unit (0x60A9) are its defaults; the
    /// configuration's identity and `[motor]` values are then not applied.
    pub eds: Option<std::path::PathBuf>,
    /// The speed loop in CSV and PV.
    pub speed_loop: SpeedLoop,
    /// PI speed loop: proportional gain (rad/s per rad/s of speed error).
    pub speed_pi_kp: f64,
    /// PI speed loop: integral gain (1/s).
    pub speed_pi_ki_per_s: f64,
    /// Position actual at the home pose at power-on (increments).
    pub power_on_position_increments: i32,
    /// How long homing takes.
    pub homing_time: Duration,
    /// Homing ends in a homing error (no home switch found).
    pub homing_error: bool,
}

impl Emulation {
    fn from_config(config: &Config, chain: u8) -> Emulation {
        match config.simulation.emulation_of(chain) {
            None => Emulation::default(),
            Some(e) => Emulation {
                eds: e.eds.clone(),
                speed_loop: e.speed_loop,
                speed_pi_kp: e.speed_pi_kp,
                speed_pi_ki_per_s: e.speed_pi_ki_per_s,
                power_on_position_increments: e.power_on_position_increments,
                homing_time: Duration::from_millis(u64::from(e.homing_time_ms)),
                homing_error: e.homing_error,
            },
        }
    }
}

impl DriveParams {
    /// The parameters of the drive `drive` of `config`.
    pub fn from_config(config: &Config, drive: &DriveConfig) -> Option<Self> {
        Some(Self {
            chain: drive.chain,
            node: NodeId::new(drive.node_id)?,
            vendor_id: drive.vendor_id,
            product_code: drive.product_code,
            encoder_increments_per_rev: config.simulation.drive.encoder_increments_per_rev,
            rated_torque_mnm: config.motor_of(drive.chain).rated_torque_mnm,
            max_motor_speed_rad_s: config.trajectory.limits.max_motor_speed_rpm
                * core::f64::consts::TAU
                / 60.0,
            cycle: config.canopen.cycle(),
            node_config: NodeConfig {
                boot_delay: Duration::from_millis(u64::from(config.simulation.boot_delay_ms)),
                ..NodeConfig::default()
            },
            tuning: DriveTuning::default(),
            emulation: Emulation::from_config(config, drive.chain),
        })
    }
}

/// Why a drive could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriveError {
    #[error("config/drive.eds: {0}")]
    Eds(String),
    #[error("config/drive.eds lacks {index:04X}:{sub:02X}, which a CiA 402 drive needs")]
    MissingObject { index: u16, sub: u8 },
    #[error(
        "simulation.emulation eds = {path:?}: {message}; check the path (relative to the \
         configuration file)"
    )]
    EdsFile {
        path: std::path::PathBuf,
        message: String,
    },
}

/// The drive's say on SDO writes, after the dictionary and the node.
#[derive(Debug)]
struct DriveGuard {
    supported: SupportedModes,
    lock: PdoLock,
}

impl WriteGuard for DriveGuard {
    fn check_write(&mut self, r: &WriteRequest<'_>) -> Result<(), AbortCode> {
        self.lock.check_write(r)?;
        if (r.index, r.sub) == (0x6060, 0)
            && let Some(v) = r.value.and_then(|v| v.as_i64())
            && !self.supported.contains(Mode::from_raw(v as i8))
        {
            return Err(AbortCode::ValueRange);
        }
        if (r.index, r.sub) == (0x605A, 0)
            && let Some(v) = r.value.and_then(|v| v.as_i64())
            && matches!(
                QuickStopOption::from_raw(v as i16),
                QuickStopOption::Unknown(_)
            )
        {
            return Err(AbortCode::ValueRange);
        }
        Ok(())
    }
}

/// Handles of the objects touched every cycle.
#[derive(Debug, Clone, Copy)]
struct Handles {
    controlword: canopen::od::EntryHandle,
    statusword: canopen::od::EntryHandle,
    mode: canopen::od::EntryHandle,
    mode_display: canopen::od::EntryHandle,
    position: canopen::od::EntryHandle,
    velocity: canopen::od::EntryHandle,
    torque: canopen::od::EntryHandle,
    target_position: canopen::od::EntryHandle,
    target_velocity: canopen::od::EntryHandle,
    target_torque: canopen::od::EntryHandle,
    error_code: canopen::od::EntryHandle,
    max_torque: canopen::od::EntryHandle,
    rated_torque: canopen::od::EntryHandle,
    /// 0x2000 of `config/drive.eds`; a vendor EDS without it has 0x608F instead.
    resolution: Option<canopen::od::EntryHandle>,
}

impl Handles {
    fn of(od: &ObjectDictionary) -> Result<Self, DriveError> {
        let h = |index, sub| {
            od.handle(index, sub)
                .map_err(|_| DriveError::MissingObject { index, sub })
        };
        Ok(Self {
            controlword: h(0x6040, 0)?,
            statusword: h(0x6041, 0)?,
            mode: h(0x6060, 0)?,
            mode_display: h(0x6061, 0)?,
            position: h(0x6064, 0)?,
            velocity: h(0x606C, 0)?,
            torque: h(0x6077, 0)?,
            target_position: h(0x607A, 0)?,
            target_velocity: h(0x60FF, 0)?,
            target_torque: h(0x6071, 0)?,
            error_code: h(0x603F, 0)?,
            max_torque: h(0x6072, 0)?,
            rated_torque: h(0x6076, 0)?,
            resolution: od.handle(0x2000, 0).ok(),
        })
    }
}

/// The targets latched at the last SYNC.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Targets {
    velocity: i32,
    torque: i16,
    position: i32,
    previous_position: Option<i32>,
}

/// One virtual CiA 402 drive. See the [module documentation](self).
#[derive(Debug)]
pub struct VirtualDrive {
    params: DriveParams,
    node: CanopenNode,
    device: Device,
    h: Handles,
    supported: SupportedModes,
    actuals: DriveActuals,
    targets: Targets,
    /// The command in operation enabled, computed at the last SYNC.
    enabled_command: DriveCommand,
    command: DriveCommand,
    /// PV / halt speed reference (rad/s).
    ramp_rad_s: f64,
    faults: Vec<u16>,
    /// A fault cause that persists until then: fault reset has no effect before.
    fault_cause_until: Option<Instant>,
    late_targets: u64,
    syncs: u64,
    refusals: u64,
    /// Added to the encoder's count in 0x6064: the power-on offset of the emulation until
    /// homing replaces it.
    position_offset_inc: i32,
    homing: Homing,
    /// Controlword bit 4 (homing operation start) of the last controlword.
    homing_start_bit: bool,
    /// PI speed loop: the integral of the speed error (rad).
    speed_integral_rad: f64,
}

/// The emulated homing (mode 6).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Homing {
    Idle,
    Running { done_at: Instant },
    Attained,
    Error,
}

impl VirtualDrive {
    /// A drive with the dictionary of `config/drive.eds`, not powered.
    pub fn new(params: DriveParams) -> Result<Self, DriveError> {
        let text = match &params.emulation.eds {
            None => std::borrow::Cow::Borrowed(DRIVE_EDS),
            Some(path) => std::borrow::Cow::Owned(std::fs::read_to_string(path).map_err(|e| {
                DriveError::EdsFile {
                    path: path.clone(),
                    message: e.to_string(),
                }
            })?),
        };
        let od = ObjectDictionary::from_eds_str(&text, params.node).map_err(|e| {
            match &params.emulation.eds {
                None => DriveError::Eds(e.to_string()),
                Some(path) => DriveError::EdsFile {
                    path: path.clone(),
                    message: e.to_string(),
                },
            }
        })?;
        let h = Handles::of(&od)?;
        let supported = SupportedModes(od.get_u32(0x6502, 0).unwrap_or(0));
        let node = CanopenNode::new(params.node, od, params.node_config);
        let device = Device::new(device_config(&params, supported));
        Ok(Self {
            params,
            node,
            device,
            h,
            supported,
            actuals: DriveActuals::default(),
            targets: Targets::default(),
            enabled_command: DriveCommand::Velocity { rad_s: 0.0 },
            command: DriveCommand::Disabled,
            ramp_rad_s: 0.0,
            faults: Vec::with_capacity(4),
            fault_cause_until: None,
            late_targets: 0,
            syncs: 0,
            refusals: 0,
            position_offset_inc: 0,
            homing: Homing::Idle,
            homing_start_bit: false,
            speed_integral_rad: 0.0,
        })
    }

    // ---- mutators ------------------------------------------------------------------------

    /// Power on (or power cycle): the dictionary at its defaults plus the drive's stored
    /// values, the device not ready to switch on, the boot-up message after the boot delay.
    pub fn power_on(&mut self, now: Instant) {
        self.node.power_on(now);
        self.process_node_events(now);
        self.finish(now);
    }

    /// A power cycle (fault "drive reboot"): like [`power_on`](Self::power_on); the PDO
    /// configuration the master wrote is lost.
    pub fn reboot(&mut self, now: Instant) {
        self.power_on(now);
    }

    /// Raise a fault with error `code` (0x603F): EMCY, fault reaction, fault.
    pub fn inject_fault(&mut self, now: Instant, code: u16) {
        self.inject_fault_until(now, code, None);
    }

    /// [`inject_fault`](Self::inject_fault) with a cause that persists until `until`: like a
    /// real drive, fault reset is refused while the cause is still there.
    pub fn inject_fault_until(&mut self, now: Instant, code: u16, until: Option<Instant>) {
        self.fault_cause_until = until;
        self.fault(now, code, true);
        self.finish(now);
    }

    /// Stop or resume the heartbeat (fault "heartbeat stop").
    pub fn set_heartbeat_muted(&mut self, muted: bool) {
        self.node.set_heartbeat_muted(muted);
    }

    /// Signal a communication EMCY (e.g. 0x8140 recovered from bus-off) without a fault.
    pub fn signal_emcy(&mut self, now: Instant, code: u16) {
        self.node.signal_emcy(now, code, [0; 5]);
        self.node.clear_error(now, Some(code));
    }

    // ---- inputs --------------------------------------------------------------------------

    /// The motor's actual values at a SYNC (step 1 of the module docs). Call before
    /// [`handle_frame`](Self::handle_frame) with the SYNC.
    pub fn sample(&mut self, now: Instant, actuals: &DriveActuals) {
        self.actuals = *actuals;
        let position = self.write_actuals();
        let res = self.resolution();
        let per_rad = self.screw_resolution() / core::f64::consts::TAU;

        if actuals.quick_stop_complete {
            self.device.motion_stopped(now);
        }
        // Monitoring.
        if self.device.power_stage_on() {
            let limit = self.params.max_motor_speed_rad_s * self.params.tuning.overspeed_factor;
            if actuals.velocity_rad_s.abs() > limit {
                self.fault(now, OVERSPEED_CODE, true);
            }
        }
        if self.device.is_operation_enabled()
            && self.device.mode_display() == Mode::CyclicSynchronousPosition
        {
            let error_rev = f64::from(self.targets.position.wrapping_sub(position)) / res;
            if error_rev.abs() > self.params.tuning.following_error_window_rev {
                self.device.set_following_error(true);
                self.fault(now, FOLLOWING_ERROR_CODE, true);
            }
        }
        if self.device.mode_display() == Mode::ProfileVelocity {
            let target = match self.screw_rad_s_per_velocity_unit() {
                None => f64::from(self.targets.velocity) / per_rad,
                Some(k) => f64::from(self.targets.velocity) * k,
            };
            let reached =
                (actuals.velocity_rad_s - target).abs() <= self.params.tuning.velocity_window_rad_s;
            self.device
                .set_target_reached(reached && self.device.is_operation_enabled());
        }
        self.finish(now);
    }

    /// Feed a received frame (steps 2 and 3 of the module docs for a SYNC).
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) -> Handled {
        let mut guard = DriveGuard {
            supported: self.supported,
            lock: PdoLock {
                locked: self.params.tuning.lock_pdo_in_operational
                    && self.node.nmt_state() == NmtState::Operational,
            },
        };
        let handled = self.node.handle_frame(now, frame, &mut guard);
        if let Handled::Sync { counter } = handled {
            self.refresh_od(now);
            let rpdos = self.node.process_sync(now, counter);
            self.process_node_events(now);
            self.on_sync(now, rpdos);
        } else {
            self.process_node_events(now);
        }
        self.finish(now);
        handled
    }

    /// Time passed.
    pub fn handle_timeout(&mut self, now: Instant) {
        self.node.handle_timeout(now);
        self.process_node_events(now);
        self.device.handle_timeout(now);
        if let Homing::Running { done_at } = self.homing
            && now >= done_at
        {
            self.finish_homing();
        }
        self.finish(now);
    }

    // ---- outputs -------------------------------------------------------------------------

    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.node.poll_transmit()
    }

    /// The next frame with the service that produced it.
    pub fn poll_outgoing(&mut self) -> Option<Outgoing> {
        self.node.poll_outgoing()
    }

    pub fn poll_timeout(&self) -> Option<Instant> {
        let t = canopen::time::earliest(self.node.poll_timeout(), self.device.poll_timeout());
        match self.homing {
            Homing::Running { done_at } => canopen::time::earliest(t, Some(done_at)),
            _ => t,
        }
    }

    /// What the power stage does now.
    pub fn command(&self) -> DriveCommand {
        self.command
    }

    // ---- getters -------------------------------------------------------------------------

    pub fn params(&self) -> &DriveParams {
        &self.params
    }
    pub fn chain(&self) -> u8 {
        self.params.chain
    }
    pub fn node_id(&self) -> NodeId {
        self.params.node
    }
    pub fn node(&self) -> &CanopenNode {
        &self.node
    }
    pub fn od(&self) -> &ObjectDictionary {
        self.node.od()
    }
    pub fn device(&self) -> &Device {
        &self.device
    }
    /// The CiA 402 state.
    pub fn state(&self) -> State {
        self.device.state()
    }
    pub fn statusword(&self) -> Statusword {
        self.device.statusword()
    }
    pub fn nmt_state(&self) -> NmtState {
        self.node.nmt_state()
    }
    /// 0x6061.
    pub fn mode(&self) -> Mode {
        self.device.mode_display()
    }
    /// The actual values of the last SYNC.
    pub fn actuals(&self) -> &DriveActuals {
        &self.actuals
    }
    /// SYNCs without an RPDO since the previous one while operation enabled in a cyclic mode.
    pub fn late_targets(&self) -> u64 {
        self.late_targets
    }
    /// SYNCs processed (NMT pre-operational or operational).
    pub fn syncs(&self) -> u64 {
        self.syncs
    }
    /// Controlwords the device refused (illegal transitions and the like).
    pub fn refusals(&self) -> u64 {
        self.refusals
    }
    /// Encoder increments per motor revolution in force (0x2000; with a vendor EDS without
    /// it, 0x608F:01 increments per 0x608F:02 revolutions).
    pub fn resolution(&self) -> f64 {
        match self.h.resolution {
            Some(h) => {
                let r = self.node.od().get_at::<u32>(h).unwrap_or(1);
                f64::from(r.max(1))
            }
            None => {
                let od = self.node.od();
                let inc = od.get_u32(0x608F, 1).unwrap_or(1).max(1);
                let rev = od.get_u32(0x608F, 2).unwrap_or(1).max(1);
                f64::from(inc) / f64::from(rev)
            }
        }
    }

    /// rad/s per unit of 0x606C / 0x60FF when the dictionary has 0x60A9 (SI unit velocity:
    /// 10^prefix rev/min or increments/s); `None`: increments per second, computed as before.
    fn rad_s_per_velocity_unit(&self) -> Option<f64> {
        let code = self.node.od().get_u32(0x60A9, 0).ok()?;
        let scale = 10f64.powi(i32::from((code >> 24) as u8 as i8));
        match (code >> 8) & 0xFFFF {
            0xB447 => Some(scale * core::f64::consts::TAU / 60.0),
            0xB503 => Some(scale * core::f64::consts::TAU / self.resolution()),
            _ => None,
        }
    }

    /// The gear 0x6091 (:01 motor revolutions per :02 shaft revolutions) where the
    /// dictionary has it (a vendor EDS); `None`: the motor turns the screw directly. The plant's
    /// angle, speed and torque are the screw's; the drive's objects are the motor's (an ideal
    /// gear).
    pub fn gear_ratio(&self) -> Option<f64> {
        let od = self.node.od();
        let motor = od.get_u32(0x6091, 1).ok()?;
        let shaft = od.get_u32(0x6091, 2).unwrap_or(1).max(1);
        Some(f64::from(motor.max(1)) / f64::from(shaft))
    }

    /// Encoder increments per screw revolution: [`resolution`](Self::resolution) times the
    /// gear ratio (exactly the resolution without a gear).
    fn screw_resolution(&self) -> f64 {
        match self.gear_ratio() {
            None => self.resolution(),
            Some(r) => self.resolution() * r,
        }
    }

    /// Screw rad/s per unit of 0x606C / 0x60FF (the motor's speed in 0x60A9's unit, divided
    /// by the gear ratio); `None`: increments per second.
    fn screw_rad_s_per_velocity_unit(&self) -> Option<f64> {
        let k = self.rad_s_per_velocity_unit()?;
        Some(match self.gear_ratio() {
            None => k,
            Some(r) => k / r,
        })
    }

    /// The screw torque (N m) of the motor's rated torque: 0x6076 times the gear ratio.
    fn screw_rated_torque_nm(&self) -> f64 {
        match self.gear_ratio() {
            None => self.rated_torque_nm(),
            Some(r) => self.rated_torque_nm() * r,
        }
    }

    /// Whether the drive has been homed (mode 6 attained).
    pub fn homed(&self) -> bool {
        self.homing == Homing::Attained
    }
    /// 0x6076 in N m.
    pub fn rated_torque_nm(&self) -> f64 {
        f64::from(
            self.node
                .od()
                .get_at::<u32>(self.h.rated_torque)
                .unwrap_or(0),
        ) * 1e-3
    }

    // ---- internals -----------------------------------------------------------------------

    /// The last actual values into 0x6064, 0x606C, 0x6077 (scaled by 0x2000 and 0x6076);
    /// returns the position in increments.
    fn write_actuals(&mut self) -> i32 {
        let a = self.actuals;
        let per_rad = self.screw_resolution() / core::f64::consts::TAU;
        let position = ((a.position_rad * per_rad).floor() as i64 as i32)
            .wrapping_add(self.position_offset_inc);
        let velocity = match self.screw_rad_s_per_velocity_unit() {
            None => (a.velocity_rad_s * per_rad).round() as i64 as i32,
            Some(k) => (a.velocity_rad_s / k).round() as i64 as i32,
        };
        let rated = self.screw_rated_torque_nm();
        let torque = if rated > 0.0 {
            (a.torque_nm / rated * 1000.0)
                .round()
                .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
        } else {
            0
        };
        let od = self.node.od_mut();
        let _ = od.set_at(self.h.position, position);
        let _ = od.set_at(self.h.velocity, velocity);
        let _ = od.set_at(self.h.torque, torque);
        position
    }

    fn fault(&mut self, now: Instant, code: u16, emcy: bool) {
        if self.device.is_in_fault() && self.faults.contains(&code) {
            return;
        }
        self.device.raise_fault(now, code);
        if !self.faults.contains(&code) {
            self.faults.push(code);
        }
        if emcy {
            self.node.signal_emcy(now, code, [0; 5]);
        }
    }

    /// Homing done (docs/hil-sim.md): the home switch is at the nominal home pose (motor
    /// angle 0), found without moving the axis; position actual reads the home offset 0x607C
    /// there from now on. Without a switch (`homing_error`): a homing error.
    fn finish_homing(&mut self) {
        if self.params.emulation.homing_error {
            self.homing = Homing::Error;
            return;
        }
        self.position_offset_inc = self.node.od().get_i32(0x607C, 0).unwrap_or(0);
        self.homing = Homing::Attained;
        self.write_actuals();
    }

    /// Apply the drive's stored ("non-volatile") values after the dictionary was restored.
    fn apply_stored_values(&mut self) {
        if self.params.emulation.eds.is_some() {
            // A vendor drive: its EDS defaults are its stored values.
            return;
        }
        let p = &self.params;
        let (res, rated, vendor, product) = (
            p.encoder_increments_per_rev.max(1),
            p.rated_torque_mnm,
            p.vendor_id,
            p.product_code,
        );
        let od = self.node.od_mut();
        let _ = od.set_u32(0x2000, 0, res);
        let _ = od.set_u32(0x6076, 0, rated);
        let _ = od.set_u32(0x1018, 1, vendor);
        let _ = od.set_u32(0x1018, 2, product);
    }

    fn process_node_events(&mut self, now: Instant) {
        while let Some(e) = self.node.poll_event() {
            match e {
                NodeEvent::Reset(kind) => {
                    self.apply_stored_values();
                    if kind != ResetKind::Communication {
                        // Power-on or application reset: the reference is lost.
                        self.position_offset_inc =
                            self.params.emulation.power_on_position_increments;
                        self.homing = Homing::Idle;
                        self.speed_integral_rad = 0.0;
                    }
                    self.write_actuals();
                    if kind != ResetKind::Communication {
                        self.device = Device::new(device_config(&self.params, self.supported));
                        self.targets = Targets::default();
                        self.ramp_rad_s = 0.0;
                        self.faults.clear();
                        self.enabled_command = DriveCommand::Velocity { rad_s: 0.0 };
                    }
                }
                NodeEvent::BootUp => self.device.power_on(now),
                NodeEvent::Written { index, sub, source } => {
                    self.on_written(now, index, sub, source)
                }
                NodeEvent::HeartbeatLost { .. } => {
                    let option = self.node.od().get_i16(0x6007, 0).unwrap_or(1);
                    match option {
                        1 => self.fault(now, HEARTBEAT_CODE, false),
                        2 => self
                            .device
                            .write_controlword(now, Controlword::DISABLE_VOLTAGE),
                        3 => self.device.write_controlword(now, Controlword::QUICK_STOP),
                        _ => {}
                    }
                    // CiA 301 error behaviour, communication error (0x1029:01 = 0, the
                    // default without the object): operational -> pre-operational. The
                    // node's own NMT slave makes the transition, as for a command to it.
                    if self.node.nmt_state() == NmtState::Operational {
                        let to_preop = NmtRepr {
                            command: Command::EnterPreOperational,
                            target: Target::Node(self.node.id()),
                        }
                        .emit();
                        let _ = self.node.handle_frame(now, &to_preop, &mut NoGuard);
                    }
                }
                NodeEvent::NmtChanged { .. }
                | NodeEvent::SdoAborted { .. }
                | NodeEvent::HeartbeatResumed { .. }
                | NodeEvent::PdoLength { .. }
                | NodeEvent::RpdoTimeout { .. }
                | NodeEvent::PdoMisconfigured { .. } => {}
            }
        }
    }

    fn on_written(&mut self, now: Instant, index: u16, sub: u8, _source: WriteSource) {
        match (index, sub) {
            (0x6040, 0) => {
                let mut cw = self
                    .node
                    .od()
                    .get_at::<u16>(self.h.controlword)
                    .unwrap_or(0);
                if self.fault_cause_until.is_some_and(|t| now < t) {
                    // The cause persists: a fault reset (bit 7) has no effect.
                    cw &= !0x0080;
                }
                self.device.write_controlword(now, Controlword(cw));
                let start = cw & 0x0010 != 0;
                if start
                    && !self.homing_start_bit
                    && self.device.mode_display() == Mode::Homing
                    && self.device.is_operation_enabled()
                {
                    self.homing = Homing::Running {
                        done_at: now + self.params.emulation.homing_time,
                    };
                }
                self.homing_start_bit = start;
            }
            (0x6060, 0) => {
                let raw = self.node.od().get_at::<i8>(self.h.mode).unwrap_or(0);
                if self.device.request_mode(now, Mode::from_raw(raw)).is_err() {
                    // Only an RPDO gets here (SDO writes are refused by the guard).
                    let keep = self.device.requested_mode().raw();
                    let _ = self.node.od_mut().set_at(self.h.mode, keep);
                }
            }
            (0x605A, 0) => {
                let v = self.node.od().get_i16(0x605A, 0).unwrap_or(2);
                let _ = self.device.set_quick_stop_option(v);
            }
            _ => {}
        }
    }

    /// Step 3: the latched targets take effect; late targets are counted.
    fn on_sync(&mut self, _now: Instant, rpdos: u32) {
        self.syncs += 1;
        if self.device.is_operation_enabled()
            && self.device.mode_display().is_cyclic()
            && rpdos == 0
        {
            self.late_targets += 1;
        }
        let od = self.node.od();
        let position = od.get_at::<i32>(self.h.target_position).unwrap_or(0);
        self.targets = Targets {
            velocity: od.get_at::<i32>(self.h.target_velocity).unwrap_or(0),
            torque: od.get_at::<i16>(self.h.target_torque).unwrap_or(0),
            position,
            previous_position: Some(self.targets.position),
        };
        self.enabled_command = self.compute_enabled_command();
    }

    /// The command in operation enabled for the targets just latched (advances the ramps
    /// by one cycle).
    fn compute_enabled_command(&mut self) -> DriveCommand {
        let dt = self.params.cycle.as_secs_f64();
        let res = self.screw_resolution();
        let per_inc = core::f64::consts::TAU / res;
        let max_speed = self.params.max_motor_speed_rad_s;
        let step = self.params.tuning.profile_acceleration_rad_s2 * dt;
        let ramp_to = |from: f64, to: f64| {
            if (to - from).abs() <= step {
                to
            } else {
                from + step.copysign(to - from)
            }
        };
        let mode = self.device.mode_display();
        let enabled = self.device.is_operation_enabled();
        let velocity_unit = self.screw_rad_s_per_velocity_unit();
        let target_rad_s = |v: i32| match velocity_unit {
            None => f64::from(v) * per_inc,
            Some(k) => f64::from(v) * k,
        };
        let pi = (self.params.emulation.speed_loop == SpeedLoop::Pi).then_some((
            self.params.emulation.speed_pi_kp,
            self.params.emulation.speed_pi_ki_per_s,
        ));
        let measured_rad_s = self.actuals.velocity_rad_s;
        let mut integral = self.speed_integral_rad;
        let mut limited = false;
        let mut clamp_speed = |w: f64| {
            if w.abs() > max_speed {
                limited = true;
                max_speed.copysign(w)
            } else {
                w
            }
        };
        let command = if enabled && self.device.is_halted() {
            self.ramp_rad_s = ramp_to(self.ramp_rad_s, 0.0);
            DriveCommand::Velocity {
                rad_s: self.ramp_rad_s,
            }
        } else {
            match mode {
                Mode::CyclicSynchronousVelocity => {
                    self.ramp_rad_s = self.actuals.velocity_rad_s;
                    let target = target_rad_s(self.targets.velocity);
                    let rad_s = match pi {
                        None => target,
                        Some((kp, ki)) => {
                            // PI around the eq. 14 loop, at the SYNC rate (docs/hil-sim.md).
                            let e = target - measured_rad_s;
                            if enabled {
                                integral += e * dt;
                            } else {
                                integral = 0.0;
                            }
                            target + kp * e + ki * integral
                        }
                    };
                    DriveCommand::Velocity {
                        rad_s: clamp_speed(rad_s),
                    }
                }
                Mode::CyclicSynchronousTorque | Mode::ProfileTorque => {
                    self.ramp_rad_s = self.actuals.velocity_rad_s;
                    let max =
                        f64::from(self.node.od().get_at::<u16>(self.h.max_torque).unwrap_or(0));
                    let t = f64::from(self.targets.torque);
                    let t = if t.abs() > max {
                        limited = true;
                        max.copysign(t)
                    } else {
                        t
                    };
                    DriveCommand::Torque {
                        nm: t * 1e-3 * self.screw_rated_torque_nm(),
                    }
                }
                Mode::CyclicSynchronousPosition => {
                    self.ramp_rad_s = self.actuals.velocity_rad_s;
                    let mut actual = (self.actuals.position_rad / per_inc).floor();
                    if self.position_offset_inc != 0 {
                        actual += f64::from(self.position_offset_inc);
                    }
                    let error = f64::from(self.targets.position) - actual;
                    let period = self.interpolation_period_s().unwrap_or(dt);
                    let ff = match self.targets.previous_position {
                        Some(p) if period > 0.0 => {
                            f64::from(self.targets.position.wrapping_sub(p)) * per_inc / period
                        }
                        _ => 0.0,
                    };
                    let kp = self.params.tuning.csp_position_gain_per_s;
                    DriveCommand::Velocity {
                        rad_s: clamp_speed(ff + kp * error * per_inc),
                    }
                }
                Mode::ProfileVelocity => {
                    let target = clamp_speed(target_rad_s(self.targets.velocity));
                    self.ramp_rad_s = if enabled {
                        ramp_to(self.ramp_rad_s, target)
                    } else {
                        self.actuals.velocity_rad_s
                    };
                    DriveCommand::Velocity {
                        rad_s: self.ramp_rad_s,
                    }
                }
                _ => {
                    self.ramp_rad_s = self.actuals.velocity_rad_s;
                    DriveCommand::Velocity { rad_s: 0.0 }
                }
            }
        };
        self.device.set_internal_limit(limited && enabled);
        if pi.is_some() {
            // Conditional integration: no windup while the speed is clamped.
            self.speed_integral_rad = if !enabled {
                0.0
            } else if limited {
                self.speed_integral_rad
            } else {
                integral
            };
        }
        command
    }

    /// 0x60C2: value * 10^index seconds.
    fn interpolation_period_s(&self) -> Option<f64> {
        let od = self.node.od();
        let value = od.get_u8(0x60C2, 1).ok()?;
        let index = od.get_i8(0x60C2, 2).ok()?;
        Some(f64::from(value) * 10f64.powi(i32::from(index)))
    }

    /// After every input: device events, statusword, the command.
    fn finish(&mut self, now: Instant) {
        while let Some(e) = self.device.poll_event() {
            match e {
                DeviceEvent::Transition { number: 15, .. } => {
                    self.device.set_following_error(false);
                    for code in core::mem::take(&mut self.faults) {
                        self.node.clear_error(now, Some(code));
                    }
                }
                DeviceEvent::Refused { .. } => self.refusals += 1,
                _ => {}
            }
        }
        if matches!(self.homing, Homing::Running { .. }) && !self.device.is_operation_enabled() {
            // Homing is interrupted by leaving operation enabled (CiA 402).
            self.homing = Homing::Idle;
        }
        self.refresh_od(now);
        self.command = match self.device.state() {
            State::OperationEnabled => self.enabled_command,
            State::QuickStopActive | State::FaultReactionActive => DriveCommand::QuickStop,
            _ => DriveCommand::Disabled,
        };
    }

    /// Statusword, mode display and error code into the dictionary; event-driven TPDOs
    /// mapping them are scheduled when they change.
    fn refresh_od(&mut self, now: Instant) {
        let mut sw = self.device.statusword().raw();
        let mode = self.device.mode_display().raw();
        if self.device.mode_display() == Mode::Homing {
            // Mode 6: bit 10 target reached, bit 12 homing attained, bit 13 homing error.
            sw &= !((1 << 10) | (1 << 12) | (1 << 13));
            sw |= match self.homing {
                Homing::Attained => (1 << 10) | (1 << 12),
                Homing::Error => (1 << 10) | (1 << 13),
                Homing::Idle | Homing::Running { .. } => 0,
            };
        }
        let code = self.device.error_code();
        let od = self.node.od_mut();
        let changed = [
            od.get_at::<u16>(self.h.statusword) != Ok(sw),
            od.get_at::<i8>(self.h.mode_display) != Ok(mode),
            od.get_at::<u16>(self.h.error_code) != Ok(code),
        ];
        let _ = od.set_at(self.h.statusword, sw);
        let _ = od.set_at(self.h.mode_display, mode);
        let _ = od.set_at(self.h.error_code, code);
        if changed.iter().any(|c| *c) {
            let mut objects = [(0u16, 0u8); 3];
            let mut n = 0;
            for (c, index) in changed.into_iter().zip([0x6041, 0x6061, 0x603F]) {
                if c {
                    objects[n] = (index, 0);
                    n += 1;
                }
            }
            self.node.notify_changed_all(now, &objects[..n]);
        }
    }
}

fn device_config(params: &DriveParams, supported: SupportedModes) -> DeviceConfig {
    DeviceConfig {
        supported_modes: supported,
        initial_mode: Mode::Unknown(0),
        quick_stop_option: QuickStopOption::QuickStopRamp,
        init_time: Duration::ZERO,
        quick_stop_time: params.tuning.quick_stop_timeout,
        fault_reaction_time: params.tuning.fault_reaction_time,
        mode_switch_time: params.tuning.mode_switch_time,
    }
}
