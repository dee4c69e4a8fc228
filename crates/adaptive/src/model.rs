//! The one thing the adaptive law needs from a model: a regressor.

use nalgebra::{SMatrix, SVector};

/// A rigid-body model whose inverse dynamics is linear in `P` parameters, over
/// `N` generalized coordinates (the paper's (6) and (16)):
///
/// `D(q) q_ddot_r + C(q, q_dot) q_dot_r + G(q) = Y(q, q_dot, q_dot_r, q_ddot_r) theta`.
///
/// The Stewart platform's ten inertial parameters implement it (see the
/// `platform` module with feature-free `stewart-kin`); a 1-DOF mass in the
/// tests does too. Implementations must not allocate, and must report bad input
/// (a singular pose, a NaN) as an error rather than panic.
pub trait LinearInParameters<const N: usize, const P: usize> {
    /// Why a regressor could not be formed.
    type Error: core::fmt::Debug + core::fmt::Display;

    /// Write `Y(q, q_dot, q_dot_r, q_ddot_r)` into `y` (`N x P`), such that
    /// `y * theta = D(q) q_ddot_r + C(q, q_dot) q_dot_r + G(q)`: every entry
    /// (`y` holds the previous regressor on entry, not zeros).
    fn regressor(
        &self,
        q: &SVector<f64, N>,
        q_dot: &SVector<f64, N>,
        q_dot_r: &SVector<f64, N>,
        q_ddot_r: &SVector<f64, N>,
        y: &mut SMatrix<f64, N, P>,
    ) -> Result<(), Self::Error>;
}
