//! The plant's rigid body against stewart-kin's Euler-coordinate dynamics, and
//! the moving leg parts against a brute-force point-mass computation.

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use hal_sim::{LegMasses, Plant, PlantState, state_from_pose};
use hydraulic_model::{ActuatorParams, LegState};
use nalgebra::{Matrix3, Vector3};
use stewart_kin::{InertialParams, PlatformConfig, Pose, RigidBody, Vector6};

fn off_centre_body() -> InertialParams {
    InertialParams::from_mass_com_inertia(
        180.0,
        Vector3::new(0.03, -0.02, 0.08),
        Matrix3::new(14.0, 0.4, -0.3, 0.4, 11.0, 0.2, -0.3, 0.2, 23.0),
    )
}

fn some_legs() -> [LegState; 6] {
    let mut legs = [LegState::default(); 6];
    for (i, l) in legs.iter_mut().enumerate() {
        l.p1_pa = 4.0e6 + 3.0e5 * i as f64;
        l.p2_pa = 5.5e6 - 2.0e5 * i as f64;
    }
    legs
}

#[test]
fn newton_euler_plant_matches_kin_forward_dynamics() {
    let pf = platform();
    let body = off_centre_body();
    let rb = RigidBody::new(body, pf.gravity_m_s2);
    let hyd = [datasheet(); 6];
    for (pose, q_dot) in [
        (home(), Vector6::zeros()),
        (tilted(), Vector6::from([0.1, -0.05, 0.2, 0.3, -0.2, 0.4])),
        (
            Pose::new(-0.05, 0.04, 1.1, -0.1, 0.12, -0.2),
            Vector6::from([-0.2, 0.1, -0.3, -0.5, 0.6, 0.2]),
        ),
    ] {
        let st = state_from_pose(&pose, &q_dot, some_legs());
        let plant = Plant::from_state(
            &pf.geometry,
            pf.gravity_m_s2,
            &body,
            &hyd,
            &LegMasses::NONE,
            1e-4,
            st,
        )
        .unwrap();
        let legs = plant.legs();
        let f = Vector6::from(legs.outputs.map(|o| o.force_n));
        let ik = pf.geometry.inverse_kinematics(&pose).unwrap();
        let q_ddot_kin = rb
            .forward_dynamics(&pose, &q_dot, &(ik.jacobian_l().transpose() * f))
            .unwrap();
        // Plant: twist rate -> Euler accelerations.
        let xi_dot = plant.twist_rate();
        let t = pose.euler_rate_matrix();
        let t_dot = pose.euler_rate_matrix_dot(&q_dot);
        let eta_dot = Vector3::new(q_dot[3], q_dot[4], q_dot[5]);
        let w_dot = Vector3::new(xi_dot[3], xi_dot[4], xi_dot[5]);
        let eta_ddot = t.try_inverse().unwrap() * (w_dot - t_dot * eta_dot);
        let q_ddot = Vector6::new(
            xi_dot[0], xi_dot[1], xi_dot[2], eta_ddot.x, eta_ddot.y, eta_ddot.z,
        );
        let scale = 1.0 + q_ddot_kin.amax();
        assert!(
            (q_ddot - q_ddot_kin).amax() < 1e-9 * scale,
            "plant {q_ddot:?}\nkin {q_ddot_kin:?}"
        );
        // Energies agree too.
        let e = plant.energy();
        assert!((e.kinetic_j - rb.kinetic_energy_j(&pose, &q_dot)).abs() < 1e-9);
        assert!((e.gravity_j - rb.potential_energy_j(&pose)).abs() < 1e-9);
    }
}

