//! Per-leg estimate of the valve flow gain (an optional variant, off by
//! default): the paper's `gamma2_hat = beta Kq` of (5) made adaptive in its
//! one parameter that matters, `Kq`.
//!
//! The actuator law inverts the nominal model for the valve opening; with the
//! `reference` motion velocity its command is mostly the flow the reference
//! velocity needs, `u ~ A1 v_r / (Kq sqrt(dp))`, so a flow gain off by 20 %
//! is a leg velocity off by 25 % (docs/results.md, ablation). Flow continuity
//! gives `Kq` directly: over one period the leg moves at
//! `v = Q / A ~ rho Q_nom(u, P) / A`, with `Q_nom` the nominal valve's flow for
//! the command that was applied, `P` the chamber pressures estimated from the
//! measured force (as in the inversion), and `rho = Kq / Kq_nominal` the
//! unknown. Each leg fits `rho` by scalar recursive least squares with
//! exponential forgetting on `v_measured = rho * v_predicted`, updated only
//! when the predicted speed is large enough to say something, with the
//! covariance capped (no blow-up while the leg stands still) and `rho` kept
//! inside bounds. The actuator law then inverts a nominal model whose flow
//! gain is `rho_hat Kq_nominal`. It neglects oil compressibility and leakage in
//! the continuity (both zero-mean or tiny over a motion cycle). The pressures
//! are always the force-based estimate, also with the `pressure` force source
//! (measured pressures would be better there; not done).

use hal_traits::LEGS;
use hydraulic_model::valve_flows_m3_s;

use crate::actuator::NominalActuator;

/// Settings of the flow-gain estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowGainSettings {
    /// Whether the controllers use it (`false`: the paper's nominal `Kq`).
    pub enabled: bool,
    /// Memory of the fit, s (forgetting factor `exp(-T / memory)`).
    pub memory_s: f64,
    /// Only samples whose predicted leg speed is at least this update the fit, m/s.
    pub min_speed_mps: f64,
    /// Bounds on `rho = Kq / Kq_nominal`.
    pub scale_bounds: (f64, f64),
}

/// The per-leg flow-gain fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowGainEstimator {
    settings: FlowGainSettings,
    forgetting: f64,
    scale: [f64; LEGS],
    covariance: [f64; LEGS],
    last_command_v: Option<[f64; LEGS]>,
    last_force_n: [f64; LEGS],
    warm_up: u32,
}

/// Initial (and largest) covariance of `rho`, per (m/s)^2 of predicted speed:
/// the first samples at 0.3 m/s move `rho` by about a tenth of their
/// disagreement each (steady state with a 2 s memory: about 0.1).
const MAX_COVARIANCE: f64 = 1.0;
/// Samples after a reset that only record: the velocity estimate starts at
/// rest and needs a few periods to follow the leg.
const WARM_UP_SAMPLES: u32 = 10;

impl FlowGainEstimator {
    /// A fit starting at `rho = 1` (the nominal model) on every leg. Settings
    /// outside their ranges (memory not above one period, bounds not
    /// `0 < lo <= 1 <= hi`) are refused with `None`.
    pub fn new(settings: FlowGainSettings, period_s: f64) -> Option<Self> {
        let (lo, hi) = settings.scale_bounds;
        let ok = settings.memory_s.is_finite()
            && period_s > 0.0
            && settings.memory_s > period_s
            && settings.min_speed_mps.is_finite()
            && settings.min_speed_mps >= 0.0
            && lo > 0.0
            && lo <= 1.0
            && hi >= 1.0
            && hi.is_finite();
        ok.then(|| Self {
            settings,
            forgetting: num_traits::Float::exp(-period_s / settings.memory_s),
            scale: [1.0; LEGS],
            covariance: [MAX_COVARIANCE; LEGS],
            last_command_v: None,
            last_force_n: [0.0; LEGS],
            warm_up: WARM_UP_SAMPLES,
        })
    }

    /// `rho_hat` per leg.
    pub fn scale(&self) -> &[f64; LEGS] {
        &self.scale
    }

    /// Forget the last command; the next samples only record (warm-up).
    pub fn reset(&mut self) {
        self.last_command_v = None;
        self.warm_up = WARM_UP_SAMPLES;
    }

