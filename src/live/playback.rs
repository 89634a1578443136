//! `hilgate replay FILE --foxglove`: a recorded run's messages served at the recorded pace.
//!
//! Playback starts when the first client has subscribed (a file has no "now": a client that
//! connected later would see nothing of the start; the subscriptions are taken as complete
//! when none came for 250 ms, or 2 s after the first), then sends every message in
//! file order at its log time divided by the speed, on the channel of its topic. A file
//! written before the 3D scene (no `/tf` message) gets its scene derived on the fly from its
//! records with the recorded configuration's geometry, as the run would have written it.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use runlog::{RecordKind, TOPICS};
use serde::Serialize;

use super::{LiveError, LiveServer};
use crate::scene::Scene;

/// Playback starts once the client's subscriptions have been still this long.
const SETTLE: Duration = Duration::from_millis(250);
/// ... or this long after its first subscription, whichever comes first.
const SETTLE_MAX: Duration = Duration::from_secs(2);

/// What a playback served.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct PlayStats {
    /// Messages of the file read.
    pub messages: u64,
    /// Messages logged on the server's channels (including derived scene messages).
    pub published: u64,
    /// Scene messages derived on the fly (a file without `/tf`).
    pub derived_scene: u64,
    /// Recorded span played (us of log time).
    pub recorded_span_us: u64,
    /// Wall time of the playback (us).
    pub played_span_us: u64,
    /// Clients that connected.
    pub clients: u64,
    /// Stopped by SIGINT/SIGTERM before the end.
    pub stopped: bool,
}

/// Why a playback failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlayError {
    /// The server did not start.
    #[error(transparent)]
    Live(#[from] LiveError),
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The reader's error.
        source: runlog::ReadError,
    },
}

/// The geometry of the recorded configuration (the default prototype's if it cannot be read).
fn recorded_geometry(info: &runlog::Info) -> mechanism::Geometry {
    info.metadata
        .iter()
        .find(|m| m.name == runlog::META_CONFIG)
        .and_then(|m| m.entries.get("toml"))
        .and_then(|t| hilgate_config::from_toml_str(t, "run.mcap config").ok())
        .map_or_else(mechanism::Geometry::default_prototype, |c| c.geometry_si())
}

/// Serves `path` on `server` at `speed` times the recorded pace; see the module doc.
/// `stop` ends it early (and the wait for a client).
pub fn play_file(
    server: &LiveServer,
    path: &Path,
    speed: f64,
    stop: &Arc<AtomicBool>,
) -> Result<PlayStats, PlayError> {
    let read_err = |source| PlayError::Read {
        path: path.to_path_buf(),
        source,
    };
    let info = runlog::info(path).map_err(read_err)?;
    let has_scene = info
        .topics
        .iter()
        .any(|t| t.topic == TOPICS[runlog::TF].topic && t.message_count > 0);
    let mut scene = (!has_scene).then(|| Scene::new(recorded_geometry(&info)));
    let mut stats = PlayStats::default();
    tracing::info!(file = %path.display(), url = %format!("ws://{}", server.addr()), "waiting for a Foxglove client to subscribe");
    // A client subscribes topic by topic as its panels open: start once the subscriptions
    // have been still for SETTLE (at most SETTLE_MAX after the first).
    let mut last = (0, Instant::now());
    let mut first = None;
    loop {
        if stop.load(Ordering::Relaxed) {
            stats.stopped = true;
            return Ok(stats);
        }
        let n = server.subscriptions();
        if n != last.0 {
            last = (n, Instant::now());
            first.get_or_insert_with(Instant::now);
        }
        if first.is_some_and(|f| last.1.elapsed() >= SETTLE || f.elapsed() >= SETTLE_MAX) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let started = Instant::now();
    let mut first_ns = None;
    let mut last_ns = 0;
    let result = runlog::read_messages(path, |m| {
        if stats.stopped {
            return;
        }
        stats.messages += 1;
        let Some(topic) = runlog::topic_index(m.topic) else {
            return;
        };
        let t0 = *first_ns.get_or_insert(m.log_time_ns);
        last_ns = last_ns.max(m.log_time_ns);
        let due = Duration::from_secs_f64((m.log_time_ns.saturating_sub(t0)) as f64 * 1e-9 / speed);
        loop {
            if stop.load(Ordering::Relaxed) {
                stats.stopped = true;
                return;
            }
            let now = started.elapsed();
            if now >= due {
                break;
            }
            std::thread::sleep((due - now).min(Duration::from_millis(50)));
        }
        server.log(topic, m.log_time_ns, m.data);
        stats.published += 1;
        if let Some(scene) = scene.as_mut()
            && let Some(kind) = RecordKind::of_topic(m.topic)
            && let Ok(record) = kind.decode(m.data)
            && let Some((tf, update)) = scene.record(&record)
        {
            server.log(runlog::TF, m.log_time_ns, &tf);
            server.log(runlog::SCENE, m.log_time_ns, &update);
            stats.published += 2;
            stats.derived_scene += 2;
        }
    });
    result.map_err(read_err)?;
    stats.recorded_span_us = first_ns.map_or(0, |t0| (last_ns - t0) / 1000);
    stats.played_span_us = started.elapsed().as_micros() as u64;
    stats.clients = server.summary().clients;
    Ok(stats)
}
