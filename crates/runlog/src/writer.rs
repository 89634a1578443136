//! The run logger: a wait-free queue from the real-time thread, a named writer thread that
//! turns records into JSON messages in a chunked MCAP file, and a non-RT handle.
//!
//! ```text
//!  RT thread ── LogProducer::push ──> rtrb ring (SPSC, wait-free) ──┐
//!  start-up / CLI ── LogSender::send ──> bounded mpsc ───────────────┼──> writer thread ──> MCAP
//!                                                                    │     (JSON, chunks)
//!  RunLogger::finish ── stop flag + unpark ─────────────────────────┘
//! ```

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mcap::records::{MessageHeader, Metadata};

use crate::metadata::{META_CONFIG, META_RUN, META_RUN_STATS, RunMetadata};
use crate::record::{FoxgloveLog, Level, Record};
use crate::sink::FileSink;
use crate::tap::Tap;
use crate::topics::{self, MESSAGE_ENCODING, SCHEMA_ENCODING, TOPICS};

/// The writer thread's name.
pub const WRITER_THREAD_NAME: &str = "hilgate-runlog";

/// How the logger buffers and writes. [`LogConfig::default`] suits a 2 ms cycle.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogConfig {
    /// Slots of the real-time queue (records). Memory is `queue_capacity *`
    /// [`crate::RECORD_SIZE`] bytes, allocated at creation. Default 65 536 (about 4 s of a
    /// 2 ms cycle with 30 records per cycle).
    pub queue_capacity: usize,
    /// Slots of the non-RT [`LogSender`] channel (records). Default 1024.
    pub sender_capacity: usize,
    /// A chunk is closed when its uncompressed size passes this (bytes). Default 1 MiB.
    pub chunk_size: u64,
    /// A chunk is closed and handed to the OS at the latest this long after its first
    /// message (wall time), so a killed run loses at most this much. Default 1 s.
    pub flush_interval: Duration,
    /// Also fdatasync the file at each flush (survives a power cut, costs a disk round
    /// trip per flush). Default off.
    pub sync_on_flush: bool,
    /// How long the writer thread sleeps when both queues are empty. Default 1 ms.
    pub idle_sleep: Duration,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig {
            queue_capacity: 1 << 16,
            sender_capacity: 1024,
            chunk_size: 1 << 20,
            flush_interval: Duration::from_secs(1),
            sync_on_flush: false,
            idle_sleep: Duration::from_millis(1),
        }
    }
}

/// Why the logger could not be created or failed while writing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    /// A [`LogConfig`] value is out of range.
    #[error("invalid log configuration: {what}")]
    Config {
        /// Which value and why.
        what: &'static str,
    },
    /// The file could not be created.
    #[error("cannot create {}: {source}", path.display())]
    Create {
        /// The log file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Writing the MCAP file failed (disk full, I/O error).
    #[error("writing {}: {source}", path.display())]
    Write {
        /// The log file.
        path: PathBuf,
        /// The MCAP writer's error.
        source: mcap::McapError,
    },
    /// The writer thread could not be started.
    #[error("cannot start the log writer thread: {0}")]
    Spawn(std::io::Error),
    /// The writer thread panicked (a bug).
    #[error("the log writer thread panicked")]
    Panicked,
}

/// What a finished run log holds.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RunStats {
    /// Records taken from the queues and written.
    pub records: u64,
    /// MCAP messages written (an event is two: `/events` and `/log`).
    pub messages: u64,
    /// Records the real-time queue dropped because it was full.
    pub dropped: u64,
    /// Records not written because they were invalid (a chain number outside 1..=4).
    pub invalid: u64,
    /// Chunks in the file.
    pub chunks: u64,
    /// File size (bytes).
    pub bytes: u64,
    /// Wall time from `create` to the end of `finish`.
    pub duration: Duration,
    /// Earliest and latest record time stamp (us), if any record was written.
    pub t_us_range: Option<(u64, u64)>,
}

