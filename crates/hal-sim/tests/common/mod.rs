//! Shared set-up for the plant tests: the shipped configs.
#![allow(dead_code)]

use hal_sim::{LegMasses, Plant, PlantConfig, leg_hydraulics};
use hydraulic_model::ActuatorParams;
use stewart_kin::{PlatformConfig, Pose};

pub const CONFIGS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");

pub fn platform() -> PlatformConfig {
    PlatformConfig::load(format!("{CONFIGS}/geometry.toml")).unwrap()
}

pub fn datasheet() -> ActuatorParams {
    hydraulic_model::load_params(format!("{CONFIGS}/hydraulics.toml")).unwrap()
}

pub fn plant_config() -> PlantConfig {
    PlantConfig::load(format!("{CONFIGS}/plant.toml")).unwrap()
}

/// A plant at rest at `pose` with the given hydraulics, leg masses and step.
pub fn plant_at(pose: &Pose, hyd: &ActuatorParams, legs: &LegMasses, step_s: f64) -> Plant {
    let pf = platform();
    Plant::at_rest(
        &pf.geometry,
        pf.gravity_m_s2,
        &pf.payload,
        &[*hyd; 6],
        legs,
        step_s,
        pose,
    )
    .unwrap()
}

/// The shipped plant at rest at `pose`.
pub fn shipped_plant_at(pose: &Pose) -> Plant {
    shipped_plant_with_legs(pose, &plant_config().legs)
}

/// The shipped plant at rest at `pose`, with the moving leg parts `legs`.
pub fn shipped_plant_with_legs(pose: &Pose, legs: &LegMasses) -> Plant {
    shipped_plant_stepped(pose, legs, plant_config().step_s)
}

/// The shipped plant at rest at `pose`, with the moving leg parts `legs`,
/// integrating in steps of `step_s`.
pub fn shipped_plant_stepped(pose: &Pose, legs: &LegMasses, step_s: f64) -> Plant {
    let pf = platform();
    let pc = plant_config();
    Plant::at_rest(
        &pf.geometry,
        pf.gravity_m_s2,
        &pf.payload,
        &leg_hydraulics(&datasheet(), &pc),
        legs,
        step_s,
        pose,
    )
    .unwrap()
}

/// Lossless hydraulics: no leakage, no friction, no end-stop damping.
pub fn lossless() -> ActuatorParams {
    let mut p = datasheet();
    p.internal_leakage_m3_s_per_pa = 0.0;
    p.friction.viscous_n_s_per_m = 0.0;
    p.friction.coulomb_n = 0.0;
    p.end_stops.damping_n_s_per_m = 0.0;
    p
}

pub fn home() -> Pose {
    platform().geometry.home()
}

/// A tilted, shifted pose inside the workspace.
pub fn tilted() -> Pose {
    Pose::new(0.03, -0.02, 1.20, 0.05, -0.04, 0.08)
}
