//! Linux SocketCAN shells (through the `socketcan` crate): [`SocketCanBus`] for the blocking
//! real-time thread, [`TokioCanBus`] for the tokio side.
//!
//! # What opening does
//!
//! 1. `socket(AF_CAN, SOCK_RAW, CAN_RAW)` bound to the interface by name.
//! 2. `CAN_RAW_FILTER` = the caller's [`Filter`] list, so frames the protocol code does not
//!    want never leave the kernel (an empty list receives no data frames at all). Frames are
//!    checked against the same list again on receipt, to cover the moment between `bind` and
//!    `setsockopt` when the kernel still used its accept-all default.
//! 3. `CAN_RAW_ERR_FILTER` = the error mask (default [`DEFAULT_ERROR_MASK`]), so error frames
//!    arrive and become [`BusEvent`]s.
//! 4. `CAN_RAW_LOOPBACK` on (other sockets on this host, candump included, see our frames) and
//!    `CAN_RAW_RECV_OWN_MSGS` off (we do not read back our own), unless configured otherwise.
//! 5. `SO_TIMESTAMPNS` on: every frame carries the kernel's software receive stamp, which is
//!    `CLOCK_REALTIME` and is mapped into the bus's [`MonotonicClock`] by
//!    [`MonotonicClock::from_system_time`] (see [`crate::clock`]); stamps are clamped to be
//!    non-decreasing per socket.
//! 6. The interface's `IFF_UP` flag is read from `/sys/class/net/IFACE/flags`: the kernel lets a
//!    socket bind to a down interface and only reports `ENETDOWN` at first use, so without the
//!    check a reopen would "succeed" while the interface is still down.
//!
//! # Errors and reopening
//!
//! - `ENOBUFS` (and `EAGAIN`) on write is backpressure: the TX queue (`txqueuelen`) is full.
//!   The frame is retried [`TxRetry::retries`] times after [`TxRetry::pause`] each, every retry
//!   counted in [`BusStats::enobufs_retries`]; then [`BusError::TxQueueFull`] with the errno.
//!   The real-time thread opens its bus with [`TxRetry::NONE`]: it never sleeps on a full
//!   queue, the frame is not sent and the caller logs it so (docs/realtime.md, "The TX path").
//! - `ENETDOWN` (interface down) and `ENODEV` (interface removed) are returned as
//!   [`BusError::NetDown`] / [`BusError::NoDevice`]; the socket is closed, a
//!   [`BusEventKind::LinkDown`] event is queued, and later calls reopen it by name with
//!   exponential backoff ([`ReopenPolicy`]). Until then `send` fails at once with the same
//!   error and `recv` waits (up to its timeout, or until the next attempt) before failing with
//!   it, so a caller looping on `recv` does not spin. A successful reopen queues
//!   [`BusEventKind::LinkUp`]. Past [`ReopenPolicy::max_attempts`] the error becomes
//!   [`BusError::ReopenGaveUp`] and only an explicit `reopen()` tries again.
//!
//! These shells log nothing: what happens on the bus is queued as a [`BusEvent`] (and counted
//! in [`BusStats`]) for the caller, so the real-time thread's `recv` and `send` never format,
//! lock or write a diagnostic; the run logs the events off that thread.
//!
//! The file descriptor changes on every reopen ([`BusStats::reopens`] counts them); an RT loop
//! that polls the fd itself must fetch it again.

mod blocking;
mod tokio;

use std::io;
use std::time::SystemTime;

use canopen::{CanId, Duration, Frame, Instant};
use socketcan::{EmbeddedFrame, ExtendedId, Frame as _, Id, SocketOptions, StandardId};

pub use blocking::SocketCanBus;
pub use tokio::TokioCanBus;

use crate::bus::{BusError, BusStats, IfaceName, Received};
use crate::clock::MonotonicClock;
use crate::event::{BusEvent, BusEventKind, BusState, DEFAULT_ERROR_MASK, ErrorFrame};
use crate::filter::{EFF_FLAG, EFF_MASK, Filter, SFF_MASK, matches_any};