/// State shared by the producer, the senders, the handle and the writer thread.
#[derive(Debug)]
struct Shared {
    /// Records dropped by the real-time queue, cumulative.
    dropped: AtomicU64,
    /// Set by `finish`: drain both queues, write the summary, exit.
    stop: AtomicBool,
    /// The `run_end` metadata `finish_with` hands the writer thread before stopping it.
    end: std::sync::Mutex<Option<std::collections::BTreeMap<String, String>>>,
}

/// The real-time side: owns the producer end of the wait-free ring buffer.
///
/// [`push`](Self::push) never blocks, never allocates, takes no lock and makes no system
/// call: a few atomic loads and stores and one copy of the record. A full queue drops the
/// record and counts it; the running count goes out in the next [`crate::CycleTiming`]
/// (`queue_dropped`) and in [`RunStats::dropped`] at the end.
///
/// `Send`, not `Clone`: one real-time thread owns it (start-up code may use it before
/// handing it over). Other threads log through a [`LogSender`].
#[derive(Debug)]
pub struct LogProducer {
    producer: rtrb::Producer<Record>,
    dropped: u64,
    shared: Arc<Shared>,
}

impl LogProducer {
    /// Queues a record. Returns `false` if the queue was full and the record was dropped.
    ///
    /// A [`Record::Cycle`] gets its `queue_dropped` set to the drops so far.
    #[inline]
    pub fn push(&mut self, record: Record) -> bool {
        let record = match record {
            Record::Cycle(mut c) => {
                c.queue_dropped = self.dropped;
                Record::Cycle(c)
            }
            r => r,
        };
        match self.producer.push(record) {
            Ok(()) => true,
            Err(_) => {
                self.dropped += 1;
                self.shared.dropped.store(self.dropped, Ordering::Relaxed);
                false
            }
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Free slots right now (a lower bound: the writer may free more meanwhile).
    pub fn free_slots(&self) -> usize {
        self.producer.slots()
    }

    /// The queue's capacity (records).
    pub fn capacity(&self) -> usize {
        self.producer.buffer().capacity()
    }

    /// The writer thread has stopped (finished, or failed): pushes only count drops now.
    pub fn is_abandoned(&self) -> bool {
        self.producer.is_abandoned()
    }
}

/// A cloneable handle for non-real-time threads (start-up, CLI, async tasks): a bounded
/// channel to the writer thread. It may block or lock; never use it on the RT thread.
#[derive(Debug, Clone)]
pub struct LogSender {
    tx: SyncSender<Record>,
}

impl LogSender {
    /// Queues a record, waiting while the channel is full. `false` if the writer is gone.
    pub fn send(&self, record: Record) -> bool {
        self.tx.send(record).is_ok()
    }

    /// Queues a record if there is room. `false` if the channel is full or the writer gone.
    pub fn try_send(&self, record: Record) -> bool {
        match self.tx.try_send(record) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
        }
    }

    /// Queues an event (waiting while the channel is full); `text` is cut at 120 bytes.
    pub fn event(&self, t_us: u64, level: Level, code: u16, text: &str) -> bool {
        self.send(Record::event(t_us, level, code, text))
    }
}

/// A run log being written: owns the writer thread. [`finish`](Self::finish) it to write
/// the summary; dropping it finishes too, ignoring errors.
#[derive(Debug)]
pub struct RunLogger {
    thread: Option<JoinHandle<Result<RunStats, LogError>>>,
    shared: Arc<Shared>,
    sender: LogSender,
    path: PathBuf,
}

impl RunLogger {
    /// Creates the log file with the default [`LogConfig`]; see [`create_with`](Self::create_with).
    pub fn create(
        path: impl AsRef<Path>,
        metadata: &RunMetadata,
    ) -> Result<(LogProducer, RunLogger), LogError> {
        RunLogger::create_with(path, metadata, &LogConfig::default())
    }

    /// Creates (truncates) the log file at `path`, writes the MCAP header, every schema and
    /// channel of the contract and the `config` and `run` metadata, flushes them to the OS,
    /// and starts the writer thread.
    ///
    /// Returns the real-time producer and the handle. All allocation happens here.
    pub fn create_with(
        path: impl AsRef<Path>,
        metadata: &RunMetadata,
        config: &LogConfig,
    ) -> Result<(LogProducer, RunLogger), LogError> {
        RunLogger::create_tapped(path, metadata, config, None)
    }

