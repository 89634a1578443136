//! The device side of the CiA 402 drive state machine, for virtual drives (hil-sim).
//!
//! The full state graph of CiA 402-2 (device control: state machine), driven by controlword
//! writes, with the quick stop option code 0x605A, the fault reaction, the fault reset edge,
//! the modes of operation and statusword generation.
//!
//! ```text
//!  #  from                     to                       trigger
//!  0  (power on)               not ready to switch on   Device::new
//!  1  not ready to switch on   switch on disabled       initialisation done (power_on)
//!  2  switch on disabled       ready to switch on       shutdown 0x06
//!  3  ready to switch on       switched on              switch on 0x07 (needs mains)
//!  4  switched on              operation enabled        enable operation 0x0F
//!     ready to switch on       operation enabled        0x0F: 3 then 4
//!  5  operation enabled        switched on              disable operation 0x07
//!  6  switched on              ready to switch on       shutdown 0x06
//!  7  ready to switch on       switch on disabled       disable voltage 0x00 / quick stop 0x02
//!  8  operation enabled        ready to switch on       shutdown 0x06
//!  9  operation enabled        switch on disabled       disable voltage 0x00
//! 10  switched on              switch on disabled       disable voltage 0x00 / quick stop 0x02
//! 11  operation enabled        quick stop active        quick stop 0x02
//! 12  quick stop active        switch on disabled       stop complete (0x605A 0..4) / 0x00
//! 13  any                      fault reaction active    raise_fault
//! 14  fault reaction active    fault                    fault reaction complete
//! 15  fault                    switch on disabled       rising edge of controlword bit 7
//! 16  quick stop active        operation enabled        0x0F after the stop (0x605A 5..8)
//! ```
//!
//! Commands that have no transition from the current state are refused: the drive stays and
//! reports [`DeviceEvent::Refused`] (once per state and controlword value). Commands whose
//! target is the current state ("enable operation" in operation enabled) change nothing and
//! are not refusals, because masters write the controlword every cycle.

use heapless::Deque;

use crate::abort::AbortCode;
use crate::cia402::controlword::{Command, Controlword};
use crate::cia402::mode::{Mode, ModeError, SupportedModes};
use crate::cia402::statusword::{State, Statusword};
use crate::time::{Duration, Instant};
use crate::timer::{TimerKind, TimerTable, push_evicting};
use crate::wire::enum_with_unknown;

enum_with_unknown! {
    /// Quick stop option code, object 0x605A (CiA 402-2, device control: quick stop option
    /// code).
    pub enum QuickStopOption(i16) {
        /// Disable the drive function at once (the motor coasts), then switch on disabled.
        DisableDrive = 0,
        /// Slow down on the slow down ramp, then switch on disabled.
        SlowDownRamp = 1,
        /// Slow down on the quick stop ramp, then switch on disabled (the default).
        QuickStopRamp = 2,
        /// Slow down at the current limit, then switch on disabled.
        CurrentLimit = 3,
        /// Slow down at the voltage limit, then switch on disabled.
        VoltageLimit = 4,
        /// Slow down on the slow down ramp and stay in quick stop active.
        SlowDownRampStay = 5,
        /// Slow down on the quick stop ramp and stay in quick stop active.
        QuickStopRampStay = 6,
        /// Slow down at the current limit and stay in quick stop active.
        CurrentLimitStay = 7,
        /// Slow down at the voltage limit and stay in quick stop active.
        VoltageLimitStay = 8,
    }
}

impl QuickStopOption {
    /// Options 5 to 8 keep the drive in quick stop active after the stop; from there
    /// "enable operation" (transition 16) resumes.
    pub const fn stays_in_quick_stop(self) -> bool {
        matches!(self.raw(), 5..=8)
    }
}

/// Why a quick stop option was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum QuickStopOptionError {
    #[error("quick stop option {value} is not supported (0 to 8)")]
    Unsupported { value: i16 },
}

impl QuickStopOptionError {
    /// The SDO abort for a refused 0x605A write (0x06090030).
    pub const fn abort_code(self) -> AbortCode {
        AbortCode::ValueRange
    }
}

/// How a virtual drive behaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeviceConfig {
    /// 0x6502; requests of other modes are refused.
    pub supported_modes: SupportedModes,
    /// The mode of operation (display) at power-on; `Mode::Unknown(0)` is "no mode".
    pub initial_mode: Mode,
    /// 0x605A.
    pub quick_stop_option: QuickStopOption,
    /// Not ready to switch on -> switch on disabled after power-on (transition 1).
    pub init_time: Duration,
    /// How long the quick stop ramp takes unless [`Device::motion_stopped`] ends it sooner.
    pub quick_stop_time: Duration,
    /// Fault reaction active -> fault (transition 14).
    pub fault_reaction_time: Duration,
    /// How long until 0x6061 shows a newly requested mode.
    pub mode_switch_time: Duration,
}

