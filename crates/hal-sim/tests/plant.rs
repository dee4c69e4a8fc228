//! Physics of the joint plant: kinematics agree with stewart-kin; energy is
//! conserved when lossless and only decreases with losses; static equilibrium
//! carries (J L)^-T G; the step-halving convergence; bad input.

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use hal_sim::{IntegratorScheme, LegMasses, Plant, PlantError, state_from_pose};
use hydraulic_model::LegState;
use stewart_kin::{Pose, Vector6};

fn vec6(a: [f64; 6]) -> Vector6 {
    Vector6::from(a)
}

#[test]
fn pose_lengths_and_rates_agree_with_stewart_kin() {
    let pf = platform();
    let pose = tilted();
    let mut plant = plant_at(&pose, &datasheet(), &plant_config().legs, 1e-4);
    let q = plant.pose().to_vector();
    assert!((q - pose.to_vector()).amax() < 1e-12, "{q:?}");
    let ik = pf.geometry.inverse_kinematics(&pose).unwrap();
    let legs = plant.legs();
    let strokes = plant.strokes_m();
    let snap = plant.snapshot();
    for i in 0..6 {
        assert!((legs.lengths_m[i] - ik.lengths_m[i]).abs() < 1e-12);
        assert!((strokes[i] - (ik.lengths_m[i] - 1.0)).abs() < 1e-12);
        assert_eq!(snap.stroke_m[i], strokes[i]);
        assert_eq!(snap.leg_lengths_m[i], legs.lengths_m[i]);
        assert_eq!(snap.p1_pa[i], plant.state().legs[i].p1_pa);
    }
    assert!((snap.pose[2] - pose.position_m.z).abs() < 1e-12);
    // Rates: l_dot = J L q_dot.
    let q_dot = vec6([0.05, -0.02, 0.1, 0.2, -0.1, 0.15]);
    let mut st = state_from_pose(&pose, &q_dot, plant.state().legs);
    st.legs = plant.state().legs;
    plant.set_state(st).unwrap();
    let back = plant.pose_rates();
    assert!((back - q_dot).amax() < 1e-12);
    let l_dot = ik.jacobian_l() * q_dot;
    let legs = plant.legs();
    for i in 0..6 {
        assert!((legs.rates_mps[i] - l_dot[i]).abs() < 1e-12);
    }
}

/// Generalized gravity `G = dV/dq` of platform and leg parts, by central
/// differences of the plant's potential energy (independent of the force
/// computation inside the plant).
fn gravity_by_differences(plant: &mut Plant, pose: &Pose) -> Vector6 {
    let legs = plant.state().legs;
    let mut g = Vector6::zeros();
    let d = 1e-6;
    for k in 0..6 {
        let mut dq = Vector6::zeros();
        dq[k] = d;
        plant
            .set_state(state_from_pose(&pose.offset(&dq), &Vector6::zeros(), legs))
            .unwrap();
        let up = plant.energy().gravity_j;
        plant
            .set_state(state_from_pose(
                &pose.offset(&(-dq)),
                &Vector6::zeros(),
                legs,
            ))
            .unwrap();
        let down = plant.energy().gravity_j;
        g[k] = (up - down) / (2.0 * d);
    }
    plant
        .set_state(state_from_pose(pose, &Vector6::zeros(), legs))
        .unwrap();
    g
}

fn forces_from_generalized(pose: &Pose, g: &Vector6) -> Vector6 {
    let ik = platform().geometry.inverse_kinematics(pose).unwrap();
    ik.jacobian_l().transpose().lu().solve(g).unwrap()
}

