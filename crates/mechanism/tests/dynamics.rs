//! The Lagrangian model against independent checks: body-by-body kinetic energy from finite
//! differences of positions written out here, `G` against the gradient of `V`, `C qd` against
//! Christoffel symbols of numerical `dM/dq`, the skew-symmetry of `Mdot - 2C`, and energy
//! conservation of an RK4 simulation.

use mechanism::nalgebra::{Matrix3, Vector3, Vector4};
use mechanism::{Dynamics, Geometry, MassProperties, Pose, STANDARD_GRAVITY};
use proptest::prelude::*;

fn model() -> Dynamics {
    Dynamics::new(Geometry::default_prototype(), MassProperties::default()).unwrap()
}

fn pose() -> impl Strategy<Value = Pose> {
    (-60.0..=60.0f64, -60.0..=60.0f64, -10.0..=10.0f64)
        .prop_map(|(y, z, b)| Pose::from_mm_deg(y, z, b))
}

fn pose_rate() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..=1.0f64, -1.0..=1.0f64, -2.0..=2.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

/// Masses that differ from body to body, so that a term attributed to the wrong body shows.
fn uneven_masses() -> MassProperties {
    MassProperties {
        platform_mass: 7.3,
        platform_inertia: 0.061,
        leg_mass: [1.1, 1.7, 1.3],
        slider_mass: [2.1, 2.9, 2.3, 3.7],
        carriage_mass: 3.3,
    }
}

/// Centres of mass (x, y, z) and rotation angles of every body, written out from the
/// geometry independently of the crate: (mass, centre, inertia, angle).
fn bodies(
    g: &Geometry,
    m: &MassProperties,
    q: &Vector3<f64>,
) -> Vec<(f64, Vector3<f64>, f64, f64)> {
    let (y, z, b) = (q[0], q[1], q[2]);
    let d1 = y - g.r + g.big_r;
    let d2 = y + g.r - g.big_r;
    let d3 = g.big_r3 - g.r3 * b.cos();
    let s1 = (g.l1 * g.l1 - d1 * d1).sqrt();
    let s2 = (g.l2 * g.l2 - d2 * d2).sqrt();
    let s3 = (g.l3 * g.l3 - d3 * d3).sqrt();
    let b1 = Vector3::new(0.0, -g.big_r, z + s1);
    let b2 = Vector3::new(0.0, g.big_r, z + s2);
    let p1 = Vector3::new(0.0, y - g.r, z);
    let p2 = Vector3::new(0.0, y + g.r, z);
    let p3 = Vector3::new(-g.r3 * b.cos(), y, z + g.r3 * b.sin());
    let b3 = Vector3::new(-g.big_r3, y, p3[2] + s3);
    let rod = |mass: f64, l: f64| mass * l * l / 12.0;
    vec![
        (
            m.platform_mass,
            Vector3::new(0.0, y, z),
            m.platform_inertia,
            b,
        ),
        (m.slider_mass[0], b1, 0.0, 0.0),
        (m.slider_mass[1], b2, 0.0, 0.0),
        (m.slider_mass[2], b3, 0.0, 0.0),
        // Slider 4 moves horizontally along -Y: z4 = -y.
        (m.slider_mass[3], Vector3::new(0.5, -y, -0.4), 0.0, 0.0),
        (m.carriage_mass, Vector3::new(-g.big_r3, y, 0.7), 0.0, 0.0),
        (
            m.leg_mass[0],
            (b1 + p1) / 2.0,
            rod(m.leg_mass[0], g.l1),
            d1.atan2(s1),
        ),
        (
            m.leg_mass[1],
            (b2 + p2) / 2.0,
            rod(m.leg_mass[1], g.l2),
            d2.atan2(s2),
        ),
        (
            m.leg_mass[2],
            (b3 + p3) / 2.0,
            rod(m.leg_mass[2], g.l3),
            d3.atan2(s3),
        ),
    ]
}

/// Kinetic energy from central differences of the body positions and angles along qd.
fn kinetic_numeric(g: &Geometry, m: &MassProperties, q: &Vector3<f64>, qd: &Vector3<f64>) -> f64 {
    let h = 1e-6;
    let plus = bodies(g, m, &(q + qd * h));
    let minus = bodies(g, m, &(q - qd * h));
    plus.iter()
        .zip(&minus)
        .map(|(p, n)| {
            let v = (p.1 - n.1) / (2.0 * h);
            let w = (p.3 - n.3) / (2.0 * h);
            0.5 * p.0 * v.norm_squared() + 0.5 * p.2 * w * w
        })
        .sum()
}

/// Potential energy from the independent body positions (carriage and slider 4 excluded:
/// they move horizontally on guides whose height is fixed).
fn potential_numeric(g: &Geometry, m: &MassProperties, q: &Vector3<f64>) -> f64 {
    let bs = bodies(g, m, q);
    bs.iter()
        .enumerate()
        .filter(|(i, _)| *i != 4 && *i != 5)
        .map(|(_, b)| b.0 * STANDARD_GRAVITY * b.1[2])
        .sum()
}

