//! Inverse kinematics (1), the Jacobian (2)-(3), `J L`, conditioning and
//! reachability.

use nalgebra::{Matrix3, Vector3};
use num_traits::Float;

use crate::{Geometry, LEGS, Lu6, Matrix6, Pose, Vector6};

/// `|cos(pitch)|` below which the Euler-rate map `T` counts as singular
/// (pitch within about 0.57 deg of +-90 deg).
pub const MIN_COS_PITCH: f64 = 1e-2;

/// Why a pose (or a set of leg lengths) cannot be used. Leg numbers are 0-based
/// in the fields and 1-based in the messages.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum KinError {
    /// NaN or infinity in an input.
    #[error("{what} contains NaN or infinity")]
    NonFinite {
        /// Which input: "pose", "leg lengths", "generalized force", ...
        what: &'static str,
    },
    /// A leg's two joints coincide at this pose, so it has no direction.
    #[error("leg {} has zero length at this pose: its joints coincide", .leg + 1)]
    DegenerateLeg {
        /// 0-based leg index.
        leg: usize,
    },
    /// A leg is outside its stroke; the leg reported is the one furthest out.
    #[error(
        "leg {} is {:.2} mm too {}: length {:.5} m, stroke {:.3} m to {:.3} m",
        .leg + 1,
        1e3 * out_of_stroke_m(*.length_m, *.min_length_m, *.max_length_m).abs(),
        if *.length_m > *.max_length_m { "long" } else { "short" },
        .length_m, .min_length_m, .max_length_m
    )]
    OutOfStroke {
        /// 0-based leg index.
        leg: usize,
        /// The leg's length at this pose, metres.
        length_m: f64,
        /// Shortest allowed length, metres.
        min_length_m: f64,
        /// Longest allowed length, metres.
        max_length_m: f64,
    },
    /// The leg Jacobian `J` is (nearly) singular: the legs cannot resist some
    /// platform motion (or drive it).
    #[error(
        "near a singular configuration: condition number of J is {condition:.3e} (limit {limit:.3e})"
    )]
    Singular {
        /// 2-norm condition number of `J` (infinite if not computable).
        condition: f64,
        /// The geometry's limit.
        limit: f64,
    },
    /// Pitch at +-90 deg: `T`, hence `L` and `J L`, is not invertible.
    #[error(
        "pitch {pitch_rad:.6} rad is at the Euler-angle singularity (|cos(pitch)| < {MIN_COS_PITCH}): T and J L are not invertible"
    )]
    EulerSingularity {
        /// The pitch, radians.
        pitch_rad: f64,
    },
}

/// Signed amount by which `length_m` is outside `[min, max]` (positive: too
/// long; negative: too short; zero: inside).
pub fn out_of_stroke_m(length_m: f64, min_length_m: f64, max_length_m: f64) -> f64 {
    if length_m > max_length_m {
        length_m - max_length_m
    } else if length_m < min_length_m {
        length_m - min_length_m
    } else {
        0.0
    }
}

/// The legs at one pose: inverse kinematics (1), `l_i = R p_i + d - b_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegState {
    /// Leg vectors `l_i` in {B}, from base joint to platform joint, metres.
    pub vectors_m: [Vector3<f64>; LEGS],
    /// Leg lengths `|l_i|`, metres.
    pub lengths_m: Vector6,
    /// Unit vectors `n_i = l_i / |l_i|` in {B}.
    pub unit_vectors: [Vector3<f64>; LEGS],
    /// Platform joints rotated into {B} axes, `R p_i`, metres (their position
    /// relative to the platform origin).
    pub joint_arms_m: [Vector3<f64>; LEGS],
    /// `T(theta, phi)` at this pose (kept for `J L`).
    pub euler_rate_matrix: Matrix3<f64>,
}

impl Default for LegState {
    /// All zeros: a buffer for [`Geometry::inverse_kinematics_into`].
    fn default() -> Self {
        Self {
            vectors_m: [Vector3::zeros(); LEGS],
            lengths_m: Vector6::zeros(),
            unit_vectors: [Vector3::zeros(); LEGS],
            joint_arms_m: [Vector3::zeros(); LEGS],
            euler_rate_matrix: Matrix3::zeros(),
        }
    }
}

