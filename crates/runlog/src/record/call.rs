//! `/gateway/calls`: the gateway's inputs other than frames (`hilgate.GatewayCall`).
//!
//! Together with the received frames on `/can/frames`, these are every call a shell made on
//! the sans-IO gateway, with the exact `now` it passed: `hilgate replay` makes the same calls
//! in the same order and checks that the gateway sends the same frames.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::{Payload, integer, one_of, t_us};

/// A call on the gateway other than a received frame: the harnesses trace it
/// ([`crate::TraceItem::Call`]), the log carries it on `/gateway/calls` (`"timeout"`,
/// `"stop"`), replay makes it again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Call {
    /// `Gateway::handle_timeout(now)`.
    Timeout,
    /// `Gateway::request_stop(now)` (SIGINT/SIGTERM).
    Stop,
}

/// One call on the gateway, in the order the shell made it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CallRecord {
    /// The `now` passed to the call (us, run time base).
    pub t_us: u64,
    /// Which call.
    pub call: Call,
    /// `/can/frames` records (both directions) logged before this call: where the call falls
    /// among the frames, whatever order a reader gives the two topics.
    pub frames_before: u64,
}

impl Payload for CallRecord {
    const SCHEMA_NAME: &'static str = "hilgate.GatewayCall";
    const TITLE: &'static str =
        "A call on the gateway other than a received frame: handle_timeout or request_stop";

    fn properties() -> Value {
        json!({
            "t_us": t_us(),
            "call": one_of(
                "timeout: handle_timeout(now); stop: request_stop(now)",
                &["timeout", "stop"],
            ),
            "frames_before": integer(
                "/can/frames records (both directions) logged before this call",
                0,
                u64::MAX,
            ),
        })
    }

    fn required() -> &'static [&'static str] {
        &["t_us", "call", "frames_before"]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_and_matches_its_schema() {
        let r = CallRecord {
            t_us: 4000,
            call: Call::Timeout,
            frames_before: 17,
        };
        assert_eq!(
            serde_json::to_string(&r).unwrap(),
            r#"{"t_us":4000,"call":"timeout","frames_before":17}"#
        );
        crate::record::test_util::assert_matches_schema(&r);
    }

    #[test]
    fn reads_back_what_it_wrote() {
        for call in [Call::Timeout, Call::Stop] {
            let r = CallRecord {
                t_us: 123_456,
                call,
                frames_before: 9,
            };
            let json = serde_json::to_vec(&r).unwrap();
            assert_eq!(serde_json::from_slice::<CallRecord>(&json).unwrap(), r);
        }
    }

    #[test]
    fn an_unknown_call_does_not_read() {
        let e =
            serde_json::from_str::<CallRecord>(r#"{"t_us":1,"call":"reset","frames_before":0}"#)
                .unwrap_err();
        assert!(e.to_string().contains("unknown variant `reset`"), "{e}");
    }
}
