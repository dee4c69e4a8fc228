//! The controllers' settings as plain data (no_std). `configs/controller.toml`
//! fills them through [`crate::config`] (feature `std`).

use adaptive::{AdaptiveGains, InertialBounds, RegressorSource};

/// Where the controller's leg force measurement comes from (docs/design.md section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "std", derive(serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "lowercase"))]
pub enum ForceSource {
    /// The Hall current sensor on the driver board, `F = k (i - i0)` (the paper).
    Hall,
    /// Chamber pressure transducers, `F = A1 P1 - A2 P2` (rigs that have them).
    Pressure,
}

impl ForceSource {
    /// The optional rig channels this force source reads: a loop checks
    /// them against the rig's [`hal_traits::LegSensors::capabilities`] once,
    /// at start-up.
    pub const fn required_channels(self) -> hal_traits::Capabilities {
        hal_traits::Capabilities {
            chamber_pressures: matches!(self, ForceSource::Pressure),
            ..hal_traits::Capabilities::NONE
        }
    }
}

/// The velocity estimator applied to the forward-kinematics pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "std", derive(serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "kebab-case"))]
pub enum VelocityFilter {
    /// Critically damped alpha-beta tracker (type 2).
    AlphaBeta,
    /// Critically damped alpha-beta-gamma tracker (type 3).
    AlphaBetaGamma,
}

/// State estimation: forward kinematics and velocity filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorSettings {
    /// Forward-kinematics tolerance on every leg-length residual, m (at least
    /// `1e-13`; see [`stewart_kin::FkOptions`]).
    pub fk_tolerance_m: f64,
    /// Forward-kinematics iteration cap (Jacobian evaluations).
    pub fk_max_iterations: usize,
    /// Which tracker.
    pub velocity_filter: VelocityFilter,
    /// Its bandwidth, rad/s.
    pub velocity_bandwidth_rad_s: f64,
}

impl EstimatorSettings {
    /// The forward-kinematics options these settings ask for.
    pub fn fk_options(&self) -> stewart_kin::FkOptions {
        stewart_kin::FkOptions {
            tolerance_m: self.fk_tolerance_m,
            max_iterations: u32::try_from(self.fk_max_iterations).unwrap_or(u32::MAX),
        }
    }
}

/// Which leg velocity the actuator law uses to compensate the motion term
/// `gamma1 f0(s_dot)` (docs/design.md 4.3, trap (a)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionVelocity {
    /// The estimated (measured) leg velocity: exact cancellation if the model is
    /// exact, a velocity feedback of gain near one if it is not.
    Measured,
    /// The desired leg velocity: a feed-forward, no feedback path.
    Desired,
    /// The Slotine-Li reference velocity mapped to the legs,
    /// `J L q_dot_r = J L (q_dot_d - Lambda e)`: the feed-forward plus a
    /// position feedback into the flow command (the classic hydraulic position
    /// servo), no velocity feedback.
    Reference,
    /// `w * measured + (1 - w) * desired`, `w` in `[0, 1]`.
    Blend(f64),
}

/// Which valve flow gain the controllers' nominal model uses (`[actuator]
/// valve_model`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "std", derive(serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "lowercase"))]
pub enum ValveModel {
    /// The datasheet's (times the model error's flow-gain factor): the
    /// paper's setting.
    #[default]
    Datasheet,
    /// Each leg's and direction's identified gain from the calibration
    /// file's `[valve]` section (`cargo xtask tune identify`, `afc-rig`):
    /// the model error's flow-gain factor no longer applies.
    Identified,
}

