//! Bus states, link faults and a full TX queue through the real-time loop
//! (`harness::realtime`, paced, the in-process simulator on its own thread over the in-memory
//! bus, faults injected by `canbus::FaultBus` between the gateway and the bus): each run ends
//! with the drives safe and a finished MCAP that `hilgate replay` finds identical; the frames
//! the bus refused are logged as not sent.

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use canbus::{BusState, ErrorFrame, FaultBus, FaultConfig, FaultSpec, MemoryBus, MonotonicClock};
use canopen::cia402::State;
use canopen::{Duration, Instant};
use hilgate::gateway::{BusLoss, ChainSet, GatewayEvent, GatewayFault, Outcome, Pacing, Phase};
use hilgate::harness::realtime::{self, RtCounters, TraceItem, TraceProducer};
use hilgate::run::{RunPlan, Summary, execute_faulted};
use runlog::{Call, Direction, Record, RecordReader};

/// The shipped configuration, tolerant of this shared machine's scheduling (the faults
/// injected, not a late thread, must end these runs). The faults come in the run phase's
/// first seconds, while the drives hold still for the vision calibration.
fn config() -> hilgate_config::Config {
    let mut c = testkit::lockstep::config();
    c.safety.max_missed_tpdo_cycles = 50;
    c.safety.max_following_error_mm = 50.0;
    c.safety.max_slider_speed_mm_s = 2000.0;
    c
}

