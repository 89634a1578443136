//! `hilgate bench logging`: the real-time cycle's timing with and without MCAP logging
//! (see `crate::bench::logging`); `hilgate bench latency`: the real-time thread's wake-up
//! latency without a bus (`crate::bench::latency`). They print figures; they assert nothing
//! about them.

use std::path::PathBuf;

use clap::Subcommand;

use super::CliError;
use super::config_cmd;
use crate::bench::{latency, logging};

#[derive(Debug, Subcommand)]
pub(crate) enum BenchCmd {
    /// Cycle timing (wake latency, SYNC to last RPDO, wake-up to last RPDO) of paced
    /// in-process runs with and without run.mcap, measured in the same invocation.
    Logging {
        /// Configuration file (default: the embedded config/default.toml).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Rounds; each runs once without and once with logging (alternating order).
        #[arg(long, default_value_t = 3)]
        rounds: u32,
        /// Motion per run (s), at most 3600.
        #[arg(long, default_value_t = 4.0, value_name = "S")]
        duration_s: f64,
        /// Folder for the runs (round-N-off, round-N-on).
        #[arg(long, value_name = "DIR", default_value = "runs/bench-logging")]
        out: PathBuf,
        /// Print the report as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Cycle timing of one paced in-process run served live (`--foxglove`) with a client
    /// connecting halfway: the cycles before and after it (docs/live.md).
    Live {
        /// Configuration file (default: the embedded config/default.toml).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Motion of the run (s), at most the trajectory's (the default circle: about 10 s;
        /// the client connects about halfway through it).
        #[arg(long, default_value_t = 8.0, value_name = "S")]
        duration_s: f64,
        /// Folder of the run.
        #[arg(long, value_name = "DIR", default_value = "runs/bench-live")]
        out: PathBuf,
        /// Print the report as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Wake-up latency of the real-time thread's sleep to absolute deadlines, no bus (what
    /// cyclictest measures): p50, p99, p99.9, max and a histogram.
    Latency {
        /// Configuration file for the `[realtime]` set-up (default: the embedded one).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Wake-ups to measure, 1..=10000000.
        #[arg(long, default_value_t = 10_000, value_name = "N")]
        cycles: u32,
        /// Period between deadlines (us), 10..=1000000.
        #[arg(long, default_value_t = 1000, value_name = "P")]
        period_us: u64,
        /// SCHED_FIFO priority 1..=99, 0: SCHED_OTHER (default: `[realtime] priority`).
        #[arg(long, value_name = "N")]
        priority: Option<u8>,
        /// Pin the thread to this CPU (default: `[realtime] cpu`).
        #[arg(long, value_name = "C")]
        cpu: Option<usize>,
        /// The sleep: nanosleep (clock_nanosleep TIMER_ABSTIME, the gateway loop's sleep while
        /// SYNC runs) or ppoll (its bus wait before, timeout recomputed from the deadline).
        #[arg(long, default_value = "nanosleep", value_name = "nanosleep|ppoll")]
        primitive: String,
        /// Print the report as one JSON object.
        #[arg(long)]
        json: bool,
    },
}

pub(crate) fn run(cmd: BenchCmd) -> Result<(), CliError> {
    let (config, rounds, duration_s, out, json) = match cmd {
        BenchCmd::Logging {
            config,
            rounds,
            duration_s,
            out,
            json,
        } => (config, rounds, duration_s, out, json),
        BenchCmd::Live {
            config,
            duration_s,
            out,
            json,
        } => return live(config, duration_s, out, json),
        BenchCmd::Latency {
            config,
            cycles,
            period_us,
            priority,
            cpu,
            primitive,
            json,
        } => {
            return bench_latency(config, cycles, period_us, priority, cpu, &primitive, json);
        }
    };
    if rounds == 0 {
        return Err(CliError::bad_input("--rounds 0: give at least one round"));
    }
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 3600.0) {
        return Err(CliError::bad_input(format!(
            "--duration-s {duration_s}: give a positive number of seconds, at most 3600"
        )));
    }
    let opts = logging::Options {
        config: config_cmd::load(config.as_deref())?,
        rounds,
        duration_s,
        folder: out,
    };
    let report = logging::measure(&opts, |round, on| {
        tracing::info!(round = round + 1, logging = on, "bench round done");
    })
    .map_err(|e| match e {
        crate::run::RunError::Setup(m) => CliError::bad_input(m),
        other => CliError::failure(other.to_string()),
    })?;
    if json {
        say!("{}", serde_json::to_string(&report).unwrap_or_default());
    } else {
        say_raw!("{}", logging::render(&report));
    }
    Ok(())
}

fn bench_latency(
    config: Option<PathBuf>,
    cycles: u32,
    period_us: u64,
    priority: Option<u8>,
    cpu: Option<usize>,
    primitive: &str,
    json: bool,
) -> Result<(), CliError> {
    if !(1..=10_000_000).contains(&cycles) {
        return Err(CliError::bad_input(format!(
            "--cycles {cycles}: give 1 ..= 10000000 wake-ups"
        )));
    }
    if !(10..=1_000_000).contains(&period_us) {
        return Err(CliError::bad_input(format!(
            "--period-us {period_us}: give 10 ..= 1000000 us"
        )));
    }
    if let Some(p) = priority
        && p > 99
    {
        return Err(CliError::bad_input(format!(
            "--priority {p}: give 1..=99 (SCHED_FIFO) or 0 (SCHED_OTHER)"
        )));
    }
    if let Some(c) = cpu
        && c > hilgate_config::MAX_CPU
    {
        return Err(CliError::bad_input(format!(
            "--cpu {c}: give a CPU index 0..={}",
            hilgate_config::MAX_CPU
        )));
    }
    let primitive = match primitive {
        "nanosleep" => latency::Primitive::Nanosleep,
        "ppoll" => latency::Primitive::Ppoll,
        other => {
            return Err(CliError::bad_input(format!(
                "--primitive `{other}`: give nanosleep or ppoll"
            )));
        }
    };
    let mut rt = config_cmd::load(config.as_deref())?.realtime;
    if let Some(p) = priority {
        rt.priority = p;
    }
    if cpu.is_some() {
        rt.cpu = cpu;
    }
    let opts = latency::Options {
        cycles,
        period: std::time::Duration::from_micros(period_us),
        primitive,
        request: crate::harness::rt::RtRequest::from(&rt),
    };
    let report = latency::measure(&opts).map_err(|e| CliError::failure(e.to_string()))?;
    report.realtime.warn_refused("hilgate-bench");
    if json {
        say!("{}", serde_json::to_string(&report).unwrap_or_default());
    } else {
        say_raw!("{}", latency::render(&report));
    }
    Ok(())
}

/// `hilgate bench live` (`crate::live::bench`).
fn live(
    config: Option<PathBuf>,
    duration_s: f64,
    out: PathBuf,
    json: bool,
) -> Result<(), CliError> {
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 3600.0) {
        return Err(CliError::bad_input(format!(
            "--duration-s {duration_s}: give 0 < S <= 3600 seconds"
        )));
    }
    let opts = crate::live::bench::Options {
        config: config_cmd::load(config.as_deref())?,
        duration_s,
        folder: out,
    };
    let report =
        crate::live::bench::measure(&opts).map_err(|e| CliError::failure(e.to_string()))?;
    if json {
        say!("{}", serde_json::to_string(&report).unwrap_or_default());
    } else {
        say_raw!("{}", crate::live::bench::render(&report));
    }
    Ok(())
}
