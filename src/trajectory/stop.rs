//! A controlled stop of any trajectory by a smooth time warp.
//!
//! After a stop request at `t_s` with ramp `R`, the reference follows the original path at a
//! warped time `tau(t)` whose rate falls from 1 to 0 over `R` with a raised-cosine
//! deceleration (`tau'' = -(1/R)(1 - cos(2 pi (t - t_s) / R))`), so the pose stays on the
//! planned path and comes to rest at `tau = t_s + R/2`. The jets follow by the chain rule:
//! `q' = q_tau tau'`, `q'' = q_tautau tau'^2 + q_tau tau''`,
//! `q''' = q_tautautau tau'^3 + 3 q_tautau tau' tau'' + q_tau tau'''`. Continuous in `q`,
//! `q'`, `q''` at the request if `R > 0`.

use super::jet::PoseJet;
use super::plan::{Phase, Trajectory};

/// A trajectory that can be brought to rest on its path (see the module doc).
#[derive(Debug, Clone)]
pub struct Stoppable<T> {
    inner: T,
    stop: Option<(f64, f64)>,
}

impl<T: Trajectory> Stoppable<T> {
    /// Wraps `inner`; until [`Stoppable::request_stop`] it is unchanged.
    pub fn new(inner: T) -> Self {
        Self { inner, stop: None }
    }

    /// The wrapped trajectory.
    pub fn inner(&self) -> &T {
        &self.inner
    }

    /// Requests a stop at `t_s` (s) within `ramp_s` (s, `> 0`; a non-positive or non-finite
    /// ramp stops at once, with a velocity jump). A second request keeps the earlier stop.
    pub fn request_stop(&mut self, t_s: f64, ramp_s: f64) {
        if self.stop.is_none() && t_s.is_finite() {
            let ramp = if ramp_s.is_finite() && ramp_s > 0.0 {
                ramp_s
            } else {
                0.0
            };
            self.stop = Some((t_s, ramp));
        }
    }

    /// The time from which the reference is at rest, if a stop was requested.
    pub fn rest_time(&self) -> Option<f64> {
        self.stop.map(|(t, r)| t + r)
    }

    /// `[tau, tau', tau'', tau''']` at `t`.
    fn warp(&self, t: f64) -> [f64; 4] {
        match self.stop {
            Some((ts, ramp)) if t > ts => {
                if ramp == 0.0 {
                    return [ts, 0.0, 0.0, 0.0];
                }
                let phase = Phase::RampDown {
                    phi0: ts,
                    omega: 1.0,
                    duration: ramp,
                };
                let tau = (t - ts).min(ramp);
                let mut w = phase.sample_at(tau);
                if t - ts >= ramp {
                    w[1] = 0.0;
                    w[2] = 0.0;
                    w[3] = 0.0;
                }
                w
            }
            _ => [t, 1.0, 0.0, 0.0],
        }
    }
}

impl<T: Trajectory> Trajectory for Stoppable<T> {
    fn sample(&self, t: f64) -> PoseJet {
        let [tau, w1, w2, w3] = self.warp(t);
        let j = self.inner.sample(tau);
        if w1 == 1.0 && w2 == 0.0 && w3 == 0.0 {
            return j;
        }
        PoseJet {
            q: j.q,
            qd: j.qd * w1,
            qdd: j.qdd * (w1 * w1) + j.qd * w2,
            qddd: j.qddd * (w1 * w1 * w1) + j.qdd * (3.0 * w1 * w2) + j.qd * w3,
        }
    }

    fn duration(&self) -> f64 {
        match self.stop {
            Some((ts, ramp)) => self.inner.duration().min(ts + ramp),
            None => self.inner.duration(),
        }
    }
}