/// The actuator loop per leg (docs/design.md 4.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorSettings {
    /// `a` of Theorem 2: force error decay rate, 1/s.
    pub force_gain_per_s: f64,
    /// The velocity used in `f0`.
    pub motion_velocity: MotionVelocity,
    /// Include `F_d_dot` (backward difference of the desired leg force).
    pub force_rate_feedforward: bool,
    /// Estimate each leg's valve flow gain online (a variant; `None` or not
    /// `enabled` = the paper's nominal `Kq`; see [`crate::FlowGainEstimator`]).
    pub flow_gain: Option<crate::FlowGainSettings>,
    /// Datasheet or identified valve flow gains.
    pub valve_model: ValveModel,
    /// `a` for the adaptive baseline alone (`ControllerKind::Adaptive`), 1/s;
    /// `None` = `force_gain_per_s`. Without the fuzzy term, which holds the
    /// AFC's force loop at a high `a`, the baseline's discrete force loop
    /// can be past its limit there: `docs/controller.md`, "Slow, large
    /// motion".
    pub adaptive_force_gain_per_s: Option<f64>,
    /// `b` of the force error's filter `(e_k + b e_(k-1)) / (1 + b)`
    /// ([`crate::ForceErrorFir`]), in `[0, 1]`; `0` = none (the paper's
    /// law). It lowers the force loop's gain at the Nyquist frequency, where
    /// the discrete loop reaches its limit first, with little phase lag at
    /// the platform's modes: `docs/controller.md`, "A smooth ride".
    pub force_error_smoothing: f64,
    /// A biquad `[b0, b1, b2, a1, a2]` on the force error after
    /// `force_error_smoothing` ([`crate::Biquad`]; `None` = none).
    pub force_error_biquad: Option<[f64; 5]>,
    /// A biquad on the legs' mean force error only (the common mode, the
    /// heave direction near home): `e - mean(e) + BQ(mean(e))`, after
    /// `force_error_biquad` (`None` = none).
    pub force_error_common_biquad: Option<[f64; 5]>,
    /// A biquad on each leg's command `u_a + u_f` before the valve's
    /// saturation (`None` = none).
    pub command_biquad: Option<[f64; 5]>,
}

impl ActuatorSettings {
    /// The settings the adaptive baseline runs on: these, with its own force
    /// gain where one is given.
    pub fn for_adaptive_baseline(&self) -> Self {
        Self {
            force_gain_per_s: self
                .adaptive_force_gain_per_s
                .unwrap_or(self.force_gain_per_s),
            ..*self
        }
    }
}

/// The fuzzy correction `u_f = k_f F_i sat(sigma_i / sigma_ref)` (docs/design.md 4.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuzzyTermSettings {
    /// `k_f`, volts at full fuzzy output and saturated `sigma`.
    pub gain_v: f64,
    /// `lambda_f` of `sigma = e_pos + lambda_f e_vel`, seconds.
    pub lambda_f_s: f64,
    /// `sigma_ref`, m.
    pub sigma_ref_m: f64,
    /// Corner of a first-order low-pass on `u_f` (per leg, before it is
    /// added to `u_a`), Hz; `0` = none (the paper's `u_f`). It keeps the
    /// broadband part of the fuzzy term (LVDT noise times the fuzzy term's
    /// position gain, and the tuner's switching) off the valves:
    /// `docs/controller.md`, "A smooth ride". With the gain
    /// reading (`afc-gain`) it filters the equivalent correction
    /// `(G - 1) u_a`, so the command is `u_a + LP((G - 1) u_a)`, not `G u_a`.
    pub lowpass_hz: f64,
    /// Corner of a second first-order section after the first, Hz; `0` =
    /// none (`[fuzzy] lowpass_second_hz`).
    pub lowpass_second_hz: f64,
    /// The fraction `r` of the unfiltered `u_f` added back to the filtered
    /// one, `r u_f + (1 - r) LP(u_f)` (`[fuzzy] lowpass_passthrough`, in
    /// `[0, 1]`, `0` = the low-pass alone): with one section a lag
    /// compensator, its zero at `lowpass_hz / r`, less phase lag at the
    /// position loop's crossover, a gain `r` far above the corner.
    pub lowpass_passthrough: f64,
    /// A biquad `[b0, b1, b2, a1, a2]` on `u_f` after the low-pass
    /// sections and the pass-through (`[fuzzy] biquad`; `None` = none).
    pub biquad: Option<[f64; 5]>,
}

/// The gain reading of the fuzzy output (`afc-gain`, the paper's Section 5:
/// "the predicted modified control signal ... within the neighborhood of
/// 1"): `u = G u_a` with `G = 1 + c (hi - 1)` for `c >= 0` and
/// `G = 1 + c (1 - lo)` for `c < 0`, `c = F_i sat(sigma_i / sigma_ref)
/// sign(u_a)` (the same 45 rules and `sigma` as [`FuzzyTermSettings`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuzzyGainSettings {
    /// `(lo, hi)`: the gain interval, `0 < lo <= 1 <= hi`.
    pub gain_range: (f64, f64),
}

