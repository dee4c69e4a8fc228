//! A work directory with a fresh copy of the nominal calibration and the
//! shipped rig.toml using it (a rig refuses a stale calibration): shared by
//! afc-rig's tests and xtask's (`#[path]`-included there).

use std::path::Path;
use std::time::SystemTime;

/// A work directory with `configs`' nominal calibration, stamped as created
/// now, and `configs`' rig.toml using it, with `edit` applied.
pub fn fresh_workdir(configs: &Path, edit: impl FnOnce(&mut toml::Table)) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let nominal = std::fs::read_to_string(configs.join("calibration.toml")).unwrap();
    let now = rig_loop::calibration::rfc3339_utc(SystemTime::now());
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
        toml::from_str(&std::fs::read_to_string(configs.join("rig.toml")).unwrap()).unwrap();
    rig["calibration"].as_table_mut().unwrap().insert(
        "file".into(),
        toml::Value::String(dir.path().join("calibration.toml").display().to_string()),
    );
    edit(&mut rig);
    std::fs::write(dir.path().join("rig.toml"), toml::to_string(&rig).unwrap()).unwrap();
    dir
}
