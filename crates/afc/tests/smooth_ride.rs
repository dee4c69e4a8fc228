//! A smooth ride on the users' setting (`configs/tuned/`): the AFC on the
//! road-like motion (0.3-2 Hz, six axes, a motion no tuning ran on), in
//! closed loop on the simulated platform with the users' calibration, keeps
//! the payload's acceleration above 5 Hz (`run_metrics::HighPassAccel` on
//! the plant's true pose, the figure `cargo xtask sim` prints as `ax>5 ay>5
//! az>5`) under 15.5 mg per axis with its tracking kept; the same file with
//! the keys of the fix put back (no low-pass on the fuzzy term, the
//! tuning's force gain, no force-error filters, the velocity tracker at 80
//! rad/s, `K_D` a quarter, `Gamma`'s mass entry 3000) rings at 26-36 mg.
//! docs/controller.md "A smooth ride" gives the mechanism.

mod common;

use afc::{ControllerKind, Observer, Record, Scenario, Setup};
use common::{configs, users_setup};
use hal_traits::LEGS;
use run_metrics::{G_M_S2, HighPassAccel};

/// Squared measured leg error summed over the legs, per period.
#[derive(Default)]
struct LegError(Vec<f64>);

impl Observer for LegError {
    fn observe(&mut self, rec: &Record<'_>) {
        let e: f64 = (0..LEGS)
            .map(|i| (rec.estimate.leg_length_m[i] - rec.reference.leg_length_m[i]).powi(2))
            .sum();
        self.0.push(e);
    }
}

/// The AFC on `scenario`: acceleration above 5 Hz per axis (mg, after the
/// first second) and the measured leg RMS (mm).
fn ride(setup: &Setup, scenario: &Scenario) -> ([f64; 3], f64) {
    let mut log = LegError::default();
    // The plant's true pose at every tick, for the smoothness figure.
    let sim = common::run(setup, scenario, ControllerKind::Afc, &mut log, true);
    let mut accel: [HighPassAccel; 3] =
        core::array::from_fn(|_| HighPassAccel::new(scenario.period_s, 5.0, 1.0).unwrap());
    for t in sim.truth() {
        for (axis, a) in accel.iter_mut().enumerate() {
            a.push(t.pose[axis]);
        }
    }
    let mg = accel.map(|a| a.rms() / G_M_S2 * 1e3);
    let leg_mm = (log.0.iter().sum::<f64>() / (LEGS * log.0.len()) as f64).sqrt() * 1e3;
    (mg, leg_mm)
}

#[test]
fn users_afc_rides_road_like_motion_under_15_5_mg_per_axis_with_its_tracking_kept() {
    let s = Scenario::load(configs().join("scenarios/road-like.toml")).unwrap();
    let users = users_setup();
    assert!(
        users.settings.fuzzy.lowpass_hz > 0.0,
        "the users' file low-passes the fuzzy term"
    );
    let (mg, leg) = ride(&users, &s);
    let mut before = users_setup();
    before.settings.fuzzy.lowpass_hz = 0.0;
    before.settings.actuator.force_gain_per_s = 95.760328;
    before.settings.actuator.force_error_smoothing = 0.0;
    before.settings.actuator.force_error_common_biquad = None;
    before.settings.estimator.velocity_bandwidth_rad_s = 80.0;
    before.settings.adaptive.gains.kd /= 2.0;
    before.settings.adaptive.gains.gamma[0] = 3000.0;
    let (mg_before, leg_before) = ride(&before, &s);
    println!(
        "road-like, users' AFC: {:.1} / {:.1} / {:.1} mg above 5 Hz, measured leg RMS {leg:.3} mm; \
         before the fix {:.1} / {:.1} / {:.1} mg, {leg_before:.3} mm",
        mg[0], mg[1], mg[2], mg_before[0], mg_before[1], mg_before[2]
    );
    // Measured (plant step 1e-3 s): 14.4 / 14.7 / 14.9 mg, 0.165 mm; before
    // 27.6 / 25.5 / 35.7 mg, 0.156 mm.
    for axis in 0..3 {
        assert!(mg[axis] < 15.5, "axis {axis}: {} mg", mg[axis]);
        assert!(
            mg_before[axis] > 24.0,
            "before, axis {axis}: {} mg",
            mg_before[axis]
        );
    }
    assert!(leg < 1.07 * leg_before, "{leg} mm against {leg_before} mm");
}
