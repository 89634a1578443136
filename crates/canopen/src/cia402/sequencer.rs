//! The master side of CiA 402 device control: a per-drive sequencer that brings a drive from
//! any state to operation enabled in a requested mode, or down to a safe state.
//!
//! The sequencer does not own the transport. Each cycle the gateway feeds it the last
//! statusword (0x6041) and mode display (0x6061) it received and writes the controlword
//! (0x6040) and the mode (0x6060) of the returned [`Action`], by RPDO or SDO. The step is a
//! function of the sequencer's own state, the inputs and `now`; nothing else is read.
//!
//! Enabling (CiA 402-2, device control: state machine and controlword commands):
//!
//! ```text
//! not ready to switch on  -> 0x00, wait for the drive (transition 1 is automatic)
//! switch on disabled      -> 0x06 shutdown                         (transition 2)
//! ready to switch on      -> 0x07 switch on                        (transition 3)
//! switched on             -> 0x07 until 0x6061 == request, then 0x0F enable operation (4)
//! operation enabled       -> 0x0F; done once 0x6061 == request
//! quick stop active       -> 0x00 disable voltage                  (transition 12)
//! fault reaction active   -> 0x00, wait for fault                  (transition 14)
//! fault                   -> 0x00 (bit 7 low), then 0x80 (rising edge, transition 15);
//!                            the next state's command has bit 7 low again; if the drive
//!                            stays in fault, the pulse repeats every `fault_reset_retry`
//! ```
//!
//! Shutting down: [`ShutdownKind::QuickStop`] sends quick stop 0x02 from operation enabled,
//! waits in quick stop active until the drive reports it has stopped (statusword bit 10) or
//! leaves by itself, then disable voltage 0x00; [`ShutdownKind::DisableOperation`] steps down
//! disable operation 0x07, shutdown 0x06, disable voltage 0x00. Switch on disabled, not ready
//! to switch on and fault are safe.
//!
//! Every attempt (the time the drive spends in one state while the sequencer wants it to
//! move) has a timeout; the error names the state it stuck in. While the drive waits in
//! switched on or operation enabled for the mode display, the mode timeout applies instead.

use core::fmt;

use heapless::Deque;

use crate::cia402::controlword::Controlword;
use crate::cia402::mode::Mode;
use crate::cia402::statusword::{State, Statusword};
use crate::time::{Duration, Instant};
use crate::timer::push_evicting;

/// Timeouts of the sequencer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SequencerConfig {
    /// How long the drive may stay in one state while the sequencer asks it to move on.
    /// Must exceed the drive's quick stop ramp and fault reaction times.
    pub attempt_timeout: Duration,
    /// How long the mode display may differ from the requested mode.
    pub mode_timeout: Duration,
    /// How long bit 7 stays high in fault before the reset pulse is repeated.
    pub fault_reset_retry: Duration,
}

impl Default for SequencerConfig {
    fn default() -> Self {
        Self {
            attempt_timeout: Duration::from_secs(1),
            mode_timeout: Duration::from_millis(500),
            fault_reset_retry: Duration::from_millis(100),
        }
    }
}

/// How to bring an enabled drive to a safe state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShutdownKind {
    /// Quick stop 0x02 (the drive stops per 0x605A), then disable voltage 0x00.
    QuickStop,
    /// Disable operation 0x07, shutdown 0x06, disable voltage 0x00 (the drive stops per its
    /// disable operation option 0x605C).
    DisableOperation,
}

/// What the sequencer is trying to do; named in its errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Goal {
    Enable { mode: Mode },
    Shutdown { kind: ShutdownKind },
}

impl fmt::Display for Goal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Goal::Enable { mode } => write!(f, "enabling operation in {mode}"),
            Goal::Shutdown {
                kind: ShutdownKind::QuickStop,
            } => f.write_str("quick-stopping"),
            Goal::Shutdown {
                kind: ShutdownKind::DisableOperation,
            } => f.write_str("shutting down"),
        }
    }
}

