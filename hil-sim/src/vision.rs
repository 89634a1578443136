//! The binocular vision node: a [`CanopenNode`] with the object dictionary of
//! `config/vision.eds` and a camera model.
//!
//! # Camera model (simulated time, i.e. SYNC time)
//!
//! - The camera captures a frame every 0x2003 ms (set from `simulation.vision.rate_hz` at
//!   power-on; the master may change it), the first at simulated time 0. Frame `k`'s
//!   measurement is the true pose at its capture time (linear interpolation between the
//!   plant states of the surrounding SYNCs) plus the bias `simulation.vision.bias_*` plus
//!   white Gaussian noise of standard deviation `simulation.vision.noise_std_*`, drawn from
//!   the seeded stream [`Stream::Vision`] (six 64-bit words per frame: Box-Muller on two
//!   uniforms for each of `y`, `z`, `beta`, in that order, whatever the noise settings).
//! - A frame becomes available `simulation.vision.latency_ms` after its capture and is
//!   published at the first SYNC at or after that: 0x2000:01 `y` and :02 `z` in
//!   micrometres, :03 `beta` in micro-degrees (rounded, `i32`), 0x2001 status (bit 0 pose
//!   valid, bits 1 and 2 left and right camera ok, bit 3 marker occluded), 0x2002 the frame
//!   counter `k` (wrapping `u16`), 0x2004 the age of the frame at publication in
//!   microseconds (capture to publication, saturating `u16`). When several frames become
//!   available at once, only the newest is published.
//! - The TPDOs carry whatever is published when they are sampled: a synchronous TPDO
//!   (transmission type n) at every n-th SYNC, an event-driven one (254/255, the EDS
//!   default) once per published frame.

use std::collections::VecDeque;

use canopen::od::{NoGuard, ObjectDictionary};
use canopen::{Duration, Frame, Instant, NodeId};
use hilgate_config::Config;
use mechanism::Pose;
use rand_chacha::ChaCha8Rng;

use crate::rng::{Stream, stream, uniform01};
use canopen::slave::{CanopenNode, Handled, NodeConfig, NodeEvent, Outgoing};

/// The vision node's object dictionary, `config/vision.eds`.
pub const VISION_EDS: &str = include_str!("../../config/vision.eds");

/// Status 0x2001 bit 0: the pose is valid.
pub const STATUS_VALID: u8 = 1 << 0;
/// Status 0x2001 bit 1: the left camera works.
pub const STATUS_LEFT_OK: u8 = 1 << 1;
/// Status 0x2001 bit 2: the right camera works.
pub const STATUS_RIGHT_OK: u8 = 1 << 2;
/// Status 0x2001 bit 3: the marker is occluded.
pub const STATUS_OCCLUDED: u8 = 1 << 3;

/// Everything the vision node takes from the configuration, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionParams {
    pub node: NodeId,
    /// 0x1018:01 and :02 (from `[canopen.vision]`).
    pub vendor_id: u32,
    pub product_code: u32,
    /// Camera period 0x2003 at power-on (ms).
    pub camera_period_ms: u16,
    /// Capture to availability (us).
    pub latency_us: u64,
    /// Noise standard deviation `(y [m], z [m], beta [rad])`.
    pub noise_std: Pose,
    /// Constant bias `(y [m], z [m], beta [rad])`.
    pub bias: Pose,
    /// `simulation.seed`.
    pub seed: u64,
    pub node_config: NodeConfig,
}

impl VisionParams {
    /// The vision node of `config`.
    pub fn from_config(config: &Config) -> Option<Self> {
        let v = &config.simulation.vision;
        let period_ms = (1000.0 / v.rate_hz).round().clamp(1.0, 1000.0) as u16;
        Some(Self {
            node: NodeId::new(config.canopen.vision.node_id)?,
            vendor_id: config.canopen.vision.vendor_id,
            product_code: config.canopen.vision.product_code,
            camera_period_ms: period_ms,
            latency_us: (v.latency_ms * 1000.0).round().max(0.0) as u64,
            noise_std: Pose::from_mm_deg(v.noise_std_y_mm, v.noise_std_z_mm, v.noise_std_beta_deg),
            bias: Pose::from_mm_deg(v.bias_y_mm, v.bias_z_mm, v.bias_beta_deg),
            seed: config.simulation.seed,
            node_config: NodeConfig {
                boot_delay: Duration::from_millis(u64::from(config.simulation.boot_delay_ms)),
                ..NodeConfig::default()
            },
        })
    }
}