#[test]
fn constructed_equilibrium_carries_jl_inverse_transpose_g() {
    for pose in [home(), tilted()] {
        let mut plant = shipped_plant_at(&pose);
        let g = gravity_by_differences(&mut plant, &pose);
        // Platform alone: G_z = m g at zero attitude offset; legs add to it.
        let mg = 200.0 * platform().gravity_m_s2;
        assert!(g[2] > mg, "G_z {} must include the leg parts", g[2]);
        let f_expected = forces_from_generalized(&pose, &g);
        let f = plant.static_leg_forces_n().unwrap();
        let out = plant.legs().outputs;
        for i in 0..6 {
            assert!(
                (f[i] - f_expected[i]).abs() < 1e-4,
                "leg {i}: {} vs {}",
                f[i],
                f_expected[i]
            );
            assert!((out[i].force_n - f_expected[i]).abs() < 1e-4);
        }
        // At rest: no acceleration, no pressure rate, spools still.
        let d = plant.state_derivative();
        assert!(
            d.velocity.amax() < 1e-9 && d.angular_velocity.amax() < 1e-9,
            "{d:?}"
        );
        for l in &d.legs {
            assert!(l.p1_pa.abs() < 1e-3 && l.p2_pa.abs() < 1e-3 && l.spool_vel.abs() < 1e-9);
        }
        // It stays there for 1 s with the holding command.
        let q0 = plant.pose().to_vector();
        plant
            .advance_steps((1.0 / plant.step_s()).round() as u32)
            .unwrap();
        let drift = (plant.pose().to_vector() - q0).amax();
        assert!(drift < 1e-9, "drift {drift}");
    }
}

#[test]
fn held_at_home_settles_to_pressures_that_carry_jl_inverse_transpose_g() {
    // Start from wrong pressures and let a proportional leg-length loop
    // (1 kHz, on the true lengths) hold the platform at home.
    let pose = home();
    let mut plant = shipped_plant_at(&pose);
    let target = plant.legs().lengths_m;
    let hold = *plant.holding_command_v();
    let mut st = *plant.state();
    for (i, l) in st.legs.iter_mut().enumerate() {
        l.p1_pa += 8.0e5 * (1.0 + i as f64 * 0.1);
        l.p2_pa -= 5.0e5;
    }
    plant.set_state(st).unwrap();
    // Low gain: a critically centred valve gives the oil column almost no
    // damping near null, so a stiff proportional loop limit-cycles.
    let gain_v_per_m = 50.0;
    let ps = plant.hydraulics()[0].supply.supply_pa;
    let pr = plant.hydraulics()[0].supply.return_pa;
    let sum_error = |p: &Plant| -> [f64; 6] {
        let mut e = [0.0; 6];
        for (o, l) in e.iter_mut().zip(p.state().legs.iter()) {
            *o = (l.p1_pa + l.p2_pa - ps - pr).abs();
        }
        e
    };
    let mut at_2s = [0.0; 6];
    for k in 0..4000 {
        if k == 2000 {
            at_2s = sum_error(&plant);
        }
        let now = plant.legs().lengths_m;
        let mut u = [0.0; 6];
        for i in 0..6 {
            u[i] = hold[i] + gain_v_per_m * (target[i] - now[i]);
        }
        plant.set_valve_commands_v(&u).unwrap();
        plant.advance_steps(10).unwrap();
    }
    let g = gravity_by_differences(&mut plant.clone(), &plant.pose());
    let f_expected = forces_from_generalized(&plant.pose(), &g);
    let legs = plant.legs();
    let at_4s = sum_error(&plant);
    for i in 0..6 {
        // The net force and the pressure force both carry (J L)^-T G.
        let f = legs.outputs[i].force_n;
        let fp = legs.outputs[i].hydraulic_force_n;
        assert!(
            (f - f_expected[i]).abs() < 0.05,
            "leg {i}: {f} vs {}",
            f_expected[i]
        );
        assert!(
            (fp - f_expected[i]).abs() < 0.05,
            "leg {i}: pressure force {fp} vs {}",
            f_expected[i]
        );
        assert!((legs.lengths_m[i] - target[i]).abs() < 1e-4);
        // The split between the chambers relaxes towards the equal-drop rest
        // state P1 + P2 = Ps + Pr. Near null the valve's flow-pressure
        // coefficient is tiny, so this mode is slow (time constant about 12 s
        // for the reference leg, docs/plant.md): over 2 s it must fall by at
        // least 8 %, and it may not grow.
        assert!(
            at_4s[i] < 0.92 * at_2s[i],
            "leg {i}: |P1 + P2 - Ps - Pr| {} -> {}",
            at_2s[i],
            at_4s[i]
        );
    }
    assert!(plant.pose_rates().amax() < 1e-6);
}

