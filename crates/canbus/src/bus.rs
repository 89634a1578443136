//! The one trait every bus shell implements, and its vocabulary.

use core::fmt;
use std::io;

use canopen::{Duration, Frame, Instant};

use crate::event::BusEvent;

/// A frame taken off the bus, stamped on the bus's clock (see [`Bus::now`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Received {
    /// When the frame arrived: the kernel's receive stamp mapped into the monotonic epoch
    /// (SocketCAN), the sending instant (in-memory bus), or the log's stamp (replay).
    pub at: Instant,
    pub frame: Frame,
}

/// Sending and receiving timestamped classical CAN frames, blocking or not.
///
/// One trait for the gateway's real-time thread (SocketCAN), a lockstep simulation (in-memory
/// bus on a [`VirtualClock`](crate::VirtualClock)), a paced simulation in threads (in-memory bus
/// on a [`MonotonicClock`](crate::MonotonicClock)), replay and the wrappers (fault injection,
/// recording) that stack on any of them.
///
/// # Method kinds
///
/// - **I/O**: [`send`](Self::send), [`recv`](Self::recv), [`try_recv`](Self::try_recv).
/// - **outputs**: [`poll_event`](Self::poll_event): bus-state events (error passive, bus-off,
///   restarted, link down/up), drained after every `recv`.
/// - **getters**: [`now`](Self::now), [`stats`](Self::stats).
/// - **several buses** ([`BusSet`](crate::BusSet)): [`tx_bus`](Self::tx_bus),
///   [`rx_bus`](Self::rx_bus), [`send_on`](Self::send_on); a single bus answers `None` and
///   sends everything on itself.
///
/// # Time
///
/// Every bus has one clock, read by [`now`](Self::now); every [`Received::at`] and
/// [`BusEvent::at`] is on it. The clock is the bus's business: the SocketCAN shell uses the
/// [`MonotonicClock`](crate::MonotonicClock) it was opened with (`CLOCK_MONOTONIC` from a shared
/// epoch), the in-memory bus its lockstep [`VirtualClock`](crate::VirtualClock) or monotonic
/// clock, replay the log's stamps.
///
/// # Blocking
///
/// `recv(Some(d))` waits at most `d` for a frame, `recv(None)` without limit, `try_recv` not at
/// all. `Ok(None)` means no frame: the wait is over, **or** an event was queued (drain
/// [`poll_event`](Self::poll_event)), or — on virtual-time buses, where nobody else can make
/// time pass while the caller waits — nothing can arrive before the caller moves the clock.
/// Callers loop to their own deadline. No implementation allocates on this path once set up.
pub trait Bus {
    /// Queues one frame for transmission.
    ///
    /// Errors: [`BusError::TxQueueFull`] after the configured backpressure retries,
    /// [`BusError::NetDown`] / [`BusError::NoDevice`] when the interface is gone (the
    /// SocketCAN shell then reopens it by its policy), [`BusError::BusOff`] from a simulated
    /// bus-off.
    fn send(&mut self, frame: &Frame) -> Result<(), BusError>;

    /// Waits up to `timeout` (`None`: without limit) for the next frame that passes this bus's
    /// filters. See the [trait docs](Self#blocking) for what `Ok(None)` means.
    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError>;

    /// The next frame if one is already there; never waits.
    fn try_recv(&mut self) -> Result<Option<Received>, BusError> {
        self.recv(Some(Duration::ZERO))
    }

    /// The next queued bus-state event, oldest first.
    fn poll_event(&mut self) -> Option<BusEvent>;

    /// The bus's clock.
    fn now(&self) -> Instant;

    /// Counters since the bus was created.
    fn stats(&self) -> BusStats;

    /// On a set of buses: the member bus (its index) [`send`](Self::send) puts `frame` on;
    /// `None` when it goes on every member (a broadcast), and always on a single bus.
    fn tx_bus(&self, _frame: &Frame) -> Option<u8> {
        None
    }

    /// On a set of buses: the member bus the frame the last [`recv`](Self::recv) returned came
    /// on; `None` on a single bus.
    fn rx_bus(&self) -> Option<u8> {
        None
    }

    /// Sends `frame` on member bus `bus` of a set (`None`: where [`send`](Self::send) routes
    /// it). A single bus sends it on itself, whatever `bus` says.
    fn send_on(&mut self, _bus: Option<u8>, frame: &Frame) -> Result<(), BusError> {
        self.send(frame)
    }

    /// The interface this bus is (what a fault or an event names): the SocketCAN interface,
    /// or [`IfaceName::MEMORY`] for the in-memory and other buses without one.
    fn iface(&self) -> IfaceName {
        IfaceName::MEMORY
    }

    /// On a set of buses: the member bus the event the last [`poll_event`](Self::poll_event)
    /// returned is of; `None` on a single bus, and for an event of the whole set.
    fn event_bus(&self) -> Option<u8> {
        None
    }

