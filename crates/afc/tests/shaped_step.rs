//! The shaping criterion: a 0.45 m heave step commanded through the jerk-limited
//! shaper (`motion::Shaper`, limits of `configs/shaping.toml`) in closed loop on the
//! simulated plant with the AFC: it reaches the target with no valve saturation
//! and no overshoot beyond 1 mm, in about the time the limits allow, whenever the
//! controller knows its valves (identified, or fitted online at the paper's 20 %
//! model error); the same step raw (the paper's) saturates the valves. The
//! loop is composed here (sense, reference, act, as `control_loop::run` does) since
//! `run` takes the built-in scenarios only. Figures: docs/motion.md, docs/results.md.

use afc::{ControlLoop, ControllerKind, ReferenceSample, Scenario, Setup};
use hal_sim::SimRig;
use hal_traits::{TimeBase, ValveCommand, ValveOutputs};
use motion::{ShapingConfig, rest_to_rest_time_s};
use stewart_kin::{Pose, Vector6};

fn configs() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

const FROM_Z: f64 = 0.92;
const TO_Z: f64 = 1.37;
const AT_S: f64 = 0.5;

/// What the controller knows of its valves.
#[derive(Clone, Copy, PartialEq)]
enum Setting {
    /// `configs/tuned/`: identified valve gains, tuned gains (the users').
    Users,
    /// The paper's: the datasheet flow gain, believed 20 % low.
    Paper,
    /// The paper's 20 % error with the online flow-gain fit
    /// (`[actuator.flow_gain_adaptation] enabled`).
    PaperFitted,
}

impl Setting {
    fn name(self) -> &'static str {
        match self {
            Setting::Users => "users' setting (identified valves, tuned)",
            Setting::Paper => "paper's setting (20 % model error)",
            Setting::PaperFitted => "paper's setting with the flow-gain fit",
        }
    }
}

/// One closed-loop run of the step; `shaped` passes the target through the shaper.
/// Returns the measured heave (FK of the calibrated legs) per period and whether
/// any leg's command saturated.
fn run(shaped: bool, setting: Setting) -> (Vec<f64>, bool, f64) {
    let mut setup = Setup::load(configs()).unwrap();
    match setting {
        Setting::Users => {
            setup.settings =
                afc::ControllerSettings::load(configs().join("tuned/controller.toml")).unwrap();
            setup.calibration =
                afc::Calibration::load(configs().join("tuned/calibration.toml")).unwrap();
        }
        Setting::Paper => {}
        Setting::PaperFitted => {
            let fit = setup.settings.actuator.flow_gain.as_mut();
            fit.expect("controller.toml has [actuator.flow_gain_adaptation]")
                .enabled = true;
        }
    }
    let mut scenario = Scenario::load(configs().join("scenarios/paper-step-1ms.toml")).unwrap();
    scenario.duration_s = 2.5;
    let dt = scenario.period_s;
    let from = Vector6::new(0.0, 0.0, FROM_Z, 0.0, 0.0, 0.0);
    let to = Vector6::new(0.0, 0.0, TO_Z, 0.0, 0.0, 0.0);
    let geometry = setup.platform.geometry;
    let mut rig = SimRig::from_config_dir(configs(), Some(&Pose::from_vector(&from))).unwrap();
    rig.set_period_s(dt).unwrap();
    let kind = ControllerKind::Afc;
    let mut ctl = setup
        .controller(kind, dt, &setup.model_error(Some(0.2)))
        .unwrap();
    let mut est = setup.estimator(dt).unwrap();
    let settings = setup.loop_settings_for(kind, scenario.periods());
    let cfg = ShapingConfig::load(configs().join("shaping.toml")).unwrap();
    let mut shaper = cfg.pose_shaper(dt, from.into()).unwrap();

    rig.write_valves(&ValveCommand::NULL).unwrap();
    rig.set_valve_enable(true).unwrap();
    let mut cycle = ControlLoop::new();
    let mut t_s = 0.0;
    let (mut z, mut saturated, mut peak_leg_rate) = (vec![], false, 0.0f64);
    for period in 0..scenario.periods() {
        cycle
            .sense(&mut rig, &settings, &mut est, period, t_s)
            .unwrap();
        let target = if t_s < AT_S { from } else { to };
        let mut r = ReferenceSample::default();
        if shaped {
            let st = shaper.step(&target.into()).unwrap();
            for (k, a) in st.iter().enumerate() {
                (r.q[k], r.q_dot[k], r.q_ddot[k]) = (a.position, a.velocity, a.acceleration);
            }
        } else {
            r.q = target;
        }
        let legs = geometry
            .inverse_kinematics(&Pose::from_vector(&r.q))
            .unwrap();
        r.leg_length_m = legs.lengths_m;
        r.leg_rate_mps = legs.jacobian_l() * r.q_dot;
        peak_leg_rate = peak_leg_rate.max(r.leg_rate_mps.amax());
        let out = cycle
            .act(|c| rig.write_valves(c), &mut ctl, &r, period, t_s)
            .unwrap();
        saturated |= out.saturated.iter().any(|&s| s);
        z.push(cycle.reading().estimate.q[2]);

        rig.heartbeat().unwrap();
        t_s = rig.wait_next_period().unwrap().t_s;
    }
    (z, saturated, peak_leg_rate)
}

