//! The engine against a deliberately naive evaluator (every rule, every
//! membership, no shortcuts) on random systems and random inputs: equal to 1e-12.

mod common;
use common::*;
#[allow(unused_imports)]
use fuzzy_interchange::{SystemFile, TunerToml};

#[test]
fn random_systems_match_naive_evaluator() {
    let mut rng = Rng::new(0x5EED_F022);
    let mut checked = 0usize;
    let mut refused = 0usize;
    for _ in 0..300 {
        let desc = random_desc(&mut rng, false);
        let engine = build(&desc);
        let mut out = vec![0.0; desc.outputs.len()];
        for _ in 0..200 {
            let x = random_inputs(&mut rng, &desc);
            let expected = naive_eval(&desc, &x);
            let got = engine.evaluate(&x, &mut out);
            match expected {
                None => {
                    assert!(got.is_err(), "engine accepted {x:?} that must be refused");
                    refused += 1;
                }
                Some(want) => {
                    got.unwrap_or_else(|e| panic!("engine refused {x:?}: {e}"));
                    for (o, (g, w)) in out.iter().zip(&want).enumerate() {
                        assert!(
                            close(*g, *w, 1e-12),
                            "output {o}: engine {g} vs naive {w} at {x:?}\n{desc:?}"
                        );
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(
        checked > 50_000 && refused > 100,
        "checked {checked}, refused {refused}"
    );
}

#[test]
fn tuner_matches_naive_evaluator() {
    let engine = System::from_toml_str(TUNER_TOML).unwrap();
    let desc = describe(&engine);
    assert_eq!(desc.rules.len(), 45);
    let mut rng = Rng::new(42);
    for _ in 0..100_000 {
        let x = random_inputs(&mut rng, &desc);
        let want = naive_eval(&desc, &x).unwrap();
        let got = engine.evaluate_one(&x).unwrap();
        assert!(
            close(got, want[0], 1e-12),
            "engine {got} vs naive {} at {x:?}",
            want[0]
        );
    }
}

#[test]
fn nan_is_an_error_never_an_output() {
    let mut rng = Rng::new(7);
    for _ in 0..200 {
        let desc = random_desc(&mut rng, false);
        let engine = build(&desc);
        let mut out = vec![0.0; desc.outputs.len()];
        let mut x = random_inputs(&mut rng, &desc);
        let k = rng.below(x.len());
        x[k] = f64::NAN;
        match engine.evaluate(&x, &mut out) {
            Err(fuzzy::EvalError::NotANumber { input }) => assert_eq!(input, k),
            Err(fuzzy::EvalError::OutOfRange { .. }) => {} // an earlier input was refused first
            other => panic!("expected an error, got {other:?}"),
        }
        // And infinities on clamping inputs give finite outputs.
        let x: Vec<f64> = desc
            .inputs
            .iter()
            .map(|_| {
                if rng.below(2) == 0 {
                    f64::INFINITY
                } else {
                    f64::NEG_INFINITY
                }
            })
            .collect();
        if desc.inputs.iter().all(|i| i.2) {
            engine.evaluate(&x, &mut out).unwrap();
            assert!(out.iter().all(|v| v.is_finite()), "{out:?}");
        }
    }
}

#[test]
fn wrong_lengths_are_errors() {
    let engine = System::from_toml_str(TUNER_TOML).unwrap();
    assert!(matches!(
        engine.evaluate_one(&[0.0, 0.0]),
        Err(fuzzy::EvalError::InputCount {
            expected: 3,
            got: 2
        })
    ));
    let mut out = [0.0; 2];
    assert!(matches!(
        engine.evaluate(&[0.0; 3], &mut out),
        Err(fuzzy::EvalError::OutputCount {
            expected: 1,
            got: 2
        })
    ));
}

/// Random systems of the tuner's shape (three inputs, product, one output of
/// constants, every rule on all three inputs), whose terms are trapezoids with
/// at most two adjacent ones active, so the engine's dense-grid path is taken:
/// random term counts, vertical edges, open shoulders, missing and duplicated
/// rules, random weights, both defuzzifiers.
#[test]
fn grid_shaped_systems_match_naive_evaluator() {
    let mut rng = Rng::new(0x6A1D_5EED);
    let mut checked = 0usize;
    for _ in 0..200 {
        let mut inputs = Vec::new();
        for _ in 0..3 {
            let n = 2 + rng.below(5);
            let mut q: Vec<f64> = (0..2 * n).map(|_| rng.range(-1.2, 1.2)).collect();
            q.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let terms: Vec<Membership> = (0..n)
                .map(|t| {
                    let (mut a, b, c, mut d) = (
                        if t == 0 { q[0] } else { q[2 * t - 1] },
                        q[2 * t],
                        q[2 * t + 1],
                        if t + 1 == n {
                            q[2 * t + 1]
                        } else {
                            q[2 * t + 2]
                        },
                    );
                    let mut b = if rng.below(5) == 0 { a } else { b };
                    let mut c = if rng.below(5) == 0 { d } else { c };
                    if t == 0 && rng.below(2) == 0 {
                        a = f64::NEG_INFINITY;
                        b = f64::NEG_INFINITY;
                    }
                    if t + 1 == n && rng.below(2) == 0 {
                        c = f64::INFINITY;
                        d = f64::INFINITY;
                    }
                    Membership::Trapezoid { a, b, c, d }
                })
                .collect();
            inputs.push((-1.0, 1.0, rng.below(4) != 0, terms));
        }
        let outputs = vec![(
            0.0,
            1.0,
            rng.range(0.0, 1.0),
            (0..3)
                .map(|_| (vec![0.0; 3], rng.range(-2.0, 2.0)))
                .collect(),
        )];
        let mut rules = Vec::new();
        for i in 0..inputs[0].3.len() {
            for j in 0..inputs[1].3.len() {
                for k in 0..inputs[2].3.len() {
                    for _ in 0..[0, 1, 1, 1, 2][rng.below(5)] {
                        let cons = Some(rng.below(3));
                        let weight = if rng.below(2) == 0 { 1.0 } else { rng.unit() };
                        rules.push((vec![Some(i), Some(j), Some(k)], vec![cons], weight));
                    }
                }
            }
        }
        if rules.is_empty() {
            continue;
        }
        let desc = Desc {
            conjunction: Conjunction::Product,
            defuzzifier: random_defuzzifier(&mut rng),
            inputs,
            outputs,
            rules,
        };
        let engine = build(&desc);
        for _ in 0..200 {
            let x = random_inputs(&mut rng, &desc);
            let expected = naive_eval(&desc, &x);
            let got = engine.evaluate_one(&x);
            match expected {
                None => assert!(got.is_err(), "engine accepted {x:?}"),
                Some(want) => {
                    let got = got.unwrap_or_else(|e| panic!("engine refused {x:?}: {e}"));
                    assert!(
                        close(got, want[0], 1e-12),
                        "engine {got} vs naive {} at {x:?}\n{desc:?}",
                        want[0]
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 20_000, "checked {checked}");
}
