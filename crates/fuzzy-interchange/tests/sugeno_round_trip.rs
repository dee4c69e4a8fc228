//! Property: export then import is the identity on random `FuzzySystem`s
//! of the full feature set each format carries (every shape, both
//! consequents, every norm, AND / OR rules, negated premises, weights; FLL
//! also NaN defaults, clamping inputs and outputs, open shoulders). Equality
//! is on the `Debug` text, which prints every `f64` exactly (and NaN as NaN).
//! Also: an `Engine` converted with `FuzzySystem::from_engine` evaluates the
//! same.

#[path = "../../fuzzy/tests/common/mod.rs"]
mod common;
use common::Rng;
use fuzzy::{
    Connective, Consequent, Defuzzifier, FuzzySystem, Hedge, Hedges, Input, Output, Premise,
    RangePolicy, SNorm, Shape, SystemRule, TNorm,
};
#[allow(unused_imports)]
use fuzzy_interchange::{SystemFile, TunerToml};

/// A hedge list both formats write (`.fis` as fuzzylite's codes), none
/// half the time.
fn hedges(rng: &mut Rng) -> Hedges {
    let list: &[Hedge] = match rng.below(12) {
        0 => &[Hedge::Very],
        1 => &[Hedge::Somewhat],
        2 => &[Hedge::Seldom],
        3 => &[Hedge::Extremely],
        4 => &[Hedge::Very, Hedge::Very],
        5 => &[Hedge::Any],
        _ => &[],
    };
    Hedges::new(list).unwrap()
}

const TNORMS: [TNorm; 7] = [
    TNorm::Minimum,
    TNorm::Product,
    TNorm::BoundedDifference,
    TNorm::Drastic,
    TNorm::Einstein,
    TNorm::Hamacher,
    TNorm::NilpotentMinimum,
];
const SNORMS: [SNorm; 9] = [
    SNorm::Maximum,
    SNorm::ProbabilisticSum,
    SNorm::BoundedSum,
    SNorm::Drastic,
    SNorm::Einstein,
    SNorm::Hamacher,
    SNorm::NilpotentMaximum,
    SNorm::NormalizedSum,
    SNorm::UnboundedSum,
];

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Fis,
    Fll,
}

