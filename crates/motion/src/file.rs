//! Trajectory files: CSV, one header row naming each column with its unit,
//! `time_s` plus either the pose (`x_m, y_m, z_m`, `roll`, `pitch`, `yaw` each
//! `_deg` or `_rad`, any column order) or six leg lengths `leg1_m .. leg6_m`
//! (turned into poses by forward kinematics, warm-started row to row). Lines
//! starting with `#` are comments. Timestamps may be irregular.
//!
//! Interpolation: a natural cubic spline per pose axis. It is C2, so the
//! feed-forward velocity is smooth and the acceleration continuous (piecewise
//! linear) with bounded jerk, and it passes through every row; a quintic Hermite
//! would need derivatives the files do not carry. The whole file is checked at
//! load: every row, and the spline between rows (the velocity's extremum inside
//! each interval, the acceleration at the rows, where a cubic has its extrema),
//! against the workspace and the per-axis limits; the first offending row is
//! named with its line. Loading allocates; sampling does not.

use std::path::Path;

use stewart_kin::{FkOptions, LEGS, Vector6};
use thiserror::Error;

use crate::shaper::AxisLimits;
use crate::source::{MotionError, MotionSample, MotionSource, WorkspaceCheck};

/// The pose axes' column names (without the unit suffix) and their order in `q`.
const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];
/// Points checked inside each interval for the workspace (besides the rows).
const WORKSPACE_SUBSAMPLES: usize = 4;

/// Why a row (or the header, line 1) is refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RowReason {
    /// A needed column is absent.
    #[error(
        "missing column `{0}` (need time_s and x_m, y_m, z_m, roll/pitch/yaw _deg or _rad; or time_s and leg1_m..leg6_m)"
    )]
    MissingColumn(String),
    /// A column that is neither known nor unit-suffixed as expected.
    #[error("unknown column `{0}` (a unit suffix _m, _deg, _rad, _s is part of the name)")]
    UnknownColumn(String),
    /// A field that does not parse.
    #[error("column `{column}`: `{text}` is not a number")]
    NotANumber {
        /// The column.
        column: String,
        /// The field.
        text: String,
    },
    /// A NaN or infinity.
    #[error("column `{0}` is NaN or infinite")]
    NonFinite(String),
    /// Wrong number of fields, or unreadable CSV.
    #[error("malformed CSV: {0}")]
    Csv(String),
    /// `time_s` is not larger than the previous row's.
    #[error("time {t_s} s does not increase (previous row {prev_s} s)")]
    TimeNotIncreasing {
        /// This row's time.
        t_s: f64,
        /// The previous row's time.
        prev_s: f64,
    },
    /// Fewer than two rows.
    #[error("a trajectory needs at least two rows")]
    TooShort,
    /// The legs of this row describe no pose.
    #[error("the leg lengths describe no pose: {0}")]
    NoPose(String),
    /// Out of the workspace (on the row or on the spline after it).
    #[error("{0}")]
    Workspace(MotionError),
    /// The spline's velocity or acceleration on an axis exceeds its limit.
    #[error("{axis} {what} {value:.4} exceeds the limit {limit} (on the spline after this row)")]
    AboveLimit {
        /// `x`, `y`, `z`, `roll`, `pitch`, `yaw`.
        axis: &'static str,
        /// `velocity` or `acceleration`.
        what: &'static str,
        /// The value, SI.
        value: f64,
        /// The limit, SI.
        limit: f64,
    },
}

/// A trajectory file refused: which file, which line, why.
#[derive(Debug, Error)]
pub enum FileError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A row (line 1: the header) is refused.
    #[error("{file}:{line}: {reason}")]
    Row {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// Why.
        reason: RowReason,
    },
}

/// Which columns carry what.
enum Layout {
    /// Column index of each pose axis and its scale to SI.
    Pose([(usize, f64); 6]),
    /// Column index of each leg.
    Legs([usize; LEGS]),
}

