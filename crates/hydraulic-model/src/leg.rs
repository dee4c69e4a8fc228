//! One leg's hydraulic state and its time derivative.
//!
//! The functions here are pure and allocation-free, so a plant can integrate the
//! six legs jointly with the rigid body in one Runge-Kutta step: it evaluates
//! [`derivatives`] at every stage with that stage's stroke and stroke rate.

#[allow(unused_imports)] // needed for sqrt/exp in no_std builds
use num_traits::Float;

use crate::{ActuatorParams, Supply};

/// The four integrated states of one leg.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegState {
    /// Spool position as a fraction of full opening (positive: P -> A, B -> T,
    /// which extends the leg).
    pub spool_pos: f64,
    /// Spool velocity, 1/s (fraction of full opening per second).
    pub spool_vel: f64,
    /// Cap-side (chamber 1) gauge pressure, Pa.
    pub p1_pa: f64,
    /// Rod-side (chamber 2) gauge pressure, Pa.
    pub p2_pa: f64,
}

/// Time derivative of [`LegState`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegStateDerivative {
    /// d(spool_pos)/dt, 1/s.
    pub spool_pos: f64,
    /// d(spool_vel)/dt, 1/s^2.
    pub spool_vel: f64,
    /// dP1/dt, Pa/s.
    pub p1_pa: f64,
    /// dP2/dt, Pa/s.
    pub p2_pa: f64,
}

impl LegState {
    /// A leg with the spool at rest at `spool_pos` and the given pressures.
    pub const fn at_rest(spool_pos: f64, p1_pa: f64, p2_pa: f64) -> Self {
        LegState {
            spool_pos,
            spool_vel: 0.0,
            p1_pa,
            p2_pa,
        }
    }

    /// All four states finite.
    pub fn is_finite(&self) -> bool {
        self.spool_pos.is_finite()
            && self.spool_vel.is_finite()
            && self.p1_pa.is_finite()
            && self.p2_pa.is_finite()
    }

    /// `self + h * d`, the Runge-Kutta stage update.
    #[inline]
    pub fn add_scaled(&self, d: &LegStateDerivative, h: f64) -> Self {
        LegState {
            spool_pos: self.spool_pos + h * d.spool_pos,
            spool_vel: self.spool_vel + h * d.spool_vel,
            p1_pa: self.p1_pa + h * d.p1_pa,
            p2_pa: self.p2_pa + h * d.p2_pa,
        }
    }

    /// Apply the spool's mechanical stops after an integration step: the
    /// position is clamped to `+-spool_limit` and a velocity that pushes into
    /// the stop is zeroed. Returns whether the spool is at a stop.
    pub fn project_spool(&mut self, params: &ActuatorParams) -> bool {
        let lim = params.valve.spool_limit;
        if self.spool_pos > lim {
            self.spool_pos = lim;
            if self.spool_vel > 0.0 {
                self.spool_vel = 0.0;
            }
            true
        } else if self.spool_pos < -lim {
            self.spool_pos = -lim;
            if self.spool_vel < 0.0 {
                self.spool_vel = 0.0;
            }
            true
        } else {
            false
        }
    }
}

impl LegStateDerivative {
    /// `a + b` component-wise (for combining Runge-Kutta stages).
    #[inline]
    pub fn add(&self, o: &LegStateDerivative) -> Self {
        LegStateDerivative {
            spool_pos: self.spool_pos + o.spool_pos,
            spool_vel: self.spool_vel + o.spool_vel,
            p1_pa: self.p1_pa + o.p1_pa,
            p2_pa: self.p2_pa + o.p2_pa,
        }
    }

    /// `k * self`.
    #[inline]
    pub fn scale(&self, k: f64) -> Self {
        LegStateDerivative {
            spool_pos: k * self.spool_pos,
            spool_vel: k * self.spool_vel,
            p1_pa: k * self.p1_pa,
            p2_pa: k * self.p2_pa,
        }
    }
}

/// The forces and flows of one leg at one instant (for the rigid body and for
/// logging).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegOutputs {
    /// Net axial force the actuator applies between barrel and rod, N,
    /// positive extending: `F = A1 P1 - A2 P2 - friction + end stop`.
    pub force_n: f64,
    /// Pressure force `A1 P1 - A2 P2`, N (the paper's tau in (5)).
    pub hydraulic_force_n: f64,
    /// Friction force, N, opposing the stroke rate (positive when extending).
    pub friction_n: f64,
    /// End-stop cushion force, N, positive pushing the leg out (retracted
    /// stop), negative pushing it in (extended stop).
    pub end_stop_n: f64,
    /// Valve flow into chamber 1, m^3/s.
    pub q1_m3_s: f64,
    /// Valve flow out of chamber 2, m^3/s.
    pub q2_m3_s: f64,
    /// Internal leakage from chamber 1 to chamber 2, m^3/s.
    pub leakage_m3_s: f64,
}

