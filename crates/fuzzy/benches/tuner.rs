//! The 45-rule tuner: one evaluation, and the six-leg tuner with its windows.
//!
//! The tuner's `FuzzySystem` through its compiled dense grid
//! (`TunerCore::evaluate`), and the six-leg tuner with its windows. Figures
//! and the comparison with fuzzylite are in `docs/performance.md`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fuzzy_interchange::TunerToml;

mod common;
use common::TUNER_TOML;

fn bench(c: &mut Criterion) {
    // The paper's system as a `FuzzySystem`, through its compiled grid.
    let tuner = fuzzy::Tuner::from_toml_str(TUNER_TOML).expect("tuner config");
    let core = tuner.core();
    assert!(core.uses_grid(), "the paper's tuner runs its compiled grid");
    let mut ws = core.workspace();
    let xs = common::tuner_inputs(4096);

    let mut g = c.benchmark_group("tuner_45_rules");
    g.bench_function("evaluate_fixed_point", |b| {
        let x = [0.25, -0.6, 0.25];
        b.iter(|| core.evaluate(black_box(&x), &mut ws))
    });
    g.bench_function("evaluate_varied_inputs", |b| {
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) & 4095;
            core.evaluate(black_box(&xs[k]), &mut ws)
        })
    });
    g.finish();

    let mut g = c.benchmark_group("tuner_with_window");
    g.bench_function("one_leg_push_and_output", |b| {
        let mut tuner = fuzzy::Tuner::from_toml_str(TUNER_TOML).expect("tuner config");
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) & 4095;
            let [p, v, t] = xs[k];
            tuner.push(p * 0.02, v * 0.1, t * 2000.0).ok();
            tuner.output()
        })
    });
    g.bench_function("six_legs_push_all_and_outputs", |b| {
        let mut six = fuzzy::SixLegTuner::from_toml_str(TUNER_TOML).expect("tuner config");
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 6) & 4095;
            let mut p = [0.0; 6];
            let mut v = [0.0; 6];
            let mut t = [0.0; 6];
            for leg in 0..6 {
                let x = xs[(k + leg) & 4095];
                p[leg] = x[0] * 0.02;
                v[leg] = x[1] * 0.1;
                t[leg] = x[2] * 2000.0;
            }
            six.push_all(black_box(&p), black_box(&v), black_box(&t))
                .ok();
            six.outputs()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
