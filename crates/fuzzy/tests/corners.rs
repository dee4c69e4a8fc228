//! Hand-worked cases at membership corners and shoulders, on the engine and the
//! tuner, plus the defined behaviours (clamp, refuse, default, NaN).

mod common;
use common::*;
use fuzzy::{
    Connective, Consequent, EvalError, FuzzyError, FuzzySystem, Hedges, Input, Output, Premise,
    RangePolicy, SNorm, Shape, SystemRule, TNorm,
};
#[allow(unused_imports)]
use fuzzy_interchange::{SystemFile, TunerToml};

const INF: f64 = f64::INFINITY;

#[test]
fn trapezoid_corners_and_shoulders() {
    let t = Membership::Trapezoid {
        a: -1.0,
        b: 0.0,
        c: 1.0,
        d: 3.0,
    };
    for (x, want) in [
        (-2.0, 0.0),
        (-1.0, 0.0),
        (-0.5, 0.5),
        (0.0, 1.0),
        (0.5, 1.0),
        (1.0, 1.0),
        (2.0, 0.5),
        (2.5, 0.25),
        (3.0, 0.0),
        (9.0, 0.0),
    ] {
        assert_eq!(t.degree(x), want, "x = {x}");
    }
    // Vertical edges belong to the plateau.
    let v = Membership::Trapezoid {
        a: 0.0,
        b: 0.0,
        c: 1.0,
        d: 1.0,
    };
    for (x, want) in [(-1e-12, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0 + 1e-12, 0.0)] {
        assert_eq!(v.degree(x), want, "x = {x}");
    }
    // Open shoulders.
    let left = Membership::Trapezoid {
        a: -INF,
        b: -INF,
        c: -0.4,
        d: -0.1,
    };
    for (x, want) in [
        (-1e300, 1.0),
        (-0.4, 1.0),
        (-0.25, 0.5),
        (-0.1, 0.0),
        (0.0, 0.0),
    ] {
        assert!(
            (left.degree(x) - want).abs() < 1e-15,
            "x = {x}: {}",
            left.degree(x)
        );
    }
    let right = Membership::Trapezoid {
        a: 0.1,
        b: 0.4,
        c: INF,
        d: INF,
    };
    for (x, want) in [
        (0.0, 0.0),
        (0.1, 0.0),
        (0.25, 0.5),
        (0.4, 1.0),
        (1e300, 1.0),
    ] {
        assert!(
            (right.degree(x) - want).abs() < 1e-15,
            "x = {x}: {}",
            right.degree(x)
        );
    }
    let tri = Membership::Triangle {
        a: 0.0,
        b: 1.0,
        c: 3.0,
    };
    for (x, want) in [(0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (2.0, 0.5), (3.0, 0.0)] {
        assert_eq!(tri.degree(x), want, "x = {x}");
    }
    let g = Membership::Gaussian {
        mean: 1.0,
        sigma: 2.0,
    };
    assert_eq!(g.degree(1.0), 1.0);
    assert!((g.degree(3.0) - (-0.5f64).exp()).abs() < 1e-15);
    let b = Membership::Bell {
        center: 0.0,
        width: 2.0,
        slope: 3.0,
    };
    assert_eq!(b.degree(0.0), 1.0);
    assert!((b.degree(2.0) - 0.5).abs() < 1e-15);
    assert!((b.degree(-4.0) - 1.0 / 65.0).abs() < 1e-15);
}

#[test]
fn invalid_memberships_are_refused() {
    use fuzzy::MembershipError as E;
    let bad = [
        (
            Membership::Trapezoid {
                a: 0.0,
                b: 2.0,
                c: 1.0,
                d: 3.0,
            },
            E::CornersOutOfOrder,
        ),
        (
            Membership::Trapezoid {
                a: -INF,
                b: 0.0,
                c: 1.0,
                d: 2.0,
            },
            E::InfiniteCorner,
        ),
        (
            Membership::Trapezoid {
                a: 0.0,
                b: 1.0,
                c: 2.0,
                d: INF,
            },
            E::InfiniteCorner,
        ),
        (
            Membership::Trapezoid {
                a: 0.0,
                b: f64::NAN,
                c: 2.0,
                d: 3.0,
            },
            E::NotANumber,
        ),
        (
            Membership::Triangle {
                a: 0.0,
                b: -1.0,
                c: 2.0,
            },
            E::CornersOutOfOrder,
        ),
        (
            Membership::Gaussian {
                mean: 0.0,
                sigma: 0.0,
            },
            E::NonPositiveWidth,
        ),
        (
            Membership::Bell {
                center: 0.0,
                width: 1.0,
                slope: -1.0,
            },
            E::NonPositiveWidth,
        ),
    ];
    for (m, want) in bad {
        assert_eq!(m.validate(), Err(want), "{m:?}");
    }
}

/// The tuner's system through the general evaluator (no grid).
fn tuner_engine() -> System {
    System::from_toml_str(TUNER_TOML).unwrap()
}

/// x = [position, velocity, |torque|] on the normalised universes, through
/// the tuner's system (its compiled grid), and the same system through the
/// general evaluator: both must agree (to rounding).
fn f(x: [f64; 3]) -> f64 {
    let t = fuzzy::Tuner::from_toml_str(TUNER_TOML).unwrap();
    assert!(t.core().uses_grid());
    let mut ws = t.core().workspace();
    let y = t.core().evaluate(&x, &mut ws).unwrap();
    // The two sum in different orders: equal to rounding.
    let general = tuner_engine().evaluate_one(&x).unwrap();
    assert!((y - general).abs() < 1e-14, "at {x:?}: {y} vs {general}");
    y
}

#[test]
fn tuner_hand_worked_cases() {
    // Position 0.25: Z = (0.4 - 0.25) / 0.3 = 0.5, P = (0.25 - 0.1) / 0.3 = 0.5.
    // Velocity 0 (S = 1), torque 0.05 (S = 1): rules (P,S,S) = Small 0.33 and
    // (Z,S,S) = Medium 0.67, weights 0.5 each: F = 0.5.
    assert!((f([0.25, 0.0, 0.05]) - 0.5).abs() < 1e-12);
    // Position 0.7 (P), velocity -0.6 (NL 0.5, NM 0.5), torque 0.25 (S 0.5, M 0.5):
    // (P,NL,S) Large, (P,NM,S) Small, (P,NL,M) Large, (P,NM,M) Large, each 0.25:
    // F = (1 + 0.33 + 1 + 1) / 4 = 0.8325.
    assert!((f([0.7, -0.6, 0.25]) - 0.8325).abs() < 1e-12);
    // On a shoulder far out: position -5 clamps to -1 (N), velocity 5 clamps to 1 (L),
    // torque 3 clamps to 1 (L): Table 3 row L column L = Zero.
    assert_eq!(f([-5.0, 5.0, 3.0]), 0.0);
    // Exactly at corners: position -0.1 is Z = 1 (N's foot, Z's shoulder);
    // velocity 0.25 is M = 1 (S's foot); torque 0.35 is M = 1: Table 2 (M, M) = Small.
    assert_eq!(f([-0.1, 0.25, 0.35]), 0.33);
}

#[test]
fn tuner_window_scales_and_torque_magnitude() {
    let mut t = fuzzy::Tuner::from_toml_str(TUNER_TOML).unwrap();
    let s = *t.core().settings();
    assert_eq!(s.window_samples, 5);
    assert!(matches!(
        t.output(),
        Err(FuzzyError::EmptyWindow { leg_number: 1 })
    ));
    // Five samples whose means are 0.25 s_q, 0, 0.05 s_tau: the first hand case.
    let samples = [0.1, 0.2, 0.3, 0.4, 0.25];
    for k in samples {
        t.push(
            k * s.position_scale_m,
            (k - 0.25) * s.velocity_scale_m_per_s,
            (k - 0.2) * s.torque_scale_n,
        )
        .unwrap();
    }
    let x = t.normalised_inputs().unwrap();
    assert!(
        (x[0] - 0.25).abs() < 1e-15 && x[1].abs() < 1e-15 && (x[2] - 0.05).abs() < 1e-15,
        "{x:?}"
    );
    assert!((t.output().unwrap() - 0.5).abs() < 1e-12);
    // Torque error enters by magnitude: the same window with the torque sign flipped.
    let mut u = fuzzy::Tuner::from_toml_str(TUNER_TOML).unwrap();
    for k in samples {
        u.push(
            k * s.position_scale_m,
            (k - 0.25) * s.velocity_scale_m_per_s,
            -(k - 0.2) * s.torque_scale_n,
        )
        .unwrap();
    }
    assert_eq!(u.output().unwrap(), t.output().unwrap());
    // The window forgets: five more samples of the second hand case.
    for _ in 0..5 {
        t.push(
            0.7 * s.position_scale_m,
            -0.6 * s.velocity_scale_m_per_s,
            0.25 * s.torque_scale_n,
        )
        .unwrap();
    }
    assert!((t.output().unwrap() - 0.8325).abs() < 1e-12);
    // A NaN sample is refused and not stored.
    let before = t.output().unwrap();
    assert!(matches!(
        t.push(f64::NAN, 0.0, 0.0),
        Err(FuzzyError::NonFiniteSample {
            quantity: fuzzy::TunerQuantity::Position,
            ..
        })
    ));
    assert!(t.push(0.0, 0.0, f64::INFINITY).is_err());
    assert_eq!(t.output().unwrap(), before);
    assert_eq!(t.window().len(), 5);
}

/// A two-input system: `a` clamps, `b` refuses; one rule (weight 0.5) on
/// `a is lo and b is hi`, a linear consequent, minimum, weighted sum.
/// A system's parts: inputs, outputs, rules.
type Parts = (Vec<Input>, Vec<Output>, Vec<SystemRule>);

fn two_inputs() -> Parts {
    let input = |name: &str, policy, term: &str, shape| Input {
        name: name.into(),
        range: (0.0, 1.0),
        policy,
        terms: vec![(term.into(), shape)],
    };
    let inputs = vec![
        input(
            "a",
            RangePolicy::Clamp,
            "lo",
            Shape::Triangle {
                a: 0.0,
                b: 0.0,
                c: 0.5,
            },
        ),
        input(
            "b",
            RangePolicy::Refuse,
            "hi",
            Shape::Triangle {
                a: 0.5,
                b: 1.0,
                c: 1.0,
            },
        ),
    ];
    let outputs = vec![Output {
        name: "y".into(),
        range: (-1.0, 1.0),
        default: -0.25,
        clamp: false,
        terms: vec![("lin".into(), Consequent::Linear(vec![2.0, 1.0], 0.5))],
    }];
    let premise = Some(Premise {
        term: 0,
        negated: false,
        hedges: Hedges::NONE,
    });
    let rules = vec![SystemRule {
        premises: vec![premise, premise],
        conclusions: vec![Some(0)],
        conclusion_hedges: Vec::new(),
        output_premises: Vec::new(),
        weight: 0.5,
        connective: Connective::And,
    }];
    (inputs, outputs, rules)
}

fn two_input_system((inputs, outputs, rules): Parts) -> Result<FuzzySystem, fuzzy::InvalidSystem> {
    FuzzySystem::new(
        "t",
        TNorm::Minimum,
        SNorm::Maximum,
        Defuzzifier::WeightedSum,
        inputs,
        outputs,
        rules,
    )
}

#[test]
fn out_of_range_clamp_refuse_and_default() {
    let e = System::new(two_input_system(two_inputs()).unwrap());
    // a = 0.1: lo = 0.8; b = 0.9: hi = 0.8; min = 0.8, weight 0.5: w = 0.4.
    // Weighted sum: 0.4 * (2 * 0.1 + 0.9 + 0.5) = 0.64.
    assert!((e.evaluate_one(&[0.1, 0.9]).unwrap() - 0.64).abs() < 1e-15);
    // a = -3 clamps to 0: lo = 1, w = 0.5 * min(1, 0.8) = 0.4, y = 0 + 0.9 + 0.5.
    assert!((e.evaluate_one(&[-3.0, 0.9]).unwrap() - 0.56).abs() < 1e-15);
    // b out of range is refused, with the variable's index.
    match e.evaluate_one(&[0.1, 1.5]) {
        Err(EvalError::OutOfRange { input, value }) => {
            assert_eq!(input, 1);
            assert_eq!(value, 1.5);
        }
        other => panic!("{other:?}"),
    }
    // No rule fires (a = 0.7: lo = 0): the default.
    assert_eq!(e.evaluate_one(&[0.7, 0.9]).unwrap(), -0.25);
}

#[test]
fn builder_refuses_bad_systems() {
    let refused = |edit: &dyn Fn(&mut Parts), words: &str| {
        let mut parts = two_inputs();
        edit(&mut parts);
        let err = two_input_system(parts).expect_err(words).0;
        assert!(err.contains(words), "`{words}` missing from: {err}");
    };
    two_input_system(two_inputs()).unwrap();
    refused(&|p| p.0[1].name = "a".into(), "duplicate name `a`");
    refused(&|p| p.1[0].name = "b".into(), "duplicate name `b`");
    refused(&|p| p.0[0].range = (1.0, 0.0), "min <= max");
    refused(
        &|p| {
            p.0[0].terms[0].1 = Shape::Triangle {
                a: 0.5,
                b: 0.0,
                c: 1.0,
            }
        },
        "out of order",
    );
    refused(
        &|p| p.1[0].terms[0].1 = Consequent::Linear(vec![1.0], 0.0),
        "one coefficient per input",
    );
    refused(
        &|p| p.1[0].terms[0].1 = Consequent::Constant(f64::NAN),
        "finite values",
    );
    refused(
        &|p| {
            p.1[0].terms[0].1 = Consequent::Set(Shape::Ramp {
                start: 0.0,
                end: 1.0,
            })
        },
        "a fuzzy set in a Takagi-Sugeno system",
    );
    refused(&|p| p.2[0].weight = 1.5, "weight must be in [0, 1]");
    refused(
        &|p| p.2[0].premises = vec![None, None],
        "at least one premise",
    );
    refused(
        &|p| p.2[0].conclusions = vec![None],
        "at least one conclusion",
    );
    refused(
        &|p| p.2[0].premises.pop().map(drop).unwrap_or(()),
        "one entry per input",
    );
    refused(
        &|p| {
            if let Some(q) = p.2[0].premises[1].as_mut() {
                q.term = 3;
            }
        },
        "input `b` has no term 4",
    );
}

#[test]
fn tuner_output_stays_within_the_singletons() {
    let e = tuner_engine();
    let (lo, hi) = (0.0, 1.0); // Zero and Large
    let mut rng = Rng::new(99);
    for _ in 0..200_000 {
        let x = [
            rng.range(-1.5, 1.5),
            rng.range(-1.5, 1.5),
            rng.range(-0.2, 1.5),
        ];
        let y = e.evaluate_one(&x).unwrap();
        assert!(y >= lo - 1e-15 && y <= hi + 1e-15, "F = {y} at {x:?}");
    }
    // The tuner itself, with raw physical errors of any size and sign.
    let mut t = fuzzy::SixLegTuner::from_toml_str(TUNER_TOML).unwrap();
    for _ in 0..20_000 {
        let leg = rng.below(6);
        let big = 10f64.powf(rng.range(-6.0, 6.0));
        t.push(
            leg,
            rng.range(-1.0, 1.0) * big,
            rng.range(-1.0, 1.0) * big,
            rng.range(-1.0, 1.0) * big * 1e4,
        )
        .unwrap();
        let f = t.output(leg).unwrap();
        assert!((0.0..=1.0).contains(&f), "leg {leg}: F = {f}");
    }
}

/// Along fine lines through the input space the output moves no more than its
/// Lipschitz bound allows: sum_i max|mu'_i| |dx_i| (ymax - ymin). With the
/// memberships summing to one on each input (and every cell of the grid
/// holding a rule) this bound holds; a gap between two sets, where the total
/// firing strength drops to zero and the default takes over, or a mis-ordered
/// corner would jump far beyond it.
#[test]
fn tuner_output_is_continuous() {
    let e = tuner_engine();
    // Steepest edge per input: position 1/0.3, velocity 1/0.15, torque 1/0.2.
    let slope = [1.0 / 0.3, 1.0 / 0.15, 1.0 / 0.2];
    let mut rng = Rng::new(2024);
    let steps = 20_000;
    for line in 0..20 {
        let (from, to) = if line == 0 {
            ([-1.2, -1.2, -0.1], [1.2, 1.2, 1.2])
        } else {
            (
                [
                    rng.range(-1.2, 1.2),
                    rng.range(-1.2, 1.2),
                    rng.range(-0.1, 1.1),
                ],
                [
                    rng.range(-1.2, 1.2),
                    rng.range(-1.2, 1.2),
                    rng.range(-0.1, 1.1),
                ],
            )
        };
        let at = |s: f64| [0, 1, 2].map(|i| from[i] + s * (to[i] - from[i]));
        let bound: f64 = (0..3)
            .map(|i| slope[i] * (to[i] - from[i]).abs() / steps as f64)
            .sum::<f64>()
            * 1.0
            + 1e-12;
        let mut prev = e.evaluate_one(&at(0.0)).unwrap();
        let mut worst: f64 = 0.0;
        for k in 1..=steps {
            let y = e.evaluate_one(&at(k as f64 / steps as f64)).unwrap();
            worst = worst.max((y - prev).abs() / bound);
            prev = y;
        }
        assert!(
            worst <= 1.0,
            "line {line}: a step moved F by {worst} x its Lipschitz bound"
        );
    }
}

#[test]
fn six_leg_tuner_equals_six_tuners_and_push_all_is_atomic() {
    let mut six = fuzzy::SixLegTuner::from_toml_str(TUNER_TOML).unwrap();
    let mut one: Vec<fuzzy::Tuner> = (0..6)
        .map(|_| fuzzy::Tuner::from_toml_str(TUNER_TOML).unwrap())
        .collect();
    let mut rng = Rng::new(5);
    for _ in 0..200 {
        let p: [f64; 6] = std::array::from_fn(|_| rng.range(-0.03, 0.03));
        let v: [f64; 6] = std::array::from_fn(|_| rng.range(-0.15, 0.15));
        let t: [f64; 6] = std::array::from_fn(|_| rng.range(-3000.0, 3000.0));
        six.push_all(&p, &v, &t).unwrap();
        for leg in 0..6 {
            one[leg].push(p[leg], v[leg], t[leg]).unwrap();
        }
        let f = six.outputs().unwrap();
        for leg in 0..6 {
            assert_eq!(f[leg], one[leg].output().unwrap(), "leg {}", leg + 1);
        }
    }
    let before = six.outputs().unwrap();
    let mut v = [0.0; 6];
    v[3] = f64::NAN;
    match six.push_all(&[0.01; 6], &v, &[0.0; 6]) {
        Err(FuzzyError::NonFiniteSample {
            leg_number: 4,
            quantity: fuzzy::TunerQuantity::Velocity,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    assert_eq!(six.outputs().unwrap(), before, "nothing stored");
    assert!(matches!(
        six.push(6, 0.0, 0.0, 0.0),
        Err(FuzzyError::UnknownLeg { index: 6 })
    ));
    assert!(matches!(
        six.push(2, 0.0, f64::NAN, 0.0),
        Err(FuzzyError::NonFiniteSample { leg_number: 3, .. })
    ));
    six.reset();
    assert!(matches!(
        six.output(0),
        Err(FuzzyError::EmptyWindow { leg_number: 1 })
    ));
}