    /// [`create_with`](Self::create_with), with `tap` called by the writer thread for every
    /// record and message (see [`Tap`]): the live view and the 3D scene.
    pub fn create_tapped(
        path: impl AsRef<Path>,
        metadata: &RunMetadata,
        config: &LogConfig,
        tap: Option<Box<dyn Tap>>,
    ) -> Result<(LogProducer, RunLogger), LogError> {
        let path = path.as_ref().to_path_buf();
        validate(config)?;
        let started = Instant::now();
        let file = File::create(&path).map_err(|source| LogError::Create {
            path: path.clone(),
            source,
        })?;
        let werr = |source| LogError::Write {
            path: path.clone(),
            source,
        };
        let mut mcap = mcap_options(config.chunk_size)
            .create(FileSink::new(file, config.sync_on_flush))
            .map_err(werr)?;
        let channel_ids = declare_topics(&mut mcap).map_err(werr)?;
        let unix_ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_millis())
            .unwrap_or(0);
        for (name, map) in [
            (META_CONFIG, metadata.config_map()),
            (META_RUN, metadata.run_map(unix_ms)),
        ] {
            mcap.write_metadata(&Metadata {
                name: name.to_owned(),
                metadata: map,
            })
            .map_err(werr)?;
        }
        mcap.flush().map_err(werr)?;

        let (producer, consumer) = rtrb::RingBuffer::new(config.queue_capacity);
        let (tx, rx) = mpsc::sync_channel(config.sender_capacity);
        let shared = Arc::new(Shared {
            dropped: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            end: std::sync::Mutex::new(None),
        });
        let worker = Worker {
            mcap,
            consumer,
            rx,
            shared: shared.clone(),
            flush_interval: config.flush_interval,
            idle_sleep: config.idle_sleep,
            path: path.clone(),
            channel_ids,
            sequence: [0; TOPICS.len()],
            buf: Vec::with_capacity(1024),
            records: 0,
            messages: 0,
            invalid: 0,
            t_us_range: None,
            chunk_opened: None,
            started,
            tap,
            derived: Vec::new(),
        };
        let thread = thread::Builder::new()
            .name(WRITER_THREAD_NAME.to_owned())
            .spawn(move || worker.run())
            .map_err(LogError::Spawn)?;
        let producer = LogProducer {
            producer,
            dropped: 0,
            shared: shared.clone(),
        };
        Ok((
            producer,
            RunLogger {
                thread: Some(thread),
                shared,
                sender: LogSender { tx },
                path,
            },
        ))
    }

    /// A non-RT handle to log from other threads.
    pub fn sender(&self) -> LogSender {
        self.sender.clone()
    }

    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The writer thread is still running (it stops at `finish` or on a write error).
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Writes what is queued, the `run_stats` metadata and the summary (statistics, chunk
    /// and metadata indexes), closes the file and returns what it holds.
    ///
    /// Records pushed after this call starts may or may not be written: stop the real-time
    /// thread first.
    pub fn finish(mut self) -> Result<RunStats, LogError> {
        self.stop()
    }

    /// [`finish`](Self::finish), writing `end` as the `run_end` metadata record first (what
    /// is known only once the run is over; an empty map writes no record).
    pub fn finish_with(
        mut self,
        end: std::collections::BTreeMap<String, String>,
    ) -> Result<RunStats, LogError> {
        if !end.is_empty() {
            *self.shared.end.lock().unwrap_or_else(|e| e.into_inner()) = Some(end);
        }
        self.stop()
    }

    fn stop(&mut self) -> Result<RunStats, LogError> {
        let Some(thread) = self.thread.take() else {
            return Err(LogError::Panicked);
        };
        self.shared.stop.store(true, Ordering::Release);
        thread.thread().unpark();
        thread.join().unwrap_or(Err(LogError::Panicked))
    }
}

impl Drop for RunLogger {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.stop();
        }
    }
}

