//! The platform pose `q = [x, y, z, psi, theta, phi]` and the matrices that follow
//! from it: the rotation `base_from_platform`, the Euler-rate map `T` and
//! `L = blockdiag(I3, T)`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use num_traits::Float;

use crate::{Matrix6, Vector6};

/// Pose of the platform frame {P} in the base frame {B} (docs/design.md section 1).
///
/// `q = [x, y, z, psi, theta, phi]`: the translation of the {P} origin in {B}, then
/// roll `psi` about x, pitch `theta` about y and yaw `phi` about z, composed as
/// `R = Rz(phi) * Ry(theta) * Rx(psi)`. The order of the fields of
/// [`Pose::to_vector`] is the order of the generalized coordinates used everywhere
/// in this crate (rates and accelerations are [`Vector6`] in the same order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position of the platform origin in {B}, metres: `[x, y, z]`.
    pub position_m: Vector3<f64>,
    /// Roll `psi`, rotation about the x axis, radians.
    pub roll_rad: f64,
    /// Pitch `theta`, rotation about the y axis, radians.
    pub pitch_rad: f64,
    /// Yaw `phi`, rotation about the z axis, radians.
    pub yaw_rad: f64,
}

impl Pose {
    /// A pose from its six coordinates: metres and radians.
    pub fn new(x_m: f64, y_m: f64, z_m: f64, roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Self {
        Self {
            position_m: Vector3::new(x_m, y_m, z_m),
            roll_rad,
            pitch_rad,
            yaw_rad,
        }
    }

    /// The pose whose generalized coordinates are `q = [x, y, z, psi, theta, phi]`.
    pub fn from_vector(q: &Vector6) -> Self {
        Self::new(q[0], q[1], q[2], q[3], q[4], q[5])
    }

    /// The generalized coordinates `q = [x, y, z, psi, theta, phi]` (m, rad).
    pub fn to_vector(&self) -> Vector6 {
        Vector6::new(
            self.position_m.x,
            self.position_m.y,
            self.position_m.z,
            self.roll_rad,
            self.pitch_rad,
            self.yaw_rad,
        )
    }

    /// The pose moved by `dq` in generalized coordinates (`q + dq`).
    pub fn offset(&self, dq: &Vector6) -> Self {
        Self::from_vector(&(self.to_vector() + dq))
    }

    /// True when all six coordinates are finite (no NaN, no infinity).
    pub fn is_finite(&self) -> bool {
        self.position_m.iter().all(|v| v.is_finite())
            && self.roll_rad.is_finite()
            && self.pitch_rad.is_finite()
            && self.yaw_rad.is_finite()
    }

    /// Sines and cosines of the three angles, computed once.
    pub(crate) fn trig(&self) -> Trig {
        let (s_psi, c_psi) = Float::sin_cos(self.roll_rad);
        let (s_theta, c_theta) = Float::sin_cos(self.pitch_rad);
        let (s_phi, c_phi) = Float::sin_cos(self.yaw_rad);
        Trig {
            s_psi,
            c_psi,
            s_theta,
            c_theta,
            s_phi,
            c_phi,
        }
    }

    /// The rotation `R = Rz(phi) Ry(theta) Rx(psi)` of `base_from_platform`:
    /// a direction `v` expressed in {P} is `R v` in {B}.
    pub fn rotation_base_from_platform(&self) -> Matrix3<f64> {
        self.trig().rotation()
    }

    /// The rigid transform `base_from_platform`: a point `p` in {P} is
    /// `base_from_platform() * p` in {B} (`R p + d`).
    pub fn base_from_platform(&self) -> Isometry3<f64> {
        let rotation = Rotation3::from_matrix_unchecked(self.rotation_base_from_platform());
        Isometry3::from_parts(
            Translation3::from(self.position_m),
            UnitQuaternion::from_rotation_matrix(&rotation),
        )
    }

    /// The paper's `T(theta, phi)`: angular velocity in {B} from Euler rates,
    /// `omega = T [psi_dot, theta_dot, phi_dot]` (section 2.2, below (4)).
    /// Singular where `cos(theta) = 0` (pitch +-90 deg).
    pub fn euler_rate_matrix(&self) -> Matrix3<f64> {
        self.trig().t_matrix()
    }

    /// `T_dot`, the time derivative of [`Pose::euler_rate_matrix`] when the pose
    /// moves at `q_dot` (only the pitch and yaw rates enter).
    pub fn euler_rate_matrix_dot(&self, q_dot: &Vector6) -> Matrix3<f64> {
        self.trig().t_dot(q_dot[4], q_dot[5])
    }

    /// The paper's `L = blockdiag(I3, T)`: maps `q_dot` to the twist `[v; omega]`
    /// of the platform origin, both in {B} (section 2.2, below (4)).
    pub fn l_matrix(&self) -> Matrix6 {
        let mut l = Matrix6::identity();
        l.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&self.euler_rate_matrix());
        l
    }
}

