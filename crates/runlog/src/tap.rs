//! A tap on the writer thread: every message it writes, handed on after it is written, and
//! messages derived from the records (the 3D scene) written on the tap's own topics.
//!
//! The writer calls the tap on its own thread, never on the real-time one: the cycle still
//! only pushes into the wait-free queue. A tap must not block the writer either (the writer
//! has to keep draining that queue): hand the bytes on through a bounded queue and drop
//! what does not fit, counting it (`src/live` does).

use crate::record::Record;

/// What the writer thread calls for each record and each message it writes.
///
/// Call order for one record: [`derive`](Self::derive) once, then
/// [`message`](Self::message) for each message the record wrote (an event is two: `/events`
/// and `/log`), then [`message`](Self::message) for each derived message.
pub trait Tap: Send {
    /// A message was written: `topic` indexes [`crate::TOPICS`], `log_time_ns` is its MCAP
    /// log time (ns), `json` its bytes.
    fn message(&mut self, topic: usize, log_time_ns: u64, json: &[u8]);

    /// Messages derived from `record`, to be written at the record's time: push
    /// `(topic, json)` pairs into `out` (a topic index of [`crate::TOPICS`]). Default: none.
    fn derive(&mut self, record: &Record, out: &mut Vec<(usize, Vec<u8>)>) {
        let _ = (record, out);
    }
}

impl std::fmt::Debug for dyn Tap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("dyn Tap")
    }
}
