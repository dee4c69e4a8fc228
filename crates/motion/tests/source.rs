//! Motion sources and the shared checks on the shipped geometry
//! (`configs/geometry.toml`): derivatives against finite differences, leg rates
//! against differenced leg lengths, typed refusals, and the 0.45 m heave step
//! through the shaper staying inside the workspace and below the valves' leg speed.
use motion::{AxisLimits, MotionError, MotionSample, MotionSource, Shaper, Sines, WorkspaceCheck};
use stewart_kin::{Geometry, Vector6};

fn geometry() -> Geometry {
    Geometry::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/geometry.toml"
    ))
    .unwrap()
}

fn sines(g: &Geometry) -> Sines {
    Sines {
        centre: g.home().to_vector(),
        amplitude: Vector6::new(0.05, 0.04, 0.1, 0.05, 0.04, 0.06),
        frequency_hz: Vector6::new(0.5, 0.7, 1.0, 0.3, 0.9, 1.3),
        phase_rad: Vector6::new(0.0, 0.5, 1.0, 1.5, 2.0, 2.5),
    }
}

#[test]
fn sines_derivatives_and_leg_rates_match_finite_differences() {
    let g = geometry();
    let check = WorkspaceCheck::new(g, 0.01);
    let mut src = sines(&g);
    let h = 1e-5;
    for k in 0..50 {
        let t = 0.037 * k as f64;
        let c = check.sample(&mut src, t).unwrap();
        let (m, p) = (
            check.sample(&mut src, t - h).unwrap(),
            check.sample(&mut src, t + h).unwrap(),
        );
        let v_fd = (p.sample.pose - m.sample.pose) / (2.0 * h);
        let a_fd = (p.sample.velocity - m.sample.velocity) / (2.0 * h);
        let l_fd = (p.leg_length_m - m.leg_length_m) / (2.0 * h);
        assert!((v_fd - c.sample.velocity).amax() < 1e-7, "velocity at {t}");
        assert!(
            (a_fd - c.sample.acceleration).amax() < 1e-5,
            "acceleration at {t}"
        );
        assert!((l_fd - c.leg_rate_mps).amax() < 1e-7, "leg rate at {t}");
    }
}

#[test]
fn refusals_are_typed_and_name_the_cause() {
    let g = geometry();
    let check = WorkspaceCheck::new(g, 0.01);
    let home = MotionSample {
        pose: g.home().to_vector(),
        velocity: Vector6::zeros(),
        acceleration: Vector6::zeros(),
    };
    assert!(check.check(0.0, &home).is_ok());
    let mut nan = home;
    nan.velocity[2] = f64::NAN;
    assert_eq!(
        check.check(1.0, &nan),
        Err(MotionError::NonFinite {
            t_s: 1.0,
            what: "velocity"
        })
    );
    assert!(matches!(
        check.check(f64::INFINITY, &home),
        Err(MotionError::NonFinite { what: "time", .. })
    ));
    let mut far = home;
    far.pose[2] = 2.5;
    assert!(matches!(
        check.check(2.0, &far),
        Err(MotionError::Unreachable { t_s: 2.0, .. })
    ));
    // Legs are 1.60 m long at most: find a heave inside the stroke but within 10 mm of its end.
    let mut near = home;
    let mut z = g.home().to_vector()[2];
    while check.check(0.0, &near).is_ok() {
        z += 1e-4;
        near.pose[2] = z;
    }
    let err = check.check(3.0, &near).unwrap_err();
    assert!(
        matches!(err, MotionError::InsideMargin { t_s: 3.0, length_m, .. } if length_m > 1.59 && length_m <= 1.60),
        "{err}"
    );
    assert!(
        WorkspaceCheck::new(g, 0.0).check(3.0, &near).is_ok(),
        "no margin: still in stroke"
    );
}

