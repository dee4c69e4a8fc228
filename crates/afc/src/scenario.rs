//! Scenario files, `configs/scenarios/*.toml` (feature `std`): the reference,
//! the control period, the duration and the model error of one run.
//!
//! ```toml
//! name = "paper-sine"
//! description = "all six legs follow one sine about mid-stroke"
//! period_s = 0.01
//! duration_s = 10.0
//! model_error_fraction = 0.2      # optional: overrides controller.toml's
//!
//! [reference]
//! kind = "leg-sine"               # or "step", "sines"
//! centre_m = 1.30
//! amplitude_m = 0.10
//! frequency_hz = 0.5
//! ```
//!
//! `step` takes `from_position_m`, `from_attitude_deg`, `to_position_m`,
//! `to_attitude_deg`, `at_s`; `sines` takes `centre_position_m`,
//! `centre_attitude_deg`, `amplitude_position_m`, `amplitude_attitude_deg`,
//! `frequency_hz` (six) and `phase_deg` (six).

use std::path::Path;
use std::string::String;

use serde::Deserialize;
use stewart_kin::Vector6;
use toml::Spanned;

use crate::config::{ConfigError, Ctx, read_file};
use crate::trajectory::Trajectory;

/// The shape of a scenario's reference (what metrics apply).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScenarioKind {
    /// A step: rise and settling time, overshoot.
    Step,
    /// Sines on pose axes.
    Sines,
    /// One sine on all six legs.
    LegSine,
}

/// One scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Its name (the file stem by convention).
    pub name: String,
    /// One line for people.
    pub description: String,
    /// Control period, s.
    pub period_s: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// Model error fraction overriding the controller config's, if given.
    pub model_error_fraction: Option<f64>,
    /// The reference.
    pub trajectory: Trajectory,
    /// Its shape.
    pub kind: ScenarioKind,
}

type F = Spanned<f64>;
type A3 = Spanned<[f64; 3]>;
type A6 = Spanned<[f64; 6]>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    name: Spanned<String>,
    description: Option<String>,
    period_s: F,
    duration_s: F,
    model_error_fraction: Option<F>,
    reference: RawReference,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReference {
    kind: Spanned<String>,
    // step
    from_position_m: Option<A3>,
    from_attitude_deg: Option<A3>,
    to_position_m: Option<A3>,
    to_attitude_deg: Option<A3>,
    at_s: Option<F>,
    // sines
    centre_position_m: Option<A3>,
    centre_attitude_deg: Option<A3>,
    amplitude_position_m: Option<A3>,
    amplitude_attitude_deg: Option<A3>,
    frequency_hz: Option<Spanned<toml::Value>>,
    phase_deg: Option<A6>,
    // leg-sine
    centre_m: Option<F>,
    amplitude_m: Option<F>,
}

fn pose(p: [f64; 3], a_deg: [f64; 3]) -> Vector6 {
    let r = core::f64::consts::PI / 180.0;
    Vector6::new(p[0], p[1], p[2], a_deg[0] * r, a_deg[1] * r, a_deg[2] * r)
}

