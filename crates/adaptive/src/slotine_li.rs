//! The Slotine-Li adaptive law (11)-(15), discretised at the control period.

use nalgebra::{SMatrix, SVector};

use crate::{AdaptiveError, LinearInParameters, Projection};

/// Gains of the adaptive law, all diagonal and positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveGains<const N: usize, const P: usize> {
    /// `Lambda` of (12): error-to-velocity bandwidth per coordinate, 1/s.
    pub lambda_per_s: SVector<f64, N>,
    /// `K_D` of (14) (the paper's `Gamma^-1` in front of `s`), per coordinate,
    /// generalized force per unit of `s` (N s/m or N m s/rad).
    pub kd: SVector<f64, N>,
    /// `Gamma` of (15), adaptation gain per parameter.
    pub gamma: SVector<f64, P>,
    /// Dead zone on `|s|` (Euclidean norm, in the units of `q_dot`) below which
    /// the estimate is not updated; 0 disables it. It keeps sensor noise from
    /// slowly pumping the estimate along the boundary of its bounds.
    pub adaptation_deadzone: f64,
}

impl<const N: usize, const P: usize> AdaptiveGains<N, P> {
    /// Check the gains: `Lambda`, `K_D` > 0, `Gamma` >= 0 (0 freezes a
    /// parameter), dead zone >= 0, all finite. The error names the first bad one.
    pub fn validate(&self) -> Result<(), AdaptiveError> {
        for i in 0..N {
            if !(self.lambda_per_s[i] > 0.0 && self.lambda_per_s[i].is_finite()) {
                return Err(AdaptiveError::BadGain {
                    gain: "lambda",
                    index: i,
                    value: self.lambda_per_s[i],
                });
            }
            if !(self.kd[i] > 0.0 && self.kd[i].is_finite()) {
                return Err(AdaptiveError::BadGain {
                    gain: "kd",
                    index: i,
                    value: self.kd[i],
                });
            }
        }
        for i in 0..P {
            if !(self.gamma[i] >= 0.0 && self.gamma[i].is_finite()) {
                return Err(AdaptiveError::BadGain {
                    gain: "gamma",
                    index: i,
                    value: self.gamma[i],
                });
            }
        }
        if !(self.adaptation_deadzone >= 0.0 && self.adaptation_deadzone.is_finite()) {
            return Err(AdaptiveError::BadGain {
                gain: "adaptation_deadzone",
                index: 0,
                value: self.adaptation_deadzone,
            });
        }
        Ok(())
    }
}

/// Where the regressor of (14)-(15) is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum RegressorSource {
    /// `Y(q_hat, q_dot_hat, q_dot_r, q_ddot_r)`: Slotine-Li as the paper
    /// writes (14)-(15). The regressor and `s` then share the velocity
    /// estimate's noise (`q_ddot_r = q_ddot_d - Lambda (q_dot_hat - q_dot_d)`),
    /// so `Y^T s` holds sign-definite products such as `-Lambda e_dot^2`: noise
    /// and chatter pump the estimate (the inertia terms upwards) even when the
    /// model is exact.
    #[default]
    Estimated,
    /// `Y(q_d, q_dot_d, q_dot_d, q_ddot_d)`: the desired compensation
    /// adaptation law (Sadegh and Horowitz, 1990). The regressor depends on the
    /// reference only, so it is noise-free and uncorrelated with the
    /// measurement noise in `s`; the estimate no longer drifts with it. The
    /// price is that `Y theta_hat` is the feed-forward of the desired motion,
    /// not of the measured one (the `-K_D s` feedback is unchanged), and that it
    /// describes the plant only near the reference: the estimate is updated only
    /// while the position error `|e|` (Euclidean norm, m and rad mixed) is at
    /// most `window` (a step reference is far from the platform until it has
    /// arrived).
    Desired {
        /// Largest `|e|` at which the estimate is updated.
        window: f64,
    },
}

/// What the desired trajectory is at this sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference<const N: usize> {
    /// Desired position `q_d`.
    pub q: SVector<f64, N>,
    /// Desired velocity `q_dot_d`.
    pub q_dot: SVector<f64, N>,
    /// Desired acceleration `q_ddot_d`.
    pub q_ddot: SVector<f64, N>,
}

/// What the controller estimates about the plant at this sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateEstimate<const N: usize> {
    /// Estimated position `q_hat`.
    pub q: SVector<f64, N>,
    /// Estimated velocity `q_dot_hat`.
    pub q_dot: SVector<f64, N>,
}

