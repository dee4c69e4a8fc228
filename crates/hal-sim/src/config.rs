//! `configs/plant.toml`: the plant's truth beyond hydraulics and geometry.

use std::path::Path;

use config_diag::Ctx;
use serde::Deserialize;
use toml::Spanned;

use crate::LEGS;

/// Why a plant config (or a geometry or hydraulics file the plant needs) was
/// refused: the shared config diagnostic, naming file, line, key and reason.
pub use config_diag::ConfigError;

/// The moving parts of one leg that the controller does not model. Each is a
/// slender body on the leg axis: its mass, where its centre of mass sits on the
/// axis, and its moment of inertia about the centre of mass for rotation about
/// an axis normal to the leg (spin about the leg axis is neglected).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegMasses {
    /// Rod + piston mass, kg. It slides and swings with the platform joint.
    pub rod_mass_kg: f64,
    /// Distance from the platform joint to the rod's centre of mass, along the
    /// leg towards the base, m.
    pub rod_com_from_platform_joint_m: f64,
    /// Rod inertia about its centre of mass, normal to the leg, kg m^2.
    pub rod_inertia_about_com_kg_m2: f64,
    /// Barrel (cylinder body) mass, kg. It swings about the base joint.
    pub barrel_mass_kg: f64,
    /// Distance from the base joint to the barrel's centre of mass, m.
    pub barrel_com_from_base_joint_m: f64,
    /// Barrel inertia about its centre of mass, normal to the leg, kg m^2.
    pub barrel_inertia_about_com_kg_m2: f64,
}

impl LegMasses {
    /// No moving leg mass (a massless-leg plant, as the controller assumes).
    pub const NONE: LegMasses = LegMasses {
        rod_mass_kg: 0.0,
        rod_com_from_platform_joint_m: 0.0,
        rod_inertia_about_com_kg_m2: 0.0,
        barrel_mass_kg: 0.0,
        barrel_com_from_base_joint_m: 0.0,
        barrel_inertia_about_com_kg_m2: 0.0,
    };
}

/// Which force the Hall channel reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HallForceSource {
    /// Net actuator force `A1 P1 - A2 P2 - friction + end stop` (SPEC's leg force).
    Net,
    /// Pressure force `A1 P1 - A2 P2` (what chamber transducers would give).
    Pressure,
}

/// A bipolar converter: `bits` over `-range .. +range`, clipped outside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adc {
    /// Resolution, bits (1..=24).
    pub bits: u32,
    /// Full scale (each side), in the channel's unit.
    pub range: f64,
}

impl Adc {
    /// Quantise `x`: round to the nearest code, clip to the codes that exist.
    pub fn quantise(&self, x: f64) -> f64 {
        let codes = (1u64 << self.bits) as f64;
        let lsb = 2.0 * self.range / codes;
        let code = ((x + self.range) / lsb).round().clamp(0.0, codes - 1.0);
        code * lsb - self.range
    }

    /// One least significant bit, in the channel's unit.
    pub fn lsb(&self) -> f64 {
        2.0 * self.range / (1u64 << self.bits) as f64
    }
}

/// True LVDT behaviour per leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LvdtTruth {
    /// True `a` of `y = a x + b`, m/V.
    pub gain_m_per_v: [f64; LEGS],
    /// True `b`, m.
    pub offset_m: [f64; LEGS],
    /// White noise at each sample, V rms.
    pub noise_rms_v: f64,
    /// First-order demodulator bandwidth, Hz.
    pub bandwidth_hz: f64,
    /// The converter.
    pub adc: Adc,
}

/// True Hall channel behaviour per leg: `i = F / k + i0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HallTruth {
    /// Which force it reads.
    pub force_source: HallForceSource,
    /// True `k`, N/A.
    pub force_n_per_a: [f64; LEGS],
    /// True `i0`, A.
    pub offset_a: [f64; LEGS],
    /// White noise at each sample, A rms.
    pub noise_rms_a: f64,
    /// First-order bandwidth, Hz.
    pub bandwidth_hz: f64,
    /// The converter.
    pub adc: Adc,
}