impl LegState {
    /// The Jacobian `J` of (2)-(3): `l_dot = J [v; omega]`, with the twist of the
    /// platform origin in {B}. Row `i` is `[n_i^T, ((R p_i) x n_i)^T]`.
    pub fn jacobian(&self) -> Matrix6 {
        let mut j = Matrix6::zeros();
        for i in 0..LEGS {
            let n = self.unit_vectors[i];
            let m = self.joint_arms_m[i].cross(&n);
            for k in 0..3 {
                j[(i, k)] = n[k];
                j[(i, 3 + k)] = m[k];
            }
        }
        j
    }

    /// `J L`: leg rates from Euler-coordinate rates, `l_dot = J L q_dot`; its
    /// transpose maps leg forces to generalized forces, `Q = (J L)^T f` (4).
    pub fn jacobian_l(&self) -> Matrix6 {
        let mut jl = Matrix6::zeros();
        self.jacobian_l_into(&mut jl);
        jl
    }

    /// [`LegState::jacobian_l`] written into `jl` (every entry; no copy of
    /// a result).
    #[inline]
    pub fn jacobian_l_into(&self, jl: &mut Matrix6) {
        let t = &self.euler_rate_matrix;
        for i in 0..LEGS {
            let n = self.unit_vectors[i];
            let m = self.joint_arms_m[i].cross(&n);
            // (m^T T)_k = sum_r m_r T_rk
            let mt = t.tr_mul(&m);
            for k in 0..3 {
                jl[(i, k)] = n[k];
                jl[(i, 3 + k)] = mt[k];
            }
        }
    }

    /// The leg furthest outside `stroke`, or `Ok` if all six are inside.
    pub fn check_stroke(&self, stroke: &crate::LegStroke) -> Result<(), KinError> {
        check_stroke(&self.lengths_m, stroke)
    }
}

/// Checks six leg lengths against the stroke; reports the leg furthest out.
pub fn check_stroke(lengths_m: &Vector6, stroke: &crate::LegStroke) -> Result<(), KinError> {
    if !lengths_m.iter().all(|l| l.is_finite()) {
        return Err(KinError::NonFinite {
            what: "leg lengths",
        });
    }
    let mut worst: Option<(usize, f64)> = None;
    for (leg, &l) in lengths_m.iter().enumerate() {
        let out = out_of_stroke_m(l, stroke.min_length_m, stroke.max_length_m).abs();
        if out > 0.0 && worst.is_none_or(|(_, w)| out > w) {
            worst = Some((leg, out));
        }
    }
    match worst {
        None => Ok(()),
        Some((leg, _)) => Err(KinError::OutOfStroke {
            leg,
            length_m: lengths_m[leg],
            min_length_m: stroke.min_length_m,
            max_length_m: stroke.max_length_m,
        }),
    }
}

/// 2-norm condition number `sigma_max / sigma_min` of a 6x6 matrix (by SVD);
/// infinite when the matrix is singular or the SVD does not converge.
///
/// Note the units of `J`: its first three columns are dimensionless and the
/// last three are metres, so the figure depends on the length unit; it is used
/// here as a relative measure against the geometry's limit.
pub fn condition_number(m: &Matrix6) -> f64 {
    if !m.iter().all(|v| v.is_finite()) {
        return f64::INFINITY;
    }
    match m.try_svd(false, false, f64::EPSILON, 200) {
        Some(svd) => {
            let s = svd.singular_values;
            let max = s.max();
            let min = s.min();
            if min > 0.0 { max / min } else { f64::INFINITY }
        }
        None => f64::INFINITY,
    }
}

/// Leg forces `f` that produce the generalized force `tau`: solves
/// `(J L)^T f = tau` (the inverse of (4)) by LU with partial pivoting.
pub fn leg_forces_from_generalized(jl: &Matrix6, tau: &Vector6) -> Result<Vector6, KinError> {
    leg_forces_from_factored(&Lu6::new(jl), tau)
}

/// [`leg_forces_from_generalized`] from the LU factors of `J L` made
/// elsewhere (the estimator's, shared with forward kinematics' next step).
pub fn leg_forces_from_factored(jl_lu: &Lu6, tau: &Vector6) -> Result<Vector6, KinError> {
    if !tau.iter().all(|v| v.is_finite()) {
        return Err(KinError::NonFinite {
            what: "generalized force",
        });
    }
    jl_lu.solve_transpose(tau).ok_or(KinError::Singular {
        condition: f64::INFINITY,
        limit: f64::INFINITY,
    })
}