fn perturbed(plant: &mut Plant, pose: &Pose) {
    let q_dot = vec6([0.02, -0.01, 0.05, 0.1, -0.05, 0.08]);
    let mut legs = plant.state().legs;
    for l in legs.iter_mut() {
        l.spool_pos = 0.0;
        l.spool_vel = 0.0;
    }
    plant
        .set_state(state_from_pose(pose, &q_dot, legs))
        .unwrap();
    plant.set_valve_commands_v(&[0.0; 6]).unwrap();
}

/// Lossless hydraulics, valves closed, a tilted pose and an initial twist:
/// the total energy stays within `tolerance` of the initial kinetic energy
/// over 10 s, with and without leg parts, by `scheme` at step `step_s`.
/// Returns the worst relative drift.
/// The fast setting: the exponential scheme at 1e-3 s (docs/plant.md).
const FAST: (IntegratorScheme, f64) = (IntegratorScheme::ExpRk4, 1e-3);

fn lossless_energy_drift(scheme: IntegratorScheme, step_s: f64, tolerance: f64) -> f64 {
    let mut worst_rel: f64 = 0.0;
    for (legs, name) in [
        (plant_config().legs, "with leg parts"),
        (LegMasses::NONE, "massless legs"),
    ] {
        let pose = tilted();
        let mut plant = plant_at(&pose, &lossless(), &legs, step_s);
        plant.set_scheme(scheme);
        perturbed(&mut plant, &pose);
        let per_10ms = (1e-2 / step_s).round() as u32;
        let e0 = plant.energy();
        let ke0 = e0.kinetic_j;
        let mut worst: f64 = 0.0;
        let mut min_ke = f64::INFINITY;
        for _ in 0..1000 {
            plant.advance_steps(per_10ms).unwrap();
            let e = plant.energy();
            worst = worst.max((e.total_j() - e0.total_j()).abs());
            min_ke = min_ke.min(e.kinetic_j);
            for l in &plant.state().legs {
                assert!(
                    l.p1_pa > 1e5 && l.p2_pa > 1e5,
                    "stay above the cavitation knee"
                );
            }
        }
        // Energy really moves between forms (the test is not vacuous).
        assert!(
            min_ke < 0.2 * ke0,
            "{name}: kinetic energy never fell: {min_ke} of {ke0}"
        );
        let rel = worst / ke0;
        eprintln!(
            "{name}, {scheme:?} at {step_s:e} s: KE0 = {ke0:.4} J, max |E - E0| = {worst:.3e} J ({rel:.2e} of KE0)"
        );
        assert!(
            rel < tolerance,
            "{name}, {scheme:?} at {step_s:e} s: energy drift {rel:e} of the initial kinetic energy"
        );
        worst_rel = worst_rel.max(rel);
    }
    worst_rel
}

#[test]
fn lossless_energy_is_conserved_over_10_s() {
    use IntegratorScheme::{ExpRk4, Rk4};
    let pc = plant_config();
    // Closed valves and no leakage: every chamber's decay rate is zero, so the
    // exponential scheme is classical RK4 here. At 1e-4 s both keep the energy
    // to 1e-6 of the kick.
    let fine = lossless_energy_drift(ExpRk4, 1e-4, 1e-6);
    lossless_energy_drift(Rk4, 1e-4, 1e-6);
    // At 2e-4 s, the shipped step (1e-3 s) and the fast setting the drift is RK4's own
    // dissipation of the oil-column modes (`(w h)^6` per step, `h^5` over a
    // fixed time): it grows with the step, but by no more than that order
    // predicts (twice, for margin).
    for (scheme, h) in [(Rk4, 2e-4), (pc.scheme, pc.step_s), FAST] {
        let coarse = lossless_energy_drift(scheme, h, 1.0);
        let order5 = (h / 1e-4).powi(5);
        eprintln!(
            "{scheme:?} at {h:e} s: drift ratio {:.3e} for a step ratio^5 of {order5:.3e}",
            coarse / fine
        );
        assert!(
            coarse > fine && coarse < 2.0 * order5 * fine,
            "{coarse:e} vs {fine:e}"
        );
    }
}