/// How to open a SocketCAN bus. Build with [`SocketCanConfig::new`] and the `with_*` methods.
#[derive(Debug, Clone)]
pub struct SocketCanConfig {
    /// Interface name, e.g. `can0`, `vcan0`.
    pub iface: String,
    /// Kernel acceptance filters; empty = receive no data frames. Default: [`Filter::ALL`].
    pub filters: Vec<Filter>,
    /// `CAN_RAW_ERR_FILTER` mask of `CAN_ERR_*` classes; default [`DEFAULT_ERROR_MASK`].
    pub error_mask: u32,
    /// `CAN_RAW_LOOPBACK`: other sockets on this host see our frames. Default on.
    pub loopback: bool,
    /// `CAN_RAW_RECV_OWN_MSGS`: this socket receives its own frames. Default off.
    pub recv_own: bool,
    /// Backpressure handling on write.
    pub tx_retry: TxRetry,
    /// Reopen policy after `ENETDOWN` / `ENODEV`.
    pub reopen: ReopenPolicy,
    /// The clock for stamps and backoff; share the RT thread's.
    pub clock: MonotonicClock,
    /// Capacity of the event queue (oldest events are dropped beyond it). Default 64.
    pub event_capacity: usize,
}

impl SocketCanConfig {
    /// Defaults for `iface` (see the field docs), with a fresh [`MonotonicClock`].
    pub fn new(iface: &str) -> Self {
        Self {
            iface: iface.to_owned(),
            filters: vec![Filter::ALL],
            error_mask: DEFAULT_ERROR_MASK,
            loopback: true,
            recv_own: false,
            tx_retry: TxRetry::default(),
            reopen: ReopenPolicy::default(),
            clock: MonotonicClock::new(),
            event_capacity: 64,
        }
    }
    pub fn with_filters(mut self, filters: impl Into<Vec<Filter>>) -> Self {
        self.filters = filters.into();
        self
    }
    pub fn with_error_mask(mut self, mask: u32) -> Self {
        self.error_mask = mask;
        self
    }
    pub fn with_loopback(mut self, on: bool) -> Self {
        self.loopback = on;
        self
    }
    pub fn with_recv_own(mut self, on: bool) -> Self {
        self.recv_own = on;
        self
    }
    pub fn with_tx_retry(mut self, retry: TxRetry) -> Self {
        self.tx_retry = retry;
        self
    }
    pub fn with_reopen(mut self, policy: ReopenPolicy) -> Self {
        self.reopen = policy;
        self
    }
    pub fn with_clock(mut self, clock: MonotonicClock) -> Self {
        self.clock = clock;
        self
    }
}

/// What to do when the kernel's TX queue is full (`ENOBUFS`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TxRetry {
    /// Retries after the first attempt (0: fail at once). Default 5.
    pub retries: u32,
    /// Sleep before each retry. Default 200 us (about one 8-byte frame at 1 Mbit/s, so one
    /// queue slot frees per pause). The worst case a `send` blocks is `retries * pause`.
    pub pause: Duration,
}

impl TxRetry {
    /// No retry: a full queue fails the send at once with [`BusError::TxQueueFull`]
    /// (`retries: 0`), never sleeping. The real-time thread's policy: a frame the kernel
    /// cannot take this cycle is reported as not sent, not waited for.
    pub const NONE: TxRetry = TxRetry {
        retries: 0,
        pause: Duration::ZERO,
    };
}

impl Default for TxRetry {
    fn default() -> Self {
        Self {
            retries: 5,
            pause: Duration::from_micros(200),
        }
    }
}

/// When to reopen a socket after `ENETDOWN` / `ENODEV`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReopenPolicy {
    /// Reopen from `send`/`recv` when an attempt is due. Off: only `reopen()` does. Default on.
    pub auto: bool,
    /// Delay before the first attempt. Default 10 ms.
    pub initial_backoff: Duration,
    /// The delay doubles after each failed attempt up to this. Default 1 s.
    pub max_backoff: Duration,
    /// Failed attempts before giving up ([`BusError::ReopenGaveUp`]); `None`: never. Default
    /// `None`.
    pub max_attempts: Option<u32>,
}

impl Default for ReopenPolicy {
    fn default() -> Self {
        Self {
            auto: true,
            initial_backoff: Duration::from_millis(10),
            max_backoff: Duration::from_secs(1),
            max_attempts: None,
        }
    }
}

