//! The non-real-time side of a command: a tokio runtime that watches the signals and serves
//! what is not the control cycle (the live view, the commissioning tools' bus I/O).
//!
//! The control cycle never runs here: it keeps its dedicated thread (`crate::harness`), and
//! what it hands out travels through wait-free queues. The runtime has one worker thread
//! (`hilgate-tokio`): on the two-core target the other core is the real-time thread's.
//!
//! Signals: the first SIGINT or SIGTERM sets the stop flag, which the run polls (it then
//! brings the drives to a safe stop and finishes its logs); a second one ends the process at
//! once with status 130 (the drives' heartbeat consumers then quick-stop them).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use tokio::runtime::{Handle, Runtime};
use tokio::signal::unix::{SignalKind, signal};

/// Name of the runtime's worker thread.
pub const THREAD_NAME: &str = "hilgate-tokio";

/// Exit status of the process on a second SIGINT/SIGTERM.
pub const SECOND_SIGNAL_STATUS: i32 = 130;

/// Why the supervisor could not start.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// The runtime (its thread, its I/O driver) could not be built.
    #[error("cannot start the tokio runtime: {0}")]
    Runtime(#[source] std::io::Error),
    /// A signal handler could not be installed.
    #[error("cannot install the {signal} handler: {source}")]
    Signal {
        signal: &'static str,
        #[source]
        source: std::io::Error,
    },
}

/// The runtime for the non-real-time side (one worker, I/O and time drivers).
pub fn runtime() -> Result<Runtime, SupervisorError> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name(THREAD_NAME)
        .enable_all()
        .build()
        .map_err(SupervisorError::Runtime)
}

/// The runtime, with the signal watch running on it.
#[derive(Debug)]
pub struct Supervisor {
    runtime: Runtime,
    stop: Arc<AtomicBool>,
}

impl Supervisor {
    /// Starts the runtime and the signal watch. The handlers are installed when this returns,
    /// so a signal from then on is seen.
    pub fn start() -> Result<Supervisor, SupervisorError> {
        let runtime = runtime()?;
        let stop = Arc::new(AtomicBool::new(false));
        let streams = runtime.block_on(async {
            let install = |kind: SignalKind, name: &'static str| {
                signal(kind).map_err(|source| SupervisorError::Signal {
                    signal: name,
                    source,
                })
            };
            Ok::<_, SupervisorError>((
                install(SignalKind::interrupt(), "SIGINT")?,
                install(SignalKind::terminate(), "SIGTERM")?,
            ))
        })?;
        let flag = Arc::clone(&stop);
        runtime.spawn(async move {
            let (mut int, mut term) = streams;
            loop {
                let name = tokio::select! {
                    _ = int.recv() => "SIGINT",
                    _ = term.recv() => "SIGTERM",
                };
                if flag.swap(true, Ordering::Relaxed) {
                    tracing::error!(signal = name, "second signal: exiting now");
                    std::process::exit(SECOND_SIGNAL_STATUS);
                }
                tracing::warn!(
                    signal = name,
                    "stop requested: bringing the drives to a safe stop (again to exit now)"
                );
            }
        });
        Ok(Supervisor { runtime, stop })
    }

    /// The stop flag the signals set.
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.stop)
    }

    /// The runtime, to spawn on (the live server) or enter.
    pub fn handle(&self) -> &Handle {
        self.runtime.handle()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_signal_sets_the_stop_flag() {
        let sup = Supervisor::start().unwrap();
        let stop = sup.stop_flag();
        assert!(!stop.load(Ordering::Relaxed));
        // SIGTERM to this thread: the supervisor's handler takes it and its task sets the flag
        // (the test harness installs no handler of its own).
        nix::sys::signal::raise(nix::sys::signal::Signal::SIGTERM).unwrap();
        let t = std::time::Instant::now();
        while !stop.load(Ordering::Relaxed) {
            assert!(t.elapsed() < std::time::Duration::from_secs(5), "not seen");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
}
