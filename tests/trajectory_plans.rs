//! The planned trajectories: continuity, limits, the pre-motion check, waypoint files.

use hilgate::trajectory::{
    self, CircleSpec, LimitQuantity, MotionLimits, PathPoint, Plan, SegmentLabel, Stoppable,
    TABLE1_POINTS_MM, Trajectory, TrajectoryError, WaypointFile,
};
use mechanism::nalgebra::Vector3;
use mechanism::{Geometry, KinematicsError};

fn geometry() -> Geometry {
    Geometry::default_prototype()
}

fn table1_once() -> Plan {
    trajectory::table1(&geometry(), &MotionLimits::default(), 0.5, 1).unwrap()
}

/// `q`, `q'`, `q''` agree at every segment boundary, and the derivatives are those of the
/// positions (central differences at many instants); `q'''` is bounded.
fn assert_smooth<T: Trajectory>(plan: &T, boundaries: &[f64], jerk_bound: f64) {
    for &t in boundaries {
        let (a, b) = (plan.sample(t - 1e-9), plan.sample(t + 1e-9));
        assert!((a.q - b.q).norm() < 1e-9, "q jumps at {t}");
        assert!(
            (a.qd - b.qd).norm() < 1e-6,
            "q' jumps at {t}: {:?} {:?}",
            a.qd,
            b.qd
        );
        assert!(
            (a.qdd - b.qdd).norm() < 1e-4,
            "q'' jumps at {t}: {:?} {:?}",
            a.qdd,
            b.qdd
        );
    }
    let h = 1e-6;
    let n = 20_000;
    for k in 0..=n {
        let t = plan.duration() * f64::from(k) / f64::from(n);
        let (m, c, p) = (plan.sample(t - h), plan.sample(t), plan.sample(t + h));
        assert!(c.is_finite());
        let qd = (p.q - m.q) / (2.0 * h);
        let qdd = (p.qd - m.qd) / (2.0 * h);
        assert!((qd - c.qd).norm() < 1e-6, "q' at {t}: {qd:?} vs {:?}", c.qd);
        assert!(
            (qdd - c.qdd).norm() < 1e-3,
            "q'' at {t}: {qdd:?} vs {:?}",
            c.qdd
        );
        assert!(c.qddd.norm() <= jerk_bound, "q''' at {t}: {:?}", c.qddd);
    }
}

fn boundaries(plan: &Plan) -> Vec<f64> {
    plan.segments().iter().map(|s| s.t0).skip(1).collect()
}