/// The result of one step of the adaptive law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveOutput<const N: usize> {
    /// Desired generalized force `tau_d` of (14).
    pub tau_d: SVector<f64, N>,
    /// The model part `Y theta_hat` of `tau_d` (before `- K_D s`).
    pub tau_model: SVector<f64, N>,
    /// Position error `e = q_hat - q_d` (11).
    pub e: SVector<f64, N>,
    /// Sliding variable `s = q_dot_hat - q_dot_r` (13).
    pub s: SVector<f64, N>,
    /// Reference velocity `q_dot_r = q_dot_d - Lambda e` (12).
    pub q_dot_r: SVector<f64, N>,
    /// Reference acceleration `q_ddot_r = q_ddot_d - Lambda e_dot`.
    pub q_ddot_r: SVector<f64, N>,
    /// Whether the estimate was updated in this step (false when paused or in
    /// the dead zone).
    pub adapted: bool,
}

/// Why a step was refused. The controller's state is unchanged when it is.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError<E: core::fmt::Debug + core::fmt::Display> {
    /// An input was NaN or infinite.
    #[error("{what}[{index}] is not finite")]
    NonFinite {
        /// Which input (`q_hat`, `q_dot_hat`, `q_d`, `q_dot_d`, `q_ddot_d`).
        what: &'static str,
        /// Its component.
        index: usize,
    },
    /// The model could not form its regressor.
    #[error("regressor: {0}")]
    Model(E),
    /// The result was not finite (a regressor returned NaN, or overflow).
    #[error("the desired force is not finite")]
    NonFiniteOutput,
}

/// The Slotine-Li adaptive controller of the paper's Theorem 1, over a model
/// with `N` coordinates and `P` parameters.
///
/// Per sample (period `T`):
/// - `e = q_hat - q_d` (11), `q_dot_r = q_dot_d - Lambda e` (12),
///   `s = q_dot_hat - q_dot_r` (13), `q_ddot_r = q_ddot_d - Lambda (q_dot_hat - q_dot_d)`;
/// - `tau_d = Y(q_hat, q_dot_hat, q_dot_r, q_ddot_r) theta_hat - K_D s` (14)
///   (or `Y(q_d, q_dot_d, q_dot_d, q_ddot_d)`, see [`RegressorSource`]);
/// - `theta_hat <- Proj(theta_hat - T Gamma Y^T s)`, the forward-Euler
///   discretisation of (15) followed by the projection; skipped when the caller
///   pauses adaptation (a saturated actuator: the force asked for is not the
///   force applied, so `s` says nothing about the parameters) or when `|s|` is
///   inside the dead zone.
///
/// `tau_d` uses the estimate from before the update, so output and update use
/// the same regressor. Everything is fixed-size; nothing allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct SlotineLi<const N: usize, const P: usize> {
    gains: AdaptiveGains<N, P>,
    period_s: f64,
    theta_hat: SVector<f64, P>,
    y: SMatrix<f64, N, P>,
    s: SVector<f64, N>,
    pending: bool,
    regressor: RegressorSource,
}

impl<const N: usize, const P: usize> SlotineLi<N, P> {
    /// A controller with validated gains, control period `period_s` and initial
    /// estimate `theta0` (projected into `projection`'s set first).
    pub fn new(
        gains: AdaptiveGains<N, P>,
        period_s: f64,
        theta0: SVector<f64, P>,
        projection: &impl Projection<P>,
    ) -> Result<Self, AdaptiveError> {
        gains.validate()?;
        if !(period_s > 0.0 && period_s.is_finite()) {
            return Err(AdaptiveError::BadPeriod { period_s });
        }
        let mut theta_hat = theta0;
        projection.project(&mut theta_hat);
        Ok(Self {
            gains,
            period_s,
            theta_hat,
            y: SMatrix::zeros(),
            s: SVector::zeros(),
            pending: false,
            regressor: RegressorSource::Estimated,
        })
    }

    /// The same controller with its regressor evaluated at `source`
    /// ([`RegressorSource::Estimated`] unless set).
    pub fn with_regressor(mut self, source: RegressorSource) -> Self {
        self.regressor = source;
        self
    }

    /// Where the regressor is evaluated.
    pub fn regressor_source(&self) -> RegressorSource {
        self.regressor
    }

    /// The current estimate `theta_hat`.
    pub fn theta_hat(&self) -> &SVector<f64, P> {
        &self.theta_hat
    }

    /// Replace the estimate (projected into the admissible set).
    pub fn reset_estimate(&mut self, theta: SVector<f64, P>, projection: &impl Projection<P>) {
        self.theta_hat = theta;
        projection.project(&mut self.theta_hat);
    }

    /// The gains.
    pub fn gains(&self) -> &AdaptiveGains<N, P> {
        &self.gains
    }

    /// The control period, seconds.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The regressor formed at the last step whose model formed one (the
    /// last successful step's, unless a later step's `tau_d` was refused).
    pub fn last_regressor(&self) -> &SMatrix<f64, N, P> {
        &self.y
    }

