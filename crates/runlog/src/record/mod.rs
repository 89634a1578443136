//! What the real-time thread logs: fixed-size, `Copy` records with no heap, one kind per topic
//! family.
//!
//! A [`Record`] is what crosses the wait-free queue. Every payload lives in its own file
//! together with its JSON Schema and its serialisation, so that adding a field touches one
//! file: the struct (field and doc with its unit), the schema's `properties` (and `required`),
//! and, for the two payloads with a hand-written `Serialize` ([`FrameRecord`],
//! [`EventRecord`]), the serialiser. A unit test per payload checks that the serialised keys
//! and the schema's properties are the same set.
//!
//! Every record also deserializes from the JSON it writes, so a log reads back through the
//! types that wrote it ([`crate::RecordReader`]); [`RecordKind::decode`] is the one place a
//! message's bytes become a [`Record`].
//!
//! Units are in the field names where they have one (`_us`, `_ns`, `_mm`, `_deg`, `_rad`,
//! `_rad_s`, `_rad_s2`, `_n`); the docs say the rest. Non-finite floats (NaN, inf) are
//! written as JSON `null`, which every schema allows for its number fields, and read back as
//! NaN.

mod call;
mod chain;
mod cycle;
mod event;
mod frame;
mod pose;

pub use call::{BusCall, BusCallEvent, IfaceLabel};
pub use call::{Call, CallRecord};
pub use chain::{ChainIdentification, ChainRecord, DriveMode};
pub use cycle::CycleTiming;
pub use event::{EVENT_TEXT_CAPACITY, EventRecord, EventText, Level};
pub use frame::{FrameRecord, FrameRecordError};
pub use pose::{PoseRecord, PoseSource};

pub(crate) use event::FoxgloveLog;

use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Value, json};

/// One logged item, as the real-time thread pushes it: fixed size, `Copy`, no heap.
///
/// Each variant goes to one topic (or, for poses and chains, one topic per source or chain);
/// see [`crate::TOPICS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// A CAN frame in either direction: `/can/frames`.
    Frame(FrameRecord),
    /// A platform pose: `/pose/desired`, `/pose/actual` or `/pose/measured`.
    Pose(PoseRecord),
    /// One chain's controller state: `/chain/1` .. `/chain/4`.
    Chain(ChainRecord),
    /// Timing of one control cycle: `/cycle`.
    Cycle(CycleTiming),
    /// Something that happened: `/events` (and `/log` as `foxglove.Log`).
    Event(EventRecord),
    /// A call on the gateway other than a frame (timeout, stop): `/gateway/calls`.
    Call(CallRecord),
}

/// The largest record, in bytes: the cost of one queue slot.
pub const RECORD_SIZE: usize = core::mem::size_of::<Record>();

// A slot is copied twice per record (push, pop); keep it small.
const _: () = assert!(RECORD_SIZE <= 160);

impl Record {
    /// The record's time stamp [µs, in the run's time base; see [`crate::TimeBase`]].
    pub const fn t_us(&self) -> u64 {
        match self {
            Record::Frame(r) => r.t_us,
            Record::Pose(r) => r.t_us,
            Record::Chain(r) => r.t_us,
            Record::Cycle(r) => r.t_us,
            Record::Event(r) => r.t_us,
            Record::Call(r) => r.t_us,
        }
    }

    /// Which kind of record this is (what its topic carries).
    pub const fn kind(&self) -> RecordKind {
        match self {
            Record::Frame(_) => RecordKind::Frame,
            Record::Pose(_) => RecordKind::Pose,
            Record::Chain(_) => RecordKind::Chain,
            Record::Cycle(_) => RecordKind::Cycle,
            Record::Event(_) => RecordKind::Event,
            Record::Call(_) => RecordKind::Call,
        }
    }

    /// An event record with `text` truncated to [`EVENT_TEXT_CAPACITY`] bytes at a character
    /// boundary. Does not allocate.
    pub fn event(t_us: u64, level: Level, code: u16, text: &str) -> Record {
        Record::Event(EventRecord::new(t_us, level, code, text))
    }
}

impl From<FrameRecord> for Record {
    fn from(r: FrameRecord) -> Record {
        Record::Frame(r)
    }
}
impl From<PoseRecord> for Record {
    fn from(r: PoseRecord) -> Record {
        Record::Pose(r)
    }
}
impl From<ChainRecord> for Record {
    fn from(r: ChainRecord) -> Record {
        Record::Chain(r)
    }
}
impl From<CycleTiming> for Record {
    fn from(r: CycleTiming) -> Record {
        Record::Cycle(r)
    }
}
impl From<CallRecord> for Record {
    fn from(r: CallRecord) -> Record {
        Record::Call(r)
    }
}
impl From<EventRecord> for Record {
    fn from(r: EventRecord) -> Record {
        Record::Event(r)
    }
}

/// Which record a topic carries: how its messages decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RecordKind {
    /// `/can/frames`: [`FrameRecord`].
    Frame,
    /// `/pose/desired`, `/pose/actual`, `/pose/measured`: [`PoseRecord`].
    Pose,
    /// `/chain/1` .. `/chain/4`: [`ChainRecord`].
    Chain,
    /// `/cycle`: [`CycleTiming`].
    Cycle,
    /// `/events`: [`EventRecord`].
    Event,
    /// `/gateway/calls`: [`CallRecord`].
    Call,
}

