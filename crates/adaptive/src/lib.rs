//! # adaptive: the Slotine-Li controller (11)-(15) over any model linear in its parameters
//!
//! The paper's Theorem 1 as a discrete-time controller:
//!
//! - [`LinearInParameters`]: the model, through its regressor `Y` of (6)/(16),
//!   for `N` coordinates and `P` parameters (const generics, fixed-size
//!   `SMatrix`, no heap);
//! - [`SlotineLi`]: `e = q_hat - q_d` (11), `q_dot_r = q_dot_d - Lambda e` (12),
//!   `s = q_dot_hat - q_dot_r` (13), `tau_d = Y theta_hat - K_D s` (14), and the
//!   adaptation `theta_hat_dot = -Gamma Y^T s` (15) discretised at the control
//!   period, projected after every update onto a [`Projection`]'s set
//!   ([`BoxBounds`], or [`InertialBounds`] for rigid bodies: mass > 0, inertia
//!   positive definite), with a pause input for saturated actuators (no wind-up),
//!   and the regressor at the estimate (the paper) or at the reference
//!   ([`RegressorSource::Desired`], Sadegh-Horowitz, immune to noise pumping);
//! - [`PlatformModel`]: the Stewart platform's rigid body through the
//!   `stewart-kin` regressor (ten inertial parameters);
//! - [`AlphaBeta`]: the velocity estimate from position samples only (the paper
//!   measures only LVDT displacement), a critically damped alpha-beta tracker.
//!
//! Gains come from the caller (the `afc` crate reads them from
//! `configs/controller.toml`); this crate does no I/O and builds `no_std`.
//!
//! ```
//! use adaptive::{AdaptiveGains, BoxBounds, LinearInParameters, Reference, SlotineLi, StateEstimate};
//! use nalgebra::{SMatrix, SVector, Vector1, Vector2};
//!
//! /// A mass on a line with a constant load: m x_ddot + w = u, theta = [m, w].
//! struct Mass;
//! impl LinearInParameters<1, 2> for Mass {
//!     type Error = core::convert::Infallible;
//!     fn regressor(&self, _q: &Vector1<f64>, _qd: &Vector1<f64>, _qd_r: &Vector1<f64>,
//!                  qdd_r: &Vector1<f64>, y: &mut SMatrix<f64, 1, 2>) -> Result<(), Self::Error> {
//!         *y = SMatrix::<f64, 1, 2>::new(qdd_r[0], 1.0);
//!         Ok(())
//!     }
//! }
//!
//! let gains = AdaptiveGains {
//!     lambda_per_s: Vector1::new(10.0),
//!     kd: Vector1::new(50.0),
//!     gamma: Vector2::new(1.0, 10.0),
//!     adaptation_deadzone: 0.0,
//! };
//! let bounds = BoxBounds::new(Vector2::new(0.1, -100.0), Vector2::new(10.0, 100.0)).unwrap();
//! let mut ctl = SlotineLi::new(gains, 0.01, Vector2::new(1.0, 0.0), &bounds).unwrap();
//! let state = StateEstimate { q: Vector1::new(0.01), q_dot: Vector1::new(0.0) };
//! let reference = Reference { q: Vector1::zeros(), q_dot: Vector1::zeros(), q_ddot: Vector1::zeros() };
//! let out = ctl.step(&Mass, &bounds, &state, &reference, false).unwrap();
//! // Ahead of the reference: the law pushes back.
//! assert!(out.tau_d[0] < 0.0);
//! assert!(bounds.lower()[0] <= ctl.theta_hat()[0]);
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod model;
mod platform;
mod projection;
mod slotine_li;
mod velocity;

pub use model::LinearInParameters;
pub use platform::PlatformModel;
pub use projection::{BoxBounds, INERTIAL_PARAMS, InertialBounds, Projection};
pub use slotine_li::{
    AdaptiveGains, AdaptiveOutput, Reference, RegressorSource, SlotineLi, StateEstimate, StepError,
};
pub use velocity::{AlphaBeta, AlphaBetaGamma, velocity_response};

/// Errors in setting up the adaptive controller, its bounds or its filter.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AdaptiveError {
    /// A gain is not positive (or not finite).
    #[error("gain {gain}[{index}] = {value} must be positive and finite")]
    BadGain {
        /// Which gain (`lambda`, `kd`, `gamma`, `adaptation_deadzone`).
        gain: &'static str,
        /// Its component.
        index: usize,
        /// The value refused.
        value: f64,
    },
    /// The control period is not positive and finite.
    #[error("control period {period_s} s must be positive and finite")]
    BadPeriod {
        /// The value refused.
        period_s: f64,
    },
    /// A parameter's lower bound exceeds its upper bound (or one is NaN).
    #[error("parameter {index}: lower bound {lower} is above upper bound {upper}")]
    BoundsInverted {
        /// The parameter's index.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// Bounds that cannot hold a physically consistent rigid body.
    #[error("parameter {index}: {reason}")]
    Inconsistent {
        /// The parameter's index.
        index: usize,
        /// Why.
        reason: &'static str,
    },
    /// The velocity filter's bandwidth is unusable at this period.
    #[error(
        "velocity filter bandwidth {bandwidth_rad_s} rad/s at period {period_s} s: need 0 < bandwidth * period < 2"
    )]
    BadFilterBandwidth {
        /// The bandwidth refused, rad/s.
        bandwidth_rad_s: f64,
        /// The period, s.
        period_s: f64,
    },
}
