//! The recorded frames onto a bus at their recorded timing, like `canplayer`.
//!
//! Frame i goes out at `start + (t_i - t_0) / speed` on the bus's own clock, `start` being
//! the bus's time when playback begins. Each wait is computed from that absolute instant, so
//! the time a send or a wake-up takes never accumulates: a late frame is sent at once and
//! the next one is on time again.

use canbus::Bus;
use canopen::{Duration, Instant};
use serde::Serialize;

use runlog::{Direction, TracedFrame};

use super::ReplayError;

/// Which recorded frames to play.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameSelection {
    /// What the gateway sent (SYNC, RPDOs, NMT, SDO requests, heartbeat): to drive drives or
    /// hil-sim as the gateway did.
    #[default]
    Tx,
    /// What the gateway received: to feed a gateway (or a monitor) what the drives said.
    Rx,
    /// Both directions, in recorded order.
    All,
}

/// A frame selection other than `tx`, `rx` or `all`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "`{given}` is no frame selection: use tx (what the gateway sent), rx (what it received) or all"
)]
pub struct UnknownSelection {
    /// What was given.
    pub given: String,
}

impl std::str::FromStr for FrameSelection {
    type Err = UnknownSelection;
    fn from_str(s: &str) -> Result<Self, UnknownSelection> {
        match s {
            "tx" => Ok(FrameSelection::Tx),
            "rx" => Ok(FrameSelection::Rx),
            "all" => Ok(FrameSelection::All),
            _ => Err(UnknownSelection {
                given: s.to_string(),
            }),
        }
    }
}

impl FrameSelection {
    fn takes(self, dir: Direction) -> bool {
        match self {
            FrameSelection::Tx => dir == Direction::Tx,
            FrameSelection::Rx => dir == Direction::Rx,
            FrameSelection::All => true,
        }
    }
}

/// How to play.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaybackOptions {
    /// Time scale: 2 plays twice as fast, 0.5 at half speed. Finite and positive.
    pub speed: f64,
    pub frames: FrameSelection,
}

impl Default for PlaybackOptions {
    fn default() -> Self {
        PlaybackOptions {
            speed: 1.0,
            frames: FrameSelection::Tx,
        }
    }
}

/// What a playback did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PlaybackStats {
    pub frames: u64,
    /// Recorded span of the frames played (us).
    pub recorded_span_us: u64,
    /// Bus time from the first send to the last (us).
    pub played_span_us: u64,
    /// Worst lateness of a send against its scheduled instant (us).
    pub worst_late_us: u64,
}

/// Plays the `options.frames` of `frames` (in recorded order) onto `bus`.
pub fn play<B: Bus>(
    frames: &[TracedFrame],
    bus: &mut B,
    options: &PlaybackOptions,
) -> Result<PlaybackStats, ReplayError> {
    let speed = options.speed;
    let mut stats = PlaybackStats {
        frames: 0,
        recorded_span_us: 0,
        played_span_us: 0,
        worst_late_us: 0,
    };
    // A frame the bus refused when it was recorded (`"sent": false`) never was on the wire.
    let mut selected = frames
        .iter()
        .filter(|f| f.on_wire() && options.frames.takes(f.dir));
    let Some(first) = selected.next() else {
        return Ok(stats);
    };
    let t0 = first.at;
    let start = bus.now();
    let mut first_sent = None;
    let mut last_sent = start;
    for f in std::iter::once(first).chain(selected) {
        let offset_us = f.at.saturating_duration_since(t0).as_micros();
        stats.recorded_span_us = offset_us;
        let due = start + Duration::from_micros((offset_us as f64 / speed).round() as u64);
        wait_until(bus, due);
        let now = bus.now();
        stats.worst_late_us = stats
            .worst_late_us
            .max(now.saturating_duration_since(due).as_micros());
        bus.send(&f.frame)?;
        first_sent.get_or_insert(now);
        last_sent = now;
        stats.frames += 1;
    }
    stats.played_span_us = last_sent
        .saturating_duration_since(first_sent.unwrap_or(start))
        .as_micros();
    Ok(stats)
}

/// Sleeps until the bus's clock reaches `due` (never returns before it).
fn wait_until<B: Bus>(bus: &B, due: Instant) {
    loop {
        let now = bus.now();
        if now >= due {
            return;
        }
        let left = due.saturating_duration_since(now).as_micros();
        std::thread::sleep(std::time::Duration::from_micros(left));
    }
}
