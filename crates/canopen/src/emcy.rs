//! The emergency service (CiA 301, 7.2.7): the producer with its inhibit time (0x1015), the
//! consumer, and the standard's texts for the error codes and classes (CiA 301, 7.2.7.1,
//! "emergency error codes"; CiA 402-2, annex "error codes" for the drive codes).

use core::fmt;

use heapless::Deque;

use crate::frame::{CanId, Frame};
use crate::node::NodeId;
use crate::time::{Duration, Instant};
use crate::timer::push_evicting;
use crate::wire::emcy::ParseError;

pub use crate::wire::emcy::{EmcyRepr, ErrorCode, ErrorRegister};

impl ErrorCode {
    /// The standard's text for this code; for a code without its own text, the text of its
    /// class ([`ErrorCode::class_description`]).
    pub const fn description(self) -> &'static str {
        match self {
            ErrorCode::NoError => "error reset or no error",
            ErrorCode::Generic => "generic error",
            ErrorCode::ContinuousOverCurrent => "continuous over-current",
            ErrorCode::DcLinkOverVoltage => "DC link over-voltage",
            ErrorCode::DriveTemperature => "excess temperature drive",
            ErrorCode::DeviceHardware => "device hardware",
            ErrorCode::InternalSoftware => "internal software",
            ErrorCode::Sensor => "sensor error",
            ErrorCode::CanOverrun => "CAN overrun (objects lost)",
            ErrorCode::CanErrorPassive => "CAN in error passive mode",
            ErrorCode::HeartbeatOrGuarding => "life guard error or heartbeat error",
            ErrorCode::RecoveredFromBusOff => "recovered from bus off",
            ErrorCode::CanIdCollision => "CAN-ID collision",
            ErrorCode::PdoLength => "PDO not processed due to length error",
            ErrorCode::PdoLengthExceeded => "PDO length exceeded",
            ErrorCode::DamMpdoNotProcessed => {
                "DAM MPDO not processed, destination object not available"
            }
            ErrorCode::UnexpectedSyncLength => "unexpected SYNC data length",
            ErrorCode::RpdoTimeout => "RPDO timeout",
            ErrorCode::FollowingError => "following error",
            ErrorCode::DeviceSpecific => "device specific (manufacturer)",
            ErrorCode::Unknown(_) => self.class_description(),
        }
    }

    /// The text of the code's class, from its high byte (CiA 301, 7.2.7.1: `00xx` reset,
    /// `10xx` generic, `2xxx` current, `3xxx` voltage, `4xxx` temperature, `50xx` hardware,
    /// `6xxx` software, `70xx` additional modules, `8xxx` monitoring, `90xx` external,
    /// `F0xx` additional functions, `FFxx` device specific).
    pub const fn class_description(self) -> &'static str {
        class_description(self.class_byte())
    }
}

/// The text of an error class byte (the high byte of an emergency error code): the
/// sub-class when the standard names one, else the class of the high nibble.
pub const fn class_description(class: u8) -> &'static str {
    match class {
        0x00 => "error reset or no error",
        0x10 => "generic error",
        0x21 => "current, device input side",
        0x22 => "current inside the device",
        0x23 => "current, device output side",
        0x31 => "mains voltage",
        0x32 => "voltage inside the device",
        0x33 => "output voltage",
        0x41 => "ambient temperature",
        0x42 => "device temperature",
        0x43 => "drive temperature",
        0x50 => "device hardware",
        0x61 => "internal software",
        0x62 => "user software",
        0x63 => "data set",
        0x70 => "additional modules",
        0x73 => "sensor",
        0x81 => "communication",
        0x82 => "protocol error",
        0x86 => "positioning controller",
        0x90 => "external error",
        0xF0 => "additional functions",
        0xFF => "device specific",
        _ => match class >> 4 {
            0x2 => "current",
            0x3 => "voltage",
            0x4 => "temperature",
            0x5 => "device hardware",
            0x6 => "device software",
            0x7 => "additional modules",
            0x8 => "monitoring",
            0x9 => "external error",
            0xF => "additional functions",
            _ => "unknown error class",
        },
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:04X} ({})", self.raw(), self.description())
    }
}

/// Why an EMCY could not be queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EmcyError {
    #[error("{pending} EMCY messages wait for the inhibit time; {code} was not queued")]
    QueueFull { code: ErrorCode, pending: usize },
}

/// Sends EMCY messages of one node, at most one per inhibit time (0x1015).
///
/// Messages signalled while the inhibit time runs wait in a queue of `N` and go out one per
/// inhibit time, oldest first.
///
/// Method kinds:
/// - inputs: [`handle_timeout`](Self::handle_timeout);
/// - mutators: [`signal`](Self::signal), [`reset`](Self::reset),
///   [`set_inhibit`](Self::set_inhibit), [`set_inhibit_100us`](Self::set_inhibit_100us);
/// - outputs, in this order: [`poll_transmit`](Self::poll_transmit),
///   [`poll_timeout`](Self::poll_timeout) (the producer has no events);
/// - getters: [`inhibit`](Self::inhibit), [`pending`](Self::pending).
#[derive(Debug, Clone)]
pub struct EmcyProducer<const N: usize> {
    node: NodeId,
    inhibit: Duration,
    last_sent: Option<Instant>,
    pending: Deque<EmcyRepr, N>,
    tx: Deque<Frame, 1>,
}

