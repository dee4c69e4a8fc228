//! Sirouspour and Salcudean's adaptive backstepping controller for hydraulic
//! robots ("Nonlinear control of hydraulic robots", IEEE T-RA 17(2), 2001),
//! the full-state reference the paper's AFC is measured against: it needs
//! the twelve chamber pressures that AFC does without.
//!
//! Two stages. The task-space Slotine-Li law (the paper's (11)-(15), the same
//! object as [`crate::AdaptiveFuzzy`]'s) gives `tau_d` and the desired leg
//! forces `F_d = (J L)^-T tau_d`. Then, per leg, a backstepping force loop on
//! the measured pressure force `F = A1 P1 - A2 P2` with `z = F - F_d`:
//! `rho1_hat gamma1 (f0 + leak) + rho2_hat gamma2 g0(u) = F_d_dot - a z -
//! k_z (J L s)_i` inverted for the valve command on the measured pressures
//! (the decomposition (5) of `hydraulic-model`), and the two hydraulic scales
//! `rho = (beta, beta Kq) / nominal` adapted by `rho_hat_dot = Gamma Phi z /
//! k_z` with projection. The `-k_z (J L s)` term cancels the cross term the
//! force error leaves in the Slotine-Li Lyapunov derivative; the derivation,
//! the Lyapunov function and what was chosen where the paper's details were
//! not at hand are in `docs/controller.md` ("Backstepping").

use adaptive::InertialBounds;
use hal_traits::{LEGS, VALVE_LIMIT_V, ValveCommand};
use hydraulic_model::{
    command_for_force_rate, gamma1, gamma2, leakage_term, motion_term_f0, valve_term_g0,
};
use nalgebra::SVector;

use crate::actuator::NominalActuator;
use crate::controllers::{Controller, SlotineLiStage};
use crate::settings::{AdaptiveSettings, BacksteppingSettings};
use crate::types::{ControlError, ControlOutput, ControllerKind, Estimate, ReferenceSample};
use crate::valve_id::ValveScales;

/// The adaptive backstepping controller (`backstepping`). Allocation-free;
/// fails with [`ControlError::MissingPressures`] on an estimate without
/// chamber pressures.
#[derive(Debug, Clone)]
pub struct Backstepping {
    stage: SlotineLiStage,
    bounds: InertialBounds,
    nominal: NominalActuator,
    settings: BacksteppingSettings,
    coupling_n_per_m: f64,
    /// `(beta, beta Kq)` over their nominal values, per leg.
    scale: [[f64; 2]; LEGS],
}

/// The nominal hydraulic stiffness `beta (A1^2/V1 + A2^2/V2)` of a leg at
/// mid-stroke, N/m: the force a unit leg displacement makes by compressing
/// the two oil columns with the valve closed.
pub fn mid_stroke_stiffness_n_per_m(nominal: &NominalActuator) -> f64 {
    let p = nominal.params();
    // f0 per unit velocity is -(A1^2/V1 + A2^2/V2).
    -gamma1(p) * motion_term_f0(p, 0.5 * p.cylinder.stroke_m, 1.0)
}

impl Backstepping {
    /// Build it: the Slotine-Li law from `adaptive` (gains, bounds,
    /// regressor), `theta0` its initial estimate, `nominal` the controller's
    /// (deliberately wrong) leg, `settings` the force loop.
    pub fn new(
        adaptive: &AdaptiveSettings,
        theta0: SVector<f64, 10>,
        gravity_m_s2: f64,
        nominal: NominalActuator,
        settings: BacksteppingSettings,
        period_s: f64,
    ) -> Result<Self, adaptive::AdaptiveError> {
        let (lo, hi) = settings.scale_bounds;
        let gains_ok = settings.adaptation_gain_per_j.iter().all(|g| *g >= 0.0);
        if !(lo > 0.0 && lo <= 1.0 && hi >= 1.0 && gains_ok && settings.force_gain_per_s > 0.0) {
            return Err(adaptive::AdaptiveError::BadGain {
                gain: "backstepping (force_gain_per_s > 0, gains >= 0, 0 < lo <= 1 <= hi)",
                index: 0,
                value: settings.force_gain_per_s,
            });
        }
        Ok(Self {
            stage: SlotineLiStage::new(adaptive, theta0, gravity_m_s2, period_s)?,
            bounds: adaptive.bounds,
            coupling_n_per_m: settings.coupling_fraction * mid_stroke_stiffness_n_per_m(&nominal),
            nominal,
            settings,
            scale: [[1.0; 2]; LEGS],
        })
    }

    /// The same controller on identified valves: each leg's adapted valve
    /// scale `beta Kq / nominal` starts at the identified flow gain's ratio
    /// (the mean of the two directions: the force loop adapts one scale per
    /// leg), inside `scale_bounds`.
    pub fn with_valve_scales(mut self, scales: ValveScales) -> Self {
        let (lo, hi) = self.settings.scale_bounds;
        for (leg, s) in self.scale.iter_mut().enumerate() {
            s[1] = (0.5 * (scales.extend[leg] + scales.retract[leg])).clamp(lo, hi);
        }
        self
    }

