//! The virtual drive's CiA 402 state machine against the standard's state graph: every legal
//! transition, the refusal of the illegal ones, quick stop options, fault reaction and reset,
//! modes and statusword bits.

use canopen::AbortCode;
use canopen::cia402::{
    Controlword, Device, DeviceConfig, DeviceEvent, Mode, ModeError, QuickStopOption, Refusal,
    State, Statusword,
};
use canopen::{Duration, Instant};
use proptest::prelude::*;

fn ms(v: u64) -> Instant {
    Instant::from_millis(v)
}

fn events(d: &mut Device) -> Vec<DeviceEvent> {
    std::iter::from_fn(|| d.poll_event()).collect()
}

fn transitions(d: &mut Device) -> Vec<u8> {
    events(d)
        .into_iter()
        .filter_map(|e| match e {
            DeviceEvent::Transition { number, .. } => Some(number),
            _ => None,
        })
        .collect()
}

fn cw(d: &mut Device, value: u16) {
    d.write_controlword(ms(0), Controlword(value));
}

/// A drive (quick stop ramp 100 ms, option 2, fault reaction 10 ms) brought to `state` by
/// legal means, outputs drained.
fn device_in(state: State, config: DeviceConfig) -> Device {
    let mut d = Device::new(config);
    if state != State::NotReadyToSwitchOn {
        d.power_on(ms(0));
    }
    let path: &[u16] = match state {
        State::NotReadyToSwitchOn | State::SwitchOnDisabled => &[],
        State::ReadyToSwitchOn => &[0x06],
        State::SwitchedOn => &[0x06, 0x07],
        State::OperationEnabled => &[0x06, 0x07, 0x0F],
        State::QuickStopActive => &[0x06, 0x07, 0x0F, 0x02],
        State::FaultReactionActive | State::Fault => &[0x06, 0x07, 0x0F],
    };
    for &v in path {
        cw(&mut d, v);
    }
    if matches!(state, State::FaultReactionActive | State::Fault) {
        d.raise_fault(ms(0), 0x2310);
    }
    if state == State::Fault {
        d.handle_timeout(ms(10));
    }
    events(&mut d);
    assert_eq!(d.state(), state);
    assert_eq!(d.statusword().state(), Some(state));
    d
}

fn config() -> DeviceConfig {
    DeviceConfig::default()
}

#[test]
fn power_on_reaches_switch_on_disabled() {
    let mut d = Device::new(DeviceConfig {
        init_time: Duration::from_millis(50),
        ..config()
    });
    assert_eq!(d.state(), State::NotReadyToSwitchOn);
    assert_eq!(d.statusword(), Statusword(0x0200)); // only remote
    d.power_on(ms(0));
    assert_eq!(d.poll_timeout(), Some(ms(50)));
    d.handle_timeout(ms(49));
    assert_eq!(d.state(), State::NotReadyToSwitchOn);
    d.handle_timeout(ms(50));
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(
        events(&mut d),
        [DeviceEvent::Transition {
            from: State::NotReadyToSwitchOn,
            to: State::SwitchOnDisabled,
            number: 1
        }]
    );
    assert_eq!(d.statusword(), Statusword(0x0250));
}

#[test]
fn every_legal_transition() {
    use State::*;
    // (start, controlword, end, transition numbers)
    let table: &[(State, u16, State, &[u8])] = &[
        (SwitchOnDisabled, 0x06, ReadyToSwitchOn, &[2]),
        (ReadyToSwitchOn, 0x07, SwitchedOn, &[3]),
        (ReadyToSwitchOn, 0x0F, OperationEnabled, &[3, 4]),
        (SwitchedOn, 0x0F, OperationEnabled, &[4]),
        (OperationEnabled, 0x07, SwitchedOn, &[5]),
        (SwitchedOn, 0x06, ReadyToSwitchOn, &[6]),
        (ReadyToSwitchOn, 0x00, SwitchOnDisabled, &[7]),
        (ReadyToSwitchOn, 0x02, SwitchOnDisabled, &[7]),
        (OperationEnabled, 0x06, ReadyToSwitchOn, &[8]),
        (OperationEnabled, 0x00, SwitchOnDisabled, &[9]),
        (SwitchedOn, 0x00, SwitchOnDisabled, &[10]),
        (SwitchedOn, 0x02, SwitchOnDisabled, &[10]),
        (OperationEnabled, 0x02, QuickStopActive, &[11]),
        (QuickStopActive, 0x00, SwitchOnDisabled, &[12]),
        (Fault, 0x80, SwitchOnDisabled, &[15]),
        // Bits the state machine ignores (halt, mode-specific, manufacturer) do not matter.
        (SwitchOnDisabled, 0xFF76, ReadyToSwitchOn, &[2]),
    ];
    for &(start, value, end, numbers) in table {
        let mut d = device_in(start, config());
        cw(&mut d, value);
        assert_eq!(d.state(), end, "{start} + {value:#06X}");
        assert_eq!(transitions(&mut d), numbers, "{start} + {value:#06X}");
    }
}

