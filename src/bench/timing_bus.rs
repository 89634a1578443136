//! A bus wrapper that times the real-time cycle from the gateway's side of the bus.
//!
//! The real-time thread talks to the world only through its [`Bus`], so the bus sees the
//! cycle's edges: the SYNC going out, the end of the last wait before the commands (a frame
//! or a deadline woke the thread), the last RPDO going out, and every timed wait. [`TimingBus`] stamps those edges with the
//! nanosecond monotonic clock and keeps one [`CycleTiming`] per cycle in storage allocated
//! up front (no allocation on the real-time thread; cycles beyond the capacity are counted,
//! not kept).

use std::time::Instant as StdInstant;

use canbus::{Bus, BusError, BusEvent, BusStats, Received};
use canopen::{Duration, Frame, Instant};

/// One control cycle as the bus saw it (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleTiming {
    /// Wake-up after the timed wait that ended just before this cycle's SYNC, minus the end
    /// of that wait as requested (negative: early).
    pub wake_latency_ns: i64,
    /// SYNC handed to the bus to the last RPDO handed to the bus.
    pub sync_to_tx_ns: i64,
    /// End of the last wait before the RPDOs (paced: the wake-up at the compute deadline;
    /// lockstep: the TPDO that completed the inputs) to the last RPDO handed to the bus: the
    /// gateway's own work for the cycle.
    pub compute_ns: i64,
}

/// Times cycles on `inner`: a SYNC is a frame with COB-ID `sync_cob`, an RPDO one with a
/// COB-ID in `rpdo_cobs`.
#[derive(Debug)]
pub struct TimingBus<B> {
    inner: B,
    sync_cob: u32,
    rpdo_cobs: Vec<u32>,
    samples: Vec<CycleTiming>,
    /// Cycles that found `samples` full.
    pub overflow: u64,
    last_wake_latency_ns: i64,
    open: Option<Open>,
}

#[derive(Debug, Clone, Copy)]
struct Open {
    sync: StdInstant,
    wake_latency_ns: i64,
    last_wake: Option<StdInstant>,
    last_rpdo: Option<(StdInstant, Option<StdInstant>)>,
}

impl<B: Bus> TimingBus<B> {
    /// Room for `capacity` cycles is allocated now.
    pub fn new(inner: B, sync_cob: u32, rpdo_cobs: &[u32], capacity: usize) -> Self {
        TimingBus {
            inner,
            sync_cob,
            rpdo_cobs: rpdo_cobs.to_vec(),
            samples: Vec::with_capacity(capacity),
            overflow: 0,
            last_wake_latency_ns: 0,
            open: None,
        }
    }

    /// Closes the last cycle; returns the samples.
    pub fn finish(mut self) -> (Vec<CycleTiming>, u64) {
        self.close();
        (self.samples, self.overflow)
    }

    fn close(&mut self) {
        let Some(o) = self.open.take() else { return };
        let Some((tx, rx)) = o.last_rpdo else { return };
        let ns = |a: StdInstant, b: StdInstant| b.saturating_duration_since(a).as_nanos() as i64;
        let t = CycleTiming {
            wake_latency_ns: o.wake_latency_ns,
            sync_to_tx_ns: ns(o.sync, tx),
            compute_ns: rx.map_or(ns(o.sync, tx), |w| ns(w, tx)),
        };
        if self.samples.len() < self.samples.capacity() {
            self.samples.push(t);
        } else {
            self.overflow += 1;
        }
    }

    fn woke(&mut self) {
        if let Some(o) = &mut self.open {
            o.last_wake = Some(StdInstant::now());
        }
    }
}

impl<B: Bus> Bus for TimingBus<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let cob = frame.id().raw();
        if cob == self.sync_cob {
            self.close();
            let sync = StdInstant::now();
            self.inner.send(frame)?;
            self.open = Some(Open {
                sync,
                wake_latency_ns: self.last_wake_latency_ns,
                last_wake: None,
                last_rpdo: None,
            });
            return Ok(());
        }
        self.inner.send(frame)?;
        if self.rpdo_cobs.contains(&cob)
            && let Some(o) = &mut self.open
        {
            o.last_rpdo = Some((StdInstant::now(), o.last_wake));
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        let t0 = StdInstant::now();
        let r = self.inner.recv(timeout)?;
        if r.is_none()
            && let Some(wait) = timeout.filter(|w| *w > Duration::ZERO)
        {
            let slept = t0.elapsed().as_nanos() as i64;
            self.last_wake_latency_ns = slept - (wait.as_micros() as i64) * 1000;
        }
        self.woke();
        Ok(r)
    }

    fn try_recv(&mut self) -> Result<Option<Received>, BusError> {
        let r = self.inner.try_recv()?;
        self.woke();
        Ok(r)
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

    fn iface(&self) -> canbus::IfaceName {
        self.inner.iface()
    }
}
