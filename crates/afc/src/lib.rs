//! # afc: the adaptive fuzzy controller, its baselines and the one control loop
//!
//! The paper's algorithm (Section 6, Steps 1-9) as allocation-free controllers
//! behind one [`Controller`] trait:
//!
//! - [`AdaptiveFuzzy::afc`]: Slotine-Li in task space (11)-(15) with projection
//!   (`adaptive` crate), desired leg forces `F_d = (J L)^-T tau_d`, the actuator
//!   law per leg on a nominal copy of the decomposition (5)
//!   ([`NominalActuator`], docs/design.md 4.3), the 45-rule fuzzy tuner per leg with
//!   windowed inputs (8)-(10) (`fuzzy` crate) giving `u_f`, and
//!   `u = sat_10V(u_a + u_f)` (26) with adaptation paused on saturation;
//! - [`AdaptiveFuzzy::adaptive`]: the paper's baseline, the same without `u_f`;
//! - [`Pid`]: per-leg PID on leg length with velocity feed-forward;
//! - [`AdaptiveFuzzy::with_gain_reading`] (`afc-gain`): the paper's other reading of
//!   the tuner's output (Section 5), a gain `u = G u_a` near 1 from the same
//!   45 rules;
//! - [`Backstepping`]: Sirouspour and Salcudean's adaptive backstepping, the
//!   full-state reference (Slotine-Li, then a force loop on the measured
//!   chamber pressures with adapted hydraulic parameters); it needs the
//!   pressures ([`ControllerKind::needs_chamber_pressures`]).
//!
//! [`ValveIdRun`] measures each leg's valve flow gain on a rig (or
//! `hal-sim`, driven by [`valve_id::identify`]) from open-loop steps, one
//! period at a time; with `[actuator] valve_model =
//! "identified"` every controller's nominal model uses those gains
//! ([`ValveScales`]) instead of the datasheet's.
//!
//! [`StateEstimator`] makes `q_hat` (warm-started forward kinematics of the
//! calibrated legs, `stewart-kin`'s, its failures mapped to [`ControlError`]s
//! a supervisor can act on) and `q_dot_hat` (position-only tracker);
//! [`ReferenceGenerator`] samples a scenario's [`Trajectory`] and refuses one
//! that leaves the workspace. The loop takes its reference through the
//! [`Reference`] trait: a [`ReferenceGenerator`] (the paper's references,
//! unshaped) or a [`ShapedSource`] (any `motion::MotionSource`: trajectory
//! file, host stream, scenario; checked against the workspace and
//! jerk-limited). [`ControlLoop`] is the one control loop's
//! period, written only against `hal_traits` (`sense`: read, calibrate,
//! estimate; `act`: control, write the valves); [`control_loop::run`] loops
//! over it with an [`Observer`] hook for logging (the simulation), and the rig
//! binary (`afc-rig`) calls the same two methods under its supervisor.
//! With feature `std`: the loaders of `configs/controller.toml`
//! ([`ControllerSettings::load`]), `configs/calibration.toml`
//! ([`Calibration::load`]) and `configs/scenarios/*.toml` ([`Scenario::load`]).
//!
//! ```
//! use afc::{ControllerKind, NominalActuator};
//! use hydraulic_model::ActuatorParams;
//!
//! assert_eq!(ControllerKind::from_name("pid"), Some(ControllerKind::Pid));
//! // The nominal model's valve opening for 0.1 m/s of extension, unloaded leg:
//! // about A1 v / (Kq sqrt(Ps - P1)), a little over 0.7 V.
//! let leg = NominalActuator::new(ActuatorParams::reference(), 1.0);
//! let u = leg.velocity_feedforward_v(1.3, 0.1, 0.0);
//! assert!(u > 0.5 && u < 1.0, "{u}");
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod actuator;
mod backstepping;
mod biquad;
mod calibration;
#[cfg(feature = "std")]
mod config;
pub mod control_loop;
mod controllers;
mod estimator;
mod flow_gain;
mod reference;
#[cfg(feature = "std")]
mod scenario;
mod settings;
#[cfg(feature = "std")]
mod setup;
mod trajectory;
mod types;
pub mod valve_id;

pub use actuator::{ForceErrorFir, LegActuatorInput, LegActuatorOutput, NominalActuator};
pub use backstepping::{Backstepping, mid_stroke_stiffness_n_per_m};
pub use biquad::Biquad;
#[cfg(feature = "std")]
pub use calibration::valve_section_toml;
pub use calibration::{Calibration, HallCalibration};
#[cfg(feature = "std")]
pub use config::ConfigError;
pub use control_loop::{
    ControlLoop, LoopError, LoopSettings, LoopSummary, NoObserver, Observer, Reading, Record,
};
pub use controllers::{AdaptiveFuzzy, Controller, Pid, fuzzy_gain};
pub use estimator::{EstimatorError, StateEstimator, fk_control_error};
pub use flow_gain::{FlowGainEstimator, FlowGainSettings};
pub use reference::{Reference, ShapedSource};
#[cfg(feature = "std")]
pub use scenario::{Expected, Scenario, ScenarioKind};
pub use settings::*;
#[cfg(feature = "std")]
pub use setup::{AnyController, ScenarioRefused, Setup, SetupError};
pub use trajectory::{ReferenceGenerator, Trajectory, WorkspaceError};
pub use types::{ControlError, ControlOutput, ControllerKind, Estimate, ReferenceSample};
pub use valve_id::{
    IdStep, ValveIdError, ValveIdRun, ValveIdSettings, ValveIdentification, ValveScales,
};
