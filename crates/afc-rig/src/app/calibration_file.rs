//! The calibration file on disk: loaded and its age checked before a run
//! (`run`, `accept`, `check`, `identify`), and written atomically
//! (`calibrate`, `identify`): a reader, or a process killed at any point,
//! sees a complete file, the previous one kept as `.prev`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use afc::Calibration;
use rig_config::RigConfig;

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

/// Why the calibration file was refused.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationFileRefused {
    /// Missing or malformed (the controller's loader says which).
    #[error("{0}")]
    Load(#[from] afc::ConfigError),
    /// Too old, in the future, or an unreadable timestamp.
    #[error("{}", path.display())]
    Age {
        /// The file.
        path: PathBuf,
        /// Why (the error's `source()`, not repeated in its message).
        #[source]
        source: AgeError,
    },
}

/// Load the calibration the config names (the controller's own loader) and
/// check its age.
pub fn load_calibration(
    cfg: &RigConfig,
    now: SystemTime,
) -> Result<Calibration, CalibrationFileRefused> {
    let path = &cfg.calibration.file;
    let cal = Calibration::load(path)?;
    check_age(&cal.created_utc, now, cfg.calibration.max_age_s).map_err(|source| {
        CalibrationFileRefused::Age {
            path: path.clone(),
            source,
        }
    })?;
    Ok(cal)
}

/// The calibration's timestamp is not acceptable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AgeError {
    /// Not RFC 3339.
    #[error("created_utc = {0:?} is not an RFC 3339 time")]
    Unparsable(String),
    /// Older than allowed.
    #[error("calibration is {:.1} days old (created {created}), the limit is {:.1} days: run `afc-rig calibrate`", age_s / 86_400.0, max_s / 86_400.0)]
    TooOld {
        /// When it was made.
        created: String,
        /// Its age, s.
        age_s: f64,
        /// The limit, s.
        max_s: f64,
    },
    /// Made more than a day in the future: the clock or the file is wrong.
    #[error("calibration claims to be made {:.1} days in the future (created {created}): check the system clock", ahead_s / 86_400.0)]
    InTheFuture {
        /// When it claims to be made.
        created: String,
        /// How far ahead, s.
        ahead_s: f64,
    },
}

/// Refuse a calibration older than `max_age_s` at time `now`.
pub fn check_age(created_utc: &str, now: SystemTime, max_age_s: f64) -> Result<(), AgeError> {
    let t = parse_rfc3339(created_utc).ok_or_else(|| AgeError::Unparsable(created_utc.into()))?;
    match now.duration_since(t) {
        Ok(age) => {
            let age_s = age.as_secs_f64();
            if age_s > max_age_s {
                return Err(AgeError::TooOld {
                    created: created_utc.into(),
                    age_s,
                    max_s: max_age_s,
                });
            }
            Ok(())
        }
        Err(e) => {
            let ahead_s = e.duration().as_secs_f64();
            if ahead_s > 86_400.0 {
                return Err(AgeError::InTheFuture {
                    created: created_utc.into(),
                    ahead_s,
                });
            }
            Ok(())
        }
    }
}

/// Parse RFC 3339 (`YYYY-MM-DDTHH:MM:SS[.frac](Z|+HH:MM|-HH:MM)`).
pub fn parse_rfc3339(s: &str) -> Option<SystemTime> {
    let b = s.trim().as_bytes();
    let num = |r: core::ops::Range<usize>| -> Option<i64> {
        let t = core::str::from_utf8(b.get(r)?).ok()?;
        if !t.bytes().all(|c| c.is_ascii_digit()) {
            return None;
        }
        t.parse().ok()
    };
    let (y, mo, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (h, mi, sec) = (num(11..13)?, num(14..16)?, num(17..19)?);
    if b.get(4) != Some(&b'-')
        || b.get(7) != Some(&b'-')
        || !matches!(b.get(10), Some(b'T' | b't' | b' '))
    {
        return None;
    }
    if !(1..=12).contains(&mo) || !(1..=31).contains(&d) || h > 23 || mi > 59 || sec > 60 {
        return None;
    }
    let mut i = 19;
    let mut frac = 0.0;
    if b.get(i) == Some(&b'.') {
        let start = i + 1;
        i = start;
        while b.get(i).is_some_and(|c| c.is_ascii_digit()) {
            i += 1;
        }
        frac = format!("0.{}", core::str::from_utf8(b.get(start..i)?).ok()?)
            .parse()
            .ok()?;
    }
    let offset_s = match b.get(i) {
        Some(b'Z' | b'z') if i + 1 == b.len() => 0,
        Some(c @ (b'+' | b'-')) if i + 6 == b.len() => {
            let oh = num(i + 1..i + 3)?;
            let om = num(i + 4..i + 6)?;
            let o = oh * 3600 + om * 60;
            if *c == b'+' { o } else { -o }
        }
        _ => return None,
    };
    let secs = days_from_civil(y, mo, d) * 86_400 + h * 3600 + mi * 60 + sec - offset_s;
    if secs < 0 {
        return None;
    }
    Some(UNIX_EPOCH + Duration::from_secs(secs as u64) + Duration::from_secs_f64(frac))
}

// Howard Hinnant's civil-calendar algorithms (proleptic Gregorian).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

#[cfg(test)]
mod tests {
    use super::*;
    use rig_loop::calibration::rfc3339_utc;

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

    #[test]
    fn rfc3339_both_ways() {
        let t = UNIX_EPOCH + Duration::from_secs(1_797_065_400); // 2026-12-12T08:50:00Z
        assert_eq!(rfc3339_utc(t), "2026-12-12T08:50:00Z");
        assert_eq!(parse_rfc3339("2026-12-12T08:50:00Z"), Some(t));
        assert_eq!(parse_rfc3339("2026-12-12T10:50:00+02:00"), Some(t));
        assert_eq!(
            parse_rfc3339("2026-12-12T08:50:00.5Z"),
            Some(t + Duration::from_millis(500))
        );
        assert_eq!(parse_rfc3339("1970-01-01T00:00:00Z"), Some(UNIX_EPOCH));
        assert_eq!(
            parse_rfc3339("2024-02-29T00:00:00Z")
                .map(rfc3339_utc)
                .as_deref(),
            Some("2024-02-29T00:00:00Z")
        );
        for bad in [
            "2026-13-01T00:00:00Z",
            "2026-12-12 08:50",
            "yesterday",
            "2026-12-12T08:50:00",
        ] {
            assert_eq!(parse_rfc3339(bad), None, "{bad}");
        }
    }

    #[test]
    fn age_check() {
        let now = parse_rfc3339("2026-12-12T00:00:00Z").unwrap();
        let day = 86_400.0;
        assert!(check_age("2026-12-01T00:00:00Z", now, 30.0 * day).is_ok());
        let e = check_age("2026-10-01T00:00:00Z", now, 30.0 * day).unwrap_err();
        assert!(matches!(e, AgeError::TooOld { .. }));
        assert!(e.to_string().contains("72.0 days old"), "{e}");
        assert!(matches!(
            check_age("2027-01-01T00:00:00Z", now, 30.0 * day),
            Err(AgeError::InTheFuture { .. })
        ));
        assert!(
            check_age("2026-12-12T06:00:00Z", now, 30.0 * day).is_ok(),
            "a few hours of clock skew is fine"
        );
        assert!(matches!(
            check_age("soon", now, day),
            Err(AgeError::Unparsable(_))
        ));
    }
}
