//! The timing figures of a paced run: what the real-time loop measured of each cycle
//! ([`LoopTiming`], docs/realtime.md "What each mode measures"), gathered on the
//! non-real-time side and summarised as percentiles and log2 histograms for `summary.json`
//! (`timing`) and `summary.txt`.
//!
//! Lockstep runs measure none of it (no thread keeps time): their summary's `timing` is null.

use serde::Serialize;

use crate::harness::realtime::{LoopTiming, RtCounters};

/// Nearest-rank percentile `q` (0..=1) of sorted `ns`, in us; 0 when empty.
#[must_use]
pub fn percentile_us(sorted_ns: &[u64], q: f64) -> f64 {
    if sorted_ns.is_empty() {
        return 0.0;
    }
    let rank = (q * sorted_ns.len() as f64).ceil() as usize;
    sorted_ns[rank.clamp(1, sorted_ns.len()) - 1] as f64 / 1e3
}

/// Log2 histogram of `ns` in us: `(lower bound us, count)`, bucket k holds [2^k, 2^(k+1)) us,
/// bucket 0 also everything under 1 us; up to the highest non-empty bucket.
#[must_use]
pub fn histogram(ns: &[u64]) -> Vec<(u64, u64)> {
    let mut counts = [0u64; 64];
    for &v in ns {
        let us = v / 1000;
        let k = if us == 0 { 0 } else { us.ilog2() as usize };
        counts[k] += 1;
    }
    let last = counts.iter().rposition(|&c| c > 0).unwrap_or(0);
    (0..=last).map(|k| (1u64 << k, counts[k])).collect()
}

/// One figure's distribution (us).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spread {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    /// Samples the figures are of.
    pub samples: u64,
    /// See [`histogram`].
    pub histogram: Vec<(u64, u64)>,
}

impl Spread {
    /// The spread of `ns` (any order); `None` when empty (nothing was measured).
    #[must_use]
    pub fn of(mut ns: Vec<u64>) -> Option<Spread> {
        if ns.is_empty() {
            return None;
        }
        ns.sort_unstable();
        Some(Spread {
            p50: percentile_us(&ns, 0.5),
            p99: percentile_us(&ns, 0.99),
            p999: percentile_us(&ns, 0.999),
            max: ns.last().map_or(0.0, |&m| m as f64 / 1e3),
            samples: ns.len() as u64,
            histogram: histogram(&ns),
        })
    }

    fn line(&self) -> String {
        format!(
            "{:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8}",
            self.p50, self.p99, self.p999, self.max, self.samples
        )
    }
}

/// Where "SYNC to the last RPDO" is read: no bus shell gives kernel TX time stamps yet, so it
/// is always the two send calls (docs/realtime.md).
pub const SYNC_TO_LAST_RPDO_SOURCE: &str = "send calls (not kernel TX time stamps)";

/// `summary.json` `timing`: a paced run's measured cycle timing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingSummary {
    /// Cycles that came with the loop's timing.
    pub cycles: u64,
    /// Wake-up latency at every measured deadline of the cycles (SYNC and compute): actual
    /// wake minus deadline.
    pub wake_latency_us: Option<Spread>,
    /// The compute wake-up to the last RPDO handed to the socket.
    pub compute_us: Option<Spread>,
    /// SYNC to the last RPDO, read as [`TimingSummary::sync_to_last_rpdo_source`] says.
    pub sync_to_last_rpdo_us: Option<Spread>,
    pub sync_to_last_rpdo_source: &'static str,
    /// Cycles whose last RPDO went out after the next SYNC was due, or that followed skipped
    /// SYNC periods; counted apart from missed TPDOs (`missed_tpdos` of the summary).
    pub overruns: u64,
    /// SYNC periods skipped because the loop woke more than a period late.
    pub skipped_syncs: u64,
    /// Every measured wake-up of the loop while SYNC ran (heartbeat deadlines included), and
    /// the worst of them (us).
    pub deadline_wakes: u64,
    pub worst_wake_us: f64,
    /// Events the real-time queue dropped (it was full).
    pub dropped_events: u64,
    /// Frames the bus refused to send.
    pub send_errors: u64,
}

/// Gathers the timing of each cycle (non-real-time side: it allocates).
#[derive(Debug, Clone, Default)]
pub struct TimingBuilder {
    cycles: u64,
    wake_ns: Vec<u64>,
    compute_ns: Vec<u64>,
    sync_to_last_ns: Vec<u64>,
    overruns: u64,
}

impl TimingBuilder {
    /// One cycle's timing.
    pub fn add(&mut self, t: &LoopTiming) {
        self.cycles += 1;
        let late = |ns: i64| ns.max(0) as u64;
        self.wake_ns.extend(t.sync_wake_ns.map(late));
        self.wake_ns.extend(t.compute_wake_ns.map(late));
        self.compute_ns.extend(t.compute_ns);
        self.sync_to_last_ns.extend(t.sync_to_last_rpdo_ns);
        self.overruns += u64::from(t.overrun);
    }

