//! Force distribution: both schemes reproduce `tau = J^T F`; the minimum-norm one is
//! orthogonal to the internal-force direction and minimal; the force-mode one keeps `f4`.

use mechanism::nalgebra::{Matrix4x3, Vector3, Vector4};
use mechanism::{
    ForceError, Geometry, Pose, chain4_force_mode, generalized_force, internal_force_direction,
    min_norm,
};
use proptest::prelude::*;

fn pose() -> impl Strategy<Value = Pose> {
    (-60.0..=60.0f64, -60.0..=60.0f64, -10.0..=10.0f64)
        .prop_map(|(y, z, b)| Pose::from_mm_deg(y, z, b))
}

fn tau() -> impl Strategy<Value = Vector3<f64>> {
    (-500.0..=500.0f64, -500.0..=500.0f64, -50.0..=50.0f64)
        .prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

fn jacobian(pose: &Pose) -> Matrix4x3<f64> {
    Geometry::default_prototype().jacobian(pose).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn min_norm_solves_and_is_minimal(pose in pose(), tau in tau(), lambda in -100.0..100.0f64) {
        let j = jacobian(&pose);
        let f = min_norm(&j, &tau).unwrap();
        let scale = tau.norm().max(1.0);
        prop_assert!((generalized_force(&j, &f).unwrap() - tau).norm() <= 1e-12 * scale);
        let n = internal_force_direction(&j).unwrap();
        prop_assert!((n.norm() - 1.0).abs() < 1e-14);
        prop_assert!(j.tr_mul(&n).norm() < 1e-14);
        prop_assert!(f.dot(&n).abs() <= 1e-12 * f.norm().max(1.0));
        prop_assert!(f.norm() <= (f + n * lambda).norm() + 1e-12);
    }

    #[test]
    fn force_mode_keeps_f4_and_solves(pose in pose(), tau in tau(), f4 in -300.0..300.0f64) {
        let j = jacobian(&pose);
        let f = chain4_force_mode(&j, &tau, f4).unwrap();
        prop_assert_eq!(f[3], f4);
        let scale = tau.norm().max(f4.abs()).max(1.0);
        prop_assert!((generalized_force(&j, &f).unwrap() - tau).norm() <= 1e-12 * scale);
        // It differs from the minimum-norm solution by an internal force only.
        let f0 = min_norm(&j, &tau).unwrap();
        let n = internal_force_direction(&j).unwrap();
        let lambda = (f - f0).dot(&n);
        prop_assert!((f - f0 - n * lambda).norm() <= 1e-11 * scale);
    }
}

#[test]
fn singular_jacobians_are_rejected() {
    let mut j = jacobian(&Pose::ZERO);
    // Legs 1 and 2 parallel: rows 1 and 2 equal.
    j[(1, 0)] = j[(0, 0)];
    let tau = Vector3::new(1.0, 2.0, 3.0);
    assert!(matches!(
        chain4_force_mode(&j, &tau, 0.0),
        Err(ForceError::Singular { .. })
    ));
    // Still full rank with row 4, so min_norm copes.
    assert!(min_norm(&j, &tau).is_ok());
    // No beta column: singular for both.
    j.set_column(2, &Vector4::zeros());
    assert!(matches!(
        min_norm(&j, &tau),
        Err(ForceError::Singular { .. })
    ));
    assert!(matches!(
        internal_force_direction(&j),
        Err(ForceError::Singular { .. })
    ));
}

#[test]
fn non_finite_inputs_are_rejected() {
    let j = jacobian(&Pose::ZERO);
    let bad = Vector3::new(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        min_norm(&j, &bad),
        Err(ForceError::NonFinite { .. })
    ));
    assert!(matches!(
        chain4_force_mode(&j, &Vector3::zeros(), f64::INFINITY),
        Err(ForceError::NonFinite { .. })
    ));
    let mut jn = j;
    jn[(2, 2)] = f64::NAN;
    assert!(matches!(
        chain4_force_mode(&jn, &Vector3::zeros(), 0.0),
        Err(ForceError::NonFinite { .. })
    ));
}
