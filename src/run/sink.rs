//! Where a run's frames and events go: the MCAP log (records through the wait-free producer),
//! the summary figures, and each event as a `tracing` event (target [`RUN_EVENTS`]: shown on
//! stderr as `-v`/`RUST_LOG` choose; quiet runs, the campaign's and replay's, at debug).

use canopen::{Frame, Instant};
use mechanism::Pose;
use runlog::{
    Call, CallRecord, ChainRecord, CycleTiming, Direction, DriveMode as LogMode, FrameRecord,
    Level, LogProducer, PoseRecord, PoseSource, Record,
};

use super::summary::SummaryBuilder;
use super::timing::TimingBuilder;
use crate::diag::{RUN_EVENTS, RunClock};
use crate::gateway::{CycleRecord, GatewayEvent, Outcome};
use crate::harness::realtime::{LoopTiming, RtEvent};

/// A run event as a `tracing` event of target [`RUN_EVENTS`], with its run time `t_us` and
/// its `code`; at `$level`, or at debug in a quiet run.
macro_rules! diag {
    ($quiet:expr, $level:ident, $t_us:expr, $code:expr, $($rest:tt)+) => {
        if $quiet {
            tracing::debug!(target: RUN_EVENTS, t_us = $t_us, code = $code, $($rest)+)
        } else {
            tracing::event!(target: RUN_EVENTS, tracing::Level::$level, t_us = $t_us, code = $code, $($rest)+)
        }
    };
}

/// Event code of "the real-time trace queue dropped items": the log misses frames or calls,
/// so the run cannot be replayed exactly (docs/mcap.md).
pub const TRACE_GAP_CODE: u16 = 30;

/// Collects a run.
#[derive(Debug)]
pub struct RunSink {
    log: Option<LogProducer>,
    pub summary: SummaryBuilder,
    /// The real-time loop's timing of each cycle (paced runs; empty in lockstep).
    pub timing: TimingBuilder,
    pub outcome: Option<Outcome>,
    quiet: bool,
    /// Frame records offered to the log so far (`frames_before` of the next call).
    frames: u64,
    /// Wait for room in a full log queue instead of dropping (no real-time thread pushes).
    wait_when_full: bool,
    /// Frame counter of the last vision sample logged on `/pose/measured`.
    last_vision_frame: Option<u16>,
    /// TX frames the bus refused (logged `"sent": false`).
    pub tx_not_sent: u64,
    /// When the last not-sent warning went to `/events` (at most one a second).
    not_sent_warned_at: Option<Instant>,
    /// The loop's timing of the cycle record being handled ([`RunSink::rt_event`]).
    timing_of_cycle: Option<LoopTiming>,
    /// The run time reached (the last cycle's SYNC), which stamps the run's diagnostics.
    clock: RunClock,
}

/// Event code of "a frame was not sent" (docs/mcap.md).
pub const NOT_SENT_CODE: u16 = 31;

fn us(t: Instant) -> u64 {
    t.as_micros()
}

impl RunSink {
    pub fn new(log: Option<LogProducer>, summary: SummaryBuilder, quiet: bool) -> RunSink {
        RunSink {
            log,
            summary,
            timing: TimingBuilder::default(),
            outcome: None,
            quiet,
            frames: 0,
            wait_when_full: false,
            last_vision_frame: None,
            tx_not_sent: 0,
            not_sent_warned_at: None,
            timing_of_cycle: None,
            clock: RunClock::default(),
        }
    }

    /// The run time this sink has reached, for [`crate::diag::RunLogScope`]s of the run.
    pub fn clock(&self) -> RunClock {
        self.clock.clone()
    }

    /// Waits for room when the log queue is full instead of dropping the record: for a sink
    /// on a thread with no deadline (lockstep, replay), where a dropped record would only
    /// make the log incomplete.
    pub fn wait_when_full(mut self) -> RunSink {
        self.wait_when_full = true;
        self
    }

    fn push(&mut self, r: Record) {
        if let Some(log) = &mut self.log {
            while self.wait_when_full && log.free_slots() == 0 && !log.is_abandoned() {
                std::thread::sleep(std::time::Duration::from_micros(50));
            }
            log.push(r);
        }
    }

    /// A frame on the bus.
    pub fn frame(&mut self, at: Instant, dir: Direction, frame: &Frame) {
        self.frame_on(at, dir, None, frame);
    }