    /// The interface of member bus `bus` of a set; a single bus answers its own
    /// [`iface`](Self::iface) whatever `bus` says.
    fn member_iface(&self, _bus: u8) -> IfaceName {
        self.iface()
    }

    /// On a set of buses: the member bus whose interface is `iface` (a link error names its
    /// interface); `None` on a single bus.
    fn member_of_iface(&self, _iface: IfaceName) -> Option<u8> {
        None
    }
}

impl<B: Bus + ?Sized> Bus for &mut B {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        (**self).recv(timeout)
    }
    fn try_recv(&mut self) -> Result<Option<Received>, BusError> {
        (**self).try_recv()
    }
    fn poll_event(&mut self) -> Option<BusEvent> {
        (**self).poll_event()
    }
    fn now(&self) -> Instant {
        (**self).now()
    }
    fn stats(&self) -> BusStats {
        (**self).stats()
    }
    fn tx_bus(&self, frame: &Frame) -> Option<u8> {
        (**self).tx_bus(frame)
    }
    fn rx_bus(&self) -> Option<u8> {
        (**self).rx_bus()
    }
    fn send_on(&mut self, bus: Option<u8>, frame: &Frame) -> Result<(), BusError> {
        (**self).send_on(bus, frame)
    }
    fn iface(&self) -> IfaceName {
        (**self).iface()
    }
    fn event_bus(&self) -> Option<u8> {
        (**self).event_bus()
    }
    fn member_iface(&self, bus: u8) -> IfaceName {
        (**self).member_iface(bus)
    }
    fn member_of_iface(&self, iface: IfaceName) -> Option<u8> {
        (**self).member_of_iface(iface)
    }
}

impl<B: Bus + ?Sized> Bus for Box<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        (**self).recv(timeout)
    }
    fn try_recv(&mut self) -> Result<Option<Received>, BusError> {
        (**self).try_recv()
    }
    fn poll_event(&mut self) -> Option<BusEvent> {
        (**self).poll_event()
    }
    fn now(&self) -> Instant {
        (**self).now()
    }
    fn stats(&self) -> BusStats {
        (**self).stats()
    }
    fn tx_bus(&self, frame: &Frame) -> Option<u8> {
        (**self).tx_bus(frame)
    }
    fn rx_bus(&self) -> Option<u8> {
        (**self).rx_bus()
    }
    fn send_on(&mut self, bus: Option<u8>, frame: &Frame) -> Result<(), BusError> {
        (**self).send_on(bus, frame)
    }
    fn iface(&self) -> IfaceName {
        (**self).iface()
    }
    fn event_bus(&self) -> Option<u8> {
        (**self).event_bus()
    }
    fn member_iface(&self, bus: u8) -> IfaceName {
        (**self).member_iface(bus)
    }
    fn member_of_iface(&self, iface: IfaceName) -> Option<u8> {
        (**self).member_of_iface(iface)
    }
}

/// Counters every bus keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct BusStats {
    /// Frames accepted for transmission.
    pub tx: u64,
    /// Frames handed to the caller by `recv`.
    pub rx: u64,
    /// Transmit attempts repeated because the kernel's TX queue was full (`ENOBUFS`/`EAGAIN`).
    pub enobufs_retries: u64,
    /// Frames (or events) this shell discarded: TX frames abandoned after the backpressure
    /// retries, received frames that were not classical CAN or slipped past the filters, a full
    /// in-memory receive queue, a full event queue (oldest event dropped).
    pub drops: u64,
    /// Successful reopens of the underlying socket.
    pub reopens: u64,
    /// Error frames received (each also queued as an event).
    pub error_frames: u64,
}

/// A network interface name (at most 15 bytes, as `IFNAMSIZ` allows), stored inline so that
/// errors naming it never allocate.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct IfaceName {
    len: u8,
    buf: [u8; 15],
}

impl IfaceName {
    /// The name of buses without an interface (in-memory, replay): `memory`.
    pub const MEMORY: IfaceName = IfaceName::from_static("memory");

    /// `name` as a constant; panics (at compile time in a `const`) if it is empty or longer
    /// than 15 bytes.
    pub const fn from_static(name: &'static str) -> Self {
        let bytes = name.as_bytes();
        assert!(!bytes.is_empty() && bytes.len() <= 15, "1..=15 bytes");
        let mut buf = [0u8; 15];
        let mut i = 0;
        while i < bytes.len() {
            buf[i] = bytes[i];
            i += 1;
        }
        Self {
            len: bytes.len() as u8,
            buf,
        }
    }

    /// `None` if `name` is empty or longer than 15 bytes.
    pub fn new(name: &str) -> Option<Self> {
        let bytes = name.as_bytes();
        if bytes.is_empty() || bytes.len() > 15 {
            return None;
        }
        let mut buf = [0u8; 15];
        buf[..bytes.len()].copy_from_slice(bytes);
        Some(Self {
            len: bytes.len() as u8,
            buf,
        })
    }

