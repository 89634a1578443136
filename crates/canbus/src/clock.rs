//! Where a bus shell's `now` comes from.
//!
//! The protocol core counts time as [`Instant`]: microseconds since an epoch that the shell
//! owns. This module gives the two epochs the project uses:
//!
//! - [`MonotonicClock`]: `CLOCK_MONOTONIC` (Rust's [`std::time::Instant`] on Linux) measured
//!   from an epoch captured once, normally at gateway start. The real-time thread's deadlines
//!   are on the same clock (while SYNC runs it sleeps to them with
//!   `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`; before, it waits in the bus's receive
//!   call with a timeout recomputed from the absolute deadline), so share one `MonotonicClock`
//!   (it is `Copy`) between the RT thread and every bus it drives; use
//!   [`MonotonicClock::to_std`] to turn a core deadline back into a `std` instant.
//! - [`VirtualClock`]: a counter the caller sets, for lockstep simulation and replay. It is
//!   shared (`Clone` hands out another handle to the same counter) and thread-safe.
//!
//! # Kernel receive timestamps
//!
//! SocketCAN stamps each received frame with `SO_TIMESTAMPNS`, which is `CLOCK_REALTIME`: wall
//! time, which NTP may slew and an administrator may step. [`MonotonicClock::from_system_time`]
//! maps such a stamp into the monotonic epoch by its *age*: it reads both clocks back to back and
//! computes `now_monotonic - (now_realtime - stamp)`. Only the difference of two realtime
//! readings taken microseconds to milliseconds apart enters the result, so a realtime step that
//! happened before the frame arrived, or after it was read, does not shift it. A step that falls
//! between the kernel's stamp and the read does shift that one frame (forward steps make it look
//! older, backward steps are clamped to "now"); the SocketCAN shell additionally clamps its stamps
//! to be non-decreasing.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::SystemTime;

use canopen::{Duration, Instant};

/// A source of the core's [`Instant`].
pub trait Clock {
    /// The current time in this clock's epoch.
    fn now(&self) -> Instant;
}

impl<C: Clock + ?Sized> Clock for &C {
    fn now(&self) -> Instant {
        (**self).now()
    }
}

/// `CLOCK_MONOTONIC`, in microseconds since an epoch captured once.
///
/// `Copy`: hand the same value to the RT thread, the SocketCAN bus and anything else that must
/// agree on what an [`Instant`] means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MonotonicClock {
    epoch: std::time::Instant,
}

impl MonotonicClock {
    /// The current time: `CLOCK_MONOTONIC` minus the epoch.
    pub fn now(&self) -> Instant {
        self.from_std(std::time::Instant::now())
    }

    /// A clock whose epoch ([`Instant::ZERO`]) is this moment.
    pub fn new() -> Self {
        Self {
            epoch: std::time::Instant::now(),
        }
    }

    /// A clock with the given epoch, to share an epoch captured elsewhere.
    pub const fn with_epoch(epoch: std::time::Instant) -> Self {
        Self { epoch }
    }

    /// The `std` instant that is [`Instant::ZERO`] on this clock.
    pub const fn epoch(&self) -> std::time::Instant {
        self.epoch
    }

    /// The `std` instant (`CLOCK_MONOTONIC`) for a core instant, to arm an OS timer.
    pub fn to_std(&self, t: Instant) -> std::time::Instant {
        self.epoch + std::time::Duration::from_micros(t.as_micros())
    }

    /// The core instant for a `std` instant; instants before the epoch saturate to zero.
    pub fn from_std(&self, t: std::time::Instant) -> Instant {
        let d = t.saturating_duration_since(self.epoch);
        Instant::from_micros(u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
    }

    /// Maps a `CLOCK_REALTIME` stamp (such as a kernel `SO_TIMESTAMPNS` receive time) into this
    /// clock, by its age: `now - (SystemTime::now() - stamp)`. A stamp "in the future" (the
    /// realtime clock stepped back since) maps to now. See the [module docs](self).
    pub fn from_system_time(&self, stamp: SystemTime) -> Instant {
        let now_mono = self.now();
        let age = SystemTime::now().duration_since(stamp).unwrap_or_default();
        let age = Duration::from_micros(u64::try_from(age.as_micros()).unwrap_or(u64::MAX));
        Instant::from_micros(now_mono.as_micros().saturating_sub(age.as_micros()))
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Instant {
        MonotonicClock::now(self)
    }
}

/// A virtual clock the caller moves: lockstep simulation, replay, tests.
///
/// Cloning gives another handle to the same time. Time never goes backwards: [`set`](Self::set)
/// to an earlier instant is ignored.
#[derive(Debug, Clone, Default)]
pub struct VirtualClock {
    micros: Arc<AtomicU64>,
}

impl VirtualClock {
    /// A clock starting at `start`.
    pub fn new(start: Instant) -> Self {
        Self {
            micros: Arc::new(AtomicU64::new(start.as_micros())),
        }
    }

    /// The current virtual time.
    pub fn now(&self) -> Instant {
        Instant::from_micros(self.micros.load(Ordering::Acquire))
    }

    /// Moves the clock to `t`; an instant earlier than now is ignored. Returns the new now.
    pub fn set(&self, t: Instant) -> Instant {
        let prev = self.micros.fetch_max(t.as_micros(), Ordering::AcqRel);
        Instant::from_micros(prev.max(t.as_micros()))
    }

    /// Moves the clock forward by `d` (saturating). Returns the new now.
    pub fn advance(&self, d: Duration) -> Instant {
        let mut cur = self.micros.load(Ordering::Acquire);
        loop {
            let next = cur.saturating_add(d.as_micros());
            match self
                .micros
                .compare_exchange_weak(cur, next, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => return Instant::from_micros(next),
                Err(actual) => cur = actual,
            }
        }
    }
}

impl Clock for VirtualClock {
    fn now(&self) -> Instant {
        VirtualClock::now(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn virtual_clock_is_shared_and_monotonic() {
        let a = VirtualClock::new(Instant::from_millis(1));
        let b = a.clone();
        assert_eq!(b.advance(Duration::from_micros(500)).as_micros(), 1500);
        assert_eq!(a.now().as_micros(), 1500);
        assert_eq!(
            a.set(Instant::from_millis(1)).as_micros(),
            1500,
            "never backwards"
        );
        assert_eq!(a.set(Instant::from_millis(3)).as_micros(), 3000);
    }

    #[test]
    fn monotonic_mapping_round_trips_and_maps_wall_time_by_age() {
        let clock = MonotonicClock::new();
        let t = Instant::from_micros(123_456);
        assert_eq!(clock.from_std(clock.to_std(t)), t);
        std::thread::sleep(std::time::Duration::from_millis(5));
        let now = clock.now();
        let stamp = SystemTime::now() - std::time::Duration::from_millis(2);
        let mapped = clock.from_system_time(stamp);
        let age = now.as_micros().saturating_sub(mapped.as_micros());
        // 2 ms old, give or take scheduling noise.
        assert!((1_500..50_000).contains(&age), "age {age} us");
        let future = SystemTime::now() + std::time::Duration::from_secs(10);
        assert!(
            clock.from_system_time(future) >= now,
            "future stamps clamp to now"
        );
    }
}