/// What the kernel can hold of this socket's transmissions: read at start-up and compared
/// with the frames a cycle sends ([`TxCapacity::check`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TxCapacity {
    pub iface: IfaceName,
    /// The interface's `txqueuelen` (`None`: sysfs does not say). 0 on vcan, which has no
    /// queue and never reports `ENOBUFS`.
    pub txqueuelen: Option<u32>,
    /// The socket's `SO_SNDBUF` (bytes, as the kernel reports it: twice the set value).
    pub sndbuf: Option<usize>,
}

/// Bytes of send buffer a queued CAN frame takes (the skb's true size, rounded up; the kernel
/// charges the socket for each frame until the driver has sent it).
pub const SNDBUF_PER_FRAME: usize = 1024;

impl TxCapacity {
    fn of(iface: IfaceName, fd: Option<std::os::fd::BorrowedFd<'_>>) -> Self {
        let txqueuelen =
            std::fs::read_to_string(format!("/sys/class/net/{}/tx_queue_len", iface.as_str()))
                .ok()
                .and_then(|t| t.trim().parse().ok());
        let sndbuf = fd.and_then(|fd| {
            nix::sys::socket::getsockopt(&fd, nix::sys::socket::sockopt::SndBuf).ok()
        });
        Self {
            iface,
            txqueuelen,
            sndbuf,
        }
    }

    /// Warnings when a burst of `burst` frames (the most the gateway hands the socket at once:
    /// one cycle's SYNC, RPDOs and heartbeat, or the start-up's NMT and SDO requests) does not
    /// fit twice in the TX queue or the send buffer; each names the interface and the fix.
    pub fn check(&self, burst: u32) -> Vec<String> {
        let mut out = Vec::new();
        let iface = self.iface;
        if let Some(q) = self.txqueuelen
            && q > 0
            && q < 2 * burst
        {
            out.push(format!(
                "CAN interface {iface}: txqueuelen {q} is less than twice the {burst} frames the \
                 gateway sends at once: frames will be refused (ENOBUFS) and logged as not sent; \
                 raise it: `ip link set {iface} txqueuelen 100`"
            ));
        }
        if let Some(b) = self.sndbuf
            && b < 2 * burst as usize * SNDBUF_PER_FRAME
        {
            out.push(format!(
                "CAN interface {iface}: the socket's send buffer (SO_SNDBUF {b} bytes) holds fewer \
                 than twice the {burst} frames the gateway sends at once: raise \
                 net.core.wmem_default (`sysctl -w net.core.wmem_default=212992`)"
            ));
        }
        out
    }
}

/// Why the link is down.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DownReason {
    NetDown,
    NoDevice,
}

#[derive(Debug, Clone, Copy)]
struct Down {
    reason: DownReason,
    /// Failed reopen attempts so far.
    attempts: u32,
    next_attempt: Instant,
    backoff: Duration,
    gave_up: bool,
}

/// How an `io::Error` from the socket is handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ErrClass {
    /// `ENOBUFS`: kernel TX queue full.
    QueueFull,
    /// `EAGAIN`: nothing to read / socket buffer full.
    WouldBlock,
    Interrupted,
    Link(DownReason),
    Other,
}

fn classify(e: &io::Error) -> ErrClass {
    match e.raw_os_error() {
        Some(libc::ENOBUFS) => ErrClass::QueueFull,
        Some(libc::ENETDOWN) => ErrClass::Link(DownReason::NetDown),
        Some(libc::ENODEV) | Some(libc::ENXIO) => ErrClass::Link(DownReason::NoDevice),
        Some(libc::EINTR) => ErrClass::Interrupted,
        _ if e.kind() == io::ErrorKind::WouldBlock => ErrClass::WouldBlock,
        _ if e.kind() == io::ErrorKind::Interrupted => ErrClass::Interrupted,
        _ => ErrClass::Other,
    }
}

/// A frame read from the socket, converted.
#[derive(Debug, Clone, Copy)]
enum Rx {
    Frame(Frame),
    Error(ErrorFrame),
}

fn to_socketcan(frame: &Frame) -> Result<socketcan::CanFrame, BusError> {
    let id: Id = match frame.id() {
        CanId::Standard(raw) => StandardId::new(raw).map(Id::Standard),
        CanId::Extended(raw) => ExtendedId::new(raw).map(Id::Extended),
    }
    .ok_or(BusError::InvalidId { frame: *frame })?;
    let cf = if frame.is_remote() {
        socketcan::CanFrame::new_remote(id, frame.dlc() as usize)
    } else {
        socketcan::CanFrame::new(id, frame.data())
    };
    cf.ok_or(BusError::InvalidId { frame: *frame })
}

