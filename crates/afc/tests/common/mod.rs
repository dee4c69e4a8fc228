//! What the users'-setting closed-loop tests share: the shipped configs, the
//! users' files, and one closed-loop run on the simulated rig started at the
//! scenario's first pose.

use afc::{ControllerKind, Observer, Scenario, Setup, control_loop};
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
    let err = setup.model_error(None);
    let mut ctl = setup.controller(kind, scenario.period_s, &err).unwrap();
    let mut est = setup.estimator(scenario.period_s).unwrap();
    let settings = setup.loop_settings_for(kind, scenario.periods());
    control_loop::run(
        &mut sim,
        &mut ctl,
        &mut est,
        &mut reference,
        &settings,
        observer,
    )
    .unwrap();
    sim
}
