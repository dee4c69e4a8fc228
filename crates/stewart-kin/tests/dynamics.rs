//! Rigid-body dynamics checked against physics: symmetry and positive
//! definiteness of D, the skew property of D_dot - 2C (D_dot by finite
//! differences), the regressor identity, an independent Newton-Euler model in
//! {B}, energy (kinetic energy from body velocities, G as the gradient of the
//! potential, conservation in free flight), statics, and bad input.

use nalgebra::{Matrix3, Rotation3, Vector3};
use proptest::prelude::*;
use stewart_kin::{
    DynamicsError, Geometry, InertialParams, LEGS, Matrix6, ParamVector, PlatformConfig, Pose,
    RigidBody, Vector6, leg_forces_from_generalized, regressor,
};

const CONFIG: &str = include_str!("../../../configs/geometry.toml");
const G: f64 = 9.80665;

fn pose_strategy() -> impl Strategy<Value = Pose> {
    (
        -0.12..0.12f64,
        -0.12..0.12f64,
        1.0..1.35f64,
        -0.4..0.4f64,
        -0.4..0.4f64,
        -1.0..1.0f64,
    )
        .prop_map(|(x, y, z, r, p, w)| Pose::new(x, y, z, r, p, w))
}

fn vec6(scale: f64) -> impl Strategy<Value = Vector6> {
    prop::array::uniform6(-scale..scale).prop_map(Vector6::from)
}

/// A physical body: a box of random size and mass, its centre of mass off the
/// platform origin, its principal axes turned by a random rotation.
fn body_strategy() -> impl Strategy<Value = InertialParams> {
    (
        50.0..300.0f64,
        prop::array::uniform3(-0.2..0.2f64),
        prop::array::uniform3(0.2..1.2f64),
        prop::array::uniform3(-3.0..3.0f64),
    )
        .prop_map(|(m, c, dims, axis)| {
            let [a, b, h] = dims;
            let principal = Vector3::new(
                m / 12.0 * (b * b + h * h),
                m / 12.0 * (a * a + h * h),
                m / 12.0 * (a * a + b * b),
            );
            let rot = Rotation3::from_scaled_axis(Vector3::from(axis)).into_inner();
            let ic = rot * Matrix3::from_diagonal(&principal) * rot.transpose();
            InertialParams::from_mass_com_inertia(m, Vector3::from(c), ic)
        })
}

fn theta_strategy() -> impl Strategy<Value = ParamVector> {
    prop::collection::vec(-50.0..50.0f64, 10).prop_map(ParamVector::from_iterator)
}

