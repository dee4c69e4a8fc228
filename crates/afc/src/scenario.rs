//! Scenario files, `configs/scenarios/*.toml` (feature `std`): the reference,
//! the control period, the duration and the model error of one run.
//!
//! ```toml
//! name = "paper-sine"
//! description = "all six legs follow one sine about mid-stroke"
//! period_s = 0.01
//! duration_s = 10.0
//! model_error_fraction = 0.2      # optional: overrides controller.toml's
//! expect = "completed"            # optional (default): or "stopped", a planned stop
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

use std::path::{Path, PathBuf};
use std::string::String;

use serde::Deserialize;
use stewart_kin::Vector6;
use toml::Spanned;

use config_diag::Q;
use config_diag::common::{
    AttitudeDeg, CoordinateM, DurationS, Fraction, FrequencyHz, LegLengthM, PeriodS, PhaseDeg,
    TimeS,
};

use crate::config::{ConfigError, Ctx};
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
    /// How the run is meant to end (key `expect`): a scenario that makes the
    /// loop stop on purpose (a fault study) says so, and its stop is then the
    /// success and a completed run the failure.
    pub expect: Expected,
}

/// How a run is meant to end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Expected {
    /// It runs to its end (the default).
    #[default]
    Completed,
    /// The loop stops before its end (a planned fault or divergence).
    Stopped,
}

impl Expected {
    /// Whether a run that did (`completed`) or did not finish met this.
    pub fn met_by(self, completed: bool) -> bool {
        completed == (self == Expected::Completed)
    }
}

type Xyz = [Q<CoordinateM>; 3];
type Att = [Q<AttitudeDeg>; 3];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    name: String,
    description: Option<String>,
    period_s: Q<PeriodS>,
    duration_s: Spanned<Q<DurationS>>,
    model_error_fraction: Option<Spanned<Q<Fraction>>>,
    #[serde(default)]
    expect: Expected,
    reference: RawReference,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
enum RawKind {
    Step,
    Sines,
    LegSine,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReference {
    kind: Spanned<RawKind>,
    // step
    from_position_m: Option<Xyz>,
    from_attitude_deg: Option<Att>,
    to_position_m: Option<Xyz>,
    to_attitude_deg: Option<Att>,
    at_s: Option<Q<TimeS>>,
    // sines
    centre_position_m: Option<Xyz>,
    centre_attitude_deg: Option<Att>,
    amplitude_position_m: Option<Xyz>,
    amplitude_attitude_deg: Option<Att>,
    frequency_hz: Option<Spanned<Frequencies>>,
    phase_deg: Option<[Q<PhaseDeg>; 6]>,
    // leg-sine
    centre_m: Option<Q<LegLengthM>>,
    amplitude_m: Option<Q<CoordinateM>>,
}

/// One frequency (`leg-sine`) or six (`sines`), each checked as a [`Q`].
enum Frequencies {
    One(Q<FrequencyHz>),
    Six([Q<FrequencyHz>; 6]),
}

impl<'de> Deserialize<'de> for Frequencies {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::{self, IntoDeserializer, value::SeqAccessDeserializer};
        struct V;
        impl<'de> de::Visitor<'de> for V {
            type Value = Frequencies;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str("one frequency or six, Hz")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Frequencies, E> {
                Q::deserialize(v.into_deserializer()).map(Frequencies::One)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Frequencies, E> {
                self.visit_f64(v as f64)
            }
            fn visit_seq<A: de::SeqAccess<'de>>(self, a: A) -> Result<Frequencies, A::Error> {
                Deserialize::deserialize(SeqAccessDeserializer::new(a)).map(Frequencies::Six)
            }
        }
        d.deserialize_any(V)
    }
}

impl Scenario {
    /// A scenario record for a run that has no scenario file (a motion file,
    /// a host stream, an acceptance test): the name, the period and the
    /// duration for the logs and tables; its trajectory (still at zero) is
    /// not used.
    pub fn record(name: String, description: String, period_s: f64, duration_s: f64) -> Self {
        let z = Vector6::zeros();
        Scenario {
            name,
            description,
            period_s,
            duration_s,
            model_error_fraction: None,
            trajectory: Trajectory::Sines {
                centre: z,
                amplitude: z,
                frequency_hz: z,
                phase_rad: z,
            },
            kind: ScenarioKind::Sines,
            expect: Expected::Completed,
        }
    }

    /// The file of the scenario `s`, given by name or as a path: the path
    /// itself when it exists, else `configs/scenarios/<s>.toml` below
    /// `configs` (which may not exist either: the caller says so).
    pub fn file_of(configs: &Path, s: &str) -> PathBuf {
        let p = Path::new(s);
        if p.exists() {
            p.to_path_buf()
        } else {
            configs.join("scenarios").join(format!("{s}.toml"))
        }
    }

    /// Load and validate a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        config_diag::load_file(path, Self::from_toml_str)
    }

    /// Parse and validate scenario text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let c = Ctx::new(file, text);
        let raw: RawFile = c.parse()?;
        let period_s = raw.period_s.get();
        let duration_s = raw.duration_s.get_ref().get();
        if duration_s < period_s {
            let why = format!("{duration_s} s is shorter than one period_s");
            return c.err("duration_s", Some(raw.duration_s.span()), why);
        }
        let (trajectory, kind) = reference(&c, &raw.reference)?;
        Ok(Scenario {
            name: raw.name,
            description: raw.description.unwrap_or_default(),
            period_s,
            duration_s,
            model_error_fraction: raw.model_error_fraction.map(|f| f.get_ref().get()),
            trajectory,
            kind,
            expect: raw.expect,
        })
    }

    /// Number of control periods.
    pub fn periods(&self) -> u64 {
        (self.duration_s / self.period_s).round() as u64
    }
}

