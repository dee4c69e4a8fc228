//! Hardware in the loop, without hardware: the unmodified `afc-rig` binary runs
//! against the simulated plant served as a fake IIO sysfs tree by a second
//! `afc-rig serve-sim` process, in lock-step.
//!
//! - calibration against the plant recovers its true LVDT gains and offsets;
//! - `paper-sine-1ms` through the binary tracks as the in-process simulation
//!   (`afc::control_loop::run` on `hal_sim::SimRig`, what `cargo xtask sim` runs);
//! - injected faults (LVDT stuck, LVDT NaN, DAC write error, supply lost) trip
//!   the supervisor into a stop with the right reason, and the outputs go safe
//!   in the period after the trip;
//! - no valve command outside +-10 V at any time (read back from the tree).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use afc::{Calibration, ControllerKind, NoObserver, Setup};
use hal_sim::{PlantConfig, SimRig};
use hal_traits::LEGS;
use stewart_kin::Pose;

mod common;
use common::{BIN, configs, copy_dir, finish, split_csv};

struct Hil {
    dir: tempfile::TempDir,
    /// The controller configs the run uses (the shipped ones unless a test
    /// edits a copy).
    configs: PathBuf,
}

impl Hil {
    /// A work directory with a fresh nominal calibration and a rig.toml using it.
    fn new() -> Hil {
        Self::with(|_| {})
    }

    /// As [`Hil::new`], with `edit` applied to the shipped rig.toml first.
    fn with(edit: impl FnOnce(&mut toml::Table)) -> Hil {
        Self::build(edit, true)
    }

    /// As [`Hil::new`], with the shipped calibration settings (no shortened
    /// moves).
    fn shipped_calibration() -> Hil {
        Self::build(|_| {}, false)
    }

    fn build(edit: impl FnOnce(&mut toml::Table), quick_calibration: bool) -> Hil {
        let dir = common::workdir_with(|rig| {
            edit(rig);
            if quick_calibration {
                // Keep the test short: faster moves, shorter settling.
                let cal = rig["calibration"].as_table_mut().unwrap();
                cal.insert("move_speed_m_per_s".into(), toml::Value::Float(0.1));
                cal.insert("settle_s".into(), toml::Value::Float(0.3));
                cal.insert("points".into(), toml::Value::Integer(5));
            }
        });
        Hil {
            dir,
            configs: configs(),
        }
    }

    /// A rig with chamber pressure transducers (two more ADCs) and the
    /// controller on `force_source = "pressure"` (a copy of the configs).
    fn with_chamber_pressures() -> Hil {
        let mut h = Self::with(|t| {
            let devs = t["iio"]["devices"].as_table_mut().unwrap();
            for (name, label) in [("adc_cap", "cap"), ("adc_rod", "rod")] {
                let mut d = toml::Table::new();
                d.insert("label".into(), toml::Value::String(label.into()));
                devs.insert(name.into(), toml::Value::Table(d));
            }
            let list = |dev: &str| {
                toml::Value::Array(
                    (0..LEGS as i64)
                        .map(|c| {
                            let mut m = toml::Table::new();
                            m.insert("device".into(), toml::Value::String(dev.into()));
                            m.insert("channel".into(), toml::Value::Integer(c));
                            toml::Value::Table(m)
                        })
                        .collect(),
                )
            };
            let mut cp = toml::Table::new();
            cp.insert("cap".into(), list("adc_cap"));
            cp.insert("rod".into(), list("adc_rod"));
            cp.insert("bar_per_v".into(), toml::Value::Float(25.0));
            cp.insert(
                "range_bar".into(),
                toml::Value::Array(vec![toml::Value::Float(-1.0), toml::Value::Float(200.0)]),
            );
            t.insert("chamber_pressure".into(), toml::Value::Table(cp));
        });
        let dst = h.path("configs");
        copy_dir(&configs(), &dst);
        let c = std::fs::read_to_string(dst.join("controller.toml")).unwrap();
        assert!(c.contains("force_source = \"hall\""));
        std::fs::write(
            dst.join("controller.toml"),
            c.replacen("force_source = \"hall\"", "force_source = \"pressure\"", 1),
        )
        .unwrap();
        h.configs = dst;
        h
    }

    fn path(&self, p: &str) -> PathBuf {
        self.dir.path().join(p)
    }

    /// Start the plant server; returns once its tree and socket exist.
    fn serve(&self, start_at_scenario: bool, inject: &[&str]) -> Child {
        self.serve_scenario("paper-sine-1ms", start_at_scenario, inject)
    }

    /// As [`Hil::serve`], for `scenario` (its start pose).
    fn serve_scenario(&self, scenario: &str, start_at_scenario: bool, inject: &[&str]) -> Child {
        let mut args = vec!["--scenario", scenario];
        if start_at_scenario {
            args.push("--start-at-scenario");
        }
        common::serve_sim(
            self.dir.path(),
            &self.configs,
            &args,
            inject,
            Stdio::piped(),
        )
    }

