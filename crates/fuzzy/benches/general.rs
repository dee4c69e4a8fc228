//! A general system (not the tuner's shape) through `FuzzySystem::evaluate`,
//! and the tuner's system through the same general evaluator (the tuner
//! itself runs its compiled grid: `benches/tuner.rs`). The mean number of
//! active rules is printed once.

use criterion::{Criterion, criterion_group, criterion_main};
use fuzzy::{
    Connective, Consequent, Defuzzifier, FuzzySystem, Hedges, Input, Output, Premise, RangePolicy,
    SNorm, Shape, SystemRule, TNorm,
};
use fuzzy_interchange::TunerToml;

mod common;
use common::TUNER_TOML;

/// Four inputs on [0, 1] with seven triangles each (a partition: two active
/// per input), 300 rules on two to four inputs, product, weighted average,
/// one output of constants.
fn general() -> FuzzySystem {
    let mut next = common::xorshift(0x0dd_ba11);
    let inputs = (0..4)
        .map(|i| Input {
            name: format!("x{i}"),
            range: (0.0, 1.0),
            policy: RangePolicy::Clamp,
            terms: (0..7)
                .map(|t| {
                    let c = t as f64 / 6.0;
                    let m = Shape::Triangle {
                        a: c - 1.0 / 6.0,
                        b: c,
                        c: c + 1.0 / 6.0,
                    };
                    (format!("t{t}"), m)
                })
                .collect(),
        })
        .collect();
    let output = Output {
        name: "y".into(),
        range: (-1.0, 1.0),
        default: 0.0,
        clamp: false,
        terms: (0..9)
            .map(|t| (format!("c{t}"), Consequent::Constant(t as f64 / 4.0 - 1.0)))
            .collect(),
    };
    let mut rules = Vec::new();
    while rules.len() < 300 {
        let premises: Vec<Option<Premise>> = (0..4)
            .map(|_| {
                (next() < 0.7).then(|| Premise {
                    term: (next() * 7.0) as usize % 7,
                    negated: false,
                    hedges: Hedges::NONE,
                })
            })
            .collect();
        if premises.iter().flatten().count() < 2 {
            continue;
        }
        rules.push(SystemRule {
            premises,
            conclusions: vec![Some((next() * 9.0) as usize % 9)],
            conclusion_hedges: Vec::new(),
            output_premises: Vec::new(),
            weight: 1.0,
            connective: Connective::And,
        });
    }
    FuzzySystem::new(
        "general",
        TNorm::Product,
        SNorm::Maximum,
        Defuzzifier::WeightedAverage,
        inputs,
        vec![output],
        rules,
    )
    .expect("system")
}

/// `sys` at each of `xs` in turn.
fn run<const N: usize>(
    c: &mut Criterion,
    group: &str,
    name: &str,
    sys: &FuzzySystem,
    xs: &[[f64; N]],
) {
    let mut g = c.benchmark_group(group);
    common::bench_in_turn(&mut g, name, sys, xs);
    g.finish();
}

fn bench(c: &mut Criterion) {
    let sugeno = general();
    let mut next = common::xorshift(42);
    let xs: Vec<[f64; 4]> = (0..4096)
        .map(|_| [next(), next(), next(), next()])
        .collect();
    let active: usize = xs
        .iter()
        .map(|x| {
            sugeno
                .rules()
                .iter()
                .filter(|r| {
                    r.premises.iter().zip(x).all(|(p, xi)| {
                        p.is_none_or(|p| (xi - p.term as f64 / 6.0).abs() < 1.0 / 6.0)
                    })
                })
                .count()
        })
        .sum();
    eprintln!(
        "general system: {:.2} active rules of 300 on average",
        active as f64 / 4096.0
    );
    run(c, "general_300_rules", "sugeno_system", &sugeno, &xs);

    let tuner = fuzzy::Tuner::from_toml_str(TUNER_TOML).expect("tuner");
    let ts = common::tuner_inputs(4096);
    run(
        c,
        "tuner_as_sugeno_system",
        "varied_inputs_general_path",
        tuner.core().system(),
        &ts,
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