fn mass_matrix(d: &Dynamics, q: &Vector3<f64>) -> Matrix3<f64> {
    d.evaluate(&Pose::from_vector(q), &Vector3::zeros())
        .unwrap()
        .m
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(pose in pose()) {
        let t = model().evaluate(&pose, &Vector3::zeros()).unwrap();
        let m = t.m;
        prop_assert!((m - m.transpose()).norm() <= 1e-14 * m.norm());
        let eig = m.symmetric_eigenvalues();
        prop_assert!(eig.min() > 0.0, "eigenvalues {eig}");
    }

    #[test]
    fn kinetic_energy_matches_body_velocities(pose in pose(), qd in pose_rate()) {
        let g = Geometry::default_prototype();
        let m = uneven_masses();
        let d = Dynamics::new(g, m).unwrap();
        let t = d.evaluate(&pose, &qd).unwrap();
        let num = kinetic_numeric(&g, &m, &pose.to_vector(), &qd);
        let ke = t.kinetic_energy();
        prop_assert!((ke - num).abs() <= 1e-8 * ke.max(1e-6), "{ke} vs {num}");
    }

    #[test]
    fn gravity_is_the_gradient_of_the_potential(pose in pose()) {
        let g = Geometry::default_prototype();
        let m = uneven_masses();
        let d = Dynamics::new(g, m).unwrap();
        let gv = d.evaluate(&pose, &Vector3::zeros()).unwrap().g;
        let q = pose.to_vector();
        let h = 1e-6;
        let mut num = Vector3::zeros();
        for k in 0..3 {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            num[k] = (potential_numeric(&g, &m, &qp) - potential_numeric(&g, &m, &qm)) / (2.0 * h);
        }
        prop_assert!((gv - num).norm() <= 1e-7 * gv.norm(), "{gv} vs {num}");
        // And the crate's own potential agrees up to a constant.
        let v0 = d.potential_energy(&Pose::ZERO).unwrap() - potential_numeric(&g, &m, &Vector3::zeros());
        let v = d.potential_energy(&pose).unwrap() - potential_numeric(&g, &m, &q);
        prop_assert!((v - v0).abs() < 1e-10);
    }

    #[test]
    fn coriolis_matches_christoffel_symbols(pose in pose(), qd in pose_rate()) {
        let d = Dynamics::new(Geometry::default_prototype(), uneven_masses()).unwrap();
        let t = d.evaluate(&pose, &qd).unwrap();
        let q = pose.to_vector();
        let h = 1e-6;
        let dm: Vec<Matrix3<f64>> = (0..3)
            .map(|k| {
                let mut qp = q;
                let mut qm = q;
                qp[k] += h;
                qm[k] -= h;
                (mass_matrix(&d, &qp) - mass_matrix(&d, &qm)) / (2.0 * h)
            })
            .collect();
        // (C qd)_k = sum_ij (dM_kj/dq_i - 1/2 dM_ij/dq_k) qd_i qd_j
        let mut cqd = Vector3::zeros();
        for k in 0..3 {
            for i in 0..3 {
                for j in 0..3 {
                    cqd[k] += (dm[i][(k, j)] - 0.5 * dm[k][(i, j)]) * qd[i] * qd[j];
                }
            }
        }
        let got = t.c * qd;
        prop_assert!((got - cqd).norm() <= 1e-6 * got.norm().max(1e-3 * qd.norm_squared()), "{got} vs {cqd}");
    }

    #[test]
    fn mdot_minus_2c_is_skew_symmetric(pose in pose(), qd in pose_rate()) {
        let d = Dynamics::new(Geometry::default_prototype(), uneven_masses()).unwrap();
        let t = d.evaluate(&pose, &qd).unwrap();
        let q = pose.to_vector();
        let h = 1e-6;
        let mdot = (mass_matrix(&d, &(q + qd * h)) - mass_matrix(&d, &(q - qd * h))) / (2.0 * h);
        let s = mdot - 2.0 * t.c;
        let scale = mdot.norm() + t.c.norm() + 1e-9;
        // The central difference takes M at two poses, each rounded to about 100 eps |M|
        // (tens of operations per entry): an error of 100 eps |M| / h in `mdot`, which for a
        // slow motion (small `mdot`) is above 1e-7 of it.
        let rounding = 100.0 * f64::EPSILON * t.m.norm() / h;
        prop_assert!((s + s.transpose()).norm() <= 1e-7 * scale + rounding, "{s}");
    }

    #[test]
    fn forward_and_inverse_dynamics_agree(pose in pose(), qd in pose_rate(), qdd in pose_rate()) {
        let d = model();
        let t = d.evaluate(&pose, &qd).unwrap();
        let tau = t.inverse_dynamics(&(qdd * 10.0)).unwrap();
        let back = t.forward_dynamics(&tau).unwrap();
        prop_assert!((back - qdd * 10.0).norm() <= 1e-10 * (1.0 + qdd.norm() * 10.0));
        // Through slider forces: tau = J^T F.
        let f = mechanism::min_norm(&t.jacobian, &tau).unwrap();
        let back = t.forward_dynamics_from_forces(&f).unwrap();
        prop_assert!((back - qdd * 10.0).norm() <= 1e-9 * (1.0 + qdd.norm() * 10.0));
    }

    #[test]
    fn load_forces_reproduce_the_motion(pose in pose(), qd in pose_rate(), qdd in pose_rate(), f4 in -200.0..200.0f64) {
        let t = model().evaluate(&pose, &qd).unwrap();
        let f = t.load_forces(&qdd, f4).unwrap();
        prop_assert_eq!(f[3], f4);
        let back = t.forward_dynamics_from_forces(&f).unwrap();
        prop_assert!((back - qdd).norm() <= 1e-9 * (1.0 + qdd.norm()));
    }

    #[test]
    fn added_slider_inertia_adds_its_kinetic_energy(pose in pose(), qd in pose_rate()) {
        let d = model();
        let mut t = d.evaluate(&pose, &qd).unwrap();
        let before = t.kinetic_energy();
        let extra = Vector4::new(10.0, 20.0, 30.0, 40.0);
        t.add_slider_inertia(&extra).unwrap();
        let pd = t.slider_velocities();
        let expected = before + 0.5 * (0..4).map(|i| extra[i] * pd[i] * pd[i]).sum::<f64>();
        prop_assert!((t.kinetic_energy() - expected).abs() <= 1e-12 * expected.max(1.0));
    }
}