/// Where no chamber decays (valves closed, no leakage) the exponential
/// scheme's weights are RK4's: the two schemes give the same trajectory up to
/// rounding, over 2 s of a lossless plant's free oscillation at 1e-3 s.
#[test]
fn exp_rk4_is_rk4_where_no_chamber_decays() {
    let pc = plant_config();
    let pose = tilted();
    let mut a = plant_at(&pose, &lossless(), &pc.legs, FAST.1);
    perturbed(&mut a, &pose);
    let mut b = a.clone();
    a.set_scheme(IntegratorScheme::ExpRk4);
    b.set_scheme(IntegratorScheme::Rk4);
    let (mut dq, mut dp, mut moved) = (0.0f64, 0.0f64, 0.0f64);
    let q0 = a.pose().to_vector();
    for _ in 0..200 {
        a.advance_steps(10).unwrap();
        b.advance_steps(10).unwrap();
        let qa = a.pose().to_vector();
        dq = dq.max((qa - b.pose().to_vector()).amax());
        moved = moved.max((qa - q0).amax());
        for (x, y) in a.state().legs.iter().zip(b.state().legs.iter()) {
            dp = dp.max((x.p1_pa - y.p1_pa).abs().max((x.p2_pa - y.p2_pa).abs()));
        }
    }
    eprintln!(
        "exp-RK4 vs RK4, no decay: pose {dq:.2e} (of {moved:.2e} moved), pressure {dp:.2e} Pa"
    );
    assert!(moved > 1e-5, "the plant did not move: {moved:e}");
    assert!(dq < 1e-12 && dp < 1e-3, "{dq:e} {dp:e}");
}

/// The heave mode on the oil columns against Merritt's formula: at home,
/// valves closed (spools and commands at null), no losses, no leg parts, a
/// small heave kick rings at `sqrt(K / m) / (2 pi)` with the oil-column
/// stiffness `K = sum_i beta (A1^2 / V1 + A2^2 / V2) n_z,i^2` of the six legs
/// projected on heave (the geometric stiffness of the static leg forces,
/// about 1e-4 of it, is neglected) and `m` the platform's mass. The
/// frequency is measured from the zero crossings of the heave velocity over
/// 1 s, at 1e-4 s, at the shipped step and scheme, and by exp-RK4 at 1e-3 s.
#[test]
fn heave_oil_column_mode_is_merritts() {
    let pc = plant_config();
    for (scheme, step_s) in [(pc.scheme, 1e-4), (pc.scheme, pc.step_s), FAST] {
        heave_mode_against_merritt(scheme, step_s);
    }
}

fn heave_mode_against_merritt(scheme: IntegratorScheme, step_s: f64) {
    let pose = home();
    let hyd = lossless();
    let pf = platform();
    let mut plant = plant_at(&pose, &hyd, &LegMasses::NONE, step_s);
    plant.set_scheme(scheme);
    let g = &pf.geometry;
    let mut k_heave = 0.0;
    for i in 0..6 {
        let lv = pose.position_m + pose.rotation_base_from_platform() * g.platform_joints_m()[i]
            - g.base_joints_m()[i];
        let l = lv.norm();
        let nz = lv.z / l;
        k_heave += hyd.hydraulic_stiffness_n_per_m(l - g.stroke().min_length_m) * nz * nz;
    }
    let merritt_hz = (k_heave / pf.payload.mass_kg()).sqrt() / std::f64::consts::TAU;
    let mut legs = plant.state().legs;
    for l in legs.iter_mut() {
        l.spool_pos = 0.0;
        l.spool_vel = 0.0;
    }
    let kick = vec6([0.0, 0.0, 1e-3, 0.0, 0.0, 0.0]);
    plant
        .set_state(state_from_pose(&pose, &kick, legs))
        .unwrap();
    plant.set_valve_commands_v(&[0.0; 6]).unwrap();
    let h = plant.step_s();
    let mut crossings = Vec::new();
    let mut prev = plant.state().velocity_mps.z;
    for k in 1..=(1.0 / h).round() as usize {
        plant.step().unwrap();
        let v = plant.state().velocity_mps.z;
        if prev.signum() != v.signum() {
            // Linear interpolation of the crossing within the step.
            crossings.push((k as f64 - v / (v - prev)) * h);
        }
        prev = v;
    }
    let n = crossings.len();
    assert!(n > 20, "only {n} zero crossings: the platform did not ring");
    let measured_hz = (n - 1) as f64 / (2.0 * (crossings[n - 1] - crossings[0]));
    let rel = measured_hz / merritt_hz - 1.0;
    eprintln!(
        "heave oil-column mode, {scheme:?} at {step_s:e} s: {measured_hz:.3} Hz, Merritt {merritt_hz:.3} Hz ({rel:+.2e})"
    );
    assert!(
        rel.abs() < 5e-3,
        "{measured_hz} Hz vs Merritt's {merritt_hz} Hz"
    );
}

