//! Faults on demand: drive fault (EMCY, fault state, fault reset), drive reboot (boot-up,
//! PDO configuration lost), frame loss, late TPDOs, bus-off, heartbeat stop.

mod sim_support;

use canopen::cia402::State;
use canopen::nmt::{Command, NmtState};
use canopen::{CanId, Duration, Frame};
use hilgate_config::Config;
use sim_support::*;

const FAULT_TABLE: &str = "[[simulation.fault]]";

/// The default configuration with `faults` appended as TOML.
fn with_faults(faults: &str) -> Config {
    let text = format!("{}\n{faults}\n", hilgate_config::DEFAULT_TOML);
    hilgate_config::from_toml_str(&text, "test").expect("test configuration")
}

fn emcy(f: &Frame) -> (u16, u8) {
    (u16::from_le_bytes([f.data()[0], f.data()[1]]), f.data()[2])
}

#[test]
fn drive_fault_at_t_raises_emcy_and_fault_state_and_reset_recovers() {
    let config = with_faults(&format!(
        "{FAULT_TABLE}\nkind = \"drive_fault\"\nat_s = 0.1\nnode = 2\ncode = 0x2310\n"
    ));
    let mut m = commissioned(&config);
    let rpdos = rpdos_for(&config, 0x0F, 0, 0);
    let mark = m.mark();
    let mut fault_sync = None;
    for _ in 0..60 {
        let frames = m.cycle(&rpdos);
        if fault_sync.is_none() && frames.iter().any(|f| f.id() == CanId::std(0x082)) {
            fault_sync = Some(m.sim.sim_time_us());
        }
    }
    assert_eq!(
        fault_sync,
        Some(100_000),
        "at simulated t = 0.1 s (SYNC 50)"
    );
    let e: Vec<_> = m
        .frames_with_id(mark, 0x082)
        .iter()
        .map(|(_, f)| emcy(f))
        .collect();
    assert_eq!(
        e,
        vec![(0x2310, 0x03)],
        "current + generic error register bits"
    );
    assert_eq!(m.state(2), State::Fault);
    let frames = m.cycle(&rpdos);
    let (sw, _) = tpdo1(frames.iter().find(|f| f.id() == CanId::std(0x182)).unwrap());
    assert_eq!(sw & 0x4F, 0x08, "TPDO statusword shows fault: 0x{sw:04X}");
    assert_eq!(m.read_u16(2, 0x603F, 0), 0x2310);
    assert_eq!(m.sdo_read(2, 0x1003, 1).unwrap(), 0x2310u32.to_le_bytes());
    for n in [1u8, 3, 4] {
        assert_eq!(m.state(n), State::OperationEnabled, "drive {n} unaffected");
    }

    // Fault reset: bit 7 low, then the rising edge; EMCY 0x0000 with a clear register.
    let mark = m.mark();
    m.cycle(&[csv_rpdo(2, 0x00, 0)]);
    m.cycle(&[csv_rpdo(2, 0x80, 0)]);
    assert_eq!(m.state(2), State::SwitchOnDisabled);
    let e: Vec<_> = m
        .frames_with_id(mark, 0x082)
        .iter()
        .map(|(_, f)| emcy(f))
        .collect();
    assert_eq!(e, vec![(0x0000, 0x00)]);
    for cw in [0x06, 0x07, 0x0F] {
        m.cycle(&[csv_rpdo(2, cw, 0)]);
    }
    assert_eq!(
        m.state(2),
        State::OperationEnabled,
        "re-enabled after the reset"
    );
}

#[test]
fn fault_on_the_protocol_clock_needs_no_sync() {
    let config = with_faults(&format!(
        "{FAULT_TABLE}\nkind = \"drive_fault\"\nat_s = 0.5\nclock = \"protocol\"\nnode = 3\n"
    ));
    let mut m = Master::new(&config);
    let start = m.now;
    m.boot();
    let mark = m.mark();
    m.advance(Duration::from_millis(400));
    let e = m.frames_with_id(mark, 0x083);
    assert_eq!(e.len(), 1);
    assert_eq!(e[0].0 - start, Duration::from_millis(500));
    assert_eq!(emcy(&e[0].1).0, 0x5000, "the default code");
    assert_eq!(m.state(3), State::Fault);
}

