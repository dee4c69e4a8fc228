//! The verdicts: each test's figure against its criterion, with where the
//! criterion comes from (14 CFR Part 60 where it states a tolerance, this
//! project's documented choice where Part 60 leaves it to the sponsor; the
//! constants are [`crate::plan`]'s, the reasons `docs/acceptance.md`'s).

use serde::Serialize;

use crate::figures::{AxisBode, ControllerReport};
use crate::plan::{
    DELAY_TOL_MS, FR_BAND_HZ, FR_GAIN_TOL_DB, FR_PHASE_MIN_DEG, LEG_SPREAD_TOL_MM, REPEAT_TOL_G,
    TURN_BUMP_TOL_G,
};

/// Part 60's source line for the tolerances it states.
pub const PART60: &str = "14 CFR Part 60 App. A, Table A2A";
/// The source line of this project's criteria (Part 60: sponsor-specified).
pub const PROJECT: &str = "project criterion (Part 60: sponsor-specified), docs/acceptance.md";

/// One test's figure judged against its criterion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// The test: `frequency response x`, `turn-around z`, `leg balance`,
    /// `repeatability`, `transport delay`, `OMCT ...`.
    pub test: String,
    /// What is judged (the figure's name and unit).
    pub figure: String,
    /// Its value (None: not measured, which fails).
    pub value: Option<f64>,
    /// The criterion, as the report prints it.
    pub criterion: String,
    /// Where the criterion comes from.
    pub source: String,
    /// Whether the figure meets it.
    pub pass: bool,
    /// Why, when it is not plain from the value (the dwell that fails, an
    /// invalid dwell).
    pub note: String,
}

impl Verdict {
    /// `PASS` or `FAIL`.
    pub fn word(&self) -> &'static str {
        if self.pass { "PASS" } else { "FAIL" }
    }
}

/// The frequency response of one axis: every dwell up to [`FR_BAND_HZ`]
/// valid, its gain within [`FR_GAIN_TOL_DB`] of 0 dB and its phase above
/// [`FR_PHASE_MIN_DEG`]. The figure is the largest |gain| in the band.
pub fn frequency_response(b: &AxisBode) -> Verdict {
    let mut worst = None::<f64>;
    let mut notes = Vec::new();
    for k in 0..b.f_hz.len() {
        if b.f_hz[k] > FR_BAND_HZ * (1.0 + 1e-9) {
            break;
        }
        if !b.valid.get(k).copied().unwrap_or(false) {
            notes.push(format!(
                "dwell {} Hz invalid (residual {:.2})",
                b.f_hz[k], b.residual[k]
            ));
            continue;
        }
        let g = b.gain_db[k].abs();
        worst = Some(worst.map_or(g, |w| w.max(g)));
        // A non-finite figure fails (NaN passes no comparison).
        if !g.is_finite() || g > FR_GAIN_TOL_DB {
            notes.push(format!("{} Hz: {:+.2} dB", b.f_hz[k], b.gain_db[k]));
        }
        if !b.phase_deg[k].is_finite() || b.phase_deg[k] < FR_PHASE_MIN_DEG {
            notes.push(format!("{} Hz: {:.1} deg", b.f_hz[k], b.phase_deg[k]));
        }
    }
    Verdict {
        test: format!("frequency response {}", b.axis),
        figure: format!("largest |gain| of the dwells to {FR_BAND_HZ} Hz, dB"),
        value: worst,
        criterion: format!(
            "every dwell to {FR_BAND_HZ} Hz valid, within +-{FR_GAIN_TOL_DB} dB and above {FR_PHASE_MIN_DEG} deg"
        ),
        source: PROJECT.into(),
        pass: worst.is_some() && notes.is_empty(),
        note: notes.join("; "),
    }
}

/// `value <= limit`, `None` failing.
fn at_most(
    test: String,
    figure: &str,
    value: Option<f64>,
    limit: f64,
    unit: &str,
    source: &str,
) -> Verdict {
    Verdict {
        test,
        figure: figure.into(),
        value,
        criterion: format!("<= {limit} {unit}"),
        source: source.into(),
        pass: value.is_some_and(|v| v <= limit),
        note: if value.is_none() {
            "not measured".into()
        } else {
            String::new()
        },
    }
}