#[test]
fn with_losses_energy_only_decreases() {
    let pose = tilted();
    let mut hyd = datasheet();
    hyd.internal_leakage_m3_s_per_pa = 0.0;
    for leakage in [false, true] {
        if leakage {
            hyd.internal_leakage_m3_s_per_pa = datasheet().internal_leakage_m3_s_per_pa;
        }
        let mut plant = plant_at(&pose, &hyd, &plant_config().legs, 1e-4);
        perturbed(&mut plant, &pose);
        let e0 = plant.energy();
        let ke0 = e0.kinetic_j;
        let mut prev = e0.total_j();
        for _ in 0..300 {
            plant.advance_steps(10).unwrap();
            let e = plant.energy().total_j();
            assert!(e <= prev + 1e-9 * ke0, "energy rose by {:e} J", e - prev);
            prev = e;
        }
        // Friction took most of the motion's energy within 0.3 s.
        assert!(
            e0.total_j() - prev > 0.5 * ke0,
            "dissipated {} of {ke0}",
            e0.total_j() - prev
        );
    }
}

/// An open-loop scenario: the holding command plus a 1 Hz, 2 V sine with a
/// different phase on each leg, zero-order held at 100 Hz, for `t_end`.
/// By `scheme`, the stiffness guard at its default.
fn open_loop_run(
    scheme: IntegratorScheme,
    step_s: f64,
    t_end: f64,
) -> Vec<(Vector6, [LegState; 6])> {
    let pose = home();
    let mut plant = shipped_plant_stepped(&pose, &plant_config().legs, step_s);
    plant.set_scheme(scheme);
    let hold = *plant.holding_command_v();
    let per_period = hal_sim::substeps(0.01, step_s).unwrap();
    let n = (t_end / 0.01).round() as usize;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * 0.01;
        let mut u = hold;
        for (i, c) in u.iter_mut().enumerate() {
            *c += 2.0 * (2.0 * std::f64::consts::PI * t + i as f64).sin();
        }
        plant.set_valve_commands_v(&u).unwrap();
        plant.advance_steps(per_period).unwrap();
        out.push((plant.pose().to_vector(), plant.state().legs));
    }
    out
}

fn max_differences(
    a: &[(Vector6, [LegState; 6])],
    b: &[(Vector6, [LegState; 6])],
) -> (f64, f64, f64) {
    let (mut dq, mut dp, mut dx) = (0.0f64, 0.0f64, 0.0f64);
    for ((qa, la), (qb, lb)) in a.iter().zip(b.iter()) {
        dq = dq.max((qa - qb).amax());
        for (x, y) in la.iter().zip(lb.iter()) {
            dp = dp
                .max((x.p1_pa - y.p1_pa).abs())
                .max((x.p2_pa - y.p2_pa).abs());
            dx = dx.max((x.spool_pos - y.spool_pos).abs());
        }
    }
    (dq, dp, dx)
}

