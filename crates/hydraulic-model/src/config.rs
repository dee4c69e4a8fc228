//! Loading `configs/hydraulics.toml` (feature `std`).
//!
//! The file is written in the units a hydraulics engineer uses (bar, L/min at
//! the rated drop, mm bore and rod, cm^3 dead volume, Hz); every key names its
//! unit. Each key is read as a [`Q`] of a quantity below, whose plausible range
//! is wide enough for any industrial servo cylinder (`docs/configs.md`); the
//! values are converted to SI and the checks relating keys applied. A bad file
//! is refused with its path, the key, the line and the reason.

use std::path::Path;

use config_diag::{Ctx, ErrorKind, Q};
use serde::Deserialize;
use toml::Spanned;

use crate::params::{ActuatorParams, Cylinder, EndStops, Friction, Oil, Supply, Valve};

pub use config_diag::ConfigError;

config_diag::plausible! {
    /// Cylinder bore or rod diameter.
    pub DiameterMm = [2.0, 1000.0], "mm";
    /// Cylinder stroke.
    pub StrokeMm = [5.0, 10_000.0], "mm";
    /// Dead volume of a chamber with its hoses and manifold.
    pub DeadVolumeCm3 = [0.1, 1.0e5], "cm^3";
    /// Effective bulk modulus (entrained air lowers it; water is about 22000 bar).
    pub BulkModulusBar = [100.0, 25_000.0], "bar";
    /// Fluid density (mineral oil to phosphate esters and water glycol).
    pub DensityKgM3 = [500.0, 2000.0], "kg/m^3";
    /// A gauge pressure that may be sub-atmospheric (knee, vapour, return).
    pub LowPressureBar = [-1.013, 100.0], "bar (gauge)";
    /// Supply pressure of a hydraulic power unit.
    pub SupplyBar = [1.0, 1000.0], "bar";
    /// Rated valve flow.
    pub RatedFlowLMin = [0.01, 10_000.0], "L/min";
    /// Rated pressure drop per land, or the laminar band.
    pub DropBar = [1.0e-3, 500.0], "bar";
    /// Orifice discharge coefficient.
    pub DischargeCoefficient = [0.1, 1.0], "";
    /// Spool natural frequency.
    pub SpoolFrequencyHz = [1.0, 2000.0], "Hz";
    /// Spool damping ratio.
    pub DampingRatio = [0.05, 5.0], "";
    /// Valve command full scale.
    pub FullScaleV = [0.1, 100.0], "V";
    /// Spool travel stop, fraction of full opening.
    pub SpoolLimit = [0.1, 2.0], "";
    /// Internal (cross-piston) leakage coefficient.
    pub LeakageLMinBar = [0.0, 1.0], "L/min/bar";
    /// Viscous friction, or end-stop damping.
    pub DampingNsM = [0.0, 1.0e7], "N s/m";
    /// Coulomb friction force.
    pub CoulombN = [0.0, 1.0e5], "N";
    /// Velocity scale of the smoothed Coulomb term.
    pub SmoothingMmS = [1.0e-3, 1000.0], "mm/s";
    /// End-stop contact stiffness.
    pub StiffnessNMm = [0.0, 1.0e7], "N/mm";
    /// Distance over which the end-stop damping ramps in.
    pub RampMm = [1.0e-3, 100.0], "mm";
}

