//! Inverse/forward kinematics round trips, the Jacobian and its derivative against finite
//! differences, and the working range of the default prototype.

use std::f64::consts::PI;

use mechanism::nalgebra::{Matrix4x3, Vector3, Vector4};
use mechanism::{Geometry, Pose};
use proptest::prelude::*;

/// 1e-9 mm, the round-trip tolerance.
const TOL_M: f64 = 1e-12;

fn geometry() -> Geometry {
    Geometry::default_prototype()
}

/// Poses over the test workspace: `y, z` in [-60, 60] mm, `beta` in [-10, 10] deg.
fn pose() -> impl Strategy<Value = Pose> {
    (-60.0..=60.0f64, -60.0..=60.0f64, -10.0..=10.0f64)
        .prop_map(|(y, z, b)| Pose::from_mm_deg(y, z, b))
}

/// Pose rates up to 1 m/s and 2 rad/s.
fn pose_rate() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..=1.0f64, -1.0..=1.0f64, -2.0..=2.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

fn sliders(g: &Geometry, pose: &Pose) -> Vector4<f64> {
    g.inverse_kinematics(pose).expect("pose in workspace")
}

fn first3(p: &Vector4<f64>) -> Vector3<f64> {
    Vector3::new(p[0], p[1], p[2])
}

fn shifted(pose: &Pose, k: usize, h: f64) -> Pose {
    let mut q = pose.to_vector();
    q[k] += h;
    Pose::from_vector(&q)
}