/// Signed square-root orifice law with a laminar band, in units of sqrt(Pa):
/// `sign(dp) sqrt(|dp|)` for `|dp| >= dp_t`, and inside the band the odd cubic
/// `dp (5 - (dp/dp_t)^2) / (4 sqrt(dp_t))`, which matches the square root's
/// value and slope at `|dp| = dp_t` (C1) and has the finite slope
/// `5 / (4 sqrt(dp_t))` at `dp = 0`. A negative `dp` gives a negative (reversed)
/// flow.
#[inline]
pub fn orifice_sqrt(dp_pa: f64, laminar_band_pa: f64) -> f64 {
    let a = dp_pa.abs();
    if a >= laminar_band_pa {
        a.sqrt().copysign(dp_pa)
    } else {
        let u = dp_pa / laminar_band_pa;
        dp_pa * (5.0 - u * u) / (4.0 * laminar_band_pa.sqrt())
    }
}

/// d/d(dp) of [`orifice_sqrt`], 1/sqrt(Pa).
#[inline]
pub fn orifice_sqrt_slope(dp_pa: f64, laminar_band_pa: f64) -> f64 {
    let a = dp_pa.abs();
    if a >= laminar_band_pa {
        0.5 / a.sqrt()
    } else {
        let u = dp_pa / laminar_band_pa;
        (5.0 - 3.0 * u * u) / (4.0 * laminar_band_pa.sqrt())
    }
}

/// The critically centred 4/3 valve: flows `(Q1 into chamber 1, Q2 out of
/// chamber 2)`, m^3/s, for spool opening `x` (already within the spool limit).
///
/// `x > 0` connects P -> A (chamber 1) and B -> T; `x < 0` connects A -> T and
/// P -> B. Each land is `Q = Kq x sqrt(dp)` through [`orifice_sqrt`], so a
/// pressure drop that reverses (a load that pushes a chamber above supply)
/// reverses the flow with the correct sign. Both flows are zero at `x = 0`
/// (critically centred: no overlap, no underlap).
#[inline]
pub fn valve_flows_m3_s(
    params: &ActuatorParams,
    spool: f64,
    p1_pa: f64,
    p2_pa: f64,
    supply: &Supply,
) -> (f64, f64) {
    let k = params.valve.flow_gain_m3_s_per_sqrt_pa;
    let band = params.valve.laminar_band_pa;
    if spool >= 0.0 {
        (
            k * spool * orifice_sqrt(supply.supply_pa - p1_pa, band),
            k * spool * orifice_sqrt(p2_pa - supply.return_pa, band),
        )
    } else {
        (
            k * spool * orifice_sqrt(p1_pa - supply.return_pa, band),
            k * spool * orifice_sqrt(supply.supply_pa - p2_pa, band),
        )
    }
}

/// Effective bulk modulus at gauge pressure `p`, Pa: `beta` above the
/// cavitation knee, falling linearly to `1e-3 beta` at the vapour pressure
/// (released air), and held at that floor below it.
#[inline]
pub fn effective_bulk_modulus_pa(params: &ActuatorParams, p_pa: f64) -> f64 {
    let o = &params.oil;
    if p_pa >= o.cavitation_knee_pa {
        o.bulk_modulus_pa
    } else {
        let frac = (p_pa - o.vapour_pressure_pa) / (o.cavitation_knee_pa - o.vapour_pressure_pa);
        let frac = if frac > 1.0e-3 { frac } else { 1.0e-3 };
        o.bulk_modulus_pa * frac
    }
}

/// Friction force, N, for stroke rate `v`: `b v + Fc v / sqrt(v^2 + v_s^2)`.
/// It always has the sign of `v`, so its power `F v` is never negative
/// (friction only dissipates).
#[inline]
pub fn friction_n(params: &ActuatorParams, stroke_rate_mps: f64) -> f64 {
    let f = &params.friction;
    let v = stroke_rate_mps;
    f.viscous_n_s_per_m * v
        + f.coulomb_n * v / (v * v + f.coulomb_smoothing_m_s * f.coulomb_smoothing_m_s).sqrt()
}

/// End-stop cushion force, N: positive (outwards) when the stroke is below 0,
/// negative (inwards) above `S`, zero in between. Spring `k d` plus damping
/// `c min(d / ramp, 1) d_dot`, never pulling (clipped at zero).
#[inline]
pub fn end_stop_n(params: &ActuatorParams, stroke_m: f64, stroke_rate_mps: f64) -> f64 {
    let ramp_m = params.end_stops.damping_ramp_m;
    end_stop_with(params, stroke_m, stroke_rate_mps, |depth| depth / ramp_m)
}

