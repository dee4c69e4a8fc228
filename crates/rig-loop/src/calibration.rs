//! LVDT calibration (the paper's Section 7): fit `y = a x + b` per leg from
//! pairs of raw LVDT volts `x` and known leg lengths `y`, repeat a leg until
//! its residual is under tolerance, and the text of `configs/calibration.toml`
//! (written by `afc-rig`'s `app::calibration_file`, the previous file kept as
//! `calibration.toml.prev`).
//!
//! Reading the file is the controller's loader (`afc::calibration`); its age
//! is checked by `afc-rig`'s `app::calibration_file`.
//!
//! ```
//! use rig_loop::calibration::fit_line;
//! // Three points on y = 0.03 x + 1.3.
//! let f = fit_line(&[-5.0, 0.0, 5.0], &[1.15, 1.30, 1.45]).unwrap();
//! assert!((f.gain - 0.03).abs() < 1e-12 && (f.offset - 1.3).abs() < 1e-12);
//! assert!(f.residual_rms < 1e-12);
//! ```

use std::time::{SystemTime, UNIX_EPOCH};

use hal_traits::LEGS;

/// A least-squares line `y = gain * x + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// Slope `a` (m/V for an LVDT).
    pub gain: f64,
    /// Intercept `b` (m).
    pub offset: f64,
    /// RMS of the residuals `y - (a x + b)`.
    pub residual_rms: f64,
    /// Largest |residual|.
    pub residual_max: f64,
    /// Points used.
    pub points: usize,
}

/// A fit could not be made.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Fewer than three points (two always fit exactly: no residual to judge).
    #[error("{0} points: a line fit with a residual needs at least 3")]
    TooFewPoints(usize),
    /// The x and y lists differ in length.
    #[error("{x} x values but {y} y values")]
    LengthMismatch {
        /// x count.
        x: usize,
        /// y count.
        y: usize,
    },
    /// A value is NaN or infinite.
    #[error("point {0} is not finite")]
    NotFinite(usize),
    /// The x values do not spread (the leg did not move, or the sensor is dead).
    #[error("the raw readings span only {span:.3e}: the leg did not move or the sensor is dead")]
    Degenerate {
        /// max(x) - min(x).
        span: f64,
    },
}

/// Least-squares fit of `y = a x + b` (centred sums, so large offsets do not
/// cost precision).
pub fn fit_line(x: &[f64], y: &[f64]) -> Result<LineFit, FitError> {
    if x.len() != y.len() {
        return Err(FitError::LengthMismatch {
            x: x.len(),
            y: y.len(),
        });
    }
    let n = x.len();
    if n < 3 {
        return Err(FitError::TooFewPoints(n));
    }
    if let Some(i) = x
        .iter()
        .zip(y)
        .position(|(a, b)| !a.is_finite() || !b.is_finite())
    {
        return Err(FitError::NotFinite(i));
    }
    let nf = n as f64;
    let mx = x.iter().sum::<f64>() / nf;
    let my = y.iter().sum::<f64>() / nf;
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let span = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - x.iter().cloned().fold(f64::INFINITY, f64::min);
    if span < 1e-6 * (1.0 + mx.abs()) || sxx <= 0.0 {
        return Err(FitError::Degenerate { span });
    }
    let gain = sxy / sxx;
    let offset = my - gain * mx;
    let mut ss = 0.0;
    let mut max = 0.0f64;
    for (a, b) in x.iter().zip(y) {
        let r = b - (gain * a + offset);
        ss += r * r;
        max = max.max(r.abs());
    }
    Ok(LineFit {
        gain,
        offset,
        residual_rms: (ss / nf).sqrt(),
        residual_max: max,
        points: n,
    })
}

/// The leg lengths a sweep visits: `points` evenly spaced between the end
/// stops, `margin_m` inside them.
pub fn sweep_targets(range_m: [f64; 2], margin_m: f64, points: u32) -> Vec<f64> {
    let lo = range_m[0] + margin_m;
    let hi = range_m[1] - margin_m;
    let n = points.max(2);
    (0..n)
        .map(|k| lo + (hi - lo) * f64::from(k) / f64::from(n - 1))
        .collect()
}

/// The repeat-until-tolerance bookkeeping over the six legs.
#[derive(Debug, Clone)]
pub struct Calibrator {
    tolerance_rms_m: f64,
    max_repeats: u32,
    sweeps: u32,
    fits: [Option<LineFit>; LEGS],
    last_try: [Option<Result<LineFit, FitError>>; LEGS],
}

