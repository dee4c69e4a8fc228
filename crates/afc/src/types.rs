//! Data that flows through one control period.

use hal_traits::{LEGS, ValveCommand};
use nalgebra::SVector;
use stewart_kin::{Lu6, Matrix6, Vector6};

use crate::settings::ForceSource;

/// What the controller knows about the plant at one sample (from the LVDTs and
/// the force channel only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// `q_hat`: forward kinematics of the calibrated leg lengths (docs/design.md 4.1).
    pub q: Vector6,
    /// `q_dot_hat`: the velocity filter's output.
    pub q_dot: Vector6,
    /// Calibrated leg lengths `y = a x + b`, m.
    pub leg_length_m: Vector6,
    /// Leg rates `J L q_dot_hat`, m/s.
    pub leg_rate_mps: Vector6,
    /// Measured leg forces, N (Hall or pressures, per the force source).
    pub leg_force_n: Vector6,
    /// Measured chamber pressures `(P1, P2)` per leg, Pa, with the pressure
    /// force source.
    pub pressures_pa: Option<[(f64, f64); LEGS]>,
    /// `J L` at `q_hat`.
    pub jl: Matrix6,
    /// The LU factors of `jl` (set with it by the estimator): the leg forces
    /// `(J L)^-T tau` solve with them, no factorisation of their own.
    pub jl_lu: Lu6,
    /// Iterations (Jacobian evaluations) the forward kinematics took.
    pub fk_iterations: usize,
    /// Largest leg-length residual of the forward-kinematics solution, m.
    pub fk_residual_m: f64,
}

impl Default for Estimate {
    fn default() -> Self {
        Self {
            q: Vector6::zeros(),
            q_dot: Vector6::zeros(),
            leg_length_m: Vector6::zeros(),
            leg_rate_mps: Vector6::zeros(),
            leg_force_n: Vector6::zeros(),
            pressures_pa: None,
            jl: Matrix6::identity(),
            jl_lu: Lu6::default(),
            fk_iterations: 0,
            fk_residual_m: 0.0,
        }
    }
}

/// The desired motion at one sample, in pose and in leg coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceSample {
    /// `q_d`.
    pub q: Vector6,
    /// `q_dot_d`.
    pub q_dot: Vector6,
    /// `q_ddot_d`.
    pub q_ddot: Vector6,
    /// Desired leg lengths (inverse kinematics of `q_d`), m.
    pub leg_length_m: Vector6,
    /// Desired leg rates `J L q_dot_d`, m/s.
    pub leg_rate_mps: Vector6,
}

/// Which controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ControllerKind {
    /// The paper's adaptive fuzzy controller: Section 4 Steps 1-9.
    Afc,
    /// The paper's baseline: the same without the fuzzy term.
    Adaptive,
    /// Per-leg PID on leg length with velocity feed-forward.
    Pid,
    /// The AFC with the gain reading of the fuzzy output (Section 5):
    /// `u = G u_a`, `G` near 1, from the same 45 rules.
    AfcGain,
    /// Sirouspour and Salcudean's adaptive backstepping (IEEE T-RA 17(2),
    /// 2001): needs the chamber pressures.
    Backstepping,
}

impl ControllerKind {
    /// Every controller, in the order reports list them.
    pub const ALL: [ControllerKind; 5] = [
        ControllerKind::Afc,
        ControllerKind::Adaptive,
        ControllerKind::Pid,
        ControllerKind::AfcGain,
        ControllerKind::Backstepping,
    ];

    /// Lower-case name (`afc`, `adaptive`, `pid`, `afc-gain`, `backstepping`).
    pub fn name(&self) -> &'static str {
        match self {
            ControllerKind::Afc => "afc",
            ControllerKind::Adaptive => "adaptive",
            ControllerKind::Pid => "pid",
            ControllerKind::AfcGain => "afc-gain",
            ControllerKind::Backstepping => "backstepping",
        }
    }

    /// Whether this controller needs the twelve chamber pressures
    /// (`SensorFrame::chamber_pa`, `hal_traits`) every period: a rig without
    /// `[chamber_pressure]` transducers must refuse it at start-up. Such a
    /// controller also takes its leg force from the pressures
    /// ([`ControllerKind::force_source`]).
    pub fn needs_chamber_pressures(&self) -> bool {
        matches!(self, ControllerKind::Backstepping)
    }

    /// The force source this controller runs on, given the configured one:
    /// [`ForceSource::Pressure`] for a controller that needs the chamber
    /// pressures, the configured source otherwise.
    pub fn force_source(&self, configured: ForceSource) -> ForceSource {
        if self.needs_chamber_pressures() {
            ForceSource::Pressure
        } else {
            configured
        }
    }

    /// Parse a lower-case name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

