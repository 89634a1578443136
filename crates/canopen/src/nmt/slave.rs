//! The device side of NMT (CiA 301, 7.3.2): the NMT slave state machine with its heartbeat
//! producer.

use heapless::Deque;

use crate::frame::Frame;
use crate::heartbeat::HeartbeatProducer;
use crate::nmt::{Command, NmtRepr, NmtState};
use crate::node::NodeId;
use crate::time::{Duration, Instant};
use crate::timer::push_evicting;

/// What the NMT slave reports to the application.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtSlaveEvent {
    /// The node changed NMT state (a command, or the end of initialisation).
    StateChanged { from: NmtState, to: NmtState },
    /// NMT reset node (0x81) arrived: reset the application objects (0x2000-0x9FFF) and then
    /// the communication objects to their power-on values, then call [`NmtSlave::boot`].
    ResetNode,
    /// NMT reset communication (0x82) arrived: reset the communication objects
    /// (0x1000-0x1FFF) to their power-on values, then call [`NmtSlave::boot`].
    ResetCommunication,
}

/// Why [`NmtSlave::boot`] did nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BootError {
    #[error("the node is {state}, not initialising; send reset node or reset communication first")]
    NotInitialising { state: NmtState },
}

/// The NMT state machine of one device.
///
/// It starts in [`NmtState::Initialising`]; [`boot`](Self::boot) sends the boot-up message and
/// enters pre-operational. NMT commands addressed to this node or to all nodes move it between
/// pre-operational, operational and stopped; reset commands bring it back to initialising and
/// are reported as events, after which the application resets its objects and calls `boot`
/// again. Commands are ignored while initialising, as are unknown command specifiers.
///
/// Method kinds:
/// - inputs: [`handle_frame`](Self::handle_frame), [`handle_timeout`](Self::handle_timeout);
/// - mutators: [`boot`](Self::boot), [`apply`](Self::apply) (a local command, as if received),
///   [`set_heartbeat_period`](Self::set_heartbeat_period);
/// - outputs, in this order: [`poll_transmit`](Self::poll_transmit) (boot-up, heartbeats),
///   [`poll_timeout`](Self::poll_timeout), [`poll_event`](Self::poll_event);
/// - getters: [`state`](Self::state), [`node`](Self::node).
#[derive(Debug, Clone)]
pub struct NmtSlave {
    node: NodeId,
    state: NmtState,
    heartbeat: HeartbeatProducer,
    events: Deque<NmtSlaveEvent, 4>,
}

impl NmtSlave {
    /// A node in initialising whose heartbeat producer time (0x1017) is `heartbeat_period`
    /// (zero: no heartbeat).
    pub const fn new(node: NodeId, heartbeat_period: Duration) -> Self {
        Self {
            node,
            state: NmtState::Initialising,
            heartbeat: HeartbeatProducer::new(node, heartbeat_period),
            events: Deque::new(),
        }
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    pub fn state(&self) -> NmtState {
        self.state
    }

    pub fn heartbeat_period(&self) -> Duration {
        self.heartbeat.period()
    }

    /// Initialisation is complete: send the boot-up message and enter pre-operational
    /// (CiA 301, 7.3.2.2.1, transition 2).
    pub fn boot(&mut self, now: Instant) -> Result<(), BootError> {
        if self.state != NmtState::Initialising {
            return Err(BootError::NotInitialising { state: self.state });
        }
        self.heartbeat.boot(now);
        self.enter(NmtState::PreOperational);
        Ok(())
    }

    /// A write of the producer heartbeat time 0x1017.
    pub fn set_heartbeat_period(&mut self, now: Instant, period: Duration) {
        self.heartbeat.set_period(now, period);
    }

    /// Feed a received frame; anything but an NMT command for this node or all is ignored.
    pub fn handle_frame(&mut self, _now: Instant, frame: &Frame) {
        let Ok(cmd) = NmtRepr::parse(frame) else {
            return;
        };
        if cmd.target.addresses(self.node) {
            self.apply(cmd.command);
        }
    }

    /// Apply `command` as if it had been received (an autonomous start-up, for instance).
    pub fn apply(&mut self, command: Command) {
        if self.state == NmtState::Initialising {
            return;
        }
        match command {
            Command::Start => self.enter(NmtState::Operational),
            Command::Stop => self.enter(NmtState::Stopped),
            Command::EnterPreOperational => self.enter(NmtState::PreOperational),
            Command::ResetNode => self.reset(NmtSlaveEvent::ResetNode),
            Command::ResetCommunication => self.reset(NmtSlaveEvent::ResetCommunication),
            Command::Unknown(_) => {}
        }
    }

    fn reset(&mut self, event: NmtSlaveEvent) {
        self.heartbeat.stop();
        self.enter(NmtState::Initialising);
        push_evicting(&mut self.events, event);
    }

    fn enter(&mut self, to: NmtState) {
        let from = self.state;
        if from == to {
            return;
        }
        self.state = to;
        if to != NmtState::Initialising {
            self.heartbeat.set_state(to);
        }
        push_evicting(&mut self.events, NmtSlaveEvent::StateChanged { from, to });
    }

    /// Sends the heartbeat when it is due.
    pub fn handle_timeout(&mut self, now: Instant) {
        self.heartbeat.handle_timeout(now);
    }

    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.heartbeat.poll_transmit()
    }

    pub fn poll_timeout(&self) -> Option<Instant> {
        self.heartbeat.poll_timeout()
    }

    pub fn poll_event(&mut self) -> Option<NmtSlaveEvent> {
        self.events.pop_front()
    }
}