    /// Serve `scenario` (plant starting at its first pose, `inject`ed faults)
    /// and run it through the binary, holding at the end, with the per-cycle
    /// log at `run.csv` in the work directory.
    fn run_logged(&self, scenario: &str, inject: &[&str]) -> Output {
        let server = self.serve_scenario(scenario, true, inject);
        let log = self.path("run.csv");
        let out = self.afc_rig(&[
            "run",
            "--scenario",
            scenario,
            "--hold-at-end",
            "--log",
            log.to_str().unwrap(),
        ]);
        finish(server);
        out
    }

    /// Run the binary; `run` gets `--model-error 0.2`, the fraction
    /// `cargo xtask sim` and the in-process comparison use (a rig runs with
    /// none).
    fn afc_rig(&self, args: &[&str]) -> Output {
        let sim_error: &[&str] = if args.first() == Some(&"run") {
            &["--model-error", "0.2"]
        } else {
            &[]
        };
        Command::new(BIN)
            .args(args)
            .args(sim_error)
            .arg("--configs")
            .arg(&self.configs)
            .arg("--rig")
            .arg(self.path("tree/rig.toml"))
            .output()
            .unwrap()
    }
}

/// A CSV (lines starting with `#` skipped) as a header index and rows.
struct Csv {
    head: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(p: &Path) -> Csv {
        let text = std::fs::read_to_string(p).unwrap();
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        let head = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines.map(split_csv).collect();
        Csv { head, rows }
    }
    fn col(&self, name: &str) -> usize {
        self.head
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
    fn f(&self, row: &[String], name: &str) -> f64 {
        row[self.col(name)].parse().unwrap()
    }
}

/// Every valve command the plant saw is within +-10 V (plus one DAC code).
fn assert_valves_in_range(truth: &Csv) {
    let lsb = 20.0 / 65536.0;
    for r in &truth.rows {
        for i in 1..=LEGS {
            let v = truth.f(r, &format!("valve_v_{i}"));
            assert!(v.abs() <= 10.0 + lsb, "tick {}: valve {i} at {v} V", r[0]);
        }
    }
}

/// `--dry-run` on a rig.toml with chamber transducers (and the shipped
/// supply transducers), the controller on `force_source = "pressure"`: the
/// paced simulation forwards every channel, so it runs its whole duration.
/// On main before the capabilities it tripped at period 0 ("reading the
/// chamber pressure channel failed: device or channel missing"). The dry
/// run keeps real time on a shared test machine, so a run that the loop's
/// own timing stopped ("control loop stalled", "consecutive control periods
/// missed": the subject of `dry_run_stall.rs`) is run again, up to three
/// times; any other stop fails at once. The watchdog's relay
/// (`gpio.watchdog_timeout_s`, raised in its copy above the supervisor's
/// stall bound) lets a late wake-up the loop rides through keep the valves.
#[test]
fn the_dry_run_with_chamber_and_supply_transducers_runs_its_duration() {
    let h = Hil::with_chamber_pressures();
    let mut rig: toml::Table =
        toml::from_str(&std::fs::read_to_string(h.path("rig.toml")).unwrap()).unwrap();
    rig["gpio"]
        .as_table_mut()
        .unwrap()
        .insert("watchdog_timeout_s".into(), toml::Value::Float(0.01));
    std::fs::write(h.path("rig.toml"), toml::to_string(&rig).unwrap()).unwrap();
    let timing = ["control loop stalled", "consecutive control periods missed"];
    for attempt in 1..=3 {
        let out = Command::new(BIN)
            .args(["--dry-run", "--duration-s", "0.5", "--configs"])
            .arg(&h.configs)
            .arg("--rig")
            .arg(h.path("rig.toml"))
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        if out.status.success() {
            assert!(stdout.contains("afc-rig: completed after "), "{stdout}");
            return;
        }
        let late = timing
            .iter()
            .any(|t| stdout.contains(t) || stderr.contains(t));
        assert!(late && attempt < 3, "attempt {attempt}: {stdout}\n{stderr}");
        eprintln!("attempt {attempt} stopped by the machine's timing, run again");
    }
}

#[test]
fn calibration_recovers_the_plants_true_lvdt_law() {
    calibrate_and_check(Hil::new());
}

/// The shipped `[calibration]` settings (7 points, 0.05 m/s, 0.5 s settling:
/// about 27 s of plant time, a few seconds of wall time in lock-step). On
/// main before the mover's fix this aborted 12.7 s into the up-sweep with the
/// legs oscillating.
#[test]
fn calibration_on_the_shipped_settings_completes_and_recovers_the_truth() {
    let h = Hil::shipped_calibration();
    let rig: toml::Table =
        toml::from_str(&std::fs::read_to_string(h.path("rig.toml")).unwrap()).unwrap();
    let shipped: toml::Table =
        toml::from_str(&std::fs::read_to_string(configs().join("rig.toml")).unwrap()).unwrap();
    for key in ["move_speed_m_per_s", "settle_s", "points"] {
        assert_eq!(
            rig["calibration"][key], shipped["calibration"][key],
            "{key}"
        );
    }
    calibrate_and_check(h);
}

fn calibrate_and_check(h: Hil) {
    let server = h.serve(false, &[]);
    let before = std::fs::read_to_string(h.path("calibration.toml")).unwrap();
    let out = h.afc_rig(&[
        "calibrate",
        "--out",
        h.path("calibration.toml").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "calibrate failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    finish(server);
    // The previous file is kept.
    assert_eq!(
        std::fs::read_to_string(h.path("calibration.toml.prev")).unwrap(),
        before
    );
    let cal = Calibration::load(h.path("calibration.toml")).unwrap();
    assert_eq!(cal.source, "afc-rig calibrate");
    let truth = PlantConfig::load(configs().join("plant.toml")).unwrap();
    // The measured figures (docs/rig.md quotes them beside the bounds below).
    let (mut da, mut db, mut res) = (0.0f64, 0.0f64, [0.0f64, 0.0]);
    res[0] = f64::INFINITY;
    for leg in 0..LEGS {
        da = da.max((cal.lvdt.gain_m_per_v[leg] - truth.lvdt.gain_m_per_v[leg]).abs());
        db = db.max((cal.lvdt.offset_m[leg] - truth.lvdt.offset_m[leg]).abs());
        res[0] = res[0].min(cal.lvdt_residual_rms_m[leg]);
        res[1] = res[1].max(cal.lvdt_residual_rms_m[leg]);
    }
    eprintln!(
        "calibration vs plant.toml truth, worst leg: |a - a_true| = {da:.3e} m/V, |b - b_true| = {:.4} mm; residuals {:.4}-{:.4} mm RMS",
        db * 1e3,
        res[0] * 1e3,
        res[1] * 1e3
    );
    for leg in 0..LEGS {
        let (a, b) = (cal.lvdt.gain_m_per_v[leg], cal.lvdt.offset_m[leg]);
        let (ta, tb) = (truth.lvdt.gain_m_per_v[leg], truth.lvdt.offset_m[leg]);
        // The nominal file is off by up to 3 mm and 1 %; the fit must land
        // within 0.05 % of the gain and 0.1 mm of the offset.
        assert!(
            (a - ta).abs() < 5e-4 * ta,
            "leg {}: a = {a}, true {ta}",
            leg + 1
        );
        assert!((b - tb).abs() < 1e-4, "leg {}: b = {b}, true {tb}", leg + 1);
        assert!(
            cal.lvdt_residual_rms_m[leg] < 1e-4,
            "leg {} residual",
            leg + 1
        );
    }
    let trace = Csv::read(&h.path("tree/truth.csv"));
    assert_valves_in_range(&trace);
    // The mover stays stable: no true leg ever moves much faster than the
    // set point ramps (an unstable mover rang at 0.4-0.6 m/s).
    let rig: toml::Table =
        toml::from_str(&std::fs::read_to_string(h.path("rig.toml")).unwrap()).unwrap();
    let speed = rig["calibration"]["move_speed_m_per_s"].as_float().unwrap();
    let mut vmax = 0.0f64;
    for w in trace.rows.windows(2) {
        let dt = trace.f(&w[1], "t_s") - trace.f(&w[0], "t_s");
        for i in 1..=LEGS {
            let k = format!("true_leg_m_{i}");
            vmax = vmax.max((trace.f(&w[1], &k) - trace.f(&w[0], &k)).abs() / dt);
        }
    }
    eprintln!("fastest true leg speed {vmax:.3} m/s (set point ramps at {speed} m/s)");
    assert!(vmax < 1.5 * speed, "a leg moved at {vmax} m/s");
    eprintln!("{stdout}");
}

struct Obs {
    ref_legs: Vec<[f64; LEGS]>,
}
impl afc::Observer for Obs {
    fn observe(&mut self, r: &afc::Record<'_>) {
        self.ref_legs.push(r.reference.leg_length_m.into());
    }
}

fn in_process_paper_sine_rms_mm(cal: &Calibration, configs: &Path) -> f64 {
    let mut setup = Setup::load(configs).unwrap();
    setup.calibration = cal.clone();
    let scenario = afc::Scenario::load(configs.join("scenarios/paper-sine-1ms.toml")).unwrap();
    let mut reference = setup.reference(&scenario).unwrap();
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let mut sim = SimRig::from_config_dir(configs, Some(&Pose::from_vector(&q0))).unwrap();
    sim.set_period_s(scenario.period_s).unwrap();
    // What `cargo xtask sim` does for one run, with the plant's truth kept.
    sim.record_truth(scenario.periods() as usize + 1);
    let error = setup.model_error(scenario.model_error_fraction);
    let mut c = setup
        .controller(ControllerKind::Afc, scenario.period_s, &error)
        .unwrap();
    let mut est = setup.estimator(scenario.period_s).unwrap();
    let settings = setup.loop_settings(scenario.periods());
    let mut obs = Obs {
        ref_legs: Vec::new(),
    };
    afc::control_loop::run(
        &mut sim,
        &mut c,
        &mut est,
        &mut reference,
        &settings,
        &mut obs,
    )
    .unwrap();
    let _ = NoObserver;
    let (mut ss, mut n) = (0.0, 0);
    let truth = sim.truth().iter().map(|t| t.leg_length_m);
    for (t, d) in truth.zip(obs.ref_legs.iter()) {
        for i in 0..LEGS {
            ss += (t[i] - d[i]).powi(2);
            n += 1;
        }
    }
    (ss / n as f64).sqrt() * 1e3
}

#[test]
fn paper_sine_through_the_binary_tracks_like_the_simulation() {
    let (hil, sim) = paper_sine_hil_and_sim_rms_mm(Hil::new());
    eprintln!(
        "paper-sine-1ms, afc, true leg error RMS: binary on the fake IIO tree {hil:.3} mm, in-process simulation {sim:.3} mm"
    );
    // Same controller, same plant, same seed: the tree adds a second 16-bit
    // quantisation and 0.5 s of settling with the valves null before the start.
    assert!(
        (hil - sim).abs() < 0.05 * sim + 0.05,
        "HIL {hil:.3} mm vs sim {sim:.3} mm"
    );
}

#[test]
fn with_chamber_pressures_the_binary_runs_the_pressure_force_source() {
    let (hil, sim) = paper_sine_hil_and_sim_rms_mm(Hil::with_chamber_pressures());
    let (hall, _) = {
        // The Hall figure of the test above, for the comparison printed.
        let h = Hil::new();
        paper_sine_hil_and_sim_rms_mm(h)
    };
    eprintln!(
        "paper-sine-1ms, afc, force_source = pressure: binary {hil:.3} mm, in-process {sim:.3} mm (Hall source through the binary: {hall:.3} mm)"
    );
    assert!(
        (hil - sim).abs() < 0.05 * sim + 0.05,
        "HIL {hil:.3} mm vs sim {sim:.3} mm"
    );
    // Measured pressures change the actuator loop: the run is not the Hall one.
    assert!(
        (hil - hall).abs() > 1e-3,
        "pressure {hil} mm = Hall {hall} mm"
    );
}

#[test]
fn the_pressure_force_source_without_chamber_transducers_is_refused() {
    let h = Hil::with_chamber_pressures();
    // The controller asks for pressures; the rig.toml has none.
    let rig = std::fs::read_to_string(h.path("rig.toml")).unwrap();
    let mut t: toml::Table = toml::from_str(&rig).unwrap();
    t.remove("chamber_pressure");
    std::fs::write(h.path("rig.toml"), toml::to_string(&t).unwrap()).unwrap();
    let mut server = h.serve(false, &[]);
    let out = h.afc_rig(&["run", "--scenario", "paper-sine-1ms"]);
    let _ = server.kill();
    let _ = server.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("force_source = \"pressure\"")
            && err.contains("no [chamber_pressure] section"),
        "{err}"
    );
}

/// `--controller backstepping` reads the chamber pressures whatever
/// `controller.toml`'s force source says: on a rig without them it is refused
/// before anything moves, naming the controller and the missing section (it
/// used to start and stop at its first step as a forward-kinematics fault).
#[test]
fn backstepping_without_chamber_transducers_is_refused_naming_the_controller() {
    let h = Hil::new();
    let server = h.serve(false, &[]);
    let out = h.afc_rig(&["run", "--controller", "backstepping", "--duration-s", "0.5"]);
    finish_or_kill(server);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the backstepping controller")
            && err.contains("no [chamber_pressure] section"),
        "{err}"
    );
}

/// The same controller on a rig with chamber transducers and
/// `force_source = "hall"` in `controller.toml`: the loop reads the pressures
/// (the controller's force source) and runs to the end without a trip.
#[test]
fn backstepping_with_chamber_transducers_runs_on_the_pressures() {
    let h = Hil::with_chamber_pressures();
    let c = h.configs.join("controller.toml");
    let text = std::fs::read_to_string(&c).unwrap();
    std::fs::write(
        &c,
        text.replacen("force_source = \"pressure\"", "force_source = \"hall\"", 1),
    )
    .unwrap();
    let server = h.serve(true, &[]);
    let out = h.afc_rig(&[
        "run",
        "--controller",
        "backstepping",
        "--duration-s",
        "1",
        "--hold-at-end",
    ]);
    finish(server);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("afc-rig: completed after "), "{stdout}");
}