impl Default for DeviceConfig {
    fn default() -> Self {
        Self {
            supported_modes: SupportedModes::HILGATE,
            initial_mode: Mode::Unknown(0),
            quick_stop_option: QuickStopOption::QuickStopRamp,
            init_time: Duration::ZERO,
            quick_stop_time: Duration::from_millis(100),
            fault_reaction_time: Duration::from_millis(10),
            mode_switch_time: Duration::ZERO,
        }
    }
}

/// Why a controlword did not move the drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// Still initialising (not ready to switch on): the controlword is not processed yet.
    NotReady,
    /// The command has no transition from the current state.
    IllegalTransition,
    /// "Switch on" needs high voltage (see [`Device::set_mains`]).
    NoMainsVoltage,
    /// In fault, only a rising edge of controlword bit 7 leaves (send bit 7 low first).
    NoFaultResetEdge,
    /// The fault reaction runs; nothing is accepted until it is complete.
    FaultReactionActive,
    /// "Enable operation" from quick stop active before the drive has stopped.
    QuickStopRunning,
    /// Local control (statusword bit 9 clear): the controlword is ignored.
    LocalControl,
}

/// What the virtual drive reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceEvent {
    /// A state transition, with its number in the CiA 402 state graph.
    Transition { from: State, to: State, number: u8 },
    /// A controlword that did not move the drive.
    Refused {
        state: State,
        controlword: Controlword,
        reason: Refusal,
    },
    /// 0x6061 now shows `to`.
    ModeChanged { from: Mode, to: Mode },
    /// The quick stop ramp has ended (the motor stands still).
    QuickStopComplete,
    /// A fault was raised; 0x603F holds `error_code`.
    FaultRaised { error_code: u16 },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DeviceTimer {
    Init,
    QuickStop,
    FaultReaction,
    ModeSwitch,
}

impl TimerKind for DeviceTimer {
    const ALL: &'static [Self] = &[
        DeviceTimer::Init,
        DeviceTimer::QuickStop,
        DeviceTimer::FaultReaction,
        DeviceTimer::ModeSwitch,
    ];
    fn index(self) -> usize {
        self as usize
    }
}

/// One virtual CiA 402 drive's device control.
///
/// Method kinds:
/// - inputs: [`write_controlword`](Self::write_controlword) (an RPDO or SDO write of 0x6040),
///   [`request_mode`](Self::request_mode) (0x6060), [`handle_timeout`](Self::handle_timeout);
/// - mutators from the simulation: [`power_on`](Self::power_on),
///   [`raise_fault`](Self::raise_fault), [`motion_stopped`](Self::motion_stopped),
///   [`set_quick_stop_option`](Self::set_quick_stop_option), [`set_mains`](Self::set_mains),
///   [`set_remote`](Self::set_remote) and the flag setters;
/// - outputs, in this order: [`poll_timeout`](Self::poll_timeout),
///   [`poll_event`](Self::poll_event) (the OD or TPDO layer reads
///   [`statusword`](Self::statusword));
/// - getters: [`state`](Self::state), [`is_operation_enabled`](Self::is_operation_enabled),
///   [`is_quick_stopping`](Self::is_quick_stopping), [`is_in_fault`](Self::is_in_fault),
///   [`is_halted`](Self::is_halted), [`follows_command`](Self::follows_command),
///   [`mode_display`](Self::mode_display), [`error_code`](Self::error_code), …
#[derive(Debug, Clone)]
pub struct Device {
    config: DeviceConfig,
    state: State,
    controlword: Controlword,
    requested_mode: Mode,
    mode_display: Mode,
    error_code: u16,
    mains: bool,
    remote: bool,
    flags: u16,
    quick_stop_done: bool,
    last_refusal: Option<(State, Controlword)>,
    timers: TimerTable<DeviceTimer, 4>,
    events: Deque<DeviceEvent, 16>,
}

/// Statusword flags the simulation sets directly.
const SIM_FLAGS: u16 = Statusword::WARNING
    | Statusword::TARGET_REACHED
    | Statusword::INTERNAL_LIMIT
    | Statusword::FOLLOWING_ERROR;