fn validate(c: &LogConfig) -> Result<(), LogError> {
    let what = if c.queue_capacity < 2 {
        "queue_capacity must be at least 2"
    } else if c.sender_capacity == 0 {
        "sender_capacity must be at least 1"
    } else if c.chunk_size == 0 {
        "chunk_size must be positive"
    } else if c.flush_interval.is_zero() {
        "flush_interval must be positive"
    } else {
        return Ok(());
    };
    Err(LogError::Config { what })
}

/// The MCAP writer options of every file this crate writes: uncompressed chunks buffered
/// whole in memory and written in one piece (never rewound), with message indexes and a
/// full summary.
pub(crate) fn mcap_options(chunk_size: u64) -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(None)
        .use_chunks(true)
        .chunk_size(Some(chunk_size))
        .disable_seeking(true)
        .profile("")
        .library(format!(
            "hilgate-runlog/{}; mcap-rust/{}",
            env!("CARGO_PKG_VERSION"),
            mcap::VERSION
        ))
}

/// Adds every schema and channel of the contract; returns the channel ids in topic order.
fn declare_topics(
    mcap: &mut mcap::Writer<FileSink>,
) -> Result<[u16; TOPICS.len()], mcap::McapError> {
    let mut ids = [0; TOPICS.len()];
    for (id, t) in ids.iter_mut().zip(TOPICS.iter()) {
        let schema = topics::schema(t.schema_name).unwrap_or_default();
        let data = serde_json::to_vec_pretty(&schema).unwrap_or_default();
        let schema_id = mcap.add_schema(t.schema_name, SCHEMA_ENCODING, &data)?;
        *id = mcap.add_channel(schema_id, t.topic, MESSAGE_ENCODING, &Default::default())?;
    }
    Ok(ids)
}

/// Records popped per queue between flush-timer checks.
const BATCH: usize = 256;

struct Worker {
    mcap: mcap::Writer<FileSink>,
    consumer: rtrb::Consumer<Record>,
    rx: Receiver<Record>,
    shared: Arc<Shared>,
    flush_interval: Duration,
    idle_sleep: Duration,
    path: PathBuf,
    channel_ids: [u16; TOPICS.len()],
    sequence: [u32; TOPICS.len()],
    buf: Vec<u8>,
    records: u64,
    messages: u64,
    invalid: u64,
    t_us_range: Option<(u64, u64)>,
    /// Wall time of the first message of the open chunk.
    chunk_opened: Option<Instant>,
    started: Instant,
    tap: Option<Box<dyn Tap>>,
    /// The tap's derived messages of the record being written.
    derived: Vec<(usize, Vec<u8>)>,
}

impl Worker {
    fn run(mut self) -> Result<RunStats, LogError> {
        let result = self.pump();
        // On error the file keeps every chunk already flushed; drop the writer without
        // a summary attempt (it would fail the same way).
        result?;
        self.finish()
    }

    fn pump(&mut self) -> Result<(), LogError> {
        loop {
            // Read the flag before draining: records queued before `finish` are all written.
            let stopping = self.shared.stop.load(Ordering::Acquire);
            let mut n = 0;
            while n < BATCH {
                let Ok(r) = self.consumer.pop() else { break };
                self.write(&r)?;
                n += 1;
            }
            for _ in 0..BATCH {
                let Ok(r) = self.rx.try_recv() else { break };
                self.write(&r)?;
                n += 1;
            }
            if self
                .chunk_opened
                .is_some_and(|t| t.elapsed() >= self.flush_interval)
            {
                self.mcap.flush().map_err(|e| self.err(e))?;
                self.chunk_opened = None;
            }
            if n == 0 {
                if stopping {
                    return Ok(());
                }
                thread::park_timeout(self.idle_sleep);
            }
        }
    }

    fn err(&self, source: mcap::McapError) -> LogError {
        LogError::Write {
            path: self.path.clone(),
            source,
        }
    }

