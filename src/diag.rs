//! Diagnostics: the command line's `tracing` subscriber, and the layer that puts the
//! diagnostics of a run on its log's `/events` and `/log` (docs/diagnostics.md).
//!
//! Every diagnostic is a `tracing` event with fields (`node = 3`, `iface = "can0"`), not a
//! formatted line. [`install`] sets up the subscriber of the CLI:
//!
//! - **What is shown**: `-q` errors only; by default warnings and errors; `-v` info (the
//!   start-up steps), `-vv` debug, `-vvv` trace. Without `-v`/`-q`, a non-empty `RUST_LOG`
//!   (`tracing_subscriber`'s `EnvFilter` syntax: `debug`, `hilgate=debug,mcap=warn`)
//!   chooses instead.
//! - **How**: `--log-format text` (the default) writes one line per event on stderr,
//!   `hilgate: <level>: <message> key=value ...`; `--log-format json` writes one JSON object
//!   per line (`timestamp`, `level`, `target`, `message` and the fields, flattened).
//! - **Into the run log**: while a thread is inside a [`RunLogScope`] (the run sets one on
//!   the threads that work for it: the one that streams the real-time thread's output into
//!   the sink, the simulator's), its info, warning and error events are also queued on that
//!   run's log as [`runlog::Record::Event`] (code: the event's `code` field, else 0), which
//!   the writer puts on `/events` and `/log` (foxglove.Log). The gateway's own events are
//!   there already (the run sink writes them with their codes): they are emitted with the
//!   target [`RUN_EVENTS`], which this layer skips.
//!
//! Nothing here runs on the real-time thread: events born there travel through the
//! wait-free queue to the sink, which emits them (`crate::run`); `tests/diagnostics.rs`
//! checks the whole path from the command line.

use std::cell::RefCell;
use std::fmt::{self, Write as _};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use runlog::{Level as LogLevel, LogSender, Record};
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::Layer;
use tracing_subscriber::filter::{EnvFilter, LevelFilter};
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::layer::{Context, SubscriberExt as _};
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::util::SubscriberInitExt as _;

/// The target of the events the run sink emits for what it also logs itself (the gateway's
/// events, with their codes): the run-log layer skips it, so they are not logged twice.
pub const RUN_EVENTS: &str = "hilgate::events";

/// How diagnostics are written on stderr (`--log-format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LogFormat {
    /// One line per event: `hilgate: warning: message key=value`.
    #[default]
    Text,
    /// One JSON object per line.
    Json,
}

/// What the command line asked to see.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Verbosity {
    /// `-v` given this many times.
    pub verbose: u8,
    /// `-q`.
    pub quiet: bool,
}

/// Why the subscriber could not be installed.
#[derive(Debug, thiserror::Error)]
pub enum DiagError {
    /// `RUST_LOG` does not parse.
    #[error(
        "RUST_LOG `{value}` is not a tracing filter ({reason}); give a level (`debug`) or \
         `target=level` pairs (`hilgate=debug,mcap=warn`), or unset it"
    )]
    BadFilter { value: String, reason: String },
    /// A global subscriber was already installed (a second call).
    #[error("the diagnostics subscriber is already installed")]
    AlreadyInstalled,
}

/// The filter of what is shown: `-q`/`-v` first, then `RUST_LOG` (`rust_log`), else warnings.
pub fn filter(v: Verbosity, rust_log: Option<&str>) -> Result<EnvFilter, DiagError> {
    let level = if v.quiet {
        Some(LevelFilter::ERROR)
    } else {
        match v.verbose {
            0 => None,
            1 => Some(LevelFilter::INFO),
            2 => Some(LevelFilter::DEBUG),
            _ => Some(LevelFilter::TRACE),
        }
    };
    match (level, rust_log.map(str::trim).filter(|s| !s.is_empty())) {
        (Some(level), _) => Ok(EnvFilter::default().add_directive(level.into())),
        (None, Some(text)) => EnvFilter::builder()
            .parse(text)
            .map_err(|e| DiagError::BadFilter {
                value: text.to_string(),
                reason: e.to_string(),
            }),
        (None, None) => Ok(EnvFilter::default().add_directive(LevelFilter::WARN.into())),
    }
}

