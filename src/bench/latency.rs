//! `hilgate bench latency`: the real-time thread's wake-up latency on this machine, no bus.
//!
//! A thread set up like the gateway's ([`crate::harness::rt::apply`], `[realtime]` with the
//! bench's `--priority`/`--cpu`) sleeps `cycles` times to absolute deadlines `period` apart
//! (deadline k = start + k * period, so errors never accumulate) and measures, after each
//! wake, now minus the deadline: what `cyclictest` measures. Two sleep primitives:
//!
//! - [`Primitive::Nanosleep`]: `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`
//!   ([`crate::harness::rt::AbsoluteSleep`]), cyclictest's own;
//! - [`Primitive::Ppoll`]: `ppoll(2)` on no descriptor with the timeout recomputed from the
//!   absolute deadline before each call: the way the gateway's loop waits on SocketCAN before
//!   SYNC runs (`crate::harness::realtime`; while SYNC runs it uses the absolute sleep), a
//!   relative sleep rounded by the kernel's timer slack (none at SCHED_FIFO).

use std::time::{Duration, Instant};

use canbus::MonotonicClock;
use nix::sys::time::TimeSpec;
use serde::Serialize;

use crate::harness::rt::{self, AbsoluteSleep, RtReport, RtRequest};
use crate::run::timing::{histogram, percentile_us};

/// The sleep the bench measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Primitive {
    /// `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`.
    Nanosleep,
    /// `ppoll` with the timeout recomputed from the absolute deadline.
    Ppoll,
}

/// What to measure.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    pub cycles: u32,
    pub period: Duration,
    pub primitive: Primitive,
    /// The thread's set-up.
    pub request: RtRequest,
}

/// Percentiles of the wake-up latency (us, nanosecond resolution).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// The bench's result.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub cycles: u32,
    pub period_us: u64,
    pub primitive: Primitive,
    #[serde(flatten)]
    pub latency: Percentiles,
    /// Wake-ups later than one period (a deadline missed).
    pub overruns: u64,
    /// What the thread asked for and was granted.
    pub realtime: RtReport,
    /// Log2 histogram: `(lower bound us, count)`, bucket k holds [2^k, 2^(k+1)) us, bucket 0
    /// also everything under 1 us.
    pub histogram: Vec<(u64, u64)>,
}

/// The percentiles of latencies `ns` (any order).
#[must_use]
pub fn percentiles(ns: &mut [u64]) -> Percentiles {
    ns.sort_unstable();
    Percentiles {
        p50_us: percentile_us(ns, 0.5),
        p99_us: percentile_us(ns, 0.99),
        p999_us: percentile_us(ns, 0.999),
        max_us: ns.last().map_or(0.0, |&m| m as f64 / 1e3),
    }
}

/// Why the bench could not run.
#[derive(Debug, thiserror::Error)]
pub enum LatencyError {
    #[error("cannot start the measuring thread: {0}")]
    Thread(std::io::Error),
    #[error("{primitive:?} failed: {errno}")]
    Sleep {
        primitive: Primitive,
        errno: nix::errno::Errno,
    },
}

/// Runs the bench on a new thread set up by `opts.request`.
pub fn measure(opts: &Options) -> Result<Report, LatencyError> {
    let opts = *opts;
    let handle = std::thread::Builder::new()
        .name("hilgate-rt-bench".into())
        .stack_size(opts.request.stack_size())
        .spawn(move || {
            // Allocated before the set-up: mlockall(MCL_CURRENT) locks it, no fault in the loop.
            let mut ns = vec![0u64; opts.cycles as usize];
            let realtime = rt::apply(&opts.request);
            sample(&opts, &mut ns).map(|()| (ns, realtime))
        })
        .map_err(LatencyError::Thread)?;
    let (mut ns, realtime) = handle
        .join()
        .unwrap_or_else(|p| std::panic::resume_unwind(p))?;
    let period_ns = opts.period.as_nanos() as u64;
    let overruns = ns.iter().filter(|&&v| v > period_ns).count() as u64;
    let histogram = histogram(&ns);
    Ok(Report {
        cycles: opts.cycles,
        period_us: opts.period.as_micros() as u64,
        primitive: opts.primitive,
        latency: percentiles(&mut ns),
        overruns,
        realtime,
        histogram,
    })
}

fn sample(opts: &Options, ns: &mut [u64]) -> Result<(), LatencyError> {
    let clock = MonotonicClock::new();
    let sleep = AbsoluteSleep::new(clock).map_err(|errno| LatencyError::Sleep {
        primitive: opts.primitive,
        errno,
    })?;
    let start = Instant::now() + opts.period;
    for (k, slot) in ns.iter_mut().enumerate() {
        let deadline = start + opts.period * k as u32;
        let late = match opts.primitive {
            Primitive::Nanosleep => sleep.sleep_until(deadline),
            Primitive::Ppoll => ppoll_until(deadline),
        }
        .map_err(|errno| LatencyError::Sleep {
            primitive: opts.primitive,
            errno,
        })?;
        *slot = late.as_nanos() as u64;
    }
    Ok(())
}

/// `ppoll` on no descriptor until `deadline`, the timeout recomputed from it before each
/// call (an early return sleeps again); returns now minus the deadline.
fn ppoll_until(deadline: Instant) -> nix::Result<Duration> {
    loop {
        let now = Instant::now();
        if now >= deadline {
            return Ok(now - deadline);
        }
        let left = TimeSpec::from(deadline - now);
        match nix::poll::ppoll(&mut [], Some(left), None) {
            Ok(_) | Err(nix::errno::Errno::EINTR) => {}
            Err(e) => return Err(e),
        }
    }
}

/// The text report: a short table and the histogram.
#[must_use]
pub fn render(r: &Report) -> String {
    let mut out = format!(
        "hilgate bench latency: {} wake-ups every {} us ({:?})\n{}\n",
        r.cycles,
        r.period_us,
        r.primitive,
        r.realtime.render_line()
    );
    out += "         p50       p99       p99.9     max  (us)\n";
    let l = r.latency;
    out += &format!(
        "wake  {:>9.1} {:>9.1} {:>9.1} {:>9.1}\n",
        l.p50_us, l.p99_us, l.p999_us, l.max_us
    );
    out += &format!("overruns (later than one period): {}\n", r.overruns);
    let most = r
        .histogram
        .iter()
        .map(|&(_, c)| c)
        .max()
        .unwrap_or(1)
        .max(1);
    for &(lo, c) in &r.histogram {
        let bar = "#".repeat(((c * 50).div_ceil(most)) as usize);
        let label = if lo == 1 {
            "<2 us".to_string()
        } else {
            format!("{lo}-{} us", lo * 2)
        };
        out += &format!("{label:>14} {c:>8} {bar}\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles_of_a_known_sample() {
        let mut ns: Vec<u64> = (1..=1000).rev().map(|i| i * 1000).collect();
        let p = percentiles(&mut ns);
        assert_eq!(p.p50_us, 500.0);
        assert_eq!(p.p99_us, 990.0);
        assert_eq!(p.p999_us, 999.0);
        assert_eq!(p.max_us, 1000.0);
        assert_eq!(percentile_us(&[], 0.5), 0.0);
        assert_eq!(percentile_us(&[7000], 0.999), 7.0);
    }

    #[test]
    fn the_histogram_buckets_by_powers_of_two() {
        let h = histogram(&[0, 500, 1_500, 2_000, 3_999, 9_000]);
        assert_eq!(h, vec![(1, 3), (2, 2), (4, 0), (8, 1)]);
    }
}
