//! From the windows' sums to Table 1's figures: per point the mean over the repetitions of
//! the per-dwell means, its error against the desired pose, its spread over the
//! repetitions, and the maxima over the points.

use mechanism::Pose;
use serde::Serialize;

use super::dwell::{Sums, Windows};

/// A pose in the paper's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseMm {
    pub y_mm: f64,
    pub z_mm: f64,
    pub beta_deg: f64,
}

impl PoseMm {
    /// From y, z (m), beta (rad).
    #[must_use]
    pub fn from_si(q: Pose) -> Self {
        Self {
            y_mm: q.y * 1e3,
            z_mm: q.z * 1e3,
            beta_deg: q.beta.to_degrees(),
        }
    }

    fn to_array(self) -> [f64; 3] {
        [self.y_mm, self.z_mm, self.beta_deg]
    }

    fn from_array(a: [f64; 3]) -> Self {
        Self {
            y_mm: a[0],
            z_mm: a[1],
            beta_deg: a[2],
        }
    }
}

/// Measured minus desired.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseError {
    pub y_mm: f64,
    pub z_mm: f64,
    /// Distance in the YZ plane, `hypot(e_y, e_z)` (the paper's "error in the YZ plane").
    pub yz_mm: f64,
    pub beta_deg: f64,
}

impl PoseError {
    /// `measured - desired`.
    #[must_use]
    pub fn between(measured: &PoseMm, desired: &PoseMm) -> Self {
        let y = measured.y_mm - desired.y_mm;
        let z = measured.z_mm - desired.z_mm;
        Self {
            y_mm: y,
            z_mm: z,
            yz_mm: y.hypot(z),
            beta_deg: measured.beta_deg - desired.beta_deg,
        }
    }
}

/// One dwell's averages.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DwellMean {
    pub rep: u32,
    /// The averaging window in motion time (us since motion cycle 0), capture time of
    /// the vision frames: `[from_us, to_us)`.
    pub from_us: u64,
    pub to_us: u64,
    /// Vision samples averaged.
    pub samples: u32,
    pub measured: PoseMm,
}

/// One point of the table for one controller.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointResult {
    /// `P1` .. `P13`.
    pub point: String,
    pub desired: PoseMm,
    /// Mean over the repetitions of the per-dwell means of the vision samples.
    pub measured: PoseMm,
    pub error: PoseError,
    /// Sample standard deviation of the per-dwell means over the repetitions (0 for one).
    pub spread: PoseMm,
    /// The same mean of the simulator's true pose (at every SYNC of the windows): what the
    /// measurement would give without noise and bias. `None` over a bus (`hilgate campaign
    /// --bus`): the gateway sees only the vision node there.
    pub actual: Option<PoseMm>,
    pub actual_error: Option<PoseError>,
    /// Vision samples averaged, over all repetitions.
    pub samples: u32,
    pub dwells: Vec<DwellMean>,
}

/// The maxima over the points.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Maxima {
    pub yz_mm: f64,
    pub yz_point: String,
    pub y_mm: f64,
    pub z_mm: f64,
    /// max |e_beta|.
    pub beta_deg: f64,
    pub beta_point: String,
}

impl Maxima {
    /// The maxima of `errors` (named by `points`); `None` for no points.
    #[must_use]
    pub fn of<'a>(rows: impl IntoIterator<Item = (&'a str, PoseError)>) -> Option<Self> {
        let mut m: Option<Maxima> = None;
        for (name, e) in rows {
            let cur = m.get_or_insert_with(|| Maxima {
                yz_mm: e.yz_mm,
                yz_point: name.to_string(),
                y_mm: 0.0,
                z_mm: 0.0,
                beta_deg: e.beta_deg.abs(),
                beta_point: name.to_string(),
            });
            if e.yz_mm > cur.yz_mm {
                cur.yz_mm = e.yz_mm;
                cur.yz_point = name.to_string();
            }
            if e.beta_deg.abs() > cur.beta_deg {
                cur.beta_deg = e.beta_deg.abs();
                cur.beta_point = name.to_string();
            }
            cur.y_mm = cur.y_mm.max(e.y_mm.abs());
            cur.z_mm = cur.z_mm.max(e.z_mm.abs());
        }
        m
    }
}

