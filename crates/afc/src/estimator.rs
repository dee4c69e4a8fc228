//! The state estimate from measurements only (docs/design.md 4.1): `q_hat` by
//! warm-started forward kinematics of the calibrated leg lengths
//! ([`stewart_kin::Geometry::forward_kinematics`]: Newton-Raphson with the
//! analytic `J L`, Levenberg-Marquardt fallback), `q_dot_hat` by a
//! position-only tracker on `q_hat` ([`adaptive::AlphaBetaGamma`] by default;
//! see `docs/controller.md` for why and for its lag and noise).
//!
//! Forward-kinematics failures become [`ControlError`] variants a supervisor
//! can act on (see [`fk_control_error`]).

use adaptive::{AlphaBeta, AlphaBetaGamma};
use stewart_kin::{FkError, FkOptions, FkStats, FkWarmStart, Geometry, KinError, Pose, Vector6};

use crate::settings::{EstimatorSettings, VelocityFilter};
use crate::types::{ControlError, Estimate};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Tracker {
    Ab(AlphaBeta<6>),
    Abg(AlphaBetaGamma<6>),
}

impl Tracker {
    fn new(settings: &EstimatorSettings, period_s: f64) -> Result<Self, adaptive::AdaptiveError> {
        let bw = settings.velocity_bandwidth_rad_s;
        Ok(match settings.velocity_filter {
            VelocityFilter::AlphaBeta => Tracker::Ab(AlphaBeta::new(period_s, bw)?),
            VelocityFilter::AlphaBetaGamma => Tracker::Abg(AlphaBetaGamma::new(period_s, bw)?),
        })
    }

    fn period_s(&self) -> f64 {
        match self {
            Tracker::Ab(f) => f.period_s(),
            Tracker::Abg(f) => f.period_s(),
        }
    }
}

/// Why a [`StateEstimator`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    /// The velocity filter refused its period or bandwidth.
    #[error("velocity filter: {0}")]
    Filter(#[from] adaptive::AdaptiveError),
    /// The forward-kinematics settings are unusable (tolerance, iteration cap),
    /// or the home pose cannot be recovered from its own leg lengths.
    #[error("forward kinematics (estimator.fk_tolerance_m / fk_max_iterations): {0}")]
    ForwardKinematics(FkError),
    /// The home pose has no inverse kinematics.
    #[error("home pose: {0}")]
    Home(#[from] KinError),
}

/// Map a forward-kinematics failure on the measured legs `legs_m` to the
/// controller's error, by what a supervisor can do about it:
///
/// - NaN or infinity in the lengths: [`ControlError::NonFiniteLegLength`]
///   naming the first bad leg (a sensor or calibration fault);
/// - lengths that fit no pose ([`FkError::is_no_pose`]: a stalled fit,
///   an impossible pair of legs, a non-positive length):
///   [`ControlError::NoPose`] naming the leg with the worst misfit (the
///   largest residual, or the first of the impossible pair): the feedback is
///   wrong;
/// - the iteration cap reached while still improving:
///   [`ControlError::ForwardKinematics`] (numerical; the lengths may be valid);
/// - unusable options or a non-finite warm start:
///   [`ControlError::EstimatorState`] (a configuration or program fault,
///   not the plant).
pub fn fk_control_error(error: FkError, legs_m: &Vector6) -> ControlError {
    match error {
        FkError::NonFinite {
            what: "leg lengths",
        } => ControlError::NonFiniteLegLength {
            leg: legs_m.iter().position(|v| !v.is_finite()).unwrap_or(0),
        },
        FkError::NoPose { leg, .. } | FkError::NonPositiveLength { leg, .. } => {
            ControlError::NoPose { leg, cause: error }
        }
        FkError::IncompatibleLegs { first, .. } => ControlError::NoPose {
            leg: first,
            cause: error,
        },
        FkError::NotConverged {
            iterations,
            residual_m,
            tolerance_m,
        } => ControlError::ForwardKinematics {
            iterations: iterations as usize,
            residual_m,
            tolerance_m,
        },
        FkError::NonFinite { .. } | FkError::InvalidOptions { .. } => {
            ControlError::EstimatorState { cause: error }
        }
    }
}

/// Forward kinematics plus velocity filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateEstimator {
    geometry: Geometry,
    settings: EstimatorSettings,
    fk: FkOptions,
    tracker: Tracker,
    last_pose: Pose,
    /// The last solution with its `J L` factored (for its leg forces): the
    /// next forward kinematics' warm start when `warm_valid` (false until the
    /// first solution and after a reset: then `last_pose` is the start). Kept
    /// in place, not in an `Option`, so that no period moves it.
    warm: FkWarmStart,
    warm_valid: bool,
}

