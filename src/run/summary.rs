//! The run's figures: tracking errors per axis over the whole run and its steady part, the
//! chattering index and peak command per chain.
//!
//! Time alignment: the command computed in cycle k takes effect at SYNC k+1, and the law
//! reports the reference pose for that instant. The pose reached at SYNC k+1 is what the drives
//! report in cycle k+1 (forward kinematics of the encoders), or the simulator's truth at that
//! SYNC. So the error of cycle k+1 is `actual(k+1) - desired(k)`. A cycle in which a TPDO of
//! chains 1-3 was missed has no encoder pose (the last angle received is a cycle old): it adds
//! no sample to the encoder errors.

use mechanism::Pose;
use serde::Serialize;

use std::collections::VecDeque;

use crate::gateway::CycleRecord;

/// Width of the centred moving average the chattering index subtracts: 100 ms. Its first
/// null is at 10 Hz; at the circle's 0.5 Hz it passes 99.6 % of the signal, so what remains
/// of the trajectory-rate effort is about 0.4 % of it.
pub const CHATTER_WINDOW_S: f64 = 0.1;

/// The high-frequency part of one signal, streaming: `x(j) - mean(x[j-w ..= j+w])`, available
/// `w` samples late, and the total variation of that part over the samples marked steady.
#[derive(Debug, Clone)]
struct HighPassTv {
    half: usize,
    window: VecDeque<(f64, bool)>,
    sum: f64,
    prev: Option<f64>,
    tv: f64,
    steady_samples: u64,
}

impl HighPassTv {
    fn new(half: usize) -> HighPassTv {
        HighPassTv {
            half,
            window: VecDeque::with_capacity(2 * half + 2),
            sum: 0.0,
            prev: None,
            tv: 0.0,
            steady_samples: 0,
        }
    }

    fn push(&mut self, x: f64, steady: bool) {
        self.window.push_back((x, steady));
        self.sum += x;
        if self.window.len() > 2 * self.half + 1 {
            let (old, _) = self.window.pop_front().unwrap_or_default();
            self.sum -= old;
        }
        if self.window.len() == 2 * self.half + 1 {
            let (mid, mid_steady) = self.window[self.half];
            let hf = mid - self.sum / self.window.len() as f64;
            if mid_steady {
                if let Some(p) = self.prev {
                    self.tv += (hf - p).abs();
                    self.steady_samples += 1;
                }
                self.prev = Some(hf);
            } else {
                self.prev = None;
            }
        }
    }

    /// Total variation per second of the high-frequency part over the steady samples.
    fn per_second(&self, cycle_s: f64) -> f64 {
        if self.steady_samples == 0 {
            0.0
        } else {
            self.tv / (self.steady_samples as f64 * cycle_s)
        }
    }
}

/// Max and RMS of one axis' error.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AxisStats {
    pub max_abs: f64,
    pub rms: f64,
    pub steady_max_abs: f64,
    pub steady_rms: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    max: f64,
    sum_sq: f64,
    n: u64,
    steady_max: f64,
    steady_sum_sq: f64,
    steady_n: u64,
}

impl Acc {
    fn add(&mut self, e: f64, steady: bool) {
        let a = e.abs();
        self.max = self.max.max(a);
        self.sum_sq += e * e;
        self.n += 1;
        if steady {
            self.steady_max = self.steady_max.max(a);
            self.steady_sum_sq += e * e;
            self.steady_n += 1;
        }
    }
    fn stats(&self, scale: f64) -> AxisStats {
        let rms = |s: f64, n: u64| if n == 0 { 0.0 } else { (s / n as f64).sqrt() };
        AxisStats {
            max_abs: self.max * scale,
            rms: rms(self.sum_sq, self.n) * scale,
            steady_max_abs: self.steady_max * scale,
            steady_rms: rms(self.steady_sum_sq, self.steady_n) * scale,
        }
    }
}

/// Per-axis figures: y, z in mm, beta in deg.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PoseErrors {
    pub y: AxisStats,
    pub z: AxisStats,
    pub beta: AxisStats,
}