/// Calibration gave up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("calibration failed after {sweeps} sweeps: {}", describe(.legs))]
pub struct CalibrationFailed {
    /// Sweeps done.
    pub sweeps: u32,
    /// Per failing leg (0-based): its last fit or why there was none.
    pub legs: Vec<(usize, Result<LineFit, FitError>)>,
}

fn describe(legs: &[(usize, Result<LineFit, FitError>)]) -> String {
    legs.iter()
        .map(|(l, r)| match r {
            Ok(f) => format!("leg {} residual {:.3} mm RMS", l + 1, f.residual_rms * 1e3),
            Err(e) => format!("leg {}: {e}", l + 1),
        })
        .collect::<Vec<_>>()
        .join("; ")
}

impl Calibrator {
    /// Accept a leg when its residual RMS is below `tolerance_rms_m`; give up
    /// after `max_repeats` sweeps.
    pub fn new(tolerance_rms_m: f64, max_repeats: u32) -> Self {
        Calibrator {
            tolerance_rms_m,
            max_repeats,
            sweeps: 0,
            fits: [None; LEGS],
            last_try: [None; LEGS],
        }
    }

    /// Legs still to calibrate (0-based).
    pub fn pending(&self) -> Vec<usize> {
        (0..LEGS).filter(|&l| self.fits[l].is_none()).collect()
    }

    /// Sweeps done so far.
    pub fn sweeps(&self) -> u32 {
        self.sweeps
    }

    /// Record one sweep: per leg the raw volts and the known lengths at each
    /// position. Legs already accepted are ignored. Returns the six accepted
    /// fits once all six are in, `Ok(None)` when another sweep is needed, and
    /// the failure when `max_repeats` sweeps are used up.
    pub fn record_sweep(
        &mut self,
        raw_v: &[Vec<f64>; LEGS],
        known_m: &[Vec<f64>; LEGS],
    ) -> Result<Option<[LineFit; LEGS]>, CalibrationFailed> {
        self.sweeps += 1;
        for leg in self.pending() {
            let r = fit_line(&raw_v[leg], &known_m[leg]);
            if let Ok(f) = r
                && f.residual_rms < self.tolerance_rms_m
            {
                self.fits[leg] = Some(f);
            }
            self.last_try[leg] = Some(r);
        }
        if let Some(fits) = self.fits() {
            return Ok(Some(fits));
        }
        let pending = self.pending();
        if self.sweeps >= self.max_repeats {
            return Err(CalibrationFailed {
                sweeps: self.sweeps,
                legs: pending
                    .into_iter()
                    .map(|l| {
                        (
                            l,
                            self.last_try[l].unwrap_or(Err(FitError::TooFewPoints(0))),
                        )
                    })
                    .collect(),
            });
        }
        Ok(None)
    }

    /// The accepted fits, once all six are in.
    pub fn fits(&self) -> Option<[LineFit; LEGS]> {
        let mut out = [LineFit {
            gain: 0.0,
            offset: 0.0,
            residual_rms: 0.0,
            residual_max: 0.0,
            points: 0,
        }; LEGS];
        for (o, f) in out.iter_mut().zip(self.fits.iter()) {
            *o = (*f)?;
        }
        Some(out)
    }
}

/// The contents of `calibration.toml` (the format agreed in the project brief).
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationRecord {
    /// RFC 3339 UTC creation time.
    pub created_utc: String,
    /// Who made it.
    pub source: String,
    /// LVDT gain `a` per leg, m/V.
    pub gain_m_per_v: [f64; LEGS],
    /// LVDT offset `b` per leg, m.
    pub offset_m: [f64; LEGS],
    /// Fit residual RMS per leg, m.
    pub residual_rms_m: [f64; LEGS],
    /// Hall `k` per leg, N/A.
    pub force_n_per_a: [f64; LEGS],
    /// Hall `i0` per leg, A.
    pub offset_a: [f64; LEGS],
    /// The `[valve]` section (valve identification), carried over from the
    /// previous file: `calibrate` measures the LVDTs, not the valves.
    pub valve: Option<afc::ValveIdentification>,
}

fn list(v: &[f64; LEGS]) -> String {
    // `{:?}` prints the shortest text that parses back to the same f64.
    let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", items.join(", "))
}

