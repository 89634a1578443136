//! `/events` (`hilgate.Event`) and its copy on `/log` as `foxglove.Log`, which Foxglove's Log
//! panel shows with no set-up.

use core::fmt;

use serde::Deserialize;
use serde::ser::{Serialize, SerializeStruct, Serializer};
use serde_json::{Value, json};

use super::{Payload, boolean, integer, one_of, t_us};

/// Bytes of text an event carries; longer text is cut at a character boundary.
pub const EVENT_TEXT_CAPACITY: usize = 120;

/// How serious an event is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    /// Normal operation worth a line (state changes, start, stop).
    Info,
    /// Something unusual that the run survives (a late PDO, an SDO retry).
    Warn,
    /// Something that failed (a drive fault, a missed heartbeat).
    Error,
}

impl Level {
    /// The name written in `hilgate.Event` messages.
    pub const fn as_str(self) -> &'static str {
        match self {
            Level::Info => "info",
            Level::Warn => "warn",
            Level::Error => "error",
        }
    }

    /// The `foxglove.LogLevel` value (1 debug, 2 info, 3 warning, 4 error, 5 fatal).
    pub const fn foxglove(self) -> u8 {
        match self {
            Level::Info => 2,
            Level::Warn => 3,
            Level::Error => 4,
        }
    }
}

/// Up to [`EVENT_TEXT_CAPACITY`] bytes of UTF-8 in a fixed buffer: no heap.
///
/// Always valid UTF-8: text is cut at the last character boundary that fits, and
/// [`EventText::is_truncated`] tells it was. It also implements [`fmt::Write`], so
/// `write!(text, "overrun by {ns} ns")` formats into it without allocating.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct EventText {
    buf: [u8; EVENT_TEXT_CAPACITY],
    len: u8,
    truncated: bool,
}

impl EventText {
    /// Empty text.
    pub const EMPTY: EventText = EventText {
        buf: [0; EVENT_TEXT_CAPACITY],
        len: 0,
        truncated: false,
    };

    /// `text`, cut at a character boundary if longer than [`EVENT_TEXT_CAPACITY`] bytes.
    pub fn new(text: &str) -> EventText {
        let mut t = EventText::EMPTY;
        t.push_str(text);
        t
    }

    /// Appends as much of `text` as fits, cut at a character boundary. Returns whether all
    /// of it fitted.
    pub fn push_str(&mut self, text: &str) -> bool {
        let len = usize::from(self.len);
        let room = EVENT_TEXT_CAPACITY - len;
        let mut n = text.len().min(room);
        while !text.is_char_boundary(n) {
            n -= 1;
        }
        self.buf[len..len + n].copy_from_slice(&text.as_bytes()[..n]);
        // n <= EVENT_TEXT_CAPACITY = 120 fits in a u8.
        self.len = (len + n) as u8;
        let all = n == text.len();
        self.truncated |= !all;
        all
    }

    /// The text.
    pub fn as_str(&self) -> &str {
        // Only whole characters are ever copied in, so this cannot fail; "" is unreachable.
        core::str::from_utf8(&self.buf[..usize::from(self.len)]).unwrap_or("")
    }

    /// Length in bytes.
    pub const fn len(&self) -> usize {
        self.len as usize
    }

    /// No text.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Some text did not fit and was cut off.
    pub const fn is_truncated(&self) -> bool {
        self.truncated
    }
}

impl Default for EventText {
    fn default() -> Self {
        EventText::EMPTY
    }
}

impl fmt::Debug for EventText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)?;
        if self.truncated {
            f.write_str("...")
        } else {
            Ok(())
        }
    }
}

impl fmt::Display for EventText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Text that does not fit is cut, never an error: formatting into an event cannot fail.
impl fmt::Write for EventText {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.push_str(s);
        Ok(())
    }
}

impl From<&str> for EventText {
    fn from(s: &str) -> Self {
        EventText::new(s)
    }
}

/// Something that happened during the run (`/events`, and `/log` as `foxglove.Log`).
///
/// Reading back, text longer than [`EVENT_TEXT_CAPACITY`] bytes is cut as when it was
/// written, and `truncated` is kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(from = "EventJson")]
pub struct EventRecord {
    /// When (us, run time base).
    pub t_us: u64,
    /// How serious.
    pub level: Level,
    /// A stable, machine-readable code (the gateway's event table); 0 for free text.
    pub code: u16,
    /// What happened, at most [`EVENT_TEXT_CAPACITY`] bytes.
    pub text: EventText,
}

impl EventRecord {
    /// An event; `text` is cut at a character boundary if too long. Does not allocate.
    pub fn new(t_us: u64, level: Level, code: u16, text: &str) -> EventRecord {
        EventRecord {
            t_us,
            level,
            code,
            text: EventText::new(text),
        }
    }
}

impl Serialize for EventRecord {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("EventRecord", 5)?;
        st.serialize_field("t_us", &self.t_us)?;
        st.serialize_field("level", self.level.as_str())?;
        st.serialize_field("code", &self.code)?;
        st.serialize_field("text", self.text.as_str())?;
        st.serialize_field("truncated", &self.text.is_truncated())?;
        st.end()
    }
}

/// A `hilgate.Event` message as JSON has it.
#[derive(Deserialize)]
struct EventJson {
    t_us: u64,
    level: Level,
    code: u16,
    text: String,
    truncated: bool,
}

impl From<EventJson> for EventRecord {
    fn from(j: EventJson) -> EventRecord {
        let mut e = EventRecord::new(j.t_us, j.level, j.code, &j.text);
        e.text.truncated |= j.truncated;
        e
    }
}

