//! `configs/plant.toml`: the plant's truth beyond hydraulics and geometry.

use std::path::Path;

use config_diag::common::{PeriodS, Scale};
use config_diag::{Ctx, Int, Q};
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

/// How the plant integrates its joint state (`integrator.scheme`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntegratorScheme {
    /// Classical RK4 over all 37 states (`"rk4"`; also what a `plant.toml`
    /// without the key gets, the plant's integrator before the key existed).
    #[default]
    Rk4,
    /// Classical RK4 for the rigid body and the spools, exponential RK4
    /// (Cox-Matthews ETDRK4) for the twelve chamber pressures on their
    /// decay rates frozen at each step's start (`"exp-rk4"`). More accurate
    /// than RK4 at a long step where valves saturate; at the stiffest point
    /// (end stops) it still needs the stiffness guard (docs/plant.md).
    ExpRk4,
}

/// Which force the Hall channel reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HallForceSource {
    /// Net actuator force `A1 P1 - A2 P2 - friction + end stop` (the leg force
    /// of docs/design.md section 2).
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
    /// Integration scheme.
    pub scheme: IntegratorScheme,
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
            scheme: IntegratorScheme::Rk4,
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
        let ctx = Ctx::new(file, text);
        let raw: RawFile = ctx.parse()?;
        let i = &raw.integrator;
        let (step_s, period) = (i.step_s.get(), i.control_period_s.get_ref().get());
        if substeps(period, step_s).is_none() {
            let why = "must be a whole number (>= 1) of integrator.step_s";
            return ctx.err(
                "integrator.control_period_s",
                Some(i.control_period_s.span()),
                why,
            );
        }
        let (l, h, lv, ha) = (&raw.legs, &raw.hydraulics_per_leg, &raw.lvdt, &raw.hall);
        let six = |a: &[Q<Scale>; LEGS]| a.map(|q| q.get());
        Ok(PlantConfig {
            scheme: i.scheme,
            step_s,
            stiffness_limit: i.stiffness_limit.get(),
            control_period_s: period,
            legs: LegMasses {
                rod_mass_kg: l.rod_mass_kg.get(),
                rod_com_from_platform_joint_m: l.rod_com_from_platform_joint_m.get(),
                rod_inertia_about_com_kg_m2: l.rod_inertia_about_com_kg_m2.get(),
                barrel_mass_kg: l.barrel_mass_kg.get(),
                barrel_com_from_base_joint_m: l.barrel_com_from_base_joint_m.get(),
                barrel_inertia_about_com_kg_m2: l.barrel_inertia_about_com_kg_m2.get(),
            },
            hydraulics_per_leg: HydraulicsPerLeg {
                flow_gain_scale: six(&h.flow_gain_scale),
                leakage_scale: h.leakage_scale.map(|q| q.get()),
                coulomb_friction_scale: h.coulomb_friction_scale.map(|q| q.get()),
            },
            lvdt: LvdtTruth {
                gain_m_per_v: lv.gain_m_per_v.map(|q| q.get()),
                offset_m: lv.offset_m.map(|q| q.get()),
                noise_rms_v: lv.noise_rms_v.get(),
                bandwidth_hz: lv.bandwidth_hz.get(),
                adc: Adc {
                    bits: lv.adc_bits.get() as u32,
                    range: lv.adc_range_v.get(),
                },
            },
            hall: HallTruth {
                force_source: ha.force_source,
                force_n_per_a: ha.force_n_per_a.map(|q| q.get()),
                offset_a: ha.offset_a.map(|q| q.get()),
                noise_rms_a: ha.noise_rms_a.get(),
                bandwidth_hz: ha.bandwidth_hz.get(),
                adc: Adc {
                    bits: ha.adc_bits.get() as u32,
                    range: ha.adc_range_a.get(),
                },
            },
            pressure_noise_rms_pa: raw.pressure.noise_rms_bar.get() * 1e5,
            seed: raw.noise.seed,
        })
    }

    /// Read, parse and validate a plant config file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        config_diag::load_file(path, Self::from_toml_str)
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

