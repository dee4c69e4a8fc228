//! The actuator loop per leg (docs/design.md 4.3, the paper's Theorem 2 read practically)
//! on the controller's *nominal* copy of the decomposition (5).
//!
//! Choose the valve command `u_a` so that the nominal model gives
//!
//! `gamma1_hat f0(s, v) + gamma2_hat g0(s, P1, P2, u_a) = F_d_dot - a (F - F_d)`,
//!
//! with `s` the stroke from the LVDT, `v` the leg velocity chosen by
//! [`MotionVelocity`] (trap (a)), `F` the measured leg force, `F_d` the desired
//! one and `a` the force gain. The inversion is `hydraulic_model::command_for_force_rate`.
//!
//! Chamber pressures are not measured on the paper's rig (only LVDT and Hall).
//! They enter `g0` through the land pressure drops, and are approximated from
//! the measured force `F ~ A1 P1 - A2 P2` by the steady-flow load-pressure
//! relation on the side of the null the command goes to
//! (`hydraulic_model::pressures_from_force`, `Extending` / `Retracting`; the
//! side is found first with the at-rest split `P1 + P2 = Ps + Pr`). The
//! approximation ignores oil compressibility in transients and the friction in
//! `F`, both small against the supply pressure: the leg force at home is about
//! 0.4 kN of the 8 kN a leg can push. With the `pressure` force source the
//! measured pressures are used instead.

use hydraulic_model::{
    ActuatorParams, PressureEstimate, command_for_force_rate, pressures_from_force,
};

use hal_traits::LEGS;

use crate::settings::{ActuatorSettings, MotionVelocity};

/// What the actuator law needs about one leg at this sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegActuatorInput {
    /// Measured leg length (LVDT, calibrated), m.
    pub leg_length_m: f64,
    /// Estimated leg velocity, m/s.
    pub leg_rate_mps: f64,
    /// Desired leg velocity, m/s.
    pub leg_rate_desired_mps: f64,
    /// Reference leg velocity `(J L q_dot_r)_i`, m/s.
    pub leg_rate_reference_mps: f64,
    /// Measured leg force, N.
    pub force_n: f64,
    /// Desired leg force `F_d`, N.
    pub force_desired_n: f64,
    /// Its rate `F_d_dot`, N/s.
    pub force_desired_rate_n_per_s: f64,
    /// Measured chamber pressures `(P1, P2)`, Pa, when the rig has them.
    pub pressures_pa: Option<(f64, f64)>,
}

/// The actuator law's result for one leg.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegActuatorOutput {
    /// `u_a`, volts (within the valve's full scale).
    pub command_v: f64,
    /// The nominal model needed more than full opening (or could not act).
    pub saturated: bool,
    /// The force rate asked of the model, N/s.
    pub force_rate_demand_n_per_s: f64,
    /// The pressures used, Pa.
    pub pressures_pa: (f64, f64),
}

/// The controller's nominal hydraulic model of one leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalActuator {
    params: ActuatorParams,
    min_length_m: f64,
}

