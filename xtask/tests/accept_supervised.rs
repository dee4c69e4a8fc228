//! `cargo xtask accept` runs through the rig's supervised loop: with the
//! shipped `rig.toml` `[supervisor]` limits the transport-delay test runs
//! (whatever its verdict), and with its following-error limit lowered below
//! what the step asks of the legs in a copy of `configs/`, the test trips as
//! it would on the rig: it could not run (exit 1), with the supervisor's
//! fault text, and the plant's truth at the end shows the valve enable off
//! and the valve commands null.

mod common;

use common::copy_dir;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const XTASK: &str = env!("CARGO_BIN_EXE_xtask");

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

/// A copy of `configs/` with `rig.toml` `[supervisor]
/// following_error_max_mm` set to `mm` (the shipped value when `None`).
fn configs_with_limit(dir: &Path, mm: Option<f64>) -> PathBuf {
    let c = dir.join("configs");
    copy_dir(&configs(), &c);
    if let Some(mm) = mm {
        let path = c.join("rig.toml");
        let mut rig: toml::Table =
            toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let sup = rig["supervisor"].as_table_mut().unwrap();
        assert!(sup.contains_key("following_error_max_mm"));
        sup.insert("following_error_max_mm".into(), toml::Value::Float(mm));
        std::fs::write(&path, toml::to_string(&rig).unwrap()).unwrap();
    }
    c
}

fn accept_delay(configs: &Path, out: &Path) -> Output {
    let o = Command::new(XTASK)
        .args(["accept", "--tests", "delay", "--controller", "afc"])
        .args(["--no-plots", "--out"])
        .arg(out)
        .arg("--configs")
        .arg(configs)
        .output()
        .unwrap();
    eprintln!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

#[test]
fn a_supervisor_limit_breached_in_the_simulated_acceptance_trips_the_test() {
    let dir = tempfile::tempdir().unwrap();
    // The shipped limits: the test runs (its verdict is its own matter).
    let shipped = configs_with_limit(&dir.path().join("shipped"), None);
    let o = accept_delay(&shipped, &dir.path().join("out-shipped"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("could not run"), "{err}");
    assert!(!err.contains("FAULT"), "{err}");

    // A following-error limit of 0.02 mm: the step's legs exceed it.
    let low = configs_with_limit(&dir.path().join("low"), Some(0.02));
    let o = accept_delay(&low, &dir.path().join("out-low"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("1 acceptance test(s) could not run"), "{err}");
    assert!(err.contains("the run stopped: FAULT at period"), "{err}");
    assert!(err.contains("following error"), "{err}");
    assert!(err.contains("exceeds 0.02 mm"), "{err}");
    assert!(
        err.contains("plant at the end: valve enable off, valve commands at most 0.000 V"),
        "{err}"
    );
}