/// One chain's command figures.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ChainStats {
    pub chain: u8,
    /// Chattering index: total variation per second, over the steady part, of the
    /// high-frequency part of the command: u minus its centred moving average over
    /// [`CHATTER_WINDOW_S`] (chains 1-3; chain 4: the target torque, N m). The smooth effort
    /// any law needs to follow the trajectory on the true plant (the feed-forward and the
    /// compensation of the model mismatch, at the trajectory's own frequencies) is removed;
    /// what is left is the switching and the noise the law passes on (docs/control.md,
    /// section 10b).
    pub chattering_index: f64,
    /// Total variation per second of the feedback part u - u_ff over the whole motion
    /// (chains 1-3; chain 4: of the torque): the model-inverse feed-forward u_ff removed,
    /// the mismatch compensation kept.
    pub feedback_variation_per_s: f64,
    /// Total variation of u itself per second over the whole motion (chains 1-3; chain 4: of
    /// the torque).
    pub total_variation_per_s: f64,
    /// Largest |u| (chains 1-3) or |torque| in N m (chain 4).
    pub peak_command: f64,
    /// Largest |target| in drive units: increments/s (1-3) or per mille (4).
    pub peak_drive_command: f64,
}

/// Accumulates cycle records into the figures.
#[derive(Debug, Clone)]
pub struct SummaryBuilder {
    cycle_s: f64,
    steady_after_s: f64,
    steady_until_s: f64,
    prev_desired: Option<Pose>,
    truth: [Acc; 3],
    encoder: [Acc; 3],
    have_truth: bool,
    prev_cmd: Option<[f64; 4]>,
    prev_fb: Option<[f64; 4]>,
    tv: [f64; 4],
    tv_fb: [f64; 4],
    chatter: [HighPassTv; 4],
    peak: [f64; 4],
    peak_drive: [f64; 4],
    motion_cycles: u64,
}

impl SummaryBuilder {
    /// Figures over the run; the steady part is `[steady_after_s, steady_until_s)` of motion.
    pub fn new(cycle_s: f64, steady_after_s: f64, steady_until_s: f64) -> SummaryBuilder {
        SummaryBuilder {
            cycle_s,
            steady_after_s,
            steady_until_s,
            prev_desired: None,
            truth: [Acc::default(); 3],
            encoder: [Acc::default(); 3],
            have_truth: false,
            prev_cmd: None,
            prev_fb: None,
            tv: [0.0; 4],
            tv_fb: [0.0; 4],
            chatter: std::array::from_fn(|_| {
                HighPassTv::new(((CHATTER_WINDOW_S / cycle_s / 2.0).round() as usize).max(1))
            }),
            peak: [0.0; 4],
            peak_drive: [0.0; 4],
            motion_cycles: 0,
        }
    }

    /// Adds one cycle; `truth` is the simulator's pose at this cycle's SYNC (y, z m; beta rad).
    pub fn add(&mut self, r: &CycleRecord, truth: Option<[f64; 3]>) {
        let Some(k) = r.motion_cycle else {
            self.prev_desired = None;
            return;
        };
        // This cycle's measurement is the pose reached at SYNC k, where the previous cycle's
        // reference applied. t = k * Ts from the start of motion.
        let t = k as f64 * self.cycle_s;
        let steady = t >= self.steady_after_s && t < self.steady_until_s;
        if let Some(d) = self.prev_desired {
            let d = [d.y, d.z, d.beta];
            if r.input.drives[..3].iter().all(|x| x.fresh) {
                let m = r.output.measured_pose;
                let m = [m.y, m.z, m.beta];
                for i in 0..3 {
                    self.encoder[i].add(m[i] - d[i], steady);
                }
            }
            if let Some(tr) = truth {
                self.have_truth = true;
                for i in 0..3 {
                    self.truth[i].add(tr[i] - d[i], steady);
                }
            }
        }
        self.prev_desired = Some(r.output.desired_pose);
        let cmd = [
            r.output.chains[0].u,
            r.output.chains[1].u,
            r.output.chains[2].u,
            r.output.torque_nm,
        ];
        let ch = &r.output.chains;
        let fb = [
            ch[0].u - ch[0].u_ff,
            ch[1].u - ch[1].u_ff,
            ch[2].u - ch[2].u_ff,
            r.output.torque_nm,
        ];
        if let (Some(p), Some(q)) = (self.prev_cmd, self.prev_fb) {
            for i in 0..4 {
                self.tv[i] += (cmd[i] - p[i]).abs();
                self.tv_fb[i] += (fb[i] - q[i]).abs();
            }
        }
        for (c, x) in self.chatter.iter_mut().zip(cmd) {
            c.push(x, steady);
        }
        self.prev_cmd = Some(cmd);
        self.prev_fb = Some(fb);
        for (peak, c) in self.peak.iter_mut().zip(cmd) {
            *peak = peak.max(c.abs());
        }
        for i in 0..3 {
            self.peak_drive[i] = self.peak_drive[i].max(f64::from(r.target_velocity[i]).abs());
        }
        self.peak_drive[3] = self.peak_drive[3].max(f64::from(r.target_torque).abs());
        self.motion_cycles += 1;
    }

