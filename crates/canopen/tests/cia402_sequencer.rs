//! The master-side CiA 402 sequencer, alone (exact controlword sequences) and in a closed
//! loop with the virtual drive (enable from every starting state, shutdown, timeouts).

use canopen::cia402::{
    Controlword, Device, DeviceConfig, Goal, Mode, QuickStopOption, Sequencer, SequencerConfig,
    SequencerError, SequencerEvent, SequencerStatus, ShutdownKind, State, Statusword,
};
use canopen::{Duration, Instant};
use proptest::prelude::*;

const CSV: Mode = Mode::CyclicSynchronousVelocity;
const CST: Mode = Mode::CyclicSynchronousTorque;
const CYCLE: Duration = Duration::from_millis(2);

fn ms(v: u64) -> Instant {
    Instant::from_millis(v)
}

fn seq_events(s: &mut Sequencer) -> Vec<SequencerEvent> {
    std::iter::from_fn(|| s.poll_event()).collect()
}

/// One closed-loop cycle: the drive's statusword goes to the sequencer, its action to the
/// drive (mode first, then controlword, as an RPDO carrying both would).
fn cycle(s: &mut Sequencer, d: &mut Device, now: Instant) -> Controlword {
    d.handle_timeout(now);
    let action = s.update(now, d.statusword(), d.mode_display());
    if let Some(mode) = action.mode
        && mode != d.requested_mode()
    {
        d.request_mode(now, mode).unwrap();
    }
    d.write_controlword(now, action.controlword);
    action.controlword
}

/// Run cycles until the sequencer is no longer busy (or `limit` cycles); the controlwords.
fn run(s: &mut Sequencer, d: &mut Device, now: &mut Instant, limit: usize) -> Vec<u16> {
    let mut sent = Vec::new();
    for _ in 0..limit {
        sent.push(cycle(s, d, *now).raw());
        *now += CYCLE;
        if !matches!(
            s.status(),
            SequencerStatus::Enabling { .. } | SequencerStatus::ShuttingDown { .. }
        ) {
            break;
        }
    }
    sent
}

fn dedup(v: &[u16]) -> Vec<u16> {
    let mut out = v.to_vec();
    out.dedup();
    out
}

/// A drive brought to `state` by legal means.
fn drive_in(state: State, config: DeviceConfig) -> Device {
    let mut d = Device::new(config);
    let t = Instant::ZERO;
    if state != State::NotReadyToSwitchOn {
        d.power_on(t);
        d.handle_timeout(t + config.init_time);
    }
    let path: &[u16] = match state {
        State::NotReadyToSwitchOn | State::SwitchOnDisabled => &[],
        State::ReadyToSwitchOn => &[0x06],
        State::SwitchedOn => &[0x06, 0x07],
        State::OperationEnabled => &[0x06, 0x07, 0x0F],
        State::QuickStopActive => &[0x06, 0x07, 0x0F, 0x02],
        // Bit 7 is left high: the sequencer must send it low before the edge.
        State::FaultReactionActive | State::Fault => &[0x06, 0x07, 0x0F, 0x80],
    };
    for &v in path {
        d.write_controlword(t, Controlword(v));
    }
    if matches!(state, State::FaultReactionActive | State::Fault) {
        d.raise_fault(t, 0x2310);
    }
    if state == State::Fault {
        d.handle_timeout(t + config.fault_reaction_time);
    }
    while d.poll_event().is_some() {}
    assert_eq!(d.state(), state);
    d
}