#[test]
fn automatic_transitions_12_13_14_and_16() {
    // 12: quick stop complete with option 2.
    let mut d = device_in(State::QuickStopActive, config());
    assert!(d.is_quick_stopping());
    assert_eq!(d.poll_timeout(), Some(ms(100)));
    d.handle_timeout(ms(100));
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(
        events(&mut d),
        [
            DeviceEvent::QuickStopComplete,
            DeviceEvent::Transition {
                from: State::QuickStopActive,
                to: State::SwitchOnDisabled,
                number: 12
            }
        ]
    );
    // 13 and 14 from every state.
    for start in State::ALL {
        if matches!(start, State::FaultReactionActive | State::Fault) {
            continue;
        }
        let mut d = device_in(start, config());
        d.raise_fault(ms(0), 0x4310);
        assert_eq!(d.state(), State::FaultReactionActive);
        assert!(d.is_in_fault());
        assert_eq!(d.error_code(), 0x4310);
        d.handle_timeout(ms(10));
        assert_eq!(d.state(), State::Fault);
        let ev = events(&mut d);
        assert_eq!(ev[0], DeviceEvent::FaultRaised { error_code: 0x4310 });
        assert_eq!(
            ev[1..],
            [
                DeviceEvent::Transition {
                    from: start,
                    to: State::FaultReactionActive,
                    number: 13
                },
                DeviceEvent::Transition {
                    from: State::FaultReactionActive,
                    to: State::Fault,
                    number: 14
                },
            ]
        );
        assert_eq!(d.statusword().state(), Some(State::Fault));
    }
    // 16: option 6 stays in quick stop active; enable operation after the stop resumes.
    let cfg = DeviceConfig {
        quick_stop_option: QuickStopOption::QuickStopRampStay,
        ..config()
    };
    let mut d = device_in(State::QuickStopActive, cfg);
    cw(&mut d, 0x0F);
    assert_eq!(
        events(&mut d),
        [DeviceEvent::Refused {
            state: State::QuickStopActive,
            controlword: Controlword(0x0F),
            reason: Refusal::QuickStopRunning
        }]
    );
    d.motion_stopped(ms(30));
    assert_eq!(d.state(), State::QuickStopActive);
    assert!(!d.is_quick_stopping());
    assert!(d.statusword().target_reached());
    assert_eq!(d.statusword().raw() & 0x6F, 0x07);
    cw(&mut d, 0x02);
    cw(&mut d, 0x0F);
    assert_eq!(d.state(), State::OperationEnabled);
    assert_eq!(transitions(&mut d), [16]);
}

#[test]
fn quick_stop_option_0_disables_the_drive_at_once() {
    let cfg = DeviceConfig {
        quick_stop_option: QuickStopOption::DisableDrive,
        ..config()
    };
    let mut d = device_in(State::OperationEnabled, cfg);
    cw(&mut d, 0x02);
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(transitions(&mut d), [11, 12]);
}

