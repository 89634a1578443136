//! The lumped disturbance `d(t)` of eq. 16, one independent seeded stream per chain.
//!
//! `d_i(t) = amplitude * U_i[k]` with `U_i[k]` uniform in `[0, 1)` (the paper's
//! `2000 * rand`), held over the window `k = floor(t / hold)`. A sub-step takes the sample of
//! the window its start falls in; one sample is drawn per window that some sub-step starts
//! in, in window order, from stream [`Stream::Disturbance`] of the chain. With an amplitude of
//! 0 nothing is drawn.
//!
//! The sample is added to the motor's `theta'''` (see [`crate::plant::DriveMotor`]).

use rand_chacha::ChaCha8Rng;

use crate::plant::Chain;
use crate::rng::{Stream, stream, uniform01};

/// The disturbance generator of the four motors.
#[derive(Debug, Clone, PartialEq)]
pub struct Disturbance {
    amplitude: f64,
    hold_us: u64,
    rngs: [ChaCha8Rng; 4],
    /// Start of the next window (us); `0` before the first sample.
    next_window_us: u64,
    values: [f64; 4],
}

impl Disturbance {
    /// `amplitude * rand` held for `hold_us` (at least 1 us), seeded from `seed`.
    #[must_use]
    pub fn new(seed: u64, amplitude: f64, hold_us: u32) -> Self {
        Self {
            amplitude,
            hold_us: u64::from(hold_us.max(1)),
            rngs: Chain::ALL.map(|c| stream(seed, Stream::Disturbance(c))),
            next_window_us: 0,
            values: [0.0; 4],
        }
    }

    /// The amplitude (rad/s^3).
    #[must_use]
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// The values for a sub-step starting at `t_us`, drawing new samples when a new window
    /// starts. `t_us` must not decrease from call to call.
    #[inline]
    pub fn at(&mut self, t_us: u64) -> [f64; 4] {
        if self.amplitude == 0.0 {
            return [0.0; 4];
        }
        // Times only increase, so a new window starts when t reaches the next boundary.
        if t_us >= self.next_window_us {
            self.next_window_us = (t_us / self.hold_us + 1) * self.hold_us;
            for (v, rng) in self.values.iter_mut().zip(self.rngs.iter_mut()) {
                *v = self.amplitude * uniform01(rng);
            }
        }
        self.values
    }

    /// The values in force (zero before the first sub-step).
    #[must_use]
    pub fn values(&self) -> [f64; 4] {
        self.values
    }

    /// How many 32-bit words each chain's stream has produced (for determinism checks).
    #[must_use]
    pub fn word_positions(&self) -> [u128; 4] {
        [0, 1, 2, 3].map(|i| self.rngs[i].get_word_pos())
    }
}