/// Each slender body as two point masses m/2 at c +- sqrt(I/m) on the leg
/// axis: same mass, first and second moments as the plant's model.
fn leg_points(pose: &Pose, lm: &LegMasses) -> Vec<(f64, Vector3<f64>)> {
    let pf = platform();
    let ik = pf.geometry.inverse_kinematics(pose).unwrap();
    let mut pts = Vec::new();
    for i in 0..6 {
        let b = pf.geometry.base_joints_m()[i];
        let n = ik.unit_vectors[i];
        let l = ik.lengths_m[i];
        let dr = (lm.rod_inertia_about_com_kg_m2 / lm.rod_mass_kg).sqrt();
        for s in [-1.0, 1.0] {
            let rho = l - lm.rod_com_from_platform_joint_m + s * dr;
            pts.push((0.5 * lm.rod_mass_kg, b + n * rho));
        }
        let db = (lm.barrel_inertia_about_com_kg_m2 / lm.barrel_mass_kg).sqrt();
        for s in [-1.0, 1.0] {
            let rho = lm.barrel_com_from_base_joint_m + s * db;
            pts.push((0.5 * lm.barrel_mass_kg, b + n * rho));
        }
    }
    pts
}

/// The same state with the leg parts `lm` and without any (massless legs).
fn with_and_without_leg_parts(
    pf: &PlatformConfig,
    hyd: &[ActuatorParams; 6],
    lm: &LegMasses,
    st: PlantState,
) -> (Plant, Plant) {
    let plant = |legs: &LegMasses| {
        Plant::from_state(
            &pf.geometry,
            pf.gravity_m_s2,
            &pf.payload,
            hyd,
            legs,
            1e-4,
            st,
        )
        .unwrap()
    };
    (plant(lm), plant(&LegMasses::NONE))
}

#[test]
fn leg_parts_energy_matches_point_masses() {
    let pf = platform();
    let lm = plant_config().legs;
    let hyd = [datasheet(); 6];
    let pose = tilted();
    let q_dot = Vector6::from([0.1, -0.05, 0.2, 0.3, -0.2, 0.4]);
    let st = state_from_pose(&pose, &q_dot, some_legs());
    let (with, without) = with_and_without_leg_parts(&pf, &hyd, &lm, st);
    let (ew, eo) = (with.energy(), without.energy());
    // Point masses: velocities by central differences along q_dot.
    let h = 1e-6;
    let ahead = leg_points(&pose.offset(&(q_dot * h)), &lm);
    let behind = leg_points(&pose.offset(&(-q_dot * h)), &lm);
    let here = leg_points(&pose, &lm);
    let mut ke = 0.0;
    let mut pe = 0.0;
    for ((a, b), c) in ahead.iter().zip(behind.iter()).zip(here.iter()) {
        let v = (a.1 - b.1) / (2.0 * h);
        ke += 0.5 * a.0 * v.norm_squared();
        pe += c.0 * pf.gravity_m_s2 * c.1.z;
    }
    let ke_plant = ew.kinetic_j - eo.kinetic_j;
    let pe_plant = ew.gravity_j - eo.gravity_j;
    assert!(
        ke_plant > 0.01,
        "leg parts carry kinetic energy: {ke_plant}"
    );
    assert!(
        (ke_plant - ke).abs() < 1e-7 * (1.0 + ke),
        "KE {ke_plant} vs {ke}"
    );
    assert!((pe_plant - pe).abs() < 1e-8 * pe, "PE {pe_plant} vs {pe}");
}

