//! The NMT master (CiA 301, 7.2.8.2.1 module control; 7.2.8.3.2 boot-up and heartbeat):
//! sends NMT commands and tracks each node's NMT state from its heartbeats and boot-ups.

use heapless::{Deque, Vec};

use crate::frame::Frame;
use crate::nmt::{Command, NmtRepr, NmtState, Target};
use crate::node::NodeId;
use crate::time::Instant;
use crate::timer::push_evicting;
use crate::wire::heartbeat::HeartbeatRepr;

/// Frames the master can hold before the shell drains them.
const TX_CAPACITY: usize = 8;

/// What the NMT master observed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtMasterEvent {
    /// A boot-up message from a node that was not operational: first boot, the answer to a
    /// reset command, or a restart from pre-operational or stopped. The node is now
    /// pre-operational and needs its configuration.
    BootUp {
        node: NodeId,
        previous: Option<NmtState>,
    },
    /// A boot-up message from a node that was operational: it reset on its own (power cycle,
    /// watchdog, local reset). Its configuration and its CiA 402 state are gone.
    Rebooted { node: NodeId },
    /// A heartbeat reported a different state than the last one known.
    StateChanged {
        node: NodeId,
        from: Option<NmtState>,
        to: NmtState,
    },
    /// A heartbeat carried a state byte CiA 301 does not define.
    InvalidState { node: NodeId, raw: u8 },
}

/// Why a node could not be added.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NmtMasterError {
    #[error("the NMT master tracks at most {capacity} nodes")]
    Full { capacity: usize },
}

/// Why a command was not queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NmtCommandError {
    #[error("{pending} NMT frames are waiting to be sent; drain poll_transmit first")]
    QueueFull { pending: usize },
}

#[derive(Debug, Clone, Copy)]
struct Tracked {
    node: NodeId,
    state: Option<NmtState>,
    last_seen: Option<Instant>,
}

/// Sends NMT commands and tracks up to `N` nodes.
///
/// State tracking is from the nodes' own messages: a heartbeat sets the reported state, a
/// boot-up sets pre-operational. Sending reset node / reset communication marks the addressed
/// tracked nodes initialising, so their boot-up is reported as [`NmtMasterEvent::BootUp`] and
/// not as an unexpected [`NmtMasterEvent::Rebooted`]. Frames from untracked nodes are
/// ignored.
///
/// Method kinds:
/// - inputs: [`handle_frame`](Self::handle_frame);
/// - mutators: [`track`](Self::track), [`command`](Self::command) and its shorthands
///   [`start`](Self::start), [`stop`](Self::stop),
///   [`enter_pre_operational`](Self::enter_pre_operational), [`reset_node`](Self::reset_node),
///   [`reset_communication`](Self::reset_communication);
/// - outputs, in this order: [`poll_transmit`](Self::poll_transmit),
///   [`poll_event`](Self::poll_event) (the master has no timers; boot and heartbeat timeouts
///   are the [`HeartbeatConsumer`](crate::heartbeat::HeartbeatConsumer)'s);
/// - getters: [`state`](Self::state), [`last_seen`](Self::last_seen), [`nodes`](Self::nodes).
#[derive(Debug, Clone)]
pub struct NmtMaster<const N: usize> {
    nodes: Vec<Tracked, N>,
    tx: Deque<Frame, TX_CAPACITY>,
    events: Deque<NmtMasterEvent, N>,
}

impl<const N: usize> Default for NmtMaster<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> NmtMaster<N> {
    pub const fn new() -> Self {
        assert!(N > 0, "an NMT master needs room for at least one node");
        Self {
            nodes: Vec::new(),
            tx: Deque::new(),
            events: Deque::new(),
        }
    }

    /// Track `node` (state unknown until it speaks). Tracking a node twice is harmless.
    pub fn track(&mut self, node: NodeId) -> Result<(), NmtMasterError> {
        if self.nodes.iter().any(|t| t.node == node) {
            return Ok(());
        }
        self.nodes
            .push(Tracked {
                node,
                state: None,
                last_seen: None,
            })
            .map_err(|_| NmtMasterError::Full { capacity: N })
    }

    /// Queue an NMT command.
    pub fn command(&mut self, command: Command, target: Target) -> Result<(), NmtCommandError> {
        let frame = NmtRepr { command, target }.emit();
        self.tx
            .push_back(frame)
            .map_err(|_| NmtCommandError::QueueFull {
                pending: TX_CAPACITY,
            })?;
        if matches!(command, Command::ResetNode | Command::ResetCommunication) {
            for t in self.nodes.iter_mut().filter(|t| target.addresses(t.node)) {
                t.state = Some(NmtState::Initialising);
            }
        }
        Ok(())
    }

    pub fn start(&mut self, target: Target) -> Result<(), NmtCommandError> {
        self.command(Command::Start, target)
    }

    pub fn stop(&mut self, target: Target) -> Result<(), NmtCommandError> {
        self.command(Command::Stop, target)
    }

    pub fn enter_pre_operational(&mut self, target: Target) -> Result<(), NmtCommandError> {
        self.command(Command::EnterPreOperational, target)
    }

    pub fn reset_node(&mut self, target: Target) -> Result<(), NmtCommandError> {
        self.command(Command::ResetNode, target)
    }

    pub fn reset_communication(&mut self, target: Target) -> Result<(), NmtCommandError> {
        self.command(Command::ResetCommunication, target)
    }

    /// Feed a received frame; only heartbeats and boot-ups of tracked nodes matter.
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        let Ok(hb) = HeartbeatRepr::parse(frame) else {
            return;
        };
        let Some(t) = self.nodes.iter_mut().find(|t| t.node == hb.node) else {
            return;
        };
        t.last_seen = Some(now);
        let previous = t.state;
        let event = if hb.is_boot_up() {
            t.state = Some(NmtState::PreOperational);
            if previous == Some(NmtState::Operational) {
                NmtMasterEvent::Rebooted { node: hb.node }
            } else {
                NmtMasterEvent::BootUp {
                    node: hb.node,
                    previous,
                }
            }
        } else {
            match NmtState::from_heartbeat(hb.state) {
                None => NmtMasterEvent::InvalidState {
                    node: hb.node,
                    raw: hb.state.raw(),
                },
                Some(to) if previous == Some(to) => return,
                Some(to) => {
                    t.state = Some(to);
                    NmtMasterEvent::StateChanged {
                        node: hb.node,
                        from: previous,
                        to,
                    }
                }
            }
        };
        push_evicting(&mut self.events, event);
    }

    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }

    pub fn poll_event(&mut self) -> Option<NmtMasterEvent> {
        self.events.pop_front()
    }

    /// The last known state of `node`; `None` if untracked or never heard.
    pub fn state(&self, node: NodeId) -> Option<NmtState> {
        self.nodes
            .iter()
            .find(|t| t.node == node)
            .and_then(|t| t.state)
    }

    /// When `node` last sent a heartbeat or boot-up.
    pub fn last_seen(&self, node: NodeId) -> Option<Instant> {
        self.nodes
            .iter()
            .find(|t| t.node == node)
            .and_then(|t| t.last_seen)
    }

    /// The tracked nodes with their last known states.
    pub fn nodes(&self) -> impl Iterator<Item = (NodeId, Option<NmtState>)> + '_ {
        self.nodes.iter().map(|t| (t.node, t.state))
    }
}
