//! The paper's actuator decomposition (5), `tau_dot = gamma1 f0 + gamma2 g0`,
//! for a controller's nominal model.
//!
//! With `tau = A1 P1 - A2 P2` (the pressure force) and the chamber law of
//! [`crate::derivatives`] at constant `beta` (above the cavitation knee):
//!
//! ```text
//! tau_dot = beta * [ -(A1^2/V1 + A2^2/V2) s_dot ]                    gamma1 f0
//!         + beta * [ -Ci (P1 - P2) (A1/V1 + A2/V2) ]                 gamma1 leakage
//!         + beta Kq * [ x (A1/V1 phi1(P) + A2/V2 phi2(P)) ]          gamma2 g0
//! ```
//!
//! so `gamma1 = beta`, `gamma2 = beta Kq`, and `g0` is the valve flow term per
//! unit flow gain, a function of spool opening `x`, pressures and position.
//! `phi1`, `phi2` are the land pressure drops through [`crate::orifice_sqrt`]
//! with the port switching of [`crate::valve_flows_m3_s`]; `g0` is linear in
//! `x` on each side of `x = 0`, which makes it invertible for a command
//! ([`command_for_force_rate`]). The leakage term is kept apart from `f0` (the
//! paper's `f0` is the motion term); it is tiny for the reference leg.
//!
//! A controller holds its own (deliberately wrong) [`ActuatorParams`] and calls
//! these with its estimates; nothing here reads the plant.

use crate::{ActuatorParams, Supply, orifice_sqrt};

/// The paper's `gamma1` of (5): the bulk modulus `beta`, Pa.
#[inline]
pub fn gamma1(params: &ActuatorParams) -> f64 {
    params.oil.bulk_modulus_pa
}

/// The paper's `gamma2` of (5): `beta Kq`, Pa m^3/s/sqrt(Pa).
#[inline]
pub fn gamma2(params: &ActuatorParams) -> f64 {
    params.oil.bulk_modulus_pa * params.valve.flow_gain_m3_s_per_sqrt_pa
}

/// The motion term `f0 = -(A1^2/V1 + A2^2/V2) s_dot` of (5), m^2/s: the force
/// rate per unit bulk modulus that the leg's own motion causes by compressing
/// (or relieving) the two oil columns.
#[inline]
pub fn motion_term_f0(params: &ActuatorParams, stroke_m: f64, stroke_rate_mps: f64) -> f64 {
    let c = &params.cylinder;
    -(c.cap_area_m2 * c.cap_area_m2 / params.cap_volume_m3(stroke_m)
        + c.annulus_area_m2 * c.annulus_area_m2 / params.rod_volume_m3(stroke_m))
        * stroke_rate_mps
}

/// The leakage term `-Ci (P1 - P2) (A1/V1 + A2/V2)`, m^2/s, multiplied by
/// `gamma1` in the force rate.
#[inline]
pub fn leakage_term(params: &ActuatorParams, stroke_m: f64, p1_pa: f64, p2_pa: f64) -> f64 {
    let c = &params.cylinder;
    -params.internal_leakage_m3_s_per_pa
        * (p1_pa - p2_pa)
        * (c.cap_area_m2 / params.cap_volume_m3(stroke_m)
            + c.annulus_area_m2 / params.rod_volume_m3(stroke_m))
}

/// `d g0 / d x` on one side of the null, sqrt(Pa)/m: for `extend = true`
/// (x > 0, P -> A, B -> T) `A1/V1 phi(Ps - P1) + A2/V2 phi(P2 - Pr)`; for
/// `extend = false` (x < 0, A -> T, P -> B) `A1/V1 phi(P1 - Pr) + A2/V2
/// phi(Ps - P2)`. Positive in normal operation; zero or negative only when a
/// chamber is beyond supply (the valve then cannot raise the force on that
/// side).
#[inline]
pub fn valve_term_gain(
    params: &ActuatorParams,
    stroke_m: f64,
    p1_pa: f64,
    p2_pa: f64,
    supply: &Supply,
    extend: bool,
) -> f64 {
    let c = &params.cylinder;
    let band = params.valve.laminar_band_pa;
    let w1 = c.cap_area_m2 / params.cap_volume_m3(stroke_m);
    let w2 = c.annulus_area_m2 / params.rod_volume_m3(stroke_m);
    if extend {
        w1 * orifice_sqrt(supply.supply_pa - p1_pa, band)
            + w2 * orifice_sqrt(p2_pa - supply.return_pa, band)
    } else {
        w1 * orifice_sqrt(p1_pa - supply.return_pa, band)
            + w2 * orifice_sqrt(supply.supply_pa - p2_pa, band)
    }
}

/// The valve term `g0` of (5), sqrt(Pa)/m, for spool opening `spool` (fraction
/// of full opening; the nominal model's spool is `command_v / full_scale`).
#[inline]
pub fn valve_term_g0(
    params: &ActuatorParams,
    stroke_m: f64,
    spool: f64,
    p1_pa: f64,
    p2_pa: f64,
    supply: &Supply,
) -> f64 {
    let x = spool.clamp(-params.valve.spool_limit, params.valve.spool_limit);
    x * valve_term_gain(params, stroke_m, p1_pa, p2_pa, supply, x >= 0.0)
}

