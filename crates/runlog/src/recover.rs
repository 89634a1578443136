//! `recover`: rewrite a truncated MCAP file (a killed run: no summary, maybe half a chunk
//! at the end) as a valid one with a summary, keeping every whole record.

use std::collections::HashSet;
use std::fs::{self, File};
use std::path::{Path, PathBuf};

use mcap::Attachment;
use mcap::records::Record;

use crate::scan::{Item, ReadError, Scanner, Truncation};
use crate::sink::FileSink;
use crate::writer::{Compression, mcap_options};

/// What `recover` kept.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct RecoverStats {
    /// Whole chunks read from the input.
    pub chunks: u64,
    /// Messages written to the output.
    pub messages: u64,
    /// Messages skipped because their channel was never declared.
    pub orphan_messages: u64,
    /// Schemas carried over.
    pub schemas: u64,
    /// Channels carried over.
    pub channels: u64,
    /// Metadata records carried over.
    pub metadata: u64,
    /// Attachments carried over.
    pub attachments: u64,
    /// Input size (bytes).
    pub input_bytes: u64,
    /// Output size (bytes).
    pub output_bytes: u64,
    /// Where and why the input stopped being readable; `None` if its data section was
    /// whole (the file was only missing its summary, or was complete).
    pub truncated: Option<Truncation>,
}

/// Why `recover` failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecoverError {
    /// The input could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Input and output are the same file.
    #[error("the output {} is the input file; write the recovered copy elsewhere", path.display())]
    SameFile {
        /// The path given as output.
        path: PathBuf,
    },
    /// The output could not be created.
    #[error("cannot create {}: {source}", path.display())]
    Create {
        /// The output file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Writing the output failed.
    #[error("writing {}: {source}", path.display())]
    Write {
        /// The output file.
        path: PathBuf,
        /// The MCAP writer's error.
        source: mcap::McapError,
    },
}

/// Reads `input` record by record up to its last whole record (a chunk counts only if it
/// is whole and its CRC checks) and writes everything it holds (schemas, channels,
/// messages, metadata, attachments) to `output` as a valid MCAP file with a summary.
///
/// `output` is created or truncated; it must not be `input`. On error, a partial output
/// is removed.
pub fn recover(
    input: impl AsRef<Path>,
    output: impl AsRef<Path>,
) -> Result<RecoverStats, RecoverError> {
    let (input, output) = (input.as_ref(), output.as_ref());
    // Check the input before touching the output.
    let scanner = Scanner::open(input)?;
    if same_file(input, output) {
        return Err(RecoverError::SameFile {
            path: output.to_path_buf(),
        });
    }
    let file = File::create(output).map_err(|source| RecoverError::Create {
        path: output.to_path_buf(),
        source,
    })?;
    let result = copy(scanner, file, output);
    if result.is_err() {
        let _ = fs::remove_file(output);
    }
    let mut stats = result?;
    stats.input_bytes = fs::metadata(input).map(|m| m.len()).unwrap_or(0);
    Ok(stats)
}

/// `a` and `b` name the same file (through a symlink, a hard link or `..` too).
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (fs::metadata(a), fs::metadata(b)) {
            return (x.dev(), x.ino()) == (y.dev(), y.ino());
        }
    }
    match (fs::canonicalize(a), fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

fn copy(mut scanner: Scanner, file: File, output: &Path) -> Result<RecoverStats, RecoverError> {
    let werr = |source| RecoverError::Write {
        path: output.to_path_buf(),
        source,
    };
    // The recovered copy is compressed as new logs are, whatever the input's chunks were.
    let mut w = mcap_options(
        mcap::WriteOptions::DEFAULT_CHUNK_SIZE,
        Compression::default(),
    )
    .create(FileSink::new(file, false))
    .map_err(werr)?;
    let mut c = Copier::default();
    while let Some(item) = scanner.next_item()? {
        match item {
            Item::Record(r) => c.record(&mut w, r).map_err(werr)?,
            Item::Chunk { records } => {
                c.stats.chunks += 1;
                for r in records {
                    c.record(&mut w, r).map_err(werr)?;
                }
            }
            Item::DataEnd => {}
            Item::Truncated(t) => c.stats.truncated = Some(t),
        }
    }
    w.finish().map_err(werr)?;
    let sink = w.into_inner();
    c.stats.output_bytes = sink.position();
    sink.close().map_err(|e| werr(e.into()))?;
    Ok(c.stats)
}

#[derive(Default)]
struct Copier {
    schemas: HashSet<u16>,
    channels: HashSet<u16>,
    stats: RecoverStats,
}

impl Copier {
    /// Carries one record over. Schemas and channels are declared as soon as they are read,
    /// with their ids, so a channel with no message survives too.
    fn record(
        &mut self,
        w: &mut mcap::Writer<FileSink>,
        r: Record<'static>,
    ) -> Result<(), mcap::McapError> {
        match r {
            Record::Schema { header, data }
                if header.id != 0 && !self.schemas.contains(&header.id) =>
            {
                self.schemas.insert(header.id);
                w.add_schema_with_id(header.id, &header.name, &header.encoding, &data)?;
                self.stats.schemas += 1;
            }
            Record::Channel(ch) if !self.channels.contains(&ch.id) => {
                self.channels.insert(ch.id);
                // A channel whose schema never appeared is kept without one.
                let schema_id = if self.schemas.contains(&ch.schema_id) {
                    ch.schema_id
                } else {
                    0
                };
                w.add_channel_with_id(
                    ch.id,
                    schema_id,
                    &ch.topic,
                    &ch.message_encoding,
                    &ch.metadata,
                )?;
                self.stats.channels += 1;
            }
            Record::Message { header, data } => {
                if !self.channels.contains(&header.channel_id) {
                    self.stats.orphan_messages += 1;
                    return Ok(());
                }
                w.write_to_known_channel(&header, &data)?;
                self.stats.messages += 1;
            }
            Record::Metadata(m) => {
                w.write_metadata(&m)?;
                self.stats.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                w.attach(&Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })?;
                self.stats.attachments += 1;
            }
            _ => {}
        }
        Ok(())
    }
}
