//! Rigid-body dynamics of the platform in Euler coordinates (4), (6):
//! `D(q) q_ddot + C(q, q_dot) q_dot + G(q) = Q`, with `Q = (J L)^T f`, and the
//! regressor `Y` with `Y theta = D q_ddot_r + C(q, q_dot) q_dot_r + G`.
//!
//! The derivation is in `docs/kinematics.md`. In short: the body twist in {P},
//! `nu = [R^T d_dot; R^T omega] = L_P(q) q_dot` with
//! `L_P = blockdiag(R^T, R^T T)`, sees the constant spatial inertia
//! `M_P(theta)` about the platform origin; Kirchhoff's equations
//! `M_P nu_dot + C_nu(nu) nu = w` with the skew-symmetric
//! `C_nu(nu) = -[[0, [p]x], [[p]x, [h]x]]`, `[p; h] = M_P nu`, projected by
//! `L_P^T` give `D = L_P^T M_P L_P`,
//! `C = L_P^T M_P L_P_dot + L_P^T C_nu(L_P q_dot) L_P` (so `D_dot - 2C` is
//! skew-symmetric), and `G = -L_P^T w_gravity`.

use nalgebra::{Matrix3, SMatrix, Vector3};
use num_traits::Float;

use crate::pose::{Trig, skew};
use crate::{InertialParams, MIN_COS_PITCH, Matrix6, Pose, Regressor, Vector6};

/// Why forward dynamics could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// NaN or infinity in an input.
    #[error("{what} contains NaN or infinity")]
    NonFinite {
        /// Which input: "pose", "velocity", "generalized force".
        what: &'static str,
    },
    /// Pitch at +-90 deg: `T` is singular and so is `D = L^T M L`.
    #[error("pitch {pitch_rad:.6} rad is at the Euler-angle singularity: D(q) is not invertible")]
    EulerSingularity {
        /// The pitch, radians.
        pitch_rad: f64,
    },
    /// `D(q)` is not positive definite (non-physical inertial parameters, or
    /// too close to the Euler singularity for the factorisation).
    #[error("the mass matrix D(q) is not positive definite (check the inertial parameters)")]
    MassMatrixNotPositiveDefinite,
}

/// Pose-dependent quantities shared by D, C, G and Y.
struct Frame {
    /// `R` (base_from_platform rotation).
    r: Matrix3<f64>,
    /// `S = R^T T`: body angular velocity from Euler rates.
    s: Matrix3<f64>,
    trig: Trig,
}

impl Frame {
    fn new(q: &Pose) -> Self {
        let trig = q.trig();
        let r = trig.rotation();
        let s = r.tr_mul(&trig.t_matrix());
        Self { r, s, trig }
    }

    /// `L_P = blockdiag(R^T, R^T T)`.
    fn l_p(&self) -> Matrix6 {
        let mut l = Matrix6::zeros();
        l.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&self.r.transpose());
        l.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.s);
        l
    }

    /// Body angular velocity `omega_P = R^T T eta_dot`.
    fn omega_p(&self, q_dot: &Vector6) -> Vector3<f64> {
        self.s * q_dot.fixed_rows::<3>(3)
    }

    /// `L_P_dot = blockdiag(-[w]x R^T, -[w]x R^T T + R^T T_dot)`, `w = omega_P`.
    fn l_p_dot(&self, q_dot: &Vector6) -> Matrix6 {
        let wx = skew(&self.omega_p(q_dot));
        let t_dot = self.trig.t_dot(q_dot[4], q_dot[5]);
        let mut l = Matrix6::zeros();
        l.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-wx * self.r.transpose()));
        l.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(-wx * self.s + self.r.tr_mul(&t_dot)));
        l
    }

    /// Gravity acceleration in {P} axes: `R^T [0, 0, -g]`.
    fn gravity_p(&self, gravity_m_s2: f64) -> Vector3<f64> {
        self.r.transpose() * Vector3::new(0.0, 0.0, -gravity_m_s2)
    }

    /// Body-frame reference twist `u = L_P q_dot_r` and acceleration
    /// `a = L_P q_ddot_r + L_P_dot q_dot_r` (`L_P_dot` at the actual `q_dot`).
    fn reference_motion(
        &self,
        q_dot: &Vector6,
        q_dot_r: &Vector6,
        q_ddot_r: &Vector6,
    ) -> BodyMotion {
        let w = self.omega_p(q_dot);
        let v = self.r.tr_mul(&q_dot.fixed_rows::<3>(0).into_owned());
        let eta_dot_r: Vector3<f64> = q_dot_r.fixed_rows::<3>(3).into_owned();
        let u_v = self.r.tr_mul(&q_dot_r.fixed_rows::<3>(0).into_owned());
        let u_w = self.s * eta_dot_r;
        let t_dot = self.trig.t_dot(q_dot[4], q_dot[5]);
        let a_v = self.r.tr_mul(&q_ddot_r.fixed_rows::<3>(0).into_owned()) - w.cross(&u_v);
        let a_w = self.s * q_ddot_r.fixed_rows::<3>(3) - w.cross(&u_w)
            + self.r.tr_mul(&(t_dot * eta_dot_r));
        BodyMotion {
            v,
            w,
            u_v,
            u_w,
            a_v,
            a_w,
        }
    }
}

