//! Plays a candump log back as a [`Bus`], for replay tests.
//!
//! Every log line becomes a frame the bus delivers at the line's (rebased) time, or a bus-state
//! event for an error-frame line. Optionally some lines are *expected transmissions* instead
//! ([`Expect`]): they are not delivered, and the frames the code under test sends must match
//! them one by one, byte for byte, in order ([`BusError::ReplayMismatch`] otherwise). A received
//! line that comes after an expected transmission in the log is held back until that
//! transmission has been made, so a request/response exchange replays in lockstep.
//!
//! # Time
//!
//! The first line maps to [`ReplayConfig::start_at`]; the others keep their spacing.
//! With [`Pacing::Virtual`] the bus's clock is virtual and owned by the replay: `recv(Some(d))`
//! delivers the next line if it falls within `d` of now (moving now to it), else moves now by
//! `d` and returns `Ok(None)` — as if it had waited — and `recv(None)` jumps straight to the
//! next line. A gateway loop that computes its `recv` timeout from its next deadline therefore
//! sees exactly the log's timing, with no wall-clock sleep. With [`Pacing::RealTime`] lines are
//! delivered at their time on a [`MonotonicClock`], sleeping in between.

use std::collections::VecDeque;
use std::io::BufRead;

use canopen::{Duration, Frame, Instant};

use crate::bus::{Bus, BusError, BusStats, Received};
use crate::candump::{Direction, LogEntry, LogError, LogFrame, LogReader};
use crate::clock::MonotonicClock;
use crate::event::BusEvent;
use crate::filter::{Filter, matches_any};

/// Which log lines are transmissions the code under test must make.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Expect {
    /// None: every line is delivered, sends are accepted and kept ([`ReplayBus::sent`]).
    #[default]
    Nothing,
    /// Lines marked ` T` (`candump -L -x`, or [`Recorder`](crate::Recorder) output).
    MarkedTx,
    /// Lines whose frame these filters pass (e.g. the master's NMT, SYNC, RPDO and SDO
    /// request COB-IDs).
    Matching(Vec<Filter>),
}

/// How replay time passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pacing {
    /// Virtual time owned by the replay (see the [module docs](self)).
    #[default]
    Virtual,
    /// Lines are delivered at their time on this clock.
    RealTime(MonotonicClock),
}

/// How to replay a log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplayConfig {
    /// What the first line's timestamp maps to. With [`Pacing::RealTime`] this is ignored and
    /// the first line maps to the clock's time at construction.
    pub start_at: Instant,
    /// Only lines of this interface are replayed (`None`: all).
    pub iface: Option<String>,
    pub expect: Expect,
    pub pacing: Pacing,
}

#[derive(Debug, Clone, Copy)]
struct Item {
    line: usize,
    at: Instant,
    frame: LogFrame,
    ours: bool,
}

/// A [`Bus`] that plays a log back; see the [module docs](self).
#[derive(Debug)]
pub struct ReplayBus {
    items: Vec<Item>,
    /// Next line to consider for delivery.
    rx_pos: usize,
    /// Next expected transmission (index into `items`), if any is left.
    tx_next: Option<usize>,
    pacing: Pacing,
    now: Instant,
    events: VecDeque<BusEvent>,
    stats: BusStats,
    sent: Vec<(Instant, Frame)>,
    /// `Expect::Nothing`: sends are accepted and kept.
    keep_sent: bool,
}

impl ReplayBus {
    /// Reads a whole log (line numbers are the file's).
    pub fn from_reader<R: BufRead>(input: R, cfg: ReplayConfig) -> Result<Self, LogError> {
        let mut reader = LogReader::new(input);
        let mut lines = Vec::new();
        while let Some(entry) = reader.next() {
            lines.push((reader.line(), entry?));
        }
        Ok(Self::build(lines, cfg))
    }

    /// From entries already read; line numbers are their positions (1-based).
    pub fn from_entries(entries: Vec<LogEntry>, cfg: ReplayConfig) -> Self {
        Self::build(
            entries
                .into_iter()
                .enumerate()
                .map(|(i, e)| (i + 1, e))
                .collect(),
            cfg,
        )
    }