/// Per-leg deviations of the true hydraulics from the datasheet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HydraulicsPerLeg {
    /// Multiplier on the flow gain `Kq`.
    pub flow_gain_scale: [f64; LEGS],
    /// Multiplier on the internal leakage.
    pub leakage_scale: [f64; LEGS],
    /// Multiplier on the Coulomb friction.
    pub coulomb_friction_scale: [f64; LEGS],
}

impl HydraulicsPerLeg {
    /// All legs exactly as the datasheet.
    pub const IDENTICAL: HydraulicsPerLeg = HydraulicsPerLeg {
        flow_gain_scale: [1.0; LEGS],
        leakage_scale: [1.0; LEGS],
        coulomb_friction_scale: [1.0; LEGS],
    };
}

/// Everything in `configs/plant.toml`, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantConfig {
    /// Integrator step, s.
    pub step_s: f64,
    /// Stiffness guard: the largest `|lambda| h` of one RK4 sub-step (see
    /// [`crate::Plant::stiffest_rate_1_s`]); infinite turns the guard off.
    pub stiffness_limit: f64,
    /// Default control period of the time base, s (a whole number of steps).
    pub control_period_s: f64,
    /// Moving leg parts.
    pub legs: LegMasses,
    /// Per-leg hydraulic deviations.
    pub hydraulics_per_leg: HydraulicsPerLeg,
    /// LVDT truth.
    pub lvdt: LvdtTruth,
    /// Hall truth.
    pub hall: HallTruth,
    /// Chamber pressure transducer noise, Pa rms.
    pub pressure_noise_rms_pa: f64,
    /// Seed of all noise streams.
    pub seed: u64,
}

impl PlantConfig {
    /// A noise-free, ideal-sensor, massless-leg, identical-leg plant (for tests
    /// and for checking the controller against the model it assumes). Sensors
    /// follow the nominal calibration (a = 0.03 m/V, b = 1.30 m; k = 2000 N/A).
    pub fn ideal() -> Self {
        PlantConfig {
            step_s: 2e-4,
            stiffness_limit: crate::DEFAULT_STIFFNESS_LIMIT,
            control_period_s: 0.01,
            legs: LegMasses::NONE,
            hydraulics_per_leg: HydraulicsPerLeg::IDENTICAL,
            lvdt: LvdtTruth {
                gain_m_per_v: [0.03; LEGS],
                offset_m: [1.30; LEGS],
                noise_rms_v: 0.0,
                bandwidth_hz: 1.0e5,
                adc: Adc {
                    bits: 24,
                    range: 10.24,
                },
            },
            hall: HallTruth {
                force_source: HallForceSource::Net,
                force_n_per_a: [2000.0; LEGS],
                offset_a: [0.0; LEGS],
                noise_rms_a: 0.0,
                bandwidth_hz: 1.0e5,
                adc: Adc {
                    bits: 24,
                    range: 10.0,
                },
            },
            pressure_noise_rms_pa: 0.0,
            seed: 1,
        }
    }