#[test]
fn drive_reboot_sends_boot_up_and_loses_the_pdo_configuration() {
    let config = with_faults(&format!(
        "{FAULT_TABLE}\nkind = \"drive_reboot\"\nat_s = 0.05\nnode = 1\n"
    ));
    let mut m = commissioned(&config);
    // A configuration of the master's own: TPDO1 every 2nd SYNC.
    m.nmt(Command::EnterPreOperational, 1);
    m.sdo_write(1, 0x1800, 1, &0x8000_0181u32.to_le_bytes())
        .unwrap();
    m.sdo_write(1, 0x1800, 2, &[2]).unwrap();
    m.sdo_write(1, 0x1800, 1, &0x0000_0181u32.to_le_bytes())
        .unwrap();
    m.sdo_write(1, 0x1017, 0, &10u16.to_le_bytes()).unwrap();
    m.nmt(Command::Start, 1);
    let mark = m.mark();
    let rpdos = rpdos_for(&config, 0x0F, 0, 0);
    while m.sim.sim_time_us() < 50_000 {
        m.cycle(&rpdos);
    }
    let rebooted_at = m.now;
    assert_eq!(m.state(1), State::NotReadyToSwitchOn);
    assert_eq!(m.sim.drive(1).unwrap().nmt_state(), NmtState::Initialising);
    m.advance(Duration::from_millis(250));
    let hb = m.frames_with_id(mark, 0x701);
    let boot = hb
        .iter()
        .find(|(_, f)| f.data() == [0x00])
        .expect("boot-up after the reboot");
    assert_eq!(boot.0 - rebooted_at, Duration::from_millis(200));
    assert!(
        hb.iter()
            .all(|(t, f)| f.data() != [0x05] || *t < rebooted_at),
        "no operational heartbeat after the reboot"
    );
    assert_eq!(
        m.sdo_read(1, 0x1800, 2).unwrap(),
        vec![1],
        "transmission type back to the EDS default"
    );
    assert_eq!(m.read_u16(1, 0x1017, 0), 0, "heartbeat time back to 0");
    assert_eq!(m.state(1), State::SwitchOnDisabled);
    assert_eq!(
        m.sim.drive(1).unwrap().nmt_state(),
        NmtState::PreOperational
    );
    // Pre-operational: no TPDO at a SYNC.
    let frames = m.sync();
    assert!(frames.iter().all(|f| f.id() != CanId::std(0x181)));
}

#[test]
fn frame_loss_drops_a_seeded_fraction() {
    let run = |seed: &str| {
        let mut config = with_faults(&format!(
            "{FAULT_TABLE}\nkind = \"frame_loss\"\nat_s = 0.02\nnode = 3\nfraction = 0.5\n"
        ));
        config.simulation.seed = seed.parse().unwrap();
        let mut m = commissioned(&config);
        let rpdos = rpdos_for(&config, 0x0F, 0, 0);
        let mut got = 0;
        let mut others = 0;
        for _ in 0..200 {
            let frames = m.cycle(&rpdos);
            got += frames
                .iter()
                .filter(|f| f.id() == CanId::std(0x183))
                .count();
            others += frames
                .iter()
                .filter(|f| f.id() == CanId::std(0x182))
                .count();
        }
        assert_eq!(others, 200, "node 2 is not hit");
        (got, m.sim.fault_stats().frames_dropped)
    };
    let (got, dropped) = run("1");
    assert!(
        (60..=140).contains(&got),
        "about half of 200 TPDO1s arrive: {got}"
    );
    assert!(dropped > 0);
    assert_eq!(run("1"), (got, dropped), "seeded: the same losses again");
    assert_ne!(run("2").1, dropped, "another seed, other losses");
}

