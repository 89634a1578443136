//! Tees the traffic of any [`Bus`] into a candump log.

use std::io::{self, Write};

use canopen::{Duration, Frame, Instant};

use crate::bus::{Bus, BusError, BusStats, Received};
use crate::candump::{Direction, LogFrame, LogWriter};
use crate::event::BusEvent;

/// Wraps a bus and writes every frame it sends (stamped with the bus's `now` after the send,
/// marked ` T`), every frame it receives (stamped with its receive time, ` R`) and every error
/// frame behind a polled event (` R`) as `candump -L -x` lines. Timestamps are the bus's
/// [`Instant`]s printed as seconds (add an offset with [`with_offset`](Self::with_offset) to
/// get wall-clock-looking stamps). [`ReplayBus`](crate::ReplayBus) with
/// [`Expect::MarkedTx`](crate::replay::Expect::MarkedTx) plays such a log back.
///
/// A write error does not fail the bus operation: recording stops, the error is kept
/// ([`take_error`](Self::take_error)). Writing a file from the real-time thread is I/O on the
/// RT path; record there only into memory (a `Vec<u8>`) or for diagnosis.
#[derive(Debug)]
pub struct Recorder<B, W: Write> {
    inner: B,
    log: LogWriter<W>,
    iface: String,
    directions: bool,
    offset: Duration,
    error: Option<io::Error>,
}

impl<B: Bus, W: Write> Recorder<B, W> {
    /// Records into `out` under interface name `iface`.
    pub fn new(inner: B, out: W, iface: &str) -> Self {
        Self {
            inner,
            log: LogWriter::new(out),
            iface: iface.to_owned(),
            directions: true,
            offset: Duration::ZERO,
            error: None,
        }
    }

    /// Whether lines end in ` T` / ` R` (default on; off gives plain `candump -L` lines).
    pub fn with_directions(mut self, on: bool) -> Self {
        self.directions = on;
        self
    }

    /// Added to every timestamp written.
    pub fn with_offset(mut self, offset: Duration) -> Self {
        self.offset = offset;
        self
    }

    /// The first write error, if recording stopped because of one.
    pub fn take_error(&mut self) -> Option<io::Error> {
        self.error.take()
    }

    pub fn inner(&self) -> &B {
        &self.inner
    }

    pub fn inner_mut(&mut self) -> &mut B {
        &mut self.inner
    }

    /// Flushes the log.
    pub fn flush(&mut self) -> io::Result<()> {
        self.log.flush()
    }

    /// The bus and the log writer's output (flushed first).
    pub fn into_parts(mut self) -> (B, W) {
        let _ = self.log.flush();
        (self.inner, self.log.into_inner())
    }

    fn record(&mut self, at: Instant, frame: LogFrame, dir: Direction) {
        if self.error.is_some() {
            return;
        }
        let dir = self.directions.then_some(dir);
        if let Err(e) = self.log.write(at + self.offset, &self.iface, &frame, dir) {
            tracing::warn!(error = %e, "candump recording stopped");
            self.error = Some(e);
        }
    }
}

impl<B: Bus, W: Write> Bus for Recorder<B, W> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)?;
        let at = self.inner.now();
        self.record(at, LogFrame::Frame(*frame), Direction::Tx);
        Ok(())
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        let r = self.inner.recv(timeout)?;
        if let Some(r) = r {
            self.record(r.at, LogFrame::Frame(r.frame), Direction::Rx);
        }
        Ok(r)
    }

    fn poll_event(&mut self) -> Option<BusEvent> {
        let ev = self.inner.poll_event()?;
        if let Some(ef) = ev.error_frame {
            self.record(ev.at, LogFrame::Error(ef), Direction::Rx);
        }
        Some(ev)
    }

    fn now(&self) -> Instant {
        self.inner.now()
    }

    fn stats(&self) -> BusStats {
        self.inner.stats()
    }

    fn iface(&self) -> crate::bus::IfaceName {
        self.inner.iface()
    }

    fn event_bus(&self) -> Option<u8> {
        self.inner.event_bus()
    }

    fn member_iface(&self, bus: u8) -> crate::bus::IfaceName {
        self.inner.member_iface(bus)
    }

    fn member_of_iface(&self, iface: crate::bus::IfaceName) -> Option<u8> {
        self.inner.member_of_iface(iface)
    }
}