    /// Parse and validate plant TOML text (`file` is used in messages only).
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let ck = Ck(Ctx::new(file, text));
        let raw: RawFile = ck.0.parse()?;
        let step_s = ck.positive("integrator.step_s", &raw.integrator.step_s)?;
        if step_s > 1e-3 {
            return Err(ck.invalid(
                "integrator.step_s",
                raw.integrator.step_s.span(),
                "steps above 1e-3 s are not supported: the 80 Hz spool and the oil-column modes need smaller ones (docs/plant.md)",
            ));
        }
        let stiffness_limit = ck.positive(
            "integrator.stiffness_limit",
            &raw.integrator.stiffness_limit,
        )?;
        if stiffness_limit > 2.785 {
            return Err(ck.invalid(
                "integrator.stiffness_limit",
                raw.integrator.stiffness_limit.span(),
                "RK4 is unstable for |lambda| h above 2.785",
            ));
        }
        let period = ck.positive(
            "integrator.control_period_s",
            &raw.integrator.control_period_s,
        )?;
        if substeps(period, step_s).is_none() {
            return Err(ck.invalid(
                "integrator.control_period_s",
                raw.integrator.control_period_s.span(),
                "must be a whole number (>= 1) of integrator steps",
            ));
        }
        let l = &raw.legs;
        let legs = LegMasses {
            rod_mass_kg: ck.non_negative("legs.rod_mass_kg", &l.rod_mass_kg)?,
            rod_com_from_platform_joint_m: ck.non_negative(
                "legs.rod_com_from_platform_joint_m",
                &l.rod_com_from_platform_joint_m,
            )?,
            rod_inertia_about_com_kg_m2: ck.non_negative(
                "legs.rod_inertia_about_com_kg_m2",
                &l.rod_inertia_about_com_kg_m2,
            )?,
            barrel_mass_kg: ck.non_negative("legs.barrel_mass_kg", &l.barrel_mass_kg)?,
            barrel_com_from_base_joint_m: ck.non_negative(
                "legs.barrel_com_from_base_joint_m",
                &l.barrel_com_from_base_joint_m,
            )?,
            barrel_inertia_about_com_kg_m2: ck.non_negative(
                "legs.barrel_inertia_about_com_kg_m2",
                &l.barrel_inertia_about_com_kg_m2,
            )?,
        };
        let h = &raw.hydraulics_per_leg;
        let hydraulics_per_leg = HydraulicsPerLeg {
            flow_gain_scale: ck
                .positive6("hydraulics_per_leg.flow_gain_scale", &h.flow_gain_scale)?,
            leakage_scale: ck
                .non_negative6("hydraulics_per_leg.leakage_scale", &h.leakage_scale)?,
            coulomb_friction_scale: ck.non_negative6(
                "hydraulics_per_leg.coulomb_friction_scale",
                &h.coulomb_friction_scale,
            )?,
        };
        let lv = &raw.lvdt;
        let lvdt = LvdtTruth {
            gain_m_per_v: ck.positive6("lvdt.gain_m_per_v", &lv.gain_m_per_v)?,
            offset_m: ck.finite6("lvdt.offset_m", &lv.offset_m)?,
            noise_rms_v: ck.non_negative("lvdt.noise_rms_v", &lv.noise_rms_v)?,
            bandwidth_hz: ck.positive("lvdt.bandwidth_hz", &lv.bandwidth_hz)?,
            adc: Adc {
                bits: ck.bits("lvdt.adc_bits", &lv.adc_bits)?,
                range: ck.positive("lvdt.adc_range_v", &lv.adc_range_v)?,
            },
        };
        let ha = &raw.hall;
        let force_source = match ha.force_source.get_ref().as_str() {
            "net" => HallForceSource::Net,
            "pressure" => HallForceSource::Pressure,
            _ => {
                return Err(ck.invalid(
                    "hall.force_source",
                    ha.force_source.span(),
                    "must be \"net\" or \"pressure\"",
                ));
            }
        };
        let hall = HallTruth {
            force_source,
            force_n_per_a: ck.positive6("hall.force_n_per_a", &ha.force_n_per_a)?,
            offset_a: ck.finite6("hall.offset_a", &ha.offset_a)?,
            noise_rms_a: ck.non_negative("hall.noise_rms_a", &ha.noise_rms_a)?,
            bandwidth_hz: ck.positive("hall.bandwidth_hz", &ha.bandwidth_hz)?,
            adc: Adc {
                bits: ck.bits("hall.adc_bits", &ha.adc_bits)?,
                range: ck.positive("hall.adc_range_a", &ha.adc_range_a)?,
            },
        };
        Ok(PlantConfig {
            step_s,
            stiffness_limit,
            control_period_s: period,
            legs,
            hydraulics_per_leg,
            lvdt,
            hall,
            pressure_noise_rms_pa: ck
                .non_negative("pressure.noise_rms_bar", &raw.pressure.noise_rms_bar)?
                * 1e5,
            seed: *raw.noise.seed.get_ref(),
        })
    }

    /// Read, parse and validate a plant config file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = config_diag::read_file(path)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }
}

