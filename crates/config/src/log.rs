//! `[log]`: how `run.mcap` is written (docs/mcap.md). Absent: [`LogSection::default`].

use serde::{Deserialize, Serialize};

/// The run log's file format options.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSection {
    /// Chunk compression of `run.mcap`: `"zstd"` (default) or `"none"`.
    #[serde(default)]
    pub compression: LogCompression,
}

impl LogSection {
    /// Every value is its default (the section is then not written back out, so the
    /// resolved configuration in a log's `config` metadata stays as it was before `[log]`).
    pub fn is_default(&self) -> bool {
        *self == LogSection::default()
    }
}

/// `log.compression`: how the chunks of `run.mcap` are compressed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogCompression {
    /// zstd level 1 (the mcap crate's vendored codec; docs/mcap.md, "Compression").
    #[default]
    Zstd,
    /// Uncompressed chunks, as logs before `[log]` existed.
    None,
}