impl CalibrationRecord {
    /// The file's text.
    pub fn to_toml(&self) -> String {
        let mut text = format!(
            "# What the controller believes about its sensors. Written by {source}.\n\
             created_utc = \"{created}\"\n\
             source = \"{source}\"\n\
             \n\
             [lvdt]                                  # leg length y = a x + b, x in volts\n\
             gain_m_per_v = {gain}\n\
             offset_m = {offset}\n\
             residual_rms_m = {res}\n\
             \n\
             [hall]                                  # leg force F = k (i - i0), i in amperes\n\
             force_n_per_a = {k}\n\
             offset_a = {i0}\n",
            source = self.source,
            created = self.created_utc,
            gain = list(&self.gain_m_per_v),
            offset = list(&self.offset_m),
            res = list(&self.residual_rms_m),
            k = list(&self.force_n_per_a),
            i0 = list(&self.offset_a),
        );
        if let Some(v) = &self.valve {
            text.push('\n');
            text.push_str(&afc::valve_section_toml(v));
        }
        text
    }
}

/// RFC 3339 UTC text (`2026-12-12T08:30:00Z`) for a time.
pub fn rfc3339_utc(t: SystemTime) -> String {
    let secs = t
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

// Howard Hinnant's civil-calendar algorithm (proleptic Gregorian).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { y + 1 } else { y }, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn fit_recovers_a_noisy_line_and_its_residual() {
        // y = 0.0297 x + 1.3021 plus a known +-e alternating error.
        let e = 1e-4;
        let x: Vec<f64> = (0..8).map(|k| -9.0 + 18.0 * k as f64 / 7.0).collect();
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(k, x)| 0.0297 * x + 1.3021 + if k % 2 == 0 { e } else { -e })
            .collect();
        let f = fit_line(&x, &y).unwrap();
        assert!((f.gain - 0.0297).abs() < 2e-5, "{f:?}");
        assert!((f.offset - 1.3021).abs() < 2e-4, "{f:?}");
        // Alternating +-e about the line: RMS residual close to e.
        assert!((f.residual_rms - e).abs() < 0.1 * e, "{f:?}");
    }

    #[test]
    fn fit_refuses_bad_input() {
        assert_eq!(
            fit_line(&[1.0, 2.0], &[1.0, 2.0]),
            Err(FitError::TooFewPoints(2))
        );
        assert_eq!(
            fit_line(&[1.0, 2.0, 3.0], &[1.0, 2.0]),
            Err(FitError::LengthMismatch { x: 3, y: 2 })
        );
        assert_eq!(
            fit_line(&[1.0, f64::NAN, 3.0], &[1.0, 2.0, 3.0]),
            Err(FitError::NotFinite(1))
        );
        assert!(matches!(
            fit_line(&[2.0, 2.0, 2.0], &[1.0, 1.1, 1.2]),
            Err(FitError::Degenerate { .. })
        ));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn exact_lines_fit_exactly(a in 0.005f64..0.1, b in 0.5f64..2.0, n in 3usize..12) {
            let x: Vec<f64> = (0..n).map(|k| -10.0 + 20.0 * k as f64 / (n - 1) as f64).collect();
            let y: Vec<f64> = x.iter().map(|x| a * x + b).collect();
            let f = fit_line(&x, &y).unwrap();
            prop_assert!((f.gain - a).abs() < 1e-12);
            prop_assert!((f.offset - b).abs() < 1e-12);
            prop_assert!(f.residual_rms < 1e-12);
        }
    }

    #[test]
    fn targets_span_the_stroke_inside_the_margins() {
        let t = sweep_targets([1.0, 1.6], 0.04, 7);
        assert_eq!(t.len(), 7);
        assert!((t[0] - 1.04).abs() < 1e-12 && (t[6] - 1.56).abs() < 1e-12);
        assert!((t[3] - 1.30).abs() < 1e-12);
    }

    fn sweep(noise: [f64; LEGS]) -> ([Vec<f64>; LEGS], [Vec<f64>; LEGS]) {
        let t = sweep_targets([1.0, 1.6], 0.04, 7);
        let mut raw: [Vec<f64>; LEGS] = Default::default();
        let mut known: [Vec<f64>; LEGS] = Default::default();
        for leg in 0..LEGS {
            for (k, y) in t.iter().enumerate() {
                let x =
                    (y - 1.30) / 0.03 + if k % 2 == 0 { noise[leg] } else { -noise[leg] } / 0.03;
                raw[leg].push(x);
                known[leg].push(*y);
            }
        }
        (raw, known)
    }

    #[test]
    fn only_the_bad_leg_is_repeated_and_failure_names_it() {
        let mut c = Calibrator::new(0.5e-3, 3);
        // Leg 4 has 1 mm of scatter, the others 0.1 mm.
        let mut n = [1e-4; LEGS];
        n[3] = 1e-3;
        let (r, k) = sweep(n);
        assert_eq!(c.record_sweep(&r, &k), Ok(None));
        assert_eq!(c.pending(), vec![3]);
        // Second sweep: leg 4 is fine now.
        let (r, k) = sweep([1e-4; LEGS]);
        let fits = c.record_sweep(&r, &k).unwrap().expect("all six in");
        assert_eq!(c.sweeps(), 2);
        assert_eq!(c.fits(), Some(fits));
        assert!(fits.iter().all(|f| (f.gain - 0.03).abs() < 1e-3));

        let mut c = Calibrator::new(0.5e-3, 2);
        let (r, k) = sweep(n);
        assert_eq!(c.record_sweep(&r, &k), Ok(None));
        let e = c.record_sweep(&r, &k).unwrap_err();
        assert_eq!(e.sweeps, 2);
        assert_eq!(e.legs.len(), 1);
        assert!(e.to_string().contains("leg 4 residual"), "{e}");
        assert!(c.fits().is_none());
    }

    #[test]
    fn the_file_round_trips_through_toml() {
        let r = CalibrationRecord {
            created_utc: "2026-12-12T08:30:00Z".into(),
            source: "afc-rig calibrate".into(),
            gain_m_per_v: [0.0301, 0.0299, 0.03, 0.030_05, 0.029_95, 0.1 + 0.2],
            offset_m: [1.301, 1.299, 1.3, 1.3005, 1.2995, 1.3],
            residual_rms_m: [1e-5, 2e-5, 0.0, 0.0, 0.0, 3.2e-4],
            force_n_per_a: [2000.0; LEGS],
            offset_a: [0.0, 0.01, -0.01, 0.0, 0.0, 0.0],
            valve: None,
        };
        let v: toml::Table = toml::from_str(&r.to_toml()).unwrap();
        let g: Vec<f64> = v["lvdt"]["gain_m_per_v"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_float().unwrap())
            .collect();
        assert_eq!(g, r.gain_m_per_v.to_vec(), "exact round trip");
        assert_eq!(v["created_utc"].as_str(), Some("2026-12-12T08:30:00Z"));
        assert_eq!(v["hall"]["offset_a"].as_array().unwrap().len(), 6);
    }

    /// A file with a `[valve]` section, rewritten by `calibrate`, keeps it:
    /// the controller's loader reads back the same identification.
    #[test]
    fn the_valve_section_is_kept_when_the_file_is_rewritten() {
        let id = afc::ValveIdentification {
            flow_gain_extend: [2.1e-8, 2.0e-8, 1.9e-8, 2.05e-8, 1.95e-8, 1.0e-8 + 2.0e-8],
            flow_gain_retract: [1.8e-8; LEGS],
            flow_gain_extend_sigma: [1e-10; LEGS],
            flow_gain_retract_sigma: [2e-10; LEGS],
            null_offset_v: [0.01, -0.02, 0.0, 0.003, 0.0, -0.001],
            deadband_v: [0.0, 0.05, 0.0, -0.001, 0.0, 0.0],
        };
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("calibration.toml");
        let shipped = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/calibration.toml"
        );
        let base = std::fs::read_to_string(shipped).unwrap();
        std::fs::write(&p, format!("{base}\n{}", afc::valve_section_toml(&id))).unwrap();
        let before = afc::Calibration::load(&p).unwrap();
        assert_eq!(before.valve, Some(id));
        // What `calibrate` writes: new LVDT fits, the rest carried over.
        let r = CalibrationRecord {
            created_utc: "2026-12-12T08:30:00Z".into(),
            source: "afc-rig calibrate".into(),
            gain_m_per_v: [0.0301; LEGS],
            offset_m: [1.3; LEGS],
            residual_rms_m: [1e-5; LEGS],
            force_n_per_a: before.hall.force_n_per_a,
            offset_a: before.hall.offset_a,
            valve: before.valve,
        };
        std::fs::write(&p, r.to_toml()).unwrap();
        let after = afc::Calibration::load(&p).unwrap();
        assert_eq!(after.valve, Some(id), "exact round trip of [valve]");
        assert_eq!(after.lvdt.gain_m_per_v, [0.0301; LEGS]);
        // Without one, none is written.
        let none = CalibrationRecord { valve: None, ..r };
        assert!(!none.to_toml().contains("[valve]"));
    }

    #[test]
    fn rfc3339_text() {
        let t = UNIX_EPOCH + std::time::Duration::from_secs(1_797_065_400);
        assert_eq!(rfc3339_utc(t), "2026-12-12T08:50:00Z");
        assert_eq!(rfc3339_utc(UNIX_EPOCH), "1970-01-01T00:00:00Z");
        let leap = UNIX_EPOCH + std::time::Duration::from_secs(1_709_164_800);
        assert_eq!(rfc3339_utc(leap), "2024-02-29T00:00:00Z");
    }
}
