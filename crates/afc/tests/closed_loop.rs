//! The controllers in closed loop on the simulated platform (`hal-sim`),
//! through the one control loop. Figures measured at the time of writing are
//! in docs/results.md; the assertions are set below them with margin.

use adaptive::Projection;
use afc::{ControlOutput, ControllerKind, Observer, Record, Scenario, Setup, control_loop};
use fuzzy_interchange::TunerToml;
use hal_sim::{Plant, PlantConfig, SimRig};
use hal_traits::VALVE_LIMIT_V;
use stewart_kin::Pose;

mod common;
use common::configs;

struct Log {
    leg_err_sq: Vec<f64>,
    commands: Vec<[f64; 6]>,
    theta_in_bounds: bool,
    outputs: Vec<ControlOutput>,
    bounds: adaptive::InertialBounds,
}

impl Observer for Log {
    fn observe(&mut self, rec: &Record<'_>) {
        self.leg_err_sq.push(common::leg_err_sq(rec));
        self.commands.push(*rec.output.command.volts());
        self.outputs.push(*rec.output);
        if rec.output.theta_hat.iter().any(|v| *v != 0.0)
            && !self.bounds.contains(&rec.output.theta_hat)
        {
            self.theta_in_bounds = false;
        }
    }
}

fn run(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    fraction: f64,
    ideal: bool,
) -> Log {
    let mut reference = setup.reference(scenario).unwrap();
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let pose0 = Pose::from_vector(&q0);
    let mut rig = if ideal {
        let cfg = PlantConfig::ideal();
        let plant =
            Plant::from_configs_at_rest(&setup.platform, &setup.hydraulics, &cfg, &pose0).unwrap();
        SimRig::new(plant, &cfg).unwrap()
    } else {
        SimRig::from_config_dir(configs(), Some(&pose0)).unwrap()
    };
    rig.set_period_s(scenario.period_s).unwrap();
    let mut log = Log {
        leg_err_sq: vec![],
        commands: vec![],
        theta_in_bounds: true,
        outputs: vec![],
        bounds: setup.settings.adaptive.bounds,
    };
    let fraction = Some(fraction);
    common::close_loop(
        setup,
        scenario,
        kind,
        fraction,
        &mut rig,
        &mut reference,
        &mut log,
    );
    log
}

fn leg_rms_mm(log: &Log) -> f64 {
    (log.leg_err_sq.iter().sum::<f64>() / (6.0 * log.leg_err_sq.len() as f64)).sqrt() * 1e3
}

fn paper_sine() -> Scenario {
    Scenario::load(configs().join("scenarios/paper-sine.toml")).unwrap()
}

#[test]
fn exact_model_adaptive_tracks_paper_sine() {
    let setup = Setup::load(configs()).unwrap();
    let log = run(&setup, &paper_sine(), ControllerKind::Adaptive, 0.0, true);
    let rms = leg_rms_mm(&log);
    println!("exact model, ideal sensors: adaptive leg error RMS {rms:.3} mm");
    // Measured 0.58 mm on a 100 mm, 0.5 Hz sine (0.314 m/s peak).
    assert!(rms < 1.5, "{rms} mm");
}

#[test]
fn afc_beats_adaptive_with_20_percent_model_error() {
    let setup = Setup::load(configs()).unwrap();
    let s = paper_sine();
    let afc = run(&setup, &s, ControllerKind::Afc, 0.2, false);
    let ada = run(&setup, &s, ControllerKind::Adaptive, 0.2, false);
    let (a, b) = (leg_rms_mm(&afc), leg_rms_mm(&ada));
    println!(
        "20 % model error, paper-sine, measured leg error RMS: afc {a:.3} mm, adaptive {b:.3} mm, ratio {:.2}",
        b / a
    );
    // Measured ratio 2.4 (afc 1.70 mm, adaptive 4.04 mm): not the paper's
    // "almost an order"; assert what holds, with margin.
    assert!(b / a > 1.8, "afc {a} mm, adaptive {b} mm");
    for log in [&afc, &ada] {
        assert!(log.theta_in_bounds, "an estimate left its bounds");
        assert!(
            log.commands
                .iter()
                .flatten()
                .all(|v| v.is_finite() && v.abs() <= VALVE_LIMIT_V),
            "a valve command outside +-10 V"
        );
    }
}