fn from_socketcan(cf: &socketcan::CanFrame) -> Rx {
    let word = cf.id_word();
    let id = if word & EFF_FLAG != 0 {
        CanId::Extended(word & EFF_MASK)
    } else {
        CanId::Standard((word & SFF_MASK) as u16)
    };
    match cf {
        socketcan::CanFrame::Data(d) => {
            // A classical frame carries at most 8 bytes: Frame::new cannot fail here.
            let data = d.data();
            let n = data.len().min(8);
            Rx::Frame(Frame::new(id, &data[..n]).unwrap_or(Frame::from_array(id, [])))
        }
        socketcan::CanFrame::Remote(r) => Rx::Frame(Frame::remote(id, r.dlc() as u8)),
        socketcan::CanFrame::Error(e) => {
            let mut data = [0u8; 8];
            let src = e.data();
            let n = src.len().min(8);
            data[..n].copy_from_slice(&src[..n]);
            Rx::Error(ErrorFrame::new(e.error_bits(), data))
        }
    }
}

/// Sets every option of the [module docs](self) on a freshly opened socket.
fn configure<S: SocketOptions>(sock: &S, cfg: &SocketCanConfig) -> io::Result<()> {
    if cfg.filters.is_empty() {
        sock.set_filter_drop_all()?;
    } else {
        let filters: Vec<socketcan::CanFilter> = cfg
            .filters
            .iter()
            .map(|f| socketcan::CanFilter::new(f.raw_id(), f.raw_mask()))
            .collect();
        sock.set_filters(&filters)?;
    }
    sock.set_error_filter(cfg.error_mask)?;
    sock.set_loopback(cfg.loopback)?;
    sock.set_recv_own_msgs(cfg.recv_own)?;
    sock.set_recv_timestamp(true)?;
    Ok(())
}

/// `IFF_UP` from sysfs; `None` when sysfs does not say (then the socket will tell).
fn iface_is_up(iface: &str) -> Option<bool> {
    let text = std::fs::read_to_string(format!("/sys/class/net/{iface}/flags")).ok()?;
    let flags = u32::from_str_radix(text.trim().trim_start_matches("0x"), 16).ok()?;
    Some(flags & libc::IFF_UP as u32 != 0)
}

/// Maps a failure to open or configure into the bus's error type.
fn open_error(iface: IfaceName, op: &'static str, e: io::Error) -> BusError {
    match classify(&e) {
        ErrClass::Link(DownReason::NetDown) => BusError::NetDown { iface },
        ErrClass::Link(DownReason::NoDevice) => BusError::NoDevice { iface },
        _ => BusError::Io { op, source: e },
    }
}

/// Checks the freshly opened socket's interface is up.
fn check_up(iface: IfaceName) -> Result<(), BusError> {
    match iface_is_up(iface.as_str()) {
        Some(false) => Err(BusError::NetDown { iface }),
        _ => Ok(()),
    }
}

/// Everything the two SocketCAN shells share apart from the socket itself: link state and
/// backoff, event queue, stamps, stats.
#[derive(Debug)]
struct Core {
    cfg: SocketCanConfig,
    iface: IfaceName,
    down: Option<Down>,
    events: std::collections::VecDeque<BusEvent>,
    stats: BusStats,
    last_at: Instant,
    state: BusState,
    /// `LinkDown` events queued so far.
    link_downs: u64,
}

/// Opens the socket of a shell now; `open` makes its kind of socket (blocking or tokio).
fn open_now<S>(
    cfg: SocketCanConfig,
    open: impl Fn(&Core) -> Result<S, BusError>,
) -> Result<(Option<S>, Core), BusError> {
    let mut core = Core::new(cfg)?;
    let sock = open(&core)?;
    core.last_at = core.now();
    Ok((Some(sock), core))
}

/// Like [`open_now`], but a missing or down interface starts the shell disconnected (it
/// connects by its reopen policy); other failures are still errors.
fn open_lazily<S>(
    cfg: SocketCanConfig,
    open: impl Fn(&Core) -> Result<S, BusError>,
) -> Result<(Option<S>, Core), BusError> {
    let mut core = Core::new(cfg)?;
    match open(&core) {
        Ok(sock) => Ok((Some(sock), core)),
        Err(e) if e.is_link_error() => {
            core.start_down(&e);
            Ok((None, core))
        }
        Err(e) => Err(e),
    }
}

