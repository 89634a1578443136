//! The topic contract (docs/mcap.md): topic names, schema names, and which record goes where.

use serde_json::Value;

use crate::record::{
    CallRecord, ChainRecord, CycleTiming, EventRecord, FoxgloveLog, FrameRecord, Payload,
    PoseRecord, PoseSource, Record, schema_of,
};
use crate::scene_schema;

/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";

/// One topic of the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSpec {
    /// The MCAP channel topic.
    pub topic: &'static str,
    /// The MCAP schema name.
    pub schema_name: &'static str,
    /// What it carries.
    pub description: &'static str,
}

const fn spec<P: Payload>(topic: &'static str, description: &'static str) -> TopicSpec {
    TopicSpec {
        topic,
        schema_name: P::SCHEMA_NAME,
        description,
    }
}

/// Every topic a run log has, in channel-id order (channel id = index + 1). All channels are
/// declared at the start of the file, even those that get no message (e.g. `/pose/actual` on
/// real hardware). The last two, the 3D scene, are messages a [`crate::Tap`] derives from
/// the records (the gateway's run writes them; logs written before them have neither).
pub const TOPICS: [TopicSpec; 14] = [
    spec::<FrameRecord>("/can/frames", "every CAN frame, both directions"),
    spec::<PoseRecord>("/pose/desired", "the reference pose"),
    spec::<PoseRecord>(
        "/pose/actual",
        "the emulator's true pose (simulated runs only)",
    ),
    spec::<PoseRecord>("/pose/measured", "the vision node's measured pose"),
    spec::<ChainRecord>("/chain/1", "chain 1 controller state, each cycle"),
    spec::<ChainRecord>("/chain/2", "chain 2 controller state, each cycle"),
    spec::<ChainRecord>("/chain/3", "chain 3 controller state, each cycle"),
    spec::<ChainRecord>(
        "/chain/4",
        "chain 4 (redundant, force-controlled) state, each cycle",
    ),
    spec::<CycleTiming>("/cycle", "timing of each control cycle"),
    spec::<EventRecord>("/events", "events: level, code, text"),
    spec::<FoxgloveLog<'static>>(
        "/log",
        "the events again as foxglove.Log, for the Log panel",
    ),
    spec::<CallRecord>(
        "/gateway/calls",
        "the gateway's inputs other than frames (timeout, stop), for exact replay",
    ),
    TopicSpec {
        topic: "/tf",
        schema_name: scene_schema::FRAME_TRANSFORMS,
        description: "the 3D scene's moving frames (sliders, links, platform), decimated",
    },
    TopicSpec {
        topic: "/scene",
        schema_name: scene_schema::SCENE_UPDATE,
        description: "the 3D scene's entities (mechanism geometry, internal force arrow)",
    },
];

/// Index into [`TOPICS`].
pub(crate) const CAN_FRAMES: usize = 0;
pub(crate) const POSE_DESIRED: usize = 1;
pub(crate) const CHAIN_1: usize = 4;
pub(crate) const CYCLE: usize = 8;
pub(crate) const EVENTS: usize = 9;
pub(crate) const LOG: usize = 10;
pub(crate) const GATEWAY_CALLS: usize = 11;
/// Index of `/tf` in [`TOPICS`] (the scene's transforms).
pub const TF: usize = 12;
/// Index of `/scene` in [`TOPICS`] (the scene's entities).
pub const SCENE: usize = 13;

/// The index of `topic` in [`TOPICS`].
pub fn topic_index(topic: &str) -> Option<usize> {
    TOPICS.iter().position(|t| t.topic == topic)
}

/// The topic index a record goes to; `None` for a chain number outside 1..=4.
pub(crate) fn topic_of(record: &Record) -> Option<usize> {
    Some(match record {
        Record::Frame(_) => CAN_FRAMES,
        Record::Pose(p) => {
            POSE_DESIRED
                + match p.which {
                    PoseSource::Desired => 0,
                    PoseSource::Actual => 1,
                    PoseSource::Measured => 2,
                }
        }
        Record::Chain(c) if ChainRecord::CHAINS.contains(&c.chain) => {
            CHAIN_1 + usize::from(c.chain - 1)
        }
        Record::Chain(_) => return None,
        Record::Cycle(_) => CYCLE,
        Record::Event(_) => EVENTS,
        Record::Call(_) => GATEWAY_CALLS,
    })
}

/// The JSON Schema document of a schema name of the contract.
pub fn schema(schema_name: &str) -> Option<Value> {
    Some(match schema_name {
        FrameRecord::SCHEMA_NAME => schema_of::<FrameRecord>(),
        PoseRecord::SCHEMA_NAME => schema_of::<PoseRecord>(),
        ChainRecord::SCHEMA_NAME => schema_of::<ChainRecord>(),
        CycleTiming::SCHEMA_NAME => schema_of::<CycleTiming>(),
        EventRecord::SCHEMA_NAME => schema_of::<EventRecord>(),
        FoxgloveLog::SCHEMA_NAME => schema_of::<FoxgloveLog<'static>>(),
        CallRecord::SCHEMA_NAME => schema_of::<CallRecord>(),
        scene_schema::FRAME_TRANSFORMS => scene_schema::frame_transforms(),
        scene_schema::SCENE_UPDATE => scene_schema::scene_update(),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_a_schema_and_indexes_match() {
        for t in &TOPICS {
            assert!(schema(t.schema_name).is_some(), "{}", t.topic);
        }
        assert_eq!(TOPICS[CAN_FRAMES].topic, "/can/frames");
        assert_eq!(TOPICS[POSE_DESIRED + 2].topic, "/pose/measured");
        assert_eq!(TOPICS[CHAIN_1 + 3].topic, "/chain/4");
        assert_eq!(TOPICS[CYCLE].topic, "/cycle");
        assert_eq!(TOPICS[EVENTS].topic, "/events");
        assert_eq!(TOPICS[LOG].topic, "/log");
        assert_eq!(TOPICS[GATEWAY_CALLS].topic, "/gateway/calls");
        assert_eq!(TOPICS[TF].topic, "/tf");
        assert_eq!(TOPICS[SCENE].topic, "/scene");
        assert_eq!(topic_index("/scene"), Some(SCENE));
    }
}