/// All terms of (5) at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decomposition {
    /// `gamma1 = beta`, Pa.
    pub gamma1: f64,
    /// `gamma2 = beta Kq`.
    pub gamma2: f64,
    /// Motion term `f0`, m^2/s.
    pub f0: f64,
    /// Leakage term, m^2/s (multiplied by `gamma1`).
    pub leakage: f64,
    /// Valve term `g0`, sqrt(Pa)/m.
    pub g0: f64,
}

impl Decomposition {
    /// Evaluate (5) at the given state.
    pub fn new(
        params: &ActuatorParams,
        stroke_m: f64,
        stroke_rate_mps: f64,
        spool: f64,
        p1_pa: f64,
        p2_pa: f64,
        supply: &Supply,
    ) -> Self {
        Decomposition {
            gamma1: gamma1(params),
            gamma2: gamma2(params),
            f0: motion_term_f0(params, stroke_m, stroke_rate_mps),
            leakage: leakage_term(params, stroke_m, p1_pa, p2_pa),
            g0: valve_term_g0(params, stroke_m, spool, p1_pa, p2_pa, supply),
        }
    }

    /// `tau_dot = gamma1 (f0 + leakage) + gamma2 g0`, N/s.
    pub fn force_rate_n_per_s(&self) -> f64 {
        self.gamma1 * (self.f0 + self.leakage) + self.gamma2 * self.g0
    }
}

/// Which steady-state relation to use when chamber pressures are not measured
/// and must be estimated from the leg force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PressureEstimate {
    /// Leg at rest (equal land drops): `P1 + P2 = Ps + Pr`.
    AtRest,
    /// Steady extension (x > 0), incompressible flow continuity
    /// `Q1 / A1 = Q2 / A2`: `Ps - P1 = (A1/A2)^2 (P2 - Pr)`.
    Extending,
    /// Steady retraction (x < 0): `P1 - Pr = (A1/A2)^2 (Ps - P2)`.
    Retracting,
}

/// Chamber pressures `(P1, P2)`, Pa, that carry the pressure force `force_n =
/// A1 P1 - A2 P2` under the chosen steady-state relation. This is the usual
/// load-pressure approximation for a controller without pressure
/// transducers; it ignores oil compressibility during transients.
pub fn pressures_from_force(
    params: &ActuatorParams,
    force_n: f64,
    supply: &Supply,
    mode: PressureEstimate,
) -> (f64, f64) {
    let a1 = params.cylinder.cap_area_m2;
    let a2 = params.cylinder.annulus_area_m2;
    let (ps, pr) = (supply.supply_pa, supply.return_pa);
    match mode {
        PressureEstimate::AtRest => crate::rest_pressures_pa(params, force_n, supply),
        PressureEstimate::Extending => {
            let r = (a1 / a2) * (a1 / a2);
            let p2 = (a1 * ps + a1 * r * pr - force_n) / (a1 * r + a2);
            (ps - r * (p2 - pr), p2)
        }
        PressureEstimate::Retracting => {
            let r = (a1 / a2) * (a1 / a2);
            let p2 = (a1 * pr + a1 * r * ps - force_n) / (a1 * r + a2);
            (pr + r * (ps - p2), p2)
        }
    }
}

/// Result of inverting (5) for a valve command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveInversion {
    /// Spool opening, fraction of full opening, within the spool limit.
    pub spool: f64,
    /// The same as a valve command, V.
    pub command_v: f64,
    /// The requested force rate needed more than the spool limit (the
    /// command is clamped) or could not be produced at all on the needed side.
    pub saturated: bool,
}

/// Invert (5) for the spool opening: the `x` with
/// `gamma1 (f0 + leakage) + gamma2 g0(x) = force_rate_n_per_s`, given the
/// stroke, stroke rate and chamber pressures (measured or estimated with
/// [`pressures_from_force`]).
///
/// The side of the null is the sign of the needed `g0`; on that side `g0` is
/// linear in `x`. If the valve gain on that side is not positive (a chamber
/// beyond supply), the spool is left at null and `saturated` is set. Any
/// non-finite input gives the null command with `saturated` set: never NaN.
#[allow(clippy::too_many_arguments)]
pub fn command_for_force_rate(
    params: &ActuatorParams,
    stroke_m: f64,
    stroke_rate_mps: f64,
    p1_pa: f64,
    p2_pa: f64,
    supply: &Supply,
    force_rate_n_per_s: f64,
) -> ValveInversion {
    let null = ValveInversion {
        spool: 0.0,
        command_v: 0.0,
        saturated: true,
    };
    let g1 = gamma1(params);
    let g2 = gamma2(params);
    let free = g1
        * (motion_term_f0(params, stroke_m, stroke_rate_mps)
            + leakage_term(params, stroke_m, p1_pa, p2_pa));
    let g0_needed = (force_rate_n_per_s - free) / g2;
    if !g0_needed.is_finite() {
        return null;
    }
    let extend = g0_needed >= 0.0;
    let gain = valve_term_gain(params, stroke_m, p1_pa, p2_pa, supply, extend);
    if !(gain.is_finite() && gain > 0.0) {
        return if g0_needed == 0.0 {
            ValveInversion {
                saturated: false,
                ..null
            }
        } else {
            null
        };
    }
    let raw = g0_needed / gain;
    let lim = params.valve.spool_limit;
    let spool = raw.clamp(-lim, lim);
    ValveInversion {
        spool,
        command_v: spool * params.valve.command_full_scale_v,
        saturated: raw.abs() > lim,
    }
}