/// Actual body twist `[v; w]`, reference twist `[u_v; u_w]`, reference
/// acceleration `[a_v; a_w]`, all in {P} axes.
struct BodyMotion {
    v: Vector3<f64>,
    w: Vector3<f64>,
    u_v: Vector3<f64>,
    u_w: Vector3<f64>,
    a_v: Vector3<f64>,
    a_w: Vector3<f64>,
}

/// `-[[0, [p]x], [[p]x, [h]x]]` with `[p; h] = M_P nu`: the skew-symmetric
/// Coriolis matrix of the body twist (Kirchhoff's equations).
fn coriolis_body(m_p: &Matrix6, nu: &Vector6) -> Matrix6 {
    let ph = m_p * nu;
    let px = skew(&ph.fixed_rows::<3>(0).into_owned());
    let hx = skew(&ph.fixed_rows::<3>(3).into_owned());
    let mut c = Matrix6::zeros();
    c.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-px));
    c.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-px));
    c.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-hx));
    c
}

/// The platform and its payload as one rigid body: inertial parameters `theta`
/// and gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// The ten inertial parameters, about the platform origin in {P}.
    pub params: InertialParams,
    /// Gravitational acceleration along -z of {B}, m/s^2.
    pub gravity_m_s2: f64,
}

impl RigidBody {
    /// A rigid body with these parameters under this gravity.
    pub fn new(params: InertialParams, gravity_m_s2: f64) -> Self {
        Self {
            params,
            gravity_m_s2,
        }
    }

    /// Gravity wrench on the body, about the platform origin, in {P}:
    /// `[m g_P; m c x g_P]`.
    fn gravity_wrench_p(&self, frame: &Frame) -> Vector6 {
        let g_p = frame.gravity_p(self.gravity_m_s2);
        let f = g_p * self.params.mass_kg();
        let n = self.params.first_moment_kg_m().cross(&g_p);
        Vector6::new(f.x, f.y, f.z, n.x, n.y, n.z)
    }

    /// The mass matrix `D(q) = L^T M L` (symmetric, positive definite away from
    /// pitch +-90 deg for a physical body).
    pub fn mass_matrix(&self, q: &Pose) -> Matrix6 {
        let frame = Frame::new(q);
        let l = frame.l_p();
        let m = self.params.spatial_inertia_platform();
        l.tr_mul(&(m * l))
    }

    /// The Coriolis/centripetal matrix `C(q, q_dot)`, chosen so that
    /// `D_dot - 2 C` is skew-symmetric (property (i) under (13)).
    pub fn coriolis_matrix(&self, q: &Pose, q_dot: &Vector6) -> Matrix6 {
        let frame = Frame::new(q);
        let l = frame.l_p();
        let l_dot = frame.l_p_dot(q_dot);
        let m = self.params.spatial_inertia_platform();
        let c_nu = coriolis_body(&m, &(l * q_dot));
        l.tr_mul(&(m * l_dot + c_nu * l))
    }

    /// The gravity vector `G(q)`: the generalized force the legs must supply to
    /// hold the body still (`G = dV/dq`, `V = m g (z + (R c)_z)`).
    pub fn gravity_vector(&self, q: &Pose) -> Vector6 {
        let frame = Frame::new(q);
        -frame.l_p().tr_mul(&self.gravity_wrench_p(&frame))
    }

    /// Inverse dynamics: the generalized force `Q = D q_ddot + C q_dot + G`
    /// that produces `q_ddot` at `(q, q_dot)`.
    pub fn inverse_dynamics(&self, q: &Pose, q_dot: &Vector6, q_ddot: &Vector6) -> Vector6 {
        self.reference_force(q, q_dot, q_dot, q_ddot)
    }

