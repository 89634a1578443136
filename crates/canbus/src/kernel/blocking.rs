//! The blocking SocketCAN shell for the real-time thread.

use std::os::fd::{AsFd, BorrowedFd};

use canopen::{Duration, Frame, Instant};
use nix::errno::Errno;
use nix::poll::{PollFd, PollFlags, ppoll};
use nix::sys::time::TimeSpec;
use socketcan::{CanSocket, Socket};

use super::{Core, ErrClass, Rx, SocketCanConfig, check_up, classify, configure, open_error};
use super::{from_socketcan, to_socketcan};
use crate::bus::{Bus, BusError, BusStats, IfaceName, Received};
use crate::clock::MonotonicClock;
use crate::event::{BusEvent, BusState};

/// A raw SocketCAN socket for the gateway's real-time thread.
///
/// The socket is non-blocking underneath; [`Bus::recv`] waits with `ppoll(2)` (nanosecond
/// timeout) and reads the frame and its kernel stamp in one `recvmsg(2)`. Nothing on the
/// send/receive path allocates. See the [module docs](crate::kernel) for filters, stamps,
/// `ENOBUFS` backpressure and reopening.
#[derive(Debug)]
pub struct SocketCanBus {
    sock: Option<CanSocket>,
    core: Core,
}

impl SocketCanBus {
    /// Opens and configures the socket; fails if the interface is missing or down.
    pub fn open(cfg: SocketCanConfig) -> Result<Self, BusError> {
        let (sock, core) = super::open_now(cfg, open_socket)?;
        Ok(Self { sock, core })
    }

    /// Like [`open`](Self::open), but an interface that is missing or down is not an error:
    /// the bus starts disconnected and connects by its [`ReopenPolicy`](super::ReopenPolicy)
    /// (first attempt on first use). Other failures (no CAN support in the kernel, bad
    /// options) are still errors.
    pub fn open_lazy(cfg: SocketCanConfig) -> Result<Self, BusError> {
        let (sock, core) = super::open_lazily(cfg, open_socket)?;
        Ok(Self { sock, core })
    }

    /// Closes the socket and opens it again now, whatever the backoff says (and resets a
    /// given-up policy). On failure the bus stays down and automatic attempts resume.
    pub fn reopen(&mut self) -> Result<(), BusError> {
        super::reopen_now(&mut self.sock, &mut self.core, open_socket)
    }

    /// Whether the socket is open (not waiting to be reopened).
    pub fn is_up(&self) -> bool {
        self.sock.is_some()
    }

    /// The controller state as the last error frame (or reopen) reported it.
    pub fn bus_state(&self) -> BusState {
        self.core.state
    }

    /// How many times the link was lost (each queued a `LinkDown` event).
    pub fn link_downs(&self) -> u64 {
        self.core.link_downs
    }

    pub fn iface(&self) -> &str {
        self.core.iface.as_str()
    }

    pub fn clock(&self) -> MonotonicClock {
        self.core.cfg.clock
    }

    /// The socket's file descriptor while up, for an RT loop that waits on it together with a
    /// timerfd. It changes on every reopen.
    pub fn fd(&self) -> Option<BorrowedFd<'_>> {
        self.sock.as_ref().map(|s| s.as_fd())
    }

    /// The interface's TX queue (`/sys/class/net/IFACE/tx_queue_len`) and the socket's send
    /// buffer (`SO_SNDBUF`), for the start-up check against the frames a cycle sends.
    pub fn tx_capacity(&self) -> super::TxCapacity {
        super::TxCapacity::of(self.core.iface, self.sock.as_ref().map(|s| s.as_fd()))
    }

    /// Tries an automatic reopen if one is due.
    fn maybe_reopen(&mut self) {
        if self.sock.is_none() && self.core.reopen_due(self.core.now()) {
            match open_socket(&self.core) {
                Ok(sock) => {
                    self.sock = Some(sock);
                    self.core.reopened();
                }
                Err(e) => {
                    self.core.reopen_failed(e);
                }
            }
        }
    }

    /// Marks the link down and returns the error to report.
    fn lose_link(&mut self, class: ErrClass) -> BusError {
        self.sock = None;
        match class {
            ErrClass::Link(reason) => self.core.go_down(reason),
            _ => self.core.down_error(),
        }
    }
}

fn open_socket(core: &Core) -> Result<CanSocket, BusError> {
    let iface = core.iface;
    let sock =
        CanSocket::open(iface.as_str()).map_err(|e| open_error(iface, "open CAN socket", e))?;
    configure(&sock, &core.cfg).map_err(|e| open_error(iface, "configure CAN socket", e))?;
    sock.set_nonblocking(true)
        .map_err(|e| open_error(iface, "O_NONBLOCK", e))?;
    check_up(iface)?;
    Ok(sock)
}