/// Newton-Euler for the body, written in {B} about its centre of mass and
/// knowing nothing of D, C, G: the wrench the legs must apply about the platform
/// origin, mapped to generalized forces by `L^T`.
fn newton_euler_generalized_force(
    body: &InertialParams,
    q: &Pose,
    q_dot: &Vector6,
    q_ddot: &Vector6,
) -> Vector6 {
    let m = body.mass_kg();
    let c = body.com_m().unwrap();
    let ic_p = body.inertia_about_com_kg_m2().unwrap();
    let r = q.rotation_base_from_platform();
    let t = q.euler_rate_matrix();
    let t_dot = q.euler_rate_matrix_dot(q_dot);
    let eta_dot = q_dot.fixed_rows::<3>(3).into_owned();
    let eta_ddot = q_ddot.fixed_rows::<3>(3).into_owned();
    let omega = t * eta_dot;
    let alpha = t * eta_ddot + t_dot * eta_dot;
    let r_c = r * c;
    let a_origin = q_ddot.fixed_rows::<3>(0).into_owned();
    let a_c = a_origin + alpha.cross(&r_c) + omega.cross(&omega.cross(&r_c));
    let ic_b = r * ic_p * r.transpose();
    let gravity = Vector3::new(0.0, 0.0, -G);
    // Force balance: F_legs + m g = m a_c.
    let f_legs = (a_c - gravity) * m;
    // Moment balance about the centre of mass: N_c = I_c alpha + omega x I_c omega;
    // the legs' moment about the platform origin adds r_c x F_legs.
    let n_c = ic_b * alpha + omega.cross(&(ic_b * omega));
    let n_origin = n_c + r_c.cross(&f_legs);
    let wrench = Vector6::new(
        f_legs.x, f_legs.y, f_legs.z, n_origin.x, n_origin.y, n_origin.z,
    );
    q.l_matrix().transpose() * wrench
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(q in pose_strategy(), body in body_strategy()) {
        let d = RigidBody::new(body, G).mass_matrix(&q);
        prop_assert!((d - d.transpose()).amax() < 1e-12 * d.amax());
        let eig = d.symmetric_eigen();
        prop_assert!(eig.eigenvalues.min() > 0.0, "eigenvalues {}", eig.eigenvalues);
    }

    /// Property (i) of the paper: `x^T (D_dot - 2C) x = 0`, with `D_dot` from
    /// central differences of D along `q_dot`.
    #[test]
    fn d_dot_minus_two_c_is_skew(
        q in pose_strategy(), q_dot in vec6(1.0), x in vec6(1.0), body in body_strategy()
    ) {
        let rb = RigidBody::new(body, G);
        let h = 1e-6;
        let d_dot = (rb.mass_matrix(&q.offset(&(q_dot * h))) - rb.mass_matrix(&q.offset(&(-q_dot * h)))) / (2.0 * h);
        let n = d_dot - rb.coriolis_matrix(&q, &q_dot) * 2.0;
        let scale = rb.mass_matrix(&q).amax() * (1.0 + q_dot.amax());
        prop_assert!((n + n.transpose()).amax() < 1e-7 * scale, "not skew: {}", n + n.transpose());
        prop_assert!(x.dot(&(n * x)).abs() < 1e-7 * scale);
    }

    /// The regressor identity `Y theta = D q_ddot_r + C(q, q_dot) q_dot_r + G`
    /// with D, C, G formed as matrices, for any theta (physical or not: the
    /// identity is linear algebra).
    #[test]
    fn regressor_times_theta_is_the_dynamics(
        q in pose_strategy(), q_dot in vec6(1.0), q_dot_r in vec6(1.0), q_ddot_r in vec6(3.0),
        theta in theta_strategy()
    ) {
        let rb = RigidBody::new(InertialParams::from_vector(theta), G);
        let y = regressor(&q, &q_dot, &q_dot_r, &q_ddot_r, G);
        let direct = rb.mass_matrix(&q) * q_ddot_r
            + rb.coriolis_matrix(&q, &q_dot) * q_dot_r
            + rb.gravity_vector(&q);
        let yt = y * theta;
        prop_assert!((yt - direct).amax() < 1e-10 * (1.0 + direct.amax()), "{} vs {}", yt, direct);
        let r = rb.reference_force(&q, &q_dot, &q_dot_r, &q_ddot_r);
        prop_assert!((r - direct).amax() < 1e-10 * (1.0 + direct.amax()));
    }

    /// The independent check: Newton-Euler in {B} about the centre of mass.
    #[test]
    fn newton_euler_matches_lagrangian_form(
        q in pose_strategy(), q_dot in vec6(1.5), q_ddot in vec6(5.0), body in body_strategy()
    ) {
        let rb = RigidBody::new(body, G);
        let ne = newton_euler_generalized_force(&body, &q, &q_dot, &q_ddot);
        let dcg = rb.mass_matrix(&q) * q_ddot + rb.coriolis_matrix(&q, &q_dot) * q_dot + rb.gravity_vector(&q);
        prop_assert!((ne - dcg).amax() < 1e-9 * (1.0 + ne.amax()), "{} vs {}", ne, dcg);
    }

    #[test]
    fn forward_dynamics_inverts_inverse_dynamics(
        q in pose_strategy(), q_dot in vec6(1.5), q_ddot in vec6(5.0), body in body_strategy()
    ) {
        let rb = RigidBody::new(body, G);
        let tau = rb.inverse_dynamics(&q, &q_dot, &q_ddot);
        let back = rb.forward_dynamics(&q, &q_dot, &tau).unwrap();
        prop_assert!((back - q_ddot).amax() < 1e-9, "{} vs {}", back, q_ddot);
    }

    /// `q_dot^T D q_dot / 2` is the kinetic energy computed from the velocity of
    /// the centre of mass and the angular velocity in {B}.
    #[test]
    fn mass_matrix_gives_kinetic_energy(q in pose_strategy(), q_dot in vec6(1.5), body in body_strategy()) {
        let rb = RigidBody::new(body, G);
        let r = q.rotation_base_from_platform();
        let omega = q.euler_rate_matrix() * q_dot.fixed_rows::<3>(3);
        let v_c = q_dot.fixed_rows::<3>(0) + omega.cross(&(r * body.com_m().unwrap()));
        let ic_b = r * body.inertia_about_com_kg_m2().unwrap() * r.transpose();
        let ke = 0.5 * body.mass_kg() * v_c.norm_squared() + 0.5 * omega.dot(&(ic_b * omega));
        prop_assert!((rb.kinetic_energy_j(&q, &q_dot) - ke).abs() < 1e-10 * (1.0 + ke));
    }

    /// `G = dV/dq` by central differences of the potential energy.
    #[test]
    fn gravity_is_gradient_of_potential(q in pose_strategy(), body in body_strategy()) {
        let rb = RigidBody::new(body, G);
        let g = rb.gravity_vector(&q);
        let h = 1e-6;
        for k in 0..6 {
            let mut dq = Vector6::zeros();
            dq[k] = h;
            let fd = (rb.potential_energy_j(&q.offset(&dq)) - rb.potential_energy_j(&q.offset(&-dq))) / (2.0 * h);
            prop_assert!((fd - g[k]).abs() < 1e-6 * (1.0 + g.amax()), "axis {}: {} vs {}", k, fd, g[k]);
        }
    }
}

