//! fuzzylite's `Function` terms: the expression parsed at load time into
//! `fuzzy`'s fixed-size program, checked against the same expressions
//! written in Rust, and in a system (a consequent reading inputs and the
//! outputs before it, `lock-previous`).

use fuzzy::FuzzySystem;
use fuzzy_interchange::SystemFile;

/// A one-output system whose consequent is `f` over inputs `a`, `b`.
fn system(f: &str) -> Result<FuzzySystem, fuzzy_interchange::ConfigError> {
    FuzzySystem::from_fll_str(&format!(
        "Engine: f
InputVariable: a
  range: -10.000 10.000
  term: all Rectangle -100.000 100.000
InputVariable: b
  range: -10.000 10.000
  term: all Rectangle -100.000 100.000
OutputVariable: y
  range: -1000.000 1000.000
  aggregation: none
  defuzzifier: WeightedAverage TakagiSugeno
  default: nan
  term: f Function {f}
RuleBlock: r
  rule: if a is all then y is f
"
    ))
}

fn at(sys: &FuzzySystem, a: f64, b: f64) -> f64 {
    let mut y = [0.0];
    sys.evaluate(&[a, b], &mut y, &mut sys.workspace()).unwrap();
    y[0]
}

/// The expression written in Rust.
type Reference = fn(f64, f64) -> f64;

#[test]
fn expressions_evaluate_as_written() {
    let cases: [(&str, Reference); 11] = [
        ("sin(a)/a", |a, _| a.sin() / a),
        ("a + b * 2 - 3 / b", |a, b| a + b * 2.0 - 3.0 / b),
        ("2 ^ 3 ^ 2", |_, _| 2f64.powf(9.0)),
        ("-a ^ 2 + ~b", |a, b| (-a).powf(2.0) - b),
        ("fabs(a - b) % 3", |a, b| (a - b).abs() % 3.0),
        ("pow(a, 2) + atan2(b, a)", |a, b| a.powi(2) + b.atan2(a)),
        ("max(a, b) * min(a, b)", |a, b| a.max(b) * a.min(b)),
        (
            "gt(a, b) + 10 * le(a, b)",
            |a, b| {
                if a > b { 1.0 } else { 10.0 }
            },
        ),
        ("exp(log(fabs(a) + 1)) - 1", |a, _| a.abs()),
        ("sqrt(a * a + b * b)", |a, b| a.hypot(b)),
        ("round(a) + floor(b) + ceil(0.5)", |a, b| {
            a.round() + b.floor() + 1.0
        }),
    ];
    for (text, f) in cases {
        let sys = system(text).unwrap_or_else(|e| panic!("{text}: {e}"));
        for (a, b) in [(1.5, -2.25), (-3.0, 0.7), (7.25, 4.5)] {
            let (got, want) = (at(&sys, a, b), f(a, b));
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "{text} at ({a}, {b}): {got} vs {want}"
            );
        }
    }
}

#[test]
fn logical_operators_use_fuzzylites_tolerance() {
    let sys = system("(eq(a, 1) and eq(b, 1)) + 10 * (eq(a, 1) or !eq(b, 1))").unwrap();
    assert_eq!(at(&sys, 1.0, 1.0), 1.0 + 10.0);
    assert_eq!(at(&sys, 1.0 + 5e-7, 3.0), 10.0, "within 1e-6 is equal");
    assert_eq!(at(&sys, 2.0, 1.0), 0.0);
}

#[test]
fn bad_expressions_are_refused_with_the_term() {
    for (text, says) in [
        ("sin(a", "`)`"),
        ("a +", "ends too soon"),
        ("foo(a)", "unknown function"),
        ("c * 2", "`c`"),
        ("x * 2", "`x`"),
        ("pow(a)", "two arguments"),
        ("a > 0", "unexpected"), // fuzzylite writes gt(a, 0)
    ] {
        let err = system(text).unwrap_err().to_string();
        assert!(
            err.contains(says) && err.contains("term `f`"),
            "{text}: {err}"
        );
    }
    let long = vec!["a"; 40].join(" + ");
    assert!(
        system(&long)
            .unwrap_err()
            .to_string()
            .contains("longer than")
    );
    // Nesting that would recurse once per character is refused before the
    // parser runs, not a stack overflow.
    for deep in [
        format!("{}a{}", "(".repeat(100_000), ")".repeat(100_000)),
        format!("{}a", "-".repeat(100_000)),
    ] {
        let err = system(&deep).unwrap_err().to_string();
        assert!(err.contains("tokens is longer than"), "{err}");
    }
}

/// fuzzylite's approximation pattern: a fitted output, the true curve as a
/// function of the input, and their difference as a function of both
/// outputs; the fitted output keeps its previous value where no rule fires.
#[test]
fn a_function_reads_earlier_outputs_and_lock_previous_holds_the_last_value() {
    let sys = FuzzySystem::from_fll_str(
        "Engine: approx
InputVariable: x
  range: 0.000 4.000
  term: LOW Triangle 0.000 1.000 2.000
  term: HIGH Triangle 1.000 2.000 3.000
OutputVariable: fit
  range: -1.000 1.000
  default: nan
  lock-previous: true
  term: f1 Constant 0.800
  term: f2 Constant 0.400
OutputVariable: truth
  range: -1.000 1.000
  default: nan
  term: t Function sin(x)/x
OutputVariable: diff
  range: -1.000 1.000
  default: nan
  term: d Function fabs(fit - truth)
RuleBlock: r
  rule: if x is LOW then fit is f1
  rule: if x is HIGH then fit is f2
  rule: if x is any then truth is t and diff is d
",
    )
    .unwrap();
    assert!(sys.lock_previous(0) && !sys.lock_previous(1));
    let mut ws = sys.workspace();
    let mut y = [0.0; 3];
    sys.evaluate(&[0.0], &mut y, &mut ws).unwrap();
    assert!(
        y[0].is_nan(),
        "no rule fired and nothing before: the default"
    );
    let x = 1.3_f64;
    sys.evaluate(&[x], &mut y, &mut ws).unwrap();
    let fit = (0.7 * 0.8 + 0.3 * 0.4) / (0.7 + 0.3);
    assert!((y[0] - fit).abs() < 1e-12);
    assert!((y[1] - x.sin() / x).abs() < 1e-15);
    assert!((y[2] - (fit - x.sin() / x).abs()).abs() < 1e-15);
    let x = 3.5_f64;
    sys.evaluate(&[x], &mut y, &mut ws).unwrap();
    assert!(
        (y[0] - fit).abs() < 1e-12,
        "lock-previous keeps {fit}: {}",
        y[0]
    );
    assert!((y[2] - (fit - x.sin() / x).abs()).abs() < 1e-15);
    // The same file written back and read again.
    let back = FuzzySystem::from_fll_str(&fuzzy_interchange::system_to_fll(&sys)).unwrap();
    assert_eq!(format!("{back:?}"), format!("{sys:?}"));
}
