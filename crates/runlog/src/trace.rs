//! The gateway's trace: every frame it sent or received and every other call made on it, in
//! the order they happened, with the exact `now` each got.
//!
//! One vocabulary for the three places that deal in it: the harnesses (lockstep and real
//! time) emit a [`TraceItem`] per frame and per call; the run sink logs them (`/can/frames`
//! as [`FrameRecord`], `/gateway/calls` as [`CallRecord`], placed among the frames by
//! `frames_before`); replay reads them back ([`FrameRecord::traced`]) and makes the same
//! calls on a fresh gateway.

use canopen::{Direction, Frame, Instant};

use crate::record::Call;
#[cfg(doc)]
use crate::record::{CallRecord, FrameRecord};

/// A frame the gateway sent (when it was polled out) or received (with the `now` passed to
/// `handle_frame`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TracedFrame {
    /// When it was received, or handed to the bus.
    pub at: Instant,
    /// Sent ([`Direction::Tx`]) or received ([`Direction::Rx`]) by the gateway.
    pub dir: Direction,
    /// The frame.
    pub frame: Frame,
    /// A frame the gateway sent that the bus refused (`None`: sent, or received). Logged on
    /// `/can/frames` as `"sent": false` with the errno; replay does not expect it on the wire.
    pub not_sent: Option<NotSent>,
    /// The bus it was on (index in `[[canopen.bus]]`); `None`: every bus of the run (the only
    /// one, or all of them for a frame the gateway sent to all).
    pub bus: Option<u8>,
}

impl TracedFrame {
    /// A frame sent or received (as the bus took it).
    pub const fn new(at: Instant, dir: Direction, frame: Frame) -> Self {
        TracedFrame {
            at,
            dir,
            frame,
            not_sent: None,
            bus: None,
        }
    }

    /// Whether the frame went on the wire (received, or accepted by the bus).
    pub const fn on_wire(&self) -> bool {
        self.not_sent.is_none()
    }
}

/// Why a frame the gateway polled out did not go on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NotSent {
    /// The OS error of the refused send (`ENOBUFS` 105, `ENETDOWN` 100, ...); `None` when the
    /// bus gave none (a simulated bus-off).
    pub errno: Option<i32>,
}

/// One item of the gateway's trace: a frame or a call, in the order they happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TraceItem {
    /// A frame: received (an input of the gateway) or sent (a point where the shell drained
    /// the gateway's transmissions).
    Frame(TracedFrame),
    /// A call on the gateway other than a received frame, with the `now` it got.
    Call {
        /// The `now` passed to the call.
        at: Instant,
        /// Which call.
        call: Call,
    },
}

impl TraceItem {
    /// When it happened.
    pub const fn at(&self) -> Instant {
        match self {
            TraceItem::Frame(f) => f.at,
            TraceItem::Call { at, .. } => *at,
        }
    }
}

impl From<TracedFrame> for TraceItem {
    fn from(f: TracedFrame) -> TraceItem {
        TraceItem::Frame(f)
    }
}
