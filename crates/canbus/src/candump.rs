//! `candump -L` log files: read, write, format and parse.
//!
//! One frame per line, as can-utils' `candump -L` (log format) prints it:
//!
//! ```text
//! (1436509052.249713) vcan0 123#DEADBEEF
//! (1436509052.250001) vcan0 12345678#00
//! (1436509052.250100) vcan0 701#R
//! (1436509052.250200) vcan0 701#R1
//! (1436509052.250300) vcan0 20000100#0000000000000000
//! (1436509052.250400) vcan0 181#0102 R
//! ```
//!
//! - timestamp: seconds with exactly six decimals (seconds zero-padded to ten digits, as
//!   candump's `%010lu.%06lu`), in parentheses;
//! - interface name (candump right-aligns names to a common width; any run of spaces is read);
//! - frame: id, `#`, data as uppercase hex pairs. Standard ids are three hex digits, extended
//!   ids eight; an eight-digit id with bit 29 (`0x20000000`, `CAN_ERR_FLAG`) set is an error
//!   frame. `R` marks a remote frame, followed by its DLC when that is not zero (`123#R4`).
//!   When reading, `.` separators between data bytes, lowercase hex and a `_X` len8_dlc suffix
//!   (ignored) are accepted; CAN FD frames (`123##1...`) are rejected.
//! - optionally ` T` or ` R`: the direction `candump -L -x` appends (sent by this host /
//!   received).
//!
//! Timestamps become [`Instant`]s with the UNIX epoch as their epoch (microseconds exact);
//! [`ReplayBus`](crate::ReplayBus) rebases them. Blank lines and candump's `DROPCOUNT:` notices
//! are skipped; anything else malformed is an error carrying its line number.

use core::fmt;
use std::io::{self, BufRead, Write};

use canopen::{CanId, Frame, Instant};

use crate::event::ErrorFrame;
use crate::filter::{EFF_MASK, ERR_FLAG};

/// What a log line carries: a data/remote frame or an error frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LogFrame {
    Frame(Frame),
    Error(ErrorFrame),
}

/// The direction mark of `candump -x` (` T` / ` R` at the end of a line): [`Direction::Tx`]
/// for a frame the logging host sent, [`Direction::Rx`] for one it received.
pub use canopen::Direction;

/// One log line.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct LogEntry {
    /// The line's timestamp: microseconds since the log's epoch (the UNIX epoch for a real
    /// candump).
    pub at: Instant,
    pub iface: String,
    pub frame: LogFrame,
    pub direction: Option<Direction>,
}

/// Why a line could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseError {
    #[error("expected '(seconds.micros)' timestamp")]
    Timestamp,
    #[error("missing interface name")]
    Interface,
    #[error("missing frame")]
    MissingFrame,
    #[error("frame has no '#' after the id")]
    NoDelimiter,
    #[error("id must be 3 (standard) or 8 (extended/error) hex digits")]
    Id,
    #[error("data must be hex byte pairs, at most 8 bytes")]
    Data,
    #[error("remote frame DLC must be a single digit 0..=8")]
    RemoteDlc,
    #[error("CAN FD frames are not supported")]
    CanFd,
    #[error("unexpected text after the frame: {0:?}")]
    Trailing(String),
}

/// A line that could not be read, with its 1-based line number.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("candump log line {line}: {kind}")]
    Parse { line: usize, kind: ParseError },
    #[error("candump log line {line}: {source}")]
    Io {
        line: usize,
        #[source]
        source: io::Error,
    },
}

impl LogError {
    pub fn line(&self) -> usize {
        match self {
            LogError::Parse { line, .. } | LogError::Io { line, .. } => *line,
        }
    }
}

