//! The calibration file written atomically (`afc-rig calibrate`,
//! `afc-rig identify`): a reader, or a process killed at any point, sees a
//! complete file, the previous one kept as `.prev`.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Writing the calibration failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {what}: {source}", path.display())]
pub struct WriteError {
    /// The file being written.
    pub path: PathBuf,
    /// The step that failed.
    pub what: &'static str,
    /// The OS error.
    pub source: std::io::Error,
}

/// `path` with `suffix` appended to its file name.
pub fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(suffix);
    path.with_file_name(name)
}

/// Write `text` to `path` atomically: a temporary file in the same directory,
/// flushed to disk, then renamed over `path`. If `path` existed, its old
/// contents are kept as `<path>.prev` first, the same way (copied to a
/// temporary file, flushed, renamed). A reader, or a process killed at any
/// point, sees either the old or the new `path` and either the older or the
/// previous `.prev`, each complete, never an empty or partial one.
pub fn write_atomic(path: &Path, text: &str) -> Result<(), WriteError> {
    let err = |what, source| WriteError {
        path: path.to_path_buf(),
        what,
        source,
    };
    let tmp = sibling(path, ".tmp");
    write_synced(&tmp, text.as_bytes(), TMP_STEPS).map_err(|(what, e)| err(what, e))?;
    if path.exists() {
        let old = std::fs::read(path).map_err(|e| err("reading the previous file", e))?;
        let prev_tmp = sibling(path, ".prev.tmp");
        write_synced(&prev_tmp, &old, PREV_STEPS).map_err(|(what, e)| err(what, e))?;
        std::fs::rename(&prev_tmp, sibling(path, ".prev"))
            .map_err(|e| err("renaming the previous file's copy to .prev", e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| err("renaming the temporary file into place", e))?;
    if let Some(dir) = path.parent()
        && let Ok(d) = std::fs::File::open(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        })
    {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The steps of [`write_synced`] as its errors name them.
type Steps = [&'static str; 3];
const TMP_STEPS: Steps = [
    "creating the temporary file",
    "writing the temporary file",
    "flushing the temporary file",
];
const PREV_STEPS: Steps = [
    "creating the previous file's copy",
    "writing the previous file's copy",
    "flushing the previous file's copy",
];

/// Create `tmp`, write `bytes`, flush them to disk; on failure, the step
/// that failed (from `steps`).
fn write_synced(
    tmp: &Path,
    bytes: &[u8],
    steps: Steps,
) -> Result<(), (&'static str, std::io::Error)> {
    let mut f = std::fs::File::create(tmp).map_err(|e| (steps[0], e))?;
    f.write_all(bytes).map_err(|e| (steps[1], e))?;
    f.sync_all().map_err(|e| (steps[2], e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_keeps_previous() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("calibration.toml");
        write_atomic(&p, "first\n").unwrap();
        assert!(!sibling(&p, ".prev").exists());
        write_atomic(&p, "second\n").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "second\n");
        assert_eq!(
            std::fs::read_to_string(sibling(&p, ".prev")).unwrap(),
            "first\n"
        );
        assert!(!sibling(&p, ".tmp").exists());
        let e = write_atomic(&d.path().join("no/such/dir/c.toml"), "x")
            .unwrap_err()
            .to_string();
        assert!(e.contains("creating the temporary file"), "{e}");
    }
}