impl<const N: usize> EmcyProducer<N> {
    pub const fn new(node: NodeId, inhibit: Duration) -> Self {
        assert!(
            N > 0,
            "an EMCY producer needs room for at least one message"
        );
        Self {
            node,
            inhibit,
            last_sent: None,
            pending: Deque::new(),
            tx: Deque::new(),
        }
    }

    /// Signal an error: queue an EMCY with `code`, the current error register and five
    /// manufacturer-specific bytes.
    pub fn signal(
        &mut self,
        now: Instant,
        code: ErrorCode,
        register: ErrorRegister,
        manufacturer: [u8; 5],
    ) -> Result<(), EmcyError> {
        let repr = EmcyRepr {
            node: self.node,
            code,
            register,
            manufacturer,
        };
        self.pending
            .push_back(repr)
            .map_err(|_| EmcyError::QueueFull { code, pending: N })?;
        self.release(now);
        Ok(())
    }

    /// Signal that the errors are gone: EMCY 0x0000 with the remaining error register.
    pub fn reset(&mut self, now: Instant, register: ErrorRegister) -> Result<(), EmcyError> {
        self.signal(now, ErrorCode::NoError, register, [0; 5])
    }

    pub fn set_inhibit(&mut self, inhibit: Duration) {
        self.inhibit = inhibit;
    }

    /// A write of 0x1015 (multiples of 100 us).
    pub fn set_inhibit_100us(&mut self, value: u16) {
        self.inhibit = Duration::from_micros(u64::from(value) * 100);
    }

    pub fn inhibit(&self) -> Duration {
        self.inhibit
    }

    /// Messages waiting for the inhibit time.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    fn allowed_at(&self) -> Option<Instant> {
        if self.pending.is_empty() {
            return None;
        }
        Some(match self.last_sent {
            None => Instant::ZERO,
            Some(last) => last + self.inhibit,
        })
    }

    fn release(&mut self, now: Instant) {
        if !self.tx.is_empty() {
            return;
        }
        if let Some(at) = self.allowed_at()
            && at <= now
            && let Some(repr) = self.pending.pop_front()
        {
            let _ = self.tx.push_back(repr.emit());
            self.last_sent = Some(now);
        }
    }

    /// Release the next waiting message once the inhibit time has passed.
    pub fn handle_timeout(&mut self, now: Instant) {
        self.release(now);
    }

    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }

    /// When the next waiting message may go out (while the last one has not been polled,
    /// none: poll the transmit queue first).
    pub fn poll_timeout(&self) -> Option<Instant> {
        if self.tx.is_empty() {
            self.allowed_at()
        } else {
            None
        }
    }
}

/// What the EMCY consumer observed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmcyEvent {
    /// A node reported an error. `emcy.code.description()` gives the standard's text.
    Emergency { at: Instant, emcy: EmcyRepr },
    /// A node reported "error reset / no error" (code 0x0000).
    ErrorReset {
        at: Instant,
        node: NodeId,
        register: ErrorRegister,
    },
    /// A frame on an EMCY COB-ID that is no valid EMCY message.
    Malformed { id: CanId, error: ParseError },
}

/// Decodes the EMCY messages of every node (default COB-IDs 0x081 ..= 0x0FF) and remembers
/// each node's last active error.
///
/// Method kinds:
/// - inputs: [`handle_frame`](Self::handle_frame);
/// - outputs: [`poll_event`](Self::poll_event) (no transmit, no timers);
/// - getters: [`active`](Self::active).
#[derive(Debug, Clone)]
pub struct EmcyConsumer {
    active: [Option<(ErrorCode, ErrorRegister)>; 127],
    events: Deque<EmcyEvent, 16>,
}

impl Default for EmcyConsumer {
    fn default() -> Self {
        Self::new()
    }
}

impl EmcyConsumer {
    pub const fn new() -> Self {
        Self {
            active: [None; 127],
            events: Deque::new(),
        }
    }

    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        if crate::wire::emcy::node_of(frame.id()).is_none() {
            return;
        }
        let event = match EmcyRepr::parse(frame) {
            Err(error) => EmcyEvent::Malformed {
                id: frame.id(),
                error,
            },
            Ok(emcy) => {
                let slot = &mut self.active[usize::from(emcy.node.get() - 1)];
                if emcy.is_reset() {
                    *slot = None;
                    EmcyEvent::ErrorReset {
                        at: now,
                        node: emcy.node,
                        register: emcy.register,
                    }
                } else {
                    *slot = Some((emcy.code, emcy.register));
                    EmcyEvent::Emergency { at: now, emcy }
                }
            }
        };
        push_evicting(&mut self.events, event);
    }

    pub fn poll_event(&mut self) -> Option<EmcyEvent> {
        self.events.pop_front()
    }

    /// The last error `node` reported and has not reset.
    pub fn active(&self, node: NodeId) -> Option<(ErrorCode, ErrorRegister)> {
        self.active[usize::from(node.get() - 1)]
    }
}
