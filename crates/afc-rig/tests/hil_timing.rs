//! The loop's timing and the rig's heartbeat watchdog, through the binary
//! against `afc-rig serve-sim` on the shipped settings, asserted on the
//! simulated tree's truth (`tree/truth.csv`: the enable line, whether the
//! spools saw it, the true leg lengths):
//!
//! - a clock stall of 0.1, 0.5 and 2 s mid-motion: a stall fault at the first
//!   wake-up after it, the watchdog's relay open within its timeout, under
//!   2 mm of true motion on the held command before it opens (what the stall
//!   adds to the spools' and oil columns' own stopping distance, which any
//!   stop from that speed has), no leg past its end stop, the enable off at
//!   the end;
//! - clock jitter that misses periods on consecutive wake-ups: a deadline
//!   fault;
//! - `SIGKILL` mid-motion: the loop leaves the enable on, the watchdog's
//!   relay opens within its timeout and the legs come to rest;
//! - a run log that cannot be written (a full 2 MB tmpfs): a warning, the
//!   controlled stop, the run report, exit 2.

mod common;

use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{
    Truth, configs, finish, first_trip, run_cmd, serve_at_scenario as serve, text, workdir,
};

/// Injections at plant time 3.06 s = scenario time 2.0 s (after 0.5 s of
/// settling and the polarity test's 0.56 s beyond the 0.48 s of it the
/// settling gives it): paper-sine's legs move at about 0.3 m/s then.
const AT: f64 = 3.06;
const AT_TICK: u64 = 3060;

/// The bound on the motion a wrong assumption may add, m.
const MOTION_MAX_M: f64 = 2e-3;

/// The shipped rig's settings the assertions use.
struct Shipped {
    end_stops_m: [f64; 2],
    watchdog_ticks: u64,
    soft_end_stop_m: f64,
    deadline_misses_max: u64,
}

fn shipped() -> Shipped {
    let rig = rig_config::RigConfig::load(&configs().join("rig.toml")).unwrap();
    let period = rig.realtime.period_s;
    let timeout = rig
        .gpio
        .watchdog_timeout_s
        .expect("the shipped rig.toml sets gpio.watchdog_timeout_s");
    Shipped {
        end_stops_m: rig.supervisor.leg_length_range_m,
        watchdog_ticks: (timeout / period - 1e-9).ceil() as u64,
        soft_end_stop_m: rig.supervisor.soft_end_stop_m,
        deadline_misses_max: u64::from(rig.supervisor.deadline_misses_max),
    }
}