/// Kill the server if it is still waiting for a loop that was refused.
fn finish_or_kill(mut server: Child) {
    let _ = server.kill();
    let _ = server.wait();
}

/// paper-sine-1ms through the binary on `h`'s tree and in process on the
/// same configs: true leg error RMS, mm, (binary, in process).
fn paper_sine_hil_and_sim_rms_mm(h: Hil) -> (f64, f64) {
    let out = h.run_logged("paper-sine-1ms", &[]);
    let log = h.path("run.csv");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "run failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = Csv::read(&log);
    let truth = Csv::read(&h.path("tree/truth.csv"));
    assert_valves_in_range(&truth);
    // Join on the tick: the loop's record of tick k saw the plant after step k.
    let mut true_legs = std::collections::HashMap::new();
    for r in &truth.rows {
        let k: u64 = r[0].parse().unwrap();
        true_legs.insert(
            k,
            (1..=LEGS)
                .map(|i| truth.f(r, &format!("true_leg_m_{i}")))
                .collect::<Vec<_>>(),
        );
    }
    let (mut ss, mut n) = (0.0, 0);
    for r in &log.rows {
        if r[log.col("phase")] != "2" {
            continue;
        }
        let k: u64 = r[log.col("tick")].parse().unwrap();
        let Some(t) = true_legs.get(&k) else {
            continue;
        };
        for i in 1..=LEGS {
            ss += (t[i - 1] - log.f(r, &format!("leg_ref_m_{i}"))).powi(2);
            n += 1;
        }
    }
    assert!(n >= 6 * 9_990, "scenario samples: {n}");
    let hil = (ss / n as f64).sqrt() * 1e3;
    let cal = Calibration::load(h.path("calibration.toml")).unwrap();
    (hil, in_process_paper_sine_rms_mm(&cal, &h.configs))
}

