//! A wrong calibration or wiring is refused before it moves the platform,
//! through the binary against `afc-rig serve-sim` on the shipped settings
//! (paper-sine from its first pose), asserted on the simulated tree's truth:
//!
//! - a +50 mm LVDT offset: refused before the valves are enabled (the law
//!   does not map the LVDT's voltage range onto the stroke);
//! - the platform not at the rest pose `rig.toml` states: refused before the
//!   valves are enabled, and `check` names the leg;
//! - a sign-flipped LVDT gain, swapped LVDT channels, swapped valve
//!   channels: stopped by the polarity test with under 2 mm of true motion,
//!   naming the legs;
//! - the shipped settings pass, and `check` reports each leg at rest
//!   against the rest pose.

mod common;

use std::path::Path;

use common::{Truth, finish, run_cmd, serve_at_scenario, text, workdir};

/// The bound on the motion a wrong assumption may cause (`docs/rig.md`'s
/// fault table), m.
const MOTION_MAX_M: f64 = 2e-3;

/// Edit the calibration file of the work directory `dir`: `edit` gets the
/// gains and offsets (leg 1 first).
fn edit_calibration(dir: &Path, edit: impl FnOnce(&mut [f64; 6], &mut [f64; 6])) {
    let p = dir.join("calibration.toml");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let get = |t: &toml::Table, k: &str| -> [f64; 6] {
        let a = t["lvdt"][k].as_array().unwrap();
        std::array::from_fn(|i| a[i].as_float().unwrap())
    };
    let (mut a, mut b) = (get(&t, "gain_m_per_v"), get(&t, "offset_m"));
    edit(&mut a, &mut b);
    let lvdt = t["lvdt"].as_table_mut().unwrap();
    let arr = |v: &[f64; 6]| toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect());
    lvdt.insert("gain_m_per_v".into(), arr(&a));
    lvdt.insert("offset_m".into(), arr(&b));
    std::fs::write(&p, toml::to_string(&t).unwrap()).unwrap();
}

/// Edit the rig.toml the loop runs with (the served tree keeps its wiring).
fn edit_loop_rig(dir: &Path, edit: impl FnOnce(&mut toml::Table)) {
    let p = dir.join("tree/rig.toml");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut t);
    std::fs::write(&p, toml::to_string(&t).unwrap()).unwrap();
}

fn swap_legs(t: &mut toml::Table, key: &str, a: usize, b: usize) {
    let legs = t["legs"].as_array_mut().unwrap();
    let x = legs[a][key].clone();
    let y = legs[b][key].clone();
    legs[a].as_table_mut().unwrap().insert(key.into(), y);
    legs[b].as_table_mut().unwrap().insert(key.into(), x);
}

/// How a run on an edited calibration or wiring ended.
enum Ended {
    /// Refused before the loop connected (exit 1): the valve enable line
    /// as the tree holds it.
    Refused { msg: String, enable: String },
    /// The loop ran: exit code, messages, the truth.
    Ran(Option<i32>, String, Truth),
}

/// Serve, apply `calibration` and `rig` to what the loop believes, run.
fn run_edited(
    calibration: impl FnOnce(&mut [f64; 6], &mut [f64; 6]),
    rig: impl FnOnce(&mut toml::Table),
) -> Ended {
    let dir = workdir();
    edit_calibration(dir.path(), calibration);
    let mut server = serve_at_scenario(dir.path(), &[]);
    edit_loop_rig(dir.path(), rig);
    let out = run_cmd(dir.path()).output().unwrap();
    let msg = text(&out);
    if out.status.code() == Some(1) {
        // Refused: the loop never asked for a period; stop the server.
        let _ = server.kill();
        let _ = server.wait();
        let enable =
            std::fs::read_to_string(dir.path().join("tree/sys/gpio/valve_enable")).unwrap();
        return Ended::Refused { msg, enable };
    }
    finish(server);
    Ended::Ran(out.status.code(), msg, Truth::read(dir.path()))
}