fn numeric_jacobian(g: &Geometry, pose: &Pose) -> Matrix4x3<f64> {
    let h = 1e-6;
    let mut j = Matrix4x3::zeros();
    for k in 0..3 {
        let col =
            (sliders(g, &shifted(pose, k, h)) - sliders(g, &shifted(pose, k, -h))) / (2.0 * h);
        j.set_column(k, &col);
    }
    j
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn ik_then_fk_round_trip(pose in pose()) {
        let g = geometry();
        let p = sliders(&g, &pose);
        let back = g.forward_kinematics(&first3(&p)).unwrap();
        prop_assert!((back.y - pose.y).abs() < TOL_M, "y {} vs {}", back.y, pose.y);
        prop_assert!((back.z - pose.z).abs() < TOL_M, "z {} vs {}", back.z, pose.z);
        // beta compared as the arc it moves P3 along (r3 * dbeta).
        prop_assert!(((back.beta - pose.beta) * g.r3).abs() < TOL_M, "beta {} vs {}", back.beta, pose.beta);
        prop_assert!((p[3] + back.y).abs() < TOL_M);
    }

    #[test]
    fn fk_then_ik_round_trip(d in (-40.0..=40.0f64, -40.0..=40.0f64, -40.0..=40.0f64)) {
        let g = geometry();
        let home = g.home_sliders().unwrap();
        let z = first3(&home) + Vector3::new(d.0, d.1, d.2) * 1e-3;
        let pose = g.forward_kinematics(&z);
        prop_assume!(pose.is_ok());
        let pose = pose.unwrap();
        let p = sliders(&g, &pose);
        for i in 0..3 {
            prop_assert!((p[i] - z[i]).abs() < TOL_M, "slider {} {} vs {}", i + 1, p[i], z[i]);
        }
    }

    #[test]
    fn round_trip_other_geometries(
        pose in pose(),
        big_r in 0.18..0.32f64,
        r in 0.05..0.12f64,
        big_r3 in 0.18..0.32f64,
        r3 in 0.05..0.12f64,
        l in (0.30..0.45f64, 0.30..0.45f64, 0.30..0.45f64),
    ) {
        let g = Geometry { big_r, r, big_r3, r3, l1: l.0, l2: l.1, l3: l.2, pitch: 0.004 };
        g.validate().unwrap();
        let p = g.inverse_kinematics(&pose);
        prop_assume!(p.is_ok());
        let p = p.unwrap();
        let back = g.forward_kinematics(&first3(&p)).unwrap();
        prop_assert!((back.y - pose.y).abs() < TOL_M);
        prop_assert!((back.z - pose.z).abs() < TOL_M);
        prop_assert!(((back.beta - pose.beta) * g.r3).abs() < TOL_M);
    }

    #[test]
    fn jacobian_matches_central_differences(pose in pose()) {
        let g = geometry();
        let j = g.jacobian(&pose).unwrap();
        let jn = numeric_jacobian(&g, &pose);
        let err = (j - jn).norm() / j.norm();
        prop_assert!(err < 1e-6, "relative error {err}");
        // Row 4 is exactly (-1, 0, 0) and column 2 exactly (1, 1, 1, 0).
        prop_assert_eq!(j.row(3).transpose(), Vector3::new(-1.0, 0.0, 0.0));
        prop_assert_eq!(j.column(1).into_owned(), Vector4::new(1.0, 1.0, 1.0, 0.0));
    }

    #[test]
    fn jacobian_dot_matches_numerical_derivative(pose in pose(), qd in pose_rate()) {
        let g = geometry();
        let jd = g.jacobian_dot(&pose, &qd).unwrap();
        let h = 1e-6;
        let q = pose.to_vector();
        let jp = g.jacobian(&Pose::from_vector(&(q + qd * h))).unwrap();
        let jm = g.jacobian(&Pose::from_vector(&(q - qd * h))).unwrap();
        let jn = (jp - jm) / (2.0 * h);
        let scale = jd.norm().max(1e-3 * qd.norm());
        let err = (jd - jn).norm() / scale;
        prop_assert!(err < 1e-6, "relative error {err}");
    }

    #[test]
    fn slider_accelerations_are_j_qdd_plus_jdot_qd(pose in pose(), qd in pose_rate()) {
        // Second derivative of p(q(t)) along q(t) = q + qd t (qdd = 0) is Jdot qd.
        let g = geometry();
        let c = g.configure(&pose).unwrap();
        let acc = c.jacobian_dot(&qd).unwrap() * qd;
        let h = 1e-4;
        let q = pose.to_vector();
        let p0 = c.sliders();
        let pp = sliders(&g, &Pose::from_vector(&(q + qd * h)));
        let pm = sliders(&g, &Pose::from_vector(&(q - qd * h)));
        let num = (pp - 2.0 * p0 + pm) / (h * h);
        prop_assert!((acc - num).norm() <= 1e-5 * acc.norm().max(1e-2), "{acc} vs {num}");
    }

    #[test]
    fn pose_rates_from_slider_rates(pose in pose(), qd in pose_rate(), qdd in pose_rate()) {
        let c = geometry().configure(&pose).unwrap();
        let pd = c.slider_velocities(&qd).unwrap();
        let back = c.pose_velocity(&Vector3::new(pd[0], pd[1], pd[2])).unwrap();
        prop_assert!((back - qd).norm() <= 1e-12 * (1.0 + qd.norm()));
        let pdd = c.jacobian() * qdd + c.jacobian_dot(&qd).unwrap() * qd;
        let back = c.pose_acceleration(&Vector3::new(pdd[0], pdd[1], pdd[2]), &qd).unwrap();
        prop_assert!((back - qdd).norm() <= 1e-11 * (1.0 + qdd.norm() + qd.norm_squared()));
        // Slider 4 follows: z4' = -y'.
        prop_assert_eq!(pd[3], -qd[0]);
    }
}