impl Geometry {
    /// Inverse kinematics (1) at `pose`: leg vectors, lengths and unit vectors.
    /// Does not check the stroke (see [`Geometry::inverse_kinematics_in_stroke`]).
    ///
    /// Errors: [`KinError::NonFinite`] for NaN/infinity in the pose,
    /// [`KinError::DegenerateLeg`] if a leg has zero length.
    pub fn inverse_kinematics(&self, pose: &Pose) -> Result<LegState, KinError> {
        let mut state = LegState::default();
        self.inverse_kinematics_into(pose, &mut state)?;
        Ok(state)
    }

    /// [`Geometry::inverse_kinematics`] writing into `out` (no copy of the
    /// result; `out` is left partly written on error).
    pub fn inverse_kinematics_into(&self, pose: &Pose, out: &mut LegState) -> Result<(), KinError> {
        if !pose.is_finite() {
            return Err(KinError::NonFinite { what: "pose" });
        }
        let trig = pose.trig();
        let r = trig.rotation();
        out.euler_rate_matrix = trig.t_matrix();
        for i in 0..LEGS {
            let arm = r * self.platform_joints_m[i];
            let l = arm + pose.position_m - self.base_joints_m[i];
            let len = Float::sqrt(l.norm_squared());
            if len <= f64::MIN_POSITIVE {
                return Err(KinError::DegenerateLeg { leg: i });
            }
            out.joint_arms_m[i] = arm;
            out.vectors_m[i] = l;
            out.lengths_m[i] = len;
            out.unit_vectors[i] = l / len;
        }
        Ok(())
    }

    /// Leg lengths only, metres (inverse kinematics without the rest).
    pub fn leg_lengths(&self, pose: &Pose) -> Result<Vector6, KinError> {
        self.inverse_kinematics(pose).map(|s| s.lengths_m)
    }

    /// Inverse kinematics plus the reachability check: a leg outside the stroke
    /// gives [`KinError::OutOfStroke`] naming the leg furthest out and by how much.
    pub fn inverse_kinematics_in_stroke(&self, pose: &Pose) -> Result<LegState, KinError> {
        let state = self.inverse_kinematics(pose)?;
        state.check_stroke(&self.stroke)?;
        Ok(state)
    }

    /// Checks six leg lengths against this geometry's stroke.
    pub fn check_stroke(&self, lengths_m: &Vector6) -> Result<(), KinError> {
        check_stroke(lengths_m, &self.stroke)
    }

    /// Singularity check at a pose whose legs are `legs`: the Euler-rate
    /// singularity ([`KinError::EulerSingularity`], `|cos(pitch)| <`
    /// [`MIN_COS_PITCH`]) and the leg Jacobian's condition number against
    /// [`Geometry::max_condition_number`] ([`KinError::Singular`]). Returns the
    /// condition number of `J` when the pose is usable. Uses an SVD (about a
    /// microsecond): meant for planning and supervision, not every control step.
    pub fn check_singularity(&self, pose: &Pose, legs: &LegState) -> Result<f64, KinError> {
        if !pose.is_finite() {
            return Err(KinError::NonFinite { what: "pose" });
        }
        if Float::abs(Float::cos(pose.pitch_rad)) < MIN_COS_PITCH {
            return Err(KinError::EulerSingularity {
                pitch_rad: pose.pitch_rad,
            });
        }
        let condition = condition_number(&legs.jacobian());
        if condition.is_finite() && condition <= self.max_condition_number {
            Ok(condition)
        } else {
            Err(KinError::Singular {
                condition,
                limit: self.max_condition_number,
            })
        }
    }

    /// Everything a planner asks of a pose: inverse kinematics, inside the
    /// stroke, not singular. Returns the legs and the condition number of `J`.
    pub fn check_pose(&self, pose: &Pose) -> Result<(LegState, f64), KinError> {
        let legs = self.inverse_kinematics_in_stroke(pose)?;
        let condition = self.check_singularity(pose, &legs)?;
        Ok((legs, condition))
    }
}