/// The `[reference]` table: the keys its `kind` needs.
fn reference(c: &Ctx<'_>, r: &RawReference) -> Result<(Trajectory, ScenarioKind), ConfigError> {
    let kind = *r.kind.get_ref();
    let missing = |key: &str| {
        let why = "missing: this kind of reference needs it";
        c.invalid_at(&format!("reference.{key}"), Some(r.kind.span()), why)
    };
    let need = |key: &str, v: Option<[f64; 3]>| v.ok_or_else(|| missing(key));
    let q3 = |v: &Option<Xyz>| v.map(|v| v.map(|q| q.get()));
    let a3 = |v: &Option<Att>| v.map(|v| v.map(|q| q.get()));
    let p = |pos: [f64; 3], att: [f64; 3]| {
        let r = core::f64::consts::PI / 180.0;
        Vector6::new(pos[0], pos[1], pos[2], att[0] * r, att[1] * r, att[2] * r)
    };
    let freq = r.frequency_hz.as_ref().map(|f| (f.get_ref(), f.span()));
    Ok(match (kind, freq) {
        (RawKind::Step, _) => (
            Trajectory::Step {
                from: p(
                    need("from_position_m", q3(&r.from_position_m))?,
                    need("from_attitude_deg", a3(&r.from_attitude_deg))?,
                ),
                to: p(
                    need("to_position_m", q3(&r.to_position_m))?,
                    need("to_attitude_deg", a3(&r.to_attitude_deg))?,
                ),
                at_s: r.at_s.ok_or_else(|| missing("at_s"))?.get(),
            },
            ScenarioKind::Step,
        ),
        (RawKind::Sines, Some((Frequencies::Six(f), _))) => (
            Trajectory::Sines {
                centre: p(
                    need("centre_position_m", q3(&r.centre_position_m))?,
                    need("centre_attitude_deg", a3(&r.centre_attitude_deg))?,
                ),
                amplitude: p(
                    need("amplitude_position_m", q3(&r.amplitude_position_m))?,
                    need("amplitude_attitude_deg", a3(&r.amplitude_attitude_deg))?,
                ),
                frequency_hz: Vector6::from(f.map(|q| q.get())),
                phase_rad: Vector6::from(r.phase_deg.map_or([0.0; 6], |p| p.map(|q| q.get())))
                    * (core::f64::consts::PI / 180.0),
            },
            ScenarioKind::Sines,
        ),
        (RawKind::LegSine, Some((Frequencies::One(f), _))) => (
            Trajectory::LegSine {
                centre_m: r.centre_m.ok_or_else(|| missing("centre_m"))?.get(),
                amplitude_m: r.amplitude_m.ok_or_else(|| missing("amplitude_m"))?.get(),
                frequency_hz: f.get(),
            },
            ScenarioKind::LegSine,
        ),
        (_, Some((_, span))) => {
            let why = "a `sines` reference needs six frequencies, a `leg-sine` one, Hz";
            return c.err("reference.frequency_hz", Some(span), why);
        }
        (_, None) => return Err(missing("frequency_hz")),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> String {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/scenarios/");
        std::fs::read_to_string(format!("{dir}{name}.toml")).unwrap()
    }

    #[test]
    fn every_shipped_kind_loads() {
        for (name, kind) in [
            ("paper-sine", ScenarioKind::LegSine),
            ("paper-step", ScenarioKind::Step),
            ("multi-axis", ScenarioKind::Sines),
        ] {
            let s = Scenario::from_toml_str(&shipped(name), name).unwrap();
            assert_eq!((s.name.as_str(), s.kind), (name, kind));
        }
    }

    #[test]
    fn implausible_and_inconsistent_values_are_located() {
        let line = |t: &str, n: &str| t.lines().position(|l| l.starts_with(n)).map(|i| i + 1);
        for (name, from, to, key) in [
            (
                "paper-sine",
                "period_s = 0.01",
                "period_s = 1e-300",
                "period_s",
            ),
            (
                "paper-sine",
                "duration_s = 10.0",
                "duration_s = 0.001",
                "duration_s",
            ),
            (
                "paper-sine",
                "frequency_hz = 0.5",
                "frequency_hz = [0.5]",
                "reference.frequency_hz",
            ),
            (
                "paper-sine",
                "frequency_hz = 0.5",
                "frequency_hz = 1e300",
                "reference.frequency_hz",
            ),
            (
                "paper-sine",
                "kind = \"leg-sine\"",
                "kind = \"ramp\"",
                "reference.kind",
            ),
            ("paper-step", "at_s = ", "at_s = -1.0 #", "reference.at_s"),
        ] {
            let text = shipped(name);
            assert!(text.contains(from), "{name} lacks {from}");
            let bad = text.replacen(from, to, 1);
            let e = Scenario::from_toml_str(&bad, "s.toml").unwrap_err();
            assert_eq!(e.key, key, "{to}: {e}");
            let needle = from.split(' ').next().unwrap();
            assert_eq!(e.line, line(&bad, needle), "{to}: {e}");
        }
        let e = Scenario::from_toml_str(
            &shipped("paper-sine").replacen("period_s = 0.01", "period_s = 1e-300", 1),
            "s.toml",
        )
        .unwrap_err();
        assert!(e.reason.contains("plausible range [1e-5, 0.1] s"), "{e}");
    }
}
