//! Which vision samples belong to which dwell, and their averages.
//!
//! The Table 1 path ([`crate::trajectory::table1`]) is a sequence of moves and holds; each
//! hold segment, labelled `Dwell { at, run }`, is the platform's stay at point `P{at}` in
//! repetition `run`. A dwell of length `d` starting at trajectory time `t0`, i.e. motion time
//! `lead + t0` after the calibration hold, gives the averaging window
//!
//! ```text
//!     [lead + t0 + settle, lead + t0 + d)      in capture time of the vision frame
//! ```
//!
//! * The settling margin skips the end of the move's transient: the platform stops at `t0`
//!   in the reference, a little later in reality (docs/campaign.md has the figures).
//! * Capture time is estimated as `arrival - latency`, where arrival is the SYNC at which the
//!   gateway first holds the sample (a new frame counter) and `latency` is
//!   `simulation.vision.latency_ms`. A frame is at least `latency` old when it arrives, so
//!   `arrival - latency` is never earlier than the capture: no sample captured after the
//!   dwell ends is counted. It can be later than the capture by the time the frame waits
//!   for its TPDO (at most one TPDO period plus one camera period, 30 ms with the default
//!   configuration); the settling margin (300 ms by default) covers that at the start.
//!
//! Time is integer microseconds of motion time, i.e. since the SYNC of motion cycle 0 (the
//! trajectory starts after the calibration hold, `lead_s` later):
//! the sample of motion cycle `k` arrives at `k * cycle_us`. The same windows can so be
//! applied, exactly, to the `/pose/measured` records of `run.mcap` (their `t_us` minus that
//! of the first `/pose/desired` record; docs/campaign.md).

use mechanism::Pose;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::gateway::GatewayEvent;
use crate::harness::lockstep::Observer;
use crate::trajectory::{Plan, SegmentLabel, Trajectory};

/// Why the dwell windows cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DwellError {
    /// The settling margin leaves nothing of a dwell.
    #[error(
        "the settling margin {settle_s} s is not shorter than the dwell at P{point} ({dwell_s} s): \
         give a shorter --settle-s or a longer [trajectory.table1] dwell_s"
    )]
    SettleTooLong {
        settle_s: f64,
        dwell_s: f64,
        point: usize,
    },
    /// The plan has no dwell segments.
    #[error("the trajectory has no dwells (is [trajectory.table1] dwell_s 0?)")]
    NoDwells,
}

/// One averaging window: the part of one dwell that counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// The point, 1-based (`P1` .. `P13`).
    pub point: usize,
    /// The repetition, 1-based.
    pub rep: u32,
    /// First counted capture time (us of motion time), included.
    pub from_us: u64,
    /// End of the dwell (us of motion time), excluded.
    pub to_us: u64,
}

/// The averaging windows of a plan, in time order (disjoint).
#[derive(Debug, Clone, PartialEq)]
pub struct Windows {
    windows: Vec<Window>,
    /// The desired pose of each point, 1-based point `p` at `p - 1`.
    desired: Vec<Pose>,
}

fn us(t_s: f64) -> u64 {
    (t_s * 1e6).round().max(0.0) as u64
}

impl Windows {
    /// The windows of every `Dwell` segment of `plan`, `settle_s` after each dwell starts; the
    /// trajectory starts `lead_s` after the motion (the calibration hold, docs/control.md
    /// section 10c), and the windows are in motion time.
    ///
    /// # Errors
    /// [`DwellError`] when the plan has no dwell, or a dwell is not longer than `settle_s`.
    pub fn from_plan(plan: &Plan, settle_s: f64, lead_s: f64) -> Result<Self, DwellError> {
        let mut windows = Vec::new();
        let mut desired: Vec<Pose> = Vec::new();
        for seg in plan.segments() {
            let SegmentLabel::Dwell { at, run, .. } = seg.label else {
                continue;
            };
            if seg.duration <= settle_s {
                return Err(DwellError::SettleTooLong {
                    settle_s,
                    dwell_s: seg.duration,
                    point: at,
                });
            }
            windows.push(Window {
                point: at,
                rep: run,
                from_us: us(lead_s + seg.t0 + settle_s),
                to_us: us(lead_s + seg.t0 + seg.duration),
            });
            if desired.len() < at {
                desired.resize(at, Pose::new(f64::NAN, f64::NAN, f64::NAN));
            }
            let q = plan.sample(seg.t0 + 0.5 * seg.duration).q;
            desired[at - 1] = Pose::from_vector(&q);
        }
        if windows.is_empty() {
            return Err(DwellError::NoDwells);
        }
        Ok(Self { windows, desired })
    }

    /// The windows, in time order.
    #[must_use]
    pub fn windows(&self) -> &[Window] {
        &self.windows
    }

    /// Number of points (the highest point number).
    #[must_use]
    pub fn points(&self) -> usize {
        self.desired.len()
    }

