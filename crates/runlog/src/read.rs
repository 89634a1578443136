//! Reading a run log back in file order: every message with its topic, as raw bytes
//! ([`read_messages`]) or as the typed record that wrote it ([`RecordReader`]), every
//! metadata record, and where a cut file stops.
//!
//! The writer writes records in the order they were pushed, so file order is push order,
//! across topics too; both readers hand the messages out in that order. They read one
//! record (a chunk: at most about [`crate::LogConfig::chunk_size`]) at a time, so a long
//! run's log is never all in memory, and read a truncated file up to its last whole chunk
//! and say where it stopped.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::records::Record as McapRecord;

use crate::info::MetadataInfo;
use crate::record::{Record, RecordKind};
use crate::scan::{Item, ReadError, Scanner, Truncation};

/// One message, as [`read_messages`] hands it out.
#[derive(Debug, Clone, Copy)]
pub struct Message<'a> {
    /// Its channel's topic (empty if the channel was never declared).
    pub topic: &'a str,
    /// MCAP log time (ns).
    pub log_time_ns: u64,
    /// The message bytes (JSON in hilgate logs).
    pub data: &'a [u8],
}

/// What a reader found besides the messages.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Contents {
    /// Messages read (of every topic, decoded or not).
    pub messages: u64,
    /// Metadata records, in file order.
    pub metadata: Vec<MetadataInfo>,
    /// `None` for a file read to its Data End record; else where and why it stops.
    pub truncated: Option<Truncation>,
}

impl Contents {
    /// A metadata record by name (the first with that name).
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|m| m.name == name)
            .map(|m| &m.entries)
    }
}

/// A declared channel: its topic, and what its messages decode as.
#[derive(Debug)]
struct Channel {
    topic: String,
    kind: Option<RecordKind>,
}

/// The messages of a file one at a time, with the channels and metadata met on the way.
#[derive(Debug)]
struct Messages {
    scanner: Scanner,
    channels: BTreeMap<u16, Channel>,
    /// The rest of the chunk being read.
    chunk: std::vec::IntoIter<McapRecord<'static>>,
    contents: Contents,
}