#[test]
fn illegal_commands_are_refused_and_the_drive_stays() {
    use State::*;
    let dv = 0x00;
    let qs = 0x02;
    let sd = 0x06;
    let so = 0x07;
    let eo = 0x0F;
    let table: &[(State, u16, Refusal)] = &[
        (NotReadyToSwitchOn, sd, Refusal::NotReady),
        (NotReadyToSwitchOn, eo, Refusal::NotReady),
        (SwitchOnDisabled, so, Refusal::IllegalTransition),
        (SwitchOnDisabled, eo, Refusal::IllegalTransition),
        (QuickStopActive, sd, Refusal::IllegalTransition),
        (QuickStopActive, so, Refusal::IllegalTransition),
        (QuickStopActive, eo, Refusal::IllegalTransition),
        (FaultReactionActive, dv, Refusal::FaultReactionActive),
        (FaultReactionActive, 0x80, Refusal::FaultReactionActive),
        (Fault, dv, Refusal::NoFaultResetEdge),
        (Fault, qs, Refusal::NoFaultResetEdge),
        (Fault, sd, Refusal::NoFaultResetEdge),
        (Fault, eo, Refusal::NoFaultResetEdge),
    ];
    for &(start, value, reason) in table {
        let mut d = device_in(start, config());
        cw(&mut d, value);
        assert_eq!(d.state(), start, "{start} + {value:#04X}");
        assert_eq!(
            events(&mut d),
            [DeviceEvent::Refused {
                state: start,
                controlword: Controlword(value),
                reason
            }],
            "{start} + {value:#04X}"
        );
        // Repeating the same controlword every cycle reports it once.
        cw(&mut d, value);
        assert!(events(&mut d).is_empty());
    }
}

#[test]
fn commands_for_the_current_state_change_nothing() {
    use State::*;
    let table: &[(State, &[u16])] = &[
        (SwitchOnDisabled, &[0x00, 0x02, 0x80]),
        (ReadyToSwitchOn, &[0x06, 0x80]),
        (SwitchedOn, &[0x07, 0x80]),
        (OperationEnabled, &[0x0F, 0x010F, 0x80]),
        (QuickStopActive, &[0x02]),
    ];
    for &(start, values) in table {
        for &value in values {
            let mut d = device_in(start, config());
            cw(&mut d, value);
            assert_eq!(d.state(), start, "{start} + {value:#06X}");
            assert!(events(&mut d).is_empty(), "{start} + {value:#06X}");
        }
    }
}

#[test]
fn fault_reset_needs_a_rising_edge() {
    let mut d = device_in(State::Fault, config());
    // The last controlword before the fault was 0x0F (bit 7 low): 0x80 is a rising edge.
    cw(&mut d, 0x80);
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(d.error_code(), 0);
    // Again into fault while bit 7 is still high: holding it high does nothing.
    d.raise_fault(ms(0), 0x8611);
    d.handle_timeout(ms(10));
    events(&mut d);
    cw(&mut d, 0x80);
    assert_eq!(d.state(), State::Fault);
    assert_eq!(
        events(&mut d),
        [DeviceEvent::Refused {
            state: State::Fault,
            controlword: Controlword(0x80),
            reason: Refusal::NoFaultResetEdge
        }]
    );
    cw(&mut d, 0x00);
    cw(&mut d, 0x80);
    assert_eq!(d.state(), State::SwitchOnDisabled);
}

#[test]
fn switch_on_needs_mains_and_remote_control_is_required() {
    let mut d = device_in(State::ReadyToSwitchOn, config());
    d.set_mains(false);
    assert!(!d.statusword().voltage_enabled());
    cw(&mut d, 0x07);
    assert_eq!(d.state(), State::ReadyToSwitchOn);
    assert!(matches!(
        events(&mut d)[..],
        [DeviceEvent::Refused {
            reason: Refusal::NoMainsVoltage,
            ..
        }]
    ));
    d.set_mains(true);
    d.set_remote(false);
    assert!(!d.statusword().remote());
    cw(&mut d, 0x0F);
    assert_eq!(d.state(), State::ReadyToSwitchOn);
    assert!(matches!(
        events(&mut d)[..],
        [DeviceEvent::Refused {
            reason: Refusal::LocalControl,
            ..
        }]
    ));
}