    /// The desired pose of point `p` (1-based).
    #[must_use]
    pub fn desired(&self, p: usize) -> Pose {
        self.desired[p - 1]
    }

    /// Index of the window containing capture time `t_us`, if any.
    #[must_use]
    pub fn find(&self, t_us: u64) -> Option<usize> {
        let i = self.windows.partition_point(|w| w.from_us <= t_us);
        let w = self.windows.get(i.checked_sub(1)?)?;
        (t_us < w.to_us).then_some(i - 1)
    }
}

/// Running sums of one window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    /// Vision samples counted.
    pub samples: u32,
    /// Sum of the measured poses (m, m, rad).
    pub measured: [f64; 3],
    /// SYNCs counted for the true pose.
    pub truth_samples: u32,
    /// Sum of the simulator's true poses at those SYNCs (m, m, rad).
    pub truth: [f64; 3],
}

impl Sums {
    /// The mean measured pose; `None` without samples.
    #[must_use]
    pub fn measured_mean(&self) -> Option<Pose> {
        mean(self.measured, self.samples)
    }

    /// The mean true pose; `None` without samples.
    #[must_use]
    pub fn truth_mean(&self) -> Option<Pose> {
        mean(self.truth, self.truth_samples)
    }
}

fn mean(sum: [f64; 3], n: u32) -> Option<Pose> {
    (n > 0).then(|| {
        let [y, z, beta] = sum.map(|s| s / f64::from(n));
        Pose::new(y, z, beta)
    })
}

/// Assigns a run's vision samples (and the simulator's true pose) to the windows, as a
/// lockstep [`Observer`] of the gateway's cycle records.
#[derive(Debug)]
pub struct DwellAverager {
    windows: Windows,
    sums: Vec<Sums>,
    cycle_us: u64,
    latency_us: u64,
    last_frame: Option<u16>,
    /// Motion cycles seen, shared with the progress display.
    progress: Arc<AtomicU64>,
}

impl DwellAverager {
    /// An averager over `windows`; a cycle of `cycle`, a vision latency of `latency_us`.
    #[must_use]
    pub fn new(windows: Windows, cycle: canopen::Duration, latency_us: u64) -> Self {
        let cycle_us = cycle.as_micros();
        let sums = vec![Sums::default(); windows.windows().len()];
        Self {
            windows,
            sums,
            cycle_us,
            latency_us,
            last_frame: None,
            progress: Arc::new(AtomicU64::new(0)),
        }
    }

    /// The end of the last window (us of motion time): about the run's length, for progress.
    #[must_use]
    pub fn windows_end_us(&self) -> u64 {
        self.windows.windows().last().map_or(0, |w| w.to_us)
    }

    /// The count of motion cycles seen so far (updated as the run goes).
    #[must_use]
    pub fn progress(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.progress)
    }

    /// A vision sample that arrived at `arrival_us` (motion time): counted in the window
    /// that holds its capture time `arrival_us - latency`.
    pub fn add_measured(&mut self, arrival_us: u64, pose: Pose) {
        let Some(capture) = arrival_us.checked_sub(self.latency_us) else {
            return;
        };
        if let Some(i) = self.windows.find(capture) {
            let s = &mut self.sums[i];
            s.samples += 1;
            for (a, v) in s.measured.iter_mut().zip([pose.y, pose.z, pose.beta]) {
                *a += v;
            }
        }
    }

    /// The simulator's true pose at the SYNC at `t_us` (motion time).
    pub fn add_truth(&mut self, t_us: u64, pose: Pose) {
        if let Some(i) = self.windows.find(t_us) {
            let s = &mut self.sums[i];
            s.truth_samples += 1;
            for (a, v) in s.truth.iter_mut().zip([pose.y, pose.z, pose.beta]) {
                *a += v;
            }
        }
    }

    /// The windows and their sums.
    #[must_use]
    pub fn finish(self) -> (Windows, Vec<Sums>) {
        (self.windows, self.sums)
    }
}