    /// `D(q) q_ddot_r + C(q, q_dot) q_dot_r + G(q)` computed directly (equal to
    /// `Y(q, q_dot, q_dot_r, q_ddot_r) theta`, (6) and (16)), without forming
    /// the matrices.
    pub fn reference_force(
        &self,
        q: &Pose,
        q_dot: &Vector6,
        q_dot_r: &Vector6,
        q_ddot_r: &Vector6,
    ) -> Vector6 {
        let frame = Frame::new(q);
        let l = frame.l_p();
        let m = self.params.spatial_inertia_platform();
        let nu = l * q_dot;
        let a = l * q_ddot_r + frame.l_p_dot(q_dot) * q_dot_r;
        let w = m * a + coriolis_body(&m, &nu) * (l * q_dot_r) - self.gravity_wrench_p(&frame);
        l.tr_mul(&w)
    }

    /// Forward dynamics: `q_ddot = D^-1 (Q - C q_dot - G)` for the generalized
    /// force `Q` (e.g. `(J L)^T f` from leg forces `f`, (4)), by Cholesky.
    ///
    /// Errors instead of panicking: NaN/infinity in an input, the Euler
    /// singularity (`|cos(pitch)| <` [`MIN_COS_PITCH`]) or a `D` that is not
    /// positive definite.
    pub fn forward_dynamics(
        &self,
        q: &Pose,
        q_dot: &Vector6,
        generalized_force: &Vector6,
    ) -> Result<Vector6, DynamicsError> {
        if !q.is_finite() {
            return Err(DynamicsError::NonFinite { what: "pose" });
        }
        if !q_dot.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite { what: "velocity" });
        }
        if !generalized_force.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite {
                what: "generalized force",
            });
        }
        if Float::abs(Float::cos(q.pitch_rad)) < MIN_COS_PITCH {
            return Err(DynamicsError::EulerSingularity {
                pitch_rad: q.pitch_rad,
            });
        }
        let bias = self.inverse_dynamics(q, q_dot, &Vector6::zeros());
        let chol = self
            .mass_matrix(q)
            .cholesky()
            .ok_or(DynamicsError::MassMatrixNotPositiveDefinite)?;
        let q_ddot = chol.solve(&(generalized_force - bias));
        if q_ddot.iter().all(|v| v.is_finite()) {
            Ok(q_ddot)
        } else {
            Err(DynamicsError::MassMatrixNotPositiveDefinite)
        }
    }

    /// Kinetic energy `q_dot^T D q_dot / 2`, joules.
    pub fn kinetic_energy_j(&self, q: &Pose, q_dot: &Vector6) -> f64 {
        0.5 * q_dot.dot(&(self.mass_matrix(q) * q_dot))
    }

    /// Gravitational potential energy `m g (z + (R c)_z)`, joules (zero at z = 0).
    pub fn potential_energy_j(&self, q: &Pose) -> f64 {
        let r = q.rotation_base_from_platform();
        let s_b = r * self.params.first_moment_kg_m();
        self.gravity_m_s2 * (self.params.mass_kg() * q.position_m.z + s_b.z)
    }
}

/// The product `a b` of two skew-symmetric matrices over their non-zero
/// entries (off the diagonal): `(a b)_ij` is `a_ik b_kj` for the one `k`
/// apart from `i` and `j` when `i != j`, and the two terms `k != i` in
/// increasing `k` on the diagonal, so the result is nalgebra's dense product
/// to the bit (the dropped terms are zeros).
fn skew_product(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    let mut c = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            c[(i, j)] = if i == j {
                let (k1, k2) = ((i + 1) % 3, (i + 2) % 3);
                let (k1, k2) = (k1.min(k2), k1.max(k2));
                a[(i, k1)] * b[(k1, j)] + a[(i, k2)] * b[(k2, j)]
            } else {
                let k = 3 - i - j;
                a[(i, k)] * b[(k, j)]
            };
        }
    }
    c
}

/// `K(a) + [u]x K(w)`, with `K(w)` the 3x6 map `I w = K(w) [Ixx, Ixy,
/// Ixz, Iyy, Iyz, Izz]`, written out over the non-zero entries of `K(w)`
/// (the products `[u]x K(w)` in nalgebra's order, the column sums left to
/// right, so the result is the dense product's to the bit).
fn inertia_terms(a: &Vector3<f64>, uwx: &Matrix3<f64>, w: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
    let mut out = SMatrix::<f64, 3, 6>::zeros();
    for i in 0..3 {
        let (m0, m1, m2) = (uwx[(i, 0)], uwx[(i, 1)], uwx[(i, 2)]);
        // Row i of K(a): a.x at column i, then a.y, a.z where K's row has them.
        let ka = match i {
            0 => [a.x, a.y, a.z, 0.0, 0.0, 0.0],
            1 => [0.0, a.x, 0.0, a.y, a.z, 0.0],
            _ => [0.0, 0.0, a.x, 0.0, a.y, a.z],
        };
        let p = [
            m0 * w.x,
            m0 * w.y + m1 * w.x,
            m0 * w.z + m2 * w.x,
            m1 * w.y,
            m1 * w.z + m2 * w.y,
            m2 * w.z,
        ];
        for j in 0..6 {
            out[(i, j)] = ka[j] + p[j];
        }
    }
    out
}