/// A message as [`Messages`] hands it out: channel id, log time, bytes.
type RawMessage = (u16, u64, Cow<'static, [u8]>);

impl Messages {
    fn open(path: &Path) -> Result<Messages, ReadError> {
        Ok(Messages {
            scanner: Scanner::open(path)?,
            channels: BTreeMap::new(),
            chunk: Vec::new().into_iter(),
            contents: Contents::default(),
        })
    }

    /// The next message; `None` at the Data End record or where a cut file stops.
    fn next(&mut self) -> Result<Option<RawMessage>, ReadError> {
        loop {
            let record = match self.chunk.next() {
                Some(r) => r,
                None => match self.scanner.next_item()? {
                    None | Some(Item::DataEnd) => return Ok(None),
                    Some(Item::Record(r)) => r,
                    Some(Item::Chunk { records }) => {
                        self.chunk = records.into_iter();
                        continue;
                    }
                    Some(Item::Truncated(t)) => {
                        self.contents.truncated = Some(t);
                        return Ok(None);
                    }
                },
            };
            match record {
                McapRecord::Channel(c) => {
                    let kind = RecordKind::of_topic(&c.topic);
                    self.channels.insert(
                        c.id,
                        Channel {
                            topic: c.topic,
                            kind,
                        },
                    );
                }
                McapRecord::Message { header, data } => {
                    self.contents.messages += 1;
                    return Ok(Some((header.channel_id, header.log_time, data)));
                }
                McapRecord::Metadata(m) => self.contents.metadata.push(MetadataInfo {
                    name: m.name,
                    entries: m.metadata,
                }),
                _ => {}
            }
        }
    }

    fn topic(&self, channel: u16) -> &str {
        self.channels.get(&channel).map_or("", |c| c.topic.as_str())
    }
}

/// Calls `visit` for every message of `path`, in file order, as raw bytes.
pub fn read_messages(
    path: impl AsRef<Path>,
    mut visit: impl FnMut(Message<'_>),
) -> Result<Contents, ReadError> {
    let mut messages = Messages::open(path.as_ref())?;
    while let Some((channel, log_time_ns, data)) = messages.next()? {
        visit(Message {
            topic: messages.topic(channel),
            log_time_ns,
            data: &data,
        });
    }
    Ok(messages.contents)
}

/// One message of a run log as the record that wrote it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoggedRecord {
    /// MCAP log time (ns): the record's `t_us` times 1000.
    pub log_time_ns: u64,
    /// The record (its topic follows from it: [`crate::TOPICS`]).
    pub record: Record,
}

/// A run log's messages as typed [`Record`]s, one at a time in file order.
///
/// Messages on `/log` (the events again, as `foxglove.Log`), on topics outside the contract
/// and on topics of the kinds not asked for ([`RecordReader::only`]) are skipped without
/// decoding their JSON. A message that does not decode as its topic's record is an error
/// ([`ReadError::Decode`]) naming the topic and the message; the reader stops there.
///
/// ```no_run
/// use runlog::{Record, RecordKind, RecordReader};
///
/// let mut reader = RecordReader::open("run.mcap")?.only(&[RecordKind::Chain]);
/// while let Some(m) = reader.next_record()? {
///     if let Record::Chain(c) = m.record {
///         println!("{} chain {}: s = {}", c.t_us, c.chain, c.s);
///     }
/// }
/// let contents = reader.finish();
/// assert!(contents.truncated.is_none(), "a cut file: `hilgate mcap recover` it");
/// # Ok::<(), runlog::ReadError>(())
/// ```
#[derive(Debug)]
pub struct RecordReader {
    path: PathBuf,
    messages: Messages,
    wanted: [bool; RecordKind::ALL.len()],
    failed: bool,
}

impl RecordReader {
    /// Opens `path` (every record kind selected).
    pub fn open(path: impl AsRef<Path>) -> Result<RecordReader, ReadError> {
        let path = path.as_ref();
        Ok(RecordReader {
            path: path.to_path_buf(),
            messages: Messages::open(path)?,
            wanted: [true; RecordKind::ALL.len()],
            failed: false,
        })
    }

    /// Reads only records of `kinds`; the others are skipped undecoded.
    pub fn only(mut self, kinds: &[RecordKind]) -> RecordReader {
        self.wanted = RecordKind::ALL.map(|k| kinds.contains(&k));
        self
    }

    /// The next record of the selected kinds; `None` at the end of the data (or where a cut
    /// file stops: see [`RecordReader::contents`]).
    pub fn next_record(&mut self) -> Result<Option<LoggedRecord>, ReadError> {
        if self.failed {
            return Ok(None);
        }
        while let Some((channel, log_time_ns, data)) = self.messages.next()? {
            let Some(kind) = self.messages.channels.get(&channel).and_then(|c| c.kind) else {
                continue;
            };
            if !self.wanted[kind as usize] {
                continue;
            }
            return match kind.decode(&data) {
                Ok(record) => Ok(Some(LoggedRecord {
                    log_time_ns,
                    record,
                })),
                Err(source) => {
                    self.failed = true;
                    Err(ReadError::Decode {
                        path: self.path.clone(),
                        topic: self.messages.topic(channel).to_string(),
                        schema: kind.schema_name(),
                        message: self.messages.contents.messages,
                        source,
                    })
                }
            };
        }
        Ok(None)
    }

    /// What was read so far besides the records: message count, the metadata met (the
    /// `run_stats` record comes at the end of the data), where a cut file stops.
    pub fn contents(&self) -> &Contents {
        &self.messages.contents
    }

    /// The file's metadata and truncation, once every record was read.
    pub fn finish(self) -> Contents {
        self.messages.contents
    }
}

impl Iterator for RecordReader {
    type Item = Result<LoggedRecord, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record().transpose()
    }
}