/// [`end_stop_n`] with the damping ramp's fraction `depth / ramp` given by
/// `ramp_of(depth)` (the fast model multiplies by the inverse it keeps).
#[inline(always)]
pub(crate) fn end_stop_with(
    params: &ActuatorParams,
    stroke_m: f64,
    stroke_rate_mps: f64,
    ramp_of: impl Fn(f64) -> f64,
) -> f64 {
    let e = &params.end_stops;
    let s_max = params.cylinder.stroke_m;
    let cushion = |depth: f64, depth_rate: f64| -> f64 {
        let ramp = ramp_of(depth);
        let ramp = if ramp < 1.0 { ramp } else { 1.0 };
        let f = e.stiffness_n_per_m * depth + e.damping_n_s_per_m * ramp * depth_rate;
        if f > 0.0 { f } else { 0.0 }
    };
    if stroke_m < 0.0 {
        cushion(-stroke_m, -stroke_rate_mps)
    } else if stroke_m > s_max {
        -cushion(stroke_m - s_max, stroke_rate_mps)
    } else {
        0.0
    }
}

/// Elastic energy stored in the end-stop cushions, J (`k d^2 / 2`).
pub fn end_stop_energy_j(params: &ActuatorParams, stroke_m: f64) -> f64 {
    let k = params.end_stops.stiffness_n_per_m;
    let s_max = params.cylinder.stroke_m;
    let d = if stroke_m < 0.0 {
        -stroke_m
    } else if stroke_m > s_max {
        stroke_m - s_max
    } else {
        0.0
    };
    0.5 * k * d * d
}

/// Compression energy stored in the two chambers, J, referenced to zero gauge
/// pressure: `V (beta (exp(P/beta) - 1) - P)` per chamber (about `V P^2 /
/// (2 beta)`). It is the exact potential of the chamber law
/// `P_dot = -beta V_dot / V` of a closed chamber with constant `beta`, so with
/// the valve closed, no leakage and pressures above the cavitation knee its
/// rate is minus the power `(A1 P1 - A2 P2) s_dot` delivered to the load.
pub fn oil_energy_j(params: &ActuatorParams, state: &LegState, stroke_m: f64) -> f64 {
    let beta = params.oil.bulk_modulus_pa;
    let e = |v: f64, p: f64| v * (beta * (p / beta).exp_m1() - p);
    e(params.cap_volume_m3(stroke_m), state.p1_pa) + e(params.rod_volume_m3(stroke_m), state.p2_pa)
}

/// Time derivative of one leg's state and the leg's forces.
///
/// - spool (second order, with saturation):
///   `x_ddot = wn^2 (u / u_fs - x) - 2 zeta wn x_dot`, the flows using `x`
///   clamped to the spool limit (call [`LegState::project_spool`] after each
///   step so the state itself respects the stop). A non-finite `command_v` is
///   treated as 0 V (valve null), the defined safe reaction.
/// - chambers: `P1_dot = beta(P1) / V1 (Q1 - A1 s_dot - Ci (P1 - P2))`,
///   `P2_dot = beta(P2) / V2 (-Q2 + A2 s_dot + Ci (P1 - P2))`, with
///   `V1 = V01 + A1 s`, `V2 = V02 + A2 (S - s)` (docs/design.md section 2).
/// - force: `F = A1 P1 - A2 P2 - friction(s_dot) + end_stop(s, s_dot)`.
///
/// `stroke_m` is `s = |l| - l_min`, `stroke_rate_mps` its rate; `supply` the
/// pressures at the valve's P and T ports for this leg.
#[inline]
pub fn derivatives(
    params: &ActuatorParams,
    state: &LegState,
    stroke_m: f64,
    stroke_rate_mps: f64,
    command_v: f64,
    supply: &Supply,
) -> (LegStateDerivative, LegOutputs) {
    let v = &params.valve;
    let c = &params.cylinder;

    // Spool.
    let x_ref = null_if_not_finite(command_v) / v.command_full_scale_v;
    let wn = v.spool_natural_frequency_rad_s;
    let spool_acc =
        wn * wn * (x_ref - state.spool_pos) - 2.0 * v.spool_damping_ratio * wn * state.spool_vel;
    let x = state.spool_pos.clamp(-v.spool_limit, v.spool_limit);

    // Flows.
    let (q1, q2) = valve_flows_m3_s(params, x, state.p1_pa, state.p2_pa, supply);
    let leak = params.internal_leakage_m3_s_per_pa * (state.p1_pa - state.p2_pa);

    // Chambers.
    let v1 = params.cap_volume_m3(stroke_m);
    let v2 = params.rod_volume_m3(stroke_m);
    let b1 = effective_bulk_modulus_pa(params, state.p1_pa);
    let b2 = effective_bulk_modulus_pa(params, state.p2_pa);
    let p1_dot = b1 / v1 * (q1 - c.cap_area_m2 * stroke_rate_mps - leak);
    let p2_dot = b2 / v2 * (-q2 + c.annulus_area_m2 * stroke_rate_mps + leak);

    // Forces.
    let hyd = c.cap_area_m2 * state.p1_pa - c.annulus_area_m2 * state.p2_pa;
    let fric = friction_n(params, stroke_rate_mps);
    let stop = end_stop_n(params, stroke_m, stroke_rate_mps);

    assemble(
        state,
        spool_acc,
        [p1_dot, p2_dot],
        [hyd, fric, stop],
        [q1, q2, leak],
    )
}