impl StateEstimator {
    /// An estimator for `geometry` at control period `period_s`; forward
    /// kinematics starts from the home pose. The forward-kinematics settings
    /// are checked here (by solving the home pose from its own legs), so that
    /// a bad tolerance is a setup error, not a failure in the loop.
    pub fn new(
        geometry: Geometry,
        settings: EstimatorSettings,
        period_s: f64,
    ) -> Result<Self, EstimatorError> {
        let tracker = Tracker::new(&settings, period_s)?;
        let fk = settings.fk_options();
        let home = geometry.home();
        let home_legs = geometry.leg_lengths(&home)?;
        let home_solution = geometry
            .forward_kinematics(&home_legs, &home, &fk)
            .map_err(EstimatorError::ForwardKinematics)?;
        Ok(Self {
            geometry,
            settings,
            fk,
            tracker,
            last_pose: home,
            warm: FkWarmStart::from_solution(&home_solution),
            warm_valid: false,
        })
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The forward-kinematics options in use.
    pub fn fk_options(&self) -> &FkOptions {
        &self.fk
    }

    /// Forget the filter state and warm start from `warm_start` (the next
    /// sample re-initialises the filter).
    pub fn reset(&mut self, warm_start: Pose) {
        self.last_pose = warm_start;
        self.warm_valid = false;
        if let Ok(fresh) = Tracker::new(&self.settings, self.tracker.period_s()) {
            self.tracker = fresh;
        }
    }

    /// Forward kinematics of `legs_m` from `start` (no state changes): the
    /// pose, its `J L`, the iterations and the residual, or the mapped error
    /// ([`fk_control_error`]).
    pub fn forward_kinematics(
        &self,
        legs_m: &Vector6,
        start: &Pose,
    ) -> Result<stewart_kin::FkSolution, ControlError> {
        self.geometry
            .forward_kinematics(legs_m, start, &self.fk)
            .map_err(|e| fk_control_error(e, legs_m))
    }

    /// One sample: calibrated leg lengths and forces in, estimate out. On an
    /// error the warm start and the filter are left as they were.
    pub fn update(
        &mut self,
        leg_length_m: &Vector6,
        leg_force_n: &Vector6,
        pressures_pa: Option<[(f64, f64); 6]>,
        out: &mut Estimate,
    ) -> Result<(), ControlError> {
        // In place: the solution's `J L` factored once, for the controller's
        // leg forces now and forward kinematics' first step next period.
        let stats = if self.warm_valid {
            self.warm
                .advance(&self.geometry, leg_length_m, &self.fk)
                .map_err(|e| fk_control_error(e, leg_length_m))?
        } else {
            let sol = self.forward_kinematics(leg_length_m, &self.last_pose)?;
            self.warm.set_solution(&sol);
            FkStats {
                iterations: sol.iterations,
                residual_m: sol.residual_m,
            }
        };
        self.warm_valid = true;
        let warm = &self.warm;
        self.last_pose = *warm.pose();
        let q = warm.pose().to_vector();
        let (_, q_dot) = match &mut self.tracker {
            Tracker::Ab(f) => f.update(&q),
            Tracker::Abg(f) => f.update(&q),
        };
        out.q = q;
        out.q_dot = q_dot;
        out.leg_length_m = *leg_length_m;
        out.leg_rate_mps = warm.jl() * q_dot;
        out.leg_force_n = *leg_force_n;
        out.pressures_pa = pressures_pa;
        out.jl = *warm.jl();
        out.jl_lu = *warm.jl_lu();
        out.fk_iterations = stats.iterations as usize;
        out.fk_residual_m = stats.residual_m;
        Ok(())
    }
}
