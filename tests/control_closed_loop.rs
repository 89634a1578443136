//! Closed loops on the exact motor model (eq. 14, the mechanism crate's zero-order-hold
//! discretisation at a 100 us sub-step) with the paper's disturbance `d(t) = 2000 rand`
//! held per 1 ms (seeded ChaCha8), a 2 ms cycle, the one-cycle command delay of the cyclic
//! synchronous modes and the model-based observer, tracking the paper's circle.
//!
//! Run with `--nocapture` to see the table of errors and chattering indices.

use core::f64::consts::PI;

use hilgate::control::{
    ChainController, ChainGains, ChainObserver, ChainReference, ChainState, ControlError,
    ControllerKind, CycleController, CycleInput, CycleSettings, ObserverSettings, ReferenceWindow,
};
use hilgate::trajectory::{self, CircleSpec, MotionLimits, Plan, SegmentLabel, Trajectory};
use mechanism::nalgebra::Vector3;
use mechanism::{Dynamics, Geometry, MassProperties, MotorParams, MotorState, Screw};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CYCLE: f64 = 2e-3;
const SUB_STEPS: u32 = 20; // 100 us
const HOLD_STEPS: u32 = 10; // the disturbance is re-drawn every 1 ms
const AMPLITUDE: f64 = 2000.0;
/// A 17-bit encoder.
const QUANTUM: f64 = 2.0 * PI / 131_072.0;

fn quantize(theta: f64) -> f64 {
    (theta / QUANTUM).round() * QUANTUM
}

/// The exact plant of one chain: eq. 14 with `D = d(t)` entering as in eq. 16 (`b u + D`,
/// i.e. `u + d / b` at the drive input).
struct Plant {
    motor: mechanism::DiscreteMotor,
    b: f64,
    x: MotorState,
    rng: ChaCha8Rng,
    d: f64,
    amplitude: f64,
    sub: u32,
}

impl Plant {
    fn new(theta0: f64, seed: u64) -> Self {
        Self::with_amplitude(theta0, seed, AMPLITUDE)
    }

    fn with_amplitude(theta0: f64, seed: u64, amplitude: f64) -> Self {
        let params = MotorParams::paper();
        Self {
            motor: params
                .discretize(CYCLE / f64::from(SUB_STEPS))
                .expect("discretize"),
            b: params.b().expect("b"),
            x: MotorState {
                theta: theta0,
                omega: 0.0,
                current: 0.0,
            },
            rng: ChaCha8Rng::seed_from_u64(seed),
            d: 0.0,
            amplitude,
            sub: 0,
        }
    }