/// One camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Frame counter (0x2002, before wrapping).
    pub frame: u64,
    /// Capture time (simulated us).
    pub captured_us: u64,
    /// When it becomes available (simulated us).
    pub available_us: u64,
    /// The true pose at capture.
    pub truth: Pose,
    /// What the camera reports.
    pub measured: Pose,
}

/// Why the vision node could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VisionError {
    #[error("config/vision.eds: {0}")]
    Eds(String),
}

/// The vision node. See the [module documentation](self).
#[derive(Debug)]
pub struct VisionNode {
    params: VisionParams,
    node: CanopenNode,
    rng: ChaCha8Rng,
    /// True poses at the SYNCs (simulated us), oldest first.
    history: VecDeque<(u64, Pose)>,
    next_capture_us: u64,
    frames: u64,
    pending: VecDeque<Measurement>,
    published: Option<(Measurement, u64)>,
    published_count: u64,
    /// The marker is occluded (fault `vision_occluded`): frames go out flagged, pose invalid.
    occluded: bool,
}

/// A standard normal sample from two uniforms (Box-Muller, cosine branch).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = 1.0 - uniform01(rng); // (0, 1]
    let u2 = uniform01(rng);
    (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
}

fn lerp(a: &Pose, b: &Pose, f: f64) -> Pose {
    Pose::new(
        a.y + (b.y - a.y) * f,
        a.z + (b.z - a.z) * f,
        a.beta + (b.beta - a.beta) * f,
    )
}

