//! [`LegModel`]: a leg's parameters with the constants that the derivative
//! needs precomputed, for plants that evaluate it millions of times.

use crate::leg::{
    LegOutputs, LegState, LegStateDerivative, assemble, end_stop_with, null_if_not_finite,
};
use crate::{ActuatorParams, Supply};

#[allow(unused_imports)] // needed for sqrt in no_std builds
use num_traits::Float;

/// One leg ready for fast evaluation: the same model as [`crate::derivatives`]
/// (same equations, results equal to rounding), with reciprocals and products
/// of the parameters computed once, so the hot path has four square roots and
/// three divisions per call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegModel {
    params: ActuatorParams,
    inv_full_scale: f64,
    wn2: f64,
    two_zeta_wn: f64,
    band: f64,
    inv_band: f64,
    band_coeff: f64,
    inv_knee_span: f64,
    vs2: f64,
    inv_ramp: f64,
}

impl LegModel {
    /// Precompute for `params` (which should be valid, see
    /// [`ActuatorParams::validate`]).
    pub fn new(params: ActuatorParams) -> Self {
        let v = &params.valve;
        let wn = v.spool_natural_frequency_rad_s;
        let band = v.laminar_band_pa;
        let o = &params.oil;
        let vs = params.friction.coulomb_smoothing_m_s;
        LegModel {
            inv_full_scale: 1.0 / v.command_full_scale_v,
            wn2: wn * wn,
            two_zeta_wn: 2.0 * v.spool_damping_ratio * wn,
            band,
            inv_band: 1.0 / band,
            band_coeff: 1.0 / (4.0 * band.sqrt()),
            inv_knee_span: 1.0 / (o.cavitation_knee_pa - o.vapour_pressure_pa),
            vs2: vs * vs,
            inv_ramp: 1.0 / params.end_stops.damping_ramp_m,
            params,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &ActuatorParams {
        &self.params
    }

    #[inline(always)]
    fn orifice(&self, dp: f64) -> f64 {
        let a = dp.abs();
        if a >= self.band {
            a.sqrt().copysign(dp)
        } else {
            let u = dp * self.inv_band;
            dp * (5.0 - u * u) * self.band_coeff
        }
    }

    #[inline(always)]
    fn bulk_modulus(&self, p: f64) -> f64 {
        let o = &self.params.oil;
        if p >= o.cavitation_knee_pa {
            o.bulk_modulus_pa
        } else {
            let frac = (p - o.vapour_pressure_pa) * self.inv_knee_span;
            o.bulk_modulus_pa * if frac > 1.0e-3 { frac } else { 1.0e-3 }
        }
    }

    #[inline(always)]
    fn end_stop(&self, stroke_m: f64, rate: f64) -> f64 {
        end_stop_with(&self.params, stroke_m, rate, |depth| depth * self.inv_ramp)
    }

    /// Time derivative of the leg's state and its forces: exactly the model
    /// documented at [`crate::derivatives`]. Inlined into the caller (a
    /// plant's stage evaluation), which then keeps its outputs in registers.
    #[inline(always)]
    pub fn derivatives(
        &self,
        state: &LegState,
        stroke_m: f64,
        stroke_rate_mps: f64,
        command_v: f64,
        supply: &Supply,
    ) -> (LegStateDerivative, LegOutputs) {
        let p = &self.params;
        let c = &p.cylinder;
        let lim = p.valve.spool_limit;

        let u = null_if_not_finite(command_v);
        let spool_acc = self.wn2 * (u * self.inv_full_scale - state.spool_pos)
            - self.two_zeta_wn * state.spool_vel;
        let x = state.spool_pos.clamp(-lim, lim);

        let k = p.valve.flow_gain_m3_s_per_sqrt_pa * x;
        let (p1, p2) = (state.p1_pa, state.p2_pa);
        let (q1, q2) = if x >= 0.0 {
            (
                k * self.orifice(supply.supply_pa - p1),
                k * self.orifice(p2 - supply.return_pa),
            )
        } else {
            (
                k * self.orifice(p1 - supply.return_pa),
                k * self.orifice(supply.supply_pa - p2),
            )
        };
        let leak = p.internal_leakage_m3_s_per_pa * (p1 - p2);

        let v1 = p.cap_volume_m3(stroke_m);
        let v2 = p.rod_volume_m3(stroke_m);
        let inv = 1.0 / (v1 * v2);
        let (inv_v1, inv_v2) = (v2 * inv, v1 * inv);
        let p1_dot = self.bulk_modulus(p1) * inv_v1 * (q1 - c.cap_area_m2 * stroke_rate_mps - leak);
        let p2_dot =
            self.bulk_modulus(p2) * inv_v2 * (-q2 + c.annulus_area_m2 * stroke_rate_mps + leak);

        let hyd = c.cap_area_m2 * p1 - c.annulus_area_m2 * p2;
        let f = &p.friction;
        let r = stroke_rate_mps;
        let fric = f.viscous_n_s_per_m * r + f.coulomb_n * r / (r * r + self.vs2).sqrt();
        let stop = self.end_stop(stroke_m, r);

        assemble(
            state,
            spool_acc,
            [p1_dot, p2_dot],
            [hyd, fric, stop],
            [q1, q2, leak],
        )
    }
}