/// A valve command as the model takes it: a non-finite one is 0 V (valve
/// null), the defined safe reaction.
#[inline(always)]
pub(crate) fn null_if_not_finite(command_v: f64) -> f64 {
    if command_v.is_finite() {
        command_v
    } else {
        0.0
    }
}

/// The result of [`derivatives`] from its parts: the spool's acceleration,
/// the chambers' pressure rates (Pa/s), the forces (pressure, friction, end
/// stop; N) and the flows (`Q1`, `Q2`, leakage; m^3/s).
#[inline(always)]
pub(crate) fn assemble(
    state: &LegState,
    spool_acc: f64,
    [p1_dot, p2_dot]: [f64; 2],
    [hyd, fric, stop]: [f64; 3],
    [q1, q2, leak]: [f64; 3],
) -> (LegStateDerivative, LegOutputs) {
    (
        LegStateDerivative {
            spool_pos: state.spool_vel,
            spool_vel: spool_acc,
            p1_pa: p1_dot,
            p2_pa: p2_dot,
        },
        LegOutputs {
            force_n: hyd - fric + stop,
            hydraulic_force_n: hyd,
            friction_n: fric,
            end_stop_n: stop,
            q1_m3_s: q1,
            q2_m3_s: q2,
            leakage_m3_s: leak,
        },
    )
}

/// Chamber pressures of a leg at rest carrying the axial force `force_n`
/// (positive: the leg pushes), with the spool at the small opening that
/// feeds the internal leakage. At rest with a critically centred valve the
/// two lands pass the same leakage flow, so their drops are equal:
/// `Ps - P1 = P2 - Pr` when the leakage runs from 1 to 2 (spool slightly
/// positive) and `P1 - Pr = Ps - P2` when it runs the other way: either way
/// `P1 + P2 = Ps + Pr`, and with `A1 P1 - A2 P2 = F` that fixes both.
/// Returns `(P1, P2)`, Pa.
///
/// For zero leakage the pressures at rest are not unique; this function then
/// still returns the equal-drop solution, the one a leaking valve settles to.
pub fn rest_pressures_pa(params: &ActuatorParams, force_n: f64, supply: &Supply) -> (f64, f64) {
    let a1 = params.cylinder.cap_area_m2;
    let a2 = params.cylinder.annulus_area_m2;
    let sum = supply.supply_pa + supply.return_pa;
    let p1 = (force_n + a2 * sum) / (a1 + a2);
    (p1, sum - p1)
}

/// The spool opening that holds a leg at rest at pressures `(P1, P2)`: the
/// valve flows equal the internal leakage `Ci (P1 - P2)`. Returns the opening
/// as a fraction of full opening (0 when there is no leakage), or `None` if no
/// opening within the spool limit can feed it (e.g. supply lost).
pub fn rest_spool(params: &ActuatorParams, p1_pa: f64, p2_pa: f64, supply: &Supply) -> Option<f64> {
    let leak = params.internal_leakage_m3_s_per_pa * (p1_pa - p2_pa);
    if leak == 0.0 {
        return Some(0.0);
    }
    // Q1(x) = leak: Q1 is monotone in x for x of the sign that feeds chamber 1.
    let (q_pos, _) = valve_flows_m3_s(params, 1.0, p1_pa, p2_pa, supply);
    let (q_neg, _) = valve_flows_m3_s(params, -1.0, p1_pa, p2_pa, supply);
    let x = if leak > 0.0 && q_pos > 0.0 {
        leak / q_pos
    } else if leak < 0.0 && q_neg < 0.0 {
        -leak / q_neg
    } else {
        return None;
    };
    if x.abs() <= params.valve.spool_limit && x.is_finite() {
        Some(x)
    } else {
        None
    }
}