    fn write(&mut self, record: &Record) -> Result<(), LogError> {
        let Some(topic) = topics::topic_of(record) else {
            self.invalid += 1;
            return Ok(());
        };
        self.records += 1;
        let t = record.t_us();
        self.t_us_range = Some(match self.t_us_range {
            None => (t, t),
            Some((a, b)) => (a.min(t), b.max(t)),
        });
        self.buf.clear();
        let json = match record {
            Record::Frame(r) => serde_json::to_writer(&mut self.buf, r),
            Record::Pose(r) => serde_json::to_writer(&mut self.buf, r),
            Record::Chain(r) => serde_json::to_writer(&mut self.buf, r),
            Record::Cycle(r) => serde_json::to_writer(&mut self.buf, r),
            Record::Event(r) => serde_json::to_writer(&mut self.buf, r),
            Record::Call(r) => serde_json::to_writer(&mut self.buf, r),
        };
        // Serialising plain structs into a Vec cannot fail; skip the record if it ever does.
        if json.is_err() {
            self.invalid += 1;
            return Ok(());
        }
        self.put(topic, t)?;
        if let Record::Event(e) = record {
            self.buf.clear();
            if serde_json::to_writer(&mut self.buf, &FoxgloveLog { event: e }).is_ok() {
                self.put(topics::LOG, t)?;
            }
        }
        if let Some(tap) = self.tap.as_mut() {
            tap.derive(record, &mut self.derived);
            let mut derived = std::mem::take(&mut self.derived);
            for (topic, json) in derived.drain(..) {
                if topic < TOPICS.len() {
                    self.buf.clear();
                    self.buf.extend_from_slice(&json);
                    self.put(topic, t)?;
                }
            }
            self.derived = derived;
        }
        Ok(())
    }

    /// Writes `self.buf` as one message on `topic`.
    fn put(&mut self, topic: usize, t_us: u64) -> Result<(), LogError> {
        let ns = t_us.saturating_mul(1000);
        let header = MessageHeader {
            channel_id: self.channel_ids[topic],
            sequence: self.sequence[topic],
            log_time: ns,
            publish_time: ns,
        };
        self.sequence[topic] = self.sequence[topic].wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| self.err(e))?;
        self.messages += 1;
        if let Some(tap) = self.tap.as_mut() {
            tap.message(topic, ns, &self.buf);
        }
        if self.chunk_opened.is_none() {
            self.chunk_opened = Some(Instant::now());
        }
        Ok(())
    }

    fn finish(mut self) -> Result<RunStats, LogError> {
        let dropped = self.shared.dropped.load(Ordering::Relaxed);
        let mut m = std::collections::BTreeMap::new();
        m.insert("records".to_owned(), self.records.to_string());
        m.insert("messages".to_owned(), self.messages.to_string());
        m.insert("queue_dropped".to_owned(), dropped.to_string());
        m.insert("invalid".to_owned(), self.invalid.to_string());
        m.insert(
            "wall_duration_s".to_owned(),
            format!("{:.3}", self.started.elapsed().as_secs_f64()),
        );
        if let Some((a, b)) = self.t_us_range {
            m.insert("first_t_us".to_owned(), a.to_string());
            m.insert("last_t_us".to_owned(), b.to_string());
        }
        let end = self
            .shared
            .end
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take();
        if let Some(end) = end {
            let meta = Metadata {
                name: crate::metadata::META_RUN_END.to_owned(),
                metadata: end,
            };
            self.mcap.write_metadata(&meta).map_err(|e| self.err(e))?;
        }
        let meta = Metadata {
            name: META_RUN_STATS.to_owned(),
            metadata: m,
        };
        self.mcap.write_metadata(&meta).map_err(|e| self.err(e))?;
        let summary = self.mcap.finish().map_err(|e| self.err(e))?;
        let sink = self.mcap.into_inner();
        let bytes = sink.position();
        sink.close().map_err(|e| LogError::Write {
            path: self.path.clone(),
            source: e.into(),
        })?;
        Ok(RunStats {
            records: self.records,
            messages: self.messages,
            dropped,
            invalid: self.invalid,
            chunks: summary.stats.map_or(0, |s| u64::from(s.chunk_count)),
            bytes,
            duration: self.started.elapsed(),
            t_us_range: self.t_us_range,
        })
    }
}
