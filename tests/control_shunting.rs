//! Properties of the shunting neuron (eq. 39) and the laws' outputs.

use hilgate::control::{
    ChainController, ChainGains, ChainReference, ChainState, ControllerKind, PaperFilter,
    ShuntingNeuron, ShuntingParams,
};
use mechanism::MotorParams;
use proptest::prelude::*;

fn input() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e3..1e3f64,
        -1e12..1e12f64,
        Just(0.0),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::NAN),
        Just(f64::MAX),
        Just(-f64::MAX),
    ]
}

proptest! {
    /// The activity stays in `[-D, B]` for any parameters, any input sequence and any step.
    #[test]
    fn neuron_stays_within_its_bounds(
        a in 0.0..1e4f64,
        b in 1e-3..1e4f64,
        d in 1e-3..1e4f64,
        steps in proptest::collection::vec((input(), 0.0..10.0f64), 1..200),
    ) {
        let mut n = ShuntingNeuron::new(ShuntingParams { a, b, d }).unwrap();
        for (s, dt) in steps {
            let x = n.step(s, dt);
            prop_assert!(x.is_finite());
            prop_assert!((-d..=b).contains(&x), "x = {x} outside [{}, {b}]", -d);
            prop_assert!(n.output() <= 1.0 && n.output() >= -d / b);
        }
    }

    /// The exact update agrees with the continuous equation: for a held input the state moves
    /// monotonically towards `c(s) / (A + |s|)`.
    #[test]
    fn neuron_moves_towards_its_equilibrium(
        s in -1e3..1e3f64,
        x0 in -14.0..14.0f64,
        dt in 1e-6..1.0f64,
    ) {
        let p = ShuntingParams::PAPER;
        let mut n = ShuntingNeuron::new(p).unwrap();
        // Bring the neuron to x0 first (equilibrium of a constant input).
        let target = x0;
        let s0 = if target >= 0.0 { p.a * target / (p.b - target) } else { p.a * target / (p.d + target) };
        for _ in 0..200 { n.step(s0, 1.0); }
        let start = n.state();
        let eq = (p.b * s.max(0.0) - p.d * (-s).max(0.0)) / (p.a + s.abs());
        let x = n.step(s, dt);
        prop_assert!((x - eq).abs() <= (start - eq).abs() + 1e-12);
        prop_assert!((x - start) * (eq - start) >= -1e-12);
    }

    /// The printed filter (eq. 40 literal) stays finite and bounded for any command.
    #[test]
    fn paper_filter_is_bounded(steps in proptest::collection::vec(input(), 1..200)) {
        let mut f = PaperFilter::new(ShuntingParams::PAPER);
        for u in steps {
            let y = f.step(u, 2e-3);
            prop_assert!(y.is_finite() && (-1e-9..=15.0 + 1e-9).contains(&y), "{y}");
        }
    }

    /// Every law returns a finite, limited command for finite inputs, however large.
    #[test]
    fn laws_never_return_nan(
        kind in prop_oneof![
            Just(ControllerKind::Bio),
            Just(ControllerKind::Smc),
            Just(ControllerKind::Paper),
            Just(ControllerKind::Pd),
        ],
        states in proptest::collection::vec(
            (-1e9..1e9f64, -1e9..1e9f64, -1e9..1e9f64, -1e9..1e9f64), 1..50),
    ) {
        let gains = ChainGains::paper();
        let mut c = ChainController::new(kind, gains, &MotorParams::paper(), 2e-3).unwrap();
        for (th, w, al, r) in states {
            let x = ChainState { theta: th, omega: w, alpha: al, disturbance: 0.0 };
            let reference = ChainReference { theta: r, omega: 0.0, alpha: 0.0, jerk: 0.0 };
            let out = c.update(&x, &reference, 0.0).unwrap();
            prop_assert!(out.u.is_finite() && out.u.abs() <= gains.u_limit);
            prop_assert!(out.dhat.is_finite() && out.dhat.abs() <= gains.dhat_limit);
            prop_assert!(out.u_law.is_finite() && out.s.is_finite());
        }
    }
}
