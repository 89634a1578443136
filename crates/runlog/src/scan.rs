//! A forward reader of the MCAP record framing (magic, then opcode u8 + length u64 LE +
//! content) that tolerates a file cut anywhere: it hands out every whole record, and a chunk
//! only once it is whole and its CRC checks, then says where and why it stopped.
//!
//! Record contents are decoded with the mcap crate (`parse_record`, `ChunkReader`).

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};

/// The 8 bytes every MCAP file starts and ends with.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Opcode + length prefix of every record (bytes).
const PREFIX: u64 = 9;

/// Why an MCAP file could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be opened.
    #[error("cannot open {}: {source}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: io::Error,
    },
    /// Reading failed.
    #[error("reading {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{} is not an MCAP file ({why})", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What is wrong: empty, too short, other bytes.
        why: &'static str,
    },
    /// A message does not decode as its topic's record ([`crate::RecordReader`] only).
    #[error(
        "{}: message {message} on {topic} is not a {schema} record ({source}); docs/mcap.md has          the topic contract, `hilgate mcap info` what the file holds",
        path.display()
    )]
    Decode {
        /// The file.
        path: PathBuf,
        /// The message's topic.
        topic: String,
        /// The schema its topic carries.
        schema: &'static str,
        /// The message's number in file order, from 1.
        message: u64,
        /// What does not decode.
        source: serde_json::Error,
    },
}

/// Where a damaged or unfinished file stops being readable.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Truncation {
    /// Bytes from the start of the file that hold whole, valid records.
    pub valid_up_to: u64,
    /// What is at that offset (end of file inside a record, a chunk whose CRC fails, no
    /// summary...).
    pub reason: String,
}

/// One step of the scan.
#[derive(Debug)]
pub(crate) enum Item {
    /// A record outside any chunk (never a chunk).
    Record(Record<'static>),
    /// A whole chunk with a valid CRC: its records, in order.
    Chunk { records: Vec<Record<'static>> },
    /// The Data End record: the summary section follows.
    DataEnd,
    /// The file stops before a Data End record.
    Truncated(Truncation),
}

/// Reads an MCAP file front to back.
#[derive(Debug)]
pub(crate) struct Scanner {
    r: BufReader<File>,
    path: PathBuf,
    pos: u64,
    len: u64,
    buf: Vec<u8>,
    done: bool,
}

impl Scanner {
    /// Opens `path` and checks the leading magic.
    pub(crate) fn open(path: &Path) -> Result<Scanner, ReadError> {
        let (file, len) = open_mcap(path)?;
        Ok(Scanner {
            r: BufReader::with_capacity(1 << 16, file),
            path: path.to_path_buf(),
            pos: MAGIC.len() as u64,
            len,
            buf: Vec::new(),
            done: false,
        })
        .and_then(|mut s| {
            s.r.seek(SeekFrom::Start(s.pos)).map_err(|e| s.io(e))?;
            Ok(s)
        })
    }

    fn io(&self, source: io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn stop(&mut self, reason: String) -> Item {
        self.done = true;
        Item::Truncated(Truncation {
            valid_up_to: self.pos,
            reason,
        })
    }

    /// The next item; `None` after [`Item::DataEnd`] or [`Item::Truncated`].
    pub(crate) fn next_item(&mut self) -> Result<Option<Item>, ReadError> {
        if self.done {
            return Ok(None);
        }
        loop {
            let left = self.len - self.pos;
            if left == 0 {
                return Ok(Some(
                    self.stop("the file ends with no Data End record".into()),
                ));
            }
            if left < PREFIX {
                let reason = format!("the file ends inside a record header ({left} bytes left)");
                return Ok(Some(self.stop(reason)));
            }
            let mut prefix = [0u8; PREFIX as usize];
            self.r.read_exact(&mut prefix).map_err(|e| self.io(e))?;
            let opcode = prefix[0];
            let mut l = [0u8; 8];
            l.copy_from_slice(&prefix[1..]);
            let body_len = u64::from_le_bytes(l);
            if body_len > left - PREFIX {
                let reason = format!(
                    "the file ends inside a {} record ({} of {body_len} bytes present)",
                    op_name(opcode),
                    left - PREFIX
                );
                // Leave the reader where the record starts.
                self.r
                    .seek_relative(-(PREFIX as i64))
                    .map_err(|e| self.io(e))?;
                return Ok(Some(self.stop(reason)));
            }
            // Records the scan has no use for are skipped without reading them.
            if matches!(opcode, op::MESSAGE_INDEX) || opcode >= 0x80 {
                self.r
                    .seek_relative(body_len as i64)
                    .map_err(|e| self.io(e))?;
                self.pos += PREFIX + body_len;
                continue;
            }
            // body_len <= file size, so this allocation is bounded by the file.
            self.buf.resize(body_len as usize, 0);
            self.r.read_exact(&mut self.buf).map_err(|e| self.io(e))?;
            let item = match opcode {
                op::DATA_END | op::FOOTER => {
                    self.done = true;
                    Ok(Item::DataEnd)
                }
                op::CHUNK => read_chunk(&self.buf).map(|records| Item::Chunk { records }),
                _ => mcap::parse_record(opcode, &self.buf)
                    .map(|r| Item::Record(r.into_owned()))
                    .map_err(|e| e.to_string()),
            };
            return Ok(Some(match item {
                Ok(item) => {
                    self.pos += PREFIX + body_len;
                    item
                }
                Err(why) => {
                    let reason = format!("a {} record is damaged: {why}", op_name(opcode));
                    self.stop(reason)
                }
            }));
        }
    }
}

/// Every record of a chunk, or why the chunk is unusable (bad CRC, cut inner record,
/// unsupported compression).
fn read_chunk(body: &[u8]) -> Result<Vec<Record<'static>>, String> {
    let Record::Chunk { header, data } =
        mcap::parse_record(op::CHUNK, body).map_err(|e| e.to_string())?
    else {
        return Err("not a chunk".into());
    };
    let reader = mcap::read::ChunkReader::new(header, &data).map_err(|e| e.to_string())?;
    reader
        .map(|r| r.map(Record::into_owned).map_err(|e| e.to_string()))
        .collect()
}

/// Opens `path`, checks the leading magic, returns the file (positioned after the magic)
/// and its length.
pub(crate) fn open_mcap(path: &Path) -> Result<(File, u64), ReadError> {
    let mut file = File::open(path).map_err(|source| ReadError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = file.metadata().map_err(io)?;
    if meta.is_dir() {
        let source = io::Error::new(io::ErrorKind::IsADirectory, "is a directory");
        return Err(ReadError::Open {
            path: path.to_path_buf(),
            source,
        });
    }
    let len = meta.len();
    let not = |why| ReadError::NotMcap {
        path: path.to_path_buf(),
        why,
    };
    if len == 0 {
        return Err(not("empty file"));
    }
    let mut magic = [0u8; 8];
    let n = read_up_to(&mut file, &mut magic).map_err(io)?;
    if magic[..n] != MAGIC[..n] {
        return Err(not("no MCAP magic at the start"));
    }
    if n < MAGIC.len() {
        return Err(not("shorter than the MCAP magic"));
    }
    Ok((file, len))
}

/// Reads until `buf` is full or the end of the file; returns the bytes read.
pub(crate) fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// A record kind's name, for messages.
pub(crate) fn op_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "Message Index",
        op::CHUNK_INDEX => "Chunk Index",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "Attachment Index",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "Metadata Index",
        op::SUMMARY_OFFSET => "Summary Offset",
        op::DATA_END => "Data End",
        _ => "unknown",
    }
}