#[test]
fn step_quartering_converges_over_2_s() {
    let scheme = plant_config().scheme;
    let coarse = open_loop_run(scheme, 1e-4, 2.0);
    let mid = open_loop_run(scheme, 5e-5, 2.0);
    let fine = open_loop_run(scheme, 2.5e-5, 2.0);
    // The scenario moves: heave and tilt of several cm / tens of mrad.
    let span = coarse
        .iter()
        .map(|(q, _)| (q - coarse[0].0).amax())
        .fold(0.0, f64::max);
    assert!(span > 0.02, "scenario barely moves: {span}");
    let (dq, dp, dx) = max_differences(&coarse, &fine);
    let (dq2, dp2, _) = max_differences(&mid, &fine);
    eprintln!("1e-4 vs 2.5e-5: pose {dq:.3e} (m|rad), pressure {dp:.3e} Pa, spool {dx:.3e}");
    eprintln!("5e-5 vs 2.5e-5: pose {dq2:.3e}, pressure {dp2:.3e} Pa");
    // Stated tolerances (docs/plant.md): 0.1 um / 0.1 urad in pose, 20 Pa
    // (0.2 mbar) in chamber pressure, 1e-7 of full spool opening.
    assert!(dq < 1e-7, "pose differs by {dq:e}");
    assert!(dp < 20.0, "pressure differs by {dp:e} Pa");
    assert!(dx < 1e-7, "spool differs by {dx:e}");
    // And the difference shrinks with the step faster than first order would
    // (first order: ratio 3). RK4 on smooth dynamics would give 17; the valve's
    // port switching at x = 0 (flow continuous, slope not) and the C1 laminar
    // band bring the observed ratio to about 4.6 (second order), see docs/plant.md.
    assert!(dq2 < dq / 3.5, "order check: {dq2:e} vs {dq:e}");
}

#[test]
fn nan_command_is_refused_and_state_untouched() {
    let pose = home();
    let mut a = shipped_plant_at(&pose);
    let mut b = a.clone();
    let mut bad = *a.holding_command_v();
    bad[2] = f64::NAN;
    assert_eq!(
        b.set_valve_commands_v(&bad),
        Err(PlantError::NonFiniteCommand { leg: 2 })
    );
    assert_eq!(b.valve_commands_v(), a.valve_commands_v());
    a.advance_steps(500).unwrap();
    b.advance_steps(500).unwrap();
    assert_eq!(a.state(), b.state(), "the refused command changed the run");
    // Out of range is clamped to the valve's full scale.
    a.set_valve_commands_v(&[25.0, -25.0, f64::INFINITY, 0.0, 1.0, -1.0])
        .unwrap();
    assert_eq!(a.valve_commands_v(), &[10.0, -10.0, 10.0, 0.0, 1.0, -1.0]);
    // A non-finite state is refused too.
    let mut st = *a.state();
    st.legs[0].p1_pa = f64::NAN;
    assert!(a.set_state(st).is_err());
    assert!(a.state().is_finite());
}

#[test]
fn unreachable_or_unholdable_poses_are_refused() {
    let pf = platform();
    let pc = plant_config();
    let hyd = hal_sim::leg_hydraulics(&datasheet(), &pc);
    // The refusal of a plant carrying `payload` at `pose`, stepped at `step_s`.
    let refusal = |payload: &stewart_kin::InertialParams, step_s: f64, pose: &Pose| {
        Plant::at_rest(
            &pf.geometry,
            pf.gravity_m_s2,
            payload,
            &hyd,
            &pc.legs,
            step_s,
            pose,
        )
        .unwrap_err()
    };
    let too_high = Pose::new(0.0, 0.0, 1.7, 0.0, 0.0, 0.0);
    let e = refusal(&pf.payload, 1e-4, &too_high);
    assert!(matches!(e, PlantError::Kinematics(_)), "{e}");
    // A 20 t payload cannot be carried at 100 bar.
    let heavy = stewart_kin::InertialParams::from_mass_com_inertia(
        20_000.0,
        nalgebra::Vector3::zeros(),
        nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1250.0, 1250.0, 2500.0)),
    );
    let e = refusal(&heavy, 1e-4, &home());
    assert!(matches!(e, PlantError::CannotHold { .. }), "{e}");
    assert!(e.to_string().contains("cannot hold"));
    let e = refusal(&pf.payload, 0.01, &home());
    assert!(
        matches!(e, PlantError::Invalid { key: "step_s", .. }),
        "{e}"
    );
}