/// The regressor `Y(q, q_dot, q_dot_r, q_ddot_r)` (6x10) of (6), (14)-(16):
/// `Y theta = D(q) q_ddot_r + C(q, q_dot) q_dot_r + G(q)` for every
/// `theta = [m, m cx, m cy, m cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`
/// ([`InertialParams`]), with the same `C` as [`RigidBody::coriolis_matrix`],
/// so that the Slotine-Li law `tau_d = Y theta_hat - K_D s` and its adaptation
/// `theta_hat_dot = -Gamma Y^T s` see exactly this model.
///
/// No allocation; about 0.2 us. Inputs are not checked: NaN in gives NaN out.
pub fn regressor(
    q: &Pose,
    q_dot: &Vector6,
    q_dot_r: &Vector6,
    q_ddot_r: &Vector6,
    gravity_m_s2: f64,
) -> Regressor {
    let mut y = Regressor::zeros();
    regressor_into(q, q_dot, q_dot_r, q_ddot_r, gravity_m_s2, &mut y);
    y
}

/// [`regressor`] written into `y` (every entry), without a result moved.
pub fn regressor_into(
    q: &Pose,
    q_dot: &Vector6,
    q_dot_r: &Vector6,
    q_ddot_r: &Vector6,
    gravity_m_s2: f64,
    y: &mut Regressor,
) {
    let frame = Frame::new(q);
    let BodyMotion {
        v,
        w,
        u_v,
        u_w,
        a_v,
        a_w,
    } = frame.reference_motion(q_dot, q_dot_r, q_ddot_r);
    let g_p = frame.gravity_p(gravity_m_s2);

    // W (6x10) in {P}: W theta = M_P a + C_nu(nu) u - w_gravity.
    let uwx = skew(&u_w);
    let uvx = skew(&u_v);
    let wx = skew(&w);
    let top_m = a_v + u_w.cross(&v) - g_p;
    let bottom_m = u_v.cross(&v);
    let top_s = skew(&a_w) + skew_product(&uwx, &wx);
    let bottom_s =
        -skew(&a_v) + skew_product(&uvx, &wx) - skew_product(&uwx, &skew(&v)) + skew(&g_p);
    let bottom_i = inertia_terms(&a_w, &uwx, &w);

    // Y = L_P^T W = [R W_top; T^T R W_bottom] = [R W_top; S^T W_bottom].
    let r = &frame.r;
    let st = frame.s.transpose();
    r.mul_to(&top_m, &mut y.fixed_view_mut::<3, 1>(0, 0));
    st.mul_to(&bottom_m, &mut y.fixed_view_mut::<3, 1>(3, 0));
    r.mul_to(&top_s, &mut y.fixed_view_mut::<3, 3>(0, 1));
    st.mul_to(&bottom_s, &mut y.fixed_view_mut::<3, 3>(3, 1));
    y.fixed_view_mut::<3, 6>(0, 4).fill(0.0);
    st.mul_to(&bottom_i, &mut y.fixed_view_mut::<3, 6>(3, 4));
}

#[cfg(test)]
mod tests {
    use super::{inertia_terms, skew, skew_product};
    use crate::test_stream::stream;
    use nalgebra::{SMatrix, Vector3};

    /// `K(w)` as the dense 3x6 matrix the sparse forms stand for.
    fn k(w: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
        SMatrix::<f64, 3, 6>::new(
            w.x, w.y, w.z, 0.0, 0.0, 0.0, //
            0.0, w.x, 0.0, w.y, w.z, 0.0, //
            0.0, 0.0, w.x, 0.0, w.y, w.z,
        )
    }

    #[test]
    fn sparse_products_equal_nalgebras_dense_ones_to_the_bit() {
        let mut rnd = stream(11);
        for case in 0..1000 {
            // Scales over many binades, so that rounding differs between orders.
            let scale = 10f64.powi((case % 13) - 6);
            let mut v = || Vector3::new(rnd() * scale, rnd(), rnd() / scale);
            let (a, b, u, w) = (v(), v(), v(), v());
            let (sa, sb, su) = (skew(&a), skew(&b), skew(&u));
            assert_eq!(skew_product(&sa, &sb), sa * sb, "case {case}");
            assert_eq!(
                inertia_terms(&a, &su, &w),
                k(&a) + su * k(&w),
                "case {case}"
            );
        }
    }
}