/// Closes `sock` and opens it again now, whatever the backoff says (a given-up policy is
/// reset); on failure the shell stays down and automatic attempts resume.
fn reopen_now<S>(
    sock: &mut Option<S>,
    core: &mut Core,
    open: impl Fn(&Core) -> Result<S, BusError>,
) -> Result<(), BusError> {
    *sock = None;
    match open(core) {
        Ok(s) => {
            *sock = Some(s);
            core.reopened();
            Ok(())
        }
        Err(e) => {
            if let Some(d) = core.down.as_mut() {
                d.gave_up = false;
                d.attempts = 0;
            }
            Err(core.reopen_failed(e))
        }
    }
}

impl Core {
    fn new(cfg: SocketCanConfig) -> Result<Self, BusError> {
        let iface = IfaceName::new(&cfg.iface).ok_or_else(|| BusError::Io {
            op: "interface name",
            source: io::Error::new(io::ErrorKind::InvalidInput, "empty or longer than 15 bytes"),
        })?;
        let capacity = cfg.event_capacity.max(1);
        Ok(Self {
            cfg,
            iface,
            down: None,
            events: std::collections::VecDeque::with_capacity(capacity),
            stats: BusStats::default(),
            last_at: Instant::ZERO,
            state: BusState::ErrorActive,
            link_downs: 0,
        })
    }

    fn now(&self) -> Instant {
        self.cfg.clock.now()
    }

    /// The receive stamp: kernel stamp mapped to the monotonic epoch, else now; non-decreasing.
    fn stamp(&mut self, kernel: Option<SystemTime>) -> Instant {
        let at = match kernel {
            Some(t) => self.cfg.clock.from_system_time(t),
            None => self.now(),
        };
        let at = at.max(self.last_at);
        self.last_at = at;
        at
    }

    /// Queues `ev`. A plain bus error right behind another one still queued is merged into it
    /// (classes or-ed, the newer stamp and counters; counted in [`BusStats::drops`]), so a
    /// flood of protocol errors takes one slot. A full queue drops its oldest plain bus error
    /// if it has one, else its oldest event, so a flood never pushes out a state change.
    fn push_event(&mut self, ev: BusEvent) {
        if let Some(s) = ev.state() {
            self.state = s;
        }
        if ev.kind == BusEventKind::LinkDown {
            self.link_downs += 1;
        }
        if let BusEventKind::BusError { classes } = ev.kind
            && let Some(last) = self.events.back_mut()
            && let BusEventKind::BusError { classes: before } = last.kind
        {
            last.kind = BusEventKind::BusError {
                classes: before | classes,
            };
            last.at = ev.at;
            last.counters = ev.counters.or(last.counters);
            last.error_frame = ev.error_frame;
            self.stats.drops += 1;
            return;
        }
        if self.events.len() >= self.cfg.event_capacity.max(1) {
            let plain = self
                .events
                .iter()
                .position(|e| matches!(e.kind, BusEventKind::BusError { .. }));
            match plain {
                Some(i) => {
                    self.events.remove(i);
                }
                None => {
                    self.events.pop_front();
                }
            }
            self.stats.drops += 1;
        }
        self.events.push_back(ev);
    }

    /// Handles one converted frame: `Some` for the caller, `None` if it became an event or was
    /// discarded.
    fn accept(&mut self, rx: Rx, at: Instant) -> Option<Received> {
        match rx {
            Rx::Frame(frame) if matches_any(&self.cfg.filters, &frame) => {
                self.stats.rx += 1;
                Some(Received { at, frame })
            }
            Rx::Frame(_) => {
                self.stats.drops += 1;
                None
            }
            Rx::Error(ef) => {
                self.stats.error_frames += 1;
                let ev = BusEvent::from_error_frame(at, ef);
                self.push_event(ev);
                None
            }
        }
    }

