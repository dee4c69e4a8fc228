//! Every `cargo xtask` subcommand exits non-zero when what it was asked to do
//! did not happen: a run that stopped unplanned, a planned stop that did not
//! come, a refused file or an impossible request. Each case runs the binary
//! as a user would and asserts its exit status and what it says.

mod common;

use common::copy_dir;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(ROOT)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr)
}

/// A copy of `configs/` with `hydraulics.toml`'s bulk modulus at an
/// explicitly overridden absurd value (the plant diverges in period 0) and
/// `paper-step` given `expect` (when `Some`).
fn diverging_configs(expect: Option<&str>) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let src = PathBuf::from(ROOT).join("configs");
    copy_dir(&src, dir.path());
    let h = dir.path().join("hydraulics.toml");
    let t = std::fs::read_to_string(&h).unwrap();
    let line = t
        .lines()
        .find(|l| l.starts_with("bulk_modulus_bar"))
        .unwrap();
    let study =
        "bulk_modulus_bar = { value = 1e300, outside_plausible_range = \"divergence study\" }";
    std::fs::write(&h, t.replacen(line, study, 1)).unwrap();
    if let Some(e) = expect {
        let s = dir.path().join("scenarios/paper-step.toml");
        let t = std::fs::read_to_string(&s).unwrap();
        let t = t.replacen(
            "duration_s = 3.0",
            &format!("duration_s = 3.0\nexpect = \"{e}\""),
            1,
        );
        std::fs::write(&s, t).unwrap();
    }
    dir
}

fn sim(configs: &Path, extra: &[&str]) -> Output {
    let out = configs.join("out");
    let mut args = vec![
        "sim",
        "--scenario",
        "paper-step",
        "--controller",
        "afc",
        "--no-plots",
        "--no-timeseries",
        "--configs",
        configs.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    xtask(&args)
}

#[test]
fn sim_exits_non_zero_on_an_unplanned_stop_and_names_the_diverged_plant() {
    let dir = diverging_configs(None);
    let o = sim(dir.path(), &[]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("  STOPPED: ") && t.contains("diverged"), "{t}");
    assert!(t.contains("did not end as their scenario expects"), "{t}");
    // --json says the same per run.
    let o = sim(dir.path(), &["--json"]);
    assert!(!o.status.success());
    let json = String::from_utf8_lossy(&o.stdout);
    let runs: serde_json::Value = serde_json::from_str(&json).unwrap();
    let run = &runs[0];
    assert_eq!(run["completed"], false, "{json}");
    assert_eq!(run["expected"], "completed", "{json}");
    assert_eq!(run["as_expected"], false, "{json}");
}

#[test]
fn a_planned_stop_is_the_success_and_its_absence_the_failure() {
    let dir = diverging_configs(Some("stopped"));
    let o = sim(dir.path(), &["--json"]);
    let json = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}", text(&o));
    let runs: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(runs[0]["completed"], false, "{json}");
    assert_eq!(runs[0]["as_expected"], true, "{json}");
    // The same scenario on the shipped (healthy) hydraulics completes: that
    // is now the failure.
    let healthy = tempfile::tempdir().unwrap();
    copy_dir(&PathBuf::from(ROOT).join("configs"), healthy.path());
    std::fs::copy(
        dir.path().join("scenarios/paper-step.toml"),
        healthy.path().join("scenarios/paper-step.toml"),
    )
    .unwrap();
    let o = sim(healthy.path(), &["--duration", "0.2"]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(
        t.contains("COMPLETED, but the scenario expects a stop"),
        "{t}"
    );
}

#[test]
fn sweep_exits_non_zero_when_a_draw_stopped() {
    let dir = diverging_configs(None);
    let out = dir.path().join("sweep-out");
    let o = xtask(&[
        "sweep",
        "--draws",
        "1",
        "--scenario",
        "paper-step",
        "--controller",
        "afc",
        "--duration",
        "0.2",
        "--no-calibrate",
        "--no-plots",
        "--configs",
        dir.path().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("stopped before the end"), "{t}");
}

#[test]
fn refused_files_and_impossible_requests_exit_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("log.csv");
    std::fs::write(&garbage, "not,a,run,log\n1,2,3\n").unwrap();
    let bad_fis = dir.path().join("bad.toml");
    std::fs::write(&bad_fis, "[system]\nname = 3\n").unwrap();
    for (args, what) in [
        (vec!["kin", "ik", "--pose", "0,0,5,0,0,0"], "unreachable"),
        (vec!["plot", garbage.to_str().unwrap()], "log.csv"),
        (
            vec![
                "fuzzy",
                "eval",
                "--system",
                bad_fis.to_str().unwrap(),
                "--input",
                "0",
            ],
            "bad.toml",
        ),
        (
            vec!["sim", "--scenario", "no-such-scenario", "--no-plots"],
            "no-such-scenario",
        ),
        (
            vec![
                "sim",
                "--host",
                "127.0.0.1:0",
                "--unauthenticated",
                "--duration=-1",
                "--no-plots",
            ],
            "--duration",
        ),
        (
            vec![
                "sim",
                "--motion",
                "configs/motion/chirp.csv",
                "--duration=NaN",
                "--no-plots",
            ],
            "--duration",
        ),
    ] {
        let o = xtask(&args);
        let t = text(&o);
        assert!(!o.status.success(), "{args:?}: {t}");
        assert!(t.contains(what), "{args:?}: {t}");
    }
}

/// The README's main job: one scenario, every controller, on the shipped
/// configs, from the repository root. Every run completes as its scenario expects and writes its time
/// series and summary.
#[test]
fn the_main_job_runs_every_controller_on_the_shipped_configs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    let o = xtask(&[
        "sim",
        "--scenario",
        "paper-step",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let json = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let runs: serde_json::Value = serde_json::from_str(&json).unwrap();
    let runs = runs.as_array().unwrap();
    assert!(runs.len() >= 5, "{json}");
    for run in runs {
        assert_eq!(run["completed"], true, "{run}");
        assert_eq!(run["as_expected"], true, "{run}");
        let dir = PathBuf::from(run["dir"].as_str().unwrap());
        let dir = if dir.is_absolute() {
            dir
        } else {
            PathBuf::from(ROOT).join(dir)
        };
        assert!(dir.join("timeseries.csv").is_file(), "{run}");
        let rms = run["leg_error_rms_mm"].as_f64().unwrap();
        assert!(rms.is_finite() && rms > 0.0, "{run}");
    }
}