/// The convergence table of docs/plant.md: each scheme at four steps against
/// guarded RK4 at 2.5e-5 s, the open-loop sine over 2 s.
#[test]
fn default_step_converges_over_2_s() {
    use IntegratorScheme::{ExpRk4, Rk4};
    let pc = plant_config();
    let fine = open_loop_run(Rk4, 2.5e-5, 2.0);
    let steps = [1e-3, 5e-4, 2.5e-4, 1.25e-4];
    let mut table = Vec::new();
    for scheme in [ExpRk4, Rk4] {
        for h in steps {
            let (dq, dp, dx) = max_differences(&open_loop_run(scheme, h, 2.0), &fine);
            eprintln!(
                "| {scheme:?} | {h:e} | {dq:.2e} | {:.2e} | {dx:.2e} |",
                dp * 1e-5
            );
            table.push((scheme, h, dq, dp, dx));
        }
    }
    let at = |scheme, h| {
        let r = table.iter().find(|r| r.0 == scheme && r.1 == h).unwrap();
        (r.2, r.3, r.4)
    };
    // The fast setting under its stated tolerances (docs/plant.md): 10 um /
    // 10 urad, 0.05 bar, 1e-4 of full opening.
    let (dq, dp, dx) = at(FAST.0, FAST.1);
    assert!(dq < 1e-5 && dp < 5e3 && dx < 1e-4, "{dq:e} {dp:e} {dx:e}");
    for scheme in [ExpRk4, Rk4] {
        // Each halving of the step cuts the pose error, and over the three
        // halvings by more than first order would (8).
        for w in steps.windows(2) {
            let (coarse, fine) = (at(scheme, w[0]).0, at(scheme, w[1]).0);
            assert!(
                fine < coarse,
                "{scheme:?} {:e}: {fine:e} vs {coarse:e}",
                w[1]
            );
        }
        let (first, last) = (at(scheme, steps[0]).0, at(scheme, steps[3]).0);
        assert!(first > 8.0 * last, "{scheme:?}: {first:e} vs {last:e}");
    }
    // The shipped setting (configs/plant.toml: guarded RK4 at 1e-3 s) under
    // the fast setting's tolerances: 10 um is a third of the LVDT's noise
    // (30 um rms), 0.05 bar the pressure transducers' noise.
    assert_eq!((pc.scheme, pc.step_s), (Rk4, 1e-3));
    let (dq, dp, dx) = at(pc.scheme, pc.step_s);
    assert!(dq < 1e-5 && dp < 5e3 && dx < 1e-4, "{dq:e} {dp:e} {dx:e}");
    // 2e-4 s (the step for end-stop studies' neighbours, and the default
    // before 1e-3 s) under its own, tighter tolerances.
    let (dq, dp, dx) = max_differences(&open_loop_run(Rk4, 2e-4, 2.0), &fine);
    eprintln!("| Rk4 | 2e-4 | {dq:.2e} | {:.2e} | {dx:.2e} |", dp * 1e-5);
    assert!(dq < 1e-7 && dp < 50.0 && dx < 1e-6, "{dq:e} {dp:e} {dx:e}");
}