    /// The link failed with `reason`: schedule reopening and queue a `LinkDown` event.
    fn go_down(&mut self, reason: DownReason) -> BusError {
        let now = self.now();
        self.down = Some(Down {
            reason,
            attempts: 0,
            next_attempt: now + self.cfg.reopen.initial_backoff,
            backoff: self.cfg.reopen.initial_backoff,
            gave_up: false,
        });
        self.push_event(BusEvent::new(now, BusEventKind::LinkDown));
        self.down_error()
    }

    /// The error to report while down.
    fn down_error(&self) -> BusError {
        let iface = self.iface;
        match self.down {
            Some(Down {
                gave_up: true,
                attempts,
                ..
            }) => BusError::ReopenGaveUp { iface, attempts },
            Some(Down {
                reason: DownReason::NoDevice,
                ..
            }) => BusError::NoDevice { iface },
            _ => BusError::NetDown { iface },
        }
    }

    /// Whether an automatic reopen attempt is due now.
    fn reopen_due(&self, now: Instant) -> bool {
        match self.down {
            Some(d) => self.cfg.reopen.auto && !d.gave_up && now >= d.next_attempt,
            None => false,
        }
    }

    /// When the next automatic attempt is due, if one will be made.
    fn next_attempt(&self) -> Option<Instant> {
        match self.down {
            Some(d) if self.cfg.reopen.auto && !d.gave_up => Some(d.next_attempt),
            _ => None,
        }
    }

    fn reopened(&mut self) {
        let now = self.now();
        self.down = None;
        self.stats.reopens += 1;
        self.state = BusState::ErrorActive;
        self.push_event(BusEvent::new(now, BusEventKind::LinkUp));
    }

    /// A reopen attempt failed with `err`; returns the error to report.
    fn reopen_failed(&mut self, err: BusError) -> BusError {
        let now = self.now();
        let policy = self.cfg.reopen;
        let reason = match err {
            BusError::NoDevice { .. } => DownReason::NoDevice,
            _ => DownReason::NetDown,
        };
        if self.down.is_none() {
            // Failed while up (an explicit reopen): the link is lost from here.
            self.push_event(BusEvent::new(now, BusEventKind::LinkDown));
        }
        let d = self.down.get_or_insert(Down {
            reason,
            attempts: 0,
            next_attempt: now,
            backoff: policy.initial_backoff,
            gave_up: false,
        });
        d.reason = reason;
        d.attempts = d.attempts.saturating_add(1);
        d.next_attempt = now + d.backoff;
        d.backoff = Duration::from_micros(
            d.backoff
                .as_micros()
                .saturating_mul(2)
                .min(policy.max_backoff.as_micros()),
        );
        if policy.max_attempts.is_some_and(|max| d.attempts >= max) {
            d.gave_up = true;
        }
        match err {
            BusError::NetDown { .. } | BusError::NoDevice { .. } => self.down_error(),
            other => other,
        }
    }