#[test]
fn leg_parts_generalized_gravity_and_inertia_follow_their_energy() {
    // The leg parts' share of M q_ddot + bias: with all leg forces replaced by
    // the ones the massless plant needs to produce the same twist rate, the
    // difference is exactly the parts' inertia and weight. Checked through the
    // Lagrangian: d/dt(dT/dq_dot) - dT/dq + dV/dq by finite differences of the
    // point-mass energies.
    let pf = platform();
    let lm = plant_config().legs;
    let hyd = [datasheet(); 6];
    let pose = tilted();
    // Fast, so that the velocity-product terms are large against the
    // finite-difference noise (about 1e-3 N against 500 N).
    let q_dot = Vector6::from([0.6, -0.4, 0.9, 1.2, -0.9, 1.5]);
    let st = state_from_pose(&pose, &q_dot, some_legs());
    let (with, without) = with_and_without_leg_parts(&pf, &hyd, &lm, st);
    // Euler accelerations of the plant with leg parts.
    let to_q_ddot = |p: &Plant| {
        let xi = p.twist_rate();
        let t = pose.euler_rate_matrix();
        let td = pose.euler_rate_matrix_dot(&q_dot);
        let w_dot = Vector3::new(xi[3], xi[4], xi[5]);
        let e =
            t.try_inverse().unwrap() * (w_dot - td * Vector3::new(q_dot[3], q_dot[4], q_dot[5]));
        Vector6::new(xi[0], xi[1], xi[2], e.x, e.y, e.z)
    };
    let q_ddot = to_q_ddot(&with);
    // Generalized force on the platform from the legs' parts at (q, q_dot, q_ddot)
    // = -(Lagrange operator of the parts), by differences of the point-mass
    // kinetic energy T(q, q_dot) and potential V(q).
    let t_of = |q: &Pose, qd: &Vector6| -> f64 {
        // Velocities by central differences (h^2 error about 1e-8 relative,
        // smooth; a smaller h would drown the outer differences in rounding).
        let h = 1e-4;
        let a = leg_points(&q.offset(&(qd * h)), &lm);
        let b = leg_points(&q.offset(&(-qd * h)), &lm);
        a.iter()
            .zip(b.iter())
            .map(|(x, y)| 0.5 * x.0 * ((x.1 - y.1) / (2.0 * h)).norm_squared())
            .sum()
    };
    let v_of = |q: &Pose| -> f64 {
        leg_points(q, &lm)
            .iter()
            .map(|p| p.0 * pf.gravity_m_s2 * p.1.z)
            .sum()
    };
    let d = 1e-4;
    let mut lagrange = Vector6::zeros();
    for k in 0..6 {
        let mut e = Vector6::zeros();
        e[k] = 1.0;
        // dT/dq_dot_k at time t +- d along the motion.
        let dtdqd =
            |q: &Pose, qd: &Vector6| (t_of(q, &(qd + e * d)) - t_of(q, &(qd - e * d))) / (2.0 * d);
        let q_ahead = pose.offset(&(q_dot * d + q_ddot * (0.5 * d * d)));
        let q_behind = pose.offset(&(-q_dot * d + q_ddot * (0.5 * d * d)));
        let ddt = (dtdqd(&q_ahead, &(q_dot + q_ddot * d))
            - dtdqd(&q_behind, &(q_dot - q_ddot * d)))
            / (2.0 * d);
        let dtdq = (t_of(&pose.offset(&(e * d)), &q_dot) - t_of(&pose.offset(&(-e * d)), &q_dot))
            / (2.0 * d);
        let dvdq = (v_of(&pose.offset(&(e * d))) - v_of(&pose.offset(&(-e * d)))) / (2.0 * d);
        lagrange[k] = ddt - dtdq + dvdq;
    }
    // The platform alone (massless plant's body) at the same motion needs
    // D q_ddot + C q_dot + G; the legs supply (J L)^T f. Their difference is
    // what the parts absorb.
    let rb = RigidBody::new(pf.payload, pf.gravity_m_s2);
    let platform_needs = rb.inverse_dynamics(&pose, &q_dot, &q_ddot);
    let ik = pf.geometry.inverse_kinematics(&pose).unwrap();
    let f = Vector6::from(with.legs().outputs.map(|o| o.force_n));
    let supplied = ik.jacobian_l().transpose() * f;
    let parts = supplied - platform_needs;
    let scale = 1.0 + lagrange.amax();
    assert!(
        (parts - lagrange).amax() < 1e-5 * scale,
        "parts absorb {parts:?}\nLagrangian of point masses {lagrange:?}"
    );
    let _ = without;
}