fn rk4_step(rb: &RigidBody, q: &Vector6, v: &Vector6, h: f64) -> (Vector6, Vector6) {
    let acc = |q: &Vector6, v: &Vector6| {
        rb.forward_dynamics(&Pose::from_vector(q), v, &Vector6::zeros())
            .unwrap()
    };
    let k1q = *v;
    let k1v = acc(q, v);
    let k2q = v + k1v * (h / 2.0);
    let k2v = acc(&(q + k1q * (h / 2.0)), &k2q);
    let k3q = v + k2v * (h / 2.0);
    let k3v = acc(&(q + k2q * (h / 2.0)), &k3q);
    let k4q = v + k3v * h;
    let k4v = acc(&(q + k3q * h), &k4q);
    (
        q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0),
        v + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0),
    )
}

/// Free flight (no leg force): the body falls and tumbles; D, C and G together
/// must conserve kinetic + potential energy, and the drift of RK4 must shrink
/// like h^4 as the step shrinks (a wrong C shows up as a drift that does not).
#[test]
fn free_flight_conserves_energy() {
    let body = InertialParams::from_mass_com_inertia(
        150.0,
        Vector3::new(0.1, -0.05, 0.15),
        Matrix3::new(10.0, 0.5, -0.3, 0.5, 14.0, 0.2, -0.3, 0.2, 20.0),
    );
    let rb = RigidBody::new(body, G);
    let q0 = Vector6::new(0.0, 0.0, 1.2, 0.1, -0.1, 0.2);
    let v0 = Vector6::new(0.3, -0.2, 1.0, 0.8, -0.5, 1.2);
    let energy = |q: &Vector6, v: &Vector6| {
        let p = Pose::from_vector(q);
        rb.kinetic_energy_j(&p, v) + rb.potential_energy_j(&p)
    };
    let e0 = energy(&q0, &v0);
    let drift = |h: f64| {
        let (mut q, mut v) = (q0, v0);
        let steps = (0.5 / h).round() as usize;
        let mut worst: f64 = 0.0;
        for _ in 0..steps {
            (q, v) = rk4_step(&rb, &q, &v, h);
            worst = worst.max((energy(&q, &v) - e0).abs());
        }
        worst
    };
    let coarse = drift(0.01);
    let fine = drift(0.005);
    assert!(fine < 1e-6 * e0.abs(), "energy drift {fine} J of {e0} J");
    assert!(
        coarse / fine > 10.0,
        "drift ratio {} (RK4 should give ~16)",
        coarse / fine
    );
}

