//! # hal-sim: the simulated hydraulic Stewart platform behind `hal-traits`
//!
//! The plant the controllers are judged on:
//!
//! - [`Plant`]: the platform rigid body (Newton-Euler about the platform
//!   origin, quaternion attitude) plus six [`hydraulic_model`] legs plus the
//!   moving leg parts the controller does not model (rod + piston sliding with
//!   the platform joint, barrel swinging about the base joint), integrated
//!   jointly by classical RK4 at a fixed step (`plant.toml` `integrator.step_s`)
//!   with a stiffness guard that sub-steps at the plant's stiffest point
//!   ([`Plant::stiffest_rate_1_s`]; evidence in `docs/plant.md`), the valve
//!   command held between control samples. Built at rest in
//!   static equilibrium at any reachable pose ([`Plant::at_rest`]). Its state
//!   (pose, rates, pressures, spools, leg forces, energy) is readable.
//! - [`SimRig`]: the plant behind [`hal_traits::LegSensors`],
//!   [`hal_traits::ValveOutputs`] and [`hal_traits::TimeBase`], with LVDT and
//!   Hall sensor models (true per-leg calibration, filters, noise, ADC) and
//!   the pressure transducers, read in one call into a
//!   [`hal_traits::SensorFrame`], a
//!   valve enable, seeded deterministic noise, and fault injection
//!   ([`SensorFault`], [`SimRig::set_dac_failing`], [`SimRig::set_supply_lost`]);
//!   it keeps the plant's truth per tick for the logs
//!   ([`SimRig::record_truth`]) and what the plant did every plant period
//!   ([`SimRig::plant_watch`]); asked to, it keeps the wall clock
//!   ([`SimRig::pace_real_time`]) or is paced by an external clock, the
//!   plant stepped through every period that passed ([`SimRig::pace_by`]).
//! - [`PlantConfig`]: the contents of `configs/plant.toml`.
//! - [`mock_rig`]: a recording rig double for tests (no plant: sensors
//!   return what they are told, outputs are logged).
//!
//! ```
//! use hal_sim::SimRig;
//! use hal_traits::{LegSensors, SensorFrame, TimeBase, ValveCommand, ValveOutputs};
//!
//! let configs = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
//! let mut rig = SimRig::from_config_dir(configs, None).unwrap();
//! rig.start_holding(); // DAC at the static-equilibrium command, valves on
//! let z0 = rig.plant().pose().position_m.z;
//!
//! // Open all six valves a little for 0.1 s: the platform rises.
//! let mut cmd = *rig.plant().holding_command_v();
//! for c in cmd.iter_mut() {
//!     *c += 1.0;
//! }
//! rig.write_valves(&ValveCommand::new(cmd).unwrap()).unwrap();
//! for _ in 0..10 {
//!     rig.wait_next_period().unwrap();
//! }
//! assert!(rig.plant().pose().position_m.z > z0 + 0.01);
//!
//! // The controller sees volts; with the nominal calibration that is a length.
//! let mut frame = SensorFrame::default();
//! rig.read(&mut frame).unwrap();
//! let length_m = 0.03 * frame.lvdt_v[0] + 1.30;
//! assert!((length_m - rig.plant().legs().lengths_m[0]).abs() < 0.01);
//! ```
// Six parallel per-leg arrays (geometry, hydraulics, state, outputs) are
// indexed by the leg number throughout; the index loops say that best.
#![allow(clippy::needless_range_loop)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod config;
mod exp_rk4;
pub mod mock_rig;
mod plant;
mod rig;

pub use config::{
    Adc, ConfigError, HallForceSource, HallTruth, HydraulicsPerLeg, IntegratorScheme, LegMasses,
    LvdtTruth, PlantConfig, substeps,
};
pub use plant::{
    CAVITATION_LAMBDA_H, DEFAULT_STIFFNESS_LIMIT, Energy, LegReadout, MAX_SUBSTEPS, Plant,
    PlantError, PlantSnapshot, PlantState, StateDerivative, leg_hydraulics, state_from_pose,
};
pub use rig::{
    LegLengthTap, MotionTruth, Pacer, PacingReport, PlantWatch, SensorFault, SimError, SimRig,
    TruthSample,
};

/// Number of legs.
pub const LEGS: usize = 6;
