//! `afc-rig accept` through the unmodified binary against the simulated IIO
//! tree (`afc-rig serve-sim`, lock-step): a short subset of the acceptance
//! tests (the heave step's transport delay, the heave sine's leg balance and
//! turn-around) runs through the rig's runner and shaper, and its report holds
//! figures a working rig gives; an unknown test is refused before the rig is
//! touched.

mod common;

use common::workdir;

/// `afc-rig accept --tests TESTS` against a served simulated tree: its exit
/// code, standard error and `report.json`.
fn accept(tests: &str) -> (Option<i32>, String, serde_json::Value) {
    let dir = workdir();
    let out_dir = dir.path().join("accept");
    let (mut server, out) = common::accept_served(dir.path(), &["--tests", tests, "--no-plots"]);
    let _ = server.kill();
    let _ = server.wait();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    eprintln!("{stdout}");
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(
        md.contains("`afc-rig accept`") && md.contains("Measured, not true"),
        "{md}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap())
            .unwrap();
    (out.status.code(), stderr, json)
}

/// The tests whose verdict in `report.json` is a fail.
fn failed(json: &serde_json::Value) -> Vec<String> {
    let v = json["verdicts"].as_array().unwrap();
    v.iter()
        .filter(|v| v["pass"] != true)
        .map(|v| v["test"].as_str().unwrap().to_string())
        .collect()
}

/// The transport delay alone meets its criterion on the simulated rig:
/// exit 0, every verdict a pass.
#[test]
fn accept_exits_zero_when_every_test_meets_its_criterion() {
    let (code, stderr, json) = accept("delay");
    assert_eq!(json["all_pass"], true, "{json}");
    assert!(failed(&json).is_empty(), "{json}");
    assert_eq!(code, Some(0), "{stderr}");
}

#[test]
fn accept_runs_the_delay_and_balance_tests_on_the_simulated_rig() {
    let (code, stderr, json) = accept("delay,balance");
    // The exit code follows the verdicts: 3 when a test ran and failed its
    // criterion, naming each (on the shipped settings the heave
    // turn-around's bump is at the 0.05 g line).
    let failed = failed(&json);
    assert_eq!(json["all_pass"], failed.is_empty(), "{json}");
    let want = if failed.is_empty() { 0 } else { 3 };
    assert_eq!(code, Some(want), "{stderr}");
    for t in &failed {
        assert!(
            stderr.contains("failed their criterion") && stderr.contains(t.as_str()),
            "{stderr}"
        );
    }
    assert_eq!(json["failures"].as_array().map(Vec::len), Some(0), "{json}");
    let c = &json["controllers"][0];
    assert_eq!(c["controller"], "afc");
    // Transport delay: finite, the shaper's share below it, the whole well
    // under 100 ms (a few periods of valve and oil behind a jerk-limited start).
    let d = &c["delay"];
    let delay = d["delay_ms"].as_f64().expect("no delay measured");
    let shaped = d["shaped_delay_ms"].as_f64().expect("no shaped delay");
    assert!(shaped > 0.0 && shaped < delay && delay < 100.0, "{d}");
    // Leg balance in the heave sine: the six measured legs' errors spread by
    // a few millimetres at most (the simulation's larger figure holds the
    // LVDTs' calibration error, which a rig cannot see: docs/results.md).
    let lb = &c["leg_balance"];
    let spread = lb["spread_peak_mm"].as_f64().unwrap();
    assert!(spread > 0.0 && spread < 3.0, "{lb}");
    // The heave sine's acceleration, from the differentiated measured pose
    // and conditioned, peaks near the ideal A w^2 at the reversals (plus the
    // LVDT noise the differentiation lifts: at most twice the ideal); the
    // bump stands below 0.15 g.
    let turn = c["turnaround"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["axis"] == "z")
        .expect("no heave turn-around");
    let ideal = turn["filtered_g"]["peak_ideal"].as_f64().unwrap();
    let peak = turn["filtered_g"]["peak_measured"].as_f64().unwrap();
    assert!(
        (ideal - 0.1 * std::f64::consts::PI.powi(2) / 9.80665).abs() < 1e-3,
        "{turn}"
    );
    assert!(peak > 0.8 * ideal && peak < 2.0 * ideal, "{turn}");
    assert!(
        turn["filtered_g"]["at_reversal"].as_f64().unwrap() < 0.15,
        "{turn}"
    );
}

#[test]
fn an_unknown_test_is_refused_before_the_rig_is_touched() {
    let dir = workdir();
    // No plant served: the refusal comes before the rig is opened.
    let out = common::afc_rig(
        &["accept", "--tests", "delay,wobble"],
        &dir.path().join("rig.toml"),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("`wobble` names no acceptance test"), "{err}");
}
