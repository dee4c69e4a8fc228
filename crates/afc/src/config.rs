//! Loading `configs/controller.toml` (feature `std`). Every key is read as a
//! config-diag [`Q`] of a quantity below (plausible ranges wide enough for any
//! real platform, `docs/configs.md`), every word as a serde enum; a refusal
//! names the file, the key, its line and the reason.

use std::path::Path;

use adaptive::{AdaptiveGains, BoxBounds, InertialBounds, RegressorSource};
use config_diag::common::{FkToleranceM, Fraction, FrequencyHz, TimeS};
use config_diag::{AroundOne, Int, Interval, Q, Sign};
use nalgebra::SVector;
use serde::Deserialize;
use toml::Spanned;

use crate::flow_gain::FlowGainSettings;
use crate::settings::*;

pub use config_diag::ConfigError;
pub(crate) use config_diag::{Ctx, read_file};

config_diag::plausible! {
    /// A filter bandwidth.
    pub BandwidthRadS = [0.1, 1.0e5], "rad/s";
    /// A decay rate (Slotine-Li lambda, the actuator's `a`, a leakage).
    pub RatePerS = [0.0, 1.0e5], "1/s";
    /// A damping gain `K_d` (N s/m on positions, N m s/rad on angles).
    pub KdGain = [1.0e-3, 1.0e8], "N s/m";
    /// An adaptation gain of the parameter update law.
    pub AdaptationGain = [0.0, 1.0e6], "";
    /// The update law's dead zone on `|s|`.
    pub DeadzoneMS = [0.0, 10.0], "m/s";
    /// The desired regressor's window, or a forgetting memory.
    pub WindowS = [1.0e-5, 1.0e5], "s";
    /// A mass bound.
    pub MassKg = [0.0, 1.0e6], "kg";
    /// A first-moment bound.
    pub FirstMomentKgM = [-1.0e6, 1.0e6], "kg m";
    /// An inertia bound.
    pub InertiaKgM2 = [-1.0e7, 1.0e7], "kg m^2";
    /// The flow-gain fit's forgetting memory.
    pub MemoryS = [0.05, 1.0e5], "s";
    /// A leg speed.
    pub SpeedMS = [0.0, 10.0], "m/s";
    /// A valve voltage amplitude.
    pub ValveV = [0.0, 100.0], "V";
    /// A length scale of the fuzzy term.
    pub LengthScaleM = [1.0e-6, 1.0], "m";
    /// A proportional position gain.
    pub KpVPerM = [0.0, 1.0e6], "V/m";
    /// An integral position gain.
    pub KiVPerMS = [0.0, 1.0e8], "V/(m s)";
    /// A derivative position gain.
    pub KdVSPerM = [0.0, 1.0e5], "V s/m";
    /// A velocity feed-forward gain.
    pub FeedForward = [0.0, 1.0e4], "V s/m";
    /// The deliberate model error.
    pub ModelErrorFraction = [0.0, 0.99], "";
    /// A coefficient of a shaping filter (biquad).
    pub FilterCoef = [-10.0, 10.0], "";
    /// A coupling fraction of the backstepping law.
    pub Coupling = [0.0, 2.0], "";
    /// An adaptation gain of the backstepping law.
    pub GainPerJ = [0.0, 1.0e3], "1/J";
}

