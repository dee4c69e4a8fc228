//! Long runs: every controller the rig can run keeps its error and its
//! estimates bounded on paper-sine with the shipped settings
//! (`configs/controller.toml`, 20 % model error). The default suite runs
//! 40 s, long enough to show the parameter drift of the paper's regressor
//! (the AFC's mass estimate reaches its 500 kg bound within 20 s with
//! `regressor = "estimated"`); the hour is `#[ignore]`d:
//! `cargo test --release -p afc --test long_run -- --ignored` (about 4 min
//! of CPU per controller). Figures: docs/results.md, "Long runs".

use afc::{ControllerKind, Observer, Record, Scenario, Setup};
use hal_sim::SimRig;
use stewart_kin::Pose;

mod common;
use common::configs;

/// Worst errors per window of `window_s`, and the range of the mass estimate.
struct Worst {
    window_s: f64,
    /// Per window: worst measured leg error (mm), worst attitude error of the
    /// estimate (mrad).
    windows: Vec<(f64, f64)>,
    mass_kg: (f64, f64),
    theta_in_bounds: bool,
    bounds: adaptive::InertialBounds,
    adaptive: bool,
}

impl Observer for Worst {
    fn observe(&mut self, rec: &Record<'_>) {
        use adaptive::Projection;
        // The first half second holds the estimator's start (the pose
        // estimate and its filter settling), not tracking.
        if rec.tick.t_s < 0.5 {
            return;
        }
        let k = (rec.tick.t_s / self.window_s) as usize;
        if self.windows.len() <= k {
            self.windows.resize(k + 1, (0.0, 0.0));
        }
        let leg = (0..6)
            .map(|i| (rec.estimate.leg_length_m[i] - rec.reference.leg_length_m[i]).abs())
            .fold(0.0, f64::max);
        let att = (3..6)
            .map(|i| (rec.estimate.q[i] - rec.reference.q[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let w = &mut self.windows[k];
        w.0 = w.0.max(leg * 1e3);
        w.1 = w.1.max(att * 1e3);
        if self.adaptive {
            let m = rec.output.theta_hat[0];
            self.mass_kg = (self.mass_kg.0.min(m), self.mass_kg.1.max(m));
            self.theta_in_bounds &= self.bounds.contains(&rec.output.theta_hat);
        }
    }
}

fn run(kind: ControllerKind, duration_s: f64, window_s: f64) -> Worst {
    let setup = Setup::load(configs()).unwrap();
    let mut scenario = Scenario::load(configs().join("scenarios/paper-sine.toml")).unwrap();
    scenario.duration_s = duration_s;
    let mut reference = setup.reference(&scenario).unwrap();
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let mut rig = SimRig::from_config_dir(configs(), Some(&Pose::from_vector(&q0))).unwrap();
    rig.set_period_s(scenario.period_s).unwrap();
    let mut worst = Worst {
        window_s,
        windows: Vec::with_capacity((duration_s / window_s) as usize + 1),
        mass_kg: (f64::INFINITY, f64::NEG_INFINITY),
        theta_in_bounds: true,
        bounds: setup.settings.adaptive.bounds,
        adaptive: kind != ControllerKind::Pid,
    };
    let fraction = scenario.model_error_fraction;
    common::close_loop(
        &setup,
        &scenario,
        kind,
        fraction,
        &mut rig,
        &mut reference,
        &mut worst,
    );
    worst
}

/// The checks of both tests: the estimate stays inside its bounds and near
/// the plant's moving mass (about 200-240 kg with the rods; the bounds are
/// 50-500 kg), and the worst error of the last window is not above the
/// first window's (which holds the start-up transient) by more than
/// `growth`.
fn check(kind: ControllerKind, w: &Worst, growth: f64) {
    let first = w.windows[0];
    let last = *w.windows.last().unwrap();
    let worst_leg = w.windows.iter().map(|x| x.0).fold(0.0, f64::max);
    let worst_att = w.windows.iter().map(|x| x.1).fold(0.0, f64::max);
    println!(
        "{kind}: worst measured leg error {worst_leg:.2} mm, attitude {worst_att:.2} mrad; first window {:.2} mm / {:.2} mrad, last {:.2} mm / {:.2} mrad; mass estimate {:.0}..{:.0} kg",
        first.0, first.1, last.0, last.1, w.mass_kg.0, w.mass_kg.1
    );
    assert!(
        last.0 <= growth * first.0,
        "{kind}: leg error grew: {last:?} vs {first:?}"
    );
    assert!(
        last.1 <= growth * first.1,
        "{kind}: attitude error grew: {last:?} vs {first:?}"
    );
    if w.adaptive {
        assert!(w.theta_in_bounds, "{kind}: the estimate left its bounds");
        assert!(
            w.mass_kg.0 > 120.0 && w.mass_kg.1 < 350.0,
            "{kind}: mass estimate {:.0}..{:.0} kg drifted",
            w.mass_kg.0,
            w.mass_kg.1
        );
    }
}

#[test]
fn shipped_default_keeps_error_and_estimates_bounded_over_40_s() {
    for kind in [
        ControllerKind::Afc,
        ControllerKind::Adaptive,
        ControllerKind::AfcGain,
        ControllerKind::Backstepping,
    ] {
        let w = run(kind, 40.0, 10.0);
        check(kind, &w, 1.1);
    }
}

fn hour(kind: ControllerKind) {
    let w = run(kind, 3600.0, 600.0);
    check(kind, &w, 1.1);
}

// The hour, one test per controller of `ControllerKind::ALL` so that the
// harness runs them in parallel:
// `cargo test --release -p afc --test long_run -- --ignored`.

#[test]
#[ignore = "an hour of simulated time: run with --release -- --ignored"]
fn afc_stays_bounded_over_an_hour() {
    hour(ControllerKind::Afc);
}

#[test]
#[ignore = "an hour of simulated time: run with --release -- --ignored"]
fn adaptive_stays_bounded_over_an_hour() {
    hour(ControllerKind::Adaptive);
}

#[test]
#[ignore = "an hour of simulated time: run with --release -- --ignored"]
fn pid_stays_bounded_over_an_hour() {
    hour(ControllerKind::Pid);
}

#[test]
#[ignore = "an hour of simulated time: run with --release -- --ignored"]
fn afc_gain_stays_bounded_over_an_hour() {
    hour(ControllerKind::AfcGain);
}

#[test]
#[ignore = "an hour of simulated time: run with --release -- --ignored"]
fn backstepping_stays_bounded_over_an_hour() {
    hour(ControllerKind::Backstepping);
}
