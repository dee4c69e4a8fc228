//! The OMCT's two runners agree: `cargo xtask accept --tests omct` (the
//! rig's supervised runner on hal-sim's `SimRig`, measured from the plant's
//! truth) and `afc-rig
//! accept --tests omct` (the rig's supervised runner over the simulated IIO
//! tree, `afc-rig serve-sim`, measured from the LVDTs' pose), on the same
//! selection (the heave test at three frequencies), controller (afc), period
//! (the rig's 1 ms) and model (no model error, as a rig runs), give the same
//! gains within [`GAIN_TOL_DB`] and phases within [`PHASE_TOL_DEG`], and the
//! same verdict.
//!
//! The rig side runs in this process through `afc_rig::app` (what the
//! binary's `serve-sim` and `accept` call; the binary itself is tested in
//! `crates/afc-rig/tests/hil_omct.rs`).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use afc_rig::app::accept::AcceptOptions;
use afc_rig::app::accept_omct::OmctOptions;
use afc_rig::app::common::RunOptions;
use motion_accept::omct;

#[path = "../../crates/afc-rig/tests/common/workdir.rs"]
mod workdir;

const XTASK: &str = env!("CARGO_BIN_EXE_xtask");
const TESTS: &str = "6";
const FREQS: &str = "2.512,6.310,15.849";
/// The two runners' gains apart, dB: the rig's start (settle, approach from
/// the park pose, the polarity pulse) and its measurement (the LVDTs'
/// nominal calibration and noise, the pose differentiated) against the
/// truth's twist; a fifth of the criterion's 1 dB ...
const GAIN_TOL_DB: f64 = 0.2;
/// ... and phases, deg (a fifth of the criterion's 15 deg).
const PHASE_TOL_DEG: f64 = 3.0;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

/// A work directory with a fresh copy of the nominal calibration and the
/// shipped rig.toml using it (a rig refuses a stale calibration).
fn workdir() -> tempfile::TempDir {
    workdir::fresh_workdir(&configs(), |_| {})
}

fn run_options(rig: PathBuf) -> RunOptions {
    RunOptions::new(
        configs(),
        rig,
        "paper-sine-1ms".into(),
        afc::ControllerKind::Afc,
    )
}

/// `afc-rig accept --tests omct` on the simulated tree: its `omct.json`.
fn rig_omct(dir: &Path) -> serde_json::Value {
    let tree = dir.join("tree");
    let serve_opts = run_options(dir.join("rig.toml"));
    let t = tree.clone();
    let server = std::thread::spawn(move || {
        afc_rig::app::serve_sim::serve_sim(&serve_opts, &t, false, &[], 120.0, false)
    });
    let start = Instant::now();
    while !(tree.join("sys/lockstep.sock").exists() && tree.join("rig.toml").exists()) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "serve-sim did not come up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = dir.join("rig");
    let a = AcceptOptions {
        tests: vec![],
        out: out.clone(),
        no_plots: true,
        traces: false,
        omct: Some(OmctOptions {
            tests: omct::select_tests(TESTS).unwrap(),
            freqs: omct::select_freqs(FREQS).unwrap(),
            traces: None,
        }),
    };
    let outcome = afc_rig::app::accept::accept(&run_options(tree.join("rig.toml")), &a).unwrap();
    assert!(
        outcome.fault.is_none() && outcome.failures.is_empty(),
        "{outcome:?}"
    );
    server.join().unwrap().unwrap();
    serde_json::from_str(&std::fs::read_to_string(out.join("omct.json")).unwrap()).unwrap()
}

/// `cargo xtask accept --tests omct` at the rig's period and model: its
/// exit code and `omct.json`.
fn xtask_omct(dir: &Path) -> (Option<i32>, serde_json::Value) {
    let out = dir.join("xtask");
    let o = Command::new(XTASK)
        .args([
            "accept",
            "--tests",
            "omct",
            "--omct-tests",
            TESTS,
            "--omct-freqs",
            FREQS,
        ])
        .args([
            "--controller",
            "afc",
            "--period",
            "0.001",
            "--model-error",
            "0",
        ])
        .args(["--no-plots", "--out"])
        .arg(&out)
        .arg("--configs")
        .arg(configs())
        .output()
        .unwrap();
    eprintln!("{}", String::from_utf8_lossy(&o.stdout));
    let json = std::fs::read_to_string(out.join("omct.json")).unwrap();
    (o.status.code(), serde_json::from_str(&json).unwrap())
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn the_rig_and_the_simulation_measure_the_same_omct() {
    let dir = workdir();
    let rig = rig_omct(dir.path());
    let (code, sim) = xtask_omct(dir.path());
    let (rc, sc) = (
        &rig["reports"][0]["curves"][0],
        &sim["reports"][0]["curves"][0],
    );
    let (rg, sg) = (floats(&rc["gain_db"]), floats(&sc["gain_db"]));
    let (rp, sp) = (floats(&rc["phase_deg"]), floats(&sc["phase_deg"]));
    // The same reference: the washout alone at the same period.
    assert_eq!(rc["reference_gain_db"], sc["reference_gain_db"]);
    assert_eq!(rg.len(), 3);
    for k in 0..rg.len() {
        let dp = (rp[k] - sp[k] + 180.0).rem_euclid(360.0) - 180.0;
        eprintln!(
            "{} rad/s: rig {:.3} dB {:.2} deg, xtask {:.3} dB {:.2} deg",
            rc["w_rad_s"][k], rg[k], rp[k], sg[k], sp[k]
        );
        assert!((rg[k] - sg[k]).abs() <= GAIN_TOL_DB, "gain at {k}");
        assert!(dp.abs() <= PHASE_TOL_DEG, "phase at {k}");
    }
    // The same verdict, and xtask's exit code follows it.
    let pass = sim["all_pass"].as_bool().unwrap();
    assert_eq!(rig["all_pass"], pass, "rig {rig}\nxtask {sim}");
    assert_eq!(code, Some(if pass { 0 } else { 1 }));
}