    /// The inertial estimate.
    pub fn theta_hat(&self) -> &SVector<f64, 10> {
        self.stage.theta_hat()
    }

    /// The hydraulic scales `(beta, beta Kq) / nominal` per leg.
    pub fn hydraulic_scale(&self) -> &[[f64; 2]; LEGS] {
        &self.scale
    }

    /// `k_z`, N/m.
    pub fn coupling_n_per_m(&self) -> f64 {
        self.coupling_n_per_m
    }

    /// The force loop of one leg: the command, whether it saturated, and the
    /// regressor `Phi` (N/s) of the two scales at that command.
    fn leg_command(
        &self,
        leg: usize,
        est: &Estimate,
        (p1, p2): (f64, f64),
        force_rate_demand: f64,
    ) -> (f64, bool, [f64; 2]) {
        let p = self.nominal.params();
        let [r1, r2] = self.scale[leg];
        let mut hat = *p;
        hat.oil.bulk_modulus_pa *= r1;
        hat.valve.flow_gain_m3_s_per_sqrt_pa *= r2 / r1;
        let stroke = self.nominal.stroke_m(est.leg_length_m[leg]);
        let v = est.leg_rate_mps[leg];
        let inv = command_for_force_rate(&hat, stroke, v, p1, p2, &p.supply, force_rate_demand);
        let phi = [
            gamma1(p) * (motion_term_f0(p, stroke, v) + leakage_term(p, stroke, p1, p2)),
            gamma2(p) * valve_term_g0(p, stroke, inv.spool, p1, p2, &p.supply),
        ];
        (inv.command_v, inv.saturated, phi)
    }
}

impl Controller for Backstepping {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Backstepping
    }

    fn reset(&mut self) {
        self.stage.reset();
    }

    fn step(
        &mut self,
        est: &Estimate,
        r: &ReferenceSample,
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        let pressures = est.pressures_pa.ok_or(ControlError::MissingPressures {
            controller: ControllerKind::Backstepping.name(),
        })?;
        // Stage 1: Slotine-Li, desired leg forces and their rate.
        let (law, f_d, f_d_rate) = self.stage.desired_leg_forces(est, r)?;
        let s_leg = est.jl * law.s;

        // Stage 2: the force loop per leg on the measured pressures.
        let c = &self.nominal.params().cylinder;
        let (a, kz) = (self.settings.force_gain_per_s, self.coupling_n_per_m);
        let mut u = [0.0; LEGS];
        let mut saturated = [false; LEGS];
        let mut update = [[0.0; 2]; LEGS];
        for leg in 0..LEGS {
            let (p1, p2) = pressures[leg];
            let z = c.cap_area_m2 * p1 - c.annulus_area_m2 * p2 - f_d[leg];
            let demand = f_d_rate[leg] - a * z - kz * s_leg[leg];
            let (cmd, sat, phi) = self.leg_command(leg, est, (p1, p2), demand);
            u[leg] = cmd;
            saturated[leg] = sat || cmd.abs() >= VALVE_LIMIT_V;
            for k in 0..2 {
                update[leg][k] = self.settings.adaptation_gain_per_j[k] * phi[k] * z / kz;
            }
        }
        if let Some(leg) = u.iter().position(|v| !v.is_finite()) {
            return Err(ControlError::NonFiniteCommand { leg });
        }
        out.requested_v = u;
        out.command =
            ValveCommand::new(u).map_err(|_| ControlError::NonFiniteCommand { leg: 0 })?;
        out.saturated = saturated;
        out.u_a_v = u;
        out.u_f_v = [0.0; LEGS];
        out.fuzzy_magnitude = [0.0; LEGS];

        // Adaptation of both stages, paused while any leg saturates.
        let any_sat = saturated.iter().any(|&s| s);
        if !any_sat {
            let (lo, hi) = self.settings.scale_bounds;
            for (scale, du) in self.scale.iter_mut().zip(update.iter()) {
                for k in 0..2 {
                    let leak = self.settings.leakage_per_s * (scale[k] - 1.0);
                    let next = scale[k] + self.stage.period_s * (du[k] - leak);
                    if next.is_finite() {
                        scale[k] = next.clamp(lo, hi);
                    }
                }
            }
        }
        out.adapted = self.stage.adapt(&self.bounds, any_sat);
        for leg in 0..LEGS {
            out.flow_gain_scale[leg] = self.scale[leg][1] / self.scale[leg][0];
        }
        out.tau_d = law.tau_d;
        out.force_desired_n = f_d;
        out.theta_hat = *self.stage.theta_hat();
        Ok(())
    }
}
