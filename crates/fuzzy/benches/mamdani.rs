//! A 45-rule Mamdani system: the paper tuner's inputs and rules with its
//! four output singletons made triangles (half-width 1/3) on [0, 1], minimum
//! implication, maximum aggregation, centroid. `resolution_200` samples 200
//! midpoints (FLL `Centroid 200`); `exact` integrates the piecewise-linear
//! aggregated set exactly (a `.fis` file, no resolution). Target: <= 1 us
//! at resolution 200, varied inputs.

use criterion::{Criterion, criterion_group, criterion_main};
use fuzzy::{Consequent, FuzzySystem, Integral, Mamdani, Output, SNorm, Shape, TNorm};
use fuzzy_interchange::TunerToml;

mod common;
use common::TUNER_TOML;

fn mamdani(resolution: Option<usize>) -> FuzzySystem {
    let ts = fuzzy::Tuner::from_toml_str(TUNER_TOML)
        .expect("tuner config")
        .core()
        .system()
        .clone();
    let outputs = ts
        .outputs()
        .iter()
        .map(|o| Output {
            terms: o
                .terms
                .iter()
                .map(|(n, c)| {
                    let Consequent::Constant(k) = c else {
                        panic!("the tuner has constants")
                    };
                    let w = 1.0 / 3.0;
                    (
                        n.clone(),
                        Consequent::Set(Shape::Triangle {
                            a: k - w,
                            b: *k,
                            c: k + w,
                        }),
                    )
                })
                .collect(),
            ..o.clone()
        })
        .collect();
    let m = Mamdani {
        implication: TNorm::Minimum,
        aggregation: SNorm::Maximum,
        integral: Integral::Centroid,
        resolution,
    };
    FuzzySystem::new_mamdani(
        "tuner_mamdani",
        TNorm::Minimum,
        SNorm::Maximum,
        m,
        ts.inputs().to_vec(),
        outputs,
        ts.rules().to_vec(),
    )
    .expect("mamdani system")
}

fn bench(c: &mut Criterion) {
    let xs = common::tuner_inputs(4096);
    let mut g = c.benchmark_group("mamdani_45_rules");
    for (label, resolution) in [
        ("centroid_resolution_200", Some(200)),
        ("centroid_exact", None),
    ] {
        common::bench_in_turn(&mut g, label, &mamdani(resolution), &xs);
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
