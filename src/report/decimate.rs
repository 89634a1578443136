//! Fewer points for the same picture.
//!
//! - Time series: per pixel column, the first, lowest, highest and last sample, in time order
//!   ("M4" aggregation). Every extreme survives, so chattering shows as the band it is, and a
//!   10 s run at 500 Hz (5000 samples) becomes at most 4 points per column (under 3000 for
//!   a 700 px wide plot, usually far fewer where a curve is smooth).
//! - XY curves (the YZ circle): a streaming line simplification that keeps the curve within
//!   a fraction of a pixel of the original ([`simplify_xy`]).
//!
//! Non-finite samples (NaN: `null` in the log) split a curve into runs; each run is decimated
//! on its own and drawn as its own sub-path.

/// A point (x, y): in data units, or in pixels.
pub type Px = (f64, f64);

/// Decimates the time series of `points` (x, y) to at most four points per pixel column:
/// first, min, max, last (in index order, duplicates dropped). `column` is the pixel column
/// of an x value (the points stay in data units). Returns the runs between non-finite
/// samples.
pub fn min_max_columns(
    points: impl IntoIterator<Item = Px>,
    column: impl Fn(f64) -> i64,
) -> Vec<Vec<Px>> {
    let mut runs = Vec::new();
    let mut run: Vec<Px> = Vec::new();
    let mut col: Option<Column> = None;
    for (x, y) in points {
        if !(x.is_finite() && y.is_finite()) {
            if let Some(c) = col.take() {
                c.emit(&mut run);
            }
            if !run.is_empty() {
                runs.push(std::mem::take(&mut run));
            }
            continue;
        }
        let key = column(x);
        match &mut col {
            Some(c) if c.key == key => c.add((x, y)),
            _ => {
                if let Some(c) = col.take() {
                    c.emit(&mut run);
                }
                col = Some(Column::new(key, (x, y)));
            }
        }
    }
    if let Some(c) = col.take() {
        c.emit(&mut run);
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// The four points one pixel column keeps, with the sample index order of min and max.
#[derive(Debug)]
struct Column {
    key: i64,
    n: usize,
    first: Px,
    last: Px,
    /// (index in the column, point); in pixels a *low* y value is the top of the plot, but
    /// which is which does not matter: both ends are kept.
    min: (usize, Px),
    max: (usize, Px),
}

impl Column {
    fn new(key: i64, p: Px) -> Column {
        Column {
            key,
            n: 1,
            first: p,
            last: p,
            min: (0, p),
            max: (0, p),
        }
    }

    fn add(&mut self, p: Px) {
        if p.1 < self.min.1.1 {
            self.min = (self.n, p);
        }
        if p.1 > self.max.1.1 {
            self.max = (self.n, p);
        }
        self.last = p;
        self.n += 1;
    }

    fn emit(self, out: &mut Vec<Px>) {
        let last_i = self.n - 1;
        let mut pts = [(0, self.first), self.min, self.max, (last_i, self.last)];
        pts.sort_by_key(|&(i, _)| i);
        let mut prev: Option<usize> = None;
        for (i, p) in pts {
            if prev != Some(i) {
                out.push(p);
                prev = Some(i);
            }
        }
    }
}

/// Simplifies an XY curve in pixels: drops every point that lies within `tol_px` of the
/// segment between the points kept either side of it (a streaming line simplification: the
/// segment from the last kept point grows while every point since stays within `tol_px`).
/// Straight moves become their end points, a dwell one point, curves keep the points their
/// curvature needs; at most [`MAX_SPAN`] points are dropped in a row.
pub fn simplify_xy(points: impl IntoIterator<Item = Px>, tol_px: f64) -> Vec<Vec<Px>> {
    let mut runs = Vec::new();
    let mut run: Vec<Px> = Vec::new();
    let mut pending: Vec<Px> = Vec::new();
    let flush = |run: &mut Vec<Px>, pending: &mut Vec<Px>, runs: &mut Vec<Vec<Px>>| {
        if let Some(&p) = pending.last() {
            run.push(p);
        }
        pending.clear();
        if !run.is_empty() {
            runs.push(std::mem::take(run));
        }
    };
    for p in points {
        if !(p.0.is_finite() && p.1.is_finite()) {
            flush(&mut run, &mut pending, &mut runs);
            continue;
        }
        let Some(&a) = run.last() else {
            run.push(p);
            continue;
        };
        let fits = pending.len() < MAX_SPAN
            && pending.iter().all(|&q| segment_distance(q, a, p) <= tol_px);
        if !fits && let Some(&last) = pending.last() {
            run.push(last);
            pending.clear();
        }
        pending.push(p);
    }
    flush(&mut run, &mut pending, &mut runs);
    runs
}

/// Longest run of points [`simplify_xy`] drops in a row (bounds its cost per point).
pub const MAX_SPAN: usize = 256;

/// Distance from `q` to the segment `a`-`b`.
fn segment_distance(q: Px, a: Px, b: Px) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((q.0 - a.0) * dx + (q.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (q.0 - a.0 - t * dx).hypot(q.1 - a.1 - t * dy)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn px_column(x: f64) -> i64 {
        x.floor() as i64
    }

    #[test]
    fn every_column_keeps_its_extremes_in_time_order() {
        // 10 samples per pixel column over 50 columns; a spike in column 7.
        let pts: Vec<Px> = (0..500)
            .map(|i| {
                let x = i as f64 / 10.0;
                let y = if i == 73 {
                    -400.0
                } else if i == 77 {
                    900.0
                } else {
                    (i as f64 * 0.37).sin() * 10.0
                };
                (x, y)
            })
            .collect();
        let runs = min_max_columns(pts.iter().copied(), px_column);
        assert_eq!(runs.len(), 1);
        let r = &runs[0];
        assert!(r.len() <= 4 * 50, "{}", r.len());
        assert!(r.len() >= 2 * 50);
        let ymin = r.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let ymax = r.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!((ymin, ymax), (-400.0, 900.0));
        // The spike's column: first, min (i = 73), max (i = 77), last, in that order.
        let col7: Vec<Px> = r.iter().copied().filter(|p| p.0.floor() == 7.0).collect();
        assert_eq!(col7.len(), 4);
        assert_eq!(col7[1], (7.3, -400.0));
        assert_eq!(col7[2], (7.7, 900.0));
        assert!(col7.windows(2).all(|w| w[0].0 < w[1].0));
        // Each column's own extremes are kept, not only the global ones.
        for c in 0..50 {
            let orig = pts.iter().filter(|p| p.0.floor() == c as f64);
            let lo = orig.clone().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let hi = orig.map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            let kept: Vec<f64> = r
                .iter()
                .filter(|p| p.0.floor() == c as f64)
                .map(|p| p.1)
                .collect();
            assert!(kept.contains(&lo) && kept.contains(&hi), "column {c}");
        }
    }

    #[test]
    fn sparse_data_is_kept_whole() {
        let pts: Vec<Px> = (0..20).map(|i| (i as f64 * 3.0, i as f64)).collect();
        let runs = min_max_columns(pts.iter().copied(), px_column);
        assert_eq!(runs, vec![pts]);
    }

    #[test]
    fn non_finite_samples_split_the_curve() {
        let pts = [
            (0.0, 1.0),
            (1.0, 2.0),
            (2.0, f64::NAN),
            (3.0, 4.0),
            (4.0, 5.0),
        ];
        let runs = min_max_columns(pts, px_column);
        assert_eq!(
            runs,
            vec![vec![(0.0, 1.0), (1.0, 2.0)], vec![(3.0, 4.0), (4.0, 5.0)]]
        );
        let runs = simplify_xy(pts, 0.1);
        assert_eq!(runs.len(), 2);
    }

    /// Largest distance of any of `pts` from the polyline `kept`.
    fn deviation(pts: &[Px], kept: &[Px]) -> f64 {
        pts.iter()
            .map(|&q| {
                kept.windows(2)
                    .map(|w| segment_distance(q, w[0], w[1]))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn xy_curves_keep_their_shape_within_the_tolerance() {
        // A circle of radius 100 px in 5000 steps (0.126 px apart).
        let pts: Vec<Px> = (0..=5000)
            .map(|i| {
                let a = i as f64 / 5000.0 * std::f64::consts::TAU;
                (100.0 * a.cos(), 100.0 * a.sin())
            })
            .collect();
        let runs = simplify_xy(pts.iter().copied(), 0.25);
        assert_eq!(runs.len(), 1);
        let r = &runs[0];
        // Chords with a sagitta of 0.25 px on r = 100 px: about 14 px long, 45 of them.
        assert!(r.len() > 30 && r.len() < 120, "{}", r.len());
        assert_eq!(r[0], pts[0]);
        assert_eq!(*r.last().unwrap(), pts[5000]);
        assert!(deviation(&pts, r) <= 0.25 + 1e-9, "{}", deviation(&pts, r));
    }

    #[test]
    fn straight_moves_and_dwells_shrink_to_their_ends() {
        // A move, a dwell with sub-pixel noise, a move back at a right angle.
        let mut pts: Vec<Px> = (0..=1000).map(|i| (i as f64 * 0.3, 50.0)).collect();
        pts.extend((0..500).map(|i| {
            (
                300.0 + 0.05 * (i as f64).sin(),
                50.0 + 0.05 * (i as f64).cos(),
            )
        }));
        pts.extend((0..=1000).map(|i| (300.0, 50.0 + i as f64 * 0.2)));
        let runs = simplify_xy(pts.iter().copied(), 0.25);
        let r = &runs[0];
        // The ends, the corner, and a point every MAX_SPAN samples at most.
        assert!(r.len() <= pts.len() / MAX_SPAN + 4, "{r:?}");
        assert!(deviation(&pts, r) <= 0.25 + 1e-9);
        assert_eq!(*r.last().unwrap(), (300.0, 250.0));
    }
}