/// Time left until `deadline` (`None`: no limit).
fn remaining(deadline: Option<std::time::Instant>) -> Option<std::time::Duration> {
    deadline.map(|d| d.saturating_duration_since(std::time::Instant::now()))
}

impl Bus for SocketCanBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let cf = to_socketcan(frame)?;
        self.maybe_reopen();
        let mut retries = 0u32;
        loop {
            let Some(sock) = self.sock.as_ref() else {
                return Err(self.core.down_error());
            };
            let err = match sock.write_frame(&cf) {
                Ok(()) => {
                    self.core.stats.tx += 1;
                    return Ok(());
                }
                Err(e) => e,
            };
            match classify(&err) {
                ErrClass::QueueFull | ErrClass::WouldBlock => {
                    if retries >= self.core.cfg.tx_retry.retries {
                        self.core.stats.drops += 1;
                        let errno = err.raw_os_error().unwrap_or(libc::ENOBUFS);
                        return Err(BusError::TxQueueFull { retries, errno });
                    }
                    retries += 1;
                    self.core.stats.enobufs_retries += 1;
                    std::thread::sleep(std::time::Duration::from_micros(
                        self.core.cfg.tx_retry.pause.as_micros(),
                    ));
                }
                ErrClass::Interrupted => {}
                class @ ErrClass::Link(_) => return Err(self.lose_link(class)),
                ErrClass::Other => {
                    return Err(BusError::Io {
                        op: "write CAN frame",
                        source: err,
                    });
                }
            }
        }
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        let deadline = timeout
            .map(|d| std::time::Instant::now() + std::time::Duration::from_micros(d.as_micros()));
        loop {
            if self.sock.is_none() {
                // Down: wait for the earlier of the caller's deadline and the next attempt.
                let clock = self.core.cfg.clock;
                let attempt_at = self.core.next_attempt().map(|t| clock.to_std(t));
                let wake = match (deadline, attempt_at) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, None) => a,
                    (None, b) => b,
                };
                match wake {
                    Some(w) => {
                        std::thread::sleep(w.saturating_duration_since(std::time::Instant::now()))
                    }
                    // Not due ever (auto off or given up) and no deadline: report at once.
                    None => return Err(self.core.down_error()),
                }
                self.maybe_reopen();
                if self.sock.is_none() {
                    return Err(self.core.down_error());
                }
                // Reopened: the caller should see the `LinkUp` event (peers may have restarted).
                return Ok(None);
            }
            let Some(sock) = self.sock.as_ref() else {
                continue;
            };
            let err = match sock.read_frame_with_timestamps() {
                Ok((cf, ts)) => {
                    let at = self.core.stamp(ts.socket);
                    let rx = from_socketcan(&cf);
                    let is_error = matches!(rx, Rx::Error(_));
                    if let Some(r) = self.core.accept(rx, at) {
                        return Ok(Some(r));
                    }
                    if is_error {
                        // Let the caller drain the event now rather than after the next frame.
                        return Ok(None);
                    }
                    continue;
                }
                Err(e) => e,
            };
            match classify(&err) {
                ErrClass::WouldBlock => {
                    let left = remaining(deadline);
                    if left.is_some_and(|d| d.is_zero()) {
                        return Ok(None);
                    }
                    let mut fds = [PollFd::new(sock.as_fd(), PollFlags::POLLIN)];
                    match ppoll(&mut fds, left.map(TimeSpec::from), None) {
                        Ok(0) => return Ok(None),
                        Ok(_) | Err(Errno::EINTR) => {}
                        Err(e) => {
                            return Err(BusError::Io {
                                op: "ppoll CAN socket",
                                source: e.into(),
                            });
                        }
                    }
                }
                ErrClass::Interrupted => {}
                class @ ErrClass::Link(_) => return Err(self.lose_link(class)),
                ErrClass::QueueFull | ErrClass::Other => {
                    return Err(BusError::Io {
                        op: "recvmsg CAN frame",
                        source: err,
                    });
                }
            }
        }
    }

    fn poll_event(&mut self) -> Option<BusEvent> {
        self.core.events.pop_front()
    }

    fn now(&self) -> Instant {
        self.core.now()
    }

    fn stats(&self) -> BusStats {
        self.core.stats
    }

    fn iface(&self) -> IfaceName {
        self.core.iface
    }
}
