//! Vision calibration at rest: the slider offsets of chains 1-3 that the encoders cannot see.
//!
//! The gateway's kinematics turn the measured slider positions into the pose it believes
//! (eq. 7-9 with the nominal geometry). A slider that sits `err_i` away from where the nominal
//! inverse kinematics put it for the true pose (a homing or assembly error, hil-sim's
//! `simulation.perturbation.geometry_error_mm`) shifts the true pose by about `J^-1 err` with
//! nothing in the encoder loop to notice. The vision node measures the true pose (plus its
//! noise and bias), so at rest, before the motion,
//!
//! ```text
//! err_i = z_i (measured, eq. 9: z = p theta / 2 pi) - IK_i(pose measured by vision),  i = 1..3
//! ```
//!
//! averaged over every new vision frame of the hold. The law then subtracts `err` from the
//! measured sliders, ramped in with a raised cosine while still at rest, so that it drives the
//! true pose, not the believed one, onto the reference. Chain 4 is force-controlled: its offset
//! only changes the internal force, which the force mode absorbs (docs/control.md, section
//! 10c).
//!
//! With the vision noise of the default configuration (0.05 mm, 0.01 deg per frame, 50 frames
//! per second) a 2 s hold leaves about 0.005 mm and 0.001 deg of noise in the offsets. A bias
//! of the vision system goes into the offsets one to one: calibrating makes the mechanism as
//! accurate as the vision system, no more.

use std::f64::consts::TAU;

use mechanism::Geometry;

use crate::gateway::PoseSample;

/// What the calibration hold does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationSettings {
    /// Length of the hold at the start pose (s); 0 turns the calibration off.
    pub hold_s: f64,
    /// Frames arriving in the first `settle_s` of the hold are not used (the vision latency and
    /// the drives settling after enabling).
    pub settle_s: f64,
    /// The offsets ramp in over this long after the hold, still at rest (s).
    pub ramp_s: f64,
    /// Largest accepted offset of any chain (m): a larger one means a wrong homing or a biased
    /// vision system, not a calibration error.
    pub max_offset_m: f64,
    /// Largest fraction of the frames after the settling that may be rejected (status 0x2001
    /// not valid, or occluded); more, and the calibration refuses.
    pub max_invalid_fraction: f64,
}

/// Vision frames of the first 0.25 s of the calibration hold are not used (latency, the drives
/// settling after enabling).
const CALIBRATION_SETTLE_S: f64 = 0.25;
/// The calibrated offsets ramp in over this long, at rest.
const CALIBRATION_RAMP_S: f64 = 0.5;

impl CalibrationSettings {
    /// The vision calibration before the motion, as `config` asks for it
    /// (`controller.vision_calibration_s`, `controller.vision_calibration_max_mm`).
    #[must_use]
    pub fn from_config(config: &hilgate_config::Config) -> Self {
        CalibrationSettings {
            hold_s: config.controller.vision_calibration_s,
            settle_s: CALIBRATION_SETTLE_S.min(0.5 * config.controller.vision_calibration_s),
            ramp_s: CALIBRATION_RAMP_S,
            max_offset_m: config.controller.vision_calibration_max_mm * 1e-3,
            max_invalid_fraction: config.controller.vision_calibration_max_invalid_fraction,
        }
    }

    /// How long the motion waits for the calibration (s): hold plus ramp, 0 when off.
    #[must_use]
    pub fn lead_s(&self) -> f64 {
        if self.hold_s > 0.0 {
            self.hold_s + self.ramp_s
        } else {
            0.0
        }
    }
}

/// Why a calibration hold gave no offsets.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error(
        "vision calibration: {frames} vision frames in the {hold_s} s hold, at least {needed} needed: \
         check that the vision node sends its TPDOs, or set controller.vision_calibration_s = 0"
    )]
    TooFewFrames {
        frames: u32,
        needed: u32,
        hold_s: f64,
    },
    #[error(
        "vision calibration: chain {chain}'s slider is {offset_mm:.3} mm away from where the vision \
         pose puts it (limit controller.vision_calibration_max_mm = {limit_mm} mm): check the \
         homing and the vision system's bias"
    )]
    OffsetTooLarge {
        chain: u8,
        offset_mm: f64,
        limit_mm: f64,
    },
    #[error(
        "vision calibration: {rejected} of the {total} vision frames after the settling were \
         not valid or occluded (limit controller.vision_calibration_max_invalid_fraction = \
         {limit}): check the cameras' view of the marker"
    )]
    TooManyInvalid {
        rejected: u64,
        total: u64,
        limit: f64,
    },
    #[error("vision calibration: the vision pose is outside the workspace")]
    Kinematics,
}