    fn build(lines: Vec<(usize, LogEntry)>, cfg: ReplayConfig) -> Self {
        let start = match cfg.pacing {
            Pacing::Virtual => cfg.start_at,
            Pacing::RealTime(clock) => clock.now(),
        };
        let lines: Vec<_> = lines
            .into_iter()
            .filter(|(_, e)| cfg.iface.as_ref().is_none_or(|i| *i == e.iface))
            .collect();
        let first = lines.first().map_or(Instant::ZERO, |(_, e)| e.at);
        let items: Vec<Item> = lines
            .into_iter()
            .map(|(line, e)| {
                let ours = match (&cfg.expect, e.frame) {
                    (_, LogFrame::Error(_)) | (Expect::Nothing, _) => false,
                    (Expect::MarkedTx, _) => e.direction == Some(Direction::Tx),
                    (Expect::Matching(filters), LogFrame::Frame(f)) => matches_any(filters, &f),
                };
                Item {
                    line,
                    at: start + (e.at - first),
                    frame: e.frame,
                    ours,
                }
            })
            .collect();
        let tx_next = items.iter().position(|i| i.ours);
        let keep_sent = matches!(cfg.expect, Expect::Nothing);
        Self {
            items,
            rx_pos: 0,
            tx_next,
            pacing: cfg.pacing,
            now: start,
            events: VecDeque::new(),
            stats: BusStats::default(),
            sent: Vec::new(),
            keep_sent,
        }
    }

    /// Every line delivered and every expected transmission made.
    pub fn is_finished(&self) -> bool {
        self.tx_next.is_none() && self.next_rx().is_none()
    }

    /// Expected transmissions not yet made.
    pub fn remaining_expected(&self) -> usize {
        self.tx_next
            .map_or(0, |t| self.items[t..].iter().filter(|i| i.ours).count())
    }

    /// The log line of the next expected transmission and its frame.
    pub fn next_expected(&self) -> Option<(usize, Frame)> {
        let item = self.items[self.tx_next?];
        match item.frame {
            LogFrame::Frame(f) => Some((item.line, f)),
            LogFrame::Error(_) => None,
        }
    }

    /// Frames sent with [`Expect::Nothing`], stamped with the replay time they were sent at.
    pub fn sent(&self) -> &[(Instant, Frame)] {
        &self.sent
    }

    /// Index of the next line to deliver, skipping expected transmissions; `None` at the end.
    fn next_rx(&self) -> Option<usize> {
        (self.rx_pos..self.items.len()).find(|&i| !self.items[i].ours)
    }

    fn current_now(&self) -> Instant {
        match self.pacing {
            Pacing::Virtual => self.now,
            Pacing::RealTime(clock) => clock.now(),
        }
    }

    /// Lets `d` pass (virtual: moves the clock; real time: sleeps).
    fn pass(&mut self, d: Option<Duration>) {
        match self.pacing {
            Pacing::Virtual => {
                if let Some(d) = d {
                    self.now += d;
                }
            }
            Pacing::RealTime(_) => {
                if let Some(d) = d {
                    std::thread::sleep(std::time::Duration::from_micros(d.as_micros()));
                }
            }
        }
    }
}

impl Bus for ReplayBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let now = self.current_now();
        if self.keep_sent {
            self.stats.tx += 1;
            self.sent.push((now, *frame));
            return Ok(());
        }
        let Some(t) = self.tx_next else {
            return Err(BusError::ReplayUnexpected { sent: *frame });
        };
        let item = self.items[t];
        let LogFrame::Frame(expected) = item.frame else {
            return Err(BusError::ReplayUnexpected { sent: *frame });
        };
        if expected != *frame {
            return Err(BusError::ReplayMismatch {
                line: item.line,
                expected,
                sent: *frame,
            });
        }
        self.tx_next = (t + 1..self.items.len()).find(|&i| self.items[i].ours);
        self.stats.tx += 1;
        if matches!(self.pacing, Pacing::Virtual) {
            self.now = self.now.max(item.at);
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Received>, BusError> {
        let now = self.current_now();
        let blocked_by_tx = |i: usize| self.tx_next.is_some_and(|t| t < i);
        let Some(i) = self.next_rx().filter(|&i| !blocked_by_tx(i)) else {
            // End of log, or waiting for the code under test to send: time passes.
            self.pass(timeout);
            return Ok(None);
        };
        let item = self.items[i];
        let wait = item.at.saturating_duration_since(now);
        if timeout.is_some_and(|t| t < wait) {
            self.pass(timeout);
            return Ok(None);
        }
        match self.pacing {
            Pacing::Virtual => self.now = self.now.max(item.at),
            Pacing::RealTime(_) => self.pass(Some(wait)),
        }
        self.rx_pos = i + 1;
        match item.frame {
            LogFrame::Frame(frame) => {
                self.stats.rx += 1;
                Ok(Some(Received { at: item.at, frame }))
            }
            LogFrame::Error(ef) => {
                // Returned as an event: `Ok(None)` tells the caller to drain it.
                self.stats.error_frames += 1;
                self.events
                    .push_back(BusEvent::from_error_frame(item.at, ef));
                Ok(None)
            }
        }
    }

    fn poll_event(&mut self) -> Option<BusEvent> {
        self.events.pop_front()
    }

    fn now(&self) -> Instant {
        self.current_now()
    }

    fn stats(&self) -> BusStats {
        self.stats
    }
}