/// Why a sequence failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SequencerError {
    #[error("drive stuck in {state} for {waited} while {goal}")]
    Stuck {
        state: State,
        goal: Goal,
        waited: Duration,
    },
    #[error("statusword 0x{statusword:04X} matches no CiA 402 state for {waited} while {goal}")]
    NoState {
        statusword: u16,
        goal: Goal,
        waited: Duration,
    },
    #[error("no statusword received for {waited} while {goal}")]
    NoStatusword { goal: Goal, waited: Duration },
    #[error("mode display shows {displayed}, not the requested {requested}, after {waited}")]
    ModeTimeout {
        requested: Mode,
        displayed: Mode,
        waited: Duration,
    },
}

/// What to write to the drive this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Action {
    /// 0x6040.
    pub controlword: Controlword,
    /// 0x6060, while a mode is requested.
    pub mode: Option<Mode>,
}

impl Action {
    const fn cw(controlword: Controlword, mode: Option<Mode>) -> Action {
        Action { controlword, mode }
    }
}

/// Where the sequencer stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequencerStatus {
    /// Nothing requested (or the enabled drive was lost).
    Idle,
    Enabling {
        mode: Mode,
    },
    /// Operation enabled with the mode display equal to the request.
    Enabled {
        mode: Mode,
    },
    ShuttingDown {
        kind: ShutdownKind,
    },
    /// The drive reached a safe state.
    Safe {
        state: State,
    },
    Failed(SequencerError),
}

/// What the sequencer reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequencerEvent {
    /// The drive's state changed (`None`: a statusword matching no state).
    StateChanged {
        from: Option<State>,
        to: Option<State>,
    },
    /// The drive is operation enabled in `mode`.
    Enabled { mode: Mode },
    /// The drive reached a safe state.
    SafeState { state: State },
    /// The sequence failed; the sequencer now sends the fail-safe controlword.
    Failed(SequencerError),
    /// An enabled drive left operation enabled on its own (fault, local quick stop). The
    /// sequencer goes idle; it never re-enables a drive without a new request.
    Lost { state: Option<State> },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FaultPulse {
    /// Bit 7 low not sent yet in this fault.
    Start,
    /// Bit 7 low was sent last cycle.
    LowSent,
    /// Bit 7 high since.
    High { since: Instant },
}

/// Brings one drive to operation enabled in a mode, or to a safe state.
///
/// Method kinds:
/// - inputs: [`update`](Self::update) (the step: statusword and mode display in, action out),
///   [`handle_timeout`](Self::handle_timeout) (when no statusword arrives);
/// - mutators: [`enable`](Self::enable), [`shutdown`](Self::shutdown), [`reset`](Self::reset);
/// - outputs, in this order: the [`Action`] returned by `update`,
///   [`poll_timeout`](Self::poll_timeout), [`poll_event`](Self::poll_event);
/// - getters: [`status`](Self::status), [`action`](Self::action).
///
/// Idle and failed, it sends quick stop 0x02: from every state that either changes nothing
/// or moves toward switch on disabled, and it never cuts a running quick stop ramp short.
#[derive(Debug, Clone)]
pub struct Sequencer {
    config: SequencerConfig,
    status: SequencerStatus,
    seen: Option<Option<State>>,
    statusword: Statusword,
    display: Mode,
    attempt_since: Instant,
    mode_since: Option<Instant>,
    fault: FaultPulse,
    action: Action,
    events: Deque<SequencerEvent, 8>,
}

/// The controlword of an idle or failed sequencer.
const FAIL_SAFE: Controlword = Controlword::QUICK_STOP;

impl Sequencer {
    pub const fn new(config: SequencerConfig) -> Sequencer {
        Sequencer {
            config,
            status: SequencerStatus::Idle,
            seen: None,
            statusword: Statusword(0),
            display: Mode::Unknown(0),
            attempt_since: Instant::ZERO,
            mode_since: None,
            fault: FaultPulse::Start,
            action: Action::cw(FAIL_SAFE, None),
            events: Deque::new(),
        }
    }

    /// Bring the drive to operation enabled in `mode`. Asking again for the mode it is
    /// enabled in changes nothing.
    pub fn enable(&mut self, now: Instant, mode: Mode) {
        if self.status == (SequencerStatus::Enabled { mode }) {
            return;
        }
        self.begin(now, SequencerStatus::Enabling { mode });
    }