/// Installs the CLI's subscriber: the stderr output chosen by `format` and `v` (and
/// `RUST_LOG`), and the run-log layer (info and above, whatever is shown).
pub fn install(format: LogFormat, v: Verbosity) -> Result<(), DiagError> {
    let rust_log = std::env::var("RUST_LOG").ok();
    let shown = filter(v, rust_log.as_deref())?;
    let stderr = match format {
        LogFormat::Text => tracing_subscriber::fmt::layer()
            .with_writer(std::io::stderr)
            .with_ansi(false)
            .event_format(TextLine)
            .with_filter(shown)
            .boxed(),
        LogFormat::Json => tracing_subscriber::fmt::layer()
            .with_writer(std::io::stderr)
            .with_ansi(false)
            .json()
            .flatten_event(true)
            .with_current_span(false)
            .with_span_list(false)
            .with_filter(shown)
            .boxed(),
    };
    tracing_subscriber::registry()
        .with(stderr)
        .with(RunLogLayer.with_filter(LevelFilter::INFO))
        .try_init()
        .map_err(|_| DiagError::AlreadyInstalled)
}

/// The text format: `hilgate: <level>: <message> key=value ...`, one line.
#[derive(Debug, Clone, Copy)]
struct TextLine;

impl<S, N> FormatEvent<S, N> for TextLine
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> fmt::Result {
        let level = match *event.metadata().level() {
            Level::ERROR => "error",
            Level::WARN => "warning",
            Level::INFO => "info",
            Level::DEBUG => "debug",
            Level::TRACE => "trace",
        };
        write!(writer, "hilgate: {level}: ")?;
        ctx.field_format().format_fields(writer.by_ref(), event)?;
        writeln!(writer)
    }
}

/// The run time (`t_us` of the run log) the diagnostics of a run are stamped with: the time
/// of the last cycle the run streamed (0 before the first). Shared by the run and its scopes.
#[derive(Debug, Clone, Default)]
pub struct RunClock(Arc<AtomicU64>);

impl RunClock {
    /// The run reached `t_us`.
    pub fn set(&self, t_us: u64) {
        self.0.store(t_us, Ordering::Relaxed);
    }

    /// The last time set.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Where a scope's records go (the run's `LogSender::try_send`, which never waits).
type Queue = Box<dyn Fn(Record)>;

struct Tap {
    queue: Queue,
    clock: RunClock,
}

thread_local! {
    static RUN_LOG: RefCell<Option<Tap>> = const { RefCell::new(None) };
}

/// While alive, this thread's diagnostics (info and above) also go to a run's log. Nests: the
/// previous scope of the thread is back when this one is dropped.
#[must_use = "the scope ends when this is dropped"]
#[derive(Debug)]
pub struct RunLogScope {
    previous: Option<Tap>,
}

impl RunLogScope {
    /// Sends this thread's diagnostics to `log`, stamped with `clock`. A full log channel
    /// loses the line rather than waits (the writer is behind).
    pub fn enter(log: LogSender, clock: RunClock) -> RunLogScope {
        Self::enter_with(
            Box::new(move |r| {
                let _ = log.try_send(r);
            }),
            clock,
        )
    }

    fn enter_with(queue: Queue, clock: RunClock) -> RunLogScope {
        let previous = RUN_LOG.with(|slot| slot.replace(Some(Tap { queue, clock })));
        RunLogScope { previous }
    }
}

impl fmt::Debug for Tap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Tap")
            .field("clock", &self.clock)
            .finish_non_exhaustive()
    }
}

impl Drop for RunLogScope {
    fn drop(&mut self) {
        let previous = self.previous.take();
        RUN_LOG.with(|slot| {
            slot.replace(previous);
        });
    }
}

/// Queues the events of threads inside a [`RunLogScope`] on that run's log.
#[derive(Debug, Clone, Copy)]
struct RunLogLayer;