/// A dwell that got no vision sample.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "no vision sample in the dwell at P{point} of repetition {rep} (window {from_us}..{to_us} us): \
     the run stopped early, or the vision node sends too rarely for the dwell"
)]
pub struct EmptyDwell {
    pub point: usize,
    pub rep: u32,
    pub from_us: u64,
    pub to_us: u64,
}

fn mean_std(values: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let n = values.len() as f64;
    let mut mean = [0.0; 3];
    for v in values {
        for (m, x) in mean.iter_mut().zip(v) {
            *m += x / n;
        }
    }
    let mut var = [0.0; 3];
    if values.len() > 1 {
        for v in values {
            for ((s, x), m) in var.iter_mut().zip(v).zip(mean) {
                *s += (x - m) * (x - m) / (n - 1.0);
            }
        }
    }
    (mean, var.map(f64::sqrt))
}

/// Table 1's rows for one controller from the averager's windows and sums.
///
/// # Errors
/// [`EmptyDwell`] for a window without a vision sample.
pub fn points(windows: &Windows, sums: &[Sums]) -> Result<Vec<PointResult>, EmptyDwell> {
    let mut out = Vec::with_capacity(windows.points());
    for p in 1..=windows.points() {
        let desired = PoseMm::from_si(windows.desired(p));
        let mut dwells = Vec::new();
        let mut means = Vec::new();
        let mut truths = Some(Vec::new());
        let mut samples = 0;
        for (w, s) in windows
            .windows()
            .iter()
            .zip(sums)
            .filter(|(w, _)| w.point == p)
        {
            let empty = EmptyDwell {
                point: p,
                rep: w.rep,
                from_us: w.from_us,
                to_us: w.to_us,
            };
            let m = PoseMm::from_si(s.measured_mean().ok_or(empty.clone())?);
            let t = s.truth_mean().map(PoseMm::from_si);
            means.push(m.to_array());
            truths = truths.zip(t).map(|(mut v, t)| {
                v.push(t.to_array());
                v
            });
            samples += s.samples;
            dwells.push(DwellMean {
                rep: w.rep,
                from_us: w.from_us,
                to_us: w.to_us,
                samples: s.samples,
                measured: m,
            });
        }
        let (mean, std) = mean_std(&means);
        let measured = PoseMm::from_array(mean);
        let actual = truths.map(|t| PoseMm::from_array(mean_std(&t).0));
        out.push(PointResult {
            point: format!("P{p}"),
            desired,
            measured,
            error: PoseError::between(&measured, &desired),
            spread: PoseMm::from_array(std),
            actual,
            actual_error: actual.map(|a| PoseError::between(&a, &desired)),
            samples,
            dwells,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_std_over_repetitions() {
        let (m, s) = mean_std(&[[1.0, 2.0, 0.0], [3.0, 2.0, 0.0]]);
        assert_eq!(m, [2.0, 2.0, 0.0]);
        assert!((s[0] - 2f64.sqrt()).abs() < 1e-15);
        assert_eq!(s[1], 0.0);
        let (_, one) = mean_std(&[[5.0, 5.0, 5.0]]);
        assert_eq!(one, [0.0; 3]);
    }

    #[test]
    fn maxima_take_the_yz_distance_and_the_absolute_beta() {
        let d = PoseMm::from_array([0.0; 3]);
        let a = PoseError::between(&PoseMm::from_array([0.3, -0.4, -0.02]), &d);
        let b = PoseError::between(&PoseMm::from_array([-0.45, 0.0, 0.01]), &d);
        assert!((a.yz_mm - 0.5).abs() < 1e-12);
        let m = Maxima::of([("P1", a), ("P2", b)]).unwrap();
        assert!((m.yz_mm - 0.5).abs() < 1e-12);
        assert_eq!(m.yz_point, "P1");
        assert!((m.y_mm - 0.45).abs() < 1e-12);
        assert!((m.z_mm - 0.4).abs() < 1e-12);
        assert!((m.beta_deg - 0.02).abs() < 1e-12);
        assert_eq!(m.beta_point, "P1");
        assert!(Maxima::of([]).is_none());
    }
}
