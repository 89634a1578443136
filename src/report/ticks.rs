//! "Nice" axis ticks (steps of 1, 2 or 5 times a power of ten) and their labels.

/// An axis' range and tick step: `lo` and `hi` are what the axis spans, ticks are the
/// multiples of `step` inside it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisRange {
    /// Lower end of the axis (data units).
    pub lo: f64,
    /// Upper end of the axis (data units).
    pub hi: f64,
    /// Distance between ticks (data units): 1, 2 or 5 times a power of ten.
    pub step: f64,
}

/// The nice step (1, 2 or 5 times a power of ten) that splits `span` into about `target`
/// intervals (at least one): the raw step `span / target` rounded to the nearest of them.
pub fn nice_step(span: f64, target: usize) -> f64 {
    let target = target.max(1) as f64;
    let raw = if span.is_finite() && span > 0.0 {
        span / target
    } else {
        1.0
    };
    let mag = 10f64.powi(log10_floor(raw));
    let frac = raw / mag;
    // Nearest of 1, 2, 5, 10 on a log scale-ish: the step whose count is closest to target.
    let nice = if frac < 1.5 {
        1.0
    } else if frac < 3.5 {
        2.0
    } else if frac < 7.5 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

impl AxisRange {
    /// An axis that covers `[lo, hi]` and ends on ticks, with about `target` intervals. An
    /// empty or degenerate range (no data, or one value) is widened around its value.
    pub fn nice(lo: f64, hi: f64, target: usize) -> AxisRange {
        let (lo, hi) = widen(lo, hi);
        let step = nice_step(hi - lo, target);
        let a = (lo / step).floor() * step;
        let b = (hi / step).ceil() * step;
        AxisRange { lo: a, hi: b, step }
    }

    /// An axis that spans exactly `[lo, hi]` (e.g. a window or an equal-aspect range), with
    /// ticks at the multiples of a nice step inside it.
    pub fn exact(lo: f64, hi: f64, target: usize) -> AxisRange {
        let (lo, hi) = widen(lo, hi);
        AxisRange {
            lo,
            hi,
            step: nice_step(hi - lo, target),
        }
    }

    /// The tick values: the multiples of `step` in `[lo, hi]` (ends included, up to rounding).
    pub fn ticks(&self) -> Vec<f64> {
        let eps = self.step * 1e-9;
        let first = (self.lo / self.step - 1e-9).ceil() as i64;
        let mut out = Vec::new();
        let mut k = first;
        loop {
            let v = k as f64 * self.step;
            if v > self.hi + eps || out.len() > 1000 {
                break;
            }
            // A tick at 0 printed as "-0" looks wrong: snap tiny values to 0.
            out.push(if v.abs() < eps { 0.0 } else { v });
            k += 1;
        }
        out
    }

    /// The span `hi - lo`.
    pub fn span(&self) -> f64 {
        self.hi - self.lo
    }
}

/// floor(log10(x)), robust to log10 of an exact power of ten landing just below it.
fn log10_floor(x: f64) -> i32 {
    (x.log10() + 1e-9).floor() as i32
}

fn widen(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if hi - lo > f64::EPSILON * hi.abs().max(lo.abs()).max(1e-300) * 8.0 {
        return (lo, hi);
    }
    let d = if lo.abs() > 0.0 { lo.abs() * 0.1 } else { 1.0 };
    (lo - d, hi + d)
}

/// The label of tick `v` on an axis with step `step`: as many decimals as the step needs,
/// scientific notation for steps of 10^5 and more or below 10^-3.
pub fn format_tick(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".to_string();
    }
    let e_step = log10_floor(step.abs());
    if !(-3..5).contains(&e_step) {
        let e_v = log10_floor(v.abs());
        let digits = (e_v - e_step).max(0) as usize;
        let s = format!("{v:.digits$e}");
        return s;
    }
    let decimals = (-e_step).max(0) as usize;
    // Steps like 0.25 do not occur (1, 2, 5 only), so `decimals` digits are exact.
    format!("{v:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_one_two_or_five_times_a_power_of_ten() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(close(nice_step(10.0, 5), 2.0));
        assert!(close(nice_step(9.552, 6), 2.0));
        assert!(close(nice_step(100.0, 4), 20.0));
        assert!(close(nice_step(0.7, 7), 0.1));
        assert!(close(nice_step(0.0031, 5), 0.0005));
        assert!(close(nice_step(1.2e6, 5), 200_000.0));
        for span in [1e-6, 0.37, 3.0, 47.0, 999.0, 2.5e7] {
            let s = nice_step(span, 6);
            let m = s / 10f64.powf(s.log10().floor());
            assert!(
                [1.0, 2.0, 5.0].iter().any(|n| (m - n).abs() < 1e-9),
                "{span}: {s}"
            );
            let n = span / s;
            assert!((2.0..=12.0).contains(&n), "{span}: {s} gives {n} intervals");
        }
    }

    #[test]
    fn a_nice_range_covers_the_data_and_ends_on_ticks() {
        let r = AxisRange::nice(-0.357, 0.0568, 5);
        assert!((r.step - 0.1).abs() < 1e-12);
        assert!(
            (r.lo + 0.4).abs() < 1e-12 && (r.hi - 0.1).abs() < 1e-12,
            "{r:?}"
        );
        let t = r.ticks();
        assert_eq!(t.len(), 6, "{t:?}");
        assert_eq!(t[4], 0.0);
        assert!((t[0] - r.lo).abs() < 1e-12 && (t[5] - r.hi).abs() < 1e-12);
        let r = AxisRange::nice(0.0, 9.552, 8);
        assert_eq!((r.lo, r.hi, r.step), (0.0, 10.0, 1.0));
        assert_eq!(r.ticks().len(), 11);
    }

    #[test]
    fn degenerate_ranges_are_widened() {
        let r = AxisRange::nice(5.0, 5.0, 5);
        assert!(r.lo < 5.0 && r.hi > 5.0, "{r:?}");
        let r = AxisRange::nice(0.0, 0.0, 5);
        assert!(r.lo < 0.0 && r.hi > 0.0, "{r:?}");
        let r = AxisRange::nice(f64::NAN, 1.0, 5);
        assert_eq!((r.lo, r.hi), (0.0, 1.0));
        let r = AxisRange::exact(3.0, 1.0, 4);
        assert_eq!((r.lo, r.hi), (1.0, 3.0));
    }

    #[test]
    fn exact_ranges_keep_their_ends_and_tick_inside() {
        let r = AxisRange::exact(-61.3, 58.2, 6);
        assert_eq!((r.lo, r.hi), (-61.3, 58.2));
        assert!((r.step - 20.0).abs() < 1e-12);
        assert_eq!(r.ticks(), vec![-60.0, -40.0, -20.0, 0.0, 20.0, 40.0]);
    }

    #[test]
    fn labels_have_the_decimals_the_step_needs() {
        assert_eq!(format_tick(0.0, 0.1), "0");
        assert_eq!(format_tick(-0.30000000000000004, 0.1), "-0.3");
        assert_eq!(format_tick(2.0, 0.5), "2.0");
        assert_eq!(format_tick(40.0, 20.0), "40");
        assert_eq!(format_tick(0.015, 0.005), "0.015");
        assert_eq!(format_tick(2e7, 1e7), "2e7");
        assert_eq!(format_tick(1.5e7, 5e6), "1.5e7");
        assert_eq!(format_tick(-2e-4, 1e-4), "-2e-4");
    }
}