/// At home with the centre of mass on the axis, the six legs share the weight
/// equally and their vertical components add up to m g.
#[test]
fn statics_at_home_share_the_weight() {
    let cfg = PlatformConfig::from_toml_str(CONFIG, "geometry.toml").unwrap();
    let geometry: Geometry = cfg.geometry;
    let rb = cfg.rigid_body();
    let home = geometry.home();
    let g = rb.gravity_vector(&home);
    let m = cfg.payload.mass_kg();
    assert!((g - Vector6::new(0.0, 0.0, m * G, 0.0, 0.0, 0.0)).amax() < 1e-9);
    let legs = geometry.inverse_kinematics(&home).unwrap();
    let f = leg_forces_from_generalized(&legs.jacobian_l(), &g).unwrap();
    let vertical: f64 = (0..LEGS).map(|i| f[i] * legs.unit_vectors[i].z).sum();
    assert!((vertical - m * G).abs() < 1e-9);
    for i in 0..LEGS {
        assert!((f[i] - f[0]).abs() < 1e-9, "legs share unequally: {f}");
    }
    // Each leg carries m g / (6 n_z) in compression-free tension sign: positive.
    assert!((f[0] - m * G / (6.0 * legs.unit_vectors[0].z)).abs() < 1e-9);
}

#[test]
fn forward_dynamics_refuses_bad_input() {
    let cfg = PlatformConfig::from_toml_str(CONFIG, "geometry.toml").unwrap();
    let rb = cfg.rigid_body();
    let home = cfg.geometry.home();
    let zero = Vector6::zeros();
    let mut nan = zero;
    nan[2] = f64::NAN;
    assert_eq!(
        rb.forward_dynamics(&home, &nan, &zero),
        Err(DynamicsError::NonFinite { what: "velocity" })
    );
    assert_eq!(
        rb.forward_dynamics(&home, &zero, &nan),
        Err(DynamicsError::NonFinite {
            what: "generalized force"
        })
    );
    assert_eq!(
        rb.forward_dynamics(&Pose::from_vector(&nan), &zero, &zero),
        Err(DynamicsError::NonFinite { what: "pose" })
    );
    let gimbal = Pose::new(0.0, 0.0, 1.2, 0.0, std::f64::consts::FRAC_PI_2, 0.0);
    assert!(matches!(
        rb.forward_dynamics(&gimbal, &zero, &zero),
        Err(DynamicsError::EulerSingularity { .. })
    ));
    let mut theta = cfg.payload.theta;
    theta[0] = -200.0;
    let negative = RigidBody::new(InertialParams::from_vector(theta), G);
    assert_eq!(
        negative.forward_dynamics(&home, &zero, &zero),
        Err(DynamicsError::MassMatrixNotPositiveDefinite)
    );
    // Supporting the weight exactly holds the body still.
    let still = rb
        .forward_dynamics(&home, &zero, &rb.gravity_vector(&home))
        .unwrap();
    assert!(still.amax() < 1e-12);
    let _ = Matrix6::zeros();
}