impl NominalActuator {
    /// A nominal leg: `params` as the controller believes them (already carrying
    /// any model error), `min_length_m` the leg length at stroke 0.
    pub fn new(params: ActuatorParams, min_length_m: f64) -> Self {
        Self {
            params,
            min_length_m,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &ActuatorParams {
        &self.params
    }

    /// The same leg with its valve flow gain scaled by `scale` (the flow-gain
    /// estimate of [`crate::FlowGainEstimator`]).
    pub fn with_flow_gain_scale(&self, scale: f64) -> Self {
        let mut params = self.params;
        params.valve.flow_gain_m3_s_per_sqrt_pa *= scale;
        Self { params, ..*self }
    }

    /// Stroke (m) of a leg length, clamped to the cylinder's travel.
    pub fn stroke_m(&self, leg_length_m: f64) -> f64 {
        (leg_length_m - self.min_length_m).clamp(0.0, self.params.cylinder.stroke_m)
    }

    /// Pressures `(P1, P2)` the controller assumes, given the force and the
    /// direction the valve is about to open.
    pub fn estimate_pressures(&self, force_n: f64, extend: Option<bool>) -> (f64, f64) {
        let mode = match extend {
            None => PressureEstimate::AtRest,
            Some(true) => PressureEstimate::Extending,
            Some(false) => PressureEstimate::Retracting,
        };
        let (p1, p2) = pressures_from_force(&self.params, force_n, &self.params.supply, mode);
        let sup = &self.params.supply;
        (
            p1.clamp(sup.return_pa, sup.supply_pa),
            p2.clamp(sup.return_pa, sup.supply_pa),
        )
    }

    /// The valve command that makes the nominal model produce `force_rate`
    /// while the leg moves at `velocity_mps`.
    pub fn command_for(
        &self,
        leg_length_m: f64,
        velocity_mps: f64,
        force_n: f64,
        pressures_pa: Option<(f64, f64)>,
        force_rate_n_per_s: f64,
    ) -> LegActuatorOutput {
        let stroke = self.stroke_m(leg_length_m);
        let sup = &self.params.supply;
        let (p1, p2) = match pressures_pa {
            Some(p) => p,
            None => {
                // Which side of the null? Decide with the at-rest split, then
                // use the steady-flow split of that side.
                let rest = self.estimate_pressures(force_n, None);
                let probe = command_for_force_rate(
                    &self.params,
                    stroke,
                    velocity_mps,
                    rest.0,
                    rest.1,
                    sup,
                    force_rate_n_per_s,
                );
                if probe.spool == 0.0 {
                    rest
                } else {
                    self.estimate_pressures(force_n, Some(probe.spool > 0.0))
                }
            }
        };
        let inv = command_for_force_rate(
            &self.params,
            stroke,
            velocity_mps,
            p1,
            p2,
            sup,
            force_rate_n_per_s,
        );
        LegActuatorOutput {
            command_v: inv.command_v,
            saturated: inv.saturated,
            force_rate_demand_n_per_s: force_rate_n_per_s,
            pressures_pa: (p1, p2),
        }
    }

    /// The actuator law of docs/design.md 4.3 for one leg.
    pub fn control(&self, s: &ActuatorSettings, inp: &LegActuatorInput) -> LegActuatorOutput {
        self.control_on_force_error(s, inp, inp.force_n - inp.force_desired_n)
    }

    /// The same law with the force error `F - F_d` given (filtered by the
    /// caller: `[actuator] force_error_smoothing`, [`ForceErrorFir`]).
    pub fn control_on_force_error(
        &self,
        s: &ActuatorSettings,
        inp: &LegActuatorInput,
        force_error_n: f64,
    ) -> LegActuatorOutput {
        let v = match s.motion_velocity {
            MotionVelocity::Measured => inp.leg_rate_mps,
            MotionVelocity::Desired => inp.leg_rate_desired_mps,
            MotionVelocity::Reference => inp.leg_rate_reference_mps,
            MotionVelocity::Blend(w) => w * inp.leg_rate_mps + (1.0 - w) * inp.leg_rate_desired_mps,
        };
        let ff = if s.force_rate_feedforward {
            inp.force_desired_rate_n_per_s
        } else {
            0.0
        };
        let demand = ff - s.force_gain_per_s * force_error_n;
        self.command_for(inp.leg_length_m, v, inp.force_n, inp.pressures_pa, demand)
    }

    /// Velocity feed-forward: the command that keeps the force constant while
    /// the leg moves at `velocity_mps` (the flow the motion needs).
    pub fn velocity_feedforward_v(
        &self,
        leg_length_m: f64,
        velocity_mps: f64,
        force_n: f64,
    ) -> f64 {
        self.command_for(leg_length_m, velocity_mps, force_n, None, 0.0)
            .command_v
    }
}

/// The force loop's error filter per leg, `y_k = (e_k + b e_(k-1)) / (1 + b)`
/// (`[actuator] force_error_smoothing` = `b` in `[0, 1]`): unit DC gain, a
/// zero at `z = -b`, so the gain at the Nyquist frequency is `(1 - b) / (1 +
/// b)` while the phase lag at `f` is only `atan(b sin w / (1 + b cos w))`,
/// `w = 2 pi f T`. `b = 0` passes the error through to the bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceErrorFir {
    b: f64,
    prev: [f64; LEGS],
    primed: bool,
}

impl ForceErrorFir {
    /// The filter with weight `b`; `None` outside `[0, 1]` or not finite.
    pub fn new(b: f64) -> Option<Self> {
        (0.0..=1.0).contains(&b).then_some(Self {
            b,
            prev: [0.0; LEGS],
            primed: false,
        })
    }