type S<R> = Spanned<Q<R>>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    cylinder: RawCylinder,
    oil: RawOil,
    supply: RawSupply,
    valve: RawValve,
    leakage: RawLeakage,
    friction: RawFriction,
    end_stops: RawEndStops,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCylinder {
    bore_mm: Q<DiameterMm>,
    rod_mm: S<DiameterMm>,
    stroke_mm: Q<StrokeMm>,
    cap_dead_volume_cm3: Q<DeadVolumeCm3>,
    rod_dead_volume_cm3: Q<DeadVolumeCm3>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOil {
    bulk_modulus_bar: Q<BulkModulusBar>,
    density_kg_per_m3: Q<DensityKgM3>,
    cavitation_knee_bar: Q<LowPressureBar>,
    vapour_pressure_bar: S<LowPressureBar>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSupply {
    supply_pressure_bar: Q<SupplyBar>,
    return_pressure_bar: S<LowPressureBar>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawValve {
    rated_flow_l_per_min: Q<RatedFlowLMin>,
    rated_drop_per_land_bar: Q<DropBar>,
    discharge_coefficient: Q<DischargeCoefficient>,
    laminar_band_bar: S<DropBar>,
    spool_natural_frequency_hz: Q<SpoolFrequencyHz>,
    spool_damping_ratio: Q<DampingRatio>,
    command_full_scale_v: Q<FullScaleV>,
    spool_limit: Q<SpoolLimit>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLeakage {
    internal_l_per_min_per_bar: Q<LeakageLMinBar>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFriction {
    viscous_n_s_per_m: Q<DampingNsM>,
    coulomb_n: Q<CoulombN>,
    coulomb_smoothing_mm_per_s: Q<SmoothingMmS>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEndStops {
    stiffness_n_per_mm: Q<StiffnessNMm>,
    damping_n_s_per_m: Q<DampingNsM>,
    damping_ramp_mm: Q<RampMm>,
}

const BAR: f64 = 1.0e5;
const L_PER_MIN: f64 = 1.0e-3 / 60.0;

/// Parse and validate hydraulics TOML text. `file` is only used in error
/// messages (pass the path it came from).
pub fn params_from_toml_str(text: &str, file: &str) -> Result<ActuatorParams, ConfigError> {
    let ctx = Ctx::new(file, text);
    let raw: RawFile = ctx.parse()?;
    cross_checks(&ctx, &raw)?;
    let (c, o, s, v) = (&raw.cylinder, &raw.oil, &raw.supply, &raw.valve);
    let (bore_m, rod_m) = (c.bore_mm.get() * 1e-3, c.rod_mm.get_ref().get() * 1e-3);
    let quarter_pi = core::f64::consts::FRAC_PI_4;
    let params = ActuatorParams {
        cylinder: Cylinder {
            cap_area_m2: quarter_pi * bore_m * bore_m,
            annulus_area_m2: quarter_pi * (bore_m * bore_m - rod_m * rod_m),
            stroke_m: c.stroke_mm.get() * 1e-3,
            cap_dead_volume_m3: c.cap_dead_volume_cm3.get() * 1e-6,
            rod_dead_volume_m3: c.rod_dead_volume_cm3.get() * 1e-6,
        },
        oil: Oil {
            bulk_modulus_pa: o.bulk_modulus_bar.get() * BAR,
            density_kg_m3: o.density_kg_per_m3.get(),
            cavitation_knee_pa: o.cavitation_knee_bar.get() * BAR,
            vapour_pressure_pa: o.vapour_pressure_bar.get_ref().get() * BAR,
        },
        supply: Supply {
            supply_pa: s.supply_pressure_bar.get() * BAR,
            return_pa: s.return_pressure_bar.get_ref().get() * BAR,
        },
        valve: Valve {
            flow_gain_m3_s_per_sqrt_pa: v.rated_flow_l_per_min.get() * L_PER_MIN
                / (v.rated_drop_per_land_bar.get() * BAR).sqrt(),
            discharge_coefficient: v.discharge_coefficient.get(),
            laminar_band_pa: v.laminar_band_bar.get_ref().get() * BAR,
            spool_natural_frequency_rad_s: 2.0
                * core::f64::consts::PI
                * v.spool_natural_frequency_hz.get(),
            spool_damping_ratio: v.spool_damping_ratio.get(),
            command_full_scale_v: v.command_full_scale_v.get(),
            spool_limit: v.spool_limit.get(),
        },
        internal_leakage_m3_s_per_pa: raw.leakage.internal_l_per_min_per_bar.get() * L_PER_MIN
            / BAR,
        friction: Friction {
            viscous_n_s_per_m: raw.friction.viscous_n_s_per_m.get(),
            coulomb_n: raw.friction.coulomb_n.get(),
            coulomb_smoothing_m_s: raw.friction.coulomb_smoothing_mm_per_s.get() * 1e-3,
        },
        end_stops: EndStops {
            stiffness_n_per_m: raw.end_stops.stiffness_n_per_mm.get() * 1e3,
            damping_n_s_per_m: raw.end_stops.damping_n_s_per_m.get(),
            damping_ramp_m: raw.end_stops.damping_ramp_mm.get() * 1e-3,
        },
    };
    // The keys were checked above; this catches anything a future field adds.
    params.validate().map_err(|e| {
        let reason = format!("derived parameter `{}` {}", e.key, e.reason);
        ConfigError::new(ErrorKind::Invalid, file, "", reason)
    })?;
    Ok(params)
}

/// The checks that relate one key to another.
fn cross_checks(ctx: &Ctx<'_>, raw: &RawFile) -> Result<(), ConfigError> {
    let (c, o, s, v) = (&raw.cylinder, &raw.oil, &raw.supply, &raw.valve);
    let knee = o.cavitation_knee_bar.get();
    let ret = s.return_pressure_bar.get_ref().get();
    let checks = [
        (
            c.rod_mm.get_ref().get() >= c.bore_mm.get(),
            ("cylinder.rod_mm", c.rod_mm.span()),
            "the rod must be thinner than the bore",
        ),
        (
            o.vapour_pressure_bar.get_ref().get() >= knee,
            ("oil.vapour_pressure_bar", o.vapour_pressure_bar.span()),
            "must be below oil.cavitation_knee_bar",
        ),
        (
            ret >= s.supply_pressure_bar.get(),
            ("supply.return_pressure_bar", s.return_pressure_bar.span()),
            "must be below supply.supply_pressure_bar",
        ),
        (
            ret < knee,
            ("supply.return_pressure_bar", s.return_pressure_bar.span()),
            "must not be below oil.cavitation_knee_bar",
        ),
        (
            v.laminar_band_bar.get_ref().get() >= v.rated_drop_per_land_bar.get(),
            ("valve.laminar_band_bar", v.laminar_band_bar.span()),
            "the laminar band must be narrower than the rated drop",
        ),
    ];
    match checks.into_iter().find(|(bad, _, _)| *bad) {
        Some((_, (key, span), why)) => ctx.err(key, Some(span), why),
        None => Ok(()),
    }
}

/// Read, parse and validate a hydraulics config file.
pub fn load_params(path: impl AsRef<Path>) -> Result<ActuatorParams, ConfigError> {
    config_diag::load_file(path, params_from_toml_str)
}