fn hex_digit(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

fn parse_hex_u32(s: &str) -> Option<u32> {
    s.bytes()
        .try_fold(0u32, |acc, c| Some(acc << 4 | u32::from(hex_digit(c)?)))
}

/// Parses the `(seconds.fraction)` timestamp into microseconds (fraction digits past six are
/// truncated).
fn parse_timestamp(s: &str) -> Result<Instant, ParseError> {
    let inner = s
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or(ParseError::Timestamp)?;
    let (secs, frac) = inner.split_once('.').unwrap_or((inner, ""));
    if secs.is_empty() || !secs.bytes().all(|c| c.is_ascii_digit()) {
        return Err(ParseError::Timestamp);
    }
    if !frac.bytes().all(|c| c.is_ascii_digit()) || frac.len() > 9 {
        return Err(ParseError::Timestamp);
    }
    let secs: u64 = secs.parse().map_err(|_| ParseError::Timestamp)?;
    let mut micros = 0u64;
    for i in 0..6 {
        let d = frac.as_bytes().get(i).map_or(0, |c| u64::from(c - b'0'));
        micros = micros * 10 + d;
    }
    secs.checked_mul(1_000_000)
        .and_then(|s| s.checked_add(micros))
        .map(Instant::from_micros)
        .ok_or(ParseError::Timestamp)
}

/// Parses a frame in candump's compact form (`123#DEADBEEF`, `123#R4`, `20000004#...`).
pub fn parse_frame(s: &str) -> Result<LogFrame, ParseError> {
    let (id_str, rest) = s.split_once('#').ok_or(ParseError::NoDelimiter)?;
    if rest.starts_with('#') {
        return Err(ParseError::CanFd);
    }
    let raw = parse_hex_u32(id_str).ok_or(ParseError::Id)?;
    let (id, error) = match id_str.len() {
        3 if raw <= 0x7FF => (CanId::Standard(raw as u16), false),
        8 if raw & ERR_FLAG != 0 => (CanId::Extended(raw & EFF_MASK), true),
        8 if raw <= EFF_MASK => (CanId::Extended(raw), false),
        _ => return Err(ParseError::Id),
    };
    if let Some(dlc) = rest.strip_prefix(['R', 'r']) {
        if error {
            return Err(ParseError::Id);
        }
        let dlc = match dlc.as_bytes() {
            [] => 0,
            [d @ b'0'..=b'8'] => d - b'0',
            _ => return Err(ParseError::RemoteDlc),
        };
        return Ok(LogFrame::Frame(Frame::remote(id, dlc)));
    }
    // len8_dlc suffix (`_X`, a DLC of 9..15 on an 8-byte frame): accepted and ignored.
    let data_str = match rest.split_once('_') {
        Some((d, dlc)) if dlc.len() == 1 && hex_digit(dlc.as_bytes()[0]).is_some() => d,
        Some(_) => return Err(ParseError::Data),
        None => rest,
    };
    let mut data = [0u8; 8];
    let mut len = 0usize;
    let mut digits = data_str.bytes().filter(|&c| c != b'.');
    while let Some(hi) = digits.next() {
        let lo = digits.next().ok_or(ParseError::Data)?;
        if len == 8 {
            return Err(ParseError::Data);
        }
        data[len] =
            hex_digit(hi).ok_or(ParseError::Data)? << 4 | hex_digit(lo).ok_or(ParseError::Data)?;
        len += 1;
    }
    if error {
        return Ok(LogFrame::Error(ErrorFrame::new(raw & EFF_MASK, data)));
    }
    let frame = Frame::new(id, &data[..len]).map_err(|_| ParseError::Data)?;
    Ok(LogFrame::Frame(frame))
}

/// Parses one line; `Ok(None)` for a blank line or a `DROPCOUNT:` notice.
pub fn parse_line(line: &str) -> Result<Option<LogEntry>, ParseError> {
    let line = line.trim();
    if line.is_empty() || line.starts_with("DROPCOUNT:") {
        return Ok(None);
    }
    let mut fields = line.split_ascii_whitespace();
    let at = parse_timestamp(fields.next().ok_or(ParseError::Timestamp)?)?;
    let iface = fields.next().ok_or(ParseError::Interface)?;
    let frame = parse_frame(fields.next().ok_or(ParseError::MissingFrame)?)?;
    let direction = match fields.next() {
        None => None,
        Some("T") => Some(Direction::Tx),
        Some("R") => Some(Direction::Rx),
        Some(other) => return Err(ParseError::Trailing(other.to_owned())),
    };
    if let Some(extra) = fields.next() {
        return Err(ParseError::Trailing(extra.to_owned()));
    }
    Ok(Some(LogEntry {
        at,
        iface: iface.to_owned(),
        frame,
        direction,
    }))
}

impl fmt::Display for LogFrame {
    /// candump's compact form: `123#DEADBEEF`, `123#R`, `123#R4`, `12345678#..`, `2000XXXX#..`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LogFrame::Frame(fr) => {
                match fr.id() {
                    CanId::Standard(id) => write!(f, "{:03X}#", id & 0x7FF)?,
                    CanId::Extended(id) => write!(f, "{:08X}#", id & EFF_MASK)?,
                }
                if fr.is_remote() {
                    f.write_str("R")?;
                    if fr.dlc() != 0 {
                        write!(f, "{}", fr.dlc())?;
                    }
                    return Ok(());
                }
                for b in fr.data() {
                    write!(f, "{b:02X}")?;
                }
                Ok(())
            }
            LogFrame::Error(e) => {
                write!(f, "{:08X}#", e.class() | ERR_FLAG)?;
                for b in e.data() {
                    write!(f, "{b:02X}")?;
                }
                Ok(())
            }
        }
    }
}

