//! A bus that reports every frame it moves: the real-time shell's source for `/can/frames`.
//!
//! [`TapBus`] wraps the bus the real-time thread owns. Each frame the gateway sends (once the
//! bus took it) and each frame it receives is copied into a wait-free single-producer queue
//! ([`rtrb`]) with its instant and direction; the non-real-time side drains the queue into the
//! run log. A full queue drops the copy and counts it: the cycle never waits for the log.

use std::sync::atomic::{AtomicU64, Ordering};

use canbus::{Bus, BusError, BusEvent, BusStats, Received};
use canopen::{Duration, Frame, Instant};

use super::lockstep::Direction;

/// One frame as the tap saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TappedFrame {
    /// Sent: the bus's clock once the bus took it; received: the bus's receive stamp.
    pub at: Instant,
    pub dir: Direction,
    pub frame: Frame,
}

/// A [`Bus`] that copies every frame it moves into `frames`.
#[derive(Debug)]
pub struct TapBus<'a, B> {
    inner: B,
    frames: rtrb::Producer<TappedFrame>,
    dropped: &'a AtomicU64,
}

impl<'a, B: Bus> TapBus<'a, B> {
    /// Wraps `inner`; copies that find `frames` full are counted in `dropped`.
    pub fn new(inner: B, frames: rtrb::Producer<TappedFrame>, dropped: &'a AtomicU64) -> Self {
        TapBus {
            inner,
            frames,
            dropped,
        }
    }

    fn tap(&mut self, at: Instant, dir: Direction, frame: Frame) {
        if self.frames.push(TappedFrame { at, dir, frame }).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn tap_received(&mut self, r: Option<Received>) -> Option<Received> {
        if let Some(r) = r {
            self.tap(r.at, Direction::Rx, r.frame);
        }
        r
    }
}

impl<B: Bus> Bus for TapBus<'_, B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)?;
        let at = self.inner.now();
        self.tap(at, Direction::Tx, *frame);
        Ok(())
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        let r = self.inner.recv(timeout)?;
        Ok(self.tap_received(r))
    }

    fn try_recv(&mut self) -> Result<Option<Received>, BusError> {
        let r = self.inner.try_recv()?;
        Ok(self.tap_received(r))
    }

    fn poll_event(&mut self) -> Option<BusEvent> {
        self.inner.poll_event()
    }

    fn now(&self) -> Instant {
        self.inner.now()
    }

    fn stats(&self) -> BusStats {
        self.inner.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canbus::{MemoryBus, VirtualClock};
    use canopen::CanId;

    #[test]
    fn every_frame_sent_and_received_is_tapped_in_order_and_a_full_queue_counts_drops() {
        let clock = VirtualClock::new(Instant::ZERO);
        let hub = MemoryBus::lockstep(clock.clone());
        let (tx, mut rx) = rtrb::RingBuffer::new(2);
        let dropped = AtomicU64::new(0);
        let mut gw = TapBus::new(hub.endpoint(), tx, &dropped);
        let mut other = hub.endpoint();
        let sync = Frame::new(CanId::std(0x80), &[]).unwrap();
        let tpdo = Frame::new(CanId::std(0x181), &[1, 2, 3]).unwrap();
        gw.send(&sync).unwrap();
        clock.set(Instant::from_micros(7));
        other.send(&tpdo).unwrap();
        let got = gw.recv(Some(Duration::ZERO)).unwrap().unwrap();
        assert_eq!(got.frame, tpdo);
        let a = rx.pop().unwrap();
        let b = rx.pop().unwrap();
        assert_eq!((a.dir, a.frame, a.at), (Direction::Tx, sync, Instant::ZERO));
        assert_eq!(
            (b.dir, b.frame, b.at),
            (Direction::Rx, tpdo, Instant::from_micros(7))
        );
        for _ in 0..3 {
            gw.send(&sync).unwrap();
        }
        assert_eq!(
            dropped.load(Ordering::Relaxed),
            1,
            "queue of 2: one copy dropped"
        );
        assert!(
            gw.try_recv().unwrap().is_none(),
            "a sender does not hear itself"
        );
    }
}
