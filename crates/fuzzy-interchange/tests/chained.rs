//! fuzzylite's semantics where they go beyond one rule at a time: output
//! variables in premises (a rule reads the degree to which the rules before
//! it concluded that output's term, in the same evaluation), each output's
//! own resolution, and the C++ engine's firing threshold (a rule fires from
//! strength 1e-6). The expected values are computed here from the formulas,
//! rule by rule, not by the crate.

use fuzzy::FuzzySystem;
use fuzzy_interchange::{FUZZYLITE_FIRING_THRESHOLD, SystemFile};

fn data(file: &str) -> String {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");
    std::fs::read_to_string(format!("{dir}/{file}")).unwrap()
}

fn eval(sys: &FuzzySystem, x: &[f64]) -> Vec<f64> {
    let mut ws = sys.workspace();
    let mut y = vec![0.0; sys.outputs().len()];
    sys.evaluate(x, &mut y, &mut ws).unwrap();
    y
}

fn tri(x: f64, a: f64, b: f64, c: f64) -> f64 {
    if x <= a || x >= c {
        0.0
    } else if x <= b {
        (x - a) / (b - a)
    } else {
        (c - x) / (c - b)
    }
}

/// A Mamdani chain: `Power` from the input, `Inverse` from `Power`'s term
/// activations. Reordering the rules so that the chained ones come first
/// leaves them reading nothing yet (degree 0), as in fuzzylite.
#[test]
fn an_output_premise_reads_the_activation_the_earlier_rules_left() {
    let head = "Engine: chain
InputVariable: a
  enabled: true
  range: 0.000 1.000
  lock-range: false
  term: DARK Triangle 0.000 0.250 0.500
  term: BRIGHT Triangle 0.500 0.750 1.000
OutputVariable: power
  enabled: true
  range: 0.000 1.000
  lock-range: false
  aggregation: Maximum
  defuzzifier: Centroid 100
  default: nan
  lock-previous: false
  term: LOW Triangle 0.000 0.250 0.500
  term: HIGH Triangle 0.500 0.750 1.000
OutputVariable: inverse
  enabled: true
  range: 0.000 1.000
  lock-range: false
  aggregation: Maximum
  defuzzifier: Centroid 400
  default: -1.000
  lock-previous: false
  term: LOW Triangle 0.000 0.050 0.500
  term: HIGH Triangle 0.500 0.750 1.000
RuleBlock: rules
  enabled: true
  conjunction: Minimum
  disjunction: Maximum
  implication: Minimum
  activation: General
";
    let direct = "  rule: if a is DARK then power is HIGH
  rule: if a is BRIGHT then power is LOW
";
    let chained = "  rule: if power is LOW then inverse is HIGH
  rule: if power is HIGH then inverse is LOW
";
    let in_order = FuzzySystem::from_fll_str(&format!("{head}{direct}{chained}")).unwrap();
    let reversed = FuzzySystem::from_fll_str(&format!("{head}{chained}{direct}")).unwrap();
    let x = 0.33;
    let w = tri(x, 0.0, 0.25, 0.5); // DARK: power is HIGH with w
    // Centroid of `min(tri, w)` at `n` midpoints.
    let centroid = |n: usize, (a, b, c): (f64, f64, f64)| {
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..n {
            let y = (i as f64 + 0.5) / n as f64;
            let m = tri(y, a, b, c).min(w);
            num += y * m;
            den += m;
        }
        num / den
    };
    let got = eval(&in_order, &[x]);
    let power = centroid(100, (0.5, 0.75, 1.0));
    let inverse = centroid(400, (0.0, 0.05, 0.5));
    assert!((got[0] - power).abs() < 1e-12, "{got:?} vs {power}");
    assert!((got[1] - inverse).abs() < 1e-12, "{got:?} vs {inverse}");
    // Each output at its own resolution: 400 midpoints differ from 100.
    assert!((centroid(100, (0.0, 0.05, 0.5)) - inverse).abs() > 1e-9);
    let got = eval(&reversed, &[x]);
    assert!((got[0] - power).abs() < 1e-12);
    assert_eq!(got[1], -1.0, "no chained rule fired: the default");
}