/// Park the platform on its retracted end stops with the valves fully open
/// downwards: the cap chambers drain into the laminar band around the return
/// pressure, at the smallest volume: the plant's stiffest point
/// (lambda about 2.3e4 1/s). Returns the largest step-to-step jump of any cap
/// pressure over the last 0.1 s, and lambda there.
fn stall_jitter(scheme: IntegratorScheme, step_s: f64, guard: f64) -> (f64, f64) {
    let bottom = Pose::new(0.0, 0.0, 0.90, 0.0, 0.0, 0.0);
    let mut plant = shipped_plant_stepped(&bottom, &plant_config().legs, step_s);
    plant.set_stiffness_limit(guard).unwrap();
    plant.set_scheme(scheme);
    plant.set_valve_commands_v(&[-10.0; 6]).unwrap();
    let n = (0.5 / step_s).round() as usize;
    let tail = (0.1 / step_s).round() as usize;
    let mut prev = plant.state().legs.map(|l| l.p1_pa);
    let mut jump: f64 = 0.0;
    let mut lambda: f64 = 0.0;
    for k in 0..n {
        if plant.step().is_err() {
            return (f64::INFINITY, lambda);
        }
        let now = plant.state().legs.map(|l| l.p1_pa);
        if k >= n - tail {
            for i in 0..6 {
                jump = jump.max((now[i] - prev[i]).abs());
            }
            lambda = lambda.max(plant.stiffest_rate_1_s());
        }
        prev = now;
    }
    (jump, lambda)
}

#[test]
fn stiffness_guard_keeps_the_stiffest_point_stable() {
    use IntegratorScheme::{ExpRk4, Rk4};
    let pc = plant_config();
    let (j_ref, lambda) = stall_jitter(Rk4, 1e-4, f64::INFINITY);
    let (j_plain, _) = stall_jitter(Rk4, 2e-4, f64::INFINITY);
    let (j_guard, _) = stall_jitter(Rk4, 2e-4, 2.5);
    let (j_exp, _) = stall_jitter(ExpRk4, FAST.1, pc.stiffness_limit);
    let (j_exp_bare, _) = stall_jitter(ExpRk4, FAST.1, f64::INFINITY);
    let (j_shipped, _) = stall_jitter(pc.scheme, pc.step_s, pc.stiffness_limit);
    eprintln!(
        "lambda {lambda:.3e} 1/s; P1 jitter: RK4 1e-4 {j_ref:.3e} Pa, RK4 2e-4 {j_plain:.3e} Pa, guarded 2e-4 {j_guard:.3e} Pa, \
         exp-RK4 {:e} s, guard {}: {j_exp:.3e} Pa, exp-RK4 unguarded {j_exp_bare:.3e} Pa, shipped {j_shipped:.3e} Pa",
        FAST.1, pc.stiffness_limit
    );
    assert!(lambda > 1.5e4, "not at the stiff point: {lambda}");
    assert!(
        lambda * 2e-4 > 2.785,
        "plain RK4 at 2e-4 must be beyond its stability limit here"
    );
    // Settled on the stops: pressures still. Plain RK4 beyond its limit rings
    // inside the laminar band instead.
    assert!(j_ref < 10.0, "{j_ref}");
    assert!(j_guard < 10.0, "{j_guard}");
    assert!(j_exp < 10.0, "exp-RK4 at 1e-3 s, guarded: {j_exp}");
    assert!(
        j_shipped < 10.0,
        "shipped {:?} at {:e} s, guarded: {j_shipped}",
        pc.scheme,
        pc.step_s
    );
    assert!(
        j_plain > 100.0 * j_guard.max(1.0),
        "plain RK4 2e-4 did not ring: {j_plain}"
    );
}

mod random_poses {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// Anywhere in a box of the workspace, the at-rest constructor gives a
        /// plant that does not accelerate, and its forces are (J L)^-T G.
        #[test]
        fn at_rest_anywhere(
            x in -0.08f64..0.08, y in -0.08f64..0.08, z in 1.0f64..1.35,
            roll in -0.1f64..0.1, pitch in -0.1f64..0.1, yaw in -0.15f64..0.15,
        ) {
            let pose = Pose::new(x, y, z, roll, pitch, yaw);
            let mut plant = shipped_plant_at(&pose);
            let d = plant.state_derivative();
            prop_assert!(d.velocity.amax() < 1e-8 && d.angular_velocity.amax() < 1e-8, "{:?}", d);
            let g = gravity_by_differences(&mut plant, &pose);
            let f = forces_from_generalized(&pose, &g);
            let out = plant.legs().outputs;
            for i in 0..6 {
                prop_assert!((out[i].force_n - f[i]).abs() < 1e-3, "leg {}: {} vs {}", i, out[i].force_n, f[i]);
            }
        }
    }
}
