//! The SYNC service (CiA 301, 7.2.5; objects 0x1005 COB-ID, 0x1006 communication cycle
//! period, 0x1007 synchronous window length, 0x1019 synchronous counter overflow value).

use heapless::Deque;

use crate::frame::{CanId, Frame};
use crate::time::{Duration, Instant};
use crate::timer::{TimerKind, TimerTable, push_evicting};
use crate::wire::sync::{MAX_COUNTER, ParseError, SyncRepr};

pub use crate::wire::sync::DEFAULT_COB_ID;

/// Why a SYNC configuration is invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SyncConfigError {
    #[error(
        "SYNC counter overflow {value} is invalid: 0 (no counter) or 2 to 240 (CiA 301 0x1019)"
    )]
    CounterOverflow { value: u8 },
    #[error("the communication cycle period (0x1006) must be above zero to produce SYNC")]
    ZeroPeriod,
}

fn check_overflow(value: u8) -> Result<u8, SyncConfigError> {
    if value == 0 || (2..=MAX_COUNTER).contains(&value) {
        Ok(value)
    } else {
        Err(SyncConfigError::CounterOverflow { value })
    }
}

/// The counter that follows `counter`: 1 ..= `overflow`, then 1 again (CiA 301, 7.2.5.2.1).
pub const fn next_counter(counter: u8, overflow: u8) -> u8 {
    if counter >= overflow { 1 } else { counter + 1 }
}

/// What the SYNC producer reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SyncProducerEvent {
    /// `handle_timeout` came more than one period late: `missed` SYNCs were never sent (the
    /// counter skips none; the next SYNC carries the next value).
    Late { missed: u64 },
}

/// Produces SYNC every communication cycle period.
///
/// The first SYNC is due at the `now` given to [`start`](Self::start). The schedule is
/// drift-free (each deadline is the previous one plus the period); a late `handle_timeout`
/// sends one SYNC and reports [`SyncProducerEvent::Late`] for the cycles it skipped.
///
/// Method kinds:
/// - inputs: [`handle_timeout`](Self::handle_timeout);
/// - mutators: [`start`](Self::start), [`stop`](Self::stop), [`set_period`](Self::set_period),
///   [`reset_counter`](Self::reset_counter);
/// - outputs, in this order: [`poll_transmit`](Self::poll_transmit),
///   [`poll_timeout`](Self::poll_timeout), [`poll_event`](Self::poll_event);
/// - getters: [`period`](Self::period), [`next_counter`](Self::next_counter).
#[derive(Debug, Clone)]
pub struct SyncProducer {
    cob_id: CanId,
    period: Duration,
    overflow: u8,
    counter: u8,
    next: Option<Instant>,
    tx: Deque<Frame, 2>,
    events: Deque<SyncProducerEvent, 2>,
}

impl SyncProducer {
    /// A stopped producer on `cob_id` with period `period` (0x1006) and counter overflow
    /// `overflow` (0x1019; 0 = SYNC without counter).
    pub fn new(cob_id: CanId, period: Duration, overflow: u8) -> Result<Self, SyncConfigError> {
        if period.is_zero() {
            return Err(SyncConfigError::ZeroPeriod);
        }
        Ok(Self {
            cob_id,
            period,
            overflow: check_overflow(overflow)?,
            counter: 1,
            next: None,
            tx: Deque::new(),
            events: Deque::new(),
        })
    }

    /// Start producing; the first SYNC is due at `now` and carries counter 1.
    pub fn start(&mut self, now: Instant) {
        self.counter = 1;
        self.next = Some(now);
    }

    pub fn stop(&mut self) {
        self.next = None;
    }

    pub fn is_running(&self) -> bool {
        self.next.is_some()
    }

    /// A new cycle period; the next SYNC is due one new period after `now`.
    pub fn set_period(&mut self, now: Instant, period: Duration) -> Result<(), SyncConfigError> {
        if period.is_zero() {
            return Err(SyncConfigError::ZeroPeriod);
        }
        self.period = period;
        if self.next.is_some() {
            self.next = Some(now + period);
        }
        Ok(())
    }

