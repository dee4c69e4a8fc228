//! # hydraulic-model: one servo-valve cylinder leg
//!
//! The hydraulics of one leg of the Stewart platform, as pure, allocation-free
//! functions of its state, so that a plant can integrate six legs jointly with
//! the rigid body in one Runge-Kutta step, and a controller (no_std) can hold a
//! nominal copy of the paper's decomposition (5):
//!
//! - [`LegState`] `{ spool_pos, spool_vel, p1_pa, p2_pa }` and [`derivatives`]:
//!   second-order spool with saturation; critically centred 4/3 valve with the
//!   four orifice flows `Q = Kq x sqrt(dp)` ([`valve_flows_m3_s`]), a laminar
//!   band so the slope is finite at `dp = 0` ([`orifice_sqrt`]) and correct port
//!   switching for both spool directions and for reversed drops; chamber
//!   pressures with bulk modulus and stroke-dependent volumes; internal leakage;
//!   viscous and smoothed Coulomb friction; end-stop cushions; single-rod areas.
//! - [`ActuatorParams`] in SI, with [`ActuatorParams::reference`] (docs/design.md section
//!   2) and, with feature `std`, [`load_params`] for `configs/hydraulics.toml`
//!   (engineer units, validated with file, key, line and reason).
//! - The decomposition (5) `tau_dot = gamma1 f0 + gamma2 g0` ([`gamma1`],
//!   [`gamma2`], [`motion_term_f0`], [`valve_term_g0`], [`Decomposition`]) and its
//!   inversion for a valve command ([`command_for_force_rate`]).
//! - [`LegModel`]: the same derivative with its constants precomputed, for
//!   plants that call it millions of times.
//! - Energies for conservation checks ([`oil_energy_j`], [`end_stop_energy_j`]).
//!
//! Conventions: stroke `s = |l| - l_min` in m (0 fully retracted); chamber 1 is
//! the cap side, chamber 2 the rod side; pressures are gauge, Pa; a positive
//! spool opening and a positive force extend the leg.
//!
//! ```
//! use hydraulic_model::{
//!     ActuatorParams, Decomposition, LegState, command_for_force_rate, derivatives,
//!     rest_pressures_pa,
//! };
//!
//! let p = ActuatorParams::reference();
//! // Kq from 60 L/min at 35 bar per land.
//! assert!((p.valve.flow_gain_m3_s_per_sqrt_pa - 5.345e-7).abs() < 1e-10);
//!
//! // A leg at mid-stroke carrying 1 kN, at rest.
//! let (p1, p2) = rest_pressures_pa(&p, 1000.0, &p.supply);
//! let leg = LegState::at_rest(0.0, p1, p2);
//! let (d, out) = derivatives(&p, &leg, 0.3, 0.0, 0.0, &p.supply);
//! assert!((out.force_n - 1000.0).abs() < 1e-6);
//!
//! // Open the valve at +2 V while the leg moves at 0.1 m/s: (5) predicts dF/dt.
//! let leg = LegState::at_rest(0.2, p1, p2);
//! let (d, _) = derivatives(&p, &leg, 0.3, 0.1, 2.0, &p.supply);
//! let c = p.cylinder;
//! let force_rate = c.cap_area_m2 * d.p1_pa - c.annulus_area_m2 * d.p2_pa;
//! let dec = Decomposition::new(&p, 0.3, 0.1, 0.2, p1, p2, &p.supply);
//! assert!((dec.force_rate_n_per_s() - force_rate).abs() < 1e-6 * force_rate.abs());
//!
//! // And a controller inverts it for the command that gives that force rate.
//! let inv = command_for_force_rate(&p, 0.3, 0.1, p1, p2, &p.supply, force_rate);
//! assert!((inv.command_v - 2.0).abs() < 1e-9);
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(feature = "std")]
mod config;
mod decomposition;
mod leg;
mod model;
mod params;

#[cfg(feature = "std")]
pub use config::{ConfigError, load_params, params_from_toml_str};
pub use decomposition::{
    Decomposition, PressureEstimate, ValveInversion, command_for_force_rate, gamma1, gamma2,
    leakage_term, motion_term_f0, pressures_from_force, valve_term_g0, valve_term_gain,
};
pub use leg::{
    LegOutputs, LegState, LegStateDerivative, derivatives, effective_bulk_modulus_pa,
    end_stop_energy_j, end_stop_n, friction_n, oil_energy_j, orifice_sqrt, orifice_sqrt_slope,
    rest_pressures_pa, rest_spool, valve_flows_m3_s,
};
pub use model::LegModel;
pub use params::{ActuatorParams, Cylinder, EndStops, Friction, Oil, Supply, Valve};

/// A parameter that is not finite or not physically meaningful.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("parameter `{key}` {reason}")]
pub struct ParamError {
    /// The field, as `group.field` of [`ActuatorParams`].
    pub key: &'static str,
    /// Why it is refused.
    pub reason: &'static str,
}

impl ParamError {
    pub(crate) const fn new(key: &'static str, reason: &'static str) -> Self {
        ParamError { key, reason }
    }
}