/// The run was refused before the valves were enabled, saying `expect`.
fn assert_refused(e: Ended, expect: &str) {
    match e {
        Ended::Refused { msg, enable } => {
            assert!(msg.contains(expect), "{msg}");
            assert_eq!(enable.trim(), "0", "the valves were enabled");
        }
        Ended::Ran(code, msg, _) => panic!("not refused (exit {code:?}): {msg}"),
    }
}

#[test]
fn an_lvdt_offset_of_50_mm_is_refused_before_the_valves_are_enabled() {
    assert_refused(
        run_edited(|_, b| b[1] += 0.05, |_| {}),
        "leg 2's LVDT law maps",
    );
}

#[test]
fn a_platform_away_from_its_rest_pose_is_refused_and_check_names_the_leg() {
    // 15 mm of heave between where the plant rests and where rig.toml says
    // it does (each leg about 15 mm off, over the 10 mm tolerance): an
    // offset the stroke map alone lets through.
    let lift = |t: &mut toml::Table| {
        let c = t["calibration"].as_table_mut().unwrap();
        let z = c["rest_position_m"][2].as_float().unwrap();
        c["rest_position_m"].as_array_mut().unwrap()[2] = toml::Value::Float(z + 0.015);
    };
    assert_refused(run_edited(|_, _| {}, lift), "at rest leg 1 reads");
    // `check` reports all six and fails.
    let dir = workdir();
    let server = serve_at_scenario(dir.path(), &[]);
    edit_loop_rig(dir.path(), lift);
    let out = common::afc_rig(
        &["check", "--duration-s", "0.2"],
        &dir.path().join("tree/rig.toml"),
    );
    finish(server);
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(1), "{msg}");
    assert_eq!(msg.matches("OUT OF TOLERANCE").count(), 6, "{msg}");
    assert!(msg.contains("check failed: leg 1 reads"), "{msg}");
}

#[test]
fn check_reports_each_leg_at_rest_against_the_rest_pose() {
    let dir = workdir();
    let server = serve_at_scenario(dir.path(), &[]);
    let out = common::afc_rig(
        &["check", "--duration-s", "0.2"],
        &dir.path().join("tree/rig.toml"),
    );
    finish(server);
    let msg = text(&out);
    assert!(out.status.success(), "{msg}");
    for leg in 1..=6 {
        let line = msg
            .lines()
            .find(|l| l.contains(&format!("leg {leg} at rest: ")))
            .unwrap_or_else(|| panic!("{msg}"));
        // The nominal calibration is off by up to a few mm.
        let mm: f64 = line
            .split(", ")
            .nth(2)
            .and_then(|r| r.strip_suffix(" mm"))
            .unwrap()
            .parse()
            .unwrap();
        assert!(mm.abs() < 6.0, "{line}");
    }
    assert!(!msg.contains("OUT OF TOLERANCE"), "{msg}");
}

/// A run stopped by the polarity test: exit 2, `expect` in the messages,
/// under 2 mm of true motion, the enable off at the end.
fn assert_stopped_by_the_polarity_test(e: Ended, expect: &str) {
    let Ended::Ran(code, msg, truth) = e else {
        panic!("refused before the polarity test: {expect}");
    };
    assert_eq!(code, Some(2), "{msg}");
    assert!(msg.contains("polarity test"), "{msg}");
    assert!(msg.contains(expect), "{msg}");
    let moved = truth.max_travel_m();
    eprintln!(
        "{expect}: stopped by the polarity test, true motion {:.2} mm",
        moved * 1e3
    );
    assert!(moved < MOTION_MAX_M, "{moved}");
    let last = truth.rows.last().unwrap();
    assert_eq!(truth.get(last, "enabled"), 0.0);
}

#[test]
fn a_sign_flipped_lvdt_gain_is_stopped_by_the_polarity_test() {
    assert_stopped_by_the_polarity_test(run_edited(|a, _| a[1] = -a[1], |_| {}), "leg 2 moved -");
}