    /// The next SYNC carries counter 1 again (CiA 301 restarts the counter, for instance,
    /// when the NMT state changes).
    pub fn reset_counter(&mut self) {
        self.counter = 1;
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    /// The counter the next SYNC carries; `None` without a counter.
    pub fn next_counter(&self) -> Option<u8> {
        (self.overflow > 0).then_some(self.counter)
    }

    /// Send the SYNC that is due.
    pub fn handle_timeout(&mut self, now: Instant) {
        let Some(due) = self.next else { return };
        if due > now {
            return;
        }
        let counter = self.next_counter();
        if counter.is_some() {
            self.counter = next_counter(self.counter, self.overflow);
        }
        push_evicting(
            &mut self.tx,
            SyncRepr { counter }.emit_with_cob_id(self.cob_id),
        );
        let mut next = due + self.period;
        if next <= now {
            let period = self.period.as_micros();
            let missed = (now - next).as_micros() / period + 1;
            next += Duration::from_micros(missed.saturating_mul(period));
            push_evicting(&mut self.events, SyncProducerEvent::Late { missed });
        }
        self.next = Some(next);
    }

    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }

    pub fn poll_timeout(&self) -> Option<Instant> {
        self.next
    }

    pub fn poll_event(&mut self) -> Option<SyncProducerEvent> {
        self.events.pop_front()
    }
}

/// Configuration of a SYNC consumer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncConsumerConfig {
    /// 0x1005 COB-ID.
    pub cob_id: CanId,
    /// 0x1006 communication cycle period; `None` (0 in the object) disables missed-SYNC
    /// detection.
    pub period: Option<Duration>,
    /// 0x1007 synchronous window length; `None` (0) means no window.
    pub window: Option<Duration>,
    /// 0x1019 counter overflow value; 0 = SYNC without counter.
    pub overflow: u8,
}

impl Default for SyncConsumerConfig {
    fn default() -> Self {
        Self {
            cob_id: DEFAULT_COB_ID,
            period: None,
            window: None,
            overflow: 0,
        }
    }
}

impl SyncConsumerConfig {
    /// How late a SYNC may be before it counts as missed: the window when one is set
    /// (CiA 301 requires it to be shorter than the period), else half a period.
    pub fn tolerance(&self) -> Duration {
        match (self.window, self.period) {
            (Some(w), _) if !w.is_zero() => w,
            (_, Some(p)) => Duration::from_micros(p.as_micros() / 2),
            _ => Duration::ZERO,
        }
    }
}

/// What the SYNC consumer observed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SyncConsumerEvent {
    /// A SYNC arrived: apply synchronous RPDOs, sample synchronous TPDOs.
    Sync { counter: Option<u8> },
    /// The counter is not the one that follows the previous SYNC's (SYNCs were lost or the
    /// producer restarted). The consumer resynchronises on `received`.
    CounterMismatch { expected: u8, received: u8 },
    /// No SYNC within period + tolerance of the last one; repeated every further period.
    Missed { consecutive: u32 },
    /// The synchronous window (0x1007) after the last SYNC has elapsed: synchronous PDOs not
    /// yet sent must be dropped.
    WindowClosed,
    /// A SYNC with (`actual` = 1) or without (`actual` = 0) a counter where the configuration
    /// says otherwise; a device reports EMCY 0x8240 (unexpected SYNC data length).
    UnexpectedLength { expected: u8, actual: u8 },
    /// A frame on the SYNC COB-ID that is no valid SYNC (dropped), or a counter above the
    /// configured overflow (`CounterOutOfRange`; that SYNC is still processed).
    Invalid { error: ParseError },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SyncTimer {
    Missed,
    Window,
}

impl TimerKind for SyncTimer {
    const ALL: &'static [Self] = &[SyncTimer::Missed, SyncTimer::Window];
    fn index(self) -> usize {
        self as usize
    }
}

/// Consumes SYNC: counter tracking, missed-SYNC detection and the synchronous window.
///
/// Method kinds:
/// - inputs: [`handle_frame`](Self::handle_frame), [`handle_timeout`](Self::handle_timeout);
/// - mutators: [`reconfigure`](Self::reconfigure);
/// - outputs, in this order: [`poll_timeout`](Self::poll_timeout),
///   [`poll_event`](Self::poll_event) (the consumer sends nothing);
/// - getters: [`last_sync`](Self::last_sync), [`in_window`](Self::in_window),
///   [`config`](Self::config).
#[derive(Debug, Clone)]
pub struct SyncConsumer {
    config: SyncConsumerConfig,
    last: Option<Instant>,
    expected: Option<u8>,
    consecutive_missed: u32,
    timers: TimerTable<SyncTimer, 2>,
    events: Deque<SyncConsumerEvent, 8>,
}

impl SyncConsumer {
    pub fn new(config: SyncConsumerConfig) -> Result<Self, SyncConfigError> {
        check_overflow(config.overflow)?;
        Ok(Self {
            config,
            last: None,
            expected: None,
            consecutive_missed: 0,
            timers: TimerTable::new(),
            events: Deque::new(),
        })
    }