/// Formats a timestamp as candump does: `(SSSSSSSSSS.uuuuuu)`.
pub struct Timestamp(pub Instant);

impl fmt::Display for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let us = self.0.as_micros();
        write!(f, "({:010}.{:06})", us / 1_000_000, us % 1_000_000)
    }
}

impl fmt::Debug for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

impl fmt::Display for LogEntry {
    /// The log line without its newline.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {} {}", Timestamp(self.at), self.iface, self.frame)?;
        match self.direction {
            Some(Direction::Tx) => f.write_str(" T"),
            Some(Direction::Rx) => f.write_str(" R"),
            None => Ok(()),
        }
    }
}

/// Reads a log line by line: an iterator of entries, each error with its line number.
#[derive(Debug)]
pub struct LogReader<R> {
    input: R,
    line: usize,
    buf: String,
}

impl<R: BufRead> LogReader<R> {
    pub fn new(input: R) -> Self {
        Self {
            input,
            line: 0,
            buf: String::new(),
        }
    }

    /// The number of the last line read (1-based).
    pub fn line(&self) -> usize {
        self.line
    }
}

impl<R: BufRead> Iterator for LogReader<R> {
    type Item = Result<LogEntry, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            self.buf.clear();
            self.line += 1;
            match self.input.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(source) => {
                    return Some(Err(LogError::Io {
                        line: self.line,
                        source,
                    }));
                }
            }
            match parse_line(&self.buf) {
                Ok(Some(entry)) => return Some(Ok(entry)),
                Ok(None) => continue,
                Err(kind) => {
                    return Some(Err(LogError::Parse {
                        line: self.line,
                        kind,
                    }));
                }
            }
        }
    }
}

/// Reads a whole log from a string (tests, embedded fixtures).
pub fn parse_log(text: &str) -> Result<Vec<LogEntry>, LogError> {
    LogReader::new(text.as_bytes()).collect()
}

/// Writes log lines. Buffer the writer (`BufWriter`) for files.
#[derive(Debug)]
pub struct LogWriter<W> {
    out: W,
}

impl<W: Write> LogWriter<W> {
    pub fn new(out: W) -> Self {
        Self { out }
    }

    pub fn write_entry(&mut self, entry: &LogEntry) -> io::Result<()> {
        writeln!(self.out, "{entry}")
    }

    /// Writes one line without building a [`LogEntry`] (no allocation).
    pub fn write(
        &mut self,
        at: Instant,
        iface: &str,
        frame: &LogFrame,
        direction: Option<Direction>,
    ) -> io::Result<()> {
        write!(self.out, "{} {iface} {frame}", Timestamp(at))?;
        match direction {
            Some(Direction::Tx) => self.out.write_all(b" T\n"),
            Some(Direction::Rx) => self.out.write_all(b" R\n"),
            None => self.out.write_all(b"\n"),
        }
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    pub fn get_ref(&self) -> &W {
        &self.out
    }

    pub fn into_inner(self) -> W {
        self.out
    }
}