impl<S: Subscriber> Layer<S> for RunLogLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        if meta.target() == RUN_EVENTS {
            return;
        }
        let level = match *meta.level() {
            Level::ERROR => LogLevel::Error,
            Level::WARN => LogLevel::Warn,
            Level::INFO => LogLevel::Info,
            _ => return,
        };
        RUN_LOG.with(|slot| {
            let Ok(slot) = slot.try_borrow() else {
                return;
            };
            let Some(tap) = slot.as_ref() else {
                return;
            };
            let mut line = LogLine::default();
            event.record(&mut line);
            (tap.queue)(Record::event(
                tap.clock.get(),
                level,
                line.code,
                &line.text(),
            ));
        });
    }
}

/// An event as one line of the run log: the message, then `key=value` for each field but
/// `code`, which becomes the record's code.
#[derive(Debug, Default)]
struct LogLine {
    message: String,
    fields: String,
    code: u16,
}

impl LogLine {
    fn text(&self) -> String {
        if self.fields.is_empty() {
            self.message.clone()
        } else if self.message.is_empty() {
            self.fields.trim_start().to_string()
        } else {
            format!("{}{}", self.message, self.fields)
        }
    }
}

impl Visit for LogLine {
    fn record_u64(&mut self, field: &Field, value: u64) {
        if field.name() == "code" {
            self.code = u16::try_from(value).unwrap_or(u16::MAX);
        } else {
            let _ = write!(self.fields, " {}={value}", field.name());
        }
    }

    fn record_i64(&mut self, field: &Field, value: i64) {
        if field.name() == "code" {
            self.code = u16::try_from(value).unwrap_or(0);
        } else {
            let _ = write!(self.fields, " {}={value}", field.name());
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.message = value.to_string();
        } else {
            let _ = write!(self.fields, " {}={value}", field.name());
        }
    }

    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        if field.name() == "message" {
            self.message = format!("{value:?}");
        } else {
            let _ = write!(self.fields, " {}={value:?}", field.name());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_win_over_rust_log_and_bad_rust_log_is_named() {
        let v = |verbose, quiet| Verbosity { verbose, quiet };
        assert_eq!(filter(v(0, false), None).unwrap().to_string(), "warn");
        assert_eq!(
            filter(v(2, false), Some("error")).unwrap().to_string(),
            "debug"
        );
        assert_eq!(
            filter(v(0, true), Some("debug")).unwrap().to_string(),
            "error"
        );
        assert_eq!(
            filter(v(0, false), Some("hilgate=debug"))
                .unwrap()
                .to_string(),
            "hilgate=debug"
        );
        assert_eq!(filter(v(0, false), Some("  ")).unwrap().to_string(), "warn");
        let e = filter(v(0, false), Some("hilgate=loud")).unwrap_err();
        assert!(e.to_string().contains("RUST_LOG `hilgate=loud`"), "{e}");
    }

    #[test]
    fn a_scope_queues_this_threads_events_on_the_run_log() {
        let (tx, rx) = std::sync::mpsc::channel();
        let clock = RunClock::default();
        clock.set(4_000);
        let subscriber = tracing_subscriber::registry().with(RunLogLayer);
        tracing::subscriber::with_default(subscriber, || {
            tracing::warn!("before the scope");
            {
                let _scope =
                    RunLogScope::enter_with(Box::new(move |r| tx.send(r).unwrap()), clock.clone());
                tracing::warn!(code = 12u64, chain = 3, "slow drive");
                tracing::info!(target: RUN_EVENTS, "logged by the sink");
                tracing::debug!("not logged");
                std::thread::spawn(|| tracing::error!("another thread"))
                    .join()
                    .unwrap();
            }
            tracing::warn!("after the scope");
        });
        let got: Vec<Record> = rx.try_iter().collect();
        assert_eq!(got.len(), 1, "{got:?}");
        let Record::Event(e) = &got[0] else {
            panic!("{got:?}")
        };
        assert_eq!((e.t_us, e.code, e.level), (4_000, 12, LogLevel::Warn));
        assert_eq!(e.text.as_str(), "slow drive chain=3");
    }
}
