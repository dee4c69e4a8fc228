//! Minimum-of-batches timing of the tuner, for a shared, loaded machine.
//!
//! Criterion reports means and medians, which on a machine shared by several
//! builds measure the contention as much as the code. The minimum over many
//! short batches is the cost when the core was ours. Run with
//! `cargo run --profile bench -p fuzzy --example tuner_min_time`.

use std::hint::black_box;
use std::time::Instant;

use fuzzy_interchange::TunerToml;

#[path = "../benches/common/mod.rs"]
mod common;
use common::TUNER_TOML;

fn main() {
    let tuner = fuzzy::Tuner::from_toml_str(TUNER_TOML).expect("tuner config");
    let core = tuner.core();
    let mut ws = core.workspace();
    let mut six = fuzzy::SixLegTuner::from_toml_str(TUNER_TOML).expect("tuner config");
    // The same tables as a Mamdani system (centroid at resolution 200), as
    // the AFC reads it from configs/fuzzy_tuner_mamdani.toml.
    let mamdani = fuzzy::Tuner::from_toml_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/fuzzy_tuner_mamdani.toml"
    ))
    .expect("Mamdani tuner config");
    let mcore = mamdani.core();
    // The same system through the general evaluator (no grid), measured
    // beside it under the same load.
    let general = core.system();
    let mut gws = general.workspace();
    let mut out = [0.0];
    let mut mws = mcore.workspace();
    let xs = common::tuner_inputs(4096);
    let (mut fixed, mut varied, mut legs, mut mam) = (f64::MAX, f64::MAX, f64::MAX, f64::MAX);
    let mut old = f64::MAX;
    for _ in 0..2000 {
        let t = Instant::now();
        for _ in 0..1000 {
            black_box(core.evaluate(black_box(&[0.25, -0.6, 0.25]), &mut ws).ok());
        }
        fixed = fixed.min(t.elapsed().as_nanos() as f64 / 1000.0);
        let t = Instant::now();
        for x in xs.iter().take(1000) {
            black_box(core.evaluate(black_box(x), &mut ws).ok());
        }
        varied = varied.min(t.elapsed().as_nanos() as f64 / 1000.0);
        let t = Instant::now();
        for x in xs.iter().take(1000) {
            black_box(general.evaluate(black_box(x), &mut out, &mut gws).ok());
        }
        old = old.min(t.elapsed().as_nanos() as f64 / 1000.0);
        let t = Instant::now();
        for x in xs.iter().take(100) {
            black_box(mcore.evaluate(black_box(x), &mut mws).ok());
        }
        mam = mam.min(t.elapsed().as_nanos() as f64 / 100.0);
        let t = Instant::now();
        for k in 0..100 {
            let (mut p, mut v, mut q) = ([0.0; 6], [0.0; 6], [0.0; 6]);
            for leg in 0..6 {
                let x = xs[(k * 6 + leg) & 4095];
                p[leg] = x[0] * 0.02;
                v[leg] = x[1] * 0.1;
                q[leg] = x[2] * 2000.0;
            }
            six.push_all(black_box(&p), black_box(&v), black_box(&q))
                .ok();
            black_box(six.outputs().ok());
        }
        legs = legs.min(t.elapsed().as_nanos() as f64 / 100.0);
    }
    println!(
        "minimum of 2000 batches: 45-rule evaluation {fixed:.1} ns (fixed point), {varied:.1} ns (varied inputs; the general evaluator on the same system: {old:.1} ns); six legs push_all + outputs {legs:.1} ns; Mamdani 45 rules, centroid at resolution 200: {mam:.1} ns (varied inputs)"
    );
}