    /// A frame on bus `bus` of several (`None`: every bus, or the only one).
    pub fn frame_on(&mut self, at: Instant, dir: Direction, bus: Option<u8>, frame: &Frame) {
        self.push(Record::Frame(
            FrameRecord::from_frame(at, dir, frame).on_bus(bus),
        ));
        self.frames += 1;
    }

    /// A traced frame: sent, received, or refused by the bus (then counted, and a warning on
    /// `/events` at most once a second).
    pub fn traced_frame(&mut self, f: &runlog::TracedFrame) {
        self.push(Record::Frame(FrameRecord::from_traced(f)));
        self.frames += 1;
        if let Some(n) = f.not_sent {
            self.tx_not_sent += 1;
            if self
                .not_sent_warned_at
                .is_none_or(|t| f.at.saturating_duration_since(t).as_micros() >= 1_000_000)
            {
                self.not_sent_warned_at = Some(f.at);
                let errno = n
                    .errno
                    .map(|e| format!("{}", nix::errno::Errno::from_raw(e)))
                    .unwrap_or_else(|| "no errno".into());
                let text = format!(
                    "frame 0x{:03X} not sent ({errno}); {} not sent so far",
                    f.frame.id().raw(),
                    self.tx_not_sent
                );
                self.text(f.at, Level::Warn, NOT_SENT_CODE, &text);
            }
        }
    }

    /// A call on the gateway (`/gateway/calls`), placed after the frames logged so far.
    pub fn call(&mut self, at: Instant, call: Call) {
        self.push(Record::Call(CallRecord {
            t_us: us(at),
            call,
            frames_before: self.frames,
        }));
    }

    /// The real-time trace queue dropped `items` frames or calls: say so in the log, since a
    /// replay of it cannot be exact.
    pub fn trace_gap(&mut self, at: Instant, items: u64) {
        let text = format!(
            "the real-time trace queue dropped {items} frames or calls: the log is incomplete"
        );
        self.text(at, Level::Error, TRACE_GAP_CODE, &text);
    }

    /// An event from the real-time loop: the gateway's, with the loop's timing of the cycle.
    pub fn rt_event(&mut self, ev: &RtEvent) {
        self.timing_of_cycle = ev.timing;
        self.event(&ev.event, None);
        self.timing_of_cycle = None;
    }

    /// A gateway event; `truth` is the simulated pose at this instant, if known.
    pub fn event(&mut self, ev: &GatewayEvent, truth: Option<[f64; 3]>) {
        let quiet = self.quiet;
        match ev {
            GatewayEvent::Cycle(c) => self.cycle(c, truth),
            GatewayEvent::PhaseChanged { at, phase } => {
                diag!(quiet, INFO, us(*at), 1, phase = ?phase, "phase changed");
                self.record(*at, Level::Info, 1, &format!("phase {phase:?}"));
            }
            GatewayEvent::NodeSeen { at, node } => {
                diag!(quiet, INFO, us(*at), 2, node = node.get(), "node seen");
                self.record(*at, Level::Info, 2, &format!("node {node} seen"))
            }
            GatewayEvent::NodeConfigured { at, node } => {
                diag!(
                    quiet,
                    INFO,
                    us(*at),
                    3,
                    node = node.get(),
                    "node configured"
                );
                self.record(*at, Level::Info, 3, &format!("node {node} configured"))
            }
            GatewayEvent::DriveEnabled { at, chain } => {
                diag!(quiet, INFO, us(*at), 4, chain = *chain, "drive enabled");
                self.record(*at, Level::Info, 4, &format!("chain {chain} enabled"))
            }
            GatewayEvent::Warning { at, warning } => {
                self.text(*at, Level::Warn, warning.code(), &warning.to_string());
            }
            GatewayEvent::Finished { at, outcome } => {
                let (level, text) = match outcome {
                    Outcome::Completed => (Level::Info, "run completed".to_string()),
                    Outcome::Stopped => (Level::Info, "run stopped on request".to_string()),
                    Outcome::Faulted(f) => (Level::Error, format!("fault: {f}")),
                };
                self.text(*at, level, 20, &text);
                self.outcome = Some(outcome.clone());
            }
        }
    }