fn parse_header(h: &csv::StringRecord) -> Result<(usize, Layout), RowReason> {
    let find = |name: &str| h.iter().position(|c| c == name);
    let time = find("time_s").ok_or_else(|| RowReason::MissingColumn("time_s".into()))?;
    for c in h.iter() {
        let known = c == "time_s"
            || (1..=LEGS).any(|i| c == format!("leg{i}_m"))
            || AXES.iter().any(|a| {
                [format!("{a}_m"), format!("{a}_deg"), format!("{a}_rad")]
                    .iter()
                    .any(|n| n == c)
            });
        if !known {
            return Err(RowReason::UnknownColumn(c.into()));
        }
    }
    if find("leg1_m").is_some() {
        let mut legs = [0; LEGS];
        for (i, l) in legs.iter_mut().enumerate() {
            let name = format!("leg{}_m", i + 1);
            *l = find(&name).ok_or(RowReason::MissingColumn(name))?;
        }
        return Ok((time, Layout::Legs(legs)));
    }
    let mut cols = [(0, 1.0); 6];
    for (k, a) in AXES.iter().enumerate() {
        cols[k] = if k < 3 {
            (
                find(&format!("{a}_m"))
                    .ok_or_else(|| RowReason::MissingColumn(format!("{a}_m")))?,
                1.0,
            )
        } else if let Some(i) = find(&format!("{a}_deg")) {
            (i, core::f64::consts::PI / 180.0)
        } else {
            (
                find(&format!("{a}_rad"))
                    .ok_or_else(|| RowReason::MissingColumn(format!("{a}_deg or {a}_rad")))?,
                1.0,
            )
        };
    }
    Ok((time, Layout::Pose(cols)))
}

fn field(rec: &csv::StringRecord, h: &csv::StringRecord, i: usize) -> Result<f64, RowReason> {
    let text = rec.get(i).unwrap_or("");
    let v: f64 = text.parse().map_err(|_| RowReason::NotANumber {
        column: h[i].into(),
        text: text.into(),
    })?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(RowReason::NonFinite(h[i].into()))
    }
}

/// A checked trajectory: knots and the spline's second derivatives per axis.
#[derive(Debug, Clone)]
pub struct TrajectoryFile {
    t: Vec<f64>,
    q: Vec<Vector6>,
    m: Vec<Vector6>,
    lines: Vec<u64>,
    cursor: usize,
}