/// Rise 10-90 %, settling into +-1 mm for good, overshoot (m) of a step trace
/// sampled every `dt` from t = 0, the step at `AT_S`.
fn step_figures(z: &[f64], dt: f64) -> (f64, f64, f64) {
    let d = TO_Z - FROM_Z;
    let after = |x: f64| z.iter().position(|&v| v >= x).map(|i| i as f64 * dt);
    let rise = after(FROM_Z + 0.9 * d).unwrap() - after(FROM_Z + 0.1 * d).unwrap();
    let last_out = z.iter().rposition(|&v| (v - TO_Z).abs() > 1e-3).unwrap();
    let settle = (last_out + 1) as f64 * dt - AT_S;
    let over = z
        .iter()
        .map(|&v| v - TO_Z)
        .fold(f64::MIN, f64::max)
        .max(0.0);
    (rise, settle, over)
}

/// Runs shaped and raw in one setting; prints and returns the figures.
fn figures(setting: Setting) -> [(f64, f64, f64, bool); 2] {
    let dt = 1e-3;
    let (zs, sat_s, leg_rate) = run(true, setting);
    let (zr, sat_r, _) = run(false, setting);
    let (rise_s, settle_s, over_s) = step_figures(&zs, dt);
    let (rise_r, settle_r, over_r) = step_figures(&zr, dt);
    let name = setting.name();
    println!(
        "0.45 m heave step, AFC, {name}, 1 ms: shaped rise {rise_s:.3} s, settle (1 mm) {settle_s:.3} s, \
         overshoot {:.3} mm, saturated {sat_s}, peak leg rate {leg_rate:.3} m/s; \
         raw rise {rise_r:.3} s, settle {settle_r:.3} s, overshoot {:.3} mm, saturated {sat_r}",
        over_s * 1e3,
        over_r * 1e3
    );
    [
        (rise_s, settle_s, over_s, sat_s),
        (rise_r, settle_r, over_r, sat_r),
    ]
}

fn limits_allow_s() -> f64 {
    let cfg = ShapingConfig::load(configs().join("shaping.toml")).unwrap();
    rest_to_rest_time_s(TO_Z - FROM_Z, &cfg.pose[2])
}

/// The criterion: no saturation, overshoot <= 1 mm, settled into +-1 mm in the
/// time the limits allow (the reference's own 0.725 s; +-1 mm is reached a
/// little before the reference ends), rise that of the reference. The raw step
/// saturates.
fn assert_criterion(setting: Setting) {
    let [(rise, settle, over, sat), (_, _, _, sat_raw)] = figures(setting);
    let t_lim = limits_allow_s();
    assert!(!sat, "the shaped step saturated a valve");
    assert!(over <= 1e-3, "shaped overshoot {over} m");
    assert!(
        settle <= t_lim + 0.05,
        "settled at {settle} s, limits allow {t_lim} s"
    );
    assert!(
        settle >= t_lim - 0.1,
        "faster than the limits allow: {settle} s"
    );
    assert!(
        (rise - 0.48).abs() < 0.03,
        "rise {rise} s (the reference's: 0.48 s)"
    );
    assert!(sat_raw, "the raw step should saturate");
}

/// In the setting a user runs on a rig (`configs/tuned/`: identified valve
/// gains, tuned gains).
#[test]
fn shaped_heave_step_meets_the_criterion_in_the_users_setting() {
    assert_criterion(Setting::Users);
}

/// At the paper's 20 % model error, with the controller's online flow-gain fit:
/// the fit removes the feed-forward's lead before the end of the cruise.
#[test]
fn shaped_heave_step_meets_the_criterion_with_the_flow_gain_fit() {
    assert_criterion(Setting::PaperFitted);
}

/// With the datasheet valve alone (believed 20 % low, nothing identified or
/// fitted) the AFC leads the shaped reference by ~5 mm at cruise and overshoots
/// ~1.9 mm at the end: no saturation, but the 1 mm criterion is not met
/// (docs/motion.md). The bound is the measured value with margin, so that it
/// cannot grow unseen.
#[test]
fn shaped_heave_step_on_the_datasheet_alone_does_not_saturate() {
    let [(_, settle, over, sat), (_, _, _, sat_raw)] = figures(Setting::Paper);
    assert!(!sat, "the shaped step saturated a valve");
    assert!(over <= 2.5e-3, "shaped overshoot {over} m");
    assert!(settle <= limits_allow_s() + 0.1, "settled at {settle} s");
    assert!(sat_raw, "the raw step should saturate");
}