    /// Pools `other`'s cycles into these.
    pub fn merge(&mut self, other: TimingBuilder) {
        self.cycles += other.cycles;
        self.wake_ns.extend(other.wake_ns);
        self.compute_ns.extend(other.compute_ns);
        self.sync_to_last_ns.extend(other.sync_to_last_ns);
        self.overruns += other.overruns;
    }

    /// The summary, with the loop's counters and the gateway's skipped SYNCs.
    pub fn summary(&self, counters: &RtCounterValues, skipped_syncs: u64) -> TimingSummary {
        TimingSummary {
            cycles: self.cycles,
            wake_latency_us: Spread::of(self.wake_ns.clone()),
            compute_us: Spread::of(self.compute_ns.clone()),
            sync_to_last_rpdo_us: Spread::of(self.sync_to_last_ns.clone()),
            sync_to_last_rpdo_source: SYNC_TO_LAST_RPDO_SOURCE,
            overruns: self.overruns,
            skipped_syncs,
            deadline_wakes: counters.deadline_wakes,
            worst_wake_us: counters.worst_wake_late_ns as f64 / 1e3,
            dropped_events: counters.dropped_events,
            send_errors: counters.send_errors,
        }
    }
}

/// A snapshot of [`RtCounters`] after the loop ended.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RtCounterValues {
    pub deadline_wakes: u64,
    pub worst_wake_late_ns: u64,
    pub dropped_events: u64,
    pub send_errors: u64,
}

impl From<&RtCounters> for RtCounterValues {
    fn from(c: &RtCounters) -> Self {
        use std::sync::atomic::Ordering::Relaxed;
        RtCounterValues {
            deadline_wakes: c.deadline_wakes.load(Relaxed),
            worst_wake_late_ns: c.worst_wake_late_ns.load(Relaxed),
            dropped_events: c.dropped_events.load(Relaxed),
            send_errors: c.send_errors.load(Relaxed),
        }
    }
}

/// The `summary.txt` lines of `t`.
#[must_use]
pub fn render(t: &TimingSummary) -> String {
    let mut out = format!(
        "timing of {} cycles (us)      p50       p99     p99.9       max  samples\n",
        t.cycles
    );
    let rows = [
        ("wake-up latency", &t.wake_latency_us),
        ("compute", &t.compute_us),
        ("SYNC to last RPDO", &t.sync_to_last_rpdo_us),
    ];
    for (name, s) in rows {
        let figures = s
            .as_ref()
            .map_or_else(|| "not measured".to_string(), Spread::line);
        out += &format!("{name:<24} {figures}\n");
    }
    out += &format!(
        "SYNC to last RPDO from {}; deadline overruns {}, skipped SYNCs {}, worst wake-up {:.1} us \
         of {} deadline wake-ups, events dropped {}, send errors {}\n",
        t.sync_to_last_rpdo_source,
        t.overruns,
        t.skipped_syncs,
        t.worst_wake_us,
        t.deadline_wakes,
        t.dropped_events,
        t.send_errors
    );
    for (name, s) in rows {
        if let Some(s) = s {
            let buckets: Vec<String> = s
                .histogram
                .iter()
                .filter(|(_, n)| *n > 0)
                .map(|(lo, n)| format!("{lo}-{}: {n}", lo * 2))
                .collect();
            out += &format!("{name} histogram (us: cycles): {}\n", buckets.join(", "));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_histogram() {
        let ns: Vec<u64> = (1..=1000).map(|k| k * 1000).collect();
        let s = Spread::of(ns).unwrap();
        assert_eq!((s.p50, s.p99, s.p999, s.max), (500.0, 990.0, 999.0, 1000.0));
        assert_eq!(s.samples, 1000);
        assert_eq!(s.histogram[0], (1, 1));
        assert_eq!(s.histogram[9], (512, 489));
        assert_eq!(s.histogram.iter().map(|b| b.1).sum::<u64>(), 1000);
        assert!(
            Spread::of(vec![]).is_none(),
            "nothing measured is no figure"
        );
    }

    #[test]
    fn a_cycle_without_timing_adds_no_sample() {
        let mut b = TimingBuilder::default();
        b.add(&LoopTiming::default());
        b.add(&LoopTiming {
            sync_wake_ns: Some(40_000),
            compute_wake_ns: Some(-5),
            compute_ns: Some(12_000),
            sync_to_last_rpdo_ns: Some(1_512_000),
            overrun: true,
        });
        let s = b.summary(&RtCounterValues::default(), 0);
        assert_eq!(s.cycles, 2);
        let w = s.wake_latency_us.unwrap();
        assert_eq!((w.samples, w.max, w.p50), (2, 40.0, 0.0));
        assert_eq!(s.compute_us.unwrap().samples, 1);
        assert_eq!(s.overruns, 1);
        assert!(render(&b.summary(&RtCounterValues::default(), 3)).contains("skipped SYNCs 3"));
    }
}