#[test]
fn enable_from_every_starting_state() {
    let base = DeviceConfig {
        initial_mode: CST,
        ..DeviceConfig::default()
    };
    let cases: &[(State, DeviceConfig, &[u16])] = &[
        (
            State::NotReadyToSwitchOn,
            DeviceConfig {
                init_time: Duration::from_millis(5),
                ..base
            },
            &[0x00, 0x06, 0x07, 0x0F],
        ),
        (State::SwitchOnDisabled, base, &[0x06, 0x07, 0x0F]),
        (State::ReadyToSwitchOn, base, &[0x07, 0x0F]),
        // Switched on in CST: hold switch on until the display shows CSV, then enable.
        (State::SwitchedOn, base, &[0x07, 0x0F]),
        // Already enabled in CST: switch to CSV on the fly, keep enabled.
        (State::OperationEnabled, base, &[0x0F]),
        // Quick stop active (option 6, still ramping): disable voltage, then up again.
        (
            State::QuickStopActive,
            DeviceConfig {
                quick_stop_option: QuickStopOption::QuickStopRampStay,
                ..base
            },
            &[0x00, 0x06, 0x07, 0x0F],
        ),
        // Fault reaction: wait with bit 7 low, then the fault reset edge.
        (
            State::FaultReactionActive,
            base,
            &[0x00, 0x80, 0x06, 0x07, 0x0F],
        ),
        // Fault, with bit 7 still high from before: low first, then high, then low again.
        (State::Fault, base, &[0x00, 0x80, 0x06, 0x07, 0x0F]),
    ];
    for &(start, config, expected) in cases {
        let mut d = drive_in(start, config);
        let mut s = Sequencer::new(SequencerConfig::default());
        let mut now = Instant::ZERO;
        if start == State::NotReadyToSwitchOn {
            d.power_on(now);
        }
        s.enable(now, CSV);
        let sent = run(&mut s, &mut d, &mut now, 100);
        assert_eq!(
            s.status(),
            SequencerStatus::Enabled { mode: CSV },
            "from {start}"
        );
        assert_eq!(d.state(), State::OperationEnabled, "from {start}");
        assert_eq!(d.mode_display(), CSV, "from {start}");
        assert_eq!(dedup(&sent), expected, "from {start}: {sent:02X?}");
        let ev = seq_events(&mut s);
        assert_eq!(
            ev.last(),
            Some(&SequencerEvent::Enabled { mode: CSV }),
            "from {start}"
        );
        // Holding: keeps sending enable operation with the mode.
        let a = s.update(now, d.statusword(), d.mode_display());
        assert_eq!(
            (a.controlword, a.mode),
            (Controlword::ENABLE_OPERATION, Some(CSV))
        );
    }
}

#[test]
fn fault_reset_is_a_clean_rising_edge() {
    let mut s = Sequencer::new(SequencerConfig::default());
    let fault = Statusword(0x0218);
    s.enable(ms(0), CSV);
    let a: Vec<u16> = (0..3)
        .map(|i| s.update(ms(i), fault, CSV).controlword.raw())
        .collect();
    assert_eq!(a, [0x00, 0x80, 0x80]);
    // The drive leaves fault: the next command has bit 7 low again.
    assert_eq!(
        s.update(ms(3), Statusword(0x0250), CSV).controlword,
        Controlword::SHUTDOWN
    );
    // A drive that ignores the edge gets another pulse after fault_reset_retry.
    let mut s = Sequencer::new(SequencerConfig {
        fault_reset_retry: Duration::from_millis(10),
        ..Default::default()
    });
    s.enable(ms(0), CSV);
    let a: Vec<u16> = (0..16)
        .map(|i| s.update(ms(i * 2), fault, CSV).controlword.raw())
        .collect();
    assert_eq!(
        a,
        [
            0x00, 0x80, 0x80, 0x80, 0x80, 0x80, 0x00, 0x80, 0x80, 0x80, 0x80, 0x80, 0x00, 0x80,
            0x80, 0x80
        ]
    );
}

#[test]
fn a_stuck_drive_times_out_naming_its_state() {
    let config = SequencerConfig {
        attempt_timeout: Duration::from_millis(100),
        ..Default::default()
    };
    for (raw, state) in [
        (0x0000, State::NotReadyToSwitchOn),
        (0x0250, State::SwitchOnDisabled),
        (0x0231, State::ReadyToSwitchOn),
        (0x0218, State::Fault),
        (0x021F, State::FaultReactionActive),
        (0x0217, State::QuickStopActive),
    ] {
        let mut s = Sequencer::new(config);
        s.enable(ms(0), CSV);
        s.update(ms(0), Statusword(raw), CSV);
        assert_eq!(s.poll_timeout(), Some(ms(100)));
        s.update(ms(99), Statusword(raw), CSV);
        assert!(matches!(s.status(), SequencerStatus::Enabling { .. }));
        let a = s.update(ms(100), Statusword(raw), CSV);
        let expected = SequencerError::Stuck {
            state,
            goal: Goal::Enable { mode: CSV },
            waited: Duration::from_millis(100),
        };
        assert_eq!(s.status(), SequencerStatus::Failed(expected));
        assert_eq!(
            seq_events(&mut s).last(),
            Some(&SequencerEvent::Failed(expected))
        );
        assert_eq!(a.controlword, Controlword::QUICK_STOP);
        assert_eq!(
            expected.to_string(),
            format!("drive stuck in {state} for 100 ms while enabling operation in CSV (9)")
        );
    }
}

