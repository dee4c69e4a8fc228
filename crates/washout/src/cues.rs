//! Vehicle cue files: CSV, one header row naming each column with its unit,
//! `time_s`, the specific force `fx, fy, fz` (each `_mps2` or `_g`) and the
//! body rates `wx, wy, wz` (each `_rad_s` or `_deg_s`), in the vehicle frame
//! at the motion reference point (x forward, y left, z up; at rest
//! `fz = +1 g`), any column order. `#` lines are comments; timestamps may be
//! irregular. Between rows the cue is interpolated linearly (a recording's
//! samples, not a smooth path: the washout's filters do the smoothing). The
//! whole file is checked at load; loading allocates, sampling does not.

use std::path::Path;

use motion::MotionError;
use thiserror::Error;

use crate::classical::VehicleCue;
use crate::source::CueSource;

/// Standard gravity for `_g` columns, m/s^2.
pub const G_UNIT_MPS2: f64 = 9.80665;

const COLUMNS: [&str; 6] = ["fx", "fy", "fz", "wx", "wy", "wz"];

/// A cue file refused: which file, which line (1: the header), why.
#[derive(Debug, Error)]
pub enum CueFileError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A line is refused.
    #[error("{file}:{line}: {reason}")]
    Line {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// Why.
        reason: String,
    },
}

/// A loaded cue recording.
#[derive(Debug, Clone, PartialEq)]
pub struct CueFile {
    times_s: Vec<f64>,
    cues: Vec<VehicleCue>,
    /// Interval of the last lookup (sequential sampling is O(1)).
    hint: usize,
}

/// Cell `i` of `rec` as a finite number (`header` names its column in the
/// reason).
fn cell(header: &csv::StringRecord, rec: &csv::StringRecord, i: usize) -> Result<f64, String> {
    let name = &header[i];
    let t = rec.get(i).unwrap_or("");
    let v: f64 = t
        .parse()
        .map_err(|_| format!("column `{name}`: `{t}` is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("column `{name}` is NaN or infinite"))
    }
}

fn header_layout(h: &csv::StringRecord) -> Result<(usize, [(usize, f64); 6]), String> {
    let time = h
        .iter()
        .position(|c| c == "time_s")
        .ok_or("missing column `time_s`")?;
    let mut cols = [(usize::MAX, 1.0); 6];
    for (i, c) in h.iter().enumerate() {
        if c == "time_s" {
            continue;
        }
        let (name, unit) = c.split_once('_').ok_or(format!(
            "column `{c}`: no unit suffix (fx_mps2 or fx_g, wx_rad_s or wx_deg_s, time_s)"
        ))?;
        let k = COLUMNS.iter().position(|n| *n == name).ok_or(format!(
            "unknown column `{c}` (known: time_s, fx fy fz, wx wy wz)"
        ))?;
        let scale = match (k < 3, unit) {
            (true, "mps2") => 1.0,
            (true, "g") => G_UNIT_MPS2,
            (false, "rad_s") => 1.0,
            (false, "deg_s") => 1f64.to_radians(),
            _ => {
                return Err(format!(
                    "column `{c}`: unit `{unit}` is not one this column takes"
                ));
            }
        };
        if cols[k].0 != usize::MAX {
            return Err(format!("column `{name}` given twice"));
        }
        cols[k] = (i, scale);
    }
    if let Some(k) = cols.iter().position(|c| c.0 == usize::MAX) {
        return Err(format!("missing column `{}_*`", COLUMNS[k]));
    }
    Ok((time, cols))
}

impl CueFile {
    /// Load and check a cue file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, CueFileError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CueFileError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_csv_str(&text, &file)
    }

    /// Parse and check the text of a cue file (`file` names it in errors).
    pub fn from_csv_str(text: &str, file: &str) -> Result<Self, CueFileError> {
        let err = |line: u64, reason: String| CueFileError::Line {
            file: file.to_string(),
            line,
            reason,
        };
        let mut rd = motion::file::csv_reader(text);
        let header = rd.headers().map_err(|e| err(1, e.to_string()))?.clone();
        let header_line = header.position().map_or(1, |p| p.line());
        let (time, cols) = header_layout(&header).map_err(|r| err(header_line, r))?;
        let (mut times_s, mut cues) = (Vec::new(), Vec::new());
        for rec in rd.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                err(line, format!("malformed CSV: {e}"))
            })?;
            let line = rec.position().map_or(0, |p| p.line());
            let num = |i: usize| cell(&header, &rec, i).map_err(|r| err(line, r));
            let t = num(time)?;
            if let Some(&prev) = times_s.last()
                && t <= prev
            {
                return Err(err(
                    line,
                    format!("time {t} s does not increase (previous row {prev} s)"),
                ));
            }
            let mut v = [0.0; 6];
            for k in 0..6 {
                v[k] = num(cols[k].0)? * cols[k].1;
            }
            times_s.push(t);
            cues.push(VehicleCue {
                specific_force_mps2: [v[0], v[1], v[2]],
                angular_velocity_rad_s: [v[3], v[4], v[5]],
            });
        }
        if times_s.len() < 2 {
            return Err(err(
                header_line,
                "a cue file needs at least two rows".into(),
            ));
        }
        Ok(Self {
            times_s,
            cues,
            hint: 0,
        })
    }

    /// First and last time, s.
    pub fn span_s(&self) -> (f64, f64) {
        (self.times_s[0], self.times_s[self.times_s.len() - 1])
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.times_s.len()
    }

    /// Never empty (at least two rows); for the lint.
    pub fn is_empty(&self) -> bool {
        self.times_s.is_empty()
    }
}

impl CueSource for CueFile {
    /// The cue `t_s` after the first row, linear between rows.
    fn cue(&mut self, t_s: f64) -> Result<VehicleCue, MotionError> {
        let (first_s, last_s) = self.span_s();
        if !(t_s >= 0.0 && t_s <= last_s - first_s) {
            return Err(MotionError::OutOfRange {
                t_s,
                start_s: 0.0,
                end_s: last_s - first_s,
            });
        }
        let t_s = first_s + t_s;
        let n = self.times_s.len();
        if self.times_s[self.hint] > t_s {
            self.hint = 0;
        }
        while self.hint + 2 < n && self.times_s[self.hint + 1] <= t_s {
            self.hint += 1;
        }
        let i = self.hint;
        let (t0, t1) = (self.times_s[i], self.times_s[i + 1]);
        let u = ((t_s - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let (a, b) = (&self.cues[i], &self.cues[i + 1]);
        let lerp = |x: &[f64; 3], y: &[f64; 3]| core::array::from_fn(|k| x[k] + u * (y[k] - x[k]));
        Ok(VehicleCue {
            specific_force_mps2: lerp(&a.specific_force_mps2, &b.specific_force_mps2),
            angular_velocity_rad_s: lerp(&a.angular_velocity_rad_s, &b.angular_velocity_rad_s),
        })
    }
}
