//! The typed errors: workspace violations name the chain and the margin, invalid geometry
//! names the parameter, non-finite inputs give errors and never NaN.

use mechanism::nalgebra::{Vector3, Vector4};
use mechanism::{
    Dynamics, DynamicsError, ForwardError, Geometry, GeometryError, GeometryParam, KinematicsError,
    MassParam, MassProperties, Pose, Quantity,
};

fn geometry() -> Geometry {
    Geometry::default_prototype()
}

#[test]
fn pose_outside_the_workspace_names_chain_and_margin() {
    // |y + r - R| = 312.4 mm for y = -162.4 mm.
    let err = geometry()
        .inverse_kinematics(&Pose::from_mm_deg(-162.4, 0.0, 0.0))
        .unwrap_err();
    match err {
        KinematicsError::OutOfWorkspace {
            chain,
            offset,
            leg_length,
        } => {
            assert_eq!(chain, 2);
            assert!((offset - 0.3124).abs() < 1e-12);
            assert_eq!(leg_length, 0.3);
        }
        other => panic!("unexpected {other:?}"),
    }
    assert!((err.margin().unwrap() - 0.0124).abs() < 1e-12);
    assert_eq!(
        err.to_string(),
        "chain 2: horizontal offset 312.4 mm exceeds leg length 300 mm by 12.4 mm"
    );
}

#[test]
fn each_chain_can_be_named() {
    let g = geometry();
    let chain = |pose: Pose| match g.configure(&pose) {
        Err(KinematicsError::OutOfWorkspace { chain, .. }) => chain,
        other => panic!("unexpected {other:?}"),
    };
    assert_eq!(chain(Pose::from_mm_deg(160.0, 0.0, 0.0)), 1);
    assert_eq!(chain(Pose::from_mm_deg(-160.0, 0.0, 0.0)), 2);
    // R3 - r3 cos(beta) = 336.6 mm at beta = 150 deg.
    assert_eq!(chain(Pose::from_mm_deg(0.0, 0.0, 150.0)), 3);
    // Exactly horizontal is outside too (the Jacobian would be infinite): margin 0.
    let err = g.configure(&Pose::new(0.15, 0.0, 0.0)).unwrap_err();
    assert_eq!(err.margin(), Some(0.0));
}

#[test]
fn negative_or_zero_length_names_the_parameter() {
    let g = Geometry {
        l2: -0.3,
        ..geometry()
    };
    assert_eq!(
        g.validate(),
        Err(GeometryError::NonPositive {
            param: GeometryParam::L2,
            value: -0.3
        })
    );
    let g = Geometry {
        pitch: 0.0,
        ..geometry()
    };
    assert!(matches!(
        g.validate(),
        Err(GeometryError::NonPositive {
            param: GeometryParam::Pitch,
            ..
        })
    ));
    assert_eq!(
        Geometry {
            r3: -0.1,
            ..geometry()
        }
        .validate()
        .unwrap_err()
        .to_string(),
        "geometry parameter r3 must be positive, got -100 mm"
    );
}

#[test]
fn leg_too_short_for_its_offset() {
    let g = Geometry {
        l1: 0.15,
        ..geometry()
    };
    assert_eq!(
        g.validate(),
        Err(GeometryError::LegTooShort {
            chain: 1,
            leg_length: 0.15,
            offset: 0.15
        })
    );
    let g = Geometry {
        l3: 0.1,
        ..geometry()
    };
    let err = g.validate().unwrap_err();
    assert!(matches!(err, GeometryError::LegTooShort { chain: 3, .. }));
    assert_eq!(
        err.to_string(),
        "chain 3: leg length 100 mm does not exceed the horizontal offset 150 mm at the zero pose"
    );
    // R = r: legs 1 and 2 parallel at the zero pose.
    let g = Geometry {
        r: 0.25,
        ..geometry()
    };
    assert!(matches!(
        g.validate(),
        Err(GeometryError::ParallelLegs { .. })
    ));
    assert_eq!(geometry().validate(), Ok(()));
}

#[test]
fn non_finite_geometry_is_named() {
    let g = Geometry {
        big_r3: f64::NAN,
        ..geometry()
    };
    assert_eq!(
        g.validate(),
        Err(GeometryError::NonFinite {
            param: GeometryParam::BigR3
        })
    );
    // The per-cycle functions do not validate but still return an error, not NaN.
    assert!(matches!(
        g.inverse_kinematics(&Pose::ZERO),
        Err(KinematicsError::NonFinite { .. })
    ));
    let g = Geometry {
        l1: f64::INFINITY,
        ..geometry()
    };
    assert!(g.inverse_kinematics(&Pose::ZERO).is_err());
    assert!(
        g.forward_kinematics(&Vector3::new(0.26, 0.26, 0.26))
            .is_err()
    );
}