impl Device {
    /// A drive just after transition 0: not ready to switch on, mains present, remote.
    pub const fn new(config: DeviceConfig) -> Device {
        Device {
            config,
            state: State::NotReadyToSwitchOn,
            controlword: Controlword(0),
            requested_mode: config.initial_mode,
            mode_display: config.initial_mode,
            error_code: 0,
            mains: true,
            remote: true,
            flags: 0,
            quick_stop_done: false,
            last_refusal: None,
            timers: TimerTable::new(),
            events: Deque::new(),
        }
    }

    pub fn config(&self) -> &DeviceConfig {
        &self.config
    }

    /// Start initialisation: after `init_time` the drive is switch on disabled
    /// (transition 1; at once when `init_time` is zero).
    pub fn power_on(&mut self, now: Instant) {
        if self.state != State::NotReadyToSwitchOn || self.timers.is_armed(DeviceTimer::Init) {
            return;
        }
        if self.config.init_time.is_zero() {
            self.go(State::SwitchOnDisabled, 1);
        } else {
            self.timers
                .set(DeviceTimer::Init, now + self.config.init_time);
        }
    }

    /// A write of the controlword (0x6040).
    pub fn write_controlword(&mut self, now: Instant, controlword: Controlword) {
        let previous = self.controlword;
        self.controlword = controlword;
        if !self.remote {
            return self.refuse(Refusal::LocalControl);
        }
        let edge = controlword.is_fault_reset_edge(previous);
        use Command as C;
        use State as S;
        match (self.state, controlword.command()) {
            (S::NotReadyToSwitchOn, _) => self.refuse(Refusal::NotReady),
            (S::FaultReactionActive, _) => self.refuse(Refusal::FaultReactionActive),
            (S::Fault, C::FaultReset) if edge => {
                self.error_code = 0;
                self.go(S::SwitchOnDisabled, 15);
            }
            (S::Fault, _) => self.refuse(Refusal::NoFaultResetEdge),
            // A fault reset outside fault resets nothing (warnings, at most).
            (_, C::FaultReset) => {}

            (S::SwitchOnDisabled, C::Shutdown) => self.go(S::ReadyToSwitchOn, 2),
            (S::SwitchOnDisabled, C::DisableVoltage | C::QuickStop) => {}
            (S::SwitchOnDisabled, C::SwitchOn | C::EnableOperation) => {
                self.refuse(Refusal::IllegalTransition)
            }

            (S::ReadyToSwitchOn, C::SwitchOn | C::EnableOperation) if !self.mains => {
                self.refuse(Refusal::NoMainsVoltage)
            }
            (S::ReadyToSwitchOn, C::SwitchOn) => self.go(S::SwitchedOn, 3),
            (S::ReadyToSwitchOn, C::EnableOperation) => {
                self.go(S::SwitchedOn, 3);
                self.go(S::OperationEnabled, 4);
            }
            (S::ReadyToSwitchOn, C::Shutdown) => {}
            (S::ReadyToSwitchOn, C::DisableVoltage | C::QuickStop) => {
                self.go(S::SwitchOnDisabled, 7)
            }

            (S::SwitchedOn, C::EnableOperation) => self.go(S::OperationEnabled, 4),
            (S::SwitchedOn, C::SwitchOn) => {}
            (S::SwitchedOn, C::Shutdown) => self.go(S::ReadyToSwitchOn, 6),
            (S::SwitchedOn, C::DisableVoltage | C::QuickStop) => self.go(S::SwitchOnDisabled, 10),

            (S::OperationEnabled, C::EnableOperation) => {}
            (S::OperationEnabled, C::SwitchOn) => self.go(S::SwitchedOn, 5),
            (S::OperationEnabled, C::Shutdown) => self.go(S::ReadyToSwitchOn, 8),
            (S::OperationEnabled, C::DisableVoltage) => self.go(S::SwitchOnDisabled, 9),
            (S::OperationEnabled, C::QuickStop) => self.start_quick_stop(now),

            (S::QuickStopActive, C::DisableVoltage) => self.go(S::SwitchOnDisabled, 12),
            (S::QuickStopActive, C::QuickStop) => {}
            (S::QuickStopActive, C::EnableOperation) => {
                if !self.config.quick_stop_option.stays_in_quick_stop() {
                    self.refuse(Refusal::IllegalTransition)
                } else if !self.quick_stop_done {
                    self.refuse(Refusal::QuickStopRunning)
                } else {
                    self.go(S::OperationEnabled, 16)
                }
            }
            (S::QuickStopActive, C::Shutdown | C::SwitchOn) => {
                self.refuse(Refusal::IllegalTransition)
            }
        }
    }

