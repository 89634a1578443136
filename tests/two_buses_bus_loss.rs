//! One of two buses lost mid-motion: the gateway quick-stops the drives on the bus that still
//! works, over that bus, at once, and leaves only the drives of the lost bus to their
//! heartbeat consumers, sending them nothing more; the fault names the lost bus. Lockstep over
//! two in-memory buses (drives 1, 2 on bus 0; drives 3, 4 and the vision node on bus 1), a
//! bus-off of bus 1 injected at a SYNC of the motion. `tests/vcan/two_buses_link_down.sh`
//! does the same over vcan0 and vcan1 with the link of vcan1 taken down.

mod support;

use std::cell::Cell;
use std::rc::Rc;

use canbus::{BusEvent, BusState, ErrorFrame};
use canopen::cia402::State;
use canopen::{CanId, Duration, Frame, Instant};
use hil_sim::sim::Simulator;
use hilgate::gateway::{BusLoss, GatewayEvent, GatewayFault, Outcome, Phase};
use hilgate::harness::lockstep::{self, BusRig, Call, Direction, Observer};
use hilgate_config::DEFAULT_TOML;

/// What the gateway sent, and the bus calls it got.
#[derive(Default)]
struct Log {
    /// Sent frames: when, on which bus (`None`: every bus), the frame.
    tx: Vec<(Instant, Option<u8>, Frame)>,
    /// The bus events handed to the gateway: interface, member bus, and how many frames
    /// the gateway had sent before it.
    calls: Vec<(Instant, String, Option<u8>, usize)>,
    /// The gateway is in the motion phase.
    running: Rc<Cell<bool>>,
}

impl Observer for Log {
    fn frame_on(&mut self, at: Instant, dir: Direction, bus: Option<u8>, f: &Frame) {
        if dir == Direction::Tx {
            self.tx.push((at, bus, *f));
        }
    }
    fn call(&mut self, at: Instant, call: Call) {
        if let Call::Bus(b) = call {
            let sent = self.tx.len();
            self.calls
                .push((at, b.iface.as_str().to_string(), b.bus, sent));
        }
    }
    fn event(&mut self, ev: &GatewayEvent, _truth: Option<[f64; 3]>) {
        if let GatewayEvent::PhaseChanged { phase, .. } = ev {
            self.running.set(*phase == Phase::Run);
        }
    }
}

/// The controlword of an RPDO of the default mapping (bytes 0-1).
fn controlword(f: &Frame) -> u16 {
    u16::from_le_bytes([f.data()[0], f.data()[1]])
}