    /// One sample of the law (14)-(15): [`SlotineLi::control`] then
    /// [`SlotineLi::adapt`]. `pause_adaptation` freezes `theta_hat` for this
    /// sample (no wind-up while an actuator is saturated).
    pub fn step<M: LinearInParameters<N, P>>(
        &mut self,
        model: &M,
        projection: &impl Projection<P>,
        state: &StateEstimate<N>,
        reference: &Reference<N>,
        pause_adaptation: bool,
    ) -> Result<AdaptiveOutput<N>, StepError<M::Error>> {
        let mut out = self.control(model, state, reference)?;
        out.adapted = self.adapt(projection, pause_adaptation);
        Ok(out)
    }

    /// The control half of a sample, (11)-(14): forms the regressor at the
    /// estimate and returns `tau_d` with the current `theta_hat`. The regressor
    /// and `s` are kept for [`SlotineLi::adapt`], which a caller runs once it
    /// knows whether the actuators saturated. `adapted` is false in the result.
    pub fn control<M: LinearInParameters<N, P>>(
        &mut self,
        model: &M,
        state: &StateEstimate<N>,
        reference: &Reference<N>,
    ) -> Result<AdaptiveOutput<N>, StepError<M::Error>> {
        self.pending = false;
        check_inputs(state, reference)?;

        let lambda = &self.gains.lambda_per_s;
        let e = state.q - reference.q;
        let e_dot = state.q_dot - reference.q_dot;
        let q_dot_r = reference.q_dot - lambda.component_mul(&e);
        let q_ddot_r = reference.q_ddot - lambda.component_mul(&e_dot);
        let s = state.q_dot - q_dot_r;

        // In place: `adapt` reads it only after a successful step.
        let y = &mut self.y;
        match self.regressor {
            RegressorSource::Estimated => {
                model.regressor(&state.q, &state.q_dot, &q_dot_r, &q_ddot_r, y)
            }
            RegressorSource::Desired { .. } => model.regressor(
                &reference.q,
                &reference.q_dot,
                &reference.q_dot,
                &reference.q_ddot,
                y,
            ),
        }
        .map_err(StepError::Model)?;
        let tau_model = *y * self.theta_hat;
        let tau_d = tau_model - self.gains.kd.component_mul(&s);
        if tau_d.iter().any(|v| !v.is_finite()) {
            return Err(StepError::NonFiniteOutput);
        }
        self.s = s;
        // Outside the Sadegh-Horowitz window the regressor does not describe
        // the plant: no update from this sample.
        self.pending = match self.regressor {
            RegressorSource::Desired { window } => e.norm() <= window,
            RegressorSource::Estimated => true,
        };
        Ok(AdaptiveOutput {
            tau_d,
            tau_model,
            e,
            s,
            q_dot_r,
            q_ddot_r,
            adapted: false,
        })
    }

    /// The adaptation half of a sample, (15): `theta_hat <- Proj(theta_hat - T
    /// Gamma Y^T s)` with the regressor and `s` of the last successful
    /// [`SlotineLi::control`]. Does nothing (returns false) when paused, inside
    /// the dead zone, when no control step is pending (or it was outside the
    /// window of [`RegressorSource::Desired`]), or when the update is not
    /// finite. Returns whether the estimate was updated.
    pub fn adapt(&mut self, projection: &impl Projection<P>, pause_adaptation: bool) -> bool {
        if !core::mem::replace(&mut self.pending, false) {
            return false;
        }
        if pause_adaptation || self.s.norm() <= self.gains.adaptation_deadzone {
            return false;
        }
        // `Y^T s` as dot products of Y's columns: the same sums as
        // `Y.transpose() * s`, without the transposed copy.
        let grad = self.y.tr_mul(&self.s);
        let update = self.gains.gamma.component_mul(&grad) * self.period_s;
        if update.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.theta_hat -= update;
        projection.project(&mut self.theta_hat);
        true
    }
}

/// The law's five inputs finite, or the first that is not named. One test
/// for the common case: the sum of finite inputs is finite unless it
/// overflows; then, and for a NaN or an infinity, the input-by-input checks
/// run.
fn check_inputs<E: core::fmt::Debug + core::fmt::Display, const N: usize>(
    state: &StateEstimate<N>,
    reference: &Reference<N>,
) -> Result<(), StepError<E>> {
    let sum = state.q.sum()
        + state.q_dot.sum()
        + reference.q.sum()
        + reference.q_dot.sum()
        + reference.q_ddot.sum();
    if !sum.is_finite() {
        check_finite("q_hat", &state.q)?;
        check_finite("q_dot_hat", &state.q_dot)?;
        check_finite("q_d", &reference.q)?;
        check_finite("q_dot_d", &reference.q_dot)?;
        check_finite("q_ddot_d", &reference.q_ddot)?;
    }
    Ok(())
}

fn check_finite<E: core::fmt::Debug + core::fmt::Display, const N: usize>(
    what: &'static str,
    v: &SVector<f64, N>,
) -> Result<(), StepError<E>> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(StepError::NonFinite { what, index }),
        None => Ok(()),
    }
}