    /// One sample of every leg's force error, N; the filtered errors. The
    /// first sample after [`ForceErrorFir::reset`] is its own predecessor.
    pub fn push(&mut self, e: &[f64; LEGS]) -> [f64; LEGS] {
        if self.b == 0.0 {
            return *e;
        }
        if !self.primed {
            self.prev = *e;
            self.primed = true;
        }
        let mut y = [0.0; LEGS];
        for leg in 0..LEGS {
            y[leg] = (e[leg] + self.b * self.prev[leg]) / (1.0 + self.b);
        }
        self.prev = *e;
        y
    }

    /// Forget the past.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// The filter's complex response at `f_hz` for period `period_s`:
    /// `(magnitude, phase in rad)`.
    pub fn response(&self, f_hz: f64, period_s: f64) -> (f64, f64) {
        use num_traits::Float as F;
        let w = 2.0 * core::f64::consts::PI * f_hz * period_s;
        let (re, im) = (1.0 + self.b * F::cos(w), -self.b * F::sin(w));
        (F::hypot(re, im) / (1.0 + self.b), F::atan2(im, re))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hydraulic_model::{Decomposition, rest_pressures_pa};

    fn nominal() -> NominalActuator {
        NominalActuator::new(ActuatorParams::reference(), 1.0)
    }

    /// The paper's law (40 /s force gain, the force-rate feed-forward, the
    /// datasheet valve, no filters) with `motion_velocity`.
    fn settings(motion_velocity: MotionVelocity) -> ActuatorSettings {
        ActuatorSettings {
            force_gain_per_s: 40.0,
            motion_velocity,
            force_rate_feedforward: true,
            flow_gain: None,
            valve_model: crate::settings::ValveModel::Datasheet,
            adaptive_force_gain_per_s: None,
            force_error_smoothing: 0.0,
            force_error_biquad: None,
            force_error_common_biquad: None,
            command_biquad: None,
        }
    }

    #[test]
    fn command_reproduces_the_demanded_force_rate_in_the_model() {
        let n = nominal();
        let p = *n.params();
        let s = settings(MotionVelocity::Measured);
        let (p1, p2) = rest_pressures_pa(&p, 500.0, &p.supply);
        let inp = LegActuatorInput {
            leg_length_m: 1.3,
            leg_rate_mps: 0.05,
            leg_rate_desired_mps: 0.0,
            leg_rate_reference_mps: 0.0,
            force_n: 500.0,
            force_desired_n: 700.0,
            force_desired_rate_n_per_s: 1000.0,
            pressures_pa: Some((p1, p2)),
        };
        let out = n.control(&s, &inp);
        assert!(!out.saturated);
        let d = Decomposition::new(&p, 0.3, 0.05, out.command_v / 10.0, p1, p2, &p.supply);
        let want = 1000.0 - 40.0 * (500.0 - 700.0);
        assert!(
            (d.force_rate_n_per_s() - want).abs() < 1e-6 * want,
            "{}",
            d.force_rate_n_per_s()
        );
    }

    #[test]
    fn feedforward_flow_matches_motion() {
        // At rest pressures, the feed-forward for 0.1 m/s extension opens the
        // valve by about A1 v / (Kq sqrt(Ps - P1)).
        let n = nominal();
        let p = *n.params();
        let u = n.velocity_feedforward_v(1.3, 0.1, 0.0);
        let (p1, _) = n.estimate_pressures(0.0, Some(true));
        let approx = p.cylinder.cap_area_m2 * 0.1
            / (p.valve.flow_gain_m3_s_per_sqrt_pa * (p.supply.supply_pa - p1).sqrt())
            * 10.0;
        assert!(
            u > 0.0 && (u - approx).abs() < 0.05 * approx,
            "{u} vs {approx}"
        );
        assert!(n.velocity_feedforward_v(1.3, -0.1, 0.0) < 0.0);
    }

    #[test]
    fn nan_input_gives_a_finite_command() {
        let n = nominal();
        let s = settings(MotionVelocity::Desired);
        let inp = LegActuatorInput {
            force_n: f64::NAN,
            leg_length_m: 1.3,
            ..Default::default()
        };
        let out = n.control(&s, &inp);
        assert!(out.command_v.is_finite());
    }

    /// The force error's filter against its transfer function `(1 + b
    /// z^-1) / (1 + b)`: unit DC gain, the sampled sine's amplitude and
    /// phase at 12 Hz and at Nyquist against [`ForceErrorFir::response`]
    /// and the analytic `(1 - b) / (1 + b)` there; `b = 0` is the identity.
    #[test]
    fn force_error_fir_matches_its_transfer_function() {
        let (b, t) = (0.3, 0.01);
        let mut fir = ForceErrorFir::new(b).unwrap();
        // A constant passes unchanged, from the first sample on.
        for _ in 0..3 {
            assert!((fir.push(&[2.0; LEGS])[0] - 2.0).abs() < 1e-15);
        }
        for f in [12.0, 50.0] {
            let w = 2.0 * core::f64::consts::PI * f * t;
            let mut fir = ForceErrorFir::new(b).unwrap();
            let (mut ps, mut pc) = (0.0, 0.0);
            let n = 1000;
            for k in 0..n {
                // A phase offset so the Nyquist sine is not sampled at zeros.
                let ph = w * k as f64 + 0.3;
                let y = fir.push(&[ph.cos(); LEGS])[3];
                if k > 0 {
                    ps += y * ph.sin();
                    pc += y * ph.cos();
                }
            }
            let (mag, phase) = fir.response(f, t);
            if f == 50.0 {
                // At Nyquist cos(pi k + 0.3) alternates: the amplitude is
                // the real gain (1 - b) / (1 + b) on it, no phase.
                assert!((mag - (1.0 - b) / (1.0 + b)).abs() < 1e-12, "{mag}");
                assert!(phase.abs() < 1e-12, "{phase}");
                let amp = pc / ((n - 1) as f64 * 0.3f64.cos().powi(2));
                assert!((amp - mag).abs() < 1e-9, "{amp} vs {mag}");
            } else {
                let scale = 2.0 / (n - 1) as f64;
                let (re, im) = (pc * scale, -ps * scale);
                let got = (re.hypot(im), im.atan2(re));
                assert!((got.0 - mag).abs() < 5e-3, "{f} Hz: {got:?} vs {mag}");
                assert!((got.1 - phase).abs() < 5e-3, "{f} Hz: {got:?} vs {phase}");
                let analytic = (b * w.sin()).atan2(1.0 + b * w.cos());
                assert!((phase + analytic).abs() < 1e-12);
            }
        }
        let mut pass = ForceErrorFir::new(0.0).unwrap();
        let x = [1.732340106813079, -2.4368424793545906, 0.1, 0.2, 0.3, 0.4];
        assert_eq!(pass.push(&x), x);
        assert!(ForceErrorFir::new(-0.1).is_none());
        assert!(ForceErrorFir::new(f64::NAN).is_none());
        assert!(ForceErrorFir::new(1.5).is_none());
    }
}