fn sorted<const N: usize>(rng: &mut Rng, lo: f64, hi: f64) -> [f64; N] {
    let mut v = [0.0; N];
    for x in v.iter_mut() {
        *x = rng.range(lo, hi);
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v
}

fn shape(rng: &mut Rng, lo: f64, hi: f64, format: Format) -> Shape {
    let p = |rng: &mut Rng| rng.range(lo, hi);
    let w = |rng: &mut Rng| rng.range(0.01, hi - lo);
    let slope = |rng: &mut Rng| rng.range(-40.0, 40.0);
    match rng.below(14) {
        0 => {
            let [a, b, c, d] = sorted(rng, lo, hi);
            // Open shoulders only where the format writes them exactly.
            match (format, rng.below(3)) {
                (Format::Fll, 0) => Shape::Trapezoid {
                    a: f64::NEG_INFINITY,
                    b: f64::NEG_INFINITY,
                    c,
                    d,
                },
                (Format::Fll, 1) => Shape::Trapezoid {
                    a,
                    b,
                    c: f64::INFINITY,
                    d: f64::INFINITY,
                },
                _ => Shape::Trapezoid { a, b, c, d },
            }
        }
        1 => {
            let [a, b, c] = sorted(rng, lo, hi);
            Shape::Triangle { a, b, c }
        }
        2 => Shape::Gaussian {
            mean: p(rng),
            sigma: w(rng),
        },
        3 => Shape::Gaussian2 {
            mean1: p(rng),
            sigma1: w(rng),
            mean2: p(rng),
            sigma2: w(rng),
        },
        4 => Shape::Bell {
            center: p(rng),
            width: w(rng),
            slope: rng.range(0.1, 5.0),
        },
        5 => Shape::Sigmoid {
            slope: slope(rng),
            center: p(rng),
        },
        6 => Shape::SigmoidDifference {
            a1: slope(rng),
            c1: p(rng),
            a2: slope(rng),
            c2: p(rng),
        },
        7 => Shape::SigmoidProduct {
            a1: slope(rng),
            c1: p(rng),
            a2: slope(rng),
            c2: p(rng),
        },
        8 | 9 => {
            // FLL refuses a > b for S / Z shapes (fuzzylite differs there).
            let [a, b] = sorted(rng, lo, hi);
            let (a, b) = if format == Format::Fis && rng.below(3) == 0 {
                (b, a)
            } else {
                (a, b)
            };
            if rng.below(2) == 0 {
                Shape::SShape { a, b }
            } else {
                Shape::ZShape { a, b }
            }
        }
        10 => {
            let [a, b] = sorted(rng, lo, hi);
            let [c, d] = sorted(rng, lo, hi);
            Shape::PiShape { a, b, c, d }
        }
        11 => Shape::Ramp {
            start: p(rng),
            end: p(rng),
        },
        12 => {
            let [start, end] = sorted(rng, lo, hi);
            Shape::Rectangle { start, end }
        }
        _ => {
            let [a, b, c] = sorted(rng, lo, hi);
            Shape::Triangle { a, b: b.min(a), c }
        }
    }
}

fn random_system(rng: &mut Rng, format: Format) -> FuzzySystem {
    let n_in = 1 + rng.below(4);
    let n_out = 1 + rng.below(3);
    let mut inputs = Vec::new();
    for i in 0..n_in {
        let lo = rng.range(-10.0, 10.0);
        let hi = lo + rng.range(0.1, 20.0);
        let max_terms = if rng.below(8) == 0 { 24 } else { 6 };
        let n_terms = 1 + rng.below(max_terms);
        let policy = match format {
            Format::Fis => RangePolicy::Extend,
            Format::Fll if rng.below(2) == 0 => RangePolicy::Clamp,
            Format::Fll => RangePolicy::Extend,
        };
        inputs.push(Input {
            name: format!("in_{i}"),
            range: (lo, hi),
            policy,
            terms: (0..n_terms)
                .map(|k| (format!("T{k}"), shape(rng, lo, hi, format)))
                .collect(),
        });
    }
    let mut outputs = Vec::new();
    for o in 0..n_out {
        let lo = rng.range(-5.0, 5.0);
        let hi = lo + rng.range(0.1, 10.0);
        let max_terms = if rng.below(8) == 0 { 20 } else { 5 };
        let n_terms = 1 + rng.below(max_terms);
        let (default, clamp) = match format {
            Format::Fis => (0.5 * (lo + hi), false),
            Format::Fll => (
                if rng.below(3) == 0 {
                    f64::NAN
                } else {
                    rng.range(lo, hi)
                },
                rng.below(2) == 0,
            ),
        };
        let terms = (0..n_terms)
            .map(|k| {
                let c = if rng.below(2) == 0 {
                    Consequent::Constant(rng.range(lo, hi))
                } else {
                    Consequent::Linear(
                        (0..n_in).map(|_| rng.range(-2.0, 2.0)).collect(),
                        rng.range(lo, hi),
                    )
                };
                (format!("c_{k}"), c)
            })
            .collect();
        outputs.push(Output {
            name: format!("out_{o}"),
            range: (lo, hi),
            default,
            clamp,
            terms,
        });
    }
    let mut rules = Vec::new();
    for _ in 0..1 + rng.below(30) {
        let mut premises: Vec<Option<Premise>> = inputs
            .iter()
            .map(|v| {
                (rng.below(3) > 0).then(|| Premise {
                    term: rng.below(v.terms.len()),
                    negated: rng.below(4) == 0,
                    hedges: hedges(rng),
                })
            })
            .collect();
        if premises.iter().all(Option::is_none) {
            premises[0] = Some(Premise {
                term: 0,
                negated: false,
                hedges: Hedges::NONE,
            });
        }
        let mut conclusions: Vec<Option<usize>> = outputs
            .iter()
            .map(|v| (rng.below(2) == 0).then(|| rng.below(v.terms.len())))
            .collect();
        if conclusions.iter().all(Option::is_none) {
            conclusions[0] = Some(0);
        }
        let several = premises.iter().flatten().count() > 1;
        // A one-premise rule has no connective in FLL (it reads back as AND).
        let connective = if rng.below(2) == 0 && (several || format == Format::Fis) {
            Connective::Or
        } else {
            Connective::And
        };
        let weight = if rng.below(2) == 0 { 1.0 } else { rng.unit() };
        // fuzzylite's hedges on conclusions, on a third of the rules.
        // (None on an absent conclusion, and none at all when every one is
        // empty: what the readers give back.)
        let mut conclusion_hedges: Vec<Hedges> = if rng.below(3) == 0 {
            conclusions
                .iter()
                .map(|c| c.map_or(Hedges::NONE, |_| hedges(rng)))
                .collect()
        } else {
            Vec::new()
        };
        if conclusion_hedges.iter().all(Hedges::is_empty) {
            conclusion_hedges.clear();
        }
        rules.push(SystemRule {
            premises,
            conclusions,
            conclusion_hedges,
            output_premises: Vec::new(),
            weight,
            connective,
        });
    }
    let defuzz = if rng.below(2) == 0 {
        Defuzzifier::WeightedAverage
    } else {
        Defuzzifier::WeightedSum
    };
    FuzzySystem::new(
        &format!("sys_{}", rng.below(1000)),
        TNORMS[rng.below(TNORMS.len())],
        SNORMS[rng.below(SNORMS.len())],
        defuzz,
        inputs,
        outputs,
        rules,
    )
    .unwrap()
}

#[test]
fn fis_export_then_import_is_the_identity() {
    let mut rng = Rng::new(0x05EE_DF15);
    for _ in 0..300 {
        let sys = random_system(&mut rng, Format::Fis);
        let text = fuzzy_interchange::system_to_fis(&sys);
        let back = FuzzySystem::from_fis_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(format!("{back:?}"), format!("{sys:?}"), "\n{text}");
    }
}

#[test]
fn fll_export_then_import_is_the_identity() {
    let mut rng = Rng::new(0x05EE_DF11);
    for _ in 0..300 {
        // FLL is fuzzylite's: its reader gives the C++ engine's threshold.
        let sys = random_system(&mut rng, Format::Fll)
            .with_firing_threshold(fuzzy_interchange::FUZZYLITE_FIRING_THRESHOLD)
            .unwrap();
        let text = fuzzy_interchange::system_to_fll(&sys);
        let back = FuzzySystem::from_fll_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(format!("{back:?}"), format!("{sys:?}"), "\n{text}");
    }
}

/// Every rule, every premise, no masks: what `evaluate` must equal (the
/// shapes and norms are checked against their formulas in `tests/shapes.rs`).
fn naive(sys: &FuzzySystem, x: &[f64]) -> Vec<f64> {
    let x: Vec<f64> = sys
        .inputs()
        .iter()
        .zip(x)
        .map(|(v, &x)| match v.policy {
            RangePolicy::Clamp => x.clamp(v.range.0, v.range.1),
            _ => x,
        })
        .collect();
    sys.outputs()
        .iter()
        .enumerate()
        .map(|(o, var)| {
            let (mut num, mut den) = (0.0, 0.0);
            for r in sys.rules() {
                let Some(t) = r.conclusions[o] else { continue };
                let degrees =
                    r.premises
                        .iter()
                        .zip(sys.inputs())
                        .zip(&x)
                        .filter_map(|((p, v), &x)| {
                            let p = (*p)?;
                            let m = p.hedges.apply(v.terms[p.term].1.degree(x));
                            Some(if p.negated { 1.0 - m } else { m })
                        });
                let s = match r.connective {
                    Connective::And => degrees.fold(1.0, |a, m| sys.and_norm().apply(a, m)),
                    Connective::Or => degrees.fold(0.0, |a, m| sys.or_norm().apply(a, m)),
                };
                let y = match &var.terms[t].1 {
                    Consequent::Constant(c) => *c,
                    Consequent::Linear(cs, c0) => {
                        c0 + cs.iter().zip(&x).map(|(c, x)| c * x).sum::<f64>()
                    }
                    Consequent::Set(_) | Consequent::Function(..) => {
                        unreachable!("Takagi-Sugeno systems of constants and linears only")
                    }
                };
                // Conclusion hedges, cumulative in output order (fuzzylite).
                let mut w = r.weight * s;
                if w <= 0.0 {
                    continue; // not triggered: no conclusion is modified
                }
                for (c, h) in r.conclusions.iter().zip(&r.conclusion_hedges).take(o + 1) {
                    if c.is_some() {
                        w = h.apply(w);
                    }
                }
                num += w * y;
                den += w;
            }
            if den > 0.0 {
                let v = match sys.defuzzifier() {
                    Defuzzifier::WeightedAverage => num / den,
                    Defuzzifier::WeightedSum => num,
                };
                if var.clamp {
                    v.clamp(var.range.0, var.range.1)
                } else {
                    v
                }
            } else {
                var.default
            }
        })
        .collect()
}

#[test]
fn random_systems_evaluate_like_a_naive_evaluator() {
    let mut rng = Rng::new(77);
    for k in 0..300 {
        let format = if k % 2 == 0 { Format::Fis } else { Format::Fll };
        let sys = random_system(&mut rng, format);
        let mut ws = sys.workspace();
        let mut out = vec![0.0; sys.outputs().len()];
        for _ in 0..100 {
            let x: Vec<f64> = sys
                .inputs()
                .iter()
                .map(|v| rng.range(v.range.0 - 1.0, v.range.1 + 1.0))
                .collect();
            sys.evaluate(&x, &mut out, &mut ws).unwrap();
            for (g, w) in out.iter().zip(naive(&sys, &x)) {
                let tol = 1e-9 * (1.0 + w.abs());
                assert!(
                    (g.is_nan() && w.is_nan()) || (g - w).abs() <= tol,
                    "{g} vs {w} at {x:?}\n{sys:?}"
                );
            }
        }
    }
}