impl RecordKind {
    /// Every kind.
    pub const ALL: [RecordKind; 6] = [
        RecordKind::Frame,
        RecordKind::Pose,
        RecordKind::Chain,
        RecordKind::Cycle,
        RecordKind::Event,
        RecordKind::Call,
    ];

    /// The kind a topic of the contract carries; `None` for `/log` (the events again, as
    /// `foxglove.Log`) and for topics outside the contract.
    pub fn of_topic(topic: &str) -> Option<RecordKind> {
        Some(match topic {
            "/can/frames" => RecordKind::Frame,
            "/pose/desired" | "/pose/actual" | "/pose/measured" => RecordKind::Pose,
            "/chain/1" | "/chain/2" | "/chain/3" | "/chain/4" => RecordKind::Chain,
            "/cycle" => RecordKind::Cycle,
            "/events" => RecordKind::Event,
            "/gateway/calls" => RecordKind::Call,
            _ => return None,
        })
    }

    /// The MCAP schema name of this kind's topics (e.g. `hilgate.CanFrame`).
    pub const fn schema_name(self) -> &'static str {
        match self {
            RecordKind::Frame => FrameRecord::SCHEMA_NAME,
            RecordKind::Pose => PoseRecord::SCHEMA_NAME,
            RecordKind::Chain => ChainRecord::SCHEMA_NAME,
            RecordKind::Cycle => CycleTiming::SCHEMA_NAME,
            RecordKind::Event => EventRecord::SCHEMA_NAME,
            RecordKind::Call => CallRecord::SCHEMA_NAME,
        }
    }

    /// The record in a message of this kind (its JSON bytes).
    pub fn decode(self, json: &[u8]) -> Result<Record, serde_json::Error> {
        Ok(match self {
            RecordKind::Frame => Record::Frame(serde_json::from_slice(json)?),
            RecordKind::Pose => Record::Pose(serde_json::from_slice(json)?),
            RecordKind::Chain => Record::Chain(serde_json::from_slice(json)?),
            RecordKind::Cycle => Record::Cycle(serde_json::from_slice(json)?),
            RecordKind::Event => Record::Event(serde_json::from_slice(json)?),
            RecordKind::Call => Record::Call(serde_json::from_slice(json)?),
        })
    }
}

/// A number field written as `null` when not finite: read back as NaN.
pub(crate) fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A payload written as one JSON message: its schema name and JSON Schema live next to it.
pub(crate) trait Payload: Serialize {
    /// The MCAP schema name (e.g. `hilgate.CanFrame`).
    const SCHEMA_NAME: &'static str;
    /// One line on what a message of this schema is.
    const TITLE: &'static str;
    /// The `properties` of the JSON Schema (each with `type` and `description` with units).
    fn properties() -> Value;
    /// Property names every message carries.
    fn required() -> &'static [&'static str];
}

/// The JSON Schema (draft 2020-12) document of a payload.
pub(crate) fn schema_of<P: Payload>() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": P::SCHEMA_NAME,
        "description": P::TITLE,
        "type": "object",
        "properties": P::properties(),
        "required": P::required(),
    })
}

/// A number property that may be `null` (non-finite values are written as `null`).
pub(crate) fn number(description: &str) -> Value {
    json!({ "type": ["number", "null"], "description": description })
}

/// An integer property with bounds.
pub(crate) fn integer(description: &str, minimum: i64, maximum: u64) -> Value {
    json!({ "type": "integer", "minimum": minimum, "maximum": maximum, "description": description })
}

/// A string property with a closed set of values.
pub(crate) fn one_of(description: &str, values: &[&str]) -> Value {
    json!({ "type": "string", "enum": values, "description": description })
}

/// A boolean property.
pub(crate) fn boolean(description: &str) -> Value {
    json!({ "type": "boolean", "description": description })
}

/// The time-stamp property every hilgate payload has.
pub(crate) fn t_us() -> Value {
    integer(
        "time stamp [us] in the run's time base (metadata `run`, key `time_base`); the MCAP \
         log_time and publish_time are this times 1000 [ns]",
        0,
        u64::MAX,
    )
}

#[cfg(test)]
pub(crate) mod test_util {
    use super::*;

    /// Every serialised key of `value` is a schema property, every required property is
    /// serialised (optional ones, like `/can/frames`' `sent`, may be absent), and every
    /// required key is a property.
    pub(crate) fn assert_matches_schema<P: Payload>(value: &P) {
        let json = serde_json::to_value(value).unwrap();
        let keys: std::collections::BTreeSet<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let props = P::properties();
        let schema_keys: std::collections::BTreeSet<&str> = props
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        assert!(
            keys.is_subset(&schema_keys),
            "{}: serialised keys {keys:?} vs schema properties {schema_keys:?}",
            P::SCHEMA_NAME
        );
        for r in P::required() {
            assert!(
                keys.contains(r),
                "{}: required `{r}` is not serialised",
                P::SCHEMA_NAME
            );
        }
        for r in P::required() {
            assert!(
                schema_keys.contains(r),
                "{}: required `{r}` is no property",
                P::SCHEMA_NAME
            );
        }
        for (k, p) in props.as_object().unwrap() {
            assert!(
                p.get("description").is_some(),
                "{}.{k} has no description",
                P::SCHEMA_NAME
            );
        }
    }
}