#[test]
fn swapped_lvdt_channels_are_stopped_by_the_polarity_test() {
    assert_stopped_by_the_polarity_test(
        run_edited(|_, _| {}, |t| swap_legs(t, "lvdt", 0, 1)),
        "legs 1 and 2 swapped",
    );
}

#[test]
fn swapped_valve_channels_are_stopped_by_the_polarity_test() {
    assert_stopped_by_the_polarity_test(
        run_edited(|_, _| {}, |t| swap_legs(t, "valve", 0, 1)),
        "legs 1 and 2 swapped",
    );
}

#[test]
fn the_shipped_settings_pass_the_polarity_test_moving_each_leg_about_a_millimetre() {
    let dir = workdir();
    let server = serve_at_scenario(dir.path(), &[]);
    let out = run_cmd(dir.path())
        .args(["--duration-s", "0.5"])
        .env("AFC_RIG_LOG", "info")
        .output()
        .unwrap();
    finish(server);
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(0), "{msg}");
    assert!(msg.contains("polarity test passed"), "{msg}");
    // The test's own periods: from the enable on to the approach's start.
    let truth = Truth::read(dir.path());
    let on = truth
        .rows
        .iter()
        .find(|r| truth.get(r, "enabled") != 0.0)
        .map(|r| r[0] as u64)
        .unwrap();
    let log = common::Log::read(&dir.path().join("run.csv"));
    let approach = log
        .rows
        .iter()
        .find(|r| r[log.col("phase")] == 1.0)
        .map(|r| r[log.col("tick")] as u64)
        .unwrap();
    let moved = truth.travel_m(on, on..=approach);
    eprintln!(
        "polarity test on the shipped settings: {:.2} s, largest true leg travel {:.2} mm",
        (approach - on) as f64 * 1e-3,
        moved * 1e3
    );
    assert!(moved < 1.5e-3, "{moved}");
    assert!(approach - on < 3000, "{} periods", approach - on);
}

/// A refused start's message says its cause once: a missing motion file
/// (its path and the OS error) and a calibration too old (its age), each
/// exactly once in the binary's error line, exit 1 (refused before the rig
/// is opened).
#[test]
fn a_refused_start_says_its_cause_once() {
    let run = |dir: &Path, extra: &[&str]| {
        std::process::Command::new(common::BIN)
            .arg("run")
            .args(extra)
            .arg("--configs")
            .arg(common::configs())
            .arg("--rig")
            .arg(dir.join("rig.toml"))
            .output()
            .unwrap()
    };
    let dir = workdir();
    let missing = dir.path().join("no-such-motion.csv");
    let out = run(dir.path(), &["--motion", missing.to_str().unwrap()]);
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(1), "{msg}");
    let os = std::io::Error::from_raw_os_error(2).to_string();
    let line = msg
        .lines()
        .find(|l| l.contains("refused before any motion"))
        .unwrap_or_else(|| panic!("{msg}"));
    assert_eq!(line.matches(os.as_str()).count(), 1, "{line}");
    assert_eq!(line.matches("no-such-motion.csv").count(), 1, "{line}");
    let missing = line.to_string();
    let dir = workdir();
    let p = dir.path().join("calibration.toml");
    let old: String = std::fs::read_to_string(&p)
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with("created_utc") {
                "created_utc = \"2020-01-01T00:00:00Z\"\n".to_string()
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(&p, old).unwrap();
    let out = run(dir.path(), &["--scenario", "paper-sine-1ms"]);
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(1), "{msg}");
    let line = msg
        .lines()
        .find(|l| l.contains("refuses to start"))
        .unwrap_or_else(|| panic!("{msg}"));
    assert_eq!(line.matches("days old").count(), 1, "{line}");
    eprintln!("missing: {missing}\ntoo old: {line}");
}