/// Sirouspour and Salcudean's adaptive backstepping force loop
/// (`backstepping`; `docs/controller.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BacksteppingSettings {
    /// Force error decay rate `a` of `z_dot = -a z - k_z (J L s)_i`, 1/s.
    pub force_gain_per_s: f64,
    /// `k_z` (the weight of the force error in the Lyapunov function, N/m)
    /// as a fraction of the nominal hydraulic stiffness at mid-stroke,
    /// `beta (A1^2/V1 + A2^2/V2)`.
    pub coupling_fraction: f64,
    /// Adaptation gains of the two hydraulic scales `(beta, beta Kq)` over
    /// their nominal values, 1/J.
    pub adaptation_gain_per_j: [f64; 2],
    /// Bounds `(lo, hi)` of both scales (projection).
    pub scale_bounds: (f64, f64),
    /// Leakage `sigma` of the sigma-modification `rho_hat_dot = Gamma Phi z
    /// / k_z - sigma (rho_hat - 1)`, 1/s (0: the plain gradient law).
    pub leakage_per_s: f64,
}

/// Per-leg PID on leg length with velocity feed-forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidSettings {
    /// Proportional gain, V/m.
    pub kp_v_per_m: f64,
    /// Integral gain, V/(m s).
    pub ki_v_per_m_s: f64,
    /// Derivative gain (on the velocity error), V s/m.
    pub kd_v_s_per_m: f64,
    /// Scale on the nominal velocity feed-forward `A1 l_dot_d / (Kq sqrt(dp))`
    /// (1 = the nominal model's, 0 = none).
    pub velocity_feedforward: f64,
    /// Clamp on the integral term's contribution, V.
    pub integral_limit_v: f64,
}

/// "20 % model error" (docs/design.md section 5): the controller's initial inertial
/// estimate and its nominal actuator parameters are off the plant's by
/// `1 + sign * fraction`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelError {
    /// The fraction, e.g. 0.2.
    pub fraction: f64,
    /// Sign applied to the ten inertial parameters (each sign is 1, -1, or 0
    /// for no error on that parameter).
    pub inertial_sign: f64,
    /// Sign applied to the bulk modulus.
    pub bulk_modulus_sign: f64,
    /// Sign applied to the valve flow gain `Kq`.
    pub flow_gain_sign: f64,
}

impl ModelError {
    /// No model error.
    pub const NONE: ModelError = ModelError {
        fraction: 0.0,
        inertial_sign: 1.0,
        bulk_modulus_sign: 1.0,
        flow_gain_sign: 1.0,
    };

    /// The same signs with another fraction.
    pub fn with_fraction(self, fraction: f64) -> Self {
        Self { fraction, ..self }
    }

    /// Factor on the inertial parameters.
    pub fn inertial_factor(&self) -> f64 {
        1.0 + self.inertial_sign * self.fraction
    }
    /// Factor on the bulk modulus.
    pub fn bulk_modulus_factor(&self) -> f64 {
        1.0 + self.bulk_modulus_sign * self.fraction
    }
    /// Factor on the flow gain.
    pub fn flow_gain_factor(&self) -> f64 {
        1.0 + self.flow_gain_sign * self.fraction
    }
}

/// The adaptive law's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveSettings {
    /// `Lambda`, `K_D`, `Gamma`, dead zone.
    pub gains: AdaptiveGains<6, 10>,
    /// Projection set.
    pub bounds: InertialBounds,
    /// Where the regressor is evaluated: at the estimate (the paper's (14),
    /// the default) or at the reference (Sadegh-Horowitz; see
    /// `docs/controller.md`, "Parameter drift").
    pub regressor: RegressorSource,
    /// The window of [`RegressorSource::Desired`] (`|e|`, m and rad mixed),
    /// also when `regressor` is the estimate (for switching variants).
    pub regressor_window: f64,
}

/// `regressor_window` when the config does not give one: 10 mm (or 10 mrad).
pub const DEFAULT_REGRESSOR_WINDOW: f64 = 0.01;

/// Everything in `configs/controller.toml`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerSettings {
    /// Leg force measurement.
    pub force_source: ForceSource,
    /// Forward kinematics and velocity filter.
    pub estimator: EstimatorSettings,
    /// Slotine-Li.
    pub adaptive: AdaptiveSettings,
    /// Actuator loop.
    pub actuator: ActuatorSettings,
    /// Fuzzy correction.
    pub fuzzy: FuzzyTermSettings,
    /// PID.
    pub pid: PidSettings,
    /// The gain reading of the fuzzy output (`afc-gain`).
    pub fuzzy_gain: FuzzyGainSettings,
    /// The backstepping controller.
    pub backstepping: BacksteppingSettings,
    /// Model error.
    pub model_error: ModelError,
}
