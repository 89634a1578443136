//! The soak process's resident memory: `VmRSS` and `VmHWM` from `/proc/self/status`, sampled
//! after each run, and what "memory flat" comes to as numbers (first, last, max, and the
//! least-squares slope per 100 runs and per hour of wall time).

use serde::Serialize;

/// One sample (KiB).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// After this many runs.
    pub runs: u64,
    /// Wall time since the soak began (s).
    pub wall_s: f64,
    pub rss_kib: u64,
    /// The peak resident set so far.
    pub hwm_kib: u64,
}

/// `VmRSS` and `VmHWM` (KiB) of this process; `None` where `/proc/self/status` has none
/// (not Linux).
pub fn read() -> Option<(u64, u64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    parse(&status)
}

/// `VmRSS` and `VmHWM` (KiB) from the text of a `/proc/<pid>/status`.
pub fn parse(status: &str) -> Option<(u64, u64)> {
    let field = |name: &str| {
        status.lines().find_map(|l| {
            let rest = l.strip_prefix(name)?.strip_prefix(':')?;
            rest.trim()
                .trim_end_matches("kB")
                .trim()
                .parse::<u64>()
                .ok()
        })
    };
    Some((field("VmRSS")?, field("VmHWM")?))
}

/// The memory figures of a soak.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MemoryReport {
    pub samples: u64,
    pub first_rss_kib: u64,
    pub last_rss_kib: u64,
    pub max_rss_kib: u64,
    pub min_rss_kib: u64,
    /// `VmHWM` at the last sample: the peak resident set of the whole soak.
    pub hwm_kib: u64,
    /// Least-squares slope of the resident set over the run count (KiB per 100 runs);
    /// `None` with fewer than 2 samples.
    pub slope_kib_per_100_runs: Option<f64>,
    /// The same over wall time (KiB per hour).
    pub slope_kib_per_hour: Option<f64>,
    /// The drift of the floor: the smallest `VmRSS` of the last third of the samples less
    /// that of the middle third, per 100 runs between their mean run counts (`None`: fewer
    /// than 6 samples). The first third is the warm-up (the allocator's pools grow to their
    /// working size over the first hundreds of runs). The allocator also hands freed buffers
    /// back to the system after some runs and not after others, so the resident set can jump
    /// by megabytes from one sample to the next; a leak raises the floor, the jumps do not.
    pub floor_drift_kib_per_100_runs: Option<f64>,
}

/// See [`MemoryReport::floor_drift_kib_per_100_runs`].
fn floor_drift(samples: &[Sample]) -> Option<f64> {
    let third = samples.len() / 3;
    if third < 2 {
        return None;
    }
    let (first, last) = (
        &samples[third..2 * third],
        &samples[samples.len() - third..],
    );
    let floor = |s: &[Sample]| s.iter().map(|x| x.rss_kib).min().unwrap_or(0) as f64;
    let mean_runs = |s: &[Sample]| s.iter().map(|x| x.runs as f64).sum::<f64>() / s.len() as f64;
    let span = mean_runs(last) - mean_runs(first);
    (span > 0.0).then(|| (floor(last) - floor(first)) / span * 100.0)
}

/// The least-squares slope of `y` over `x` (`None`: fewer than 2 points, or every `x` equal).
pub fn slope(points: &[(f64, f64)]) -> Option<f64> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The report of `samples` (`None`: no sample).
pub fn report(samples: &[Sample]) -> Option<MemoryReport> {
    let first = samples.first()?;
    let last = samples.last()?;
    let rss = |s: &Sample| s.rss_kib as f64;
    let by_runs: Vec<_> = samples.iter().map(|s| (s.runs as f64, rss(s))).collect();
    let by_hours: Vec<_> = samples
        .iter()
        .map(|s| (s.wall_s / 3600.0, rss(s)))
        .collect();
    Some(MemoryReport {
        samples: samples.len() as u64,
        first_rss_kib: first.rss_kib,
        last_rss_kib: last.rss_kib,
        max_rss_kib: samples.iter().map(|s| s.rss_kib).max().unwrap_or(0),
        min_rss_kib: samples.iter().map(|s| s.rss_kib).min().unwrap_or(0),
        hwm_kib: last.hwm_kib,
        slope_kib_per_100_runs: slope(&by_runs).map(|s| s * 100.0),
        slope_kib_per_hour: slope(&by_hours),
        floor_drift_kib_per_100_runs: floor_drift(samples),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_fields_are_read_in_kib() {
        let text = "Name:\thilgate\nVmPeak:\t  9000 kB\nVmHWM:\t    5120 kB\nVmRSS:\t    4096 kB\n";
        assert_eq!(parse(text), Some((4096, 5120)));
        assert_eq!(parse("Name:\tx\n"), None);
    }

    #[test]
    fn this_process_has_a_resident_set() {
        let (rss, hwm) = read().expect("/proc/self/status");
        assert!(rss > 0 && hwm >= rss, "{rss} {hwm}");
    }

    #[test]
    fn the_slope_is_the_least_squares_fit() {
        assert_eq!(slope(&[(0.0, 10.0)]), None);
        assert_eq!(slope(&[(1.0, 10.0), (1.0, 12.0)]), None);
        let s = slope(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]).unwrap();
        assert!((s - 2.0).abs() < 1e-12, "{s}");
        let sample = |runs, rss| Sample {
            runs,
            wall_s: runs as f64 * 36.0,
            rss_kib: rss,
            hwm_kib: 9000,
        };
        let r = report(&[sample(1, 1000), sample(2, 1000), sample(3, 1003)]).unwrap();
        assert_eq!(
            (r.first_rss_kib, r.last_rss_kib, r.max_rss_kib),
            (1000, 1003, 1003)
        );
        assert!((r.slope_kib_per_100_runs.unwrap() - 150.0).abs() < 1e-9);
        // 1.5 KiB per run, a run every 36 s: 100 runs an hour.
        assert!((r.slope_kib_per_hour.unwrap() - 150.0).abs() < 1e-9);
        assert_eq!(r.floor_drift_kib_per_100_runs, None);
    }

    #[test]
    fn the_floor_drift_ignores_the_allocators_jumps_and_sees_a_leak() {
        let sample = |runs: u64, rss| Sample {
            runs,
            wall_s: runs as f64,
            rss_kib: rss,
            hwm_kib: 40000,
        };
        // Flat with jumps of 12 MB at some runs: a large slope, no drift.
        let jumpy: Vec<_> = (1..=30)
            .map(|n| sample(n, if n % 7 < 3 { 32000 } else { 20000 }))
            .collect();
        let r = report(&jumpy).unwrap();
        assert_eq!(r.floor_drift_kib_per_100_runs, Some(0.0));
        assert_eq!((r.min_rss_kib, r.max_rss_kib), (20000, 32000));
        // 10 KiB a run under the same jumps: about 1000 KiB per 100 runs (the floors fall on
        // runs 11 and 24: 130 KiB over the 10 runs between the thirds' means).
        let leak: Vec<_> = (1..=30)
            .map(|n| sample(n, if n % 7 < 3 { 32000 } else { 20000 } + 10 * n))
            .collect();
        let d = report(&leak).unwrap().floor_drift_kib_per_100_runs.unwrap();
        assert!((d - 1300.0).abs() < 1e-9, "{d}");
        // A warm-up in the first third does not count.
        let warm: Vec<_> = (1..=30)
            .map(|n| sample(n, if n < 8 { 17000 + 2000 * n } else { 36000 }))
            .collect();
        assert_eq!(
            report(&warm).unwrap().floor_drift_kib_per_100_runs,
            Some(0.0)
        );
    }
}
