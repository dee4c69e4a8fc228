//! `afc-rig identify` through the unmodified binary against the simulated IIO
//! tree (`afc-rig serve-sim`, lock-step): the users' rig-side criterion. The
//! served plant's valves are 25 % above the datasheet (so the datasheet the
//! rig believes is 20 % low) with the shipped per-leg spread around that; the
//! identification, under the supervisor, must find every leg's flow gain in
//! both directions within 2 %. A fault during the steps must stop the
//! platform and write nothing.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::{configs, copy_dir, serve_injecting, workdir};

/// The plant's valves against the datasheet's (the rig believes 1 / 1.25).
const PLANT_OVER_DATASHEET: f64 = 1.25;

/// The shipped configs with the plant's per-leg flow gains scaled; returns
/// the directory and the per-leg multipliers on the datasheet.
fn plant_configs(dir: &Path) -> (PathBuf, [f64; 6]) {
    let out = dir.join("plant-configs");
    copy_dir(&configs(), &out);
    let path = out.join("plant.toml");
    let mut plant: toml::Table = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let legs = plant["hydraulics_per_leg"].as_table_mut().unwrap();
    let scale: Vec<f64> = legs["flow_gain_scale"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_float().unwrap() * PLANT_OVER_DATASHEET)
        .collect();
    legs.insert(
        "flow_gain_scale".into(),
        toml::Value::Array(scale.iter().map(|&s| toml::Value::Float(s)).collect()),
    );
    std::fs::write(&path, toml::to_string(&plant).unwrap()).unwrap();
    (out, scale.try_into().unwrap())
}

/// The calibration a `calibrate` run would leave: the plant's true LVDT law
/// (`afc-rig calibrate` finds it to ~0.1 mm; its own tests), Hall nominal.
fn calibrated(dir: &Path, plant: &Path) {
    let truth: toml::Table =
        toml::from_str(&std::fs::read_to_string(plant.join("plant.toml")).unwrap()).unwrap();
    let path = dir.join("calibration.toml");
    let mut cal: toml::Table = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let lvdt = cal["lvdt"].as_table_mut().unwrap();
    for key in ["gain_m_per_v", "offset_m"] {
        lvdt.insert(key.into(), truth["lvdt"][key].clone());
    }
    std::fs::write(&path, toml::to_string(&cal).unwrap()).unwrap();
}

fn identify(dir: &Path, out: &Path) -> Output {
    common::afc_rig(
        &["identify", "--out", out.to_str().unwrap()],
        &dir.join("tree/rig.toml"),
    )
}

fn run_against(inject: &[&str]) -> (tempfile::TempDir, Output, [f64; 6]) {
    let dir = workdir();
    let (plant, scale) = plant_configs(dir.path());
    calibrated(dir.path(), &plant);
    let mut server = serve_injecting(dir.path(), &plant, inject);
    let out = identify(dir.path(), &dir.path().join("identified.toml"));
    let _ = server.kill();
    let _ = server.wait();
    (dir, out, scale)
}

#[test]
fn identify_recovers_every_legs_flow_gain_within_two_percent() {
    let (dir, out, scale) = run_against(&[]);
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    println!("{text}");
    let cal = afc::Calibration::load(dir.path().join("identified.toml")).unwrap();
    let id = cal.valve.expect("a [valve] section");
    let hydraulics = hydraulic_model::load_params(configs().join("hydraulics.toml")).unwrap();
    let kq = hydraulics.valve.flow_gain_m3_s_per_sqrt_pa;
    for (leg, s) in scale.iter().enumerate() {
        let truth = kq * s;
        for (dir, got) in [
            ("extend", id.flow_gain_extend[leg]),
            ("retract", id.flow_gain_retract[leg]),
        ] {
            let err = got / truth - 1.0;
            println!("leg {} {dir}: {:+.2} %", leg + 1, err * 100.0);
            assert!(
                err.abs() < 0.02,
                "leg {} {dir}: {:+.2} %",
                leg + 1,
                err * 100.0
            );
        }
    }
    // The LVDT fits are carried over untouched.
    let before = afc::Calibration::load(dir.path().join("calibration.toml")).unwrap();
    assert_eq!(cal.lvdt, before.lvdt);
}

#[test]
fn a_fault_during_the_steps_stops_the_platform_and_writes_nothing() {
    // The steps run from about 1.66 s to 3.46 s of the served plant's time
    // (the first test prints it).
    let (dir, out, _) = run_against(&["lvdt-stuck:3@2.56"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("valve steps") && !stderr.contains("back to mid-stroke"),
        "the fault should have come during the steps: {stderr}"
    );
    assert!(
        stderr.contains("identification aborted, platform stopped") && stderr.contains("leg 3"),
        "{stderr}"
    );
    assert!(!dir.path().join("identified.toml").exists());
    println!("{stderr}");
}
