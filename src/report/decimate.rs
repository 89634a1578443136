//! Fewer points for the same picture.
//!
//! - Time series: per pixel column, the first, lowest, highest and last sample, in time order
//!   ("M4" aggregation). Every extreme survives, so chattering shows as the band it is, and a
//!   10 s run at 500 Hz (5000 samples) becomes at most 4 points per column (under 3000 for
//!   a 700 px wide plot, usually far fewer where a curve is smooth).
//! - XY curves (the YZ circle): a point is kept when it is at least `min_px` from the last
//!   kept one, plus the last point.
//!
//! Non-finite samples (NaN: `null` in the log) split a curve into runs; each run is decimated
//! on its own and drawn as its own sub-path.

/// A point in pixels.
pub type Px = (f64, f64);

/// Decimates the time series (`xs[i]`, `ys[i]`), already mapped to pixels, to at most four
/// points per pixel column: first, min, max, last (in index order, duplicates dropped).
/// Returns the runs between non-finite samples.
pub fn min_max_columns(points: impl IntoIterator<Item = Px>) -> Vec<Vec<Px>> {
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
        let key = x.floor() as i64;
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

/// Decimates an XY curve in pixels: keeps a point when it is at least `min_px` from the last
/// kept one, and always the first and last point of each run.
pub fn by_distance(points: impl IntoIterator<Item = Px>, min_px: f64) -> Vec<Vec<Px>> {
    let mut runs = Vec::new();
    let mut run: Vec<Px> = Vec::new();
    let mut pending: Option<Px> = None;
    let flush = |run: &mut Vec<Px>, pending: &mut Option<Px>, runs: &mut Vec<Vec<Px>>| {
        if let Some(p) = pending.take() {
            run.push(p);
        }
        if !run.is_empty() {
            runs.push(std::mem::take(run));
        }
    };
    for (x, y) in points {
        if !(x.is_finite() && y.is_finite()) {
            flush(&mut run, &mut pending, &mut runs);
            continue;
        }
        match run.last() {
            None => run.push((x, y)),
            Some(&(lx, ly)) => {
                if (x - lx).hypot(y - ly) >= min_px {
                    run.push((x, y));
                    pending = None;
                } else {
                    pending = Some((x, y));
                }
            }
        }
    }
    flush(&mut run, &mut pending, &mut runs);
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let runs = min_max_columns(pts.iter().copied());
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
        let runs = min_max_columns(pts.iter().copied());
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
        let runs = min_max_columns(pts);
        assert_eq!(
            runs,
            vec![vec![(0.0, 1.0), (1.0, 2.0)], vec![(3.0, 4.0), (4.0, 5.0)]]
        );
        let runs = by_distance(pts, 0.1);
        assert_eq!(runs.len(), 2);
    }

    #[test]
    fn xy_curves_keep_points_a_minimum_distance_apart_and_their_ends() {
        // A circle of radius 100 px in 5000 steps (0.126 px apart).
        let pts: Vec<Px> = (0..=5000)
            .map(|i| {
                let a = i as f64 / 5000.0 * std::f64::consts::TAU;
                (100.0 * a.cos(), 100.0 * a.sin())
            })
            .collect();
        let runs = by_distance(pts.iter().copied(), 1.0);
        assert_eq!(runs.len(), 1);
        let r = &runs[0];
        assert!(r.len() < 700 && r.len() > 500, "{}", r.len());
        assert_eq!(r[0], pts[0]);
        assert_eq!(*r.last().unwrap(), pts[5000]);
        for w in r[..r.len() - 1].windows(2) {
            assert!((w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) >= 1.0);
        }
    }
}