/// The tuner from a file, as a user configures it: the paper's tables as a
/// Mamdani system (`configs/fuzzy_tuner_mamdani.toml` with its `.fll`).
#[test]
fn afc_with_the_mamdani_tuner_file_beats_adaptive() {
    let mut setup = Setup::load(configs()).unwrap();
    setup.tuner =
        fuzzy::SixLegTuner::from_toml_file(configs().join("fuzzy_tuner_mamdani.toml")).unwrap();
    assert!(setup.tuner.core().system().mamdani().is_some());
    let s = paper_sine();
    let afc = run(&setup, &s, ControllerKind::Afc, 0.2, false);
    let ada = run(&setup, &s, ControllerKind::Adaptive, 0.2, false);
    let (a, b) = (leg_rms_mm(&afc), leg_rms_mm(&ada));
    println!(
        "20 % model error, paper-sine, Mamdani tuner file: afc {a:.3} mm, adaptive {b:.3} mm, ratio {:.2}",
        b / a
    );
    // Measured ratio 2.63 (afc 1.54 mm, adaptive 4.05 mm); the paper-table
    // Takagi-Sugeno tuner gives 2.4 (above).
    assert!(b / a > 2.0, "afc {a} mm, adaptive {b} mm");
    assert!(afc.theta_in_bounds, "an estimate left its bounds");
    assert!(
        afc.commands
            .iter()
            .flatten()
            .all(|v| v.is_finite() && v.abs() <= VALVE_LIMIT_V),
        "a valve command outside +-10 V"
    );
}

#[test]
fn step_commands_stay_in_range_for_every_controller() {
    let setup = Setup::load(configs()).unwrap();
    let s = Scenario::load(configs().join("scenarios/paper-step.toml")).unwrap();
    for kind in ControllerKind::ALL {
        let log = run(&setup, &s, kind, 0.2, false);
        // The step saturates the valves (the law asks for 10 V or more); the
        // written commands never leave +-10 V.
        assert!(
            log.outputs.iter().any(|o| o.saturated.iter().any(|&s| s)),
            "{kind}: the step should saturate"
        );
        assert!(
            log.commands
                .iter()
                .flatten()
                .all(|v| v.abs() <= VALVE_LIMIT_V),
            "{kind}"
        );
        assert!(log.theta_in_bounds, "{kind}");
        for o in &log.outputs {
            if o.saturated.iter().any(|&s| s) {
                assert!(!o.adapted, "{kind} adapted while saturated");
            }
        }
    }
}

#[test]
fn same_seed_same_result_to_the_bit() {
    let setup = Setup::load(configs()).unwrap();
    let mut s = paper_sine();
    s.duration_s = 3.0;
    let a = run(&setup, &s, ControllerKind::Afc, 0.2, false);
    let b = run(&setup, &s, ControllerKind::Afc, 0.2, false);
    assert_eq!(a.outputs.len(), b.outputs.len());
    for (x, y) in a.outputs.iter().zip(&b.outputs) {
        for i in 0..6 {
            assert_eq!(
                x.command.volts()[i].to_bits(),
                y.command.volts()[i].to_bits()
            );
        }
        for (p, q) in x.theta_hat.iter().zip(y.theta_hat.iter()) {
            assert_eq!(p.to_bits(), q.to_bits());
        }
    }
}

#[test]
fn scenario_leaving_the_workspace_is_refused_with_time_and_leg() {
    let setup = Setup::load(configs()).unwrap();
    let text = std::fs::read_to_string(configs().join("scenarios/paper-sine.toml"))
        .unwrap()
        .replace("amplitude_m = 0.10", "amplitude_m = 0.35");
    let s = Scenario::from_toml_str(&text, "too-far.toml").unwrap();
    let e = setup.reference(&s).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("t = "), "{e}");
    assert!(e.contains("leg "), "{e}");
}