    /// One cycle with the command `u` held.
    fn advance(&mut self, u: f64) {
        for _ in 0..SUB_STEPS {
            if self.sub.is_multiple_of(HOLD_STEPS) {
                self.d = self.amplitude * self.rng.random::<f64>();
            }
            self.sub += 1;
            self.motor
                .step(&mut self.x, u + self.d / self.b, 0.0)
                .expect("plant step");
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Metrics {
    /// Slider error of the evaluation window (m).
    max: f64,
    rms: f64,
    /// Over the whole run.
    max_all: f64,
    /// Total variation of u per second over the window.
    tv_u: f64,
    /// Total variation of `u - u_ff` per second (the feed-forward's own variation removed).
    tv_fb: f64,
    /// Peak |u|.
    u_peak: f64,
}

fn circle_plan() -> Plan {
    trajectory::circle(
        &Geometry::default_prototype(),
        &MotionLimits::default(),
        &CircleSpec::paper(),
    )
    .expect("plan")
}

/// The evaluation window: from 2 s to the end of the full-speed circle.
fn window(plan: &Plan) -> (f64, f64) {
    let seg = plan
        .segments()
        .iter()
        .find(|s| s.label == SegmentLabel::Circle)
        .expect("circle segment");
    (2.0, seg.t0 + seg.duration)
}

struct Options {
    kind: ControllerKind,
    gains: ChainGains,
    observer: ObserverSettings,
    hold_compensation: bool,
    use_velocity: bool,
    disturbance_feedforward: bool,
    seed: u64,
    amplitude: f64,
    quantize: bool,
}

impl Options {
    fn new(kind: ControllerKind) -> Self {
        Self {
            kind,
            gains: ChainGains::paper(),
            observer: ObserverSettings::default(),
            hold_compensation: true,
            use_velocity: false,
            disturbance_feedforward: true,
            seed: 1,
            amplitude: AMPLITUDE,
            quantize: true,
        }
    }
}

/// Chain 1 alone on the circle (`theta_d` of slider 1 by inverse kinematics).
fn single_chain(opts: &Options) -> Metrics {
    let geometry = Geometry::default_prototype();
    let motor = MotorParams::paper();
    let plan = circle_plan();
    let (w0, w1) = window(&plan);
    let to_angle = 2.0 * PI / geometry.pitch;
    let reference = |t: f64| {
        let s = trajectory::slider_jets(&geometry, &plan.sample(t))
            .expect("ik")
            .slider(0);
        ChainReference {
            theta: s[0] * to_angle,
            omega: s[1] * to_angle,
            alpha: s[2] * to_angle,
            jerk: s[3] * to_angle,
        }
    };
    let mut ctl = ChainController::new(opts.kind, opts.gains, &motor, CYCLE).expect("law");
    let mut obs = ChainObserver::new(&motor, CYCLE, &opts.observer).expect("observer");
    let mut plant = Plant::with_amplitude(reference(0.0).theta, opts.seed, opts.amplitude);
    let mut m = Metrics::default();
    let (mut sum2, mut n) = (0.0, 0u32);
    let (mut u_prev, mut fb_prev): (Option<f64>, Option<f64>) = (None, None);
    let mut applied = 0.0;
    let cycles = (plan.duration() / CYCLE).ceil() as u32;
    for k in 0..cycles {
        let t = f64::from(k) * CYCLE;
        let err = (plant.x.theta - reference(t).theta) / to_angle;
        let est = obs.update(
            if opts.quantize {
                quantize(plant.x.theta)
            } else {
                plant.x.theta
            },
            opts.use_velocity.then_some(plant.x.omega),
            applied,
        );
        let r = reference(t + CYCLE);
        let corr = if opts.hold_compensation && opts.kind != ControllerKind::Paper {
            ctl.feedforward(&reference(t + 1.5 * CYCLE)) - ctl.feedforward(&r)
        } else {
            0.0
        };
        let state = ChainState {
            theta: est.theta,
            omega: est.omega,
            alpha: est.alpha,
            disturbance: if opts.disturbance_feedforward {
                est.disturbance
            } else {
                0.0
            },
        };
        let out = ctl.update(&state, &r, corr).expect("finite");
        assert!(out.u.is_finite());
        m.max_all = m.max_all.max(err.abs());
        if t >= w0 && t <= w1 {
            m.max = m.max.max(err.abs());
            sum2 += err * err;
            n += 1;
            let fb = out.u - out.u_ff - corr;
            if let (Some(up), Some(fp)) = (u_prev, fb_prev) {
                m.tv_u += (out.u - up).abs();
                m.tv_fb += (fb - fp).abs();
            }
            u_prev = Some(out.u);
            fb_prev = Some(fb);
            m.u_peak = m.u_peak.max(out.u.abs());
        }
        // Over [t_k, t_{k+1}] the previous command is in effect; u_k takes effect at t_{k+1}.
        plant.advance(applied);
        applied = out.u;
    }
    m.rms = (sum2 / f64::from(n)).sqrt();
    m.tv_u /= w1 - w0;
    m.tv_fb /= w1 - w0;
    m
}

fn show(name: &str, m: &Metrics) {
    println!(
        "{name:<28} max {:>10.3} um  rms {:>10.3} um  (whole run max {:>10.3} um)  \
         TV(u) {:>9.1}/s  TV(u-u_ff) {:>9.2}/s  |u|max {:>7.1}",
        m.max * 1e6,
        m.rms * 1e6,
        m.max_all * 1e6,
        m.tv_u,
        m.tv_fb,
        m.u_peak
    );
}

#[test]
fn single_chain_all_laws() {
    println!("chain 1 on the circle, window 2 s .. end of the full-speed revolutions, seed 1:");
    let mut results = Vec::new();
    for kind in ControllerKind::ALL {
        let m = single_chain(&Options::new(kind));
        show(kind.name(), &m);
        results.push((kind, m));
    }
    let get = |k| {
        results
            .iter()
            .find(|(kk, _)| *kk == k)
            .map(|(_, m)| *m)
            .unwrap()
    };
    let bio = get(ControllerKind::Bio);
    // Micrometre tracking of the slider on the circle after 2 s.
    assert!(bio.max < 2e-6, "bio max slider error {} um", bio.max * 1e6);
    assert!(bio.rms < 1e-6, "bio rms slider error {} um", bio.rms * 1e6);
    // The printed law cannot follow at all; PD lags by a fraction of a millimetre.
    assert!(get(ControllerKind::Paper).max > 1e-2);
    assert!(get(ControllerKind::Pd).max > 1e-4);
    // Chattering and tracking, bio against smc, over several disturbance seeds.
    for seed in 1..=3 {
        let bio = single_chain(&Options {
            seed,
            ..Options::new(ControllerKind::Bio)
        });
        let smc = single_chain(&Options {
            seed,
            ..Options::new(ControllerKind::Smc)
        });
        println!(
            "seed {seed}: chattering bio {:.2}/s vs smc {:.2}/s ({:.0} % lower); rms {:.3} vs \
             {:.3} um; max {:.3} vs {:.3} um",
            bio.tv_fb,
            smc.tv_fb,
            100.0 * (1.0 - bio.tv_fb / smc.tv_fb),
            bio.rms * 1e6,
            smc.rms * 1e6,
            bio.max * 1e6,
            smc.max * 1e6
        );
        assert!(
            bio.tv_fb <= 0.7 * smc.tv_fb,
            "seed {seed}: {} vs {}",
            bio.tv_fb,
            smc.tv_fb
        );
        assert!(
            bio.rms <= smc.rms,
            "seed {seed}: rms {} vs {}",
            bio.rms,
            smc.rms
        );
        // The peak error is the same within a few per cent (both are set by the sampling).
        assert!(
            bio.max <= 1.05 * smc.max,
            "seed {seed}: max {} vs {}",
            bio.max,
            smc.max
        );
    }
}

/// What each design choice contributes (printed; the assertions are on the default).
#[test]
fn single_chain_variants() {
    let bio = |f: &dyn Fn(&mut Options)| {
        let mut o = Options::new(ControllerKind::Bio);
        f(&mut o);
        single_chain(&o)
    };
    let base = bio(&|_| {});
    show("bio (default)", &base);
    let no_hold = bio(&|o| o.hold_compensation = false);
    show("bio, no hold compensation", &no_hold);
    show("bio, measured velocity", &bio(&|o| o.use_velocity = true));
    show(
        "bio, observer without D",
        &bio(&|o| o.observer.estimate_disturbance = false),
    );
    show(
        "bio, no D feed-forward",
        &bio(&|o| o.disturbance_feedforward = false),
    );
    show("bio, gamma = h^2/4", &bio(&|o| o.gains.gamma = 90_000.0));
    let clean = bio(&|o| {
        o.amplitude = 0.0;
        o.quantize = false;
    });
    show("bio, no disturbance", &clean);
    show(
        "smc, no hold compensation",
        &single_chain(&Options {
            hold_compensation: false,
            ..Options::new(ControllerKind::Smc)
        }),
    );
    // The hold compensation is what brings the error from tens of micrometres to below one.
    assert!(no_hold.rms > 10.0 * base.rms);
    // What is left is the sampled-data error of the law, not the disturbance.
    assert!((clean.rms - base.rms).abs() < 0.1 * base.rms);
}

/// Three chains through the [`CycleController`] (three independent exact motors, separate
/// disturbance streams), pose error by forward kinematics of the three sliders.
fn three_chains(kind: ControllerKind) -> (Result<(), ControlError>, Vector3<f64>, f64) {
    let geometry = Geometry::default_prototype();
    let motor = MotorParams::paper();
    let dynamics = Dynamics::new(geometry, MassProperties::default()).expect("dynamics");
    let plan = circle_plan();
    let (w0, w1) = window(&plan);
    let mut settings = CycleSettings::from_config(&hilgate_config::load_default().unwrap());
    settings.kind = kind;
    let mut ctl = CycleController::new(dynamics, motor, Screw::default(), settings).unwrap();
    let to_angle = 2.0 * PI / geometry.pitch;
    let th0 = trajectory::slider_jets(&geometry, &plan.sample(0.0))
        .unwrap()
        .motor_angles(geometry.pitch);
    let mut plants: Vec<Plant> = (0..3)
        .map(|i| Plant::new(th0.z[i], 10 + i as u64))
        .collect();
    let mut applied = [0.0; 3];
    let mut max_pose = Vector3::zeros();
    let mut max_slider = 0.0f64;
    let (mut peak_torque, mut peak_f4, mut peak_force_torque) = (0.0f64, 0.0f64, 0.0f64);
    let mut saturated = 0u32;
    let cycles = (plan.duration() / CYCLE).ceil() as u32;
    for k in 0..cycles {
        let t = f64::from(k) * CYCLE;
        let theta = [plants[0].x.theta, plants[1].x.theta, plants[2].x.theta];
        if t >= w0 && t <= w1 {
            let z = Vector3::new(theta[0], theta[1], theta[2]) / to_angle;
            let pose = geometry.forward_kinematics(&z).expect("fk");
            let err = pose.to_vector() - plan.sample(t).q;
            for i in 0..3 {
                max_pose[i] = f64::max(max_pose[i], err[i].abs());
            }
            let zd = trajectory::slider_jets(&geometry, &plan.sample(t)).unwrap();
            for i in 0..3 {
                max_slider = max_slider.max((z[i] - zd.z[i]).abs());
            }
        }
        let input = CycleInput {
            theta: theta.map(quantize),
            omega: None,
            torque_nm: None,
            missing: [false; 3],
        };
        let window = ReferenceWindow::sample(&plan, t + CYCLE, CYCLE);
        let u = match ctl.step(&input, &window) {
            Ok(out) => {
                peak_torque = peak_torque.max(out.chain4.torque_nm.abs());
                peak_f4 = peak_f4.max(out.chain4.force_n.abs());
                peak_force_torque = peak_force_torque.max(out.chain4.force_torque_nm.abs());
                saturated += u32::from(out.chain4.saturated);
                out.u
            }
            Err(e) => {
                println!("{}: stopped at t = {t:.3} s: {e}", kind.name());
                return (Err(e), max_pose, max_slider);
            }
        };
        for (p, a) in plants.iter_mut().zip(applied) {
            p.advance(a);
        }
        applied = u;
    }
    println!(
        "{}: chain 4 peak torque {peak_torque:.1} N m (of which f4: {peak_force_torque:.3} N m), \
         peak |f4| {peak_f4:.1} N, per-mille target saturated in {saturated} of {cycles} cycles",
        kind.name()
    );
    (Ok(()), max_pose, max_slider)
}

#[test]
fn three_chains_track_the_circle_through_the_cycle_controller() {
    // Bounds 2x (rounded up) what was measured, per law and axis: pose y, z [m], beta [deg],
    // slider [m]. bio: y 0.586 um, z 0.742 um, beta 1.35e-4 deg, slider 0.781 um; smc: y
    // 0.925 um, z 0.705 um, beta 2.61e-4 deg, slider 0.756 um.
    let bounds = |kind| match kind {
        ControllerKind::Bio => Some(([1.2e-6, 1.5e-6, 2.7e-4], 1.6e-6)),
        ControllerKind::Smc => Some(([1.9e-6, 1.5e-6, 5.3e-4], 1.6e-6)),
        _ => None,
    };
    let check = |kind: ControllerKind, pose: Vector3<f64>, slider: f64| {
        let Some(([y, z, beta_deg], max_slider)) = bounds(kind) else {
            return;
        };
        let name = kind.name();
        assert!(pose[0] < y, "{name}: max pose error y {} um", pose[0] * 1e6);
        assert!(pose[1] < z, "{name}: max pose error z {} um", pose[1] * 1e6);
        let beta = pose[2].to_degrees();
        assert!(beta < beta_deg, "{name}: max beta error {beta:.2e} deg");
        assert!(
            slider < max_slider,
            "{name}: max slider error {} um",
            slider * 1e6
        );
    };
    for kind in [ControllerKind::Smc, ControllerKind::Pd] {
        let (result, pose, slider) = three_chains(kind);
        println!(
            "{}, 3 chains: {result:?}, max pose error y {:.3} um, z {:.3} um, beta {:.2e} deg; \
             max slider error {:.3} um",
            kind.name(),
            pose[0] * 1e6,
            pose[1] * 1e6,
            pose[2].to_degrees(),
            slider * 1e6
        );
        if kind == ControllerKind::Smc {
            result.expect("smc: no fault");
            check(kind, pose, slider);
        }
    }
    let (result, pose, slider) = three_chains(ControllerKind::Bio);
    println!(
        "bio, 3 chains: max pose error y {:.3} um, z {:.3} um, beta {:.2e} deg; max slider \
         error {:.3} um",
        pose[0] * 1e6,
        pose[1] * 1e6,
        pose[2].to_degrees(),
        slider * 1e6
    );
    result.expect("no fault");
    check(ControllerKind::Bio, pose, slider);
}

/// The printed law (eq. 35/40) cannot track; the cycle controller stops it with a typed
/// following error, never with NaN.
#[test]
fn paper_law_is_stopped_by_the_following_error_limit() {
    let (result, _, _) = three_chains(ControllerKind::Paper);
    println!("paper, 3 chains: {result:?}");
    match result {
        Err(ControlError::FollowingError {
            chain,
            error_m,
            limit_m,
        }) => {
            assert!((1..=3).contains(&chain));
            assert!(error_m.abs() > limit_m && error_m.is_finite());
        }
        other => panic!("expected a following error, got {other:?}"),
    }
}