impl Scenario {
    /// Load and validate a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = read_file(path)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse and validate scenario text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let c = Ctx::new(file, text);
        let raw: RawFile = c.parse()?;
        let period_s = *raw.period_s.get_ref();
        if !(period_s.is_finite() && period_s > 0.0 && period_s <= 0.1) {
            return c.err(
                "period_s",
                Some(raw.period_s.span()),
                format!("{period_s} s must be in (0, 0.1]"),
            );
        }
        let duration_s = *raw.duration_s.get_ref();
        if !(duration_s.is_finite() && duration_s >= period_s && duration_s <= 3600.0) {
            return c.err(
                "duration_s",
                Some(raw.duration_s.span()),
                format!("{duration_s} s must be between one period and an hour"),
            );
        }
        let model_error_fraction = match &raw.model_error_fraction {
            Some(f) => {
                let x = *f.get_ref();
                if !(0.0..1.0).contains(&x) {
                    return c.err(
                        "model_error_fraction",
                        Some(f.span()),
                        format!("{x} must be in [0, 1)"),
                    );
                }
                Some(x)
            }
            None => None,
        };
        let r = &raw.reference;
        let need3 = |key: &str, v: &Option<A3>| -> Result<[f64; 3], ConfigError> {
            match v {
                Some(x) if x.get_ref().iter().all(|v| v.is_finite()) => Ok(*x.get_ref()),
                Some(x) => c.err(
                    &format!("reference.{key}"),
                    Some(x.span()),
                    "values must be finite",
                ),
                None => c.err(
                    &format!("reference.{key}"),
                    Some(r.kind.span()),
                    format!("missing: a `{}` reference needs it", r.kind.get_ref()),
                ),
            }
        };
        let needf = |key: &str, v: &Option<F>| -> Result<f64, ConfigError> {
            match v {
                Some(x) if x.get_ref().is_finite() => Ok(*x.get_ref()),
                Some(x) => c.err(
                    &format!("reference.{key}"),
                    Some(x.span()),
                    "must be finite",
                ),
                None => c.err(
                    &format!("reference.{key}"),
                    Some(r.kind.span()),
                    format!("missing: a `{}` reference needs it", r.kind.get_ref()),
                ),
            }
        };
        let (trajectory, kind) = match r.kind.get_ref().as_str() {
            "step" => (
                Trajectory::Step {
                    from: pose(
                        need3("from_position_m", &r.from_position_m)?,
                        need3("from_attitude_deg", &r.from_attitude_deg)?,
                    ),
                    to: pose(
                        need3("to_position_m", &r.to_position_m)?,
                        need3("to_attitude_deg", &r.to_attitude_deg)?,
                    ),
                    at_s: needf("at_s", &r.at_s)?,
                },
                ScenarioKind::Step,
            ),
            "sines" => {
                let freq = match &r.frequency_hz {
                    Some(v) => match v.get_ref().clone().try_into::<[f64; 6]>() {
                        Ok(f) if f.iter().all(|x| x.is_finite() && *x >= 0.0) => f,
                        _ => {
                            return c.err(
                                "reference.frequency_hz",
                                Some(v.span()),
                                "a `sines` reference needs six finite frequencies >= 0, Hz",
                            );
                        }
                    },
                    None => {
                        return c.err(
                            "reference.frequency_hz",
                            Some(r.kind.span()),
                            "missing: a `sines` reference needs it",
                        );
                    }
                };
                let phase = r
                    .phase_deg
                    .as_ref()
                    .map(|p| *p.get_ref())
                    .unwrap_or([0.0; 6]);
                let deg = core::f64::consts::PI / 180.0;
                (
                    Trajectory::Sines {
                        centre: pose(
                            need3("centre_position_m", &r.centre_position_m)?,
                            need3("centre_attitude_deg", &r.centre_attitude_deg)?,
                        ),
                        amplitude: pose(
                            need3("amplitude_position_m", &r.amplitude_position_m)?,
                            need3("amplitude_attitude_deg", &r.amplitude_attitude_deg)?,
                        ),
                        frequency_hz: Vector6::from(freq),
                        phase_rad: Vector6::from(phase) * deg,
                    },
                    ScenarioKind::Sines,
                )
            }
            "leg-sine" => {
                let f = r.frequency_hz.as_ref().and_then(|v| v.get_ref().as_float());
                let Some(frequency_hz) = f.filter(|x| x.is_finite() && *x >= 0.0) else {
                    return c.err(
                        "reference.frequency_hz",
                        r.frequency_hz
                            .as_ref()
                            .map(|v| v.span())
                            .or(Some(r.kind.span())),
                        "a `leg-sine` reference needs one finite frequency >= 0, Hz",
                    );
                };
                (
                    Trajectory::LegSine {
                        centre_m: needf("centre_m", &r.centre_m)?,
                        amplitude_m: needf("amplitude_m", &r.amplitude_m)?,
                        frequency_hz,
                    },
                    ScenarioKind::LegSine,
                )
            }
            other => {
                return c.err(
                    "reference.kind",
                    Some(r.kind.span()),
                    format!("`{other}`: expected \"step\", \"sines\" or \"leg-sine\""),
                );
            }
        };
        Ok(Scenario {
            name: raw.name.into_inner(),
            description: raw.description.unwrap_or_default(),
            period_s,
            duration_s,
            model_error_fraction,
            trajectory,
            kind,
        })
    }

    /// Number of control periods.
    pub fn periods(&self) -> u64 {
        (self.duration_s / self.period_s).round() as u64
    }
}
