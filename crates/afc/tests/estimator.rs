//! The state estimator on stewart-kin's forward kinematics: it recovers the
//! pose, warm-starts, and turns each kind of forward-kinematics failure into
//! the `ControlError` a supervisor can act on; the loop nulls and disables
//! the valves on them.

use afc::{
    ControlError, ControllerKind, Estimate, EstimatorError, LoopError, NoObserver, Setup,
    StateEstimator, control_loop,
};
use hal_sim::SimRig;
use stewart_kin::{FkError, Pose, Vector6};

fn configs() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn setup() -> Setup {
    Setup::load(configs()).unwrap()
}

fn update(est: &mut StateEstimator, legs: &Vector6) -> Result<Estimate, ControlError> {
    let mut e = Estimate::default();
    est.update(legs, &Vector6::repeat(400.0), None, &mut e)?;
    Ok(e)
}

#[test]
fn recovers_the_pose_along_a_motion_with_warm_starts() {
    let s = setup();
    let g = *s.geometry();
    let mut est = s.estimator(0.01).unwrap();
    let home = g.home();
    let mut worst_iterations = 0;
    for k in 0..200 {
        let t = k as f64 * 0.01;
        let w = std::f64::consts::TAU * 0.5 * t;
        let pose = Pose::new(
            0.05 * w.sin(),
            0.03 * w.cos(),
            home.position_m.z + 0.1 * w.sin(),
            0.05 * w.sin(),
            -0.04 * w.cos(),
            0.08 * w.sin(),
        );
        let legs = g.leg_lengths(&pose).unwrap();
        let e = update(&mut est, &legs).unwrap();
        let err = (e.q - pose.to_vector()).amax();
        assert!(err < 1e-8, "k = {k}: pose error {err}");
        assert!(e.fk_residual_m <= s.settings.estimator.fk_tolerance_m);
        // J L is the one at the solution.
        let jl = g.inverse_kinematics(&pose).unwrap().jacobian_l();
        assert!((e.jl - jl).amax() < 1e-6);
        if k > 0 {
            worst_iterations = worst_iterations.max(e.fk_iterations);
        }
    }
    // Warm-started 10 ms apart: a couple of Newton steps.
    assert!(worst_iterations <= 3, "{worst_iterations}");
}

#[test]
fn nan_leg_is_named_and_leaves_the_state_alone() {
    let s = setup();
    let g = *s.geometry();
    let mut est = s.estimator(0.01).unwrap();
    let pose = Pose::new(0.01, 0.0, g.home().position_m.z + 0.02, 0.0, 0.0, 0.0);
    let legs = g.leg_lengths(&pose).unwrap();
    update(&mut est, &legs).unwrap();
    let mut bad = legs;
    bad[3] = f64::NAN;
    let err = update(&mut est, &bad).unwrap_err();
    assert_eq!(err, ControlError::NonFiniteLegLength { leg: 3 });
    assert!(err.to_string().contains("leg 4"), "{err}");
    // The warm start survived: the same lengths again solve at once.
    let e = update(&mut est, &legs).unwrap();
    assert_eq!(e.fk_iterations, 0);
}

#[test]
fn inconsistent_legs_give_no_pose_naming_the_leg() {
    let s = setup();
    let g = *s.geometry();
    let mut est = s.estimator(0.01).unwrap();
    let home_legs = g.leg_lengths(&g.home()).unwrap();

    // One LVDT reading 3 m: impossible next to its neighbour.
    let mut legs = home_legs;
    legs[0] = 3.0;
    match update(&mut est, &legs).unwrap_err() {
        ControlError::NoPose {
            leg: 0,
            cause: FkError::IncompatibleLegs { .. },
        } => {}
        other => panic!("expected NoPose on leg 1, got {other:?}"),
    }

    // One leg at half a metre: the fit stalls with centimetres left.
    let mut legs = home_legs;
    legs[0] = 0.5;
    let err = update(&mut est, &legs).unwrap_err();
    println!("{err}");
    match err {
        ControlError::NoPose {
            cause: FkError::NoPose { residual_m, .. },
            ..
        } => assert!(residual_m > 0.01, "{err}"),
        other => panic!("expected NoPose (stalled fit), got {other:?}"),
    }
    assert!(err.to_string().contains("fit no pose"), "{err}");

    // A negative length.
    let mut legs = home_legs;
    legs[5] = -0.1;
    assert!(matches!(
        update(&mut est, &legs),
        Err(ControlError::NoPose { leg: 5, .. })
    ));
}