impl Observer for DwellAverager {
    fn event(&mut self, event: &GatewayEvent, truth: Option<[f64; 3]>) {
        let GatewayEvent::Cycle(c) = event else {
            return;
        };
        let Some(k) = c.motion_cycle else { return };
        self.progress.store(k + 1, Ordering::Relaxed);
        let t_us = k * self.cycle_us;
        if let Some(v) = c.input.vision
            && self.last_frame != Some(v.frame)
        {
            self.last_frame = Some(v.frame);
            self.add_measured(t_us, v.pose);
        }
        if let Some([y, z, beta]) = truth {
            self.add_truth(t_us, Pose::new(y, z, beta));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::{MotionLimits, table1};

    fn plan(dwell_s: f64, reps: u32) -> Plan {
        table1(
            &mechanism::Geometry::default_prototype(),
            &MotionLimits::default(),
            dwell_s,
            reps,
        )
        .unwrap()
    }

    #[test]
    fn one_window_per_dwell_in_order_with_the_settling_margin() {
        let p = plan(1.0, 2);
        let w = Windows::from_plan(&p, 0.3, 0.0).unwrap();
        assert_eq!(w.windows().len(), 26);
        assert_eq!(w.points(), 13);
        for (i, win) in w.windows().iter().enumerate() {
            assert_eq!(win.point, i % 13 + 1);
            assert_eq!(win.rep, (i / 13) as u32 + 1);
            assert_eq!(win.to_us - win.from_us, 700_000);
        }
        // The window lies inside a hold at the point's desired pose.
        for win in w.windows() {
            let d = w.desired(win.point);
            for t_us in [win.from_us, (win.from_us + win.to_us) / 2, win.to_us - 1] {
                let q = p.sample(t_us as f64 * 1e-6);
                assert!((q.q[0] - d.y).abs() < 1e-12 && (q.q[1] - d.z).abs() < 1e-12);
                assert!(q.qd.norm() < 1e-12, "moving at {t_us} us");
            }
        }
        let d = w.desired(13);
        assert!((d.y + 0.030).abs() < 1e-12 && (d.z - 0.030).abs() < 1e-12 && d.beta == 0.0);
    }

    #[test]
    fn find_honours_the_bounds() {
        let w = Windows::from_plan(&plan(1.0, 1), 0.25, 0.0).unwrap();
        let first = w.windows()[0];
        assert_eq!(w.find(first.from_us), Some(0));
        assert_eq!(w.find(first.from_us - 1), None);
        assert_eq!(w.find(first.to_us - 1), Some(0));
        assert_eq!(w.find(first.to_us), None);
        assert_eq!(w.find(0), None);
        assert_eq!(w.find(u64::MAX), None);
        let last = w.windows()[12];
        assert_eq!(w.find(last.from_us + 1), Some(12));
    }

    #[test]
    fn a_settling_margin_as_long_as_the_dwell_is_refused() {
        let e = Windows::from_plan(&plan(0.2, 1), 0.2, 0.0).unwrap_err();
        assert!(
            matches!(e, DwellError::SettleTooLong { point: 1, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("--settle-s"));
    }

    #[test]
    fn samples_count_by_capture_time_and_average() {
        let w = Windows::from_plan(&plan(1.0, 1), 0.3, 0.0).unwrap();
        let first = w.windows()[0];
        let mut a = DwellAverager::new(w, canopen::Duration::from_micros(2000), 10_000);
        // Arrives inside the window but was captured before it: not counted.
        a.add_measured(first.from_us + 5_000, Pose::new(9.0, 9.0, 9.0));
        // Captured at the window's start and just before its end: counted.
        a.add_measured(first.from_us + 10_000, Pose::new(1.0, 2.0, 3.0));
        a.add_measured(first.to_us + 9_999, Pose::new(3.0, 4.0, 5.0));
        // Captured at the end of the dwell: not counted.
        a.add_measured(first.to_us + 10_000, Pose::new(9.0, 9.0, 9.0));
        a.add_truth(first.from_us, Pose::new(1.0, 1.0, 1.0));
        a.add_truth(first.to_us, Pose::new(9.0, 9.0, 9.0));
        let (_, sums) = a.finish();
        assert_eq!(sums[0].samples, 2);
        assert_eq!(sums[0].measured_mean(), Some(Pose::new(2.0, 3.0, 4.0)));
        assert_eq!(sums[0].truth_mean(), Some(Pose::new(1.0, 1.0, 1.0)));
        assert!(sums[1..].iter().all(|s| s.samples == 0));
        assert_eq!(sums[1].measured_mean(), None);
    }

    #[test]
    fn over_a_bus_the_table_comes_from_the_vision_samples_alone() {
        // `hilgate campaign --bus`: no simulator in the process, so no true pose.
        let w = Windows::from_plan(&plan(1.0, 1), 0.3, 0.0).unwrap();
        let mut a = DwellAverager::new(w.clone(), canopen::Duration::from_micros(2000), 0);
        for (i, win) in w.windows().iter().enumerate() {
            let d = w.desired(win.point);
            a.add_measured(win.from_us, Pose::new(d.y + 1e-5 * i as f64, d.z, d.beta));
        }
        let (windows, sums) = a.finish();
        let points = crate::campaign::stats::points(&windows, &sums).unwrap();
        assert_eq!(points.len(), 13);
        for (i, p) in points.iter().enumerate() {
            assert_eq!(p.actual, None);
            assert_eq!(p.actual_error, None);
            assert!((p.error.y_mm - 0.01 * i as f64).abs() < 1e-9, "{p:?}");
        }
        let json = serde_json::to_value(&points[0]).unwrap();
        assert!(json["actual"].is_null() && json["actual_error"].is_null());
    }
}