#[test]
fn zero_pose_values() {
    let g = geometry();
    let c = g.configure(&Pose::ZERO).unwrap();
    let s = (0.3f64.powi(2) - 0.15f64.powi(2)).sqrt();
    let p = c.sliders();
    for i in 0..3 {
        assert!((p[i] - s).abs() < 1e-15);
    }
    assert_eq!(p[3], 0.0);
    let j = c.jacobian();
    assert!((j[(0, 0)] + 0.15 / s).abs() < 1e-15);
    assert!((j[(1, 0)] - 0.15 / s).abs() < 1e-15);
    assert!((j[(2, 2)] - 0.1).abs() < 1e-15);
    assert!((c.leg_angles()[0] - 30f64.to_radians()).abs() < 1e-12);
    // Condition number at the zero pose: 1 + sqrt(2) for this geometry.
    assert!((g.condition(&j) - (1.0 + 2f64.sqrt())).abs() < 1e-9);
}

#[test]
fn motor_angles_follow_eq_9() {
    let g = geometry();
    let p = Vector4::new(0.004, -0.002, 0.001, 0.0);
    let th = g.motor_angles(&p).unwrap();
    assert!((th[0] - 2.0 * PI).abs() < 1e-12);
    assert!((th[1] + PI).abs() < 1e-12);
    assert!((g.sliders_from_angles(&th).unwrap() - p).norm() < 1e-15);
}

/// The paper's circle and the experiment's square (with beta up to 10 deg) stay well inside
/// the workspace of the default prototype and far from singularities.
#[test]
fn default_prototype_covers_the_paper_paths() {
    let g = geometry();
    let mut worst_cond: f64 = 0.0;
    let mut worst_margin = f64::INFINITY;
    let mut check = |pose: Pose| {
        let c = g.configure(&pose).unwrap();
        worst_cond = worst_cond.max(g.condition(&c.jacobian()));
        worst_margin = worst_margin.min(c.workspace_margin());
        let back = g.forward_kinematics(&first3(&c.sliders())).unwrap();
        assert!((back.to_vector() - pose.to_vector()).norm() < 1e-12);
    };
    for k in 0..=400 {
        let t = k as f64 / 200.0; // one period of y = 50 cos(pi t), z = 50 sin(pi t)
        check(Pose::from_mm_deg(
            50.0 * (PI * t).cos(),
            50.0 * (PI * t).sin(),
            0.0,
        ));
    }
    for k in 0..=240 {
        let s = k as f64 / 60.0; // perimeter of the 60 mm square, 4 sides
        let (y, z) = match s as usize {
            0 => (-30.0 + 60.0 * s, -30.0),
            1 => (30.0, -30.0 + 60.0 * (s - 1.0)),
            2 => (30.0 - 60.0 * (s - 2.0), 30.0),
            _ => (-30.0, 30.0 - 60.0 * (s - 3.0)),
        };
        for b in [-10.0, 0.0, 10.0] {
            check(Pose::from_mm_deg(y, z, b));
        }
    }
    assert!(worst_cond < 3.0, "condition {worst_cond}");
    assert!(worst_margin > 0.08, "margin {worst_margin}");
}

#[test]
fn condition_is_infinite_for_singular_or_non_finite() {
    let mut j = geometry().jacobian(&Pose::ZERO).unwrap();
    j.set_column(2, &Vector4::zeros());
    assert_eq!(mechanism::condition(&j, 0.1), f64::INFINITY);
    j[(0, 0)] = f64::NAN;
    assert_eq!(mechanism::condition(&j, 0.1), f64::INFINITY);
    let j = geometry().jacobian(&Pose::ZERO).unwrap();
    assert_eq!(mechanism::condition(&j, 0.0), f64::INFINITY);
}

#[test]
fn fk_picks_the_branch_near_zero_for_large_beta() {
    let g = geometry();
    for b in [-40.0, -25.0, 25.0, 40.0] {
        let pose = Pose::from_mm_deg(10.0, -20.0, b);
        let p = sliders(&g, &pose);
        let back = g.forward_kinematics(&first3(&p)).unwrap();
        assert!(
            (back.beta - pose.beta).abs() < 1e-11,
            "{b}: {}",
            back.beta.to_degrees()
        );
    }
}