/// The Takagi-Sugeno chain: an output term's activation is the sum of the
/// strengths that concluded it (fuzzylite's `Aggregated::activationDegree`
/// without an aggregation), here two rules concluding `valve is shut`.
#[test]
fn a_takagi_sugeno_output_premise_sums_the_strengths() {
    let sys = FuzzySystem::from_fll_str(&data("fuzzylite7_chained_feeder.fll")).unwrap();
    let (level, inflow) = (7.0_f64, 0.6_f64);
    let g = |x: f64, c: f64, s: f64| (-(x - c) * (x - c) / (2.0 * s * s)).exp();
    let sig = |x: f64, i: f64, k: f64| 1.0 / (1.0 + (-k * (x - i)).exp());
    let (low, mid, high) = (g(level, 0.0, 2.0), g(level, 5.0, 1.5), g(level, 10.0, 2.0));
    let (out, inn) = (sig(inflow, -0.2, -8.0), sig(inflow, 0.2, 8.0));
    let half_y = 0.02 * level - 0.1 * inflow + 0.5;
    let w = [high, mid * out, 0.5 * mid * inn, low];
    let valve = (w[0] * 0.0 + w[1] * half_y + w[2] * 0.0 + w[3] * 1.0) / w.iter().sum::<f64>();
    let shut = w[0] + w[2];
    let ring = w[3] * out; // valve is open (low) and inflow is out
    let somewhat_half = w[1].sqrt();
    let quiet = shut + somewhat_half - shut * somewhat_half; // AlgebraicSum
    let alarm = ring / (ring + quiet);
    let got = eval(&sys, &[level, inflow]);
    assert!((got[0] - valve).abs() < 1e-12, "{got:?} vs {valve}");
    assert!((got[1] - alarm).abs() < 1e-12, "{got:?} vs {alarm}");
}

/// fuzzylite's C++ engine does not fire a rule weaker than 1e-6: in the
/// arm's far corner the weighted average leaves those rules out.
#[test]
fn rules_weaker_than_the_threshold_do_not_fire() {
    let sys = FuzzySystem::from_fll_str(&data("fuzzylite7_anfis_arm.fll")).unwrap();
    assert_eq!(sys.firing_threshold(), FUZZYLITE_FIRING_THRESHOLD);
    let every = sys.clone().with_firing_threshold(0.0).unwrap();
    let (x, y) = (9.5_f64, 1.65_f64);
    let bell = |v: f64, c: f64, w: f64, s: f64| 1.0 / (1.0 + ((v - c) / w).abs().powf(2.0 * s));
    let g = |v: f64, c: f64, s: f64| (-(v - c) * (v - c) / (2.0 * s * s)).exp();
    let xs = [
        bell(x, 0.5, 1.2, 2.5),
        bell(x, 5.0, 1.1, 2.2),
        bell(x, 9.5, 1.3, 2.4),
    ];
    let ys = [g(y, 1.0, 0.7), g(y, 6.5, 0.9)];
    let lin = [
        [-0.9, 2.5, 0.1],
        [16.6, 11.7, 6.8],
        [-4.2, -1.0, -4.7],
        [0.3, -0.2, 1.1],
        [8.0, -9.0, 2.0],
        [-0.1, 0.05, 0.6],
    ];
    let avg = |threshold: f64| {
        let (mut num, mut den, mut skipped) = (0.0, 0.0, 0);
        for (r, c) in lin.iter().enumerate() {
            let w = xs[r / 2] * ys[r % 2];
            if w < threshold {
                skipped += 1;
                continue;
            }
            num += w * (c[0] * x + c[1] * y + c[2]);
            den += w;
        }
        (num / den, skipped)
    };
    let (with, skipped) = avg(1e-6);
    let (without, _) = avg(0.0);
    assert!(skipped > 0, "the point must have rules below 1e-6");
    assert!(
        (with - without).abs() > 1e-7,
        "the threshold must matter here"
    );
    assert!((eval(&sys, &[x, y])[0] - with).abs() < 1e-12);
    assert!((eval(&every, &[x, y])[0] - without).abs() < 1e-12);
}