    /// Bring the drive to a safe state (switch on disabled, or fault).
    pub fn shutdown(&mut self, now: Instant, kind: ShutdownKind) {
        self.begin(now, SequencerStatus::ShuttingDown { kind });
    }

    /// Forget the goal (and a failure); the sequencer goes idle.
    pub fn reset(&mut self) {
        self.status = SequencerStatus::Idle;
        self.mode_since = None;
    }

    fn begin(&mut self, now: Instant, status: SequencerStatus) {
        self.status = status;
        self.attempt_since = now;
        self.mode_since = None;
        self.fault = FaultPulse::Start;
    }

    pub fn status(&self) -> SequencerStatus {
        self.status
    }

    /// The action of the last step.
    pub fn action(&self) -> Action {
        self.action
    }

    fn goal(&self) -> Option<Goal> {
        match self.status {
            SequencerStatus::Enabling { mode } => Some(Goal::Enable { mode }),
            SequencerStatus::ShuttingDown { kind } => Some(Goal::Shutdown { kind }),
            _ => None,
        }
    }

    /// The step: given the last statusword and mode display received from the drive,
    /// return what to write this cycle. Call it once per cycle (each SYNC), after the
    /// drive's TPDO (or SDO upload) has been processed.
    pub fn update(&mut self, now: Instant, statusword: Statusword, mode_display: Mode) -> Action {
        let state = statusword.state();
        match self.seen {
            Some(prev) if prev == state => {}
            prev => {
                if let Some(from) = prev {
                    push_evicting(
                        &mut self.events,
                        SequencerEvent::StateChanged { from, to: state },
                    );
                }
                self.seen = Some(state);
                self.attempt_since = now;
                self.mode_since = None;
                if state != Some(State::Fault) {
                    self.fault = FaultPulse::Start;
                }
            }
        }
        self.statusword = statusword;
        self.display = mode_display;
        let action = self.step(now, state, statusword, mode_display);
        let action = if self.check_deadlines(now) {
            Action::cw(FAIL_SAFE, None)
        } else {
            action
        };
        self.action = action;
        action
    }

    fn step(
        &mut self,
        now: Instant,
        state: Option<State>,
        sw: Statusword,
        display: Mode,
    ) -> Action {
        match self.status {
            SequencerStatus::Idle | SequencerStatus::Failed(_) => Action::cw(FAIL_SAFE, None),
            SequencerStatus::Safe { .. } => Action::cw(Controlword::DISABLE_VOLTAGE, None),
            SequencerStatus::Enabled { mode } => {
                if state == Some(State::OperationEnabled) {
                    Action::cw(Controlword::ENABLE_OPERATION, Some(mode))
                } else {
                    self.status = SequencerStatus::Idle;
                    push_evicting(&mut self.events, SequencerEvent::Lost { state });
                    Action::cw(FAIL_SAFE, None)
                }
            }
            SequencerStatus::Enabling { mode } => self.enable_step(now, state, display, mode),
            SequencerStatus::ShuttingDown { kind } => self.shutdown_step(state, sw, kind),
        }
    }

    fn enable_step(
        &mut self,
        now: Instant,
        state: Option<State>,
        display: Mode,
        mode: Mode,
    ) -> Action {
        let cw = match state {
            // No decodable state: repeat the last command and let the attempt time out.
            None => self.action.controlword,
            Some(State::NotReadyToSwitchOn) => Controlword::DISABLE_VOLTAGE,
            Some(State::SwitchOnDisabled) => Controlword::SHUTDOWN,
            Some(State::ReadyToSwitchOn) => Controlword::SWITCH_ON_CMD,
            Some(State::SwitchedOn) => {
                if display == mode {
                    self.mode_since = None;
                    Controlword::ENABLE_OPERATION
                } else {
                    self.mode_since.get_or_insert(now);
                    Controlword::SWITCH_ON_CMD
                }
            }
            Some(State::OperationEnabled) => {
                if display == mode {
                    self.mode_since = None;
                    self.status = SequencerStatus::Enabled { mode };
                    push_evicting(&mut self.events, SequencerEvent::Enabled { mode });
                } else {
                    // Already enabled in another mode: switch on the fly (CiA 402 allows it
                    // in operation enabled) rather than dropping the torque.
                    self.mode_since.get_or_insert(now);
                }
                Controlword::ENABLE_OPERATION
            }
            Some(State::QuickStopActive) => Controlword::DISABLE_VOLTAGE,
            Some(State::FaultReactionActive) => Controlword::DISABLE_VOLTAGE,
            Some(State::Fault) => self.fault_pulse(now),
        };
        Action::cw(cw, Some(mode))
    }