    /// Starts in the down state with an attempt due at once (for lazy opening).
    fn start_down(&mut self, err: &BusError) {
        let reason = match err {
            BusError::NoDevice { .. } => DownReason::NoDevice,
            _ => DownReason::NetDown,
        };
        self.down = Some(Down {
            reason,
            attempts: 0,
            next_attempt: self.now(),
            backoff: self.cfg.reopen.initial_backoff,
            gave_up: false,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_convert_both_ways() {
        let cases = [
            Frame::from_array(CanId::std(0x181), [1, 2, 3, 4]),
            Frame::from_array(CanId::std(0x000), []),
            Frame::remote(CanId::std(0x705), 1),
            Frame::from_array(CanId::Extended(0x1234_5678), [0xAA; 8]),
            Frame::remote(CanId::Extended(0x100), 0),
        ];
        for f in cases {
            let cf = to_socketcan(&f).unwrap();
            match from_socketcan(&cf) {
                Rx::Frame(back) => assert_eq!(back, f),
                Rx::Error(e) => panic!("{e:?}"),
            }
        }
        assert!(matches!(
            to_socketcan(&Frame::from_array(CanId::Standard(0x800), [])),
            Err(BusError::InvalidId { .. })
        ));
        let ef = socketcan::CanErrorFrame::new_error(0x40, &[0, 0x30]).unwrap();
        match from_socketcan(&socketcan::CanFrame::Error(ef)) {
            Rx::Error(e) => assert_eq!(e.kind(), BusEventKind::State(BusState::BusOff)),
            Rx::Frame(f) => panic!("{f:?}"),
        }
    }

    #[test]
    fn errno_classes() {
        let c = |n| classify(&io::Error::from_raw_os_error(n));
        assert_eq!(c(libc::ENOBUFS), ErrClass::QueueFull);
        assert_eq!(c(libc::EAGAIN), ErrClass::WouldBlock);
        assert_eq!(c(libc::ENETDOWN), ErrClass::Link(DownReason::NetDown));
        assert_eq!(c(libc::ENODEV), ErrClass::Link(DownReason::NoDevice));
        assert_eq!(c(libc::EINTR), ErrClass::Interrupted);
        assert_eq!(c(libc::EAFNOSUPPORT), ErrClass::Other);
    }

    #[test]
    fn backoff_doubles_to_the_cap_and_gives_up() {
        let cfg = SocketCanConfig::new("vcan0").with_reopen(ReopenPolicy {
            auto: true,
            initial_backoff: Duration::from_millis(10),
            max_backoff: Duration::from_millis(25),
            max_attempts: Some(3),
        });
        let mut core = Core::new(cfg).unwrap();
        let iface = core.iface;
        assert!(matches!(
            core.go_down(DownReason::NetDown),
            BusError::NetDown { .. }
        ));
        assert_eq!(core.poll_link_event(), Some(BusEventKind::LinkDown));
        let mut backoffs = vec![];
        for _ in 0..3 {
            let e = core.reopen_failed(BusError::NoDevice { iface });
            backoffs.push(core.down.unwrap().backoff.as_millis());
            if core.down.unwrap().gave_up {
                assert!(
                    matches!(e, BusError::ReopenGaveUp { attempts: 3, .. }),
                    "{e}"
                );
            } else {
                assert!(matches!(e, BusError::NoDevice { .. }), "{e}");
            }
        }
        assert_eq!(backoffs, [20, 25, 25]);
        assert!(!core.reopen_due(Instant::MAX));
        core.reopened();
        assert_eq!(core.stats.reopens, 1);
        assert!(core.down.is_none());
    }

    #[test]
    fn a_small_tx_queue_or_send_buffer_is_a_warning_naming_the_fix() {
        let iface = IfaceName::new("can0").unwrap();
        let cap = |txqueuelen, sndbuf| TxCapacity {
            iface,
            txqueuelen,
            sndbuf,
        };
        assert!(cap(Some(100), Some(212_992)).check(6).is_empty());
        assert!(cap(Some(0), None).check(6).is_empty(), "vcan: no queue");
        let w = cap(Some(10), Some(4096)).check(6);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].contains("can0: txqueuelen 10"), "{}", w[0]);
        assert!(w[0].contains("ip link set can0 txqueuelen 100"), "{}", w[0]);
        assert!(w[1].contains("SO_SNDBUF 4096"), "{}", w[1]);
    }

    #[test]
    fn a_flood_of_bus_errors_takes_one_slot_and_never_pushes_out_a_state_change() {
        let mut cfg = SocketCanConfig::new("vcan0");
        cfg.event_capacity = 2;
        let mut core = Core::new(cfg).unwrap();
        let at = Instant::from_micros;
        let prot = ErrorFrame::new(crate::event::CAN_ERR_PROT, [0, 0, 0x08, 0x19, 0, 0, 0, 0]);
        let passive = ErrorFrame::for_state(BusState::ErrorPassive);
        core.push_event(BusEvent::from_error_frame(at(1), passive));
        for t in 2..1000 {
            core.push_event(BusEvent::from_error_frame(at(t), prot));
        }
        assert_eq!(core.events.len(), 2);
        assert_eq!(core.stats.drops, 997);
        let busoff = ErrorFrame::for_state(BusState::BusOff);
        core.push_event(BusEvent::from_error_frame(at(1000), busoff));
        let kinds: Vec<_> = core.events.iter().map(|e| e.kind).collect();
        assert_eq!(
            kinds,
            [
                BusEventKind::State(BusState::ErrorPassive),
                BusEventKind::State(BusState::BusOff)
            ],
            "the full queue dropped the merged bus error, not a state change"
        );
        assert_eq!(core.state, BusState::BusOff);
    }

    impl Core {
        fn poll_link_event(&mut self) -> Option<BusEventKind> {
            self.events.pop_front().map(|e| e.kind)
        }
    }
}
