//! The writer's tap: it sees every message written, and what it derives is written on its
//! topics at the record's time.

mod common;

use std::sync::{Arc, Mutex};

use common::*;
use runlog::{LogConfig, Record, RunLogger, Tap};

#[derive(Default)]
struct Seen {
    /// (topic index, log time ns, bytes) of every message handed on.
    messages: Vec<(usize, u64, Vec<u8>)>,
}

struct CountingTap(Arc<Mutex<Seen>>);

impl Tap for CountingTap {
    fn message(&mut self, topic: usize, log_time_ns: u64, json: &[u8]) {
        let mut seen = self.0.lock().unwrap();
        seen.messages.push((topic, log_time_ns, json.to_vec()));
    }

    fn derive(&mut self, record: &Record, out: &mut Vec<(usize, Vec<u8>)>) {
        if let Record::Pose(p) = record {
            let doc = serde_json::json!({ "deletions": [], "entities": [], "t_us": p.t_us });
            out.push((runlog::SCENE, serde_json::to_vec(&doc).unwrap()));
        }
    }
}

#[test]
fn the_tap_sees_every_written_message_and_its_derived_ones_are_in_the_file() {
    let dir = tempdir();
    let path = dir.path().join("tap.mcap");
    let seen = Arc::new(Mutex::new(Seen::default()));
    let tap = Box::new(CountingTap(Arc::clone(&seen)));
    let (mut p, logger) =
        RunLogger::create_tapped(&path, &metadata(), &LogConfig::default(), Some(tap)).unwrap();
    let mut poses = 0;
    for k in 0..50 {
        for r in cycle_records(k) {
            poses += u64::from(matches!(r, Record::Pose(_)));
            assert!(push_wait(&mut p, r));
        }
    }
    let stats = logger.finish().unwrap();
    let msgs = read_messages(&path);
    let seen = seen.lock().unwrap();
    assert_eq!(seen.messages.len() as u64, stats.messages);
    assert_eq!(msgs.len(), seen.messages.len());
    for (m, (topic, t, json)) in msgs.iter().zip(&seen.messages) {
        assert_eq!(m.topic, runlog::TOPICS[*topic].topic);
        assert_eq!(m.log_time, *t);
        assert_eq!(
            m.json,
            serde_json::from_slice::<serde_json::Value>(json).unwrap()
        );
    }
    let scene: Vec<_> = msgs.iter().filter(|m| m.topic == "/scene").collect();
    assert!(poses > 0);
    assert_eq!(scene.len() as u64, poses);
    for m in scene {
        assert_eq!(m.schema_name, "foxglove.SceneUpdate");
        assert_eq!(m.log_time, m.json["t_us"].as_u64().unwrap() * 1000);
    }
}
