//! # stewart-kin: Stewart platform kinematics and rigid-body dynamics
//!
//! The geometry and mechanics of a six-legged Stewart platform, in the
//! conventions of docs/design.md (section 1) and the paper's equations:
//!
//! - [`Geometry`]: base joints `b_i`, platform joints `p_i`, leg stroke, home pose;
//!   from `configs/geometry.toml` (`Geometry::load`, feature `std`) or built and
//!   validated in code ([`Geometry::new`], [`Geometry::from_circles`]);
//! - [`Pose`] `q = [x, y, z, psi, theta, phi]`, with `base_from_platform`,
//!   `R = Rz(phi) Ry(theta) Rx(psi)`, the paper's `T` and `L`;
//! - inverse kinematics (1) ([`Geometry::inverse_kinematics`]) with a
//!   reachability check that names the leg out of stroke and by how much;
//! - the Jacobian `J` (2)-(3) and `J L` ([`LegState::jacobian`],
//!   [`LegState::jacobian_l`]), the condition number and a singular-pose error;
//! - forward kinematics by Newton-Raphson with the analytic `J L`, warm-started
//!   ([`Geometry::forward_kinematics`], [`FkOptions`]), with distinct errors for
//!   non-convergence, legs that describe no pose and NaN input ([`FkError`]);
//! - rigid-body dynamics in Euler coordinates (4) ([`RigidBody`]): `D(q)`,
//!   `C(q, q_dot)` with `D_dot - 2C` skew-symmetric, `G(q)`, forward and inverse
//!   dynamics, and the regressor `Y(q, q_dot, q_dot_r, q_ddot_r)` of (6), (16)
//!   ([`regressor`]) for the ten inertial parameters ([`InertialParams`]);
//!
//! Everything here is `no_std` (build with `--no-default-features`), allocates
//! nothing and does not panic on bad input: NaN, legs out of stroke and singular
//! poses come back as errors ([`KinError`]).
//!
//! ```
//! # #[cfg(feature = "std")] {
//! use stewart_kin::{FkOptions, Geometry, Pose};
//!
//! let toml = r#"
//! [base]
//! radius_m = 0.80
//! pair_centres_deg = [0.0, 120.0, 240.0]
//! pair_half_spread_deg = 10.0
//! [platform]
//! radius_m = 0.50
//! pair_centres_deg = [60.0, 180.0, 300.0]
//! pair_half_spread_deg = 10.0
//! [legs]
//! min_length_m = 1.00
//! max_length_m = 1.60
//! max_condition_number = 1000.0
//! [home]
//! position_m = [0.0, 0.0, 1.17]
//! attitude_deg = [0.0, 0.0, 0.0]
//! "#;
//! let geometry = Geometry::from_toml_str(toml, "example.toml").unwrap();
//!
//! // Inverse kinematics (1): at home every leg is 1.283 m long.
//! let legs = geometry.inverse_kinematics_in_stroke(&geometry.home()).unwrap();
//! assert!((legs.lengths_m[0] - 1.28299).abs() < 1e-5);
//!
//! // Leg rates from pose rates through J L: heave at 0.1 m/s.
//! let jl = legs.jacobian_l();
//! let q_dot = stewart_kin::Vector6::new(0.0, 0.0, 0.1, 0.0, 0.0, 0.0);
//! let l_dot = jl * q_dot;
//! assert!((l_dot[3] - 0.1 * 1.17 / legs.lengths_m[3]).abs() < 1e-12);
//!
//! // A pose out of reach names the leg and the amount.
//! let too_high = Pose::new(0.0, 0.0, 1.60, 0.0, 0.0, 0.0);
//! let err = geometry.inverse_kinematics_in_stroke(&too_high).unwrap_err();
//! assert!(err.to_string().contains("mm too long"));
//!
//! // Forward kinematics recovers a pose from its six leg lengths.
//! let pose = Pose::new(0.03, -0.02, 1.25, 0.05, -0.04, 0.1);
//! let lengths = geometry.leg_lengths(&pose).unwrap();
//! let fk = geometry
//!     .forward_kinematics(&lengths, &geometry.home(), &FkOptions::default())
//!     .unwrap();
//! assert!((fk.pose.to_vector() - pose.to_vector()).amax() < 1e-9);
//! # }
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(feature = "std")]
extern crate std;

#[cfg(feature = "std")]
mod config;
mod dynamics;
mod fk;
mod geometry;
mod inertia;
mod kinematics;
mod lu;
mod pose;
#[cfg(test)]
mod test_stream;

#[cfg(feature = "std")]
pub use config::{ConfigError, PlatformConfig, STANDARD_GRAVITY_M_S2};
pub use dynamics::{DynamicsError, RigidBody, regressor, regressor_into};
pub use fk::{FkError, FkOptions, FkSolution, FkStats, FkWarmStart};
pub use geometry::{
    COINCIDENT_JOINT_TOLERANCE_M, Geometry, GeometryError, JointCircle, JointSet, LegStroke,
    Pairing, pair_platform_joints,
};
pub use inertia::{InertiaError, InertialParams, PARAM_NAMES};
pub use kinematics::{
    KinError, LegState, MIN_COS_PITCH, check_stroke, condition_number, leg_forces_from_factored,
    leg_forces_from_generalized, out_of_stroke_m,
};
pub use lu::Lu6;
pub use pose::Pose;

/// Number of legs.
pub const LEGS: usize = 6;

/// A 6-vector of `f64`: generalized coordinates, rates, forces, leg lengths.
pub type Vector6 = nalgebra::SVector<f64, 6>;
/// A 6x6 matrix of `f64`: `J`, `J L`, `D`, `C`, spatial inertia.
pub type Matrix6 = nalgebra::SMatrix<f64, 6, 6>;
/// The ten inertial parameters `theta` as a vector.
pub type ParamVector = nalgebra::SVector<f64, 10>;
/// The regressor `Y` (6x10) of (6).
pub type Regressor = nalgebra::SMatrix<f64, 6, 10>;
