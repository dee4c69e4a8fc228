//! The 45-rule tuner over `ROUNDS` passes of 4096 varied inputs, for counting
//! instructions: run it under `valgrind --tool=callgrind` with 0 and with 5
//! rounds; the difference over 5 x 4096 is the instructions per evaluation,
//! which machine load does not skew (`docs/performance.md`). Prints the sum
//! of the outputs of one pass, to compare two builds' results. A second
//! argument `mamdani` takes the Mamdani tuner
//! (`configs/fuzzy_tuner_mamdani.toml`) instead.
//!
//!     cargo build --release -p fuzzy --example tuner_rounds
//!     valgrind --tool=callgrind target/release/examples/tuner_rounds 5 [mamdani]

use std::hint::black_box;

use fuzzy_interchange::TunerToml;

#[path = "../benches/common/mod.rs"]
mod common;
use common::TUNER_TOML;

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(0);
    let tuner = if std::env::args().nth(2).as_deref() == Some("mamdani") {
        fuzzy::Tuner::from_toml_file(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/fuzzy_tuner_mamdani.toml"
        ))
        .expect("Mamdani tuner config")
    } else {
        fuzzy::Tuner::from_toml_str(TUNER_TOML).expect("tuner config")
    };
    let core = tuner.core();
    let mut ws = core.workspace();
    let xs = common::tuner_inputs(4096);
    for _ in 0..rounds {
        for x in &xs {
            black_box(core.evaluate(black_box(x), &mut ws).ok());
        }
    }
    let sum: f64 = xs
        .iter()
        .map(|x| core.evaluate(x, &mut ws).unwrap_or(f64::NAN))
        .sum();
    println!("{rounds} rounds of 4096; one pass sums to {sum:.12}");
}