#[test]
fn circle_is_the_papers_and_is_smooth() {
    let plan =
        trajectory::circle(&geometry(), &MotionLimits::default(), &CircleSpec::paper()).unwrap();
    let labels: Vec<SegmentLabel> = plan.segments().iter().map(|s| s.label).collect();
    assert_eq!(
        labels,
        [
            SegmentLabel::Approach,
            SegmentLabel::RunIn,
            SegmentLabel::Circle,
            SegmentLabel::RunOut,
            SegmentLabel::Home
        ]
    );
    assert_eq!(plan.start_pose(), Vector3::zeros());
    assert!(plan.end_pose().norm() < 1e-12);
    // On the full-speed part: y = 50 cos(phi), z = 50 sin(phi) mm, phi' = pi rad/s.
    let circle = plan.segments()[2];
    for k in 0..50 {
        let t = circle.t0 + circle.duration * f64::from(k) / 50.0;
        let j = plan.sample(t);
        assert!((j.q.xy().norm() - 0.05).abs() < 1e-12);
        assert!((j.qd.norm() - 0.05 * std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(j.q[2], 0.0);
    }
    assert_smooth(&plan, &boundaries(&plan), 100.0 + 1e-9);
}

#[test]
fn table1_path_corrected_points_dwell_and_return() {
    assert_eq!(TABLE1_POINTS_MM[11], [-15.0, 30.0]); // printed 530.00
    assert_eq!(TABLE1_POINTS_MM[12], [-30.0, 30.0]); // P13, missing from the print
    let plan = trajectory::table1(&geometry(), &MotionLimits::default(), 1.0, 2).unwrap();
    let dwells: Vec<_> = plan
        .segments()
        .iter()
        .filter(|s| matches!(s.label, SegmentLabel::Dwell { .. }))
        .collect();
    assert_eq!(dwells.len(), 26);
    for (i, d) in dwells.iter().enumerate() {
        let [y, z] = TABLE1_POINTS_MM[i % 13];
        let q = d.sample_local(0.5).q;
        assert!(
            (q - Vector3::new(y * 1e-3, z * 1e-3, 0.0)).norm() < 1e-12,
            "{}",
            d.label
        );
        assert!((d.duration - 1.0).abs() < 1e-12);
    }
    // Run 2 starts with the straight move P13 -> P1.
    let back = plan
        .segments()
        .iter()
        .find(|s| {
            s.label
                == SegmentLabel::Move {
                    prefix: "P",
                    to: 1,
                    run: 2,
                }
        })
        .unwrap();
    let a = back.sample_local(0.0).q;
    let b = back.sample_local(back.duration).q;
    assert!((a - Vector3::new(-0.03, 0.03, 0.0)).norm() < 1e-12);
    assert!((b - Vector3::new(0.03, -0.03, 0.0)).norm() < 1e-12);
    assert_eq!(plan.segments().last().unwrap().label, SegmentLabel::Home);
    assert_smooth(&table1_once(), &boundaries(&table1_once()), 100.0 + 1e-6);
}

#[test]
fn default_plans_pass_the_check_within_the_papers_limits() {
    let g = geometry();
    let limits = MotionLimits::default();
    let circle = trajectory::circle(&g, &limits, &CircleSpec::paper()).unwrap();
    let r = trajectory::check(&circle, &g, &limits, 1e-3).unwrap();
    println!("circle: {r:#?}");
    // The approach obeys 6 m/min; the circle itself runs at 157 mm/s (9.4 m/min).
    assert!(r.peak_speed_m_s <= 0.1 + 1e-9);
    assert!((r.peak_speed_any_m_s - 0.05 * std::f64::consts::PI).abs() < 1e-6);
    assert!(r.peak_drive_accel_m_s2.max() <= limits.max_drive_accel_m_s2);

    let t1 = trajectory::table1(&g, &limits, 1.0, 20).unwrap();
    let r = trajectory::check(&t1, &g, &limits, 1e-3).unwrap();
    println!("table 1, 20 runs: {:.1} s, {r:#?}", t1.duration());
    assert!(r.peak_speed_m_s <= 0.1 * (1.0 + 1e-9));
    assert!(r.peak_speed_m_s > 0.099, "moves cruise at the limit");
    assert!(r.peak_drive_accel_m_s2.max() <= limits.max_drive_accel_m_s2 * (1.0 + 1e-9));
}

#[test]
fn check_rejects_a_circle_outside_the_workspace() {
    let g = geometry();
    let limits = MotionLimits::default();
    // Radius 200 mm without approach: slider 1's leg cannot reach y = 200 mm.
    let spec = CircleSpec {
        radius_m: 0.2,
        approach: false,
        ..CircleSpec::paper()
    };
    let plan = trajectory::circle(&g, &limits, &spec).unwrap();
    let err = trajectory::check(&plan, &g, &limits, 1e-3).unwrap_err();
    println!("{err}");
    match err {
        TrajectoryError::Workspace {
            t,
            source: KinematicsError::OutOfWorkspace { chain, .. },
            ..
        } => {
            assert_eq!(chain, 1);
            assert_eq!(t, 0.0);
        }
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("chain 1"), "{err}");

    // Radius 130 mm with approach: inside the workspace but too close to its boundary.
    let spec = CircleSpec {
        radius_m: 0.13,
        ..CircleSpec::paper()
    };
    let plan = trajectory::circle(&g, &limits, &spec).unwrap();
    let err = trajectory::check(&plan, &g, &limits, 1e-3).unwrap_err();
    println!("{err}");
    match err {
        TrajectoryError::Limit {
            label,
            quantity,
            chain,
            value,
            limit,
            t,
            ..
        } => {
            assert_eq!(label, SegmentLabel::Approach);
            assert_eq!(quantity, LimitQuantity::WorkspaceMargin);
            assert_eq!(chain, Some(1));
            assert!(value < limit && t > 0.0);
        }
        other => panic!("{other:?}"),
    }
    // A circle fast enough to exceed the motor speed (radius 50 mm in 0.5 s: 628 mm/s).
    let spec = CircleSpec {
        period_s: 0.5,
        ..CircleSpec::paper()
    };
    let plan = trajectory::circle(&g, &limits, &spec).unwrap();
    let err = trajectory::check(&plan, &g, &limits, 1e-3).unwrap_err();
    println!("{err}");
    assert!(matches!(
        err,
        TrajectoryError::Limit {
            quantity: LimitQuantity::MotorSpeed | LimitQuantity::DriveAcceleration,
            ..
        }
    ));
}

const FAST_WAYPOINTS: &str = r#"
repetitions = 2
[[waypoint]]
y_mm = 40.0
z_mm = -20.0
beta_deg = 5.0
dwell_s = 0.2
speed_mm_s = 250.0   # 15 m/min: above the 6 m/min limit

[[waypoint]]
y_mm = -40.0
z_mm = 20.0
beta_deg = -5.0
dwell_s = 0.0

[[waypoint]]
y_mm = 0.0
z_mm = 0.0
beta_deg = 8.0
dwell_s = 0.5
speed_mm_s = 20.0
"#;

#[test]
fn waypoints_faster_than_the_limit_are_replanned_within_it() {
    let g = geometry();
    let limits = MotionLimits::default();
    let file = WaypointFile::parse(FAST_WAYPOINTS, "test").unwrap();
    let plan = trajectory::waypoints(&g, &limits, &file).unwrap();
    // Both runs' first moves asked for 250 mm/s: replanned at the limit and reported.
    assert_eq!(plan.adjustments().len(), 2);
    for a in plan.adjustments() {
        assert_eq!(a.requested_m_s, 0.25);
        assert_eq!(a.limit_m_s, 0.1);
        assert!(matches!(a.label, SegmentLabel::Move { to: 1, .. }));
    }
    let r = trajectory::check(&plan, &g, &limits, 1e-3).unwrap();
    assert!(r.peak_speed_m_s <= limits.max_speed_m_s * (1.0 + 1e-9));
    assert!(r.peak_rate_rad_s <= limits.max_rate_rad_s * (1.0 + 1e-9));
    // The slow move honours its requested 20 mm/s (the rotation limit binds first: 8 deg
    // at 12 deg/s).
    let slow = plan
        .segments()
        .iter()
        .find(|s| matches!(s.label, SegmentLabel::Move { to: 3, run: 1, .. }))
        .unwrap();
    let peak = (0..=1000)
        .map(|k| slow.sample_local(slow.duration * f64::from(k) / 1000.0).qd)
        .fold(0.0f64, |m, v| m.max(v.xy().norm()));
    assert!(peak <= 0.02 + 1e-12, "{peak}");
    assert_smooth(&plan, &boundaries(&plan), 1e6);

    // A hand-built plan that violates the speed limit is refused by the check.
    let too_fast = MotionLimits {
        max_speed_m_s: 0.3,
        ..limits
    };
    let plan = trajectory::waypoints(&g, &too_fast, &file).unwrap();
    let err = trajectory::check(&plan, &g, &limits, 1e-3).unwrap_err();
    println!("{err}");
    assert!(matches!(
        err,
        TrajectoryError::Limit {
            quantity: LimitQuantity::Speed,
            ..
        }
    ));
    assert!(err.to_string().contains("mm/s"), "{err}");
}

#[test]
fn waypoint_file_errors_name_the_problem() {
    let err = WaypointFile::parse("[[waypoint]]\ny_mm = 1.0\nz_mm = 0.0\n", "w.toml").unwrap_err();
    assert!(err.to_string().contains("w.toml"), "{err}");
    let err = WaypointFile::parse(
        "[[waypoint]]\ny_mm = 1.0\nz_mm = 0.0\nbeta_deg = 0.0\ndwell_s = 0.0\nspeed = 3.0\n",
        "w.toml",
    )
    .unwrap_err();
    assert!(err.to_string().contains("unknown field"), "{err}");
    assert!(WaypointFile::parse("repetitions = 1\n", "w.toml").is_err());
}

#[test]
fn a_plan_samples_without_allocating_and_deterministically() {
    let plan = table1_once();
    let a: Vec<_> = (0..1000)
        .map(|k| plan.sample(f64::from(k) * 0.037))
        .collect();
    let b: Vec<_> = (0..1000)
        .map(|k| plan.sample(f64::from(k) * 0.037))
        .collect();
    assert_eq!(a, b);
    // Before the start and after the end: at rest.
    assert_eq!(plan.sample(-1.0).qd, Vector3::zeros());
    assert_eq!(plan.sample(plan.duration() + 1.0).qd, Vector3::zeros());
}

#[test]
fn a_stop_brings_the_reference_to_rest_on_its_path() {
    let plan =
        trajectory::circle(&geometry(), &MotionLimits::default(), &CircleSpec::paper()).unwrap();
    let mut s = Stoppable::new(&plan);
    s.request_stop(3.0, 0.5);
    assert_eq!(s.rest_time(), Some(3.5));
    assert_smooth(&s, &[3.0, 3.5], 100.0);
    let rest = s.sample(4.0);
    assert_eq!(rest.qd, Vector3::zeros());
    assert!((rest.q - plan.sample(3.25).q).norm() < 1e-12);
    assert!(
        (rest.q.xy().norm() - 0.05).abs() < 1e-12,
        "stays on the circle"
    );
    assert_eq!(s.duration(), 3.5);
}

#[test]
fn path_rejects_bad_input() {
    let g = geometry();
    let l = MotionLimits::default();
    assert!(trajectory::path(&g, &l, Vector3::zeros(), &[], "p", 1, true).is_err());
    let p = PathPoint {
        q: Vector3::new(0.01, 0.0, 0.0),
        dwell_s: -1.0,
        speed_m_s: None,
    };
    assert!(trajectory::path(&g, &l, Vector3::zeros(), &[p], "p", 1, true).is_err());
    let bad = MotionLimits {
        max_jerk_m_s3: 0.0,
        ..l
    };
    assert!(matches!(
        trajectory::table1(&g, &bad, 1.0, 1),
        Err(TrajectoryError::InvalidParameter { .. })
    ));
}

/// The sliders' software limits of `[safety]` are checked on the whole trajectory before any
/// motion (and by the gateway every cycle): the default circle passes them; with slider 1's
/// upper limit inside the circle's travel it is refused, naming the slider, the key and the
/// limit.
#[test]
fn the_trajectory_is_checked_against_the_sliders_software_limits() {
    let mut config = hilgate_config::load_default().unwrap();
    hilgate::trajectory::checked_from_config(&config).expect("the default circle passes");
    config.safety.slider_max_mm[0] = 280.0;
    let e = hilgate::trajectory::checked_from_config(&config).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("slider position (safety.slider_max_mm) of chain 1")
            && text.contains("above the limit 280.0000 mm"),
        "{text}"
    );
    config.safety.slider_max_mm[0] = 370.0;
    config.safety.slider_min_mm[3] = 0.0;
    let text = hilgate::trajectory::checked_from_config(&config)
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("slider position (safety.slider_min_mm) of chain 4")
            && text.contains("below the limit 0.0000 mm"),
        "{text}"
    );
}