config_diag::plausible! {
    /// The integrator step (the 80 Hz spool and the oil-column modes need
    /// 1e-3 s or less, docs/plant.md).
    pub StepS = [1.0e-7, 1.0e-3], "s";
    /// `|lambda| h` of the stiffest mode (RK4 is unstable above 2.785).
    pub StiffnessLimit = [1.0e-3, 2.785], "";
    /// A leg part's mass.
    pub PartMassKg = [0.0, 1.0e4], "kg";
    /// A distance along a leg.
    pub AlongLegM = [0.0, 100.0], "m";
    /// A leg part's moment of inertia.
    pub PartInertiaKgM2 = [0.0, 1.0e5], "kg m^2";
    /// A per-leg scale that may be zero (leakage, friction).
    pub ScaleOrZero = [0.0, 100.0], "";
    /// A true LVDT gain (the sign follows the wiring; 10x the nominal 0.03 m/V).
    pub LvdtGainMPerV = [1.0e-4, 0.3], "m/V";
    /// A true LVDT offset: the leg length at 0 V.
    pub LvdtOffsetM = [0.0, 5.0], "m";
    /// Sensor noise at a converter input.
    pub NoiseV = [0.0, 1.0], "V rms";
    /// A sensor or demodulator bandwidth.
    pub BandwidthHz = [0.1, 1.0e6], "Hz";
    /// An ADC's bipolar input range.
    pub AdcRangeV = [0.1, 100.0], "V";
    /// A true Hall gain.
    pub HallNPerA = [1.0, 1.0e6], "N/A";
    /// A Hall offset.
    pub HallOffsetA = [-10.0, 10.0], "A";
    /// Hall noise.
    pub NoiseA = [0.0, 10.0], "A rms";
    /// An ADC's bipolar current range.
    pub AdcRangeA = [0.01, 1000.0], "A";
    /// Pressure transducer noise.
    pub NoiseBar = [0.0, 100.0], "bar rms";
}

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
    #[serde(default)]
    scheme: IntegratorScheme,
    step_s: Q<StepS>,
    stiffness_limit: Q<StiffnessLimit>,
    control_period_s: Spanned<Q<PeriodS>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLegs {
    rod_mass_kg: Q<PartMassKg>,
    rod_com_from_platform_joint_m: Q<AlongLegM>,
    rod_inertia_about_com_kg_m2: Q<PartInertiaKgM2>,
    barrel_mass_kg: Q<PartMassKg>,
    barrel_com_from_base_joint_m: Q<AlongLegM>,
    barrel_inertia_about_com_kg_m2: Q<PartInertiaKgM2>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPerLeg {
    flow_gain_scale: [Q<Scale>; LEGS],
    leakage_scale: [Q<ScaleOrZero>; LEGS],
    coulomb_friction_scale: [Q<ScaleOrZero>; LEGS],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLvdt {
    gain_m_per_v: [Q<LvdtGainMPerV>; LEGS],
    offset_m: [Q<LvdtOffsetM>; LEGS],
    noise_rms_v: Q<NoiseV>,
    bandwidth_hz: Q<BandwidthHz>,
    adc_bits: Int<1, 24>,
    adc_range_v: Q<AdcRangeV>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHall {
    force_source: HallForceSource,
    force_n_per_a: [Q<HallNPerA>; LEGS],
    offset_a: [Q<HallOffsetA>; LEGS],
    noise_rms_a: Q<NoiseA>,
    bandwidth_hz: Q<BandwidthHz>,
    adc_bits: Int<1, 24>,
    adc_range_a: Q<AdcRangeA>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPressure {
    noise_rms_bar: Q<NoiseBar>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNoise {
    seed: u64,
}
