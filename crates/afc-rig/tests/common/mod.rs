//! What the HIL tests of a motion source share: a work directory with a
//! fresh calibration and the shipped rig.toml using it, and the simulated
//! plant served (`afc-rig serve-sim`) in lock-step.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

/// The binary under test, unmodified.
pub const BIN: &str = env!("CARGO_BIN_EXE_afc-rig");

/// The shipped configs.
pub fn configs() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs"))
}

/// A work directory with a fresh nominal calibration and the shipped rig.toml using it.
pub fn workdir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let nominal = std::fs::read_to_string(configs().join("calibration.toml")).unwrap();
    let now = afc_rig::calibration::rfc3339_utc(SystemTime::now());
    let fresh: Vec<String> = nominal
        .lines()
        .map(|l| {
            if l.starts_with("created_utc") {
                format!("created_utc = \"{now}\"")
            } else {
                l.to_string()
            }
        })
        .collect();
    std::fs::write(dir.path().join("calibration.toml"), fresh.join("\n") + "\n").unwrap();
    let mut rig: toml::Table =
        toml::from_str(&std::fs::read_to_string(configs().join("rig.toml")).unwrap()).unwrap();
    rig["calibration"].as_table_mut().unwrap().insert(
        "file".into(),
        toml::Value::String(dir.path().join("calibration.toml").display().to_string()),
    );
    std::fs::write(dir.path().join("rig.toml"), toml::to_string(&rig).unwrap()).unwrap();
    dir
}

/// Copy the directory `from` (recursively) to `to`, e.g. the shipped
/// configs into a test's own copy to edit.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

/// Serve the plant for `dir`'s rig.toml with the configs of `configs`;
/// returns once the tree and its socket are up.
pub fn serve(dir: &Path, configs: &Path) -> Child {
    serve_injecting(dir, configs, &[])
}

/// [`serve`] with `--inject KIND:LEG@T_S` faults.
pub fn serve_injecting(dir: &Path, configs: &Path, inject: &[&str]) -> Child {
    let mut cmd = Command::new(BIN);
    cmd.arg("serve-sim")
        .arg("--configs")
        .arg(configs)
        .arg("--rig")
        .arg(dir.join("rig.toml"))
        .arg("--tree")
        .arg(dir.join("tree"))
        .args(["--max-s", "120"]);
    for i in inject {
        cmd.args(["--inject", i]);
    }
    let child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !(dir.join("tree/sys/lockstep.sock").exists() && dir.join("tree/rig.toml").exists()) {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "serve-sim did not come up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// A per-cycle log (CSV): the header's columns and the rows.
pub struct Log {
    head: Vec<String>,
    /// The rows, as numbers (NaN where a cell is not one).
    pub rows: Vec<Vec<f64>>,
}

impl Log {
    /// Read `path`.
    pub fn read(path: &Path) -> Log {
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        let head = lines
            .next()
            .unwrap()
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| {
                l.split(',')
                    .map(|c| c.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Log { head, rows }
    }

    /// The column named `name`.
    pub fn col(&self, name: &str) -> usize {
        self.head
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.head))
    }
}