    /// Replace the configuration; monitoring restarts with the next SYNC.
    pub fn reconfigure(&mut self, config: SyncConsumerConfig) -> Result<(), SyncConfigError> {
        *self = Self::new(config)?;
        Ok(())
    }

    pub fn config(&self) -> &SyncConsumerConfig {
        &self.config
    }

    /// When the last SYNC arrived.
    pub fn last_sync(&self) -> Option<Instant> {
        self.last
    }

    /// Whether `now` is inside the synchronous window of the last SYNC (always true without
    /// a window once a SYNC has arrived).
    pub fn in_window(&self, now: Instant) -> bool {
        match (self.last, self.config.window) {
            (None, _) => false,
            (Some(last), Some(w)) if !w.is_zero() => now < last + w,
            _ => true,
        }
    }

    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) {
        if frame.id() != self.config.cob_id {
            return;
        }
        let sync = match SyncRepr::parse_with_cob_id(frame, self.config.cob_id) {
            Ok(sync) => sync,
            Err(error) => {
                let event = match error {
                    ParseError::Length { actual } => SyncConsumerEvent::UnexpectedLength {
                        expected: u8::from(self.config.overflow > 0),
                        actual: actual.min(8) as u8,
                    },
                    error => SyncConsumerEvent::Invalid { error },
                };
                push_evicting(&mut self.events, event);
                return;
            }
        };
        let wants_counter = self.config.overflow > 0;
        if sync.counter.is_some() != wants_counter {
            push_evicting(
                &mut self.events,
                SyncConsumerEvent::UnexpectedLength {
                    expected: u8::from(wants_counter),
                    actual: u8::from(sync.counter.is_some()),
                },
            );
        }
        if let (Some(received), true) = (sync.counter, wants_counter) {
            if received > self.config.overflow {
                push_evicting(
                    &mut self.events,
                    SyncConsumerEvent::Invalid {
                        error: ParseError::CounterOutOfRange { counter: received },
                    },
                );
            } else if let Some(expected) = self.expected
                && expected != received
            {
                push_evicting(
                    &mut self.events,
                    SyncConsumerEvent::CounterMismatch { expected, received },
                );
            }
            self.expected = Some(next_counter(received, self.config.overflow));
        }
        self.last = Some(now);
        self.consecutive_missed = 0;
        match self.config.period {
            Some(p) if !p.is_zero() => {
                self.timers
                    .set(SyncTimer::Missed, now + p + self.config.tolerance());
            }
            _ => self.timers.stop(SyncTimer::Missed),
        }
        match self.config.window {
            Some(w) if !w.is_zero() => self.timers.set(SyncTimer::Window, now + w),
            _ => self.timers.stop(SyncTimer::Window),
        }
        push_evicting(
            &mut self.events,
            SyncConsumerEvent::Sync {
                counter: sync.counter,
            },
        );
    }

    pub fn handle_timeout(&mut self, now: Instant) {
        if self.timers.take_if_expired(SyncTimer::Window, now) {
            push_evicting(&mut self.events, SyncConsumerEvent::WindowClosed);
        }
        if let Some(due) = self.timers.get(SyncTimer::Missed)
            && due <= now
        {
            self.consecutive_missed = self.consecutive_missed.saturating_add(1);
            push_evicting(
                &mut self.events,
                SyncConsumerEvent::Missed {
                    consecutive: self.consecutive_missed,
                },
            );
            let period = self.config.period.unwrap_or(Duration::ZERO);
            let mut next = due + period;
            if next <= now {
                next = now + period;
            }
            self.timers.set(SyncTimer::Missed, next);
        }
    }

    pub fn poll_timeout(&self) -> Option<Instant> {
        self.timers.next()
    }

    pub fn poll_event(&mut self) -> Option<SyncConsumerEvent> {
        self.events.pop_front()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counter_restarts_at_one_after_overflow() {
        assert_eq!(next_counter(1, 3), 2);
        assert_eq!(next_counter(3, 3), 1);
        assert_eq!(next_counter(240, 240), 1);
    }

    #[test]
    fn overflow_values_are_checked() {
        assert!(SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(1), 1).is_err());
        assert!(SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(1), 241).is_err());
        assert!(SyncProducer::new(DEFAULT_COB_ID, Duration::ZERO, 0).is_err());
        assert!(SyncProducer::new(DEFAULT_COB_ID, Duration::from_millis(1), 2).is_ok());
    }
}