#[test]
fn non_finite_inputs_give_errors_not_nan() {
    let g = geometry();
    for pose in [
        Pose::new(f64::NAN, 0.0, 0.0),
        Pose::new(0.0, f64::INFINITY, 0.0),
        Pose::new(0.0, 0.0, f64::NEG_INFINITY),
    ] {
        assert_eq!(
            g.inverse_kinematics(&pose),
            Err(KinematicsError::NonFinite {
                quantity: Quantity::Pose
            })
        );
    }
    let c = g.configure(&Pose::ZERO).unwrap();
    assert_eq!(
        c.jacobian_dot(&Vector3::new(0.0, f64::NAN, 0.0)),
        Err(KinematicsError::NonFinite {
            quantity: Quantity::PoseVelocity
        })
    );
    assert!(matches!(
        g.forward_kinematics(&Vector3::new(f64::NAN, 0.26, 0.26)),
        Err(ForwardError::NonFinite { .. })
    ));
    let d = Dynamics::new(g, MassProperties::default()).unwrap();
    let nan3 = Vector3::new(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        d.evaluate(&Pose::ZERO, &nan3),
        Err(DynamicsError::NonFinite { .. })
    ));
    assert!(matches!(
        d.evaluate(&Pose::new(f64::NAN, 0.0, 0.0), &Vector3::zeros()),
        Err(DynamicsError::Kinematics(KinematicsError::NonFinite { .. }))
    ));
    let t = d.evaluate(&Pose::ZERO, &Vector3::zeros()).unwrap();
    assert!(t.forward_dynamics(&nan3).is_err());
    assert!(t.inverse_dynamics(&nan3).is_err());
    assert!(t.slider_accelerations(&nan3).is_err());
    assert!(
        t.forward_dynamics_from_forces(&Vector4::new(0.0, 0.0, 0.0, f64::NAN))
            .is_err()
    );
    let mut t2 = t;
    assert!(
        t2.add_slider_inertia(&Vector4::new(f64::NAN, 0.0, 0.0, 0.0))
            .is_err()
    );
    assert_eq!(t2, t, "terms untouched on error");
}

#[test]
fn forward_kinematics_failures_are_typed() {
    let g = geometry();
    let home = g.home_sliders().unwrap();
    // Sliders 1 and 2 more than L1 + L2 apart.
    let err = g
        .forward_kinematics(&Vector3::new(home[0], home[1] + 0.7, home[2]))
        .unwrap_err();
    assert!(
        matches!(err, ForwardError::ChainsDoNotMeet { distance, max_reach, .. } if distance > max_reach),
        "{err:?}"
    );
    // Slider 3 far above: leg 3 cannot reach the platform.
    let err = g
        .forward_kinematics(&Vector3::new(home[0], home[1], home[2] + 0.5))
        .unwrap_err();
    assert!(
        matches!(err, ForwardError::OrientationUnreachable { ratio } if ratio >= 1.0),
        "{err:?}"
    );
    // Slider 2 so low that the intersection lies above it.
    let err = g
        .forward_kinematics(&Vector3::new(home[0], home[1] - 0.45, home[2]))
        .unwrap_err();
    assert!(
        matches!(err, ForwardError::PlatformNotBelow { chain: 2, .. }),
        "{err:?}"
    );
}

#[test]
fn invalid_masses_are_named() {
    let g = geometry();
    let bad = MassProperties {
        platform_mass: 0.0,
        ..MassProperties::default()
    };
    assert!(matches!(
        Dynamics::new(g, bad),
        Err(DynamicsError::InvalidMass {
            param: MassParam::PlatformMass,
            ..
        })
    ));
    let mut bad = MassProperties::default();
    bad.slider_mass[3] = -1.0;
    assert!(matches!(
        Dynamics::new(g, bad),
        Err(DynamicsError::InvalidMass {
            param: MassParam::SliderMass(4),
            ..
        })
    ));
    let mut bad = MassProperties::default();
    bad.leg_mass[1] = f64::NAN;
    assert!(matches!(
        Dynamics::new(g, bad),
        Err(DynamicsError::InvalidMass {
            param: MassParam::LegMass(2),
            ..
        })
    ));
    let d = Dynamics::new(g, MassProperties::default()).unwrap();
    assert!(d.with_gravity(-9.8).is_err());
    let bad_geometry = Geometry { l3: -1.0, ..g };
    assert!(matches!(
        Dynamics::new(bad_geometry, MassProperties::default()),
        Err(DynamicsError::Geometry(_))
    ));
}

#[test]
fn helpers_return_errors_instead_of_nan() {
    use mechanism::{MotorError, MotorParams, Screw, generalized_force};
    let g = geometry();
    let nan4 = Vector4::new(0.0, f64::NAN, 0.0, 0.0);
    assert!(g.motor_angles(&nan4).is_err());
    assert!(g.sliders_from_angles(&nan4).is_err());
    let zero_pitch = Geometry { pitch: 0.0, ..g };
    assert!(zero_pitch.motor_angles(&Vector4::zeros()).is_err());
    let c = g.configure(&Pose::ZERO).unwrap();
    assert!(
        c.slider_velocities(&Vector3::new(f64::NAN, 0.0, 0.0))
            .is_err()
    );
    assert!(generalized_force(&c.jacobian(), &nan4).is_err());
    // Unvalidated motor parameters: the accessors validate first.
    let bad = MotorParams {
        j: 0.0,
        ..MotorParams::paper()
    };
    for r in [
        bad.a1(),
        bad.a2(),
        bad.b(),
        bad.dc_speed_gain(),
        bad.torque_constant(),
    ] {
        assert!(matches!(r, Err(MotorError::InvalidParameter { .. })));
    }
    assert!(bad.poles().is_err() && bad.state_space().is_err());
    assert!(bad.transfer_function().is_err());
    let m = MotorParams::paper();
    assert!(
        m.canonical_state(&mechanism::MotorState::default(), f64::NAN)
            .is_err()
    );
    assert!(
        m.state_from_canonical(&Vector3::new(f64::NAN, 0.0, 0.0), 0.0)
            .is_err()
    );
    assert!(Screw::default().reflected_mass(-1.0).is_err());
    // Absurd but finite velocities overflow: an error, not NaN.
    let d = Dynamics::new(g, MassProperties::default()).unwrap();
    assert!(
        d.evaluate(&Pose::ZERO, &Vector3::new(1e160, -1e160, 1e160))
            .is_err()
    );
}