#[test]
fn the_attempt_clock_restarts_with_each_state_change() {
    let config = SequencerConfig {
        attempt_timeout: Duration::from_millis(100),
        ..Default::default()
    };
    let mut s = Sequencer::new(config);
    s.enable(ms(0), CSV);
    s.update(ms(0), Statusword(0x0250), CSV);
    s.update(ms(90), Statusword(0x0231), CSV);
    s.update(ms(180), Statusword(0x0231), CSV);
    assert!(matches!(s.status(), SequencerStatus::Enabling { .. }));
    assert_eq!(s.poll_timeout(), Some(ms(190)));
    // No statusword at all any more: handle_timeout fails the attempt.
    s.handle_timeout(ms(190));
    assert!(matches!(
        s.status(),
        SequencerStatus::Failed(SequencerError::Stuck {
            state: State::ReadyToSwitchOn,
            ..
        })
    ));
    assert_eq!(s.action().controlword, Controlword::QUICK_STOP);
}

#[test]
fn undecodable_and_missing_statuswords_time_out() {
    let config = SequencerConfig {
        attempt_timeout: Duration::from_millis(50),
        ..Default::default()
    };
    let mut s = Sequencer::new(config);
    s.enable(ms(0), CSV);
    s.handle_timeout(ms(50));
    assert!(matches!(
        s.status(),
        SequencerStatus::Failed(SequencerError::NoStatusword { .. })
    ));
    let mut s = Sequencer::new(config);
    s.enable(ms(0), CSV);
    s.update(ms(0), Statusword(0x0001), CSV);
    s.update(ms(50), Statusword(0x0001), CSV);
    assert!(matches!(
        s.status(),
        SequencerStatus::Failed(SequencerError::NoState {
            statusword: 0x0001,
            ..
        })
    ));
}

#[test]
fn mode_must_be_displayed_before_enabling() {
    let config = SequencerConfig {
        mode_timeout: Duration::from_millis(20),
        ..Default::default()
    };
    let mut s = Sequencer::new(config);
    s.enable(ms(0), CST);
    let switched_on = Statusword(0x0233);
    let a = s.update(ms(0), switched_on, CSV);
    assert_eq!(
        (a.controlword, a.mode),
        (Controlword::SWITCH_ON_CMD, Some(CST))
    );
    assert_eq!(s.poll_timeout(), Some(ms(20)));
    let a = s.update(ms(10), switched_on, CSV);
    assert_eq!(a.controlword, Controlword::SWITCH_ON_CMD);
    s.update(ms(20), switched_on, CSV);
    let expected = SequencerError::ModeTimeout {
        requested: CST,
        displayed: CSV,
        waited: Duration::from_millis(20),
    };
    assert_eq!(s.status(), SequencerStatus::Failed(expected));
    assert_eq!(
        expected.to_string(),
        "mode display shows CSV (9), not the requested CST (10), after 20 ms"
    );
    // In the loop: a drive that takes 10 ms to switch modes is enabled once it shows CST.
    let mut d = drive_in(
        State::SwitchedOn,
        DeviceConfig {
            mode_switch_time: Duration::from_millis(10),
            ..DeviceConfig::default()
        },
    );
    let mut s = Sequencer::new(SequencerConfig::default());
    let mut now = Instant::ZERO;
    s.enable(now, CST);
    let sent = run(&mut s, &mut d, &mut now, 100);
    assert_eq!(dedup(&sent), [0x07, 0x0F]);
    assert!(sent.iter().filter(|&&c| c == 0x07).count() >= 5);
    assert_eq!(s.status(), SequencerStatus::Enabled { mode: CST });
    // A drive that refuses the mode (PP is not supported) never gets enabled.
    let mut d = drive_in(State::SwitchedOn, DeviceConfig::default());
    assert!(d.request_mode(now, Mode::ProfilePosition).is_err());
}

