//! Reading a run log back in file order: every message with its topic, every metadata
//! record, and where a cut file stops.
//!
//! The writer writes records in the order they were pushed, so file order is push order,
//! across topics too; [`read_messages`] hands the messages out in that order. It reads a
//! truncated file up to its last whole chunk and says where it stopped.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::records::Record;

use crate::info::MetadataInfo;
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

/// What [`read_messages`] found besides the messages.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Contents {
    /// Messages handed out.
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

/// Calls `visit` for every message of `path`, in file order.
pub fn read_messages(
    path: impl AsRef<Path>,
    mut visit: impl FnMut(Message<'_>),
) -> Result<Contents, ReadError> {
    let mut scanner = Scanner::open(path.as_ref())?;
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut contents = Contents::default();
    let mut record = |r: Record<'static>, contents: &mut Contents| match r {
        Record::Channel(c) => {
            topics.insert(c.id, c.topic);
        }
        Record::Message { header, data } => {
            contents.messages += 1;
            visit(Message {
                topic: topics.get(&header.channel_id).map_or("", String::as_str),
                log_time_ns: header.log_time,
                data: &data,
            });
        }
        Record::Metadata(m) => contents.metadata.push(MetadataInfo {
            name: m.name,
            entries: m.metadata,
        }),
        _ => {}
    };
    while let Some(item) = scanner.next_item()? {
        match item {
            Item::Record(r) => record(r, &mut contents),
            Item::Chunk { records } => {
                for r in records {
                    record(r, &mut contents);
                }
            }
            Item::DataEnd => break,
            Item::Truncated(t) => {
                contents.truncated = Some(t);
                break;
            }
        }
    }
    Ok(contents)
}