    /// One sample: the measured leg rates now, after `last command` was held
    /// for a period; records `command_v` (what is written now) and the
    /// measured forces for the next sample.
    pub fn update(
        &mut self,
        nominal: &NominalActuator,
        leg_rate_mps: &[f64; LEGS],
        force_n: &[f64; LEGS],
    ) {
        let Some(u) = self.last_command_v else {
            self.last_force_n = *force_n;
            return;
        };
        if self.warm_up > 0 {
            self.warm_up -= 1;
            self.last_force_n = *force_n;
            return;
        }
        let p = nominal.params();
        let (a1, a2) = (p.cylinder.cap_area_m2, p.cylinder.annulus_area_m2);
        for leg in 0..LEGS {
            let spool = (u[leg] / p.valve.command_full_scale_v)
                .clamp(-p.valve.spool_limit, p.valve.spool_limit);
            let (p1, p2) = nominal.estimate_pressures(self.last_force_n[leg], Some(spool >= 0.0));
            let (q1, q2) = valve_flows_m3_s(p, spool, p1, p2, &p.supply);
            // Leg speed each land's flow implies (cap side in, rod side out).
            let predicted = 0.5 * (q1 / a1 + q2 / a2);
            let measured = leg_rate_mps[leg];
            if !(predicted.is_finite() && measured.is_finite())
                || predicted.abs() < self.settings.min_speed_mps
            {
                continue;
            }
            let lambda = self.forgetting;
            let cov = self.covariance[leg];
            let gain = cov * predicted / (lambda + predicted * predicted * cov);
            let rho = self.scale[leg] + gain * (measured - self.scale[leg] * predicted);
            let (lo, hi) = self.settings.scale_bounds;
            if rho.is_finite() {
                self.scale[leg] = rho.clamp(lo, hi);
            }
            let next = (cov - gain * predicted * cov) / lambda;
            self.covariance[leg] = if next.is_finite() {
                next.clamp(0.0, MAX_COVARIANCE)
            } else {
                MAX_COVARIANCE
            };
        }
        self.last_force_n = *force_n;
    }

    /// Record the command written this period (after the clamp).
    pub fn record_command(&mut self, command_v: &[f64; LEGS]) {
        self.last_command_v = Some(*command_v);
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use hydraulic_model::ActuatorParams;

    fn settings() -> FlowGainSettings {
        FlowGainSettings {
            enabled: true,
            memory_s: 2.0,
            min_speed_mps: 0.01,
            scale_bounds: (0.5, 2.0),
        }
    }

    /// A leg whose true valve is `rho` times the nominal one, moving at the
    /// speed the true valve gives (steady flow, no compressibility): the fit
    /// finds `rho` on every leg.
    #[test]
    fn fits_the_flow_gain_ratio_from_continuity() {
        let nominal = NominalActuator::new(ActuatorParams::reference(), 1.0);
        let p = *nominal.params();
        let truth = [1.25, 0.8, 1.0, 1.1, 0.9, 1.3];
        let mut est = FlowGainEstimator::new(settings(), 0.01).unwrap();
        let force = [400.0; LEGS];
        for k in 0..2000 {
            let u = 3.0 * (0.05 * k as f64).sin();
            let cmd = [u; LEGS];
            est.record_command(&cmd);
            let mut rate = [0.0; LEGS];
            for leg in 0..LEGS {
                let spool = u / p.valve.command_full_scale_v;
                let (p1, p2) = nominal.estimate_pressures(force[leg], Some(spool >= 0.0));
                let (q1, q2) = valve_flows_m3_s(&p, spool, p1, p2, &p.supply);
                rate[leg] = truth[leg]
                    * 0.5
                    * (q1 / p.cylinder.cap_area_m2 + q2 / p.cylinder.annulus_area_m2);
            }
            est.update(&nominal, &rate, &force);
        }
        for (leg, (got, want)) in est.scale().iter().zip(truth).enumerate() {
            assert!(
                (got - want).abs() < 1e-6,
                "leg {}: {got} vs {want}",
                leg + 1
            );
        }
    }

    #[test]
    fn standing_still_or_nan_changes_nothing_and_bounds_hold() {
        let nominal = NominalActuator::new(ActuatorParams::reference(), 1.0);
        let mut est = FlowGainEstimator::new(settings(), 0.01).unwrap();
        for _ in 0..100 {
            est.record_command(&[0.0; LEGS]);
            est.update(&nominal, &[0.05; LEGS], &[400.0; LEGS]);
        }
        assert_eq!(est.scale(), &[1.0; LEGS]);
        for _ in 0..100 {
            est.record_command(&[5.0; LEGS]);
            est.update(&nominal, &[f64::NAN; LEGS], &[400.0; LEGS]);
        }
        assert_eq!(est.scale(), &[1.0; LEGS]);
        // A leg moving ten times faster than any valve could: held at the bound.
        for _ in 0..200 {
            est.record_command(&[2.0; LEGS]);
            est.update(&nominal, &[5.0; LEGS], &[400.0; LEGS]);
        }
        assert!(est.scale().iter().all(|r| *r == 2.0), "{:?}", est.scale());
    }

    #[test]
    fn bad_settings_are_refused() {
        let mut s = settings();
        s.memory_s = 0.005;
        assert!(FlowGainEstimator::new(s, 0.01).is_none());
        let mut s = settings();
        s.scale_bounds = (1.2, 2.0);
        assert!(FlowGainEstimator::new(s, 0.01).is_none());
    }
}
