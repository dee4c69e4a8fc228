//! The FLL dialect files against fuzzylite's own engine: reference outputs
//! computed by pyfuzzylite (`scripts/pyfuzzylite_reference.py`, committed in
//! `tests/data/pyfuzzylite/*.csv`) on a grid over and beyond each input's
//! range. This test reads the CSV only; it does not need Python.
//!
//! pyfuzzylite has no FIS importer: for the `.fis` files the script has this
//! project translate the file to FLL (`cargo xtask fuzzy export`) and
//! pyfuzzylite evaluates that, so those three cases check the evaluation
//! against fuzzylite's, while the FIS parsing is checked in `dialects.rs`.

use fuzzy::FuzzySystem;
#[allow(unused_imports)]
use fuzzy_interchange::{SystemFile, TunerToml};

fn check(file: &str) {
    check_within(file, |_| 1e-9);
}

/// As [`check`], to `tol(output index)` (the `.fis` Mamdani files: this
/// crate integrates exactly, pyfuzzylite samples 1000 midpoints).
fn check_within(file: &str, tol: impl Fn(usize) -> f64) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");
    // pyfuzzylite 8 fires a rule at any positive strength; fuzzylite's C++
    // engine, which the readers follow, from 1e-6.
    let sys = FuzzySystem::from_file(format!("{dir}/{file}"))
        .unwrap_or_else(|e| panic!("{e}"))
        .with_firing_threshold(0.0)
        .unwrap();
    let csv = std::fs::read_to_string(format!("{dir}/pyfuzzylite/{file}.csv")).unwrap();
    let mut lines = csv.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let names: Vec<&str> = sys
        .inputs()
        .iter()
        .map(|v| v.name.as_str())
        .chain(sys.outputs().iter().map(|v| v.name.as_str()))
        .collect();
    assert_eq!(header, names, "{file}: CSV columns");
    let n_in = sys.inputs().len();
    let mut ws = sys.workspace();
    let mut out = vec![0.0; sys.outputs().len()];
    let mut rows = 0;
    for line in lines {
        let row: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
        sys.evaluate(&row[..n_in], &mut out, &mut ws).unwrap();
        for (o, (got, want)) in out.iter().zip(&row[n_in..]).enumerate() {
            assert!(
                (got.is_nan() && want.is_nan()) || (got - want).abs() <= tol(o),
                "{file}: {got} vs fuzzylite {want} at {:?}",
                &row[..n_in]
            );
        }
        rows += 1;
    }
    assert!(rows > 1000, "{file}: only {rows} reference rows");
}

#[test]
fn fuzzylite6_shower_matches_pyfuzzylite() {
    check("fuzzylite6_shower.fll");
}

#[test]
fn fuzzylite7_approx_matches_pyfuzzylite() {
    check("fuzzylite7_approx.fll");
}

/// Output variables in premises (Mamdani, two resolutions).
#[test]
fn fuzzylite7_chained_dryer_matches_pyfuzzylite() {
    check("fuzzylite7_chained_dryer.fll");
}

/// Output variables in premises (Takagi-Sugeno, a hedge on one).
#[test]
fn fuzzylite7_chained_feeder_matches_pyfuzzylite() {
    check("fuzzylite7_chained_feeder.fll");
}

#[test]
fn fuzzylite7_anfis_arm_matches_pyfuzzylite_without_the_threshold() {
    check("fuzzylite7_anfis_arm.fll");
}

#[test]
fn fuzzylite6_mixer_fis_matches_pyfuzzylite() {
    check("fuzzylite6_mixer.fis");
}

#[test]
fn matlab_tank_fis_matches_pyfuzzylite() {
    check("matlab_tank.fis");
}

#[test]
fn octave_heater_fis_matches_pyfuzzylite() {
    check("octave_heater.fis");
}

#[test]
fn fuzzylite7_valve_mamdani_matches_pyfuzzylite() {
    check("fuzzylite7_valve_mamdani.fll");
}

#[test]
fn fuzzylite6_damper_mamdani_matches_pyfuzzylite() {
    check("fuzzylite6_damper_mamdani.fll");
}

#[test]
fn fuzzylite7_level_mamdani_matches_pyfuzzylite() {
    check("fuzzylite7_level_mamdani.fll");
}

/// Exact integral here, 1000 midpoints in pyfuzzylite: within 1e-4 of the
/// output range (`docs/fuzzy.md`).
#[test]
fn matlab_servo_mamdani_fis_matches_pyfuzzylite_to_its_resolution() {
    check_within("matlab_servo_mamdani.fis", |_| 20.0 * 1e-4);
}

#[test]
fn octave_press_mamdani_fis_matches_pyfuzzylite_to_its_resolution() {
    check_within("octave_press_mamdani.fis", |_| 2.0 * 1e-4);
}
