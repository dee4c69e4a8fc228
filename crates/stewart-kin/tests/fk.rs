//! Forward kinematics: it inverts inverse kinematics over the workspace, warm
//! starts converge fast, and each kind of failure gives its own error.

use proptest::prelude::*;
use stewart_kin::{FkError, FkOptions, Geometry, PlatformConfig, Pose, Vector6};

const CONFIG: &str = include_str!("../../../configs/geometry.toml");

fn reference() -> Geometry {
    Geometry::from_toml_str(CONFIG, "configs/geometry.toml").unwrap()
}

fn options() -> FkOptions {
    PlatformConfig::from_toml_str(CONFIG, "geometry.toml")
        .unwrap()
        .forward_kinematics
}

fn pose_strategy() -> impl Strategy<Value = Pose> {
    (
        -0.15..0.15f64,
        -0.15..0.15f64,
        0.95..1.40f64,
        -0.2..0.2f64,
        -0.2..0.2f64,
        -0.4..0.4f64,
    )
        .prop_map(|(x, y, z, r, p, w)| Pose::new(x, y, z, r, p, w))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// FK(IK(q)) = q within 1e-9 m / 1e-9 rad, cold-started from home.
    #[test]
    fn fk_inverts_ik_from_home(pose in pose_strategy()) {
        let g = reference();
        let lengths = g.leg_lengths(&pose).unwrap();
        let sol = g.forward_kinematics_from_home(&lengths, &options()).unwrap();
        let err = (sol.pose.to_vector() - pose.to_vector()).amax();
        prop_assert!(err < 1e-9, "pose error {} after {} iterations", err, sol.iterations);
        prop_assert!(sol.residual_m <= options().tolerance_m);
        prop_assert!((sol.legs.lengths_m - lengths).amax() <= options().tolerance_m);
    }

    /// Warm start from the pose 10 ms earlier at up to 0.5 m/s and 1 rad/s per
    /// axis: a couple of Newton steps.
    #[test]
    fn warm_start_converges_in_few_iterations(
        pose in pose_strategy(), rate in prop::array::uniform6(-1.0..1.0f64)
    ) {
        let g = reference();
        let mut v = Vector6::from(rate);
        for k in 0..3 { v[k] *= 0.5; }
        let previous = pose.offset(&(-v * 0.01));
        let lengths = g.leg_lengths(&pose).unwrap();
        let sol = g.forward_kinematics(&lengths, &previous, &options()).unwrap();
        prop_assert!((sol.pose.to_vector() - pose.to_vector()).amax() < 1e-9);
        prop_assert!(sol.iterations <= 3, "{} iterations", sol.iterations);
    }
}

#[test]
fn exact_guess_needs_no_iteration() {
    let g = reference();
    let lengths = g.leg_lengths(&g.home()).unwrap();
    let sol = g
        .forward_kinematics_from_home(&lengths, &options())
        .unwrap();
    assert_eq!(sol.iterations, 0);
    assert_eq!(sol.pose, g.home());
}

#[test]
fn sensor_noise_still_gives_a_pose() {
    // Six lengths with millimetre errors are still six independent equations:
    // a nearby pose fits them exactly.
    let g = reference();
    let pose = Pose::new(0.02, 0.05, 1.3, 0.03, -0.02, 0.1);
    let noise = Vector6::new(1e-3, -2e-3, 0.5e-3, 0.0, 1.5e-3, -1e-3);
    let lengths = g.leg_lengths(&pose).unwrap() + noise;
    let sol = g.forward_kinematics(&lengths, &pose, &options()).unwrap();
    assert!((sol.legs.lengths_m - lengths).amax() < 1e-10);
    assert!((sol.pose.to_vector() - pose.to_vector()).amax() < 0.02);
}

