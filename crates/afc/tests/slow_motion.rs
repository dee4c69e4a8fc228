//! Slow, large motion (the swell, `configs/scenarios/swell.toml`) on the
//! users' setting (`configs/tuned/`), LVDTs calibrated to the plant's true
//! law: the AFC at or below the tuned PID, in closed loop on the simulated
//! platform. docs/controller.md "Slow, large motion" separates the causes
//! these tests pin down; `cargo xtask sim --scenario swell ... --calibrate`
//! gives the same figures.

mod common;

use afc::{ControllerKind, Observer, Record, Scenario, Setup};
use common::configs;
use hal_sim::PlantConfig;

/// The users' setting, with the LVDT calibration the plant's true law (what
/// `afc-rig calibrate` recovers to 0.001 %).
fn users_setup() -> Setup {
    let mut setup = common::users_setup();
    let plant = PlantConfig::load(configs().join("plant.toml")).unwrap();
    setup.calibration.lvdt.gain_m_per_v = plant.lvdt.gain_m_per_v;
    setup.calibration.lvdt.offset_m = plant.lvdt.offset_m;
    setup
}

/// Measured leg error and the mass estimate, per period.
#[derive(Default)]
struct Log {
    leg_err_sq: Vec<f64>,
    mass_kg: Vec<f64>,
}

impl Observer for Log {
    fn observe(&mut self, rec: &Record<'_>) {
        self.leg_err_sq.push(common::leg_err_sq(rec));
        self.mass_kg.push(rec.output.theta_hat[0]);
    }
}

impl Log {
    /// RMS over legs and the samples in `[from, to)` (fractions of the run), mm.
    fn leg_rms_mm(&self, from: f64, to: f64) -> f64 {
        let n = self.leg_err_sq.len() as f64;
        let part = &self.leg_err_sq[(from * n) as usize..(to * n) as usize];
        (part.iter().sum::<f64>() / (6.0 * part.len() as f64)).sqrt() * 1e3
    }
}

fn run(setup: &Setup, scenario: &Scenario, kind: ControllerKind) -> Log {
    let mut log = Log::default();
    common::run(setup, scenario, kind, &mut log, false);
    log
}

fn swell() -> Scenario {
    Scenario::load(configs().join("scenarios/swell.toml")).unwrap()
}

/// The fix's figure: with the tuning's full `K_D` and mass adaptation gain
/// the AFC tracked the swell at 0.102 mm against the PID's 0.057 (22-24 Hz
/// ringing plus a mass estimate that took the whole run to leave its 20 %
/// error); with the users' file's `K_D` and mass `Gamma` (lowered and raised
/// by hand since the tuning, `docs/controller.md`) it is 0.045 at the 1e-3 s
/// plant step.
#[test]
fn users_afc_at_or_below_the_tuned_pid_on_the_swell() {
    let setup = users_setup();
    let s = swell();
    let afc = run(&setup, &s, ControllerKind::Afc);
    let pid = run(&setup, &s, ControllerKind::Pid);
    let (a, p) = (afc.leg_rms_mm(0.0, 1.0), pid.leg_rms_mm(0.0, 1.0));
    let m_late = afc.mass_kg[afc.mass_kg.len() / 4];
    println!(
        "swell, users' setting, LVDTs calibrated: afc {a:.3} mm, pid {p:.3} mm (measured leg RMS); afc mass estimate at 10 s {m_late:.0} kg"
    );
    // Measured: afc 0.045, pid 0.060 mm (before the hand-set `K_D` and mass `Gamma`: afc
    // 0.102); mass 161 kg at the start, 224 kg at 10 s (the payload's 200 kg plus the six
    // rods, 24 kg).
    assert!(a < 0.92 * p, "afc {a} mm, pid {p} mm");
    assert!(m_late > 205.0, "mass estimate at 10 s: {m_late} kg");
}

/// Large roll is not the cause: the same swell with the roll at 1 deg
/// instead of 5 does not track better (by more than 10 %), and with the
/// first moments and the inertia frozen (their `Gamma` zero) the error is the
/// same within 10 %: no drift of the estimate at large roll costs tracking.
#[test]
fn swell_error_does_not_come_from_large_roll() {
    let setup = users_setup();
    let s = swell();
    let text = std::fs::read_to_string(configs().join("scenarios/swell.toml")).unwrap();
    let small = text.replace(
        "amplitude_attitude_deg = [5.0, 2.0, 1.0]",
        "amplitude_attitude_deg = [1.0, 2.0, 1.0]",
    );
    assert_ne!(small, text, "swell.toml's attitude amplitudes moved");
    let small = Scenario::from_toml_str(&small, "swell, roll 1 deg").unwrap();
    let at5 = run(&setup, &s, ControllerKind::Afc).leg_rms_mm(0.0, 1.0);
    let at1 = run(&setup, &small, ControllerKind::Afc).leg_rms_mm(0.0, 1.0);
    let mut mass_only = users_setup();
    for g in mass_only.settings.adaptive.gains.gamma.iter_mut().skip(1) {
        *g = 0.0;
    }
    let frozen = run(&mass_only, &s, ControllerKind::Afc).leg_rms_mm(0.0, 1.0);
    println!(
        "swell afc: roll 5 deg {at5:.3} mm, roll 1 deg {at1:.3} mm, only the mass adapting {frozen:.3} mm"
    );
    // Measured: 0.040, 0.041, 0.040 mm (before the hand-set `K_D` and mass
    // `Gamma`: 0.102, 0.121, 0.101).
    assert!(at1 > 0.9 * at5, "roll 5 deg {at5} mm, 1 deg {at1} mm");
    assert!((frozen / at5 - 1.0).abs() < 0.1, "{at5} vs {frozen}");
}

/// The adaptive baseline on the swell: on the tuning's AFC force gain (`a T
/// = 0.96`; the users' file now runs the AFC lower, "A smooth ride") its
/// force loop oscillates at 50 Hz and the tracking is lost (3.0 mm with the
/// estimate frozen: not drift); on its own `[actuator]
/// adaptive_force_gain_per_s` it tracks the swell as well as the tuned PID
/// (within 10 %).
#[test]
fn users_adaptive_baseline_tracks_the_swell_on_its_own_force_gain() {
    let setup = users_setup();
    let s = swell();
    let own = run(&setup, &s, ControllerKind::Adaptive).leg_rms_mm(0.0, 1.0);
    let pid = run(&setup, &s, ControllerKind::Pid).leg_rms_mm(0.0, 1.0);
    let mut shared = users_setup();
    shared.settings.actuator.adaptive_force_gain_per_s = None;
    shared.settings.actuator.force_gain_per_s = 95.760328;
    // The force law as it was then: without the force error's filters
    // (with them the baseline at this gain is at 0.25 mm).
    shared.settings.actuator.force_error_smoothing = 0.0;
    shared.settings.actuator.force_error_common_biquad = None;
    for g in shared.settings.adaptive.gains.gamma.iter_mut() {
        *g = 0.0;
    }
    let at_afc_gain = run(&shared, &s, ControllerKind::Adaptive).leg_rms_mm(0.0, 1.0);
    println!(
        "swell adaptive: own force gain {own:.3} mm, the AFC's (estimate frozen) {at_afc_gain:.3} mm; pid {pid:.3} mm"
    );
    // Measured: 0.050, 5.024, 0.060 mm (before the baseline had its own
    // force gain: 2.79 mm).
    assert!(own < 1.1 * pid, "adaptive {own} mm, pid {pid} mm");
    assert!(at_afc_gain > 10.0 * own, "{at_afc_gain} vs {own}");
}