/// Every test of `r` judged: one verdict per frequency-response axis, per
/// turn-around axis, leg balance, repeatability and transport delay that ran.
pub fn judge(r: &ControllerReport) -> Vec<Verdict> {
    let mut v: Vec<Verdict> = r.bode.iter().map(frequency_response).collect();
    for t in &r.turnaround {
        v.push(at_most(
            format!("turn-around {}", t.axis),
            "bump at the reversals, conditioned, g",
            Some(t.filtered_g.at_reversal),
            TURN_BUMP_TOL_G,
            "g",
            PROJECT,
        ));
    }
    if let Some(l) = &r.leg_balance {
        v.push(at_most(
            "leg balance".into(),
            "peak spread of the leg errors, mm",
            Some(l.spread_peak_mm),
            LEG_SPREAD_TOL_MM,
            "mm",
            PROJECT,
        ));
    }
    if let Some(p) = &r.repeatability {
        v.push(at_most(
            "repeatability".into(),
            "peak difference of the conditioned acceleration, g",
            Some(p.peak_filtered_g),
            REPEAT_TOL_G,
            "g",
            PART60,
        ));
    }
    if let Some(d) = &r.delay {
        let mut verdict = at_most(
            "transport delay".into(),
            "command to first motion, shaper included, ms",
            d.delay_ms,
            DELAY_TOL_MS,
            "ms",
            PART60,
        );
        match (d.delay_ms, d.shaped_delay_ms) {
            (Some(all), Some(shaper)) => {
                verdict.note = format!("shaper {shaper:.1} ms, platform {:.1} ms", all - shaper);
            }
            (Some(_), None) => verdict.note = "no shaper in the path".into(),
            _ => {}
        }
        v.push(verdict);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bode(gain_db: Vec<f64>, residual: Vec<f64>) -> AxisBode {
        let f_hz: Vec<f64> = [1.0, 5.0, 10.0, 20.0][..gain_db.len()].to_vec();
        let n = f_hz.len();
        AxisBode {
            axis: "x",
            valid: residual
                .iter()
                .map(|r| *r <= crate::plan::RESIDUAL_MAX)
                .collect(),
            phase_deg: vec![-10.0; n],
            amplitude: vec![0.01; n],
            residual,
            gain_db,
            f_hz,
            ..AxisBode::default()
        }
    }

    #[test]
    fn the_frequency_response_verdict_judges_the_band_and_its_validity() {
        // Flat to 10 Hz, a resonance above the band: passes.
        let ok = frequency_response(&bode(vec![0.5, 1.0, -2.0, 20.0], vec![0.0; 4]));
        assert!(ok.pass, "{ok:?}");
        assert_eq!(ok.value, Some(2.0));
        // +3.5 dB at 5 Hz: fails, named.
        let high = frequency_response(&bode(vec![0.5, 3.5, 0.0, 0.0], vec![0.0; 4]));
        assert!(!high.pass && high.note.contains("5 Hz"), "{high:?}");
        // A noisy dwell in the band is not judged as if it were fine.
        let noisy = frequency_response(&bode(vec![0.5, 0.0, 0.0, 0.0], vec![0.0, 0.5, 0.0, 0.0]));
        assert!(!noisy.pass && noisy.note.contains("invalid"), "{noisy:?}");
    }

    #[test]
    fn every_test_that_ran_gets_a_verdict_and_a_missing_figure_fails() {
        let mut r = ControllerReport::new("afc", 0.01, 0.2);
        r.repeatability = Some(crate::figures::Repeatability {
            peak_raw_g: 0.4,
            peak_filtered_g: 0.29,
            rms_filtered_g: 0.1,
            tolerance_g: REPEAT_TOL_G,
            within_tolerance: false,
        });
        r.delay = Some(crate::figures::Delay {
            step_m: 0.005,
            threshold_m: 1e-4,
            delay_ms: None,
            half_ms: None,
            shaped_delay_ms: None,
        });
        let v = judge(&r);
        assert_eq!(v.len(), 2);
        assert!(!v[0].pass && v[0].source == PART60, "{v:?}");
        assert!(!v[1].pass && v[1].note == "not measured", "{v:?}");
        r.repeatability.as_mut().unwrap().peak_filtered_g = 0.04;
        r.delay.as_mut().unwrap().delay_ms = Some(30.0);
        r.delay.as_mut().unwrap().shaped_delay_ms = Some(20.0);
        let v = judge(&r);
        assert!(v.iter().all(|v| v.pass), "{v:?}");
        assert!(v[1].note.contains("platform 10.0 ms"), "{v:?}");
    }
}
