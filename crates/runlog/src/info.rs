//! `info`: what an MCAP file holds, from its summary when it has one, else by a scan.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::Duration;

use mcap::records::{Record, op};
use serde::Serialize;

use crate::scan::{Item, MAGIC, ReadError, Scanner, Truncation, open_mcap, read_up_to};

/// One channel of a file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TopicInfo {
    /// The MCAP channel id.
    pub channel_id: u16,
    /// Topic name.
    pub topic: String,
    /// Schema name (empty if the channel has no schema).
    pub schema_name: String,
    /// Schema encoding (`jsonschema` for hilgate logs).
    pub schema_encoding: String,
    /// Message encoding (`json` for hilgate logs).
    pub message_encoding: String,
    /// Messages on this channel.
    pub message_count: u64,
}

/// One metadata record.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct MetadataInfo {
    /// Its name (`config`, `run`, `run_end`, `run_stats` in hilgate logs).
    pub name: String,
    /// Its key-value pairs.
    pub entries: BTreeMap<String, String>,
}

/// What an MCAP file holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Info {
    /// The file.
    #[serde(serialize_with = "lossy_path")]
    pub path: PathBuf,
    /// File size (bytes).
    pub file_size: u64,
    /// The writer library named in the header.
    pub library: String,
    /// The header's profile.
    pub profile: String,
    /// Channels by id.
    pub topics: Vec<TopicInfo>,
    /// Messages in all channels.
    pub message_count: u64,
    /// Log time of the first and the last message (ns), if any message.
    pub log_time_range_ns: Option<(u64, u64)>,
    /// Chunks (whole ones, for a truncated file).
    pub chunk_count: u64,
    /// Attachments.
    pub attachment_count: u64,
    /// Metadata records, in file order.
    pub metadata: Vec<MetadataInfo>,
    /// Read from the summary section (`true`), or by scanning the data (`false`).
    pub from_summary: bool,
    /// `None` for a complete file; else where and why it stops (everything above counts
    /// only what lies before that point).
    pub truncated: Option<Truncation>,
}

impl Info {
    /// Last minus first message log time (zero with fewer than two messages).
    pub fn duration(&self) -> Duration {
        self.log_time_range_ns
            .map_or(Duration::ZERO, |(a, b)| Duration::from_nanos(b - a))
    }

    /// A topic by name.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.topic == name)
    }

    /// A metadata record by name (the first with that name).
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|m| m.name == name)
            .map(|m| &m.entries)
    }
}

/// A path as a string, whatever its bytes (JSON has no other way to carry it).
fn lossy_path<S: serde::Serializer>(p: &Path, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&p.display())
}

/// Footer record (opcode, length, 20-byte body) plus the closing magic (bytes).
const FOOTER_TAIL: u64 = 9 + 20 + 8;

/// What `path` holds. A complete file is read through its summary (statistics, chunk and
/// metadata indexes: fast, whatever the size); a file with no summary (a killed run) is
/// scanned record by record up to its last whole record, and says where it stops.
pub fn info(path: impl AsRef<Path>) -> Result<Info, ReadError> {
    let path = path.as_ref();
    let (mut file, len) = open_mcap(path)?;
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(info) = from_summary(path, &mut file, len).map_err(io)? {
        return Ok(info);
    }
    scan(path, len)
}

/// The info from the summary section, `None` if there is none (or it is unusable).
fn from_summary(path: &Path, file: &mut File, len: u64) -> std::io::Result<Option<Info>> {
    if len < MAGIC.len() as u64 + FOOTER_TAIL {
        return Ok(None);
    }
    let mut tail = [0u8; FOOTER_TAIL as usize];
    file.seek(SeekFrom::Start(len - FOOTER_TAIL))?;
    file.read_exact(&mut tail)?;
    if &tail[29..] != MAGIC || tail[0] != op::FOOTER || tail[1..9] != 20u64.to_le_bytes() {
        return Ok(None);
    }
    let Ok(Record::Footer(footer)) = mcap::parse_record(op::FOOTER, &tail[9..29]) else {
        return Ok(None);
    };
    let summary_end = len - FOOTER_TAIL;
    if footer.summary_start == 0 || footer.summary_start > summary_end {
        return Ok(None);
    }
    let mut summary = vec![0u8; (summary_end - footer.summary_start) as usize];
    file.seek(SeekFrom::Start(footer.summary_start))?;
    file.read_exact(&mut summary)?;

    let mut schemas = BTreeMap::new();
    let mut channels = Vec::new();
    let mut stats = None;
    let mut chunk_count = 0u64;
    let mut metadata_indexes = Vec::new();
    let mut attachment_count = 0u64;
    let mut rest = &summary[..];
    while !rest.is_empty() {
        let Some((opcode, body, next)) = split_record(rest) else {
            return Ok(None);
        };
        rest = next;
        let Ok(record) = mcap::parse_record(opcode, body) else {
            return Ok(None);
        };
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => channels.push(c),
            Record::Statistics(s) => stats = Some(s),
            Record::ChunkIndex(_) => chunk_count += 1,
            Record::MetadataIndex(m) => metadata_indexes.push(m),
            Record::AttachmentIndex(_) => attachment_count += 1,
            _ => {}
        }
    }
    // Without statistics there are no message counts: scan instead.
    let Some(stats) = stats else { return Ok(None) };
    let mut metadata = Vec::new();
    for index in &metadata_indexes {
        let mut buf = vec![0u8; index.length as usize];
        file.seek(SeekFrom::Start(index.offset))?;
        if read_up_to(file, &mut buf)? != buf.len() {
            return Ok(None);
        }
        let Some((op::METADATA, body, _)) = split_record(&buf) else {
            return Ok(None);
        };
        let Ok(Record::Metadata(m)) = mcap::parse_record(op::METADATA, body) else {
            return Ok(None);
        };
        metadata.push(MetadataInfo {
            name: m.name,
            entries: m.metadata,
        });
    }
    let (library, profile) = read_header(file)?;
    let topics = channels
        .into_iter()
        .map(|c| {
            let (schema_name, schema_encoding) =
                schemas.get(&c.schema_id).cloned().unwrap_or_default();
            TopicInfo {
                channel_id: c.id,
                message_count: stats
                    .channel_message_counts
                    .get(&c.id)
                    .copied()
                    .unwrap_or(0),
                topic: c.topic,
                schema_name,
                schema_encoding,
                message_encoding: c.message_encoding,
            }
        })
        .collect::<Vec<_>>();
    Ok(Some(Info {
        path: path.to_path_buf(),
        file_size: len,
        library,
        profile,
        topics: sorted(topics),
        message_count: stats.message_count,
        log_time_range_ns: (stats.message_count > 0)
            .then_some((stats.message_start_time, stats.message_end_time)),
        chunk_count: chunk_count.max(u64::from(stats.chunk_count)),
        attachment_count: attachment_count.max(u64::from(stats.attachment_count)),
        metadata,
        from_summary: true,
        truncated: None,
    }))
}