#[test]
fn a_bus_off_of_one_of_two_buses_quick_stops_the_drives_on_the_other_and_leaves_only_its_own() {
    let text = support::two_buses(DEFAULT_TOML, "b");
    let mut config = hilgate_config::from_toml_str(&text, "two-buses.toml").expect("valid");
    config.controller.vision_calibration_s = 0.0;
    let mut plan = testkit::lockstep::in_process_plan(config, "circle", 0.0);
    plan.duration_s = Some(1.0);
    let routes = hil_sim::sim::bus_routes(&plan.config).expect("routes");
    let mut gw = hilgate::run::gateway(&plan).expect("gateway");
    let mut sim = Simulator::new(&plan.config, Instant::ZERO).expect("simulator");

    let mut rig = BusRig::new(&routes).expect("two buses");
    let hub = rig.hub.clone();
    let mut log = Log::default();
    let running = log.running.clone();
    // Bus 1 goes bus-off at the 100th SYNC of the motion.
    let mut syncs_in_motion = 0;
    let mut lost_at = None;
    let end = lockstep::step(
        &mut gw,
        &mut sim,
        rig.wiring(),
        Instant::ZERO + Duration::from_secs(600),
        &mut log,
        None,
        |now, f, _| {
            if f.id() == CanId::std(0x080) && running.get() && lost_at.is_none() {
                syncs_in_motion += 1;
                if syncs_in_motion == 100 {
                    let off = ErrorFrame::for_state(BusState::BusOff);
                    hub.inject_event_on(1, BusEvent::from_error_frame(now, off));
                    lost_at = Some(now);
                }
            }
        },
    )
    .expect("the run ends");
    let lost_at = lost_at.expect("the motion ran 100 cycles");

    // The fault names the lost bus, the drives reached and those left.
    let Some(Outcome::Faulted(fault)) = gw.outcome().cloned() else {
        panic!("{:?}", gw.outcome());
    };
    let GatewayFault::BusLost {
        iface,
        loss,
        reached,
        left,
    } = &fault
    else {
        panic!("{fault}");
    };
    assert_eq!(
        (iface.as_str(), *loss),
        ("memory1", BusLoss::BusOff),
        "{fault}"
    );
    assert!(reached.contains(1) && reached.contains(2), "{fault}");
    assert!(!reached.contains(3) && !reached.contains(4), "{fault}");
    assert!(left.contains(3) && left.contains(4), "{fault}");
    assert!(!left.contains(1) && !left.contains(2), "{fault}");
    assert_eq!(
        fault.to_string(),
        "CAN memory1 bus-off: quick stop sent to chains 1, 2; chains 3, 4 left to their \
         heartbeat consumers"
    );
    // The event reached the gateway as of bus 1, and the log says so.
    assert_eq!(log.calls.len(), 1, "{:?}", log.calls);
    let (at, ref iface, bus, sent) = log.calls[0];
    assert_eq!((at, iface.as_str(), bus), (lost_at, "memory1", Some(1)));
    let after = &log.tx[sent..];

    // Right away (at the same instant, behind the cycle's RPDOs computed before the event:
    // a drive takes the last one at the next SYNC): the quick stop (controlword 0x0002) to
    // drives 1 and 2, on bus 0, and no "enable operation" (0x000F) after it.
    for node in [1u16, 2] {
        let to_node =
            |(_, _, f): &&(Instant, Option<u8>, Frame)| f.id() == CanId::std(0x200 + node);
        let qs = after
            .iter()
            .filter(to_node)
            .position(|(_, _, f)| controlword(f) == 0x0002)
            .unwrap_or_else(|| panic!("no quick stop to node {node} after the bus-off"));
        let rpdos: Vec<_> = after.iter().filter(to_node).collect();
        assert_eq!(
            (rpdos[qs].0, rpdos[qs].1),
            (lost_at, Some(0)),
            "node {node}"
        );
        assert!(
            rpdos[qs..].iter().all(|(_, _, f)| controlword(f) != 0x000F),
            "node {node} enabled again after its quick stop"
        );
    }
    // From the event on: nothing to drives 3 and 4 (their bus is lost), and nothing routed
    // onto bus 1 at all.
    assert!(
        after.iter().all(|(_, bus, _)| *bus != Some(1)),
        "a frame went onto the lost bus: {:?}",
        after.iter().find(|(_, bus, _)| *bus == Some(1))
    );
    // Before it, drives 3 and 4 had their RPDOs every cycle on bus 1.
    assert!(
        log.tx
            .iter()
            .any(|(at, bus, f)| *at < lost_at && *bus == Some(1) && f.id() == CanId::std(0x203))
    );

    // The drives on bus 0 stopped; those on bus 1, sent nothing, were still enabled when the
    // gateway was done: theirs is the heartbeat consumer's reaction (on a real bus-off the
    // master's heartbeat stops reaching them at once).
    for chain in [1u8, 2] {
        assert_ne!(
            sim.drive_state(chain),
            Some(State::OperationEnabled),
            "drive {chain}"
        );
    }
    for chain in [3u8, 4] {
        assert_eq!(
            sim.drive_state(chain),
            Some(State::OperationEnabled),
            "drive {chain}"
        );
    }
    // The gateway ended once it had the drives of bus 0 safe (their quick stop and disable),
    // not at the 1 s safe-state timeout (`safety.safe_state_timeout_ms`).
    assert!(
        end - lost_at < Duration::from_millis(1000),
        "ended {:?} after the bus-off",
        end - lost_at
    );
}