    /// A write of the modes of operation (0x6060). Unsupported modes are refused (the OD
    /// layer aborts the SDO write with [`ModeError::abort_code`], 0x06090030) and change
    /// nothing. The display follows after `mode_switch_time`.
    pub fn request_mode(&mut self, now: Instant, mode: Mode) -> Result<(), ModeError> {
        if !self.config.supported_modes.contains(mode) {
            return Err(ModeError::Unsupported { mode });
        }
        self.requested_mode = mode;
        if mode == self.mode_display {
            self.timers.stop(DeviceTimer::ModeSwitch);
        } else if self.config.mode_switch_time.is_zero() {
            self.show_requested_mode();
        } else {
            self.timers
                .set(DeviceTimer::ModeSwitch, now + self.config.mode_switch_time);
        }
        Ok(())
    }

    /// A write of the quick stop option code (0x605A).
    pub fn set_quick_stop_option(&mut self, value: i16) -> Result<(), QuickStopOptionError> {
        match QuickStopOption::from_raw(value) {
            QuickStopOption::Unknown(value) => Err(QuickStopOptionError::Unsupported { value }),
            option => {
                self.config.quick_stop_option = option;
                Ok(())
            }
        }
    }

    /// A fault occurs (transition 13): fault reaction active, then fault after
    /// `fault_reaction_time` (transition 14). `error_code` goes to 0x603F. A fault raised
    /// during the fault reaction or in fault only updates the error code.
    pub fn raise_fault(&mut self, now: Instant, error_code: u16) {
        self.error_code = error_code;
        push_evicting(&mut self.events, DeviceEvent::FaultRaised { error_code });
        if matches!(self.state, State::FaultReactionActive | State::Fault) {
            return;
        }
        self.go(State::FaultReactionActive, 13);
        if self.config.fault_reaction_time.is_zero() {
            self.go(State::Fault, 14);
        } else {
            self.timers.set(
                DeviceTimer::FaultReaction,
                now + self.config.fault_reaction_time,
            );
        }
    }

    /// The simulation reports that the quick stop ramp has brought the motor to rest
    /// (sooner than `quick_stop_time`).
    pub fn motion_stopped(&mut self, _now: Instant) {
        if self.state == State::QuickStopActive && !self.quick_stop_done {
            self.complete_quick_stop();
        }
    }

    /// Whether high voltage (the DC link) is present: statusword bit 4, and needed for
    /// "switch on".
    pub fn set_mains(&mut self, present: bool) {
        self.mains = present;
    }

    /// Remote (bit 9 set, the controlword is processed) or local control.
    pub fn set_remote(&mut self, remote: bool) {
        self.remote = remote;
    }

    /// Statusword bit 7.
    pub fn set_warning(&mut self, on: bool) {
        self.set_flag(Statusword::WARNING, on);
    }
    /// Statusword bit 10 (the drive sets it itself once a quick stop has stopped).
    pub fn set_target_reached(&mut self, on: bool) {
        self.set_flag(Statusword::TARGET_REACHED, on);
    }
    /// Statusword bit 11.
    pub fn set_internal_limit(&mut self, on: bool) {
        self.set_flag(Statusword::INTERNAL_LIMIT, on);
    }
    /// Statusword bit 13 (CSP following error).
    pub fn set_following_error(&mut self, on: bool) {
        self.set_flag(Statusword::FOLLOWING_ERROR, on);
    }

    fn set_flag(&mut self, bit: u16, on: bool) {
        debug_assert!(SIM_FLAGS & bit == bit);
        self.flags = if on {
            self.flags | bit
        } else {
            self.flags & !bit
        };
    }

    pub fn handle_timeout(&mut self, now: Instant) {
        if self.timers.take_if_expired(DeviceTimer::Init, now)
            && self.state == State::NotReadyToSwitchOn
        {
            self.go(State::SwitchOnDisabled, 1);
        }
        if self.timers.take_if_expired(DeviceTimer::QuickStop, now)
            && self.state == State::QuickStopActive
        {
            self.complete_quick_stop();
        }
        if self.timers.take_if_expired(DeviceTimer::FaultReaction, now)
            && self.state == State::FaultReactionActive
        {
            self.go(State::Fault, 14);
        }
        if self.timers.take_if_expired(DeviceTimer::ModeSwitch, now) {
            self.show_requested_mode();
        }
    }

    pub fn poll_timeout(&self) -> Option<Instant> {
        self.timers.next()
    }

    pub fn poll_event(&mut self) -> Option<DeviceEvent> {
        self.events.pop_front()
    }