impl TrajectoryFile {
    /// Reads and checks `path` (see the module doc) against `check` and `limits`.
    pub fn load(
        path: impl AsRef<Path>,
        check: &WorkspaceCheck,
        limits: &[AxisLimits; 6],
    ) -> Result<Self, FileError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| FileError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_csv_str(&text, &file, check, limits)
    }

    /// Parses and checks CSV text; `file` names it in errors.
    pub fn from_csv_str(
        text: &str,
        file: &str,
        check: &WorkspaceCheck,
        limits: &[AxisLimits; 6],
    ) -> Result<Self, FileError> {
        let row = |line: u64, reason| FileError::Row {
            file: file.into(),
            line,
            reason,
        };
        let mut rd = csv_reader(text);
        let header = rd
            .headers()
            .map_err(|e| row(1, RowReason::Csv(e.to_string())))?
            .clone();
        let header_line = rd.position().line().saturating_sub(1).max(1);
        let (time, layout) = parse_header(&header).map_err(|r| row(header_line, r))?;
        let (mut t, mut q, mut lines) = (Vec::new(), Vec::new(), Vec::new());
        let mut guess = check.geometry().home();
        for rec in rd.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                row(line, RowReason::Csv(e.to_string()))
            })?;
            let line = rec.position().map_or(0, |p| p.line());
            let ti = field(&rec, &header, time).map_err(|r| row(line, r))?;
            if let Some(&prev_s) = t.last()
                && ti <= prev_s
            {
                return Err(row(line, RowReason::TimeNotIncreasing { t_s: ti, prev_s }));
            }
            let pose = match &layout {
                Layout::Pose(cols) => {
                    let mut p = Vector6::zeros();
                    for (k, &(i, scale)) in cols.iter().enumerate() {
                        p[k] = scale * field(&rec, &header, i).map_err(|r| row(line, r))?;
                    }
                    p
                }
                Layout::Legs(cols) => {
                    let mut l = Vector6::zeros();
                    for (k, &i) in cols.iter().enumerate() {
                        l[k] = field(&rec, &header, i).map_err(|r| row(line, r))?;
                    }
                    let sol = check
                        .geometry()
                        .forward_kinematics(&l, &guess, &FkOptions::default())
                        .map_err(|e| row(line, RowReason::NoPose(e.to_string())))?;
                    guess = sol.pose;
                    sol.pose.to_vector()
                }
            };
            t.push(ti);
            q.push(pose);
            lines.push(line);
        }
        if t.len() < 2 {
            return Err(row(rd.position().line(), RowReason::TooShort));
        }
        let m = natural_spline(&t, &q);
        let traj = Self {
            t,
            q,
            m,
            lines,
            cursor: 0,
        };
        traj.check_all(check, limits)
            .map_err(|(line, r)| row(line, r))?;
        Ok(traj)
    }

    /// First and last time, s.
    pub fn time_range_s(&self) -> (f64, f64) {
        (self.t[0], self.t[self.t.len() - 1])
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.t.len()
    }

    /// The spline on interval `i` at `t`: pose, velocity, acceleration.
    fn eval(&self, i: usize, t: f64) -> MotionSample {
        let h = self.t[i + 1] - self.t[i];
        let b = (t - self.t[i]) / h;
        let a = 1.0 - b;
        let (q0, q1, m0, m1) = (&self.q[i], &self.q[i + 1], &self.m[i], &self.m[i + 1]);
        MotionSample {
            pose: q0 * a + q1 * b + (m0 * (a * a * a - a) + m1 * (b * b * b - b)) * (h * h / 6.0),
            velocity: (q1 - q0) / h
                + (m1 * (3.0 * b * b - 1.0) - m0 * (3.0 * a * a - 1.0)) * (h / 6.0),
            acceleration: m0 * a + m1 * b,
        }
    }

    /// Interval containing `t` (cursor first: playback is monotone).
    fn interval(&mut self, t: f64) -> usize {
        let n = self.t.len() - 1;
        let c = self.cursor.min(n - 1);
        let i = if self.t[c] <= t && t <= self.t[c + 1] {
            c
        } else if c + 2 <= n && self.t[c + 1] <= t && t <= self.t[c + 2] {
            c + 1
        } else {
            self.t
                .partition_point(|&x| x <= t)
                .saturating_sub(1)
                .min(n - 1)
        };
        self.cursor = i;
        i
    }

    fn check_all(
        &self,
        check: &WorkspaceCheck,
        limits: &[AxisLimits; 6],
    ) -> Result<(), (u64, RowReason)> {
        for i in 0..self.t.len() - 1 {
            let line = self.lines[i];
            let (t0, h) = (self.t[i], self.t[i + 1] - self.t[i]);
            for k in 0..=WORKSPACE_SUBSAMPLES {
                let t = t0 + h * k as f64 / (WORKSPACE_SUBSAMPLES + 1) as f64;
                check
                    .check(t, &self.eval(i, t))
                    .map_err(|e| (line, RowReason::Workspace(e)))?;
            }
            for (k, lim) in limits.iter().enumerate() {
                let (m0, m1) = (self.m[i][k], self.m[i + 1][k]);
                let mut ts = [t0, t0 + h, t0];
                // Velocity extremum where the (linear) acceleration crosses zero.
                if m0 * m1 < 0.0 {
                    ts[2] = t0 + h * m0 / (m0 - m1);
                }
                for t in ts {
                    let s = self.eval(i, t);
                    for (what, value, limit) in [
                        ("velocity", s.velocity[k], lim.velocity()),
                        ("acceleration", s.acceleration[k], lim.acceleration()),
                    ] {
                        if value.abs() > limit {
                            return Err((
                                line,
                                RowReason::AboveLimit {
                                    axis: AXES[k],
                                    what,
                                    value,
                                    limit,
                                },
                            ));
                        }
                    }
                }
            }
        }
        let last = self.t.len() - 1;
        check
            .check(self.t[last], &self.eval(last - 1, self.t[last]))
            .map_err(|e| (self.lines[last], RowReason::Workspace(e)))?;
        Ok(())
    }
}