/// Run paper-sine with a fault injected at plant time `at_s`; return the
/// trip's log row index data: (trip tick, reason text, log, truth).
fn faulted_run(inject: &str) -> (u64, String, Csv, Csv, String) {
    faulted_run_on(Hil::new(), inject)
}

fn faulted_run_on(h: Hil, inject: &str) -> (u64, String, Csv, Csv, String) {
    let out = h.run_logged("paper-sine-1ms", &[inject]);
    let log = h.path("run.csv");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert_eq!(
        out.status.code(),
        Some(2),
        "expected a supervisor stop: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = Csv::read(&log);
    let truth = Csv::read(&h.path("tree/truth.csv"));
    let trip = log.col("trip");
    let row = log
        .rows
        .iter()
        .find(|r| !r[trip].is_empty())
        .expect("a trip in the log");
    let k: u64 = row[log.col("tick")].parse().unwrap();
    (k, row[trip].clone(), log, truth, stdout)
}

/// After the trip at tick `k`, the plant sees the outputs safe (enable off
/// or every valve null) from step `k + 1` on, for a hold; and the enable off
/// at the end in every case.
fn assert_safe_after(truth: &Csv, k: u64, hold: bool) {
    assert_valves_in_range(truth);
    let mut seen = false;
    for r in &truth.rows {
        let tick: u64 = r[0].parse().unwrap();
        if tick <= k {
            continue;
        }
        if hold {
            let en = truth.f(r, "enabled") != 0.0;
            let null = (1..=LEGS).all(|i| truth.f(r, &format!("valve_v_{i}")).abs() < 1e-3);
            assert!(
                !en || null,
                "tick {tick}: outputs not safe after the trip at {k}"
            );
        }
        seen = true;
    }
    assert!(seen, "no plant step after the trip");
    let last = truth.rows.last().unwrap();
    assert_eq!(truth.f(last, "enabled"), 0.0, "enable still on at the end");
}

// Injections at plant time 3.06 s = scenario time 2.0 s (after 0.5 s of
// settling and the polarity test's 0.56 s beyond the 0.48 s of it the
// settling gives it).
const AT: f64 = 3.06;
const AT_TICK: u64 = 3060;

#[test]
fn lvdt_nan_trips_at_once() {
    let (k, reason, _log, truth, out) = faulted_run(&format!("lvdt-nan:3@{AT}"));
    assert!(
        reason.contains("LVDT channel of leg 3") && reason.contains("malformed"),
        "{reason}"
    );
    assert!(out.contains("valves nulled at once"), "{out}");
    // Served at step AT_TICK, read by the loop at its tick AT_TICK: the same period.
    assert_eq!(k, AT_TICK, "trip tick");
    assert_safe_after(&truth, k, true);
}

#[test]
fn dac_write_error_trips_at_once() {
    let (k, reason, _log, truth, _) = faulted_run(&format!("dac-error:4@{AT}"));
    assert!(
        reason.contains("writing the valve channel of leg 4 failed"),
        "{reason}"
    );
    assert_eq!(k, AT_TICK, "trip tick");
    assert_safe_after(&truth, k, true);
    // Not just "enable off": the null command reaches every channel the
    // failed one does not block, those wired after it included (the enable
    // may be an interlock the amplifiers do not see).
    let mut steps = 0;
    for r in &truth.rows {
        let tick: u64 = r[0].parse().unwrap();
        if tick <= k {
            continue;
        }
        assert_eq!(
            truth.f(r, "valve_ok_4"),
            0.0,
            "tick {tick}: leg 4's DAC is back"
        );
        for i in (1..=LEGS).filter(|&i| i != 4) {
            let v = truth.f(r, &format!("valve_v_{i}"));
            assert!(
                v.abs() < 1e-3,
                "tick {tick}: leg {i} at {v} V after the trip at {k}"
            );
        }
        steps += 1;
    }
    assert!(steps > 0, "no plant step after the trip");
}

#[test]
fn lvdt_stuck_trips_when_the_evidence_predicts() {
    let (k, reason, log, truth, _) = faulted_run(&format!("lvdt-stuck:2@{AT}"));
    assert!(reason.contains("LVDT of leg 2 is stuck"), "{reason}");
    let latency = k - AT_TICK;
    // The detector's own figures for this loop (shipped limits, 1 kHz).
    let rig = rig_config::RigConfig::load(&configs().join("rig.toml")).unwrap();
    let sup = rig_loop::supervisor::Supervisor::new(rig.supervisor.clone(), 0.001);
    // The speed it saw: leg 2 measured over the velocity window before the
    // freeze (the reading served at tick AT_TICK is the one that stays; it
    // first repeats at AT_TICK + 1, so a latency of n periods is n identical readings).
    let m = sup.stuck_velocity_window_periods() as u64;
    let meas = |tick: u64| {
        let r = log
            .rows
            .iter()
            .find(|r| r[log.col("tick")] == tick.to_string())
            .unwrap();
        log.f(r, "leg_meas_m_2")
    };
    let speed = (meas(AT_TICK) - meas(AT_TICK - m)) / (m as f64 * 0.001);
    let want = sup.stuck_trip_periods(speed.abs());
    eprintln!(
        "LVDT stuck at scenario 2.0 s: leg 2 seen at {:.0} mm/s over {m} periods; tripped {latency} periods after the injection (predicted {want}): {reason}",
        speed * 1e3,
    );
    // paper-sine: 0.1 pi = 314 mm/s at this instant.
    assert!((speed - 0.314).abs() < 0.02, "{speed}");
    // (5 at the shipped stuck_max_decel_m_per_s2 of 10 m/s^2, which must be
    // at least the shaper's deceleration: docs/rig.md, "Stuck LVDT")
    assert!(want <= 5, "{want}");
    // The trip comes with the predicted identical reading, not later.
    assert_eq!(latency, u64::from(want), "{reason}");
    assert!(
        reason.contains(&format!("identical readings for {want} periods")),
        "{reason}"
    );
    assert_safe_after(&truth, k, true);
}

#[test]
fn supply_loss_trips_at_once_on_the_supply_transducer() {
    let (k, reason, _log, truth, out) = faulted_run(&format!("supply-lost:5@{AT}"));
    assert!(
        reason.contains("leg 5 supply pressure") && reason.contains("supply lost"),
        "{reason}"
    );
    // The P port falls at the injection; the transducer reads it that period.
    assert_eq!(k, AT_TICK, "trip tick");
    // Nothing steers a leg without supply: hold (null at once, trapped oil
    // holds the leg), not a ramp on five legs.
    assert!(out.contains("valves nulled at once"), "{out}");
    assert_safe_after(&truth, k, true);
}

#[test]
fn supply_loss_without_transducers_is_found_by_the_force_residual() {
    // The paper's sensor set (LVDT + Hall only): no [supply_pressure].
    let h = Hil::with(|t| {
        t.remove("supply_pressure");
    });
    let (k, reason, _log, truth, out) = faulted_run_on(h, &format!("supply-lost:5@{AT}"));
    let latency = k - AT_TICK;
    eprintln!(
        "supply lost on leg 5, no supply transducers: tripped {latency} periods after the injection: {reason}"
    );
    // The model-based residual ([supervisor.supply_residual]) finds it, held,
    // well before the following-error limit would (61 periods without it).
    assert!(
        reason.contains("leg 5 force") && reason.contains("supply lost?"),
        "{reason}\n{out}"
    );
    assert!(out.contains("valves nulled at once"), "{out}");
    assert!((1..=10).contains(&latency), "{latency}");
    assert_safe_after(&truth, k, true);
}

#[test]
fn without_supply_transducers_the_force_residual_does_not_trip_healthy_runs() {
    for scenario in ["paper-sine-1ms", "multi-axis-1ms"] {
        // The paper's sensor set, as the fault test above: the residual on.
        let h = Hil::with(|t| {
            t.remove("supply_pressure");
        });
        let rig = rig_config::RigConfig::load(&h.path("rig.toml")).unwrap();
        let setup = Setup::load(&h.configs).unwrap();
        assert!(
            rig_loop::supervisor::Supervisor::new(rig.supervisor.clone(), 0.001)
                .with_hydraulics(setup.hydraulics)
                .supply_residual_active(),
            "the residual is not on in this rig.toml"
        );
        let out = h.run_logged(scenario, &[]);
        let log = h.path("run.csv");
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{scenario}: a false alarm? {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let log = Csv::read(&log);
        let trip = log.col("trip");
        assert!(
            log.rows.iter().all(|r| r[trip].is_empty()),
            "{scenario}: a trip in the log"
        );
        let scenario_rows = log
            .rows
            .iter()
            .filter(|r| r[log.col("phase")] == "2")
            .count();
        eprintln!(
            "{scenario} through the binary, supply residual on, no fault: exit 0, {scenario_rows} scenario periods, no trip"
        );
        // Ran to completion: the whole 10 s scenario.
        assert!(
            scenario_rows >= 9_990,
            "{scenario}: {scenario_rows} periods"
        );
    }
}

#[test]
fn check_reads_every_leg_and_never_enables() {
    let h = Hil::new();
    let server = h.serve(false, &[]);
    let out = h.afc_rig(&["check", "--duration-s", "0.3"]);
    finish(server);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for leg in 1..=LEGS {
        assert!(
            stdout.contains(&format!("leg {leg}: length 1.28")),
            "{stdout}"
        );
    }
    // The plant's LVDTs have 1 mV rms of white noise on a 0.3125 mV LSB:
    // check measures it, and how often a code repeats (about 9 %).
    for line in stdout.lines().filter(|l| l.contains("LVDT noise")) {
        let mv: f64 = line
            .split("LVDT noise ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .unwrap()
            .parse()
            .unwrap();
        // 300 readings: the estimate itself scatters by about 5 % (3 s of
        // check gives 1.00-1.04 mV on the six legs).
        assert!((0.85..1.2).contains(&mv), "{line}");
        let pct: f64 = line
            .split("code repeats ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .unwrap()
            .parse()
            .unwrap();
        assert!((3.0..20.0).contains(&pct), "{line}");
    }
    assert_eq!(stdout.matches("LVDT noise").count(), LEGS, "{stdout}");
    assert!(!stdout.contains("WARNING"), "{stdout}");
    // The served P-port pressure is 100 bar with 0.05 bar noise.
    assert_eq!(
        stdout.matches("supply 99.").count() + stdout.matches("supply 100.").count(),
        LEGS,
        "{stdout}"
    );
    let truth = Csv::read(&h.path("tree/truth.csv"));
    assert!(truth.rows.len() >= 300);
    assert!(
        truth.rows.iter().all(|r| truth.f(r, "enabled") == 0.0),
        "the enable went on during a check"
    );
}

#[test]
fn a_stale_calibration_is_refused_before_anything_moves() {
    let h = Hil::new();
    let text = std::fs::read_to_string(h.path("calibration.toml")).unwrap();
    let old: String = text
        .lines()
        .map(|l| {
            if l.starts_with("created_utc") {
                "created_utc = \"2020-01-01T00:00:00Z\"".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(h.path("calibration.toml"), old).unwrap();
    let server = h.serve(false, &[]);
    let out = h.afc_rig(&["run", "--scenario", "paper-sine-1ms"]);
    // The loop never connected: stop the server.
    let mut server = server;
    let _ = server.kill();
    let _ = server.wait();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("refuses to start") && stderr.contains("days old"),
        "{stderr}"
    );
    // Missing file: said so.
    std::fs::remove_file(h.path("calibration.toml")).unwrap();
    let out = h.afc_rig(&["run", "--scenario", "paper-sine-1ms"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("calibration file not found"), "{stderr}");
}

#[test]
fn sigterm_makes_an_operator_stop_ramped_to_park() {
    let h = Hil::new();
    let server = h.serve(true, &[]);
    let log = h.path("run.csv");
    let child = Command::new(BIN)
        .args(["run", "--scenario", "paper-sine-1ms", "--log"])
        .arg(&log)
        .arg("--configs")
        .arg(&h.configs)
        .arg("--rig")
        .arg(h.path("tree/rig.toml"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the scenario runs (the log has scenario rows), then stop
    // the service the way systemd does.
    // Scenario rows: the `phase` column is 2.
    let scenario_rows = |text: &str| {
        let mut rows = text.lines().filter(|l| !l.starts_with('#'));
        let Some(phase) = rows
            .next()
            .and_then(|h| h.split(',').position(|c| c == "phase"))
        else {
            return 0;
        };
        rows.filter(|r| r.split(',').nth(phase) == Some("2"))
            .count()
    };
    let t = Instant::now();
    loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if scenario_rows(&text) > 500 {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the scenario never started"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let out = child.wait_with_output().unwrap();
    finish(server);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "{stdout}");
    assert!(
        stdout.contains("stop requested by the operator")
            && stdout.contains("ramp to park, park reached"),
        "{stdout}"
    );
    let truth = Csv::read(&h.path("tree/truth.csv"));
    assert_valves_in_range(&truth);
    let last = truth.rows.last().unwrap();
    assert_eq!(truth.f(last, "enabled"), 0.0, "enable still on at the end");
    // Parked: the legs at the park pose's lengths.
    let geometry = stewart_kin::PlatformConfig::load(configs().join("geometry.toml"))
        .unwrap()
        .geometry;
    let park = geometry
        .leg_lengths(&Pose::from_vector(&stewart_kin::Vector6::new(
            0.0, 0.0, 0.95, 0.0, 0.0, 0.0,
        )))
        .unwrap();
    for i in 0..LEGS {
        let l = truth.f(last, &format!("true_leg_m_{}", i + 1));
        // rig.toml: park_tolerance_mm = 5, plus the LVDT calibration error.
        assert!(
            (l - park[i]).abs() < 0.009,
            "leg {}: {l} vs {}",
            i + 1,
            park[i]
        );
    }
}

#[test]
fn afc_rig_safe_nulls_every_valve_and_drops_the_enable() {
    let h = Hil::new();
    let mut server = h.serve(false, &[]);
    let rig = rig_config::RigConfig::load(&h.path("tree/rig.toml")).unwrap();
    // Leave the outputs live, as a killed process would.
    let cfg = rig.iio.as_ref().unwrap();
    let dev_dir = |name: &str| {
        let label = cfg.devices[name].label.clone().unwrap();
        std::fs::read_dir(&cfg.sysfs_root)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| std::fs::read_to_string(p.join("label")).is_ok_and(|l| l.trim() == label))
            .unwrap()
    };
    let valve_file = |leg: usize| {
        let c = &rig.legs[leg].valve;
        dev_dir(&c.device).join(format!("out_voltage{}_raw", c.channel))
    };
    for leg in 0..LEGS {
        std::fs::write(valve_file(leg), "50000\n").unwrap();
    }
    let enable = h.path("tree/sys/gpio/valve_enable");
    std::fs::write(&enable, "1\n").unwrap();
    let out = h.afc_rig(&["safe"]);
    let _ = server.kill();
    let _ = server.wait();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("every valve written null"), "{stdout}");
    for leg in 0..LEGS {
        let raw = std::fs::read_to_string(valve_file(leg)).unwrap();
        // Null is 32768 codes (offset -32768).
        assert_eq!(raw.trim(), "32768", "leg {}", leg + 1);
    }
    assert!(
        std::fs::read_to_string(&enable)
            .unwrap()
            .trim_start()
            .starts_with('0')
    );
    // An input device gone (maybe what stopped the run): the outputs are
    // still made safe, since `safe` touches the outputs only.
    std::fs::remove_dir_all(dev_dir("adc_hall")).unwrap();
    for leg in 0..LEGS {
        std::fs::write(valve_file(leg), "50000\n").unwrap();
    }
    std::fs::write(&enable, "1\n").unwrap();
    let out = h.afc_rig(&["safe"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for leg in 0..LEGS {
        let raw = std::fs::read_to_string(valve_file(leg)).unwrap();
        assert_eq!(raw.trim(), "32768", "leg {}", leg + 1);
    }
    assert!(std::fs::read_to_string(&enable).unwrap().starts_with('0'));
}

#[test]
fn check_warns_when_the_lvdt_noise_is_above_what_the_stuck_detector_assumes() {
    let h = Hil::with(|t| {
        let sup = t["supervisor"].as_table_mut().unwrap();
        sup.insert("lvdt_noise_rms_mm".into(), toml::Value::Float(0.01));
        // 8-9 % repeats at rest: 5 identical readings happen by chance.
        sup.insert(
            "stuck_rest_identical_samples".into(),
            toml::Value::Integer(5),
        );
    });
    let server = h.serve(false, &[]);
    let out = h.afc_rig(&["check", "--duration-s", "0.3"]);
    finish(server);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert_eq!(
        stdout
            .matches("is above supervisor.lvdt_noise_rms_mm = 0.010")
            .count(),
        LEGS,
        "{stdout}"
    );
    // ln(1e-12) / ln(p) with p at its upper bound (about 0.14 over 300
    // readings): 14-16.
    let needed: Vec<u32> = stuck_advice(&stdout);
    assert_eq!(needed.len(), LEGS, "{stdout}");
    assert!(needed.iter().all(|n| (12..=20).contains(n)), "{needed:?}");
}

/// The "set it to at least N" figures of check's at-rest stuck warnings.
fn stuck_advice(stdout: &str) -> Vec<u32> {
    stdout
        .lines()
        .filter(|l| l.contains("stuck_rest_identical_samples = "))
        .filter_map(|l| l.rsplit("at least ").next()?.trim().parse().ok())
        .collect()
}

#[test]
fn a_real_rig_refuses_the_nominal_calibration() {
    // The shipped rig.toml (real IIO devices, no lock-step simulator) with the
    // shipped nominal calibration, freshly dated.
    let h = Hil::new();
    let out = Command::new(BIN)
        .args(["run", "--scenario", "paper-sine-1ms", "--configs"])
        .arg(configs())
        .arg("--rig")
        .arg(h.path("rig.toml"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("nominal calibration shipped with the software")
            && err.contains("afc-rig calibrate"),
        "{err}"
    );
}
