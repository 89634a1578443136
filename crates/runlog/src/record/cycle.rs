//! `/cycle`: the timing of one control cycle (`hilgate.Cycle`).

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::{Payload, integer, t_us};

/// The `/cycle` message: the timing of one control cycle, as the shell measured it.
///
/// Not the gateway's own per-cycle record (`gateway::CycleRecord`, the inputs and outputs of
/// the control law); the run sink derives this from it and from what the real-time loop
/// measured (docs/realtime.md, "What each mode measures"). A figure the run's mode does not
/// measure is `None` (JSON `null`): every timing figure in lockstep, where no thread keeps
/// time. Logs written before a field existed read it as `None` (0 for `missed_tpdos`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CycleTiming {
    /// Time of the cycle's SYNC (us, run time base).
    pub t_us: u64,
    /// Cycle number, from 0.
    pub cycle: u64,
    /// Wake-up for the cycle's SYNC: the actual wake minus the deadline (ns), as the loop
    /// read `CLOCK_MONOTONIC` right after its absolute sleep returned.
    #[serde(default)]
    pub wake_latency_ns: Option<i64>,
    /// The same for the wake-up at the cycle's compute deadline (3/4 of the period, paced).
    #[serde(default)]
    pub compute_wake_latency_ns: Option<i64>,
    /// Compute: the wake-up at the compute deadline to the last frame of that pass (the
    /// RPDOs) handed to the socket (ns): read the TPDOs, observe, control, distribute, send.
    #[serde(default)]
    pub compute_ns: Option<u64>,
    /// SYNC to the last RPDO (ns): the send call of the SYNC to the send call of the last
    /// RPDO (what `sync_to_tx_source` in the run's summary says: send-call times, or kernel
    /// TX stamps where the socket gives them).
    #[serde(default)]
    pub sync_to_tx_ns: Option<u64>,
    /// A deadline overrun: the cycle's last RPDO went out after the next SYNC was due, or SYNC
    /// periods were skipped before this cycle's SYNC. Not a missed TPDO (`missed_tpdos`).
    #[serde(default)]
    pub overrun: Option<bool>,
    /// Drives whose TPDOs were missing when the law ran (bit per chain, bit 0 = chain 1).
    #[serde(default)]
    pub missed_tpdos: u8,
    /// Records the real-time queue has dropped since the start (it was full), cumulative.
    /// [`crate::LogProducer::push`] fills this in: whatever the caller put here is replaced.
    pub queue_dropped: u64,
}

/// A nullable integer property with bounds.
fn nullable_integer(description: &str, minimum: i64, maximum: u64) -> Value {
    let mut v = integer(description, minimum, maximum);
    v["type"] = json!(["integer", "null"]);
    v
}

impl Payload for CycleTiming {
    const SCHEMA_NAME: &'static str = "hilgate.Cycle";
    const TITLE: &'static str = "Timing of one control cycle";

    fn properties() -> Value {
        json!({
            "t_us": t_us(),
            "cycle": integer("cycle number, from 0", 0, u64::MAX),
            "wake_latency_ns": nullable_integer(
                "SYNC wake-up: actual minus deadline [ns]; null when not measured (lockstep)",
                i64::MIN,
                i64::MAX as u64,
            ),
            "compute_wake_latency_ns": nullable_integer(
                "compute wake-up: actual minus deadline [ns]; null when not measured",
                i64::MIN,
                i64::MAX as u64,
            ),
            "compute_ns": nullable_integer(
                "compute wake-up to the last RPDO handed to the socket [ns]; null when not measured",
                0,
                u64::MAX,
            ),
            "sync_to_tx_ns": nullable_integer(
                "SYNC to the last RPDO [ns] (send calls, or kernel TX stamps: see the summary); null when not measured",
                0,
                u64::MAX,
            ),
            "overrun": {
                "type": ["boolean", "null"],
                "description": "deadline overrun: the last RPDO after the next SYNC was due, or SYNC periods skipped; null when not measured",
            },
            "missed_tpdos": integer("drives whose TPDOs were missing, bit per chain", 0, 15),
            "queue_dropped": integer(
                "records dropped by the full real-time log queue since the start, cumulative",
                0,
                u64::MAX,
            ),
        })
    }

    fn required() -> &'static [&'static str] {
        &["t_us", "cycle", "queue_dropped"]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_and_matches_its_schema() {
        let r = CycleTiming {
            t_us: 2000,
            cycle: 1,
            wake_latency_ns: Some(-1500),
            compute_wake_latency_ns: None,
            compute_ns: Some(40_000),
            sync_to_tx_ns: Some(90_000),
            overrun: Some(false),
            missed_tpdos: 0b0100,
            queue_dropped: 0,
        };
        assert_eq!(serde_json::to_value(r).unwrap()["wake_latency_ns"], -1500);
        crate::record::test_util::assert_matches_schema(&r);
        let json = serde_json::to_vec(&r).unwrap();
        assert_eq!(serde_json::from_slice::<CycleTiming>(&json).unwrap(), r);
        assert_eq!(
            serde_json::to_value(r).unwrap()["compute_wake_latency_ns"],
            Value::Null
        );
    }

    #[test]
    fn reads_the_records_of_older_logs() {
        let old = r#"{"t_us":2000,"cycle":1,"wake_latency_ns":0,"compute_ns":1500000,
            "sync_to_tx_ns":1500000,"overrun":false,"queue_dropped":0}"#;
        let r: CycleTiming = serde_json::from_str(old).unwrap();
        assert_eq!(r.wake_latency_ns, Some(0));
        assert_eq!(r.compute_wake_latency_ns, None);
        assert_eq!(r.missed_tpdos, 0);
    }
}