    pub fn as_str(&self) -> &str {
        // Built from a &str and cut at its length: always valid UTF-8.
        core::str::from_utf8(&self.buf[..self.len as usize]).unwrap_or("?")
    }
}

impl fmt::Debug for IfaceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)
    }
}

impl fmt::Display for IfaceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a bus operation failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BusError {
    /// `ENETDOWN`: the interface exists but is down (`ip link set IFACE up` fixes it).
    #[error("CAN interface {iface} is down (ENETDOWN); it is reopened once it is up again")]
    NetDown { iface: IfaceName },
    /// `ENODEV`: the interface does not exist (removed, or never created).
    #[error("CAN interface {iface} does not exist (ENODEV); it is reopened once it reappears")]
    NoDevice { iface: IfaceName },
    /// The reopen policy's attempt limit was reached; only an explicit `reopen()` tries again.
    #[error("gave up reopening CAN interface {iface} after {attempts} attempts; call reopen()")]
    ReopenGaveUp { iface: IfaceName, attempts: u32 },
    /// The kernel's TX queue stayed full (`ENOBUFS`, or `EAGAIN` when the socket's send
    /// buffer is full) through all retries; the frame was not sent. Raise the interface's
    /// `txqueuelen` (`ip link set IFACE txqueuelen 100`), send less, or raise the retry budget.
    #[error(
        "CAN TX queue full ({}) after {retries} retries; frame not sent",
        errno_name(*errno)
    )]
    TxQueueFull { retries: u32, errno: i32 },
    /// The (simulated) controller is bus-off: nothing can be sent.
    #[error("CAN controller is bus-off; nothing can be sent until it restarts")]
    BusOff,
    /// The frame's identifier is out of range for its format (a `CanId::Standard` above
    /// 0x7FF or a `CanId::Extended` above 0x1FFF_FFFF built directly from the enum variant).
    #[error("frame {frame:?} has an identifier out of range for its format")]
    InvalidId { frame: Frame },
    /// Replay with expected transmissions: the frame sent is not the one the log expects next.
    #[error("replay: log line {line} expects {expected:?} but {sent:?} was sent")]
    ReplayMismatch {
        line: usize,
        expected: Frame,
        sent: Frame,
    },
    /// Replay with expected transmissions: a frame was sent after the log's last expected one.
    #[error("replay: {sent:?} sent but the log expects no further transmissions")]
    ReplayUnexpected { sent: Frame },
    /// Any other operating-system error.
    #[error("{op}: {source}")]
    Io {
        op: &'static str,
        #[source]
        source: io::Error,
    },
}

/// The symbolic name of the two backpressure errnos (others by number): no allocation.
fn errno_name(errno: i32) -> ErrnoName {
    ErrnoName(errno)
}

/// Displays `ENOBUFS`, `EAGAIN`, or `errno N`.
#[derive(Debug, Clone, Copy)]
struct ErrnoName(i32);

impl fmt::Display for ErrnoName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            libc::ENOBUFS => f.write_str("ENOBUFS"),
            libc::EAGAIN => f.write_str("EAGAIN"),
            libc::ENETDOWN => f.write_str("ENETDOWN"),
            libc::ENODEV => f.write_str("ENODEV"),
            n => write!(f, "errno {n}"),
        }
    }
}

impl BusError {
    /// The operating-system error number behind this error, when there is one: `ENOBUFS` or
    /// `EAGAIN` for [`TxQueueFull`](Self::TxQueueFull), `ENETDOWN`, `ENODEV`, the source's
    /// for [`Io`](Self::Io). `None` for a simulated bus-off, replay and id errors.
    pub fn errno(&self) -> Option<i32> {
        match self {
            Self::TxQueueFull { errno, .. } => Some(*errno),
            Self::NetDown { .. } => Some(libc::ENETDOWN),
            Self::NoDevice { .. } | Self::ReopenGaveUp { .. } => Some(libc::ENODEV),
            Self::Io { source, .. } => source.raw_os_error(),
            _ => None,
        }
    }

    /// The interface a link error names (`NetDown`, `NoDevice`, `ReopenGaveUp`).
    pub fn iface(&self) -> Option<IfaceName> {
        match self {
            Self::NetDown { iface }
            | Self::NoDevice { iface }
            | Self::ReopenGaveUp { iface, .. } => Some(*iface),
            _ => None,
        }
    }

    /// True for errors after which the bus itself is unusable until reopened (`NetDown`,
    /// `NoDevice`, `ReopenGaveUp`).
    pub fn is_link_error(&self) -> bool {
        matches!(
            self,
            Self::NetDown { .. } | Self::NoDevice { .. } | Self::ReopenGaveUp { .. }
        )
    }
}
