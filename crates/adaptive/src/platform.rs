//! The Stewart platform's rigid body as a [`LinearInParameters`] model: the
//! `stewart-kin` regressor `Y(q, q_dot, q_dot_r, q_ddot_r)` (6x10) of (6)/(16)
//! over the ten inertial parameters
//! `theta = [m, m cx, m cy, m cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`.

use nalgebra::{SMatrix, SVector};
use stewart_kin::{KinError, MIN_COS_PITCH, Pose};

use crate::LinearInParameters;

/// The platform and payload, known up to their inertial parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatformModel {
    /// Gravity along -z of {B}, m/s^2.
    pub gravity_m_s2: f64,
}

impl LinearInParameters<6, 10> for PlatformModel {
    type Error = KinError;

    fn regressor(
        &self,
        q: &SVector<f64, 6>,
        q_dot: &SVector<f64, 6>,
        q_dot_r: &SVector<f64, 6>,
        q_ddot_r: &SVector<f64, 6>,
        y: &mut SMatrix<f64, 6, 10>,
    ) -> Result<(), KinError> {
        let pose = Pose::from_vector(q);
        if !pose.is_finite() {
            return Err(KinError::NonFinite { what: "pose" });
        }
        if num_traits::Float::abs(num_traits::Float::cos(pose.pitch_rad)) < MIN_COS_PITCH {
            return Err(KinError::EulerSingularity {
                pitch_rad: pose.pitch_rad,
            });
        }
        stewart_kin::regressor_into(&pose, q_dot, q_dot_r, q_ddot_r, self.gravity_m_s2, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stewart_kin::{InertialParams, RigidBody};

    #[test]
    fn regressor_times_theta_is_the_inverse_dynamics() {
        let theta = SVector::<f64, 10>::from_column_slice(&[
            200.0, 1.0, -2.0, 3.0, 12.5, 0.1, -0.2, 12.5, 0.3, 25.0,
        ]);
        let body = RigidBody::new(InertialParams::from_vector(theta), 9.81);
        let q = SVector::<f64, 6>::new(0.01, -0.02, 1.2, 0.05, -0.03, 0.1);
        let qd = SVector::<f64, 6>::new(0.1, 0.2, -0.1, 0.3, -0.2, 0.1);
        let qdd = SVector::<f64, 6>::new(1.0, -0.5, 2.0, 0.3, 0.1, -0.4);
        let mut y = SMatrix::zeros();
        PlatformModel { gravity_m_s2: 9.81 }
            .regressor(&q, &qd, &qd, &qdd, &mut y)
            .unwrap();
        let tau = body.inverse_dynamics(&Pose::from_vector(&q), &qd, &qdd);
        assert!((y * theta - tau).amax() < 1e-9 * tau.amax());
    }

    #[test]
    fn singular_pitch_is_an_error() {
        let q = SVector::<f64, 6>::new(0.0, 0.0, 1.2, 0.0, core::f64::consts::FRAC_PI_2, 0.0);
        let z = SVector::<f64, 6>::zeros();
        let mut y = SMatrix::zeros();
        let e = PlatformModel { gravity_m_s2: 9.81 }.regressor(&q, &z, &z, &z, &mut y);
        assert!(matches!(e, Err(KinError::EulerSingularity { .. })));
    }
}
