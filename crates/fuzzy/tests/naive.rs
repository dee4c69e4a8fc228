//! The engine against a deliberately naive evaluator (every rule, every
//! membership, no shortcuts) on random systems and random inputs: equal to 1e-12.

mod common;
use common::*;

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
    let engine = fuzzy::System::from_toml_str(TUNER_TOML).unwrap();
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
            Err(fuzzy::FuzzyError::NotANumber { input }) => {
                assert_eq!(input.as_str(), format!("x{k}"))
            }
            Err(fuzzy::FuzzyError::OutOfRange { .. }) => {} // an earlier input was refused first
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
    let engine = fuzzy::System::from_toml_str(TUNER_TOML).unwrap();
    assert!(matches!(
        engine.evaluate_one(&[0.0, 0.0]),
        Err(fuzzy::FuzzyError::InputCount {
            expected: 3,
            got: 2
        })
    ));
    let mut out = [0.0; 2];
    assert!(matches!(
        engine.evaluate(&[0.0; 3], &mut out),
        Err(fuzzy::FuzzyError::OutputCount {
            expected: 1,
            got: 2
        })
    ));
}