#[test]
fn modes_are_checked_against_0x6502() {
    let cfg = DeviceConfig {
        mode_switch_time: Duration::from_millis(4),
        ..config()
    };
    let mut d = device_in(State::SwitchedOn, cfg);
    assert_eq!(d.mode_display(), Mode::Unknown(0));
    for mode in [
        Mode::ProfilePosition,
        Mode::Homing,
        Mode::InterpolatedPosition,
        Mode::Unknown(-3),
    ] {
        let err = d.request_mode(ms(0), mode).unwrap_err();
        assert_eq!(err, ModeError::Unsupported { mode });
        assert_eq!(err.abort_code(), AbortCode::ValueRange);
        assert_eq!(err.abort_code().code(), 0x0609_0030);
    }
    assert_eq!(d.requested_mode(), Mode::Unknown(0));
    d.request_mode(ms(0), Mode::CyclicSynchronousTorque)
        .unwrap();
    assert_eq!(d.mode_display(), Mode::Unknown(0));
    d.handle_timeout(ms(4));
    assert_eq!(d.mode_display(), Mode::CyclicSynchronousTorque);
    assert_eq!(
        events(&mut d),
        [DeviceEvent::ModeChanged {
            from: Mode::Unknown(0),
            to: Mode::CyclicSynchronousTorque
        }]
    );
    for mode in [
        Mode::CyclicSynchronousPosition,
        Mode::CyclicSynchronousVelocity,
        Mode::ProfileVelocity,
        Mode::ProfileTorque,
    ] {
        assert!(d.request_mode(ms(10), mode).is_ok());
    }
    assert_eq!(
        d.set_quick_stop_option(9).unwrap_err().abort_code(),
        AbortCode::ValueRange
    );
    d.set_quick_stop_option(5).unwrap();
    assert_eq!(d.quick_stop_option(), QuickStopOption::SlowDownRampStay);
}

#[test]
fn statusword_bits() {
    let cfg = DeviceConfig {
        initial_mode: Mode::CyclicSynchronousVelocity,
        ..config()
    };
    let mut d = device_in(State::OperationEnabled, cfg);
    assert_eq!(d.statusword(), Statusword(0x1237));
    assert!(d.follows_command());
    cw(&mut d, 0x010F);
    assert!(d.is_halted());
    assert_eq!(d.statusword(), Statusword(0x0237));
    cw(&mut d, 0x0F);
    d.set_warning(true);
    d.set_internal_limit(true);
    d.set_target_reached(true);
    d.set_following_error(true);
    assert_eq!(d.statusword(), Statusword(0x3EB7));
    // Profile velocity is no cyclic mode: no bit 12.
    let cfg = DeviceConfig {
        initial_mode: Mode::ProfileVelocity,
        ..config()
    };
    let d = device_in(State::OperationEnabled, cfg);
    assert_eq!(d.statusword(), Statusword(0x0237));
    assert!(d.power_stage_on());
    // Typical values of the other states.
    let expect = [
        (State::SwitchOnDisabled, 0x0250),
        (State::ReadyToSwitchOn, 0x0231),
        (State::SwitchedOn, 0x0233),
        (State::QuickStopActive, 0x0217),
        (State::FaultReactionActive, 0x021F),
        (State::Fault, 0x0218),
    ];
    for (state, raw) in expect {
        assert_eq!(
            device_in(state, config()).statusword(),
            Statusword(raw),
            "{state}"
        );
    }
}

proptest! {
    #[test]
    fn no_controlword_sequence_panics_and_the_statusword_always_decodes(
        option in 0i16..=8,
        steps in prop::collection::vec((any::<u16>(), 0u64..50_000, 0u8..10), 0..128)
    ) {
        let mut d = Device::new(DeviceConfig {
            init_time: Duration::from_millis(5),
            mode_switch_time: Duration::from_millis(3),
            ..config()
        });
        d.set_quick_stop_option(option).unwrap();
        let mut now = Instant::ZERO;
        d.power_on(now);
        for (value, dt, extra) in steps {
            now += Duration::from_micros(dt);
            match extra {
                0 => d.raise_fault(now, 0x1000),
                1 => d.motion_stopped(now),
                2 => { let _ = d.request_mode(now, Mode::from_raw(value as i8)); }
                3 => d.set_mains(value % 2 == 0),
                _ => {}
            }
            d.write_controlword(now, Controlword(value));
            d.handle_timeout(now);
            while let Some(e) = d.poll_event() {
                if let DeviceEvent::Transition { from, to, .. } = e {
                    prop_assert_ne!(from, to);
                }
            }
            prop_assert_eq!(d.statusword().state(), Some(d.state()));
            if let Some(t) = d.poll_timeout() {
                prop_assert!(t > now);
            }
        }
    }
}