impl MotionSource for TrajectoryFile {
    /// The spline at file time `t_s`; outside the file's time range refused.
    fn sample(&mut self, t_s: f64) -> Result<MotionSample, MotionError> {
        let (start_s, end_s) = self.time_range_s();
        if !t_s.is_finite() {
            return Err(MotionError::NonFinite { t_s, what: "time" });
        }
        if t_s < start_s || t_s > end_s {
            return Err(MotionError::OutOfRange {
                t_s,
                start_s,
                end_s,
            });
        }
        let i = self.interval(t_s);
        Ok(self.eval(i, t_s))
    }
}

/// A [`TrajectoryFile`] played from its first row (time 0 = the first row's
/// time); after its last row it holds the last pose at rest. What `cargo xtask
/// sim --motion` and `afc-rig run --motion` feed to the shaper.
#[derive(Debug, Clone)]
pub struct Playback {
    file: TrajectoryFile,
    start_s: f64,
    end_s: f64,
}

impl Playback {
    /// Play `file` from its first row.
    pub fn new(file: TrajectoryFile) -> Self {
        let (start_s, end_s) = file.time_range_s();
        Self {
            file,
            start_s,
            end_s,
        }
    }

    /// The file's duration, s.
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }

    /// The file's own sample at playback time `t_s` (clamped to its range).
    pub fn file_sample(&mut self, t_s: f64) -> Result<MotionSample, MotionError> {
        self.file.sample((self.start_s + t_s).min(self.end_s))
    }
}

impl MotionSource for Playback {
    fn sample(&mut self, t_s: f64) -> Result<MotionSample, MotionError> {
        let mut s = self.file_sample(t_s)?;
        if self.start_s + t_s > self.end_s {
            s.velocity = Vector6::zeros();
            s.acceleration = Vector6::zeros();
        }
        Ok(s)
    }
}

/// Second derivatives of the natural cubic spline through `(t, q)` (Thomas algorithm).
fn natural_spline(t: &[f64], q: &[Vector6]) -> Vec<Vector6> {
    let n = t.len();
    let mut m = vec![Vector6::zeros(); n];
    if n < 3 {
        return m;
    }
    // Rows i = 1..n-2: h0 m_{i-1} + 2 (h0 + h1) m_i + h1 m_{i+1} = 6 (d1 - d0).
    let mut c = vec![0.0; n];
    let mut d = vec![Vector6::zeros(); n];
    for i in 1..n - 1 {
        let (h0, h1) = (t[i] - t[i - 1], t[i + 1] - t[i]);
        let rhs = ((q[i + 1] - q[i]) / h1 - (q[i] - q[i - 1]) / h0) * 6.0;
        let diag = 2.0 * (h0 + h1) - h0 * c[i - 1];
        c[i] = h1 / diag;
        d[i] = (rhs - d[i - 1] * h0) / diag;
    }
    for i in (1..n - 1).rev() {
        m[i] = d[i] - m[i + 1] * c[i];
    }
    m
}

/// A reader of the project's CSV files (trajectories, cues): `#` starts a
/// comment line, cells are trimmed.
pub fn csv_reader(text: &str) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_spline_reproduces_a_cubic_without_end_curvature() {
        // y = t on any knots has zero curvature: the spline is exact; y = t^2 is
        // not natural at the ends, but at the middle knots m tends to 2 on a fine grid.
        let t: Vec<f64> = (0..200)
            .map(|i| (i as f64 * 0.01) + 0.003 * ((i * 7) % 3) as f64)
            .collect();
        let q: Vec<Vector6> = t.iter().map(|&x| Vector6::repeat(x * x)).collect();
        let m = natural_spline(&t, &q);
        assert!((m[100][0] - 2.0).abs() < 1e-6, "{}", m[100][0]);
        assert_eq!(m[0][0], 0.0);
    }
}