    /// The statusword (0x6041): the state bits, bit 4 voltage enabled (mains present after
    /// initialisation), bit 9 remote, bit 10 target reached (also once a quick stop has
    /// stopped), bit 12 "follows the command value" in operation enabled in a cyclic mode
    /// without halt, and the flags the simulation sets.
    pub fn statusword(&self) -> Statusword {
        let mut sw = Statusword::for_state(self.state).with(self.flags, true);
        sw = sw.with(
            Statusword::VOLTAGE_ENABLED,
            self.mains && self.state != State::NotReadyToSwitchOn,
        );
        sw = sw.with(Statusword::REMOTE, self.remote);
        if self.state == State::QuickStopActive && self.quick_stop_done {
            sw = sw.with(Statusword::TARGET_REACHED, true);
        }
        sw.with(Statusword::FOLLOWS_COMMAND, self.follows_command())
    }

    pub fn state(&self) -> State {
        self.state
    }

    /// The last controlword written.
    pub fn controlword(&self) -> Controlword {
        self.controlword
    }

    /// 0x6061.
    pub fn mode_display(&self) -> Mode {
        self.mode_display
    }

    /// 0x6060, as last accepted.
    pub fn requested_mode(&self) -> Mode {
        self.requested_mode
    }

    /// 0x603F error code (0 when no fault).
    pub fn error_code(&self) -> u16 {
        self.error_code
    }

    pub fn quick_stop_option(&self) -> QuickStopOption {
        self.config.quick_stop_option
    }

    pub fn is_operation_enabled(&self) -> bool {
        self.state == State::OperationEnabled
    }

    /// Quick stop active and the ramp still running: the simulation decelerates the motor.
    pub fn is_quick_stopping(&self) -> bool {
        self.state == State::QuickStopActive && !self.quick_stop_done
    }

    /// Fault reaction active or fault.
    pub fn is_in_fault(&self) -> bool {
        matches!(self.state, State::FaultReactionActive | State::Fault)
    }

    /// Operation enabled with the halt bit (controlword bit 8) set: the motor stops and
    /// holds.
    pub fn is_halted(&self) -> bool {
        self.state == State::OperationEnabled && self.controlword.halt()
    }

    /// The power stage produces torque (operation enabled or quick stop active).
    pub fn power_stage_on(&self) -> bool {
        matches!(self.state, State::OperationEnabled | State::QuickStopActive)
    }

    /// Statusword bit 12 in a cyclic mode: the drive applies the target from the master.
    pub fn follows_command(&self) -> bool {
        self.state == State::OperationEnabled
            && self.mode_display.is_cyclic()
            && !self.controlword.halt()
    }

    fn start_quick_stop(&mut self, now: Instant) {
        self.go(State::QuickStopActive, 11);
        self.quick_stop_done = false;
        if self.config.quick_stop_option == QuickStopOption::DisableDrive {
            self.go(State::SwitchOnDisabled, 12);
        } else if self.config.quick_stop_time.is_zero() {
            self.complete_quick_stop();
        } else {
            self.timers
                .set(DeviceTimer::QuickStop, now + self.config.quick_stop_time);
        }
    }

    fn complete_quick_stop(&mut self) {
        self.timers.stop(DeviceTimer::QuickStop);
        self.quick_stop_done = true;
        push_evicting(&mut self.events, DeviceEvent::QuickStopComplete);
        if !self.config.quick_stop_option.stays_in_quick_stop() {
            self.go(State::SwitchOnDisabled, 12);
        }
    }

    fn show_requested_mode(&mut self) {
        let from = self.mode_display;
        let to = self.requested_mode;
        if from != to {
            self.mode_display = to;
            push_evicting(&mut self.events, DeviceEvent::ModeChanged { from, to });
        }
    }

    fn go(&mut self, to: State, number: u8) {
        let from = self.state;
        match from {
            State::QuickStopActive => self.timers.stop(DeviceTimer::QuickStop),
            State::FaultReactionActive => self.timers.stop(DeviceTimer::FaultReaction),
            State::NotReadyToSwitchOn => self.timers.stop(DeviceTimer::Init),
            _ => {}
        }
        self.state = to;
        self.last_refusal = None;
        push_evicting(
            &mut self.events,
            DeviceEvent::Transition { from, to, number },
        );
    }

    fn refuse(&mut self, reason: Refusal) {
        let key = (self.state, self.controlword);
        if self.last_refusal == Some(key) {
            return;
        }
        self.last_refusal = Some(key);
        push_evicting(
            &mut self.events,
            DeviceEvent::Refused {
                state: self.state,
                controlword: self.controlword,
                reason,
            },
        );
    }
}