impl Payload for EventRecord {
    const SCHEMA_NAME: &'static str = "hilgate.Event";
    const TITLE: &'static str = "Something that happened during the run";

    fn properties() -> Value {
        json!({
            "t_us": t_us(),
            "level": one_of("severity", &["info", "warn", "error"]),
            "code": integer("event code (0: free text)", 0, u64::from(u16::MAX)),
            "text": {
                "type": "string",
                "maxLength": EVENT_TEXT_CAPACITY,
                "description": "what happened (UTF-8, at most 120 bytes)",
            },
            "truncated": boolean("the text was cut to fit"),
        })
    }

    fn required() -> &'static [&'static str] {
        &["t_us", "level", "code", "text", "truncated"]
    }
}

/// An event as Foxglove's well-known `foxglove.Log` (`/log`).
#[derive(Debug)]
pub(crate) struct FoxgloveLog<'a> {
    pub(crate) event: &'a EventRecord,
}

impl Serialize for FoxgloveLog<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct Time(u64);
        impl Serialize for Time {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut st = s.serialize_struct("Time", 2)?;
                st.serialize_field("sec", &(self.0 / 1_000_000))?;
                st.serialize_field("nsec", &((self.0 % 1_000_000) * 1000))?;
                st.end()
            }
        }
        struct Message<'a>(&'a EventRecord);
        impl Serialize for Message<'_> {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.collect_str(&format_args!("[{}] {}", self.0.code, self.0.text))
            }
        }
        let e = self.event;
        let mut st = s.serialize_struct("Log", 6)?;
        st.serialize_field("timestamp", &Time(e.t_us))?;
        st.serialize_field("level", &e.level.foxglove())?;
        st.serialize_field("message", &Message(e))?;
        st.serialize_field("name", "hilgate")?;
        st.serialize_field("file", "")?;
        st.serialize_field("line", &0u32)?;
        st.end()
    }
}

impl Payload for FoxgloveLog<'_> {
    const SCHEMA_NAME: &'static str = "foxglove.Log";
    const TITLE: &'static str = "A log message (Foxglove well-known schema)";

    fn properties() -> Value {
        json!({
            "timestamp": {
                "type": "object",
                "description": "time of the message (the event's t_us)",
                "properties": {
                    "sec": { "type": "integer", "minimum": 0 },
                    "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
                },
                "required": ["sec", "nsec"],
            },
            "level": {
                "type": "integer",
                "minimum": 0,
                "maximum": 5,
                "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal",
            },
            "message": { "type": "string", "description": "\"[code] text\"" },
            "name": { "type": "string", "description": "source: \"hilgate\"" },
            "file": { "type": "string", "description": "source file (empty)" },
            "line": { "type": "integer", "minimum": 0, "description": "source line (0)" },
        })
    }

    fn required() -> &'static [&'static str] {
        &["timestamp", "level", "message", "name", "file", "line"]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::fmt::Write as _;

    #[test]
    fn text_is_cut_at_a_char_boundary() {
        // 119 ASCII bytes then a 3-byte character: the character does not fit.
        let s = format!("{}€", "a".repeat(119));
        let t = EventText::new(&s);
        assert_eq!(t.len(), 119);
        assert!(t.is_truncated());
        assert_eq!(t.as_str(), "a".repeat(119));
        // Exactly 120 bytes fit whole.
        let s = format!("{}€", "a".repeat(117));
        let t = EventText::new(&s);
        assert_eq!(
            (t.len(), t.is_truncated(), t.as_str()),
            (120, false, s.as_str())
        );
        // All multi-byte: 4-byte characters, 30 fit.
        let t = EventText::new(&"🦀".repeat(31));
        assert_eq!((t.len(), t.is_truncated()), (120, true));
        assert_eq!(t.as_str(), "🦀".repeat(30));
    }

    #[test]
    fn formatting_appends_and_cuts() {
        let mut t = EventText::new("overrun ");
        write!(t, "{} ns", 1234).unwrap();
        assert_eq!(t.as_str(), "overrun 1234 ns");
        assert!(!t.is_truncated());
        write!(t, "{}", "x".repeat(200)).unwrap();
        assert_eq!(t.len(), EVENT_TEXT_CAPACITY);
        assert!(t.is_truncated());
    }

    #[test]
    fn serialises_both_forms_and_matches_the_schemas() {
        let e = EventRecord::new(1_500_250, Level::Warn, 42, "late TPDO from node 3");
        assert_eq!(
            serde_json::to_string(&e).unwrap(),
            r#"{"t_us":1500250,"level":"warn","code":42,"text":"late TPDO from node 3","truncated":false}"#
        );
        crate::record::test_util::assert_matches_schema(&e);
        let log = FoxgloveLog { event: &e };
        let v = serde_json::to_value(&log).unwrap();
        assert_eq!(v["timestamp"], json!({ "sec": 1, "nsec": 500_250_000 }));
        assert_eq!(v["level"], 3);
        assert_eq!(v["message"], "[42] late TPDO from node 3");
        crate::record::test_util::assert_matches_schema(&log);
    }

    #[test]
    fn reads_back_what_it_wrote_truncation_included() {
        for e in [
            EventRecord::new(1_500_250, Level::Warn, 42, "late TPDO from node 3"),
            EventRecord::new(7, Level::Error, 20, &"x".repeat(200)),
            EventRecord::new(0, Level::Info, 0, ""),
        ] {
            let json = serde_json::to_vec(&e).unwrap();
            assert_eq!(serde_json::from_slice::<EventRecord>(&json).unwrap(), e);
        }
    }
}
