//! The tokio SocketCAN shell, for what is not the real-time thread: the commissioning tools
//! (`hilgate can scan`, `can dump`) drive it on the supervisor's runtime.

use canopen::{Frame, Instant};
use socketcan::{CanSocket, Socket};
use tokio::io::Interest;
use tokio::io::unix::AsyncFd;

use super::{Core, ErrClass, Rx, SocketCanConfig, check_up, classify, configure, open_error};
use super::{from_socketcan, to_socketcan};
use crate::bus::{BusError, BusStats, Received};
use crate::event::{BusEvent, BusState};

type AsyncSocket = AsyncFd<CanSocket>;

/// A raw SocketCAN socket driven by tokio's reactor.
///
/// Same configuration, filters, stamps, backpressure and reopen behaviour as
/// [`SocketCanBus`](super::SocketCanBus) (see the [module docs](crate::kernel)), with `async`
/// methods instead of the [`Bus`](crate::Bus) trait: `recv().await` replaces `recv(timeout)`
/// (wrap it in `tokio::time::timeout`), and backpressure and backoff pauses are
/// `tokio::time::sleep`s, so the runtime needs the time driver.
///
/// Cancel safety: dropping a `recv` or `send` future before it completes loses no frame (a
/// frame is only taken from the socket when the read completes) but may cut a backoff or
/// retry pause short.
///
/// The socket is `socketcan`'s [`CanSocket`] in an [`AsyncFd`] of our own rather than
/// `socketcan::tokio::CanSocket`: that type waits for read readiness only, and when the
/// interface goes down the kernel signals the pending `ENETDOWN` with `EPOLLERR` alone, which
/// would leave a `recv` waiting forever. Waiting for `READABLE | ERROR` wakes it.
#[derive(Debug)]
pub struct TokioCanBus {
    sock: Option<AsyncSocket>,
    core: Core,
}

fn open_socket(core: &Core) -> Result<AsyncSocket, BusError> {
    let iface = core.iface;
    let sock =
        CanSocket::open(iface.as_str()).map_err(|e| open_error(iface, "open CAN socket", e))?;
    configure(&sock, &core.cfg).map_err(|e| open_error(iface, "configure CAN socket", e))?;
    sock.set_nonblocking(true)
        .map_err(|e| open_error(iface, "O_NONBLOCK", e))?;
    check_up(iface)?;
    register(sock).map_err(|e| open_error(iface, "register CAN socket with tokio", e))
}

/// Registers the socket with tokio's reactor (needs a runtime with I/O enabled).
#[allow(unsafe_code)]
fn register(sock: CanSocket) -> std::io::Result<AsyncSocket> {
    // SAFETY: `AsyncFd::register` needs a descriptor that is open and stays the same for the
    // `AsyncFd`'s whole life. `CanSocket` owns its descriptor (a `socket2::Socket`, closed only
    // when dropped), `as_raw_fd` always returns that same descriptor, and the `AsyncFd` takes
    // ownership of the `CanSocket`, so the descriptor outlives the registration.
    unsafe { AsyncFd::register(sock) }.map_err(std::io::Error::from)
}

fn sleep_for(d: canopen::Duration) -> tokio::time::Sleep {
    tokio::time::sleep(std::time::Duration::from_micros(d.as_micros()))
}

impl TokioCanBus {
    /// Opens and configures the socket; must run inside a tokio runtime with I/O enabled.
    pub fn open(cfg: SocketCanConfig) -> Result<Self, BusError> {
        let (sock, core) = super::open_now(cfg, open_socket)?;
        Ok(Self { sock, core })
    }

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

    fn lose_link(&mut self, class: ErrClass) -> BusError {
        self.sock = None;
        match class {
            ErrClass::Link(reason) => self.core.go_down(reason),
            _ => self.core.down_error(),
        }
    }

    /// Sends one frame; `ENOBUFS` is retried per [`TxRetry`](super::TxRetry) with async
    /// pauses. While the link is down this fails at once (after a due reopen attempt).
    pub async fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let cf = to_socketcan(frame)?;
        self.maybe_reopen();
        let mut retries = 0u32;
        loop {
            let Some(sock) = self.sock.as_ref() else {
                return Err(self.core.down_error());
            };
            let err = match sock
                .async_io(Interest::WRITABLE, |s| s.write_frame(&cf))
                .await
            {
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
                    sleep_for(self.core.cfg.tx_retry.pause).await;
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

    /// Waits for the next frame. `Ok(None)`: an event was queued (an error frame arrived, or the
    /// link was reopened); drain [`poll_event`](Self::poll_event). While the link is down, waits for the next
    /// reopen attempt and fails with the link error if it does not succeed.
    pub async fn recv(&mut self) -> Result<Option<Received>, BusError> {
        loop {
            let Some(sock) = self.sock.as_ref() else {
                let Some(at) = self.core.next_attempt() else {
                    return Err(self.core.down_error());
                };
                let wait = at.saturating_duration_since(self.core.now());
                sleep_for(wait).await;
                self.maybe_reopen();
                if self.sock.is_none() {
                    return Err(self.core.down_error());
                }
                // Reopened: the caller should see the `LinkUp` event.
                return Ok(None);
            };
            let read = async {
                loop {
                    let mut ready = sock.ready(Interest::READABLE | Interest::ERROR).await?;
                    match ready.try_io(|s| s.get_ref().read_frame_with_timestamps()) {
                        Ok(result) => return result,
                        Err(_would_block) => continue,
                    }
                }
            };
            let err = match read.await {
                Ok((cf, ts)) => {
                    let at = self.core.stamp(ts.socket);
                    let rx = from_socketcan(&cf);
                    let is_error = matches!(rx, Rx::Error(_));
                    if let Some(r) = self.core.accept(rx, at) {
                        return Ok(Some(r));
                    }
                    if is_error {
                        return Ok(None);
                    }
                    continue;
                }
                Err(e) => e,
            };
            match classify(&err) {
                ErrClass::WouldBlock | ErrClass::Interrupted => {}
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

    /// The next queued bus-state event.
    pub fn poll_event(&mut self) -> Option<BusEvent> {
        self.core.events.pop_front()
    }

    /// The bus's clock (the configured [`MonotonicClock`](crate::MonotonicClock)).
    pub fn now(&self) -> Instant {
        self.core.now()
    }

    pub fn stats(&self) -> BusStats {
        self.core.stats
    }

    pub fn is_up(&self) -> bool {
        self.sock.is_some()
    }

    pub fn bus_state(&self) -> BusState {
        self.core.state
    }

    pub fn iface(&self) -> &str {
        self.core.iface.as_str()
    }
}