/// LVDT noise five times what the stuck detector assumes, from plant time
/// 2.5 s on leg 3 (`--inject lvdt-noise:3@2.5`): a warning naming the
/// leg, the run goes on to its end (the shipped policy, `"warn"`); with
/// `supervisor.lvdt_noise_excess = "fault"`, a trip soon after the noise
/// began, the controlled stop (ramp to park), the enable off at the end,
/// exit 2.
#[test]
fn lvdt_noise_above_the_stuck_detectors_assumption_is_a_warning_or_a_fault() {
    let run = |policy: Option<&str>| {
        let dir = workdir();
        let server = serve_at_scenario(dir.path(), &["lvdt-noise:3@2.5"]);
        if let Some(p) = policy {
            edit_loop_rig(dir.path(), |t| {
                t["supervisor"]
                    .as_table_mut()
                    .unwrap()
                    .insert("lvdt_noise_excess".into(), toml::Value::String(p.into()));
            });
        }
        let out = run_cmd(dir.path()).output().unwrap();
        finish(server);
        (out.status.code(), text(&out), dir)
    };
    let (code, msg, _dir) = run(None);
    assert_eq!(code, Some(0), "{msg}");
    let warned = msg
        .lines()
        .find(|l| l.contains("leg 3's LVDT noise is"))
        .unwrap_or_else(|| panic!("no warning: {msg}"));
    assert!(warned.contains("WARN"), "{warned}");
    assert_eq!(msg.matches("LVDT noise is").count(), 1, "{msg}");
    eprintln!("warn: {warned}");
    let (code, msg, dir) = run(Some("fault"));
    assert_eq!(code, Some(2), "{msg}");
    let (k, reason) = common::first_trip(dir.path());
    assert!(reason.contains("leg 3's LVDT noise is"), "{reason}");
    // Within a second of the noise's start (plant tick 2500).
    assert!((2500..3500).contains(&k), "{k}");
    let report = common::fault_report(&msg);
    assert!(report.contains("ramp to park"), "{report}");
    let truth = Truth::read(dir.path());
    truth.assert_disabled_at_end();
    eprintln!("fault: trip at tick {k}: {report}");
}

/// A valve stuck open (leg 2's drive at +3 V from scenario time 2.0 s,
/// `--inject valve-stuck:2@3.06`): the supervisor stops the run; the final
/// line lists every trip in order with the stop each made; the enable is
/// off at the end and no leg left the stroke. Prints the latency (periods
/// from the injection to the first trip) and the true motion from the
/// injection to the end.
#[test]
fn a_valve_stuck_open_is_stopped_and_the_report_lists_every_trip() {
    let dir = workdir();
    let server = serve_at_scenario(dir.path(), &["valve-stuck:2@3.06"]);
    let out = run_cmd(dir.path()).output().unwrap();
    finish(server);
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    let report = common::fault_report(&msg);
    let (k, reason) = common::first_trip(dir.path());
    assert!(k >= 3060, "tripped at tick {k}, before the injection");
    assert!(report.contains(reason.as_str()), "{report}\n{reason}");
    let truth = Truth::read(dir.path());
    let last = truth.rows.last().unwrap();
    assert_eq!(truth.get(last, "enabled"), 0.0, "enable on at the end");
    truth.assert_inside([1.0, 1.6]);
    // How far leg 2 got from where the loop wanted it, from the injection on.
    let log = common::Log::read(&dir.path().join("run.csv"));
    let (tick, r, m) = (
        log.col("tick"),
        log.col("leg_ref_m_2"),
        log.col("leg_meas_m_2"),
    );
    let off_mm = log
        .rows
        .iter()
        .filter(|row| row[tick] >= 3060.0)
        .map(|row| ((row[m] - row[r]) * 1e3).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "valve stuck open on leg 2: first trip {} periods after the injection ({reason}); leg 2 at most {off_mm:.2} mm from its reference; {report}",
        k - 3060
    );
}
