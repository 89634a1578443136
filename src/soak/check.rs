//! The checks after each soak run (docs/soak.md, "Checks"): the drives ended safe, the MCAP
//! accounts for the fault, the outcome is the one the fault must give.

use std::path::Path;

use canopen::cia402::State;
use runlog::{Record, RecordReader};
use serde::Serialize;

use super::exec::Executed;
use super::fault::{DrawnFault, Expected};

/// Event code of a run's end on `/events` (`run completed`, `fault: ...`; docs/mcap.md).
pub const FINISHED_CODE: u16 = 20;

/// A check that failed, with what it saw.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, thiserror::Error)]
#[serde(rename_all = "snake_case", tag = "check")]
pub enum CheckFailure {
    #[error("the fault was not injected: the run ended after {syncs} SYNCs, before SYNC {at_sync}")]
    NotInjected { syncs: u64, at_sync: u64 },
    #[error("chain {chain} left in operation enabled {when} (the simulator's drive state)")]
    DriveNotSafe { chain: u8, when: &'static str },
    #[error("run.mcap: {error}")]
    LogUnreadable { error: String },
    #[error("run.mcap was not finished (the summary has no log_records)")]
    LogNotFinished,
    #[error("run.mcap /events has no event with code {code}{detail}")]
    EventMissing { code: u16, detail: String },
    #[error("outcome {outcome}{fault}, expected {expected}")]
    WrongOutcome {
        outcome: String,
        fault: String,
        expected: String,
    },
    #[error("the summary does not count it: {what}")]
    NotCounted { what: String },
    #[error("the gateway never reacted to the fault")]
    NoReaction,
}

fn starts_with_any(text: &str, prefixes: &[String]) -> bool {
    prefixes.iter().any(|p| text.starts_with(p.as_str()))
}

/// Every check of a run; empty: it passed.
pub fn check(fault: &DrawnFault, run: &Executed, folder: &Path) -> Vec<CheckFailure> {
    let mut out = Vec::new();
    let s = &run.summary;
    if !run.injected {
        out.push(CheckFailure::NotInjected {
            syncs: run.syncs,
            at_sync: fault.at_sync,
        });
    }
    let fault_text = s.fault.clone().unwrap_or_default();
    // Drives the fault made unreachable (a lost bus, a silent node) are left to their
    // heartbeat consumers (CiA 301, 0x6007): they are judged after the consumer time only.
    for (i, (end, settled)) in run
        .drives_at_end
        .iter()
        .zip(&run.drives_settled)
        .enumerate()
    {
        let chain = i as u8 + 1;
        let left = fault.left_to_consumers & (1 << i) != 0;
        if *end == Some(State::OperationEnabled) && !left {
            out.push(CheckFailure::DriveNotSafe {
                chain,
                when: "when the gateway was done",
            });
        } else if *settled == Some(State::OperationEnabled) {
            out.push(CheckFailure::DriveNotSafe {
                chain,
                when: "after the heartbeat consumer time",
            });
        }
    }
    let faulted_as =
        |prefixes: &[String]| s.outcome == "faulted" && starts_with_any(&fault_text, prefixes);
    let (outcome_ok, expected) = match &fault.expected {
        Expected::Faulted { fault_prefixes } => (
            faulted_as(fault_prefixes),
            format!("faulted ({})", fault_prefixes.join(" | ")),
        ),
        Expected::Survived {
            or_fault_prefixes, ..
        } => (
            s.outcome == "completed" || faulted_as(or_fault_prefixes),
            if or_fault_prefixes.is_empty() {
                "completed".to_string()
            } else {
                format!("completed or faulted ({})", or_fault_prefixes.join(" | "))
            },
        ),
    };
    if !outcome_ok {
        out.push(CheckFailure::WrongOutcome {
            outcome: s.outcome.clone(),
            fault: s
                .fault
                .as_ref()
                .map(|f| format!(" ({f})"))
                .unwrap_or_default(),
            expected,
        });
    }
    if s.outcome == "faulted" && run.reacted_at.is_none() {
        out.push(CheckFailure::NoReaction);
    }
    if s.log_records.is_none() {
        out.push(CheckFailure::LogNotFinished);
    }
    let records = match read_log(&folder.join("run.mcap")) {
        Ok(r) => r,
        Err(error) => {
            out.push(CheckFailure::LogUnreadable { error });
            return out;
        }
    };
    let has_event = |code: u16, ok: &dyn Fn(&str) -> bool| {
        records
            .iter()
            .any(|r| matches!(r, Record::Event(e) if e.code == code && ok(e.text.as_str())))
    };
    if s.outcome == "faulted" {
        // The event's text may be cut at its capacity: it must begin the summary's fault.
        let logged = |t: &str| {
            t.strip_prefix("fault: ")
                .is_some_and(|f| !f.is_empty() && fault_text.starts_with(f))
        };
        if !has_event(FINISHED_CODE, &logged) {
            out.push(CheckFailure::EventMissing {
                code: FINISHED_CODE,
                detail: format!(" reading `fault: {fault_text}`"),
            });
        }
    } else if s.outcome == "completed" && !has_event(FINISHED_CODE, &|t| t == "run completed") {
        out.push(CheckFailure::EventMissing {
            code: FINISHED_CODE,
            detail: " reading `run completed`".into(),
        });
    }
    if let Expected::Survived { event_code, .. } = &fault.expected
        && s.outcome == "completed"
    {
        if *event_code != 0 && !has_event(*event_code, &|_| true) {
            out.push(CheckFailure::EventMissing {
                code: *event_code,
                detail: format!(" for {}", fault.kind),
            });
        }
        counted(fault, s, &records, &mut out);
    }
    out
}

/// A fault the run survives must show in the summary's counters (and, for lost TPDOs, in the
/// log's cycle records).
fn counted(
    fault: &DrawnFault,
    s: &crate::run::Summary,
    records: &[Record],
    out: &mut Vec<CheckFailure>,
) {
    use super::fault::SoakFaultKind as K;
    let missing = match fault.kind {
        K::VisionOccluded => (s.vision_rejected == 0).then(|| "vision_rejected is 0".to_string()),
        K::ErrorPassive => s
            .bus
            .is_none_or(|b| b.bus_events < 2)
            .then(|| format!("bus events {:?}, expected 2", s.bus.map(|b| b.bus_events))),
        K::TxQueueFull => s
            .bus
            .is_none_or(|b| b.tx_not_sent == 0)
            .then(|| "no frame not sent".to_string()),
        K::FrameLoss => (s.missed_tpdos == 0).then(|| "missed_tpdos is 0".to_string()),
        K::TpdoLoss => {
            let logged = records
                .iter()
                .filter(|r| matches!(r, Record::Cycle(c) if c.missed_tpdos != 0))
                .count();
            (s.missed_tpdos == 0 || logged == 0).then(|| {
                format!(
                    "missed_tpdos {} in the summary, {logged} cycle record(s) with a missed TPDO",
                    s.missed_tpdos
                )
            })
        }
        _ => None,
    };
    if let Some(what) = missing {
        out.push(CheckFailure::NotCounted { what });
    }
}

fn read_log(path: &Path) -> Result<Vec<Record>, String> {
    let reader = RecordReader::open(path).map_err(|e| e.to_string())?;
    reader
        .map(|r| r.map(|s| s.record).map_err(|e| e.to_string()))
        .collect()
}
