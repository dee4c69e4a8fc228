//! One full AFC period for six legs: forward kinematics (warm-started), the
//! velocity filter, the regressor, the adaptive law and its update, six
//! actuator inversions and six fuzzy evaluations (windows included).

use afc::{ControlOutput, Controller, ControllerKind, Estimate, ReferenceSample, Setup};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use stewart_kin::{Geometry, Pose, Vector6};

fn bench(c: &mut Criterion) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
    let setup = Setup::load(dir).expect("configs load");
    let period = 0.01;
    let err = setup.model_error(None);
    let geometry = *setup.geometry();
    let mut group = c.benchmark_group("afc");
    // The variants (desired regressor, flow-gain fit) on top of the paper's AFC.
    let mut variant = setup.clone();
    variant.settings.adaptive.regressor = adaptive::RegressorSource::Desired { window: 0.01 };
    if let Some(fg) = &mut variant.settings.actuator.flow_gain {
        fg.enabled = true;
    }
    let cases = [
        ("afc", &setup, ControllerKind::Afc),
        ("adaptive", &setup, ControllerKind::Adaptive),
        ("pid", &setup, ControllerKind::Pid),
        ("afc_variants", &variant, ControllerKind::Afc),
        ("afc_gain", &setup, ControllerKind::AfcGain),
        ("backstepping", &setup, ControllerKind::Backstepping),
    ];
    for (name, setup, kind) in cases {
        let mut ctl = setup.controller(kind, period, &err).expect("controller");
        let mut est = setup.estimator(period).expect("estimator");
        let mut e = Estimate::default();
        let mut out = ControlOutput::default();
        let home = geometry.home();
        let mut k = 0u64;
        // Chamber pressures for the controller that reads them (about the
        // at-rest split of a 400 N leg force).
        let pressures = kind
            .needs_chamber_pressures()
            .then_some([(5.2e6, 4.9e6); 6]);
        group.bench_function(format!("{name}_full_step_six_legs"), |b| {
            b.iter(|| {
                // A pose 10 ms further along a 0.5 Hz heave sine each time.
                k += 1;
                let (pose, legs) = heave(&geometry, home.position_m.z, k, period);
                est.update(black_box(&legs), &Vector6::repeat(400.0), pressures, &mut e)
                    .expect("estimate");
                let mut r = ReferenceSample {
                    q: pose.to_vector(),
                    ..Default::default()
                };
                r.leg_length_m = legs;
                ctl.step(black_box(&e), &r, &mut out).expect("step");
                black_box(&out);
            })
        });
    }
    // The estimator alone: warm-started forward kinematics (stewart-kin),
    // J L at the solution, the alpha-beta-gamma filter; the input pays one IK.
    let mut est = setup.estimator(period).expect("estimator");
    let mut e = Estimate::default();
    let home = geometry.home();
    let mut k = 0u64;
    group.bench_function("estimator_update_six_legs", |b| {
        b.iter(|| {
            k += 1;
            let (_, legs) = heave(&geometry, home.position_m.z, k, period);
            est.update(black_box(&legs), &Vector6::repeat(400.0), None, &mut e)
                .expect("estimate");
            black_box(&e);
        })
    });
    group.finish();
}

/// The pose `k` periods along a 0.5 Hz, 50 mm heave sine about `home_z`
/// (starting over every 200 periods), and its leg lengths.
fn heave(geometry: &Geometry, home_z: f64, k: u64, period: f64) -> (Pose, Vector6) {
    let t = (k % 200) as f64 * period;
    let dz = 0.05 * (std::f64::consts::TAU * 0.5 * t).sin();
    let pose = Pose::new(0.0, 0.0, home_z + dz, 0.0, 0.0, 0.0);
    let legs = geometry.leg_lengths(&pose).expect("ik");
    (pose, legs)
}

criterion_group!(benches, bench);
criterion_main!(benches);