#[test]
fn a_clock_stall_is_a_stall_fault_and_the_watchdog_opens_within_its_timeout() {
    let s = shipped();
    // The relay opens on exactly the wake-ups the loop calls a stall.
    assert_eq!(s.watchdog_ticks, s.deadline_misses_max);
    for stall_s in [0.1f64, 0.5, 2.0] {
        let dir = workdir();
        let ms = stall_s * 1e3;
        let server = serve(dir.path(), &[&format!("clock-stall:{ms}@{AT}")]);
        let out = run_cmd(dir.path()).output().unwrap();
        finish(server);
        let msg = text(&out);
        assert_eq!(out.status.code(), Some(2), "stall {stall_s} s: {msg}");
        assert!(msg.contains("control loop stalled"), "{msg}");
        let missed = (stall_s * 1e3).round() as u64;
        let (k, reason) = first_trip(dir.path());
        // The first wake-up after the stall trips, whatever came before.
        assert_eq!(k, AT_TICK + missed, "stall {stall_s} s: {reason}");
        assert!(
            reason.contains(&format!("{missed} periods missed")),
            "{reason}"
        );
        let truth = Truth::read(dir.path());
        // The periods of the stall, the loop asleep: served to no one.
        for t in AT_TICK + 1..=AT_TICK + missed {
            assert_eq!(truth.get(truth.at(t), "loop_served"), 0.0, "tick {t}");
        }
        // The watchdog's relay opens within its timeout, the enable line
        // still on (the loop is asleep); it stays open.
        let drop = truth
            .rows
            .iter()
            .find(|r| r[0] as u64 > AT_TICK && truth.get(r, "valves_live") == 0.0)
            .map(|r| r[0] as u64)
            .expect("the relay never opened");
        assert!(
            drop <= AT_TICK + s.watchdog_ticks,
            "stall {stall_s} s: the relay opened at tick {drop}"
        );
        assert_eq!(truth.get(truth.at(drop), "enabled"), 1.0);
        for t in drop..=AT_TICK + missed {
            assert_eq!(truth.get(truth.at(t), "valves_live"), 0.0, "tick {t}");
        }
        truth.assert_inside(s.end_stops_m);
        let moved = truth.travel_m(AT_TICK, AT_TICK..=AT_TICK + missed);
        let held = truth.travel_m(AT_TICK, AT_TICK..=drop);
        let stopping = truth.travel_m(drop, drop..=AT_TICK + missed);
        eprintln!(
            "clock stall {stall_s} s at {AT} s: relay open {} periods after it, stall fault at tick {k}; true travel during the stall {:.2} mm: {:.2} mm on the held command, {:.2} mm stopping after the relay opened",
            drop - AT_TICK,
            moved * 1e3,
            held * 1e3,
            stopping * 1e3
        );
        // On the held command for the watchdog's timeout: under 2 mm; then
        // the spools close and the oil columns stop the legs (as for a
        // hold from the same speed): in all, less than the soft end-stop
        // zone's width.
        assert!(held < MOTION_MAX_M, "{held}");
        assert!(moved < s.soft_end_stop_m, "{moved}");
        // The loop's stop: valves null and the enable off from the step after
        // the trip on, and no motion after it.
        for r in truth.rows.iter().filter(|r| r[0] as u64 > k) {
            assert_eq!(truth.get(r, "enabled"), 0.0, "tick {}", r[0]);
        }
        let last = truth.rows.last().unwrap()[0] as u64;
        assert!(last > k, "no plant step after the trip");
        assert!(truth.travel_m(k, k..=last) < 1e-3);
    }
}

#[test]
fn clock_jitter_that_misses_periods_is_a_deadline_fault() {
    let s = shipped();
    let dir = workdir();
    // Every wake-up up to 2.5 ms late: 0, 1 or 2 periods missed each, never
    // a stall on its own; over consecutive late wake-ups they add up.
    let server = serve(dir.path(), &[&format!("clock-jitter:2.5@{AT}")]);
    let out = run_cmd(dir.path()).output().unwrap();
    finish(server);
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    let (k, reason) = first_trip(dir.path());
    assert!(
        reason.contains("consecutive control periods missed"),
        "{reason}"
    );
    assert!((AT_TICK..AT_TICK + 100).contains(&k), "{k}");
    let truth = Truth::read(dir.path());
    let skipped = truth
        .rows
        .iter()
        .filter(|r| truth.get(r, "loop_served") == 0.0)
        .count();
    assert!(skipped >= 3, "{skipped}");
    truth.assert_inside(s.end_stops_m);
    truth.assert_disabled_at_end();
    // The jitter goes on during the stop's ramp: a second trip holds, and
    // the final line says both, in order, with the stop each made.
    let last_line = common::fault_report(&msg);
    assert!(
        last_line.contains("ramp to park with the valves live for")
            && last_line.contains("; then at period")
            && last_line.contains("valves nulled at once"),
        "{last_line}"
    );
    eprintln!("clock jitter 0..2.5 ms from {AT} s: {reason} at tick {k}; {last_line}");
}