type S<T> = Spanned<T>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    force_source: ForceSource,
    estimator: RawEstimator,
    adaptive: RawAdaptive,
    actuator: RawActuator,
    fuzzy: RawFuzzy,
    pid: RawPid,
    model_error: RawModelError,
    fuzzy_gain: RawFuzzyGain,
    backstepping: RawBackstepping,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFuzzyGain {
    gain_range: AroundOne,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBackstepping {
    force_gain_per_s: Q<RatePerS>,
    coupling_fraction: Q<Coupling>,
    adaptation_gain_per_j: [Q<GainPerJ>; 2],
    scale_bounds: AroundOne,
    leakage_per_s: Q<RatePerS>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEstimator {
    fk_tolerance_m: Q<FkToleranceM>,
    fk_max_iterations: Int<1, 100>,
    velocity_filter: VelocityFilter,
    velocity_bandwidth_rad_s: Q<BandwidthRadS>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAdaptive {
    lambda_per_s: S<[Q<RatePerS>; 6]>,
    kd: S<[Q<KdGain>; 6]>,
    gamma: S<[Q<AdaptationGain>; 10]>,
    adaptation_deadzone: S<Q<DeadzoneMS>>,
    regressor: Option<RegressorName>,
    regressor_window: Option<Q<WindowS>>,
    bounds: S<RawBounds>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum RegressorName {
    Estimated,
    Desired,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBounds {
    mass_kg: Interval<MassKg>,
    first_moment_kg_m: Interval<FirstMomentKgM>,
    inertia_diagonal_kg_m2: Interval<InertiaKgM2>,
    inertia_product_kg_m2: Interval<InertiaKgM2>,
    min_inertia_eigen_kg_m2: Q<InertiaKgM2>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawActuator {
    force_gain_per_s: Q<RatePerS>,
    adaptive_force_gain_per_s: Option<Q<RatePerS>>,
    force_error_smoothing: Option<Q<Fraction>>,
    force_error_biquad: Option<S<[Q<FilterCoef>; 5]>>,
    force_error_common_biquad: Option<S<[Q<FilterCoef>; 5]>>,
    command_biquad: Option<S<[Q<FilterCoef>; 5]>>,
    motion_velocity: S<MotionName>,
    motion_velocity_blend: Option<Q<Fraction>>,
    force_rate_feedforward: bool,
    flow_gain_adaptation: Option<RawFlowGain>,
    valve_model: Option<ValveModel>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum MotionName {
    Measured,
    Desired,
    Reference,
    Blend,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFlowGain {
    enabled: bool,
    memory_s: Q<MemoryS>,
    min_speed_mps: Q<SpeedMS>,
    scale_bounds: AroundOne,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFuzzy {
    gain_v: Q<ValveV>,
    lambda_f_s: Q<TimeS>,
    sigma_ref_m: Q<LengthScaleM>,
    lowpass_hz: Option<Q<FrequencyHz>>,
    lowpass_second_hz: Option<Q<FrequencyHz>>,
    lowpass_passthrough: Option<Q<Fraction>>,
    biquad: Option<S<[Q<FilterCoef>; 5]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPid {
    kp_v_per_m: Q<KpVPerM>,
    ki_v_per_m_s: Q<KiVPerMS>,
    kd_v_s_per_m: Q<KdVSPerM>,
    velocity_feedforward: Q<FeedForward>,
    integral_limit_v: Q<ValveV>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModelError {
    fraction: Q<ModelErrorFraction>,
    inertial_sign: Sign,
    bulk_modulus_sign: Sign,
    flow_gain_sign: Sign,
}

fn vector<R, const N: usize>(v: &[Q<R>; N]) -> SVector<f64, N> {
    SVector::from(v.map(|q| q.get()))
}

impl ControllerSettings {
    /// Load and validate `configs/controller.toml` (or any path).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        config_diag::load_file(path, Self::from_toml_str)
    }

    /// Parse and validate controller settings; `file` names the text in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let c = Ctx::new(file, text);
        let raw: RawFile = c.parse()?;
        let e = &raw.estimator;
        let (f, p, m, b) = (&raw.fuzzy, &raw.pid, &raw.model_error, &raw.backstepping);
        Ok(Self {
            fuzzy_gain: FuzzyGainSettings {
                gain_range: raw.fuzzy_gain.gain_range.get(),
            },
            backstepping: BacksteppingSettings {
                force_gain_per_s: b.force_gain_per_s.get(),
                coupling_fraction: b.coupling_fraction.get(),
                adaptation_gain_per_j: b.adaptation_gain_per_j.map(|q| q.get()),
                scale_bounds: b.scale_bounds.get(),
                leakage_per_s: b.leakage_per_s.get(),
            },
            force_source: raw.force_source,
            estimator: EstimatorSettings {
                fk_tolerance_m: e.fk_tolerance_m.get(),
                fk_max_iterations: e.fk_max_iterations.as_usize(),
                velocity_filter: e.velocity_filter,
                velocity_bandwidth_rad_s: e.velocity_bandwidth_rad_s.get(),
            },
            adaptive: adaptive(&c, &raw.adaptive)?,
            actuator: actuator(&c, &raw.actuator)?,
            fuzzy: FuzzyTermSettings {
                gain_v: f.gain_v.get(),
                lambda_f_s: f.lambda_f_s.get(),
                sigma_ref_m: f.sigma_ref_m.get(),
                lowpass_hz: f.lowpass_hz.map_or(0.0, |q| q.get()),
                lowpass_second_hz: f.lowpass_second_hz.map_or(0.0, |q| q.get()),
                lowpass_passthrough: f.lowpass_passthrough.map_or(0.0, |q| q.get()),
                biquad: biquad(&c, "fuzzy.biquad", f.biquad.as_ref())?,
            },
            pid: PidSettings {
                kp_v_per_m: p.kp_v_per_m.get(),
                ki_v_per_m_s: p.ki_v_per_m_s.get(),
                kd_v_s_per_m: p.kd_v_s_per_m.get(),
                velocity_feedforward: p.velocity_feedforward.get(),
                integral_limit_v: p.integral_limit_v.get(),
            },
            model_error: ModelError {
                fraction: m.fraction.get(),
                inertial_sign: m.inertial_sign.0,
                bulk_modulus_sign: m.bulk_modulus_sign.0,
                flow_gain_sign: m.flow_gain_sign.0,
            },
        })
    }
}

/// `[adaptive]`: the gains (checked by [`AdaptiveGains::validate`] too), the
/// regressor and the parameter bounds.
fn adaptive(c: &Ctx<'_>, a: &RawAdaptive) -> Result<AdaptiveSettings, ConfigError> {
    let gains = AdaptiveGains {
        lambda_per_s: vector(a.lambda_per_s.get_ref()),
        kd: vector(a.kd.get_ref()),
        gamma: vector(a.gamma.get_ref()),
        adaptation_deadzone: a.adaptation_deadzone.get_ref().get(),
    };
    if let Err(err) = gains.validate() {
        let (key, span) = match err {
            adaptive::AdaptiveError::BadGain { gain: "lambda", .. } => {
                ("lambda_per_s", a.lambda_per_s.span())
            }
            adaptive::AdaptiveError::BadGain { gain: "kd", .. } => ("kd", a.kd.span()),
            adaptive::AdaptiveError::BadGain { gain: "gamma", .. } => ("gamma", a.gamma.span()),
            _ => ("adaptation_deadzone", a.adaptation_deadzone.span()),
        };
        return c.err(&format!("adaptive.{key}"), Some(span), err);
    }
    let regressor_window = a
        .regressor_window
        .map_or(DEFAULT_REGRESSOR_WINDOW, |w| w.get());
    let regressor = match a.regressor {
        None | Some(RegressorName::Estimated) => RegressorSource::Estimated,
        Some(RegressorName::Desired) => RegressorSource::Desired {
            window: regressor_window,
        },
    };
    let b = a.bounds.get_ref();
    let (m, h, d, p) = (
        b.mass_kg.get(),
        b.first_moment_kg_m.get(),
        b.inertia_diagonal_kg_m2.get(),
        b.inertia_product_kg_m2.get(),
    );
    let lower = SVector::<f64, 10>::from([m.0, h.0, h.0, h.0, d.0, p.0, p.0, d.0, p.0, d.0]);
    let upper = SVector::<f64, 10>::from([m.1, h.1, h.1, h.1, d.1, p.1, p.1, d.1, p.1, d.1]);
    let bounds = BoxBounds::new(lower, upper)
        .and_then(|bx| InertialBounds::new(bx, b.min_inertia_eigen_kg_m2.get()))
        .map_err(|err| c.invalid_at("adaptive.bounds", Some(a.bounds.span()), err))?;
    Ok(AdaptiveSettings {
        gains,
        bounds,
        regressor,
        regressor_window,
    })
}

/// A biquad's coefficients `[b0, b1, b2, a1, a2]`, refused unless its poles
/// are inside the unit circle and its DC gain is in `(0, 2]`
/// ([`crate::Biquad::checked`]).
fn biquad(
    c: &Ctx<'_>,
    key: &str,
    raw: Option<&S<[Q<FilterCoef>; 5]>>,
) -> Result<Option<[f64; 5]>, ConfigError> {
    let Some(raw) = raw else { return Ok(None) };
    let v = raw.get_ref().map(|q| q.get());
    if crate::Biquad::new(v).is_none() {
        return c.err(
            key,
            Some(raw.span()),
            "[b0, b1, b2, a1, a2] needs |a2| < 1, |a1| < 1 + a2 (stable poles) and a DC gain (b0 + b1 + b2) / (1 + a1 + a2) in (0, 2]",
        );
    }
    Ok(Some(v))
}

/// `[actuator]`: the motion velocity (a blend needs its weight), the
/// optional flow-gain adaptation and the valve model.
fn actuator(c: &Ctx<'_>, act: &RawActuator) -> Result<ActuatorSettings, ConfigError> {
    let motion_velocity = match (*act.motion_velocity.get_ref(), act.motion_velocity_blend) {
        (MotionName::Measured, _) => MotionVelocity::Measured,
        (MotionName::Desired, _) => MotionVelocity::Desired,
        (MotionName::Reference, _) => MotionVelocity::Reference,
        (MotionName::Blend, Some(w)) => MotionVelocity::Blend(w.get()),
        (MotionName::Blend, None) => {
            return c.err(
                "actuator.motion_velocity_blend",
                Some(act.motion_velocity.span()),
                "\"blend\" needs motion_velocity_blend (weight of the measured velocity, 0..1)",
            );
        }
    };
    Ok(ActuatorSettings {
        force_gain_per_s: act.force_gain_per_s.get(),
        motion_velocity,
        force_rate_feedforward: act.force_rate_feedforward,
        flow_gain: act
            .flow_gain_adaptation
            .as_ref()
            .map(|fg| FlowGainSettings {
                enabled: fg.enabled,
                memory_s: fg.memory_s.get(),
                min_speed_mps: fg.min_speed_mps.get(),
                scale_bounds: fg.scale_bounds.get(),
            }),
        valve_model: act.valve_model.unwrap_or_default(),
        adaptive_force_gain_per_s: act.adaptive_force_gain_per_s.map(|q| q.get()),
        force_error_smoothing: act.force_error_smoothing.map_or(0.0, |q| q.get()),
        force_error_biquad: biquad(
            c,
            "actuator.force_error_biquad",
            act.force_error_biquad.as_ref(),
        )?,
        force_error_common_biquad: biquad(
            c,
            "actuator.force_error_common_biquad",
            act.force_error_common_biquad.as_ref(),
        )?,
        command_biquad: biquad(c, "actuator.command_biquad", act.command_biquad.as_ref())?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/controller.toml"
        ))
        .unwrap()
    }

    #[test]
    fn shipped_config_loads() {
        let s = ControllerSettings::from_toml_str(&shipped(), "controller.toml").unwrap();
        assert_eq!(s.force_source, ForceSource::Hall);
        assert!((s.model_error.fraction - 0.2).abs() < 1e-12);
    }

    /// `[actuator] adaptive_force_gain_per_s`: absent in the shipped file
    /// (the baseline on the AFC's `a`), given in the users' file, and then
    /// only the baseline's actuator settings take it.
    #[test]
    fn adaptive_baseline_force_gain_is_optional_and_its_own() {
        let s = ControllerSettings::from_toml_str(&shipped(), "controller.toml").unwrap();
        assert_eq!(s.actuator.adaptive_force_gain_per_s, None);
        assert_eq!(s.actuator.for_adaptive_baseline(), s.actuator);
        let text = shipped().replace(
            "[actuator]\n",
            "[actuator]\nadaptive_force_gain_per_s = 12.5\n",
        );
        let t = ControllerSettings::from_toml_str(&text, "controller.toml").unwrap();
        assert_eq!(t.actuator.adaptive_force_gain_per_s, Some(12.5));
        assert_eq!(t.actuator.force_gain_per_s, s.actuator.force_gain_per_s);
        assert_eq!(t.actuator.for_adaptive_baseline().force_gain_per_s, 12.5);
        let bad = shipped().replace(
            "[actuator]\n",
            "[actuator]\nadaptive_force_gain_per_s = -1.0\n",
        );
        let e = ControllerSettings::from_toml_str(&bad, "controller.toml").unwrap_err();
        assert!(e.to_string().contains("adaptive_force_gain_per_s"), "{e}");
    }

    #[test]
    fn bad_values_name_key_and_line() {
        let text = shipped();
        for (from, to, key) in [
            (
                "force_source = \"hall\"",
                "force_source = \"magic\"",
                "force_source",
            ),
            (
                "velocity_filter = \"alpha-beta-gamma\"",
                "velocity_filter = \"kalman\"",
                "estimator.velocity_filter",
            ),
            ("fraction = 0.2", "fraction = 1.5", "model_error.fraction"),
            (
                "inertial_sign = -1.0",
                "inertial_sign = 0.5",
                "model_error.inertial_sign",
            ),
            (
                "regressor = \"desired\"",
                "regressor = \"measured\"",
                "adaptive.regressor",
            ),
            (
                "regressor_window = 0.01",
                "regressor_window = -0.01",
                "adaptive.regressor_window",
            ),
            ("gamma = [200.0,", "gamma = [1e300,", "adaptive.gamma[0]"),
            (
                "fk_tolerance_m = 1e-9",
                "fk_tolerance_m = 1e300",
                "estimator.fk_tolerance_m",
            ),
        ] {
            assert!(text.contains(from), "shipped config lacks `{from}`");
            let bad = text.replacen(from, to, 1);
            let e = ControllerSettings::from_toml_str(&bad, "controller.toml").unwrap_err();
            assert_eq!(e.key, key, "{e}");
            let line = text.lines().position(|l| l.contains(from)).unwrap() + 1;
            assert_eq!(e.line, Some(line), "{e}");
            if to.contains("1e300") {
                assert!(
                    e.reason.contains("1e300 is outside the plausible range")
                        || e.reason.contains("1e300 m is outside"),
                    "{e}"
                );
            }
        }
    }

    #[test]
    fn valve_model_is_read_and_a_wrong_one_refused() {
        let s = ControllerSettings::from_toml_str(&shipped(), "controller.toml").unwrap();
        assert_eq!(s.actuator.valve_model, ValveModel::Datasheet);
        let id = shipped().replacen(
            "valve_model = \"datasheet\"",
            "valve_model = \"identified\"",
            1,
        );
        let s = ControllerSettings::from_toml_str(&id, "controller.toml").unwrap();
        assert_eq!(s.actuator.valve_model, ValveModel::Identified);
        let bad = shipped().replacen(
            "valve_model = \"datasheet\"",
            "valve_model = \"measured\"",
            1,
        );
        let e = ControllerSettings::from_toml_str(&bad, "controller.toml").unwrap_err();
        assert!(e.to_string().contains("actuator.valve_model"), "{e}");
        assert!(e.line.is_some());
    }

    #[test]
    fn unknown_key_is_refused() {
        let bad = shipped().replacen("[pid]", "[pid]\nkp = 3.0", 1);
        let e = ControllerSettings::from_toml_str(&bad, "controller.toml").unwrap_err();
        assert!(e.to_string().contains("kp"), "{e}");
        assert!(e.line.is_some());
    }
}