#[test]
fn late_tpdos_are_dropped_or_delayed() {
    let config = with_faults(&format!(
        "{FAULT_TABLE}\nkind = \"late_tpdo\"\nat_s = 0.02\nnode = 1\nevery = 2\n\n\
         {FAULT_TABLE}\nkind = \"late_tpdo\"\nat_s = 0.02\nnode = 2\ndelay_us = 700\n"
    ));
    let mut m = commissioned(&config);
    while m.sim.sim_time_us() < 20_000 {
        m.cycle(&rpdos_for(&config, 0x0F, 0, 0));
    }
    // The fault started at the SYNC of 20 ms (node 1 dropped, node 2 held back).
    m.advance(CYCLE);
    let mut pattern = Vec::new();
    for _ in 0..6 {
        let frames = m.sync();
        pattern.push(frames.iter().any(|f| f.id() == CanId::std(0x181)));
        assert!(
            frames.iter().all(|f| f.id() != CanId::std(0x182)),
            "node 2's TPDOs are held back"
        );
        let sync_at = m.now;
        let mark = m.mark();
        m.advance(Duration::from_micros(699));
        assert!(m.frames_with_id(mark, 0x182).is_empty());
        m.advance(Duration::from_micros(1));
        let late = m.frames_with_id(mark, 0x182);
        assert_eq!(late.len(), 1);
        assert_eq!(late[0].0 - sync_at, Duration::from_micros(700));
        for f in rpdos_for(&config, 0x0F, 0, 0) {
            m.send(f);
        }
        m.advance(Duration::from_micros(1300));
    }
    assert_eq!(pattern, [true, false, true, false, true, false]);
    assert!(m.sim.fault_stats().tpdos_dropped >= 3);
}

#[test]
fn bus_off_silences_the_simulator_then_emcy_0x8140() {
    let config = with_faults(&format!(
        "{FAULT_TABLE}\nkind = \"bus_off\"\nat_s = 0.02\nduration_s = 0.1\n"
    ));
    let mut m = commissioned(&config);
    let rpdos = rpdos_for(&config, 0x0F, 0, 0);
    while m.sim.sim_time_us() < 20_000 {
        m.cycle(&rpdos);
    }
    let frozen = m.sim.sim_time_us();
    let mark = m.mark();
    for _ in 0..45 {
        let frames = m.cycle(&rpdos);
        assert!(frames.is_empty(), "bus-off: nothing sent: {frames:?}");
    }
    assert_eq!(
        m.sim.sim_time_us(),
        frozen,
        "no SYNC got through: simulated time stood still"
    );
    assert!(m.log.len() == mark);
    for _ in 0..10 {
        m.cycle(&rpdos);
    }
    for n in [1u16, 2, 3, 4, 10] {
        let e: Vec<_> = m
            .frames_with_id(mark, 0x080 + n)
            .iter()
            .map(|(_, f)| emcy(f).0)
            .collect();
        assert_eq!(e.first(), Some(&0x8140), "node {n}: {e:?}");
    }
    assert!(m.sim.sim_time_us() > frozen);
    assert!(m.sim.fault_stats().bus_off_lost > 0);
}

#[test]
fn heartbeat_stop_for_a_while() {
    let config = with_faults(&format!(
        "{FAULT_TABLE}\nkind = \"heartbeat_stop\"\nat_s = 0.5\nclock = \"protocol\"\nnode = 4\nduration_s = 0.2\n"
    ));
    let mut m = Master::new(&config);
    let start = m.now;
    m.boot();
    m.sdo_write(4, 0x1017, 0, &20u16.to_le_bytes()).unwrap();
    m.advance(Duration::from_millis(1000));
    let beats: Vec<Duration> = m
        .frames_with_id(0, 0x704)
        .iter()
        .filter(|(_, f)| f.data() == [0x7F])
        .map(|(t, _)| *t - start)
        .collect();
    let gap = beats
        .windows(2)
        .map(|w| Duration::from_micros(w[1].as_micros() - w[0].as_micros()))
        .max()
        .unwrap();
    assert!(
        gap >= Duration::from_millis(200) && gap <= Duration::from_millis(220),
        "one gap of the stop's length: {gap}"
    );
    assert!(
        beats
            .iter()
            .all(|t| *t <= Duration::from_millis(500) || *t >= Duration::from_millis(700))
    );
    assert!(
        *beats.last().unwrap() > Duration::from_millis(900),
        "heartbeats resumed"
    );
}