/// One paced run at a time: on a 2-core machine parallel runs would fault on their timing.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn plan(name: &str, duration_s: f64) -> RunPlan {
    let mut plan = testkit::lockstep::in_process_plan(config(), "circle", 0.0);
    plan.pacing = Pacing::RealTime;
    plan.duration_s = Some(duration_s);
    plan.mcap = true;
    plan.folder =
        std::env::temp_dir().join(format!("hilgate-busfaults-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&plan.folder);
    plan
}

fn at_s(s: f64) -> Instant {
    Instant::ZERO + Duration::from_micros((s * 1e6) as u64)
}

/// Runs `plan` with `faults`, checks the MCAP is finished and replays identical; returns the
/// summary and the log's records.
fn run(plan: &RunPlan, faults: FaultConfig) -> (Summary, Vec<Record>) {
    let summary = execute_faulted(plan, Arc::new(AtomicBool::new(false)), faults).expect("run");
    let mcap = plan.folder.join("run.mcap");
    let records: Vec<Record> = RecordReader::open(&mcap)
        .expect("the MCAP reads")
        .map(|r| r.expect("a record").record)
        .collect();
    assert!(summary.log_records.is_some(), "the log was finished");
    let out = Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .arg("replay")
        .arg(&mcap)
        .output()
        .expect("hilgate replay runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("identical bit for bit"),
        "replay of {}: {}\n{}",
        mcap.display(),
        text,
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&plan.folder);
    (summary, records)
}

fn events(records: &[Record]) -> Vec<String> {
    records
        .iter()
        .filter_map(|r| match r {
            Record::Event(e) => Some(e.text.as_str().to_string()),
            _ => None,
        })
        .collect()
}

fn not_sent(records: &[Record]) -> Vec<runlog::FrameRecord> {
    records
        .iter()
        .filter_map(|r| match r {
            Record::Frame(f) if f.not_sent.is_some() => Some(*f),
            _ => None,
        })
        .collect()
}

fn bus_calls(records: &[Record]) -> usize {
    records
        .iter()
        .filter(|r| matches!(r, Record::Call(c) if matches!(c.call, Call::Bus(_))))
        .count()
}

#[test]
fn bus_off_mid_motion_ends_the_run_naming_the_interface_and_leaves_the_drives_to_their_heartbeat_consumers()
 {
    let _one = serial();
    let plan = plan("busoff", 8.0);
    let faults = FaultConfig::new(1).with_bus_off(at_s(3.0), Duration::from_secs(2));
    let (summary, records) = run(&plan, faults);
    assert_eq!(summary.outcome, "faulted");
    let fault = summary.fault.as_deref().unwrap_or("");
    assert!(
        fault
            == "CAN memory bus-off: quick stop sent to no drive; chains 1, 2, 3, 4 left to their \
                heartbeat consumers",
        "{fault}"
    );
    let ev = events(&records);
    assert!(ev.iter().any(|e| e == "phase Run"), "{ev:?}");
    assert!(
        ev.iter()
            .any(|e| e.starts_with("fault: CAN memory bus-off")),
        "{ev:?}"
    );
    assert!(bus_calls(&records) >= 1);
    // What the gateway sent into the bus-off (the NMT pre-operational at the end): not sent,
    // and no errno (a simulated bus-off gives none).
    let refused = not_sent(&records);
    assert!(!refused.is_empty());
    assert!(
        refused
            .iter()
            .all(|f| f.dir == Direction::Tx && f.not_sent.unwrap().errno.is_none())
    );
    assert_eq!(
        summary.bus.expect("a bus section").tx_not_sent,
        refused.len() as u64
    );
}

#[test]
fn error_passive_is_a_warning_and_the_run_completes() {
    let _one = serial();
    let plan = plan("passive", 1.0);
    let passive = ErrorFrame::new(
        canbus::event::CAN_ERR_CRTL | canbus::event::CAN_ERR_CNT,
        [0, 0x30, 0, 0, 0, 0, 128, 3],
    );
    let faults = FaultConfig::new(2)
        .with_error_frame(at_s(0.8), passive)
        .with_error_frame(at_s(1.0), ErrorFrame::for_state(BusState::ErrorActive));
    let (summary, records) = run(&plan, faults);
    assert_eq!(summary.outcome, "completed", "{:?}", summary.fault);
    let ev = events(&records);
    assert!(
        ev.iter().any(|e| e
            == "CAN memory: controller error-passive (TX errors 128, RX errors 3); the run goes on"),
        "{ev:?}"
    );
    assert!(
        ev.iter().any(|e| e.contains("controller error-active")),
        "{ev:?}"
    );
    assert_eq!(bus_calls(&records), 2);
    assert!(not_sent(&records).is_empty());
    assert_eq!(summary.bus.expect("a bus section").bus_events, 2);
}

#[test]
fn a_link_down_mid_run_becomes_the_fault_not_a_transport_error() {
    let _one = serial();
    let plan = plan("linkdown", 8.0);
    let faults = FaultConfig::new(3).with_link_down(at_s(3.0), Duration::from_millis(300));
    let (summary, records) = run(&plan, faults);
    assert_eq!(summary.outcome, "faulted");
    let fault = summary.fault.as_deref().unwrap_or("");
    assert!(
        fault.starts_with("CAN memory link down: quick stop sent to no drive;"),
        "{fault}"
    );
    let refused = not_sent(&records);
    assert!(
        refused
            .iter()
            .all(|f| f.not_sent.unwrap().errno == Some(nix::libc::ENETDOWN)),
        "{refused:?}"
    );
}

#[test]
fn enobufs_frames_are_logged_not_sent_with_the_errno_and_the_run_goes_on() {
    let _one = serial();
    let plan = plan("enobufs", 1.0);
    // One RPDO in fifty refused as by a full TX queue (the start-up's frames go through: this
    // is about the cycle).
    let rpdos = canbus::Filter::masked(canopen::CanId::std(0x200), 0x7F0);
    let faults =
        FaultConfig::new(4).with_tx_queue_full(FaultSpec::with_probability(0.02).only(vec![rpdos]));
    let (summary, records) = run(&plan, faults);
    let refused = not_sent(&records);
    assert!(refused.len() > 5, "{}", refused.len());
    assert!(
        refused
            .iter()
            .all(|f| f.not_sent.unwrap().errno == Some(nix::libc::ENOBUFS))
    );
    assert_eq!(
        summary.bus.expect("a bus section").tx_not_sent,
        refused.len() as u64
    );
    let ev = events(&records);
    assert!(ev.iter().any(|e| e.contains("not sent (ENOBUFS")), "{ev:?}");
    // The drives end safe: the run completed (ramped, disabled) or a fault quick-stopped them.
    assert!(
        matches!(summary.outcome.as_str(), "completed" | "faulted"),
        "{}",
        summary.outcome
    );
}

/// The simulator's drives after a bus-off: the gateway reached none, their heartbeat
/// consumers quick-stopped them.
#[test]
fn after_a_bus_off_the_simulated_drives_stop_on_their_heartbeat_consumers() {
    let _one = serial();
    let config = config();
    let plan = plan("sim", 5.0);
    let mut gw = hilgate::run::gateway(&plan).expect("gateway");
    let clock = MonotonicClock::new();
    let hub = MemoryBus::realtime(clock);
    let sim = testkit::lockstep::PacedSim::start(&config, hub.endpoint());
    let mut bus = FaultBus::new(
        hub.endpoint(),
        FaultConfig::new(5).with_bus_off(at_s(3.0), Duration::from_secs(3)),
    );
    let (mut tx, mut rx) = rtrb::RingBuffer::new(1 << 15);
    let (mut trace, mut trace_rx) = TraceProducer::new(1 << 17);
    let counters = RtCounters::default();
    let stop = AtomicBool::new(false);
    realtime::run_traced(
        &mut gw, &mut bus, clock, &stop, &mut tx, &counters, &mut trace,
    )
    .expect("the loop ends with the gateway, not an error");
    assert_eq!(gw.phase(), Phase::Done);
    assert_eq!(
        gw.outcome(),
        Some(&Outcome::Faulted(GatewayFault::BusLost {
            iface: canbus::IfaceName::MEMORY,
            loss: BusLoss::BusOff,
            reached: ChainSet(0),
            left: ChainSet(0b1111),
        }))
    );
    let mut saw_run = false;
    while let Ok(ev) = rx.pop() {
        saw_run |= matches!(
            ev.event,
            GatewayEvent::PhaseChanged {
                phase: Phase::Run,
                ..
            }
        );
    }
    assert!(saw_run, "the bus went off in the motion");
    let mut bus_calls = 0;
    while let Ok(item) = trace_rx.pop() {
        bus_calls += usize::from(matches!(
            item,
            TraceItem::Call {
                call: Call::Bus(_),
                ..
            }
        ));
    }
    assert!(bus_calls >= 1);
    // Heartbeat consumer timeout (300 ms) and the quick stop's own time.
    std::thread::sleep(std::time::Duration::from_millis(900));
    let sim = sim.stop();
    for chain in 1..=4 {
        let s = sim.drive_state(chain);
        assert!(
            s.is_some() && s != Some(State::OperationEnabled),
            "chain {chain}: {s:?}"
        );
    }
}