    fn errors(acc: &[Acc; 3]) -> PoseErrors {
        PoseErrors {
            y: acc[0].stats(1e3),
            z: acc[1].stats(1e3),
            beta: acc[2].stats(180.0 / std::f64::consts::PI),
        }
    }

    /// Errors against the simulator's truth, if any was given.
    pub fn truth_errors(&self) -> Option<PoseErrors> {
        self.have_truth.then(|| Self::errors(&self.truth))
    }

    /// Errors of the pose the gateway computes from its encoders.
    pub fn encoder_errors(&self) -> PoseErrors {
        Self::errors(&self.encoder)
    }

    pub fn chains(&self) -> [ChainStats; 4] {
        let secs = (self.motion_cycles as f64 * self.cycle_s).max(self.cycle_s);
        std::array::from_fn(|i| ChainStats {
            chain: i as u8 + 1,
            chattering_index: self.chatter[i].per_second(self.cycle_s),
            feedback_variation_per_s: self.tv_fb[i] / secs,
            total_variation_per_s: self.tv[i] / secs,
            peak_command: self.peak[i],
            peak_drive_command: self.peak_drive[i],
        })
    }

    pub fn steady_until_s(&self) -> f64 {
        self.steady_until_s
    }

    pub fn motion_seconds(&self) -> f64 {
        self.motion_cycles as f64 * self.cycle_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gateway::{DriveSample, LawInput, LawOutput};
    use canopen::Instant;

    /// Motion cycle `k`: desired y = 0, the encoders' pose at `y_m`; chain 2's TPDO missed
    /// unless `fresh`.
    fn record(k: u64, y_m: f64, fresh: bool) -> CycleRecord {
        let mut input = LawInput::default();
        for (i, d) in input.drives.iter_mut().enumerate() {
            *d = DriveSample {
                fresh: fresh || i != 1,
                ..DriveSample::default()
            };
        }
        let mut output = LawOutput::default();
        output.measured_pose.y = y_m;
        CycleRecord {
            motion_cycle: Some(k),
            sync: k,
            sync_at: Instant::ZERO,
            computed_at: Instant::ZERO,
            input,
            output,
            target_velocity: [0; 3],
            target_torque: 0,
            controlword: [0; 4],
            statusword: [0; 4],
            missed: if fresh { 0 } else { 0b10 },
            saturated: false,
        }
    }

    #[test]
    fn a_cycle_with_a_missed_tpdo_adds_no_encoder_sample() {
        let mut b = SummaryBuilder::new(2e-3, 0.0, 1.0);
        b.add(&record(0, 0.0, true), None);
        b.add(&record(1, 1e-3, true), None);
        // A stale encoder pose, 5 mm off: not a measurement.
        b.add(&record(2, 5e-3, false), None);
        b.add(&record(3, 1e-3, true), None);
        let y = b.encoder_errors().y;
        assert!((y.max_abs - 1.0).abs() < 1e-9, "{y:?}");
        assert!((y.rms - 1.0).abs() < 1e-9, "two samples of 1 mm: {y:?}");
        assert_eq!(
            b.motion_seconds(),
            4.0 * 2e-3,
            "the cycle still counts as motion"
        );
    }
}
