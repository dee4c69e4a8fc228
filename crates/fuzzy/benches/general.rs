//! A general system (not the tuner's shape): the const-generic `System` and
//! the file-sized `FuzzySystem` on the same rules, and the tuner through
//! `FuzzySystem`. The aim: general systems no slower than before per active
//! rule. `FuzzySystem` runs these through the engine's compiled form
//! (`uses_engine`); `*_general_path` is the same system forced onto the
//! file-sized path (`with_general_path`), what it cost before. The mean
//! number of active rules is printed once.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fuzzy::{Conjunction, Defuzzifier, FuzzySystem, Membership, OutOfRange, OutputTerm, System};

const TUNER_TOML: &str = include_str!("../../../configs/fuzzy_tuner.toml");

fn xorshift(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Four inputs on [0, 1] with seven triangles each (a partition: two active
/// per input), 300 rules on two to four inputs, product, weighted average,
/// one output of constants.
fn general() -> Box<System> {
    let mut next = xorshift(0x0dd_ba11);
    let mut sys = Box::new(
        System::new(
            "general",
            Conjunction::Product,
            Defuzzifier::WeightedAverage,
        )
        .expect("system"),
    );
    for i in 0..4 {
        let v = sys
            .add_input(&format!("x{i}"), 0.0, 1.0, OutOfRange::Clamp)
            .expect("input");
        for t in 0..7 {
            let c = t as f64 / 6.0;
            let m = Membership::Triangle {
                a: c - 1.0 / 6.0,
                b: c,
                c: c + 1.0 / 6.0,
            };
            sys.add_input_term(v, &format!("t{t}"), m).expect("term");
        }
    }
    let y = sys.add_output("y", -1.0, 1.0, 0.0).expect("output");
    for t in 0..9 {
        sys.add_output_term(
            y,
            &format!("c{t}"),
            OutputTerm::Constant(t as f64 / 4.0 - 1.0),
        )
        .expect("term");
    }
    let mut n = 0;
    while n < 300 {
        let ante: Vec<Option<usize>> = (0..4)
            .map(|_| (next() < 0.7).then(|| (next() * 7.0) as usize % 7))
            .collect();
        if ante.iter().flatten().count() < 2 {
            continue;
        }
        let c = (next() * 9.0) as usize % 9;
        sys.add_rule(&ante, &[Some(c)], 1.0).expect("rule");
        n += 1;
    }
    sys
}

fn bench(c: &mut Criterion) {
    let engine = general();
    let sugeno = FuzzySystem::from_engine(engine.as_ref());
    assert!(sugeno.uses_engine());
    let sugeno_general = sugeno.clone().with_general_path();
    let mut next = xorshift(42);
    let xs: Vec<[f64; 4]> = (0..4096)
        .map(|_| [next(), next(), next(), next()])
        .collect();
    let active: usize = xs
        .iter()
        .map(|x| {
            engine
                .rules()
                .iter()
                .filter(|r| {
                    (0..4).all(|i| {
                        r.antecedent(i).is_none_or(|t| {
                            let c = t as f64 / 6.0;
                            (x[i] - c).abs() < 1.0 / 6.0
                        })
                    })
                })
                .count()
        })
        .sum();
    eprintln!(
        "general system: {:.2} active rules of 300 on average",
        active as f64 / 4096.0
    );

    let mut g = c.benchmark_group("general_300_rules");
    g.bench_function("engine_system", |b| {
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) & 4095;
            engine.evaluate_one(black_box(&xs[k]))
        })
    });
    g.bench_function("sugeno_system", |b| {
        let mut ws = sugeno.workspace();
        let mut out = [0.0];
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) & 4095;
            sugeno.evaluate(black_box(&xs[k]), &mut out, &mut ws).ok();
            out[0]
        })
    });
    g.bench_function("sugeno_general_path", |b| {
        let mut ws = sugeno_general.workspace();
        let mut out = [0.0];
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) & 4095;
            sugeno_general
                .evaluate(black_box(&xs[k]), &mut out, &mut ws)
                .ok();
            out[0]
        })
    });
    g.finish();

    let tuner_sugeno = fuzzy::Tuner::from_toml_str(TUNER_TOML)
        .expect("tuner")
        .core()
        .system()
        .clone();
    let tuner_general = tuner_sugeno.clone().with_general_path();
    let mut next = xorshift(0x1234_5678_9abc_def0);
    let ts: Vec<[f64; 3]> = (0..4096)
        .map(|_| [next() * 2.4 - 1.2, next() * 2.4 - 1.2, next() * 1.2 - 0.1])
        .collect();
    let mut g = c.benchmark_group("tuner_as_sugeno_system");
    g.bench_function("varied_inputs", |b| {
        let mut ws = tuner_sugeno.workspace();
        let mut out = [0.0];
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) & 4095;
            tuner_sugeno
                .evaluate(black_box(&ts[k]), &mut out, &mut ws)
                .ok();
            out[0]
        })
    });
    g.bench_function("varied_inputs_general_path", |b| {
        let mut ws = tuner_general.workspace();
        let mut out = [0.0];
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) & 4095;
            tuner_general
                .evaluate(black_box(&ts[k]), &mut out, &mut ws)
                .ok();
            out[0]
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