    /// An event as a `tracing` event (stderr, as the filter chooses) and in the log.
    fn text(&mut self, at: Instant, level: Level, code: u16, text: &str) {
        let quiet = self.quiet;
        match level {
            Level::Error => diag!(quiet, ERROR, us(at), code, "{text}"),
            Level::Warn => diag!(quiet, WARN, us(at), code, "{text}"),
            Level::Info => diag!(quiet, INFO, us(at), code, "{text}"),
        }
        self.record(at, level, code, text);
    }

    /// An event record for `/events` and `/log`.
    fn record(&mut self, at: Instant, level: Level, code: u16, text: &str) {
        self.push(Record::event(us(at), level, code, text));
    }

    fn cycle(&mut self, c: &CycleRecord, truth: Option<[f64; 3]>) {
        self.summary.add(c, truth);
        let t = us(c.sync_at);
        self.clock.set(t);
        // Measured only by the real-time loop: null in lockstep (docs/realtime.md).
        let timing = self.timing_of_cycle;
        if let Some(lt) = &timing {
            self.timing.add(lt);
        }
        self.push(Record::Cycle(CycleTiming {
            t_us: t,
            cycle: c.sync,
            wake_latency_ns: timing.and_then(|t| t.sync_wake_ns),
            compute_wake_latency_ns: timing.and_then(|t| t.compute_wake_ns),
            compute_ns: timing.and_then(|t| t.compute_ns),
            sync_to_tx_ns: timing.and_then(|t| t.sync_to_last_rpdo_ns),
            overrun: timing.map(|t| t.overrun),
            missed_tpdos: c.missed,
            queue_dropped: 0,
        }));
        let Some(_) = c.motion_cycle else { return };
        let pose = |which, q: Pose| {
            Record::Pose(PoseRecord {
                t_us: t,
                which,
                y_mm: q.y * 1e3,
                z_mm: q.z * 1e3,
                beta_deg: q.beta.to_degrees(),
            })
        };
        self.push(pose(PoseSource::Desired, c.output.desired_pose));
        if let Some([y, z, beta]) = truth {
            self.push(pose(PoseSource::Actual, Pose::new(y, z, beta)));
        }
        // Once per vision frame: the law sees the latest sample every cycle.
        if let Some(v) = c
            .input
            .vision
            .filter(|v| self.last_vision_frame != Some(v.frame))
        {
            self.last_vision_frame = Some(v.frame);
            self.push(pose(PoseSource::Measured, v.pose));
        }
        for (i, ch) in c.output.chains.iter().enumerate() {
            let (target, mode) = if i < 3 {
                (c.target_velocity[i], LogMode::Csv)
            } else {
                (i32::from(c.target_torque), LogMode::Cst)
            };
            self.push(Record::Chain(ChainRecord {
                t_us: t,
                chain: i as u8 + 1,
                theta_d_rad: ch.theta_d,
                theta_rad: c.input.drives[i].position_rad,
                theta_dot_rad_s: ch.theta_dot,
                theta_ddot_rad_s2: ch.theta_ddot,
                u: ch.u,
                s: ch.s,
                dhat: ch.dhat,
                switching: ch.switching,
                force_n: ch.force_n,
                target,
                mode,
                following_error_rad: c.output.following_error_rad[i],
                identification: ch.inertia_kg_m2.map(|j| runlog::ChainIdentification {
                    j_kg_m2: j,
                    in_use: ch.inertia_in_use.unwrap_or(false),
                }),
            }));
        }
    }

    /// Hands the log producer back (to finish the file).
    pub fn take_log(&mut self) -> Option<LogProducer> {
        self.log.take()
    }
}

impl crate::harness::lockstep::Observer for RunSink {
    fn frame(&mut self, at: Instant, dir: Direction, frame: &Frame) {
        RunSink::frame(self, at, dir, frame);
    }
    fn frame_on(&mut self, at: Instant, dir: Direction, bus: Option<u8>, frame: &Frame) {
        RunSink::frame_on(self, at, dir, bus, frame);
    }
    fn call(&mut self, at: Instant, call: Call) {
        RunSink::call(self, at, call);
    }
    fn not_sent(&mut self, at: Instant, frame: &Frame, errno: Option<i32>) {
        self.traced_frame(&runlog::TracedFrame {
            at,
            dir: Direction::Tx,
            frame: *frame,
            not_sent: Some(runlog::NotSent { errno }),
            bus: None,
        });
    }
    fn event(&mut self, event: &GatewayEvent, truth: Option<[f64; 3]>) {
        RunSink::event(self, event, truth);
    }
}