/// The Sadegh-Horowitz variant (`[adaptive] regressor = "desired"`): the
/// regressor at the reference cannot be pumped by velocity noise and chatter,
/// so AFC's mass estimate stays near the payload instead of running to its
/// bound, and AFC tracks better; the baseline is unchanged.
#[test]
fn desired_regressor_keeps_the_afc_estimate_and_improves_its_tracking() {
    let mut setup = Setup::load(configs()).unwrap();
    setup.settings.adaptive.regressor = adaptive::RegressorSource::Estimated;
    let s = paper_sine();
    let afc_paper = run(&setup, &s, ControllerKind::Afc, 0.2, false);
    setup.settings.adaptive.regressor = adaptive::RegressorSource::Desired { window: 0.01 };
    let afc = run(&setup, &s, ControllerKind::Afc, 0.2, false);
    let ada = run(&setup, &s, ControllerKind::Adaptive, 0.2, false);
    let (a0, a, b) = (leg_rms_mm(&afc_paper), leg_rms_mm(&afc), leg_rms_mm(&ada));
    let mass = |log: &Log| {
        log.outputs
            .iter()
            .map(|o| o.theta_hat[0])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), m| {
                (lo.min(m), hi.max(m))
            })
    };
    let (m_lo, m_hi) = mass(&afc);
    println!(
        "paper-sine, 20 %: afc {a0:.3} mm (paper's regressor), {a:.3} mm (desired); adaptive {b:.3} mm; ratio {:.2}; afc mass estimate {m_lo:.0}..{m_hi:.0} kg (paper's regressor: up to {:.0} kg)",
        b / a,
        mass(&afc_paper).1
    );
    // Measured: 1.697 -> 1.536 mm, ratio 2.63, mass 149..205 kg (the paper's
    // regressor: up to the 500 kg bound).
    assert!(a < 0.95 * a0, "{a} vs {a0}");
    assert!(b / a > 2.3, "afc {a} mm, adaptive {b} mm");
    assert!(m_lo > 120.0 && m_hi < 300.0, "{m_lo}..{m_hi}");
    assert!(afc.theta_in_bounds);
}

/// Both variants together (`regressor = "desired"` and
/// `[actuator.flow_gain_adaptation] enabled = true`): the flow-gain fit finds
/// each leg's true `Kq / Kq_nominal` (1.25 times the plant's per-leg spread)
/// and removes most of the error the 20 % Kq error caused, for afc and
/// adaptive alike.
#[test]
fn flow_gain_fit_finds_each_legs_valve_and_cuts_the_error() {
    let mut setup = Setup::load(configs()).unwrap();
    setup.settings.adaptive.regressor = adaptive::RegressorSource::Desired { window: 0.01 };
    if let Some(fg) = &mut setup.settings.actuator.flow_gain {
        fg.enabled = true;
    }
    let s = paper_sine();
    let afc = run(&setup, &s, ControllerKind::Afc, 0.2, false);
    let ada = run(&setup, &s, ControllerKind::Adaptive, 0.2, false);
    let plant = hal_sim::PlantConfig::load(configs().join("plant.toml")).unwrap();
    let flow_factor = setup.model_error(Some(0.2)).flow_gain_factor();
    let last = afc.outputs.last().unwrap().flow_gain_scale;
    for (leg, (got, scale)) in last
        .iter()
        .zip(plant.hydraulics_per_leg.flow_gain_scale)
        .enumerate()
    {
        let truth = scale / flow_factor;
        println!("leg {}: Kq/Kq_nominal {got:.4}, true {truth:.4}", leg + 1);
        assert!((got / truth - 1.0).abs() < 0.04, "leg {}", leg + 1);
    }
    let (a, b) = (leg_rms_mm(&afc), leg_rms_mm(&ada));
    println!("flow-gain fit + desired regressor: afc {a:.3} mm, adaptive {b:.3} mm");
    // Measured 0.386 and 0.966 mm (without the variants 1.697 and 4.041).
    assert!(a < 0.6, "{a}");
    assert!(b < 1.5, "{b}");
    assert!(b / a > 2.0, "{a} {b}");
    for log in [&afc, &ada] {
        assert!(log.theta_in_bounds);
        assert!(
            log.commands
                .iter()
                .flatten()
                .all(|v| v.abs() <= VALVE_LIMIT_V)
        );
    }
}

fn multi_axis() -> Scenario {
    Scenario::load(configs().join("scenarios/multi-axis.toml")).unwrap()
}