fn to_i32(v: f64) -> i32 {
    v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

impl VisionNode {
    /// A vision node, not powered, with the camera at simulated time 0.
    pub fn new(params: VisionParams) -> Result<Self, VisionError> {
        let od = ObjectDictionary::from_eds_str(VISION_EDS, params.node)
            .map_err(|e| VisionError::Eds(e.to_string()))?;
        let node = CanopenNode::new(params.node, od, params.node_config);
        let rng = stream(params.seed, Stream::Vision);
        Ok(Self {
            params,
            node,
            rng,
            history: VecDeque::with_capacity(256),
            next_capture_us: 0,
            frames: 0,
            pending: VecDeque::with_capacity(16),
            published: None,
            published_count: 0,
            occluded: false,
        })
    }

    /// Power on (or power cycle): defaults plus stored values, boot-up after the boot delay.
    /// The camera keeps running (its clock is the simulation's).
    pub fn power_on(&mut self, now: Instant) {
        self.node.power_on(now);
        self.process_node_events();
    }

    /// Signal a communication EMCY (e.g. 0x8140 recovered from bus-off).
    pub fn signal_emcy(&mut self, now: Instant, code: u16) {
        self.node.signal_emcy(now, code, [0; 5]);
        self.node.clear_error(now, Some(code));
    }

    /// Occlude the marker, or clear it (fault `vision_occluded`): the frames published while
    /// it is occluded have status 0x2001 "marker occluded" with "pose valid" cleared.
    pub fn set_occluded(&mut self, occluded: bool) {
        self.occluded = occluded;
    }

    /// The status 0x2001 a frame is published with.
    fn status(&self) -> u8 {
        if self.occluded {
            STATUS_LEFT_OK | STATUS_RIGHT_OK | STATUS_OCCLUDED
        } else {
            STATUS_VALID | STATUS_LEFT_OK | STATUS_RIGHT_OK
        }
    }

    /// Stop or resume the heartbeat (fault "heartbeat stop").
    pub fn set_heartbeat_muted(&mut self, muted: bool) {
        self.node.set_heartbeat_muted(muted);
    }

    /// The true pose at simulated time `t_us` (at each SYNC, before
    /// [`handle_frame`](Self::handle_frame) with it): frames are captured and published.
    pub fn sample(&mut self, now: Instant, t_us: u64, truth: Pose) {
        if self.history.back().is_some_and(|(t, _)| *t >= t_us) {
            self.history.pop_back();
        }
        self.history.push_back((t_us, truth));
        let period_us = u64::from(self.node.od().get_u16(0x2003, 0).unwrap_or(10).max(1)) * 1000;
        while self.next_capture_us <= t_us {
            let captured_us = self.next_capture_us;
            let truth = self.truth_at(captured_us);
            let n = Pose::new(
                gaussian(&mut self.rng),
                gaussian(&mut self.rng),
                gaussian(&mut self.rng),
            );
            let (s, b) = (&self.params.noise_std, &self.params.bias);
            let measured = Pose::new(
                truth.y + b.y + s.y * n.y,
                truth.z + b.z + s.z * n.z,
                truth.beta + b.beta + s.beta * n.beta,
            );
            self.pending.push_back(Measurement {
                frame: self.frames,
                captured_us,
                available_us: captured_us + self.params.latency_us,
                truth,
                measured,
            });
            self.frames += 1;
            self.next_capture_us += period_us;
        }
        let mut newest = None;
        while self.pending.front().is_some_and(|m| m.available_us <= t_us) {
            newest = self.pending.pop_front();
        }
        if let Some(m) = newest {
            self.publish(now, m, t_us);
        }
        // Keep what the next captures can still need.
        let keep_from = self
            .next_capture_us
            .min(self.pending.front().map_or(u64::MAX, |m| m.captured_us));
        while self.history.len() > 2 && self.history[1].0 <= keep_from {
            self.history.pop_front();
        }
    }

    fn truth_at(&self, t_us: u64) -> Pose {
        let Some(&(t_last, p_last)) = self.history.back() else {
            return Pose::ZERO;
        };
        if t_us >= t_last {
            return p_last;
        }
        let mut prev = self.history[0];
        if t_us <= prev.0 {
            return prev.1;
        }
        for &(t, p) in self.history.iter().skip(1) {
            if t >= t_us {
                let f = (t_us - prev.0) as f64 / (t - prev.0) as f64;
                return lerp(&prev.1, &p, f);
            }
            prev = (t, p);
        }
        p_last
    }

    fn publish(&mut self, now: Instant, m: Measurement, t_us: u64) {
        let age = (t_us - m.captured_us).min(u64::from(u16::MAX)) as u16;
        let status = self.status();
        let od = self.node.od_mut();
        let _ = od.set_i32(0x2000, 1, to_i32(m.measured.y * 1e6));
        let _ = od.set_i32(0x2000, 2, to_i32(m.measured.z * 1e6));
        let _ = od.set_i32(0x2000, 3, to_i32(m.measured.beta.to_degrees() * 1e6));
        let _ = od.set_u8(0x2001, 0, status);
        let _ = od.set_u16(0x2002, 0, m.frame as u16);
        let _ = od.set_u16(0x2004, 0, age);
        self.node.notify_changed_all(
            now,
            &[
                (0x2000, 1),
                (0x2000, 2),
                (0x2000, 3),
                (0x2001, 0),
                (0x2002, 0),
                (0x2004, 0),
            ],
        );
        self.published = Some((m, t_us));
        self.published_count += 1;
    }

    /// Feed a received frame; a SYNC runs the TPDOs.
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) -> Handled {
        let handled = self.node.handle_frame(now, frame, &mut NoGuard);
        if let Handled::Sync { counter } = handled {
            self.node.process_sync(now, counter);
        }
        self.process_node_events();
        handled
    }

    pub fn handle_timeout(&mut self, now: Instant) {
        self.node.handle_timeout(now);
        self.process_node_events();
    }

    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.node.poll_transmit()
    }

    pub fn poll_outgoing(&mut self) -> Option<Outgoing> {
        self.node.poll_outgoing()
    }

    pub fn poll_timeout(&self) -> Option<Instant> {
        self.node.poll_timeout()
    }

    fn process_node_events(&mut self) {
        while let Some(e) = self.node.poll_event() {
            if let NodeEvent::Reset(_) = e {
                let p = &self.params;
                let (vendor, product, period) = (p.vendor_id, p.product_code, p.camera_period_ms);
                let od = self.node.od_mut();
                let _ = od.set_u32(0x1018, 1, vendor);
                let _ = od.set_u32(0x1018, 2, product);
                let _ = od.set_u16(0x2003, 0, period);
                let _ = od.set_u8(0x2001, 0, STATUS_LEFT_OK | STATUS_RIGHT_OK);
                self.published = None;
            }
        }
    }

    // ---- getters -------------------------------------------------------------------------

    pub fn params(&self) -> &VisionParams {
        &self.params
    }
    pub fn node_id(&self) -> NodeId {
        self.params.node
    }
    pub fn node(&self) -> &CanopenNode {
        &self.node
    }
    pub fn od(&self) -> &ObjectDictionary {
        self.node.od()
    }
    /// The frame published last and when (simulated us).
    pub fn published(&self) -> Option<(Measurement, u64)> {
        self.published
    }
    /// Frames captured so far.
    pub fn frames_captured(&self) -> u64 {
        self.frames
    }
    /// Frames published so far.
    pub fn frames_published(&self) -> u64 {
        self.published_count
    }
    /// 64-bit words drawn from the noise stream (for determinism checks).
    pub fn rng_word_pos(&self) -> u128 {
        self.rng.get_word_pos()
    }
}
