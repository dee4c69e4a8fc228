//! The state estimate from measurements only (SPEC 4.1): `q_hat` by
//! warm-started Newton-Raphson forward kinematics of the calibrated leg
//! lengths, `q_dot_hat` by a position-only tracker on `q_hat`
//! ([`adaptive::AlphaBetaGamma`] by default; see `docs/controller.md` for why
//! and for its lag and noise).

use adaptive::{AlphaBeta, AlphaBetaGamma};
use stewart_kin::{Geometry, KinError, Pose, Vector6};

use crate::settings::{EstimatorSettings, VelocityFilter};
use crate::types::{ControlError, Estimate};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Tracker {
    Ab(AlphaBeta<6>),
    Abg(AlphaBetaGamma<6>),
}

/// Forward kinematics plus velocity filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateEstimator {
    geometry: Geometry,
    settings: EstimatorSettings,
    tracker: Tracker,
    last_pose: Pose,
}

impl StateEstimator {
    /// An estimator for `geometry` at control period `period_s`; forward
    /// kinematics starts from the home pose.
    pub fn new(
        geometry: Geometry,
        settings: EstimatorSettings,
        period_s: f64,
    ) -> Result<Self, adaptive::AdaptiveError> {
        let bw = settings.velocity_bandwidth_rad_s;
        let tracker = match settings.velocity_filter {
            VelocityFilter::AlphaBeta => Tracker::Ab(AlphaBeta::new(period_s, bw)?),
            VelocityFilter::AlphaBetaGamma => Tracker::Abg(AlphaBetaGamma::new(period_s, bw)?),
        };
        Ok(Self {
            geometry,
            settings,
            tracker,
            last_pose: geometry.home(),
        })
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Forget the filter state and warm start (the next sample re-initialises).
    pub fn reset(&mut self, warm_start: Pose) {
        self.last_pose = warm_start;
        let fresh = Self::new(self.geometry, self.settings, self.period_s());
        if let Ok(f) = fresh {
            self.tracker = f.tracker;
        }
    }

    fn period_s(&self) -> f64 {
        match &self.tracker {
            Tracker::Ab(f) => f.period_s(),
            Tracker::Abg(f) => f.period_s(),
        }
    }

    /// Newton-Raphson forward kinematics from the last pose:
    /// `q <- q + (J L)^-1 (l_meas - l(q))`. Returns the pose and iterations.
    pub fn forward_kinematics(
        &self,
        legs_m: &Vector6,
        start: &Pose,
    ) -> Result<(Pose, usize), ControlError> {
        if !legs_m.iter().all(|v| v.is_finite()) {
            return Err(KinError::NonFinite {
                what: "leg lengths",
            }
            .into());
        }
        let mut q = start.to_vector();
        let mut residual = f64::INFINITY;
        for it in 0..self.settings.fk_max_iterations {
            let pose = Pose::from_vector(&q);
            let legs = self.geometry.inverse_kinematics(&pose)?;
            let r = legs_m - legs.lengths_m;
            residual = r.amax();
            if residual <= self.settings.fk_tolerance_m {
                return Ok((pose, it));
            }
            let dq = legs.jacobian_l().lu().solve(&r).ok_or(KinError::Singular {
                condition: f64::INFINITY,
                limit: self.geometry.max_condition_number(),
            })?;
            q += dq;
        }
        let pose = Pose::from_vector(&q);
        let legs = self.geometry.inverse_kinematics(&pose)?;
        let final_residual = (legs_m - legs.lengths_m).amax();
        if final_residual <= self.settings.fk_tolerance_m {
            return Ok((pose, self.settings.fk_max_iterations));
        }
        Err(ControlError::ForwardKinematics {
            iterations: self.settings.fk_max_iterations,
            residual_m: residual.min(final_residual),
        })
    }

    /// One sample: calibrated leg lengths and forces in, estimate out.
    pub fn update(
        &mut self,
        leg_length_m: &Vector6,
        leg_force_n: &Vector6,
        pressures_pa: Option<[(f64, f64); 6]>,
        out: &mut Estimate,
    ) -> Result<(), ControlError> {
        let (pose, iterations) = self.forward_kinematics(leg_length_m, &self.last_pose)?;
        self.last_pose = pose;
        let q = pose.to_vector();
        let (_, q_dot) = match &mut self.tracker {
            Tracker::Ab(f) => f.update(&q),
            Tracker::Abg(f) => f.update(&q),
        };
        let legs = self.geometry.inverse_kinematics(&pose)?;
        let jl = legs.jacobian_l();
        out.q = q;
        out.q_dot = q_dot;
        out.leg_length_m = *leg_length_m;
        out.leg_rate_mps = jl * q_dot;
        out.leg_force_n = *leg_force_n;
        out.pressures_pa = pressures_pa;
        out.jl = jl;
        out.fk_iterations = iterations;
        Ok(())
    }
}
