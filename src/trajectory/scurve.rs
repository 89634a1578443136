//! The rest-to-rest jerk-limited ("S-curve", 7-segment) profile of a scalar, used for every
//! point-to-point move.
//!
//! The jerk is piecewise constant, `+j, 0, -j, 0, -j, 0, +j`, over the durations
//! `Tj, Tc, Tj, Tv, Tj, Tc, Tj` (jerk, constant acceleration, jerk, cruise, and the mirror
//! image), so position, velocity and acceleration are continuous and the jerk is bounded by
//! `j`. The durations follow from the limits `v`, `a`, `j` and the distance `L`:
//!
//! * reaching a speed `v` takes `Tj = a/j`, `Tc = v/a - a/j` if `v >= a^2/j`, otherwise
//!   `Tj = sqrt(v/j)`, `Tc = 0` (the acceleration peaks at `sqrt(v j) < a`); the distance
//!   covered while accelerating is `v (2 Tj + Tc) / 2`;
//! * if accelerating and decelerating cover more than `L`, the peak speed is lowered to the
//!   `v` with `v (2 Tj + Tc) = L`: `v = (L^2 j / 4)^(1/3)` when that is below `a^2/j`, else the
//!   positive root of `v^2/a + v a/j = L`.
//!
//! The profile is time-optimal for these limits among profiles of this shape.

/// A planned profile from 0 to `distance`, at rest at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SCurve {
    distance: f64,
    /// Start time of each of the 7 segments, plus the end time.
    t: [f64; 8],
    /// Position, velocity and acceleration at the start of each segment.
    start: [[f64; 3]; 7],
    jerk: [f64; 7],
}

impl SCurve {
    /// A zero-length profile (duration 0).
    #[must_use]
    pub const fn empty() -> Self {
        Self {
            distance: 0.0,
            t: [0.0; 8],
            start: [[0.0; 3]; 7],
            jerk: [0.0; 7],
        }
    }

    /// Plans the move over `distance >= 0` with the speed, acceleration and jerk limits
    /// `v_max`, `a_max`, `j_max` (all `> 0`, finite; units of `distance` per s, s^2, s^3).
    /// Returns `None` for invalid arguments.
    #[must_use]
    pub fn plan(distance: f64, v_max: f64, a_max: f64, j_max: f64) -> Option<Self> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if !(distance.is_finite() && distance >= 0.0 && ok(v_max) && ok(a_max) && ok(j_max)) {
            return None;
        }
        if distance == 0.0 {
            return Some(Self::empty());
        }
        let (a, j) = (a_max, j_max);
        let accel_time = |v: f64| -> (f64, f64) {
            if v >= a * a / j {
                (a / j, v / a - a / j)
            } else {
                ((v / j).sqrt(), 0.0)
            }
        };
        let mut v = v_max;
        let (mut tj, mut tc) = accel_time(v);
        let mut tv = (distance - v * (2.0 * tj + tc)) / v;
        if tv < 0.0 {
            let v_small = (distance * distance * j / 4.0).cbrt();
            v = if v_small <= a * a / j {
                v_small
            } else {
                0.5 * a * (-a / j + (a * a / (j * j) + 4.0 * distance / a).sqrt())
            };
            (tj, tc) = accel_time(v);
            tv = 0.0;
        }
        let durations = [tj, tc, tj, tv, tj, tc, tj];
        let jerk = [j, 0.0, -j, 0.0, -j, 0.0, j];
        let mut t = [0.0; 8];
        let mut start = [[0.0; 3]; 7];
        let mut state = [0.0; 3];
        for i in 0..7 {
            start[i] = state;
            t[i + 1] = t[i] + durations[i];
            state = advance(state, jerk[i], durations[i]);
        }
        Some(Self {
            distance,
            t,
            start,
            jerk,
        })
    }

    /// Total duration (s).
    #[must_use]
    pub fn duration(&self) -> f64 {
        self.t[7]
    }

    /// The distance covered.
    #[must_use]
    pub fn distance(&self) -> f64 {
        self.distance
    }

    /// Peak speed (reached at mid-move).
    #[must_use]
    pub fn peak_speed(&self) -> f64 {
        self.start[3][1]
    }

    /// `[position, velocity, acceleration, jerk]` at time `t` (s from the start). Before the
    /// start the profile is at rest at 0, after the end at rest at `distance`.
    #[must_use]
    pub fn sample(&self, t: f64) -> [f64; 4] {
        if t.is_nan() || t <= 0.0 {
            return [0.0; 4];
        }
        if t >= self.t[7] {
            return [self.distance, 0.0, 0.0, 0.0];
        }
        let mut i = 0;
        while i < 6 && t >= self.t[i + 1] {
            i += 1;
        }
        let tau = t - self.t[i];
        let [p, v, a] = advance(self.start[i], self.jerk[i], tau);
        [p.min(self.distance), v, a, self.jerk[i]]
    }
}

/// Exact integration of constant jerk `j` over `tau` from `[p, v, a]`.
#[inline]
fn advance([p, v, a]: [f64; 3], j: f64, tau: f64) -> [f64; 3] {
    [
        p + tau * (v + tau * (a / 2.0 + tau * j / 6.0)),
        v + tau * (a + tau * j / 2.0),
        a + tau * j,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(distance: f64, v: f64, a: f64, j: f64) -> SCurve {
        let p = SCurve::plan(distance, v, a, j).unwrap();
        let end = p.sample(p.duration());
        assert!((end[0] - distance).abs() < 1e-12 * distance.max(1.0));
        let before_end = p.sample(p.duration() * (1.0 - 1e-12));
        assert!((before_end[0] - distance).abs() < 1e-9 * distance.max(1.0));
        assert!(before_end[1].abs() < 1e-6 * v);
        let n = 2000;
        let (mut vmax, mut amax) = (0.0f64, 0.0f64);
        for k in 0..=n {
            let s = p.sample(p.duration() * f64::from(k) / f64::from(n));
            vmax = vmax.max(s[1].abs());
            amax = amax.max(s[2].abs());
            assert!(s[3].abs() <= j * (1.0 + 1e-12));
        }
        assert!(vmax <= v * (1.0 + 1e-9), "{vmax} > {v}");
        assert!(amax <= a * (1.0 + 1e-9), "{amax} > {a}");
        p
    }

    #[test]
    fn long_move_cruises_at_the_limit() {
        let p = check(1.0, 0.1, 1.0, 10.0);
        assert!((p.peak_speed() - 0.1).abs() < 1e-12);
        // 10 s cruise-dominated: L/v + accel time.
        assert!((p.duration() - (10.0 + 0.1 / 1.0 + 1.0 / 10.0)).abs() < 1e-9);
    }

    #[test]
    fn short_moves_lower_the_peak_speed() {
        for d in [1e-6, 1e-3, 0.01, 0.05, 0.2] {
            check(d, 0.5, 2.0, 20.0);
        }
        // Peak acceleration not reached.
        check(1e-4, 0.5, 2.0, 20.0);
    }

    #[test]
    fn zero_and_invalid() {
        assert_eq!(SCurve::plan(0.0, 1.0, 1.0, 1.0).unwrap().duration(), 0.0);
        assert!(SCurve::plan(-1.0, 1.0, 1.0, 1.0).is_none());
        assert!(SCurve::plan(1.0, 0.0, 1.0, 1.0).is_none());
        assert!(SCurve::plan(1.0, 1.0, f64::NAN, 1.0).is_none());
    }
}