/// The number of integrator steps in one control period, if it is a whole
/// number (within 1e-9 relative) and at least one.
pub fn substeps(period_s: f64, step_s: f64) -> Option<u32> {
    if !(period_s.is_finite() && step_s.is_finite() && period_s > 0.0 && step_s > 0.0) {
        return None;
    }
    let n = (period_s / step_s).round();
    if (1.0..1.0e9).contains(&n) && (n * step_s - period_s).abs() <= 1e-9 * period_s {
        Some(n as u32)
    } else {
        None
    }
}

type V = Spanned<f64>;
type A6 = Spanned<[f64; LEGS]>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    integrator: RawIntegrator,
    legs: RawLegs,
    hydraulics_per_leg: RawPerLeg,
    lvdt: RawLvdt,
    hall: RawHall,
    pressure: RawPressure,
    noise: RawNoise,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawIntegrator {
    step_s: V,
    stiffness_limit: V,
    control_period_s: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLegs {
    rod_mass_kg: V,
    rod_com_from_platform_joint_m: V,
    rod_inertia_about_com_kg_m2: V,
    barrel_mass_kg: V,
    barrel_com_from_base_joint_m: V,
    barrel_inertia_about_com_kg_m2: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPerLeg {
    flow_gain_scale: A6,
    leakage_scale: A6,
    coulomb_friction_scale: A6,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLvdt {
    gain_m_per_v: A6,
    offset_m: A6,
    noise_rms_v: V,
    bandwidth_hz: V,
    adc_bits: Spanned<i64>,
    adc_range_v: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHall {
    force_source: Spanned<String>,
    force_n_per_a: A6,
    offset_a: A6,
    noise_rms_a: V,
    bandwidth_hz: V,
    adc_bits: Spanned<i64>,
    adc_range_a: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPressure {
    noise_rms_bar: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNoise {
    seed: Spanned<u64>,
}

struct Ck<'a>(Ctx<'a>);

impl Ck<'_> {
    fn invalid(&self, key: &str, span: core::ops::Range<usize>, reason: &str) -> ConfigError {
        self.0.invalid_at(key, Some(span), reason)
    }

    fn check(
        &self,
        key: &str,
        span: core::ops::Range<usize>,
        x: f64,
        min: Option<f64>,
        strict: bool,
    ) -> Result<f64, ConfigError> {
        if !x.is_finite() {
            return Err(self.invalid(key, span, &format!("{x} is not a finite number")));
        }
        if let Some(m) = min {
            if strict && x <= m {
                return Err(self.invalid(key, span, &format!("{x} must be greater than {m}")));
            }
            if !strict && x < m {
                return Err(self.invalid(key, span, &format!("{x} must not be below {m}")));
            }
        }
        Ok(x)
    }

    fn positive(&self, key: &str, v: &V) -> Result<f64, ConfigError> {
        self.check(key, v.span(), *v.get_ref(), Some(0.0), true)
    }

    fn non_negative(&self, key: &str, v: &V) -> Result<f64, ConfigError> {
        self.check(key, v.span(), *v.get_ref(), Some(0.0), false)
    }

    fn six(
        &self,
        key: &str,
        v: &A6,
        min: Option<f64>,
        strict: bool,
    ) -> Result<[f64; LEGS], ConfigError> {
        let a = *v.get_ref();
        for (i, x) in a.iter().enumerate() {
            self.check(&format!("{key}[{i}]"), v.span(), *x, min, strict)?;
        }
        Ok(a)
    }

    fn positive6(&self, key: &str, v: &A6) -> Result<[f64; LEGS], ConfigError> {
        self.six(key, v, Some(0.0), true)
    }

    fn non_negative6(&self, key: &str, v: &A6) -> Result<[f64; LEGS], ConfigError> {
        self.six(key, v, Some(0.0), false)
    }

    fn finite6(&self, key: &str, v: &A6) -> Result<[f64; LEGS], ConfigError> {
        self.six(key, v, None, false)
    }

    fn bits(&self, key: &str, v: &Spanned<i64>) -> Result<u32, ConfigError> {
        let b = *v.get_ref();
        if (1..=24).contains(&b) {
            Ok(b as u32)
        } else {
            Err(self.invalid(key, v.span(), &format!("{b} bits: must be 1..=24")))
        }
    }
}