/// The 0.45 m heave step z 0.92 -> 1.37 m through the shaper at 1 kHz (limits of
/// docs/motion.md): every sample inside the workspace with a 10 mm margin, the
/// peak leg speed (J L q_dot) below the valve-limited 1.52 m/s (retracting
/// against the payload) and 1.83 m/s (extending).
#[test]
fn shaped_heave_step_stays_in_workspace_and_below_valve_speed() {
    let g = geometry();
    let check = WorkspaceCheck::new(g, 0.01);
    let lim = AxisLimits::new(0.75, 10.0, 200.0).unwrap();
    let mut q0 = g.home().to_vector();
    q0[2] = 0.92;
    let mut shaper = Shaper::<6>::new([lim; 6], 1e-3, q0.into()).unwrap();
    let mut target: [f64; 6] = q0.into();
    target[2] = 1.37;
    let mut peak_leg = 0.0f64;
    for k in 0..1000 {
        let st = *shaper.step(&target).unwrap();
        let s = MotionSample {
            pose: Vector6::from_fn(|i, _| st[i].position),
            velocity: Vector6::from_fn(|i, _| st[i].velocity),
            acceleration: Vector6::from_fn(|i, _| st[i].acceleration),
        };
        let c = check.check(k as f64 * 1e-3, &s).unwrap();
        peak_leg = peak_leg.max(c.leg_rate_mps.amax());
    }
    assert!((shaper.state()[2].position - 1.37).abs() < 1e-6);
    assert!(
        peak_leg > 0.5 && peak_leg < 1.52,
        "peak leg speed {peak_leg} m/s"
    );
}

/// A source that refuses: the check passes its error through.
struct Empty;
impl MotionSource for Empty {
    fn sample(&mut self, t_s: f64) -> Result<MotionSample, MotionError> {
        Err(MotionError::OutOfRange {
            t_s,
            start_s: 0.0,
            end_s: 0.0,
        })
    }
}

#[test]
fn source_errors_pass_through() {
    let check = WorkspaceCheck::new(geometry(), 0.01);
    assert!(matches!(
        check.sample(&mut Empty, 1.0),
        Err(MotionError::OutOfRange { .. })
    ));
    let mut s: Box<dyn MotionSource> = Box::new(sines(&geometry()));
    assert!(check.sample(s.as_mut(), 0.3).is_ok());
}

/// The single-axis reach puts a leg on the margin's edge (or is the cap): at the reach the
/// nearest leg is within 1e-6 m of `stroke end - margin`, a millimetre (or
/// milliradian) further is refused, and heave up and down reach the stroke's
/// two ends with all six legs equal (the analytic case).
#[test]
fn the_reach_along_each_axis_ends_on_the_margin() {
    let g = geometry();
    let margin = 0.01;
    let check = WorkspaceCheck::new(g, margin);
    let s = g.stroke();
    let at = |axis: usize, a: f64| {
        let mut pose = g.home().to_vector();
        pose[axis] += a;
        MotionSample {
            pose,
            velocity: Vector6::zeros(),
            acceleration: Vector6::zeros(),
        }
    };
    for axis in 0..6 {
        for positive in [true, false] {
            let r = check.reach(axis, positive).unwrap();
            let a = if positive { r } else { -r };
            assert!(r > 0.01, "axis {axis}: {r}");
            if r == motion::source::REACH_CAP {
                // Yaw on the shipped geometry: 1 rad is still inside.
                assert!(check.check(0.0, &at(axis, a)).is_ok());
                continue;
            }
            let legs = check.check(0.0, &at(axis, a)).unwrap().leg_length_m;
            let edge = legs
                .iter()
                .map(|l| (l - (s.min_length_m + margin)).min(s.max_length_m - margin - l))
                .fold(f64::INFINITY, f64::min);
            assert!(
                (0.0..1e-6).contains(&edge),
                "axis {axis} {positive}: {edge} m from the margin"
            );
            assert!(check.check(0.0, &at(axis, a * (1.0 + 1e-3))).is_err());
        }
    }
    let up = check
        .check(0.0, &at(2, check.reach(2, true).unwrap()))
        .unwrap();
    let down = check
        .check(0.0, &at(2, -check.reach(2, false).unwrap()))
        .unwrap();
    for l in 0..6 {
        assert!((up.leg_length_m[l] - (s.max_length_m - margin)).abs() < 1e-6);
        assert!((down.leg_length_m[l] - (s.min_length_m + margin)).abs() < 1e-6);
    }
    assert_eq!(check.reach(6, true), None);
}