#[test]
fn shutdown_sequences_reach_a_safe_state() {
    // Quick stop, option 6 (stay): 0x02 until the drive reports it stopped, then 0x00.
    let cfg = DeviceConfig {
        initial_mode: CSV,
        quick_stop_option: QuickStopOption::QuickStopRampStay,
        quick_stop_time: Duration::from_millis(20),
        ..DeviceConfig::default()
    };
    let mut d = drive_in(State::OperationEnabled, cfg);
    let mut s = Sequencer::new(SequencerConfig::default());
    let mut now = Instant::ZERO;
    s.shutdown(now, ShutdownKind::QuickStop);
    let sent = run(&mut s, &mut d, &mut now, 100);
    assert_eq!(dedup(&sent), [0x02, 0x00]);
    assert!(
        sent.iter().filter(|&&c| c == 0x02).count() >= 10,
        "waited for the ramp"
    );
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(
        s.status(),
        SequencerStatus::Safe {
            state: State::SwitchOnDisabled
        }
    );
    assert!(seq_events(&mut s).contains(&SequencerEvent::SafeState {
        state: State::SwitchOnDisabled
    }));

    // Quick stop, option 2: the drive goes to switch on disabled by itself.
    let cfg = DeviceConfig {
        quick_stop_time: Duration::from_millis(20),
        ..DeviceConfig::default()
    };
    let mut d = drive_in(State::OperationEnabled, cfg);
    let mut s = Sequencer::new(SequencerConfig::default());
    s.shutdown(now, ShutdownKind::QuickStop);
    let sent = run(&mut s, &mut d, &mut now, 100);
    assert_eq!(dedup(&sent), [0x02, 0x00]);
    assert_eq!(
        s.status(),
        SequencerStatus::Safe {
            state: State::SwitchOnDisabled
        }
    );

    // Controlled: disable operation, shutdown, disable voltage.
    let mut d = drive_in(State::OperationEnabled, DeviceConfig::default());
    let mut s = Sequencer::new(SequencerConfig::default());
    s.shutdown(now, ShutdownKind::DisableOperation);
    let sent = run(&mut s, &mut d, &mut now, 100);
    assert_eq!(dedup(&sent), [0x07, 0x06, 0x00]);
    assert_eq!(d.state(), State::SwitchOnDisabled);

    // Safe states need nothing; a drive in fault is safe.
    for start in [
        State::SwitchOnDisabled,
        State::Fault,
        State::NotReadyToSwitchOn,
    ] {
        let mut d = drive_in(start, DeviceConfig::default());
        let mut s = Sequencer::new(SequencerConfig::default());
        s.shutdown(now, ShutdownKind::QuickStop);
        let sent = run(&mut s, &mut d, &mut now, 10);
        assert_eq!(sent, [0x00]);
        assert_eq!(s.status(), SequencerStatus::Safe { state: start });
    }
}

#[test]
fn a_lost_drive_is_never_re_enabled_without_a_request() {
    let mut d = drive_in(State::SwitchOnDisabled, DeviceConfig::default());
    let mut s = Sequencer::new(SequencerConfig::default());
    let mut now = Instant::ZERO;
    s.enable(now, CSV);
    run(&mut s, &mut d, &mut now, 100);
    seq_events(&mut s);
    d.raise_fault(now, 0x8611);
    let cw = cycle(&mut s, &mut d, now);
    assert_eq!(cw, Controlword::QUICK_STOP);
    assert_eq!(s.status(), SequencerStatus::Idle);
    assert!(seq_events(&mut s).contains(&SequencerEvent::Lost {
        state: Some(State::FaultReactionActive)
    }));
    for _ in 0..100 {
        now += CYCLE;
        cycle(&mut s, &mut d, now);
    }
    assert_eq!(d.state(), State::Fault);
    // A new request resets the fault and enables again.
    s.enable(now, CSV);
    run(&mut s, &mut d, &mut now, 100);
    assert_eq!(d.state(), State::OperationEnabled);
}

proptest! {
    #[test]
    fn no_statusword_sequence_panics(
        goal in 0u8..3,
        steps in prop::collection::vec((any::<u16>(), any::<i8>(), 0u64..300_000, any::<bool>()), 0..128)
    ) {
        let mut s = Sequencer::new(SequencerConfig::default());
        let mut now = Instant::ZERO;
        match goal {
            0 => s.enable(now, CSV),
            1 => s.shutdown(now, ShutdownKind::QuickStop),
            _ => s.shutdown(now, ShutdownKind::DisableOperation),
        }
        for (sw, mode, dt, timeout_only) in steps {
            now += Duration::from_micros(dt);
            if timeout_only {
                s.handle_timeout(now);
            } else {
                let a = s.update(now, Statusword(sw), Mode::from_raw(mode));
                // Only the standard commands ever go out.
                prop_assert!([0x00, 0x02, 0x06, 0x07, 0x0F, 0x80].contains(&a.controlword.raw()));
            }
            while s.poll_event().is_some() {}
            if let Some(t) = s.poll_timeout() {
                prop_assert!(t > now);
            }
        }
    }

    #[test]
    fn the_loop_enables_from_any_state_with_any_quick_stop_option(
        start in 0usize..8,
        option in 0i16..=8,
        init_ms in 0u64..20,
    ) {
        let state = State::ALL[start];
        // Option 0 leaves quick stop active at once: that start state needs a ramp.
        let option = if state == State::QuickStopActive && option == 0 { 2 } else { option };
        let cfg = DeviceConfig {
            init_time: Duration::from_millis(init_ms),
            quick_stop_option: QuickStopOption::from_raw(option),
            ..DeviceConfig::default()
        };
        let mut d = drive_in(state, cfg);
        let mut s = Sequencer::new(SequencerConfig::default());
        let mut now = Instant::ZERO;
        d.power_on(now);
        s.enable(now, CSV);
        run(&mut s, &mut d, &mut now, 2_000);
        prop_assert_eq!(s.status(), SequencerStatus::Enabled { mode: CSV });
        prop_assert!(d.is_operation_enabled() && d.follows_command());
    }
}