/// Sirouspour and Salcudean's backstepping on the measured chamber
/// pressures tracks in closed loop with 20 % model error, and its valve flow
/// gain estimate moves from the nominal (1) towards the plant's 1.2-1.3.
#[test]
fn backstepping_tracks_on_the_chamber_pressures() {
    let setup = Setup::load(configs()).unwrap();
    for (s, bound_mm) in [(paper_sine(), 3.0), (multi_axis(), 2.5)] {
        let log = run(&setup, &s, ControllerKind::Backstepping, 0.2, false);
        let rms = leg_rms_mm(&log);
        let kq = log.outputs.last().unwrap().flow_gain_scale;
        println!(
            "{}: backstepping measured leg error RMS {rms:.3} mm, Kq / Kq_nominal {kq:.3?}",
            s.name
        );
        // Measured 1.73 mm (paper-sine) and 1.68 mm (multi-axis).
        assert!(rms < bound_mm, "{}: {rms} mm", s.name);
        assert!(log.theta_in_bounds);
        assert!(kq.iter().all(|k| *k > 1.05 && *k < 1.6), "{kq:?}");
        assert!(
            log.commands
                .iter()
                .flatten()
                .all(|v| v.is_finite() && v.abs() <= VALVE_LIMIT_V)
        );
    }
}

/// Without chamber pressures (the Hall force source, no pressure read) the
/// backstepping controller refuses to act, and the loop stops safely.
#[test]
fn backstepping_without_pressures_is_refused() {
    let setup = Setup::load(configs()).unwrap();
    let s = paper_sine();
    assert!(ControllerKind::Backstepping.needs_chamber_pressures());
    assert!(!ControllerKind::Afc.needs_chamber_pressures());
    let mut reference = setup.reference(&s).unwrap();
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let mut rig = SimRig::from_config_dir(configs(), Some(&Pose::from_vector(&q0))).unwrap();
    rig.set_period_s(s.period_s).unwrap();
    let err = setup.model_error(Some(0.2));
    let mut ctl = setup
        .controller(ControllerKind::Backstepping, s.period_s, &err)
        .unwrap();
    let mut est = setup.estimator(s.period_s).unwrap();
    let mut settings = setup.loop_settings(s.periods());
    settings.force_source = afc::ForceSource::Hall;
    let e = control_loop::run(
        &mut rig,
        &mut ctl,
        &mut est,
        &mut reference,
        &settings,
        &mut afc::NoObserver,
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            afc::LoopError::Control {
                error: afc::ControlError::MissingPressures { .. },
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("chamber pressures"), "{e}");
}

/// The gain reading of the fuzzy output (`afc-gain`): its gain stays in the
/// configured interval and it tracks better than the adaptive baseline.
#[test]
fn afc_gain_stays_in_its_interval_and_beats_adaptive() {
    let setup = Setup::load(configs()).unwrap();
    let s = paper_sine();
    let g = run(&setup, &s, ControllerKind::AfcGain, 0.2, false);
    let ada = run(&setup, &s, ControllerKind::Adaptive, 0.2, false);
    let (lo, hi) = setup.settings.fuzzy_gain.gain_range;
    let (mut g_lo, mut g_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for o in &g.outputs {
        for leg in 0..6 {
            if o.u_a_v[leg].abs() > 0.05 {
                let gain = 1.0 + o.u_f_v[leg] / o.u_a_v[leg];
                g_lo = g_lo.min(gain);
                g_hi = g_hi.max(gain);
            }
        }
    }
    let (a, b) = (leg_rms_mm(&g), leg_rms_mm(&ada));
    println!("afc-gain {a:.3} mm, adaptive {b:.3} mm; G in {g_lo:.3}..{g_hi:.3}");
    assert!(g_lo >= lo - 1e-9 && g_hi <= hi + 1e-9, "{g_lo}..{g_hi}");
    // The rules do move the gain (not stuck at 1).
    assert!(g_hi - g_lo > 0.05, "{g_lo}..{g_hi}");
    // Measured 2.68 mm against 4.05 mm.
    assert!(b / a > 1.3, "afc-gain {a} mm, adaptive {b} mm");
}