#[test]
fn iteration_cap_is_a_non_convergence_error() {
    let mut s = setup();
    s.settings.estimator.fk_max_iterations = 1;
    s.settings.estimator.fk_tolerance_m = 1e-13;
    let g = *s.geometry();
    let mut est = s.estimator(0.01).unwrap();
    let far = Pose::new(0.12, -0.1, 1.35, 0.15, -0.1, 0.3);
    let legs = g.leg_lengths(&far).unwrap();
    match update(&mut est, &legs).unwrap_err() {
        ControlError::ForwardKinematics {
            iterations: 1,
            residual_m,
            tolerance_m,
        } => {
            assert!(residual_m > tolerance_m);
            assert_eq!(tolerance_m, 1e-13);
        }
        other => panic!("expected ForwardKinematics, got {other:?}"),
    }
}

#[test]
fn unusable_fk_settings_are_refused_at_setup() {
    let mut s = setup();
    s.settings.estimator.fk_tolerance_m = 1e-15;
    match s.estimator(0.01) {
        Err(afc::SetupError::Estimator(EstimatorError::ForwardKinematics(
            FkError::InvalidOptions { .. },
        ))) => {}
        other => panic!("expected an FK options refusal, got {other:?}"),
    }
}

#[test]
fn non_finite_warm_start_is_an_estimator_fault() {
    let s = setup();
    let g = *s.geometry();
    let mut est = s.estimator(0.01).unwrap();
    est.reset(Pose::new(f64::NAN, 0.0, 1.2, 0.0, 0.0, 0.0));
    let legs = g.leg_lengths(&g.home()).unwrap();
    assert!(matches!(
        update(&mut est, &legs),
        Err(ControlError::EstimatorState {
            cause: FkError::NonFinite { .. }
        })
    ));
    // A good warm start recovers.
    est.reset(g.home());
    assert!(update(&mut est, &legs).is_ok());
}

/// A calibration that makes leg 2 read a metre too long: the loop stops at
/// the first period with `NoPose`, the valves nulled and disabled.
#[test]
fn loop_stops_safely_when_the_legs_fit_no_pose() {
    let s = setup();
    let scenario = afc::Scenario::load(configs().join("scenarios/paper-sine.toml")).unwrap();
    let mut reference = s.reference(&scenario).unwrap();
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let mut rig = SimRig::from_config_dir(configs(), Some(&Pose::from_vector(&q0))).unwrap();
    rig.set_period_s(scenario.period_s).unwrap();
    let mut ctl = s
        .controller(ControllerKind::Afc, scenario.period_s, &s.model_error(None))
        .unwrap();
    let mut est = s.estimator(scenario.period_s).unwrap();
    let mut settings = s.loop_settings(50);
    settings.lvdt.offset_m[1] += 1.0;
    let err = control_loop::run(
        &mut rig,
        &mut ctl,
        &mut est,
        &mut reference,
        &settings,
        &mut NoObserver,
    )
    .unwrap_err();
    println!("{err}");
    match err {
        LoopError::Control {
            t_s,
            error: ControlError::NoPose { leg, .. },
        } => {
            assert_eq!(t_s, 0.0);
            assert!(leg <= 1, "suspect leg {}", leg + 1);
        }
        other => panic!("expected NoPose, got {other:?}"),
    }
    assert!(!rig.valves_enabled());
    assert!(rig.dac_v().iter().all(|v| *v == 0.0), "{:?}", rig.dac_v());
}