type State = (Vector3<f64>, Vector3<f64>);

fn rk4(d: &Dynamics, x: &State, h: f64) -> State {
    let f = |(q, qd): &State| -> State {
        let qdd = d
            .forward_dynamics(&Pose::from_vector(q), qd, &Vector3::zeros())
            .unwrap();
        (*qd, qdd)
    };
    let add = |a: &State, k: &State, s: f64| (a.0 + k.0 * s, a.1 + k.1 * s);
    let k1 = f(x);
    let k2 = f(&add(x, &k1, h / 2.0));
    let k3 = f(&add(x, &k2, h / 2.0));
    let k4 = f(&add(x, &k3, h));
    (
        x.0 + (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (h / 6.0),
        x.1 + (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (h / 6.0),
    )
}

/// Unforced motion under gravity (the mechanism falls and its shape swings): T + V stays
/// constant.
#[test]
fn energy_is_conserved_in_unforced_motion() {
    for (d, q0, qd0) in [
        (
            model(),
            Vector3::new(0.02, 0.0, 0.05),
            Vector3::new(0.3, 0.1, 1.0),
        ),
        (
            Dynamics::new(Geometry::default_prototype(), uneven_masses()).unwrap(),
            Vector3::new(-0.04, 0.03, -0.1),
            Vector3::new(-0.2, 0.4, -1.5),
        ),
        (
            model().with_gravity(0.0).unwrap(),
            Vector3::new(0.05, 0.0, 0.0),
            Vector3::new(-0.5, 0.0, 2.0),
        ),
    ] {
        let energy = |x: &State| d.total_energy(&Pose::from_vector(&x.0), &x.1).unwrap();
        let mut x = (q0, qd0);
        let e0 = energy(&x);
        let mut t_max: f64 = 0.0;
        let mut drift: f64 = 0.0;
        let h = 1e-4;
        for _ in 0..3000 {
            x = rk4(&d, &x, h);
            let t = d
                .evaluate(&Pose::from_vector(&x.0), &x.1)
                .unwrap()
                .kinetic_energy();
            t_max = t_max.max(t);
            drift = drift.max((energy(&x) - e0).abs());
        }
        assert!(drift <= 1e-9 * t_max, "drift {drift} J, T up to {t_max} J");
        // The state really moved.
        assert!((x.0 - q0).norm() > 1e-3);
    }
}

#[test]
fn static_load_at_zero_pose() {
    let d = model();
    let t = d.evaluate(&Pose::ZERO, &Vector3::zeros()).unwrap();
    // All masses except the carriage and slider 4 hang on the sliders: 20 kg.
    assert!((t.g[1] - 20.0 * STANDARD_GRAVITY).abs() < 1e-9);
    assert!(t.g[0].abs() < 1e-12);
    // Without gravity G vanishes.
    let t0 = d
        .with_gravity(0.0)
        .unwrap()
        .evaluate(&Pose::ZERO, &Vector3::zeros())
        .unwrap();
    assert_eq!(t0.g, Vector3::zeros());
}