impl core::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a controller produced in one period, with its internals for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// `u` before the +-10 V clamp (what the law asked for), V.
    pub requested_v: [f64; LEGS],
    /// `u = sat_10V(...)`: what goes to the valves.
    pub command: ValveCommand,
    /// Legs whose command was clamped or whose nominal inversion saturated.
    pub saturated: [bool; LEGS],
    /// Actuator-law command `u_a`, V (adaptive, afc; the PID's full command).
    pub u_a_v: [f64; LEGS],
    /// Fuzzy correction `u_f`, V (afc only).
    pub u_f_v: [f64; LEGS],
    /// Fuzzy magnitude `F_i` in `[0, 1]` (afc only).
    pub fuzzy_magnitude: [f64; LEGS],
    /// Desired generalized force `tau_d`.
    pub tau_d: Vector6,
    /// Desired leg forces `F_d = (J L)^-T tau_d`, N.
    pub force_desired_n: Vector6,
    /// Inertial estimate `theta_hat` after this period's update.
    pub theta_hat: SVector<f64, 10>,
    /// Whether the estimate was updated this period.
    pub adapted: bool,
    /// Flow-gain estimate `Kq / Kq_nominal` per leg (1 when not estimated).
    pub flow_gain_scale: [f64; LEGS],
}

impl Default for ControlOutput {
    fn default() -> Self {
        Self {
            requested_v: [0.0; LEGS],
            command: ValveCommand::NULL,
            saturated: [false; LEGS],
            u_a_v: [0.0; LEGS],
            u_f_v: [0.0; LEGS],
            fuzzy_magnitude: [0.0; LEGS],
            tau_d: Vector6::zeros(),
            force_desired_n: Vector6::zeros(),
            theta_hat: SVector::zeros(),
            adapted: false,
            flow_gain_scale: [1.0; LEGS],
        }
    }
}

/// Why a control step failed. The loop's reaction is always the same: valves
/// to null, enable off, and the error handed up.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// The kinematics refused a pose (singular, out of stroke, NaN).
    #[error("kinematics: {0}")]
    Kinematics(#[from] stewart_kin::KinError),
    /// A calibrated leg length is NaN or infinite: the LVDT channel or its
    /// calibration is broken. The feedback cannot be trusted: hold.
    #[error("leg {} length is not finite (LVDT or its calibration)", .leg + 1)]
    NonFiniteLegLength {
        /// The first such leg, 0-based.
        leg: usize,
    },
    /// The measured leg lengths fit no pose of the platform (the forward
    /// kinematics stalled with a residual, two legs cannot both have their
    /// lengths, or a length is not positive): at least one LVDT, its wiring
    /// or its calibration is wrong, or the platform is not the configured
    /// one. The feedback cannot be trusted: hold, do not retry.
    #[error("the measured leg lengths fit no pose (worst misfit on leg {}): {cause}", .leg + 1)]
    NoPose {
        /// Where to look first, 0-based: the leg with the largest residual at
        /// the best fit, or the first leg of an impossible pair. A hint, not a
        /// diagnosis: the best fit spreads one bad length over its
        /// neighbours (with leg 2 read 1 m long, the largest misfit was on
        /// leg 1).
        leg: usize,
        /// The forward kinematics' own account (names both legs of an
        /// impossible pair, and the residual).
        cause: stewart_kin::FkError,
    },
    /// Forward kinematics reached its iteration cap while still improving:
    /// a numerical failure on lengths that may well be valid (e.g. a jump
    /// from the warm start larger than the cap allows). Hold; a cold start
    /// ([`crate::StateEstimator::reset`] to a known pose) may recover.
    #[error(
        "forward kinematics did not converge in {iterations} iterations (leg residual {residual_m:.3e} m, tolerance {tolerance_m:.1e} m)"
    )]
    ForwardKinematics {
        /// Iterations spent.
        iterations: usize,
        /// Largest leg-length residual reached, m.
        residual_m: f64,
        /// The tolerance asked for, m.
        tolerance_m: f64,
    },
    /// The estimator itself is unusable (forward-kinematics options refused,
    /// or a non-finite warm start given to [`crate::StateEstimator::reset`]):
    /// a configuration or program fault, not the plant.
    #[error("state estimator: {cause}")]
    EstimatorState {
        /// The forward kinematics' refusal.
        cause: stewart_kin::FkError,
    },
    /// The adaptive law refused its input.
    #[error("adaptive law: {0}")]
    Adaptive(#[from] adaptive::StepError<stewart_kin::KinError>),
    /// The fuzzy tuner refused its input.
    #[error("fuzzy tuner: {0}")]
    Fuzzy(#[from] fuzzy::FuzzyError),
    /// The controller needs the chamber pressures and the estimate has none:
    /// run it with [`ControllerKind::force_source`] (the loop then reads the
    /// pressures), on a rig with `[chamber_pressure]` transducers.
    #[error(
        "the {controller} controller needs the chamber pressures and none were read (a rig with chamber pressure transducers, force source \"pressure\")"
    )]
    MissingPressures {
        /// The controller's name.
        controller: &'static str,
    },
    /// A motion source's sample was refused (not finite, out of the
    /// workspace or its margin, outside the source's time range).
    #[error("reference: {0}")]
    Motion(#[from] motion::MotionError),
    /// The shaper refused a target (not finite).
    #[error("reference shaping: {0}")]
    Shaping(#[from] motion::ShapeError),
    /// A computed command was not finite.
    #[error("valve command for leg {} is not finite", .leg + 1)]
    NonFiniteCommand {
        /// The leg, 0-based.
        leg: usize,
    },
}
