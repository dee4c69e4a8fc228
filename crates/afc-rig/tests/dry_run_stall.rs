//! A real-time stall of `afc-rig --dry-run` (the whole process stopped by
//! `SIGSTOP` for 0.1, 0.5 and 2 s mid-scenario, then `SIGCONT`): the loop's
//! first wake-up after it, as late as the stall, trips "control loop
//! stalled"; the dry run's plant (which ran the stall's periods on the last
//! command, as a real plant would, until the modelled watchdog's relay
//! opened) saw the relay open, no leg left the stroke, and the enable is
//! off at the end.
//!
//! Ignored by default: the dry run paces itself on the real clock, and on a
//! loaded build machine its own late wake-ups can trip before the injected
//! stall. Run on a quiet machine (`docs/rig.md`, the fault table):
//! `cargo test -p afc-rig --test dry_run_stall -- --ignored --nocapture`.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_afc-rig");

fn configs() -> std::path::PathBuf {
    std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs"))
}

/// `kill -SIG pid`.
fn signal(sig: &str, pid: u32) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} {pid}");
}

/// The number before `word` in `line` (e.g. "1995 periods missed").
fn number_before(line: &str, word: &str) -> Option<f64> {
    let head = &line[..line.find(word)?];
    head.split_whitespace().last()?.parse().ok()
}

/// One dry run at a time: each pins its loop to `realtime.cpu`.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// One dry run stopped for `stall_ms` about 1 s after the valves are on.
fn stalled_dry_run(stall_ms: u64) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut child = Command::new(BIN)
        .args(["--dry-run", "--duration-s", "6", "--configs"])
        .arg(configs())
        .arg("--rig")
        .arg(configs().join("rig.toml"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (tx, rx) = mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.contains("valves enabled") {
                let _ = tx.send(());
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    if rx.recv_timeout(Duration::from_secs(60)).is_err() {
        let _ = child.kill();
        let out = child.wait_with_output().unwrap();
        let stderr = reader.join().unwrap();
        panic!(
            "the dry run never enabled the valves: {}\n{stderr}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    // The polarity test is done; the approach is short (the plant starts at
    // the scenario's first pose): 1 s on, the legs are moving.
    std::thread::sleep(Duration::from_secs(1));
    signal("-STOP", child.id());
    std::thread::sleep(Duration::from_millis(stall_ms));
    signal("-CONT", child.id());
    let out = child.wait_with_output().unwrap();
    let stderr = reader.join().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "{stdout}\n{stderr}");
    let report = stdout
        .lines()
        .find(|l| l.starts_with("afc-rig: FAULT"))
        .unwrap_or_else(|| panic!("{stdout}"));
    // The stall's own trip, first: its wake-up came about the stall late.
    let first = report
        .find("control loop stalled")
        .unwrap_or_else(|| panic!("{report}"));
    let late_ms = number_before(&report[first..], "ms after its period").unwrap();
    assert!(
        late_ms >= 0.9 * stall_ms as f64,
        "{late_ms} ms late for a {stall_ms} ms stall: {report}"
    );
    let truth = assert_plant_truth(&stdout);
    eprintln!("stall {stall_ms} ms: {report}\n  {truth}");
}

/// The dry run's "# Plant truth" line of `stdout`: every leg inside the
/// stroke, the watchdog's relay opened, the enable off at the end.
fn assert_plant_truth(stdout: &str) -> &str {
    let truth = stdout
        .lines()
        .find(|l| l.starts_with("# Plant truth"))
        .unwrap_or_else(|| panic!("{stdout}"));
    let legs = truth.split("legs ").nth(1).unwrap();
    let legs = &legs[..legs.find(" m;").unwrap()];
    let (lo, hi) = legs.split_once("..").unwrap();
    let (lo, hi): (f64, f64) = (lo.parse().unwrap(), hi.parse().unwrap());
    let rig: toml::Table =
        toml::from_str(&std::fs::read_to_string(configs().join("rig.toml")).unwrap()).unwrap();
    let stroke = rig["supervisor"]["leg_length_range_m"].as_array().unwrap();
    let (min, max) = (stroke[0].as_float().unwrap(), stroke[1].as_float().unwrap());
    assert!(lo >= min && hi <= max, "a leg past its end stop: {truth}");
    let open = number_before(truth, "plant periods").unwrap();
    assert!(open >= 1.0, "the watchdog's relay never opened: {truth}");
    assert!(truth.ends_with("enable off at the end"), "{truth}");
    truth
}

#[test]
#[ignore = "real time: run on a quiet machine (docs/rig.md)"]
fn a_stall_of_a_tenth_of_a_second_trips_the_dry_run() {
    stalled_dry_run(100);
}

#[test]
#[ignore = "real time: run on a quiet machine (docs/rig.md)"]
fn a_stall_of_half_a_second_trips_the_dry_run() {
    stalled_dry_run(500);
}

#[test]
#[ignore = "real time: run on a quiet machine (docs/rig.md)"]
fn a_stall_of_two_seconds_trips_the_dry_run() {
    stalled_dry_run(2000);
}