/// Sines and cosines of roll `psi`, pitch `theta`, yaw `phi`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Trig {
    pub s_psi: f64,
    pub c_psi: f64,
    pub s_theta: f64,
    pub c_theta: f64,
    pub s_phi: f64,
    pub c_phi: f64,
}

impl Trig {
    /// `R = Rz(phi) Ry(theta) Rx(psi)`.
    pub fn rotation(&self) -> Matrix3<f64> {
        let Trig {
            s_psi: sp,
            c_psi: cp,
            s_theta: st,
            c_theta: ct,
            s_phi: sf,
            c_phi: cf,
        } = *self;
        Matrix3::new(
            cf * ct,
            cf * st * sp - sf * cp,
            cf * st * cp + sf * sp,
            sf * ct,
            sf * st * sp + cf * cp,
            sf * st * cp - cf * sp,
            -st,
            ct * sp,
            ct * cp,
        )
    }

    /// `(sin theta, cos theta, sin phi, cos phi)`: what `T` and `T_dot` use.
    fn pitch_yaw(&self) -> (f64, f64, f64, f64) {
        (self.s_theta, self.c_theta, self.s_phi, self.c_phi)
    }

    /// `T(theta, phi)`: its columns are the x axis after yaw and pitch, the y axis
    /// after yaw, and the z axis, all in {B}.
    pub fn t_matrix(&self) -> Matrix3<f64> {
        let (st, ct, sf, cf) = self.pitch_yaw();
        Matrix3::new(ct * cf, -sf, 0.0, ct * sf, cf, 0.0, -st, 0.0, 1.0)
    }

    /// `T_dot` for the Euler rates `theta_dot`, `phi_dot`.
    pub fn t_dot(&self, theta_dot: f64, phi_dot: f64) -> Matrix3<f64> {
        let (st, ct, sf, cf) = self.pitch_yaw();
        Matrix3::new(
            -st * cf * theta_dot - ct * sf * phi_dot,
            -cf * phi_dot,
            0.0,
            -st * sf * theta_dot + ct * cf * phi_dot,
            -sf * phi_dot,
            0.0,
            -ct * theta_dot,
            0.0,
            0.0,
        )
    }
}

/// The skew-symmetric cross-product matrix `[v]x`, with `[v]x w = v x w`.
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_matches_nalgebra_euler_and_is_orthonormal() {
        let pose = Pose::new(0.1, -0.2, 1.1, 0.3, -0.4, 1.2);
        let r = pose.rotation_base_from_platform();
        let reference = Rotation3::from_euler_angles(0.3, -0.4, 1.2);
        assert!((r - reference.matrix()).norm() < 1e-15);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
        assert!((r.determinant() - 1.0).abs() < 1e-14);
        let p = Vector3::new(0.3, 0.2, -0.1);
        let via_iso = pose.base_from_platform() * nalgebra::Point3::from(p);
        assert!((via_iso.coords - (r * p + pose.position_m)).norm() < 1e-14);
    }

    #[test]
    fn t_maps_euler_rates_to_angular_velocity() {
        // omega from R_dot R^T by central differences must equal T * eta_dot.
        let q = Vector6::new(0.0, 0.0, 1.0, 0.4, -0.7, 2.1);
        let eta_dot = Vector3::new(0.3, -1.1, 0.8);
        let mut rate = Vector6::zeros();
        rate.fixed_rows_mut::<3>(3).copy_from(&eta_dot);
        let h = 1e-6;
        let rp = Pose::from_vector(&(q + rate * h)).rotation_base_from_platform();
        let rm = Pose::from_vector(&(q - rate * h)).rotation_base_from_platform();
        let r = Pose::from_vector(&q).rotation_base_from_platform();
        let w = (rp - rm) / (2.0 * h) * r.transpose();
        let omega_fd = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
        let omega = Pose::from_vector(&q).euler_rate_matrix() * eta_dot;
        assert!((omega - omega_fd).norm() < 1e-8, "{omega} vs {omega_fd}");
    }

    #[test]
    fn t_dot_matches_finite_differences() {
        let q = Vector6::new(0.0, 0.0, 1.0, 0.4, -0.7, 2.1);
        let rate = Vector6::new(0.0, 0.0, 0.0, 0.3, -1.1, 0.8);
        let h = 1e-6;
        let tp = Pose::from_vector(&(q + rate * h)).euler_rate_matrix();
        let tm = Pose::from_vector(&(q - rate * h)).euler_rate_matrix();
        let fd = (tp - tm) / (2.0 * h);
        let analytic = Pose::from_vector(&q).euler_rate_matrix_dot(&rate);
        assert!((fd - analytic).norm() < 1e-8);
    }
}