    fn fault_pulse(&mut self, now: Instant) -> Controlword {
        match self.fault {
            FaultPulse::Start => {
                self.fault = FaultPulse::LowSent;
                Controlword::DISABLE_VOLTAGE
            }
            FaultPulse::LowSent => {
                self.fault = FaultPulse::High { since: now };
                Controlword::FAULT_RESET
            }
            FaultPulse::High { since } if now - since >= self.config.fault_reset_retry => {
                self.fault = FaultPulse::LowSent;
                Controlword::DISABLE_VOLTAGE
            }
            FaultPulse::High { .. } => Controlword::FAULT_RESET,
        }
    }

    fn shutdown_step(
        &mut self,
        state: Option<State>,
        sw: Statusword,
        kind: ShutdownKind,
    ) -> Action {
        let quick = kind == ShutdownKind::QuickStop;
        let cw = match state {
            None => self.action.controlword,
            Some(s @ (State::NotReadyToSwitchOn | State::SwitchOnDisabled | State::Fault)) => {
                self.status = SequencerStatus::Safe { state: s };
                push_evicting(&mut self.events, SequencerEvent::SafeState { state: s });
                Controlword::DISABLE_VOLTAGE
            }
            Some(State::FaultReactionActive) => Controlword::DISABLE_VOLTAGE,
            Some(State::OperationEnabled) if quick => Controlword::QUICK_STOP,
            Some(State::OperationEnabled) => Controlword::DISABLE_OPERATION,
            Some(State::QuickStopActive) if sw.target_reached() => Controlword::DISABLE_VOLTAGE,
            Some(State::QuickStopActive) => Controlword::QUICK_STOP,
            Some(State::SwitchedOn) if quick => Controlword::DISABLE_VOLTAGE,
            Some(State::SwitchedOn) => Controlword::SHUTDOWN,
            Some(State::ReadyToSwitchOn) => Controlword::DISABLE_VOLTAGE,
        };
        Action::cw(cw, None)
    }

    /// The failure deadline of the current attempt (or mode wait).
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.goal()?;
        Some(match self.mode_since {
            Some(since) => since + self.config.mode_timeout,
            None => self.attempt_since + self.config.attempt_timeout,
        })
    }

    /// Check the deadlines against the last statusword when none has arrived for a while.
    pub fn handle_timeout(&mut self, now: Instant) {
        if self.check_deadlines(now) {
            self.action = Action::cw(FAIL_SAFE, None);
        }
    }

    /// Fail the sequence if its deadline has passed; true if it failed now.
    fn check_deadlines(&mut self, now: Instant) -> bool {
        let Some(goal) = self.goal() else {
            return false;
        };
        let Some(deadline) = self.poll_timeout() else {
            return false;
        };
        if now < deadline {
            return false;
        }
        let error = match (self.mode_since, goal) {
            (Some(since), Goal::Enable { mode }) => SequencerError::ModeTimeout {
                requested: mode,
                displayed: self.display,
                waited: now - since,
            },
            _ => {
                let waited = now - self.attempt_since;
                match self.seen {
                    None => SequencerError::NoStatusword { goal, waited },
                    Some(Some(state)) => SequencerError::Stuck {
                        state,
                        goal,
                        waited,
                    },
                    Some(None) => SequencerError::NoState {
                        statusword: self.statusword.0,
                        goal,
                        waited,
                    },
                }
            }
        };
        self.status = SequencerStatus::Failed(error);
        self.mode_since = None;
        push_evicting(&mut self.events, SequencerEvent::Failed(error));
        true
    }

    pub fn poll_event(&mut self) -> Option<SequencerEvent> {
        self.events.pop_front()
    }
}
