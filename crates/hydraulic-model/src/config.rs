//! Loading `configs/hydraulics.toml` (feature `std`).
//!
//! The file is written in the units a hydraulics engineer uses (bar, L/min at
//! the rated drop, mm bore and rod, cm^3 dead volume, Hz); every key names its
//! unit. Values are converted to SI on load and validated; a bad file is
//! refused with its path, the key, the line and the reason.

use std::path::Path;

use config_diag::{Ctx, ErrorKind};
use serde::Deserialize;
use toml::Spanned;

use crate::params::{ActuatorParams, Cylinder, EndStops, Friction, Oil, Supply, Valve};

pub use config_diag::ConfigError;

type V = Spanned<f64>;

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
    bore_mm: V,
    rod_mm: V,
    stroke_mm: V,
    cap_dead_volume_cm3: V,
    rod_dead_volume_cm3: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOil {
    bulk_modulus_bar: V,
    density_kg_per_m3: V,
    cavitation_knee_bar: V,
    vapour_pressure_bar: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSupply {
    supply_pressure_bar: V,
    return_pressure_bar: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawValve {
    rated_flow_l_per_min: V,
    rated_drop_per_land_bar: V,
    discharge_coefficient: V,
    laminar_band_bar: V,
    spool_natural_frequency_hz: V,
    spool_damping_ratio: V,
    command_full_scale_v: V,
    spool_limit: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLeakage {
    internal_l_per_min_per_bar: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFriction {
    viscous_n_s_per_m: V,
    coulomb_n: V,
    coulomb_smoothing_mm_per_s: V,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEndStops {
    stiffness_n_per_mm: V,
    damping_n_s_per_m: V,
    damping_ramp_mm: V,
}

struct Checker<'a>(Ctx<'a>);

enum Rule {
    Positive,
    NonNegative,
    Finite,
}

impl Checker<'_> {
    fn invalid(&self, key: &str, v: &V, reason: &str) -> ConfigError {
        self.0
            .invalid(key, v, format!("value {}: {reason}", v.get_ref()))
    }

    fn get(&self, key: &str, v: &V, rule: Rule) -> Result<f64, ConfigError> {
        let x = *v.get_ref();
        if !x.is_finite() {
            return Err(self.invalid(key, v, "must be a finite number"));
        }
        match rule {
            Rule::Positive if x <= 0.0 => Err(self.invalid(key, v, "must be greater than zero")),
            Rule::NonNegative if x < 0.0 => Err(self.invalid(key, v, "must not be negative")),
            _ => Ok(x),
        }
    }
}

const BAR: f64 = 1.0e5;
const L_PER_MIN: f64 = 1.0e-3 / 60.0;

/// Parse and validate hydraulics TOML text. `file` is only used in error
/// messages (pass the path it came from).
pub fn params_from_toml_str(text: &str, file: &str) -> Result<ActuatorParams, ConfigError> {
    let ck = Checker(Ctx::new(file, text));
    let raw: RawFile = ck.0.parse()?;
    use Rule::*;

    let c = &raw.cylinder;
    let bore_m = ck.get("cylinder.bore_mm", &c.bore_mm, Positive)? * 1e-3;
    let rod_m = ck.get("cylinder.rod_mm", &c.rod_mm, Positive)? * 1e-3;
    if rod_m >= bore_m {
        return Err(ck.invalid(
            "cylinder.rod_mm",
            &c.rod_mm,
            "the rod must be thinner than the bore",
        ));
    }
    let quarter_pi = core::f64::consts::FRAC_PI_4;
    let cylinder = Cylinder {
        cap_area_m2: quarter_pi * bore_m * bore_m,
        annulus_area_m2: quarter_pi * (bore_m * bore_m - rod_m * rod_m),
        stroke_m: ck.get("cylinder.stroke_mm", &c.stroke_mm, Positive)? * 1e-3,
        cap_dead_volume_m3: ck.get(
            "cylinder.cap_dead_volume_cm3",
            &c.cap_dead_volume_cm3,
            Positive,
        )? * 1e-6,
        rod_dead_volume_m3: ck.get(
            "cylinder.rod_dead_volume_cm3",
            &c.rod_dead_volume_cm3,
            Positive,
        )? * 1e-6,
    };

    let o = &raw.oil;
    let knee_pa = ck.get("oil.cavitation_knee_bar", &o.cavitation_knee_bar, Finite)? * BAR;
    let vap_pa = ck.get("oil.vapour_pressure_bar", &o.vapour_pressure_bar, Finite)? * BAR;
    if vap_pa >= knee_pa {
        return Err(ck.invalid(
            "oil.vapour_pressure_bar",
            &o.vapour_pressure_bar,
            "must be below oil.cavitation_knee_bar",
        ));
    }
    if vap_pa < -1.013 * BAR {
        return Err(ck.invalid(
            "oil.vapour_pressure_bar",
            &o.vapour_pressure_bar,
            "a gauge pressure below -1.013 bar is below vacuum",
        ));
    }
    let oil = Oil {
        bulk_modulus_pa: ck.get("oil.bulk_modulus_bar", &o.bulk_modulus_bar, Positive)? * BAR,
        density_kg_m3: ck.get("oil.density_kg_per_m3", &o.density_kg_per_m3, Positive)?,
        cavitation_knee_pa: knee_pa,
        vapour_pressure_pa: vap_pa,
    };

    let s = &raw.supply;
    let ps = ck.get(
        "supply.supply_pressure_bar",
        &s.supply_pressure_bar,
        Positive,
    )? * BAR;
    let pr = ck.get("supply.return_pressure_bar", &s.return_pressure_bar, Finite)? * BAR;
    if pr >= ps {
        return Err(ck.invalid(
            "supply.return_pressure_bar",
            &s.return_pressure_bar,
            "must be below supply.supply_pressure_bar",
        ));
    }
    if pr < knee_pa {
        return Err(ck.invalid(
            "supply.return_pressure_bar",
            &s.return_pressure_bar,
            "must not be below oil.cavitation_knee_bar",
        ));
    }
    let supply = Supply {
        supply_pa: ps,
        return_pa: pr,
    };

    let v = &raw.valve;
    let rated_q = ck.get(
        "valve.rated_flow_l_per_min",
        &v.rated_flow_l_per_min,
        Positive,
    )? * L_PER_MIN;
    let rated_dp = ck.get(
        "valve.rated_drop_per_land_bar",
        &v.rated_drop_per_land_bar,
        Positive,
    )? * BAR;
    let cd = ck.get(
        "valve.discharge_coefficient",
        &v.discharge_coefficient,
        Positive,
    )?;
    if cd > 1.0 {
        return Err(ck.invalid(
            "valve.discharge_coefficient",
            &v.discharge_coefficient,
            "a discharge coefficient above 1 is not physical",
        ));
    }
    let band = ck.get("valve.laminar_band_bar", &v.laminar_band_bar, Positive)? * BAR;
    if band >= rated_dp {
        return Err(ck.invalid(
            "valve.laminar_band_bar",
            &v.laminar_band_bar,
            "the laminar band must be narrower than the rated drop",
        ));
    }
    let zeta = ck.get(
        "valve.spool_damping_ratio",
        &v.spool_damping_ratio,
        Positive,
    )?;
    let valve = Valve {
        flow_gain_m3_s_per_sqrt_pa: rated_q / rated_dp.sqrt(),
        discharge_coefficient: cd,
        laminar_band_pa: band,
        spool_natural_frequency_rad_s: 2.0
            * core::f64::consts::PI
            * ck.get(
                "valve.spool_natural_frequency_hz",
                &v.spool_natural_frequency_hz,
                Positive,
            )?,
        spool_damping_ratio: zeta,
        command_full_scale_v: ck.get(
            "valve.command_full_scale_v",
            &v.command_full_scale_v,
            Positive,
        )?,
        spool_limit: ck.get("valve.spool_limit", &v.spool_limit, Positive)?,
    };

    let l = &raw.leakage;
    let leak = ck.get(
        "leakage.internal_l_per_min_per_bar",
        &l.internal_l_per_min_per_bar,
        NonNegative,
    )? * L_PER_MIN
        / BAR;

    let f = &raw.friction;
    let friction = Friction {
        viscous_n_s_per_m: ck.get(
            "friction.viscous_n_s_per_m",
            &f.viscous_n_s_per_m,
            NonNegative,
        )?,
        coulomb_n: ck.get("friction.coulomb_n", &f.coulomb_n, NonNegative)?,
        coulomb_smoothing_m_s: ck.get(
            "friction.coulomb_smoothing_mm_per_s",
            &f.coulomb_smoothing_mm_per_s,
            Positive,
        )? * 1e-3,
    };

    let e = &raw.end_stops;
    let end_stops = EndStops {
        stiffness_n_per_m: ck.get(
            "end_stops.stiffness_n_per_mm",
            &e.stiffness_n_per_mm,
            NonNegative,
        )? * 1e3,
        damping_n_s_per_m: ck.get(
            "end_stops.damping_n_s_per_m",
            &e.damping_n_s_per_m,
            NonNegative,
        )?,
        damping_ramp_m: ck.get("end_stops.damping_ramp_mm", &e.damping_ramp_mm, Positive)? * 1e-3,
    };

    let params = ActuatorParams {
        cylinder,
        oil,
        supply,
        valve,
        internal_leakage_m3_s_per_pa: leak,
        friction,
        end_stops,
    };
    // Every key was checked above; this catches anything a future field adds.
    params.validate().map_err(|e| {
        ConfigError::new(
            ErrorKind::Invalid,
            file,
            "",
            format!("derived parameter `{}` {}", e.key, e.reason),
        )
    })?;
    Ok(params)
}

/// Read, parse and validate a hydraulics config file.
pub fn load_params(path: impl AsRef<Path>) -> Result<ActuatorParams, ConfigError> {
    let path = path.as_ref();
    let text = config_diag::read_file(path)?;
    params_from_toml_str(&text, &path.display().to_string())
}