#[test]
fn nan_input_is_refused() {
    let g = reference();
    let mut lengths = g.leg_lengths(&g.home()).unwrap();
    lengths[4] = f64::NAN;
    assert_eq!(
        g.forward_kinematics_from_home(&lengths, &options()),
        Err(FkError::NonFinite {
            what: "leg lengths"
        })
    );
    let lengths = g.leg_lengths(&g.home()).unwrap();
    let guess = Pose::new(0.0, f64::NAN, 1.2, 0.0, 0.0, 0.0);
    assert_eq!(
        g.forward_kinematics(&lengths, &guess, &options()),
        Err(FkError::NonFinite {
            what: "initial pose"
        })
    );
    let mut negative = lengths;
    negative[2] = -1.0;
    assert!(matches!(
        g.forward_kinematics_from_home(&negative, &options()),
        Err(FkError::NonPositiveLength { leg: 2, .. })
    ));
}

/// Legs of 0.1 m cannot carry this platform: platform joints 1 and 2 are 0.766 m
/// apart, base joints 1 and 2 only 0.278 m, so two 0.1 m legs cannot reach.
/// Found by the pairwise check before any iteration.
#[test]
fn incompatible_lengths_are_found_before_iterating() {
    let g = reference();
    let p = g.platform_joints_m();
    let b = g.base_joints_m();
    assert!((p[0] - p[1]).norm() > (b[0] - b[1]).norm() + 0.2);
    let err = g
        .forward_kinematics_from_home(&Vector6::repeat(0.1), &options())
        .unwrap_err();
    assert!(
        matches!(
            err,
            FkError::IncompatibleLegs {
                first: 0,
                second: 1,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.is_no_pose());

    // One leg far too long for its neighbour: leg 1 at 3 m, leg 2 at 1.283 m,
    // base joints 0.278 m apart, so their platform joints are at least
    // 3 - 1.283 - 0.278 = 1.439 m apart, not 0.766 m.
    let mut lengths = g.leg_lengths(&g.home()).unwrap();
    lengths[0] = 3.0;
    let err = g
        .forward_kinematics_from_home(&lengths, &options())
        .unwrap_err();
    match err {
        FkError::IncompatibleLegs {
            first: 0,
            second: 1,
            min_distance_m,
            ..
        } => assert!((min_distance_m - (3.0 - lengths[1] - (b[0] - b[1]).norm())).abs() < 1e-12),
        other => panic!("expected IncompatibleLegs, got {other:?}"),
    }
    assert!(err.to_string().contains("describe no pose"), "{err}");
}

/// Lengths that pass the pairwise check but that no pose near home fits (leg 1
/// at half a metre, the others at home length): the iteration stalls at a
/// least-squares minimum with centimetres of residual and says so, rather than
/// running to the cap or returning a wrong pose.
#[test]
fn stalled_fit_reports_no_pose() {
    let g = reference();
    let mut lengths = g.leg_lengths(&g.home()).unwrap();
    lengths[0] = 0.5;
    let err = g
        .forward_kinematics_from_home(&lengths, &options())
        .unwrap_err();
    match err {
        FkError::NoPose {
            residual_m,
            iterations,
            ..
        } => {
            assert!(residual_m > 0.01, "{err}");
            assert!(iterations < options().max_iterations);
        }
        other => panic!("expected NoPose, got {other:?}"),
    }
    assert!(err.is_no_pose());
}

#[test]
fn iteration_cap_gives_not_converged() {
    let g = reference();
    let far = Pose::new(0.12, -0.1, 1.35, 0.15, -0.1, 0.3);
    let lengths = g.leg_lengths(&far).unwrap();
    let one = FkOptions {
        max_iterations: 1,
        ..options()
    };
    let err = g.forward_kinematics_from_home(&lengths, &one).unwrap_err();
    assert!(
        matches!(err, FkError::NotConverged { iterations: 1, .. }),
        "{err:?}"
    );
    let bad = FkOptions {
        tolerance_m: 0.0,
        ..options()
    };
    assert!(matches!(
        g.forward_kinematics_from_home(&lengths, &bad),
        Err(FkError::InvalidOptions { .. })
    ));
}

/// The warm start with its own inverse kinematics and factors follows a 1 Hz
/// heave-roll-yaw motion sampled every 10 ms exactly as the plain warm start
/// from the previous pose does (same pose, legs, iterations, to the bit), and
/// its factors give the leg forces of a factorisation of `(J L)^T`.
#[test]
fn warm_start_with_factors_equals_the_plain_warm_start_to_the_bit() {
    let g = reference();
    let opts = options();
    let home = g.home();
    let mut plain = home;
    let mut warm = stewart_kin::FkWarmStart::from_solution(
        &g.forward_kinematics(&g.leg_lengths(&home).unwrap(), &home, &opts)
            .unwrap(),
    );
    let mut iterations = 0;
    for k in 1..200 {
        let t = k as f64 * 0.01;
        let s = (std::f64::consts::TAU * t).sin();
        let pose = Pose::new(
            0.02 * s,
            0.0,
            home.position_m.z + 0.08 * s,
            0.05 * s,
            0.0,
            0.1 * s,
        );
        let lengths = g.leg_lengths(&pose).unwrap();
        let a = g.forward_kinematics(&lengths, &plain, &opts).unwrap();
        let b = g.forward_kinematics_warm(&lengths, &warm, &opts).unwrap();
        assert_eq!(a, b, "sample {k}");
        iterations += b.iterations;
        plain = a.pose;
        warm = stewart_kin::FkWarmStart::from_solution(&b);
        assert_eq!(*warm.jl(), b.legs.jacobian_l());
        let tau = Vector6::new(10.0, -20.0, 2000.0, 50.0, -30.0, 5.0);
        let f = stewart_kin::leg_forces_from_factored(warm.jl_lu(), &tau).unwrap();
        let reference = warm.jl().transpose().lu().solve(&tau).unwrap();
        assert!(
            (f - reference).amax() < 1e-9 * reference.amax(),
            "sample {k}"
        );
    }
    // The motion made the iteration work (not every sample a zero-step fit).
    assert!(iterations >= 199, "{iterations}");
}

/// Advancing a warm start in place gives the warm start that the solution
/// of `forward_kinematics_warm` makes (pose, legs, `J L`, factors, to the
/// bit) along a moving pose, and a refused solve leaves it as it was.
#[test]
fn advancing_in_place_equals_the_warm_solution_and_an_error_changes_nothing() {
    let g = reference();
    let opts = options();
    let home = g.home();
    let start = g
        .forward_kinematics(&g.leg_lengths(&home).unwrap(), &home, &opts)
        .unwrap();
    let mut moved = stewart_kin::FkWarmStart::from_solution(&start);
    let mut advanced = moved;
    let mut iterations = 0;
    for k in 1..200 {
        let t = k as f64 * 0.01;
        let s = (std::f64::consts::TAU * t).sin();
        let pose = Pose::new(
            0.03 * s,
            -0.02 * s,
            home.position_m.z + 0.08 * s,
            0.04 * s,
            0.02,
            0.1 * s,
        );
        let lengths = g.leg_lengths(&pose).unwrap();
        let b = g.forward_kinematics_warm(&lengths, &moved, &opts).unwrap();
        moved.set_solution(&b);
        let stats = advanced.advance(&g, &lengths, &opts).unwrap();
        assert_eq!(advanced, moved, "sample {k}");
        assert_eq!(
            (stats.iterations, stats.residual_m),
            (b.iterations, b.residual_m)
        );
        assert_eq!(*advanced.legs(), b.legs, "sample {k}");
        iterations += stats.iterations;
    }
    assert!(iterations >= 199, "{iterations}");
    // Refused: a NaN length, lengths no pose has; the warm start is unchanged
    // and still advances as before.
    let before = advanced;
    let mut nan = g.leg_lengths(&home).unwrap();
    nan[2] = f64::NAN;
    assert!(advanced.advance(&g, &nan, &opts).is_err());
    let mut apart = g.leg_lengths(&home).unwrap();
    apart[0] *= 3.0;
    assert!(matches!(
        advanced.advance(&g, &apart, &opts),
        Err(FkError::IncompatibleLegs { .. } | FkError::NoPose { .. })
    ));
    assert_eq!(advanced, before);
    let lengths = g.leg_lengths(&home).unwrap();
    assert_eq!(
        advanced
            .advance(&g, &lengths, &opts)
            .map(|_| *advanced.pose()),
        g.forward_kinematics_warm(&lengths, &before, &opts)
            .map(|s| s.pose)
    );
}