/// The header record's library and profile.
fn read_header(file: &mut File) -> std::io::Result<(String, String)> {
    let mut prefix = [0u8; 9];
    file.seek(SeekFrom::Start(MAGIC.len() as u64))?;
    if read_up_to(file, &mut prefix)? < 9 || prefix[0] != op::HEADER {
        return Ok(Default::default());
    }
    let len = u64::from_le_bytes(prefix[1..9].try_into().unwrap_or_default());
    let mut body = vec![0u8; len.min(1 << 20) as usize];
    read_up_to(file, &mut body)?;
    Ok(match mcap::parse_record(op::HEADER, &body) {
        Ok(Record::Header(h)) => (h.library, h.profile),
        _ => Default::default(),
    })
}

/// Splits one record off `buf`: (opcode, body, rest).
fn split_record(buf: &[u8]) -> Option<(u8, &[u8], &[u8])> {
    let opcode = *buf.first()?;
    let len = u64::from_le_bytes(buf.get(1..9)?.try_into().ok()?);
    let end = 9usize.checked_add(usize::try_from(len).ok()?)?;
    Some((opcode, buf.get(9..end)?, &buf[end..]))
}

fn sorted(mut topics: Vec<TopicInfo>) -> Vec<TopicInfo> {
    topics.sort_by_key(|t| t.channel_id);
    topics
}

/// The info by reading the data section record by record.
fn scan(path: &Path, len: u64) -> Result<Info, ReadError> {
    let mut s = Scanner::open(path)?;
    let mut acc = Accumulator::default();
    let mut truncated = None;
    while let Some(item) = s.next_item()? {
        match item {
            Item::Record(r) => acc.record(r),
            Item::Chunk { records } => {
                acc.chunk_count += 1;
                for r in records {
                    acc.record(r);
                }
            }
            Item::DataEnd => {
                truncated = Some(Truncation {
                    valid_up_to: len,
                    reason: "the data section is whole but the summary or footer is missing \
                             or damaged"
                        .into(),
                });
            }
            Item::Truncated(t) => truncated = Some(t),
        }
    }
    let topics = acc
        .channels
        .into_values()
        .map(|c| {
            let (schema_name, schema_encoding) =
                acc.schemas.get(&c.schema_id).cloned().unwrap_or_default();
            TopicInfo {
                channel_id: c.id,
                message_count: acc.counts.get(&c.id).copied().unwrap_or(0),
                topic: c.topic,
                schema_name,
                schema_encoding,
                message_encoding: c.message_encoding,
            }
        })
        .collect();
    Ok(Info {
        path: path.to_path_buf(),
        file_size: len,
        library: acc.library,
        profile: acc.profile,
        topics: sorted(topics),
        message_count: acc.counts.values().sum(),
        log_time_range_ns: acc.range,
        chunk_count: acc.chunk_count,
        attachment_count: acc.attachment_count,
        metadata: acc.metadata,
        from_summary: false,
        truncated,
    })
}

#[derive(Default)]
struct Accumulator {
    library: String,
    profile: String,
    schemas: BTreeMap<u16, (String, String)>,
    channels: BTreeMap<u16, mcap::records::Channel>,
    counts: BTreeMap<u16, u64>,
    range: Option<(u64, u64)>,
    chunk_count: u64,
    attachment_count: u64,
    metadata: Vec<MetadataInfo>,
}

impl Accumulator {
    fn record(&mut self, r: Record<'static>) {
        match r {
            Record::Header(h) => {
                self.library = h.library;
                self.profile = h.profile;
            }
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                self.channels.insert(c.id, c);
            }
            Record::Message { header, .. } => {
                *self.counts.entry(header.channel_id).or_default() += 1;
                let t = header.log_time;
                self.range = Some(self.range.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
            }
            Record::Attachment { .. } => self.attachment_count += 1,
            Record::Metadata(m) => self.metadata.push(MetadataInfo {
                name: m.name,
                entries: m.metadata,
            }),
            _ => {}
        }
    }
}