#[test]
fn a_log_that_cannot_be_written_is_a_controlled_stop_with_a_report() {
    let s = shipped();
    let dir = workdir();
    // A full disk: a 2 MB tmpfs, room for the log's header and about two
    // seconds of records (a log that cannot even be created is refused before
    // anything moves, exit 1: `/dev/full` shows that).
    let full = dir.path().join("full");
    std::fs::create_dir(&full).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=2m", "tmpfs"])
        .arg(&full)
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("SKIPPED: mounting a small tmpfs needs root");
        return;
    }
    let server = serve(dir.path(), &[]);
    let log = full.join("run.csv");
    let out = common::afc_rig(
        &[
            "run",
            "--scenario",
            "paper-sine-1ms",
            "--log",
            log.to_str().unwrap(),
        ],
        &dir.path().join("tree/rig.toml"),
    );
    finish(server);
    let _ = std::process::Command::new("umount").arg(&full).status();
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    assert!(
        msg.contains("WARNING: the run log cannot be written"),
        "{msg}"
    );
    let report = common::fault_report(&msg);
    assert!(
        report.contains("the run log cannot be written")
            && report.contains("ramp to park, park reached"),
        "{report}"
    );
    assert!(msg.contains("afc-rig: the run log is incomplete"), "{msg}");
    let period: u64 = report
        .split("FAULT at period ")
        .nth(1)
        .and_then(|r| r.split(':').next())
        .unwrap()
        .parse()
        .unwrap();
    let truth = Truth::read(dir.path());
    truth.assert_inside(s.end_stops_m);
    truth.assert_disabled_at_end();
    eprintln!("run log on a full tmpfs: {report}");
    // The writer fails at its first flush: the stop comes early in the run.
    assert!(period < 5_000, "{period}");
}

#[test]
fn after_sigkill_the_watchdog_drops_the_valves_within_its_timeout() {
    let s = shipped();
    let dir = workdir();
    let server = serve(dir.path(), &[]);
    let mut child = run_cmd(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Mid-motion: wait until the log has 500 scenario rows (phase 2).
    let log = dir.path().join("run.csv");
    let t = Instant::now();
    loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let mut rows = text.lines().filter(|l| !l.starts_with('#'));
        let phase = rows
            .next()
            .and_then(|h| h.split(',').position(|c| c == "phase"));
        let n = phase.map_or(0, |p| {
            rows.filter(|r| r.split(',').nth(p) == Some("2")).count()
        });
        if n > 500 {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the scenario never started"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    finish(server);
    let truth = Truth::read(dir.path());
    let last_served = truth
        .rows
        .iter()
        .rev()
        .find(|r| truth.get(r, "loop_served") == 1.0)
        .map(|r| r[0] as u64)
        .unwrap();
    // Killed mid-motion: the enable line stays on, nothing else drops it.
    let last = truth.rows.last().unwrap();
    assert_eq!(truth.get(last, "enabled"), 1.0);
    assert_eq!(
        truth.get(last, "valves_live"),
        0.0,
        "the relay never opened"
    );
    let drop = truth
        .rows
        .iter()
        .find(|r| r[0] as u64 > last_served && truth.get(r, "valves_live") == 0.0)
        .map(|r| r[0] as u64)
        .unwrap();
    // The loop toggles the heartbeat after each wake-up: its last one came
    // before or just after the last served period (killed before or after
    // toggling), so the relay opens within the timeout of that, one period
    // more at most from the last served period.
    assert!(
        drop <= last_served + s.watchdog_ticks + 1,
        "the relay opened {} periods after the loop's last period",
        drop - last_served
    );
    let moved = truth.travel_m(last_served, last_served..=drop);
    let end = last[0] as u64;
    let after = truth.travel_m(drop, drop..=end);
    eprintln!(
        "SIGKILL mid-motion: relay open {} periods after the last served period; true travel before it {:.2} mm, in the {} periods after it {:.3} mm",
        drop - last_served,
        moved * 1e3,
        end - drop,
        after * 1e3
    );
    assert!(moved < s.soft_end_stop_m, "{moved}");
    assert!(end - drop >= 50, "the trace stops too soon after the drop");
    assert!(after < 2e-3, "{after}");
    truth.assert_inside(s.end_stops_m);
}