/// The calibration's state: collecting during the hold, then the offsets.
#[derive(Debug, Clone, Copy)]
pub struct VisionCalibration {
    settings: CalibrationSettings,
    sum_m: [f64; 3],
    frames: u32,
    last_frame: Option<u16>,
    /// The run's count of rejected vision frames when the settling ended, and the latest.
    rejected_from: Option<u64>,
    rejected_to: u64,
    /// The offsets of chains 1-3 (m), once the hold is over.
    offset_m: Option<[f64; 3]>,
}

/// At least this many frames make a calibration.
const MIN_FRAMES: u32 = 10;

impl VisionCalibration {
    #[must_use]
    pub fn new(settings: CalibrationSettings) -> Self {
        Self {
            settings,
            sum_m: [0.0; 3],
            frames: 0,
            last_frame: None,
            rejected_from: None,
            rejected_to: 0,
            offset_m: None,
        }
    }

    #[must_use]
    pub fn settings(&self) -> &CalibrationSettings {
        &self.settings
    }

    /// The offsets (m) of chains 1-3 once the hold is over.
    #[must_use]
    pub fn offsets_m(&self) -> Option<[f64; 3]> {
        self.offset_m
    }

    /// One cycle at motion time `t_s` (s since the motion started), with the measured motor
    /// angles of chains 1-3, the latest usable vision sample and the run's count of rejected
    /// vision frames so far (`LawInput::vision_rejected`). Returns the slider corrections (m)
    /// to subtract from the measured sliders at this instant: 0 during the hold, then the
    /// offsets ramped in.
    ///
    /// # Errors
    /// At the end of the hold: too many rejected frames, too few frames, an offset above the
    /// limit. No allocation.
    pub fn update(
        &mut self,
        t_s: f64,
        theta: [f64; 3],
        vision: Option<&PoseSample>,
        rejected: u64,
        geometry: &Geometry,
    ) -> Result<[f64; 3], CalibrationError> {
        let s = self.settings;
        if s.hold_s <= 0.0 {
            return Ok([0.0; 3]);
        }
        if t_s < s.hold_s {
            if t_s >= s.settle_s {
                self.rejected_from.get_or_insert(rejected);
                self.rejected_to = rejected;
            }
            if let Some(v) = vision.filter(|v| Some(v.frame) != self.last_frame) {
                self.last_frame = Some(v.frame);
                if t_s >= s.settle_s {
                    let ik = geometry
                        .inverse_kinematics(&v.pose)
                        .map_err(|_| CalibrationError::Kinematics)?;
                    for i in 0..3 {
                        self.sum_m[i] += theta[i] * geometry.pitch / TAU - ik[i];
                    }
                    self.frames += 1;
                }
            }
            return Ok([0.0; 3]);
        }
        let offset = match self.offset_m {
            Some(o) => o,
            None => {
                let bad = self.rejected_to - self.rejected_from.unwrap_or(self.rejected_to);
                let total = bad + u64::from(self.frames);
                if bad > 0 && bad as f64 > s.max_invalid_fraction * total as f64 {
                    return Err(CalibrationError::TooManyInvalid {
                        rejected: bad,
                        total,
                        limit: s.max_invalid_fraction,
                    });
                }
                if self.frames < MIN_FRAMES {
                    return Err(CalibrationError::TooFewFrames {
                        frames: self.frames,
                        needed: MIN_FRAMES,
                        hold_s: s.hold_s,
                    });
                }
                let n = f64::from(self.frames);
                let o = self.sum_m.map(|x| x / n);
                for (i, v) in o.iter().enumerate() {
                    if v.abs() > s.max_offset_m {
                        return Err(CalibrationError::OffsetTooLarge {
                            chain: i as u8 + 1,
                            offset_mm: v * 1e3,
                            limit_mm: s.max_offset_m * 1e3,
                        });
                    }
                }
                self.offset_m = Some(o);
                o
            }
        };
        let x = if s.ramp_s > 0.0 {
            ((t_s - s.hold_s) / s.ramp_s).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let w = 0.5 - 0.5 * (std::f64::consts::PI * x).cos();
        Ok(offset.map(|o| o * w))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mechanism::Pose;

    fn geometry() -> Geometry {
        hilgate_config::load_default().unwrap().geometry_si()
    }

    fn settings() -> CalibrationSettings {
        CalibrationSettings {
            hold_s: 1.0,
            settle_s: 0.2,
            ramp_s: 0.5,
            max_offset_m: 0.5e-3,
            max_invalid_fraction: 0.2,
        }
    }

    /// Sliders that sit `err` beyond the nominal IK of the true pose; a noiseless vision node.
    fn run(err: [f64; 3], frames_every: u64) -> (VisionCalibration, Vec<[f64; 3]>) {
        let g = geometry();
        let truth = Pose::new(0.0, 0.0, 0.0);
        let ik = g.inverse_kinematics(&truth).unwrap();
        let theta: [f64; 3] = std::array::from_fn(|i| (ik[i] + err[i]) * TAU / g.pitch);
        let mut c = VisionCalibration::new(settings());
        let mut out = Vec::new();
        for k in 0..1000u64 {
            let t = k as f64 * 2e-3;
            let v = PoseSample {
                pose: truth,
                frame: (k / frames_every) as u16,
                cycle: k,
            };
            out.push(c.update(t, theta, Some(&v), 0, &g).unwrap());
        }
        (c, out)
    }

    #[test]
    fn finds_the_slider_offsets_and_ramps_them_in_at_rest() {
        let err = [20e-6, -20e-6, 10e-6];
        let (c, out) = run(err, 10);
        // Frames every 10 cycles from 0.2 s to 1 s: 40.
        assert_eq!(c.frames, 40);
        let o = c.offsets_m().unwrap();
        for i in 0..3 {
            assert!((o[i] - err[i]).abs() < 1e-12, "{o:?}");
        }
        // Nothing during the hold, half way through the ramp, all of it after.
        assert_eq!(out[499], [0.0; 3]);
        assert!((out[625][0] - 0.5 * err[0]).abs() < 1e-12, "{:?}", out[625]);
        assert!((out[999][1] - err[1]).abs() < 1e-15);
    }

    #[test]
    fn too_few_frames_or_a_large_offset_are_refused_with_the_key() {
        let g = geometry();
        let mut c = VisionCalibration::new(settings());
        let e = c.update(1.0, [0.0; 3], None, 0, &g).unwrap_err();
        assert!(
            e.to_string().contains("controller.vision_calibration_s"),
            "{e}"
        );
        assert!(matches!(
            e,
            CalibrationError::TooFewFrames { frames: 0, .. }
        ));

        let g2 = geometry();
        let truth = Pose::new(0.0, 0.0, 0.0);
        let ik = g2.inverse_kinematics(&truth).unwrap();
        let theta: [f64; 3] =
            std::array::from_fn(|i| (ik[i] + if i == 1 { 1e-3 } else { 0.0 }) * TAU / g2.pitch);
        let mut c = VisionCalibration::new(settings());
        let mut last = Ok([0.0; 3]);
        for k in 0..600u64 {
            let v = PoseSample {
                frame: k as u16,
                cycle: k,
                ..PoseSample::default()
            };
            last = c.update(k as f64 * 2e-3, theta, Some(&v), 0, &g2);
            if last.is_err() {
                break;
            }
        }
        match last {
            Err(CalibrationError::OffsetTooLarge { chain: 2, .. }) => {}
            other => panic!("expected chain 2's offset refused, got {other:?}"),
        }
    }

    /// Frames every 10 cycles (2 ms) over a 1 s hold; from 0.2 s on, every `bad_every`-th
    /// frame is rejected by the gateway (not passed on, counted), as an occlusion does.
    fn run_with_rejected(bad_every: u64) -> Result<[f64; 3], CalibrationError> {
        let g = geometry();
        let truth = Pose::new(0.0, 0.0, 0.0);
        let ik = g.inverse_kinematics(&truth).unwrap();
        let theta: [f64; 3] = std::array::from_fn(|i| ik[i] * TAU / g.pitch);
        let mut c = VisionCalibration::new(settings());
        let (mut rejected, mut last) = (0u64, None);
        let mut out = Ok([0.0; 3]);
        for k in 0..600u64 {
            let frame = k / 10;
            if k % 10 == 0 {
                if k >= 100 && frame % bad_every == 0 {
                    rejected += 1;
                } else {
                    last = Some(PoseSample {
                        pose: truth,
                        frame: frame as u16,
                        cycle: k,
                    });
                }
            }
            out = c.update(k as f64 * 2e-3, theta, last.as_ref(), rejected, &g);
            if out.is_err() {
                break;
            }
        }
        out
    }

    #[test]
    fn rejected_frames_beyond_the_fraction_are_refused_with_the_key() {
        // One in five rejected (8 of 40 after the settling): at the limit 0.2, accepted.
        assert!(run_with_rejected(5).is_ok());
        // One in four (10 of 40): refused, naming the key.
        let e = run_with_rejected(4).unwrap_err();
        assert!(
            matches!(
                e,
                CalibrationError::TooManyInvalid {
                    rejected: 10,
                    total: 40,
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .contains("controller.vision_calibration_max_invalid_fraction = 0.2"),
            "{e}"
        );
    }

    #[test]
    fn off_when_the_hold_is_zero() {
        let g = geometry();
        let mut c = VisionCalibration::new(CalibrationSettings {
            hold_s: 0.0,
            ..settings()
        });
        assert_eq!(c.settings().lead_s(), 0.0);
        assert_eq!(c.update(5.0, [1.0; 3], None, 0, &g).unwrap(), [0.0; 3]);
        assert!(c.offsets_m().is_none());
    }
}
