//! The recorded frames onto a bus at their recorded timing, like `canplayer`.
//!
//! Frame i goes out at `start + (t_i - t_0) / speed` on the bus's own clock, `start` being
//! the bus's time when playback begins. Each wait is computed from that absolute instant, so
//! the time a send or a wake-up takes never accumulates: a late frame is sent at once and
//! the next one is on time again.
//!
//! A log of several buses (`/can/frames` with `bus`) plays each frame onto the bus it was on
//! when `bus` is a [`canbus::BusSet`] of as many buses ([`Bus::send_on`]); a frame without a
//! bus (one sent to every bus) goes on all of them, and on a single bus everything goes on it.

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
        bus.send_on(f.bus, &f.frame)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use canbus::{BusSet, Filter, MemoryBus, MonotonicClock, Routes};
    use canopen::{CanId, Frame};

    #[test]
    fn a_two_bus_log_plays_each_frame_onto_its_bus_and_a_frame_sent_to_all_onto_both() {
        let hub = MemoryBus::realtime(MonotonicClock::new());
        let player = hub.endpoint_on_segments(0b11, vec![Filter::ALL], false);
        let mut set = BusSet::new(player, Routes::new(2).unwrap(), Duration::ZERO).unwrap();
        let mut a = hub.endpoint_on(0);
        let mut b = hub.endpoint_on(1);
        let f = |id: u16, bus: Option<u8>| TracedFrame {
            at: Instant::ZERO,
            dir: Direction::Tx,
            frame: Frame::new(CanId::std(id), &[]).unwrap(),
            bus,
            not_sent: None,
        };
        let frames = [f(0x080, None), f(0x201, Some(0)), f(0x203, Some(1))];
        let stats = play(&frames, &mut set, &PlaybackOptions::default()).unwrap();
        assert_eq!(stats.frames, 3);
        let ids = |e: &mut canbus::MemoryEndpoint| {
            let mut v = Vec::new();
            while let Some(r) = e.try_recv().unwrap() {
                v.push(r.frame.id().raw());
            }
            v
        };
        assert_eq!(ids(&mut a), vec![0x080, 0x201]);
        assert_eq!(ids(&mut b), vec![0x080, 0x203]);
    }
}
