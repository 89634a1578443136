//! Run logging to MCAP for the hilgate gateway.
//!
//! Every run is one MCAP file of JSON messages with a JSON Schema per topic, in zstd-compressed
//! chunks by default ([`Compression`]), which Foxglove opens with no set-up (docs/mcap.md has
//! the topic contract). Three parts:
//!
//! - **Records** ([`Record`]): what the real-time thread logs. Fixed size, `Copy`, no heap.
//! - **The logger** ([`RunLogger`]): [`RunLogger::create`] writes the header, the schemas,
//!   the channels and the run's metadata, and returns a [`LogProducer`] for the real-time
//!   thread (a wait-free SPSC ring buffer: `push` never blocks or allocates; a full queue
//!   drops and counts) and the handle, which owns a named writer thread. Other threads log
//!   through a cloneable [`LogSender`]. The writer closes a chunk when it is full or at the
//!   latest [`LogConfig::flush_interval`] after its first message, and writes each chunk in
//!   one piece, so a killed run leaves a file readable up to its last whole chunk.
//!   [`RunLogger::finish`] writes the summary.
//! - **Reading back**: [`info`] (topics, counts, time range, metadata; from the summary, or
//!   by a scan of a truncated file), [`RecordReader`] (every message in file order as the
//!   typed [`Record`] that wrote it, one at a time: for replay and the figures),
//!   [`read_messages`] (the same as raw bytes) and [`recover`] (rewrite a truncated file as a
//!   valid one). A frame record turns back into its [`canopen::Frame`] (`TryFrom`).
//! - **The trace** ([`TraceItem`]): the gateway's frames and calls as the harnesses emit them,
//!   the run sink logs them and replay reads them back.
//!
//! ```no_run
//! use runlog::{CycleTiming, Record, RunLogger, RunMetadata};
//!
//! let meta = RunMetadata { controller: "asmc".into(), ..Default::default() };
//! let (mut producer, logger) = RunLogger::create("run.mcap", &meta)?;
//! // On the RT thread, each cycle:
//! producer.push(Record::Cycle(CycleTiming {
//!     t_us: 2000,
//!     cycle: 1,
//!     wake_latency_ns: Some(3100),
//!     compute_wake_latency_ns: Some(2900),
//!     compute_ns: Some(41_000),
//!     sync_to_tx_ns: Some(95_000),
//!     overrun: Some(false),
//!     missed_tpdos: 0,
//!     queue_dropped: 0,
//! }));
//! // After the RT thread stopped:
//! let stats = logger.finish()?;
//! println!("{} records, {} dropped", stats.records, stats.dropped);
//! # Ok::<(), runlog::LogError>(())
//! ```

mod info;
mod metadata;
mod read;
mod record;
mod recover;
mod scan;
mod scene_schema;
mod sink;
mod tap;
mod topics;
mod trace;
mod writer;

pub use canopen::Direction;
pub use info::{Info, MetadataInfo, TopicInfo, info};
pub use metadata::{META_CONFIG, META_RUN, META_RUN_END, META_RUN_STATS, RunMetadata, TimeBase};
pub use read::{Contents, LoggedRecord, Message, RecordReader, read_messages};
pub use record::{
    BusCall, BusCallEvent, Call, CallRecord, ChainIdentification, ChainRecord, CycleTiming,
    DriveMode, EVENT_TEXT_CAPACITY, EventRecord, EventText, FrameRecord, FrameRecordError,
    IfaceLabel, Level, PoseRecord, PoseSource, RECORD_SIZE, Record, RecordKind,
};
pub use recover::{RecoverError, RecoverStats, recover};
pub use scan::{ReadError, Truncation};
pub use tap::Tap;
pub use topics::{
    MESSAGE_ENCODING, SCENE, SCHEMA_ENCODING, TF, TOPICS, TopicSpec, schema, topic_index,
};
pub use trace::{NotSent, TraceItem, TracedFrame};
pub use writer::{
    Compression, LogConfig, LogError, LogProducer, LogSender, RunLogger, RunStats,
    WRITER_THREAD_NAME,
};
