//! What the users'-setting closed-loop tests share: the shipped configs, the
//! users' files, and one closed-loop run on the simulated rig started at the
//! scenario's first pose.
#![allow(dead_code)]

use afc::{ControllerKind, Observer, Record, ReferenceGenerator, Scenario, Setup, control_loop};
use hal_sim::SimRig;
use stewart_kin::Pose;

/// The shipped config directory.
pub fn configs() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// The users' setting as shipped (controller and calibration files).
pub fn users_setup() -> Setup {
    let dir = configs();
    let mut setup = Setup::load(&dir).unwrap();
    setup.settings = afc::ControllerSettings::load(dir.join("tuned/controller.toml")).unwrap();
    setup.calibration = afc::Calibration::load(dir.join("tuned/calibration.toml")).unwrap();
    setup
}

/// `kind` on `scenario` in closed loop (the setup's model error), each
/// period given to `observer`; the simulated rig at the end. `record_truth`:
/// keep the plant's truth every tick ([`SimRig::truth`]).
pub fn run<O: Observer>(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    observer: &mut O,
    record_truth: bool,
) -> SimRig {
    let mut reference = setup.reference(scenario).unwrap();
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let mut sim = SimRig::from_config_dir(configs(), Some(&Pose::from_vector(&q0))).unwrap();
    sim.set_period_s(scenario.period_s).unwrap();
    if record_truth {
        sim.record_truth(scenario.periods() as usize + 1);
    }
    close_loop(
        setup,
        scenario,
        kind,
        None,
        &mut sim,
        &mut reference,
        observer,
    );
    sim
}

/// `kind` on `scenario` in closed loop on `rig` from `reference` (the
/// setup's model error with the `fraction` given, else its own), each
/// period given to `observer`.
pub fn close_loop<O: Observer>(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    fraction: Option<f64>,
    rig: &mut SimRig,
    reference: &mut ReferenceGenerator,
    observer: &mut O,
) {
    let err = setup.model_error(fraction);
    let mut ctl = setup.controller(kind, scenario.period_s, &err).unwrap();
    let mut est = setup.estimator(scenario.period_s).unwrap();
    let settings = setup.loop_settings_for(kind, scenario.periods());
    control_loop::run(rig, &mut ctl, &mut est, reference, &settings, observer).unwrap();
}

/// A period's squared leg error, estimate against reference, summed over
/// the legs, m^2.
pub fn leg_err_sq(rec: &Record<'_>) -> f64 {
    (0..6)
        .map(|i| (rec.estimate.leg_length_m[i] - rec.reference.leg_length_m[i]).powi(2))
        .sum()
}
