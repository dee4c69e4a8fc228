//! `afc-rig run --host` through the unmodified binary against the simulated
//! IIO tree (`afc-rig serve-sim`, lock-step), with a host thread in the test
//! speaking docs/host-protocol.md through host-link's codec: one session
//! engages, streams a heave-and-roll sine at 100 Hz and parks (exit 0,
//! tracked); in another the host falls silent: "host lost", the controlled
//! stop (hold, then the park ramp), the exit code of a fault. In the cueing
//! mode (setpoint mode 2) a held surge cue becomes the washout's steady pitch.
//!
//! The local arm: the shipped rig.toml wires an arm input (`gpio.arm`), which
//! the simulated tree makes a file (`tree/sys/gpio/arm`, "1" closed) the test
//! writes. With it open the host's engage is refused and reported (armed bit
//! clear, the `not_armed` counter), nothing moves; opening it while tracking
//! is the operator stop (hold, park ramp, "OPERATOR STOP"). The silent-host
//! session runs on a rig.toml without `gpio.arm`, armed by `--arm`.
//!
//! The lock-step plant runs as fast as the loop, not in real time, so the
//! host paces itself on the controller's clock: one setpoint per status
//! datagram (the test's copy of `configs/host.toml` sets `udp.status_rate_hz`
//! to the host's 100 Hz), stamped 10 ms ahead of the status's controller time.
//! Its clock is thus the controller's, which it learns from a first session
//! ack: a second start dated by it begins the session (a start dated by
//! another clock than the setpoints' would leave them outside the freshness
//! window). A host that parks before any engage ends the run: exit 0, the
//! link's counters by name at the end.

mod common;

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::{BIN, Log, configs, copy_dir, workdir};
use host_link::codec::{self, Command as HostCommand, FromController, Key, Mode, Setpoint, Start};
use host_link::{Fault, Phase, Status};

/// The test's shared key (written to the test configs' `host.key`, 0600).
const KEY: [u8; codec::KEY_LEN] = [0x5a; codec::KEY_LEN];

fn key() -> Key {
    Key::new(&KEY)
}

/// The host's rate, Hz (and the status rate of the test's configs).
const HOST_RATE_HZ: f64 = 100.0;

/// The park pose's heave (rig.toml `supervisor.park_position_m`), m.
fn park_z_m() -> f64 {
    let rig: toml::Table =
        toml::from_str(&std::fs::read_to_string(configs().join("rig.toml")).unwrap()).unwrap();
    rig["supervisor"]["park_position_m"][2].as_float().unwrap()
}

/// The shipped configs with `udp.status_rate_hz` at the host's rate.
fn host_configs(dir: &Path) -> PathBuf {
    let to = dir.join("configs");
    copy_dir(&configs(), &to);
    let path = to.join("host.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("status_rate_hz"))
        .expect("host.toml has udp.status_rate_hz")
        .to_string();
    let text = text.replace(&line, &format!("status_rate_hz = {HOST_RATE_HZ:.1}"));
    std::fs::write(&path, text).unwrap();
    // `[auth] key_file = "host.key"`, beside host.toml, owner-only.
    let key_path = to.join("host.key");
    std::fs::write(&key_path, KEY).unwrap();
    std::fs::set_permissions(&key_path, std::fs::Permissions::from_mode(0o600)).unwrap();
    to
}

/// The controlled stop as the host saw it: a fault-holding status, then a
/// fault-parking one, among `statuses`.
fn assert_held_then_parked(statuses: &[Status]) {
    assert!(statuses.iter().any(|st| st.phase == Phase::FaultHolding));
    assert!(statuses.iter().any(|st| st.phase == Phase::FaultParking));
}

/// The host's motion at its time `t_s`: heave +-30 mm about 1.17 m at
/// 0.5 Hz and roll 1.5 deg at 0.4 Hz.
fn host_pose(t_s: f64) -> [f64; 6] {
    let w = std::f64::consts::TAU;
    let z = 1.17 + 0.03 * (w * 0.5 * t_s).sin();
    let roll = 1.5_f64.to_radians() * (w * 0.4 * t_s).sin();
    [0.0, 0.0, z, roll, 0.0, 0.0]
}

/// The host's motion as setpoints: a mode and its six values at `t_s`.
type Motion = fn(f64) -> (Mode, [f64; 6]);

fn pose_motion(t_s: f64) -> (Mode, [f64; 6]) {
    (Mode::Pose, host_pose(t_s))
}

/// The surge specific force of [`surge_cue`], m/s^2.
const SURGE_MPS2: f64 = 2.0;

/// Until this host time the surge cue is held; then the vehicle is at rest
/// (1 g, no rates), and the washout brings the platform back to neutral
/// before the host parks (at 14 s).
const SURGE_END_S: f64 = 8.0;

/// The cueing mode: a held surge specific force at 1 g, then rest.
fn surge_cue(t_s: f64) -> (Mode, [f64; 6]) {
    let fx = if t_s < SURGE_END_S { SURGE_MPS2 } else { 0.0 };
    (Mode::Cues, [fx, 0.0, 9.80665, 0.0, 0.0, 0.0])
}

/// What the host does after the controller's clock passes `until_s`.
#[derive(Clone, Copy)]
enum Then {
    /// Send `Park` until the platform is parked.
    Park,
    /// Send nothing more (keep listening).
    FallSilent,
    /// Open the rig's arm input (write "0" to its file) and keep streaming.
    Disarm,
}

/// What the host saw.
#[derive(Default)]
struct HostSide {
    statuses: Vec<Status>,
    /// Controller time of the status answered by the last setpoint sent, s.
    last_setpoint_at_s: f64,
    /// Controller time of the status after which the arm was opened, s.
    disarmed_at_s: Option<f64>,
}

/// How the rig is armed in a session.
#[derive(Clone, Copy, PartialEq)]
enum Arm {
    /// A rig.toml without `gpio.arm`, run with `--arm`.
    Flag,
    /// The arm input of the shipped rig.toml (a file of the tree), closed
    /// or open at the start.
    Input { closed: bool },
}

/// Close (`true`) or open the tree's arm input: its file rewritten in place
/// at offset 0, as a GPIO value file changes (a truncating write could be
/// read empty: a read fault, which disarms at once).
fn write_arm(file: &Path, closed: bool) {
    use std::os::unix::fs::FileExt;
    let f = std::fs::OpenOptions::new().write(true).open(file).unwrap();
    f.write_at(if closed { b"1\n" } else { b"0\n" }, 0).unwrap();
}

/// The host: engage, stream `host_pose` one setpoint per status until the
/// controller's clock reaches `until_s`, then `then` (`arm_file`: the
/// tree's arm input); returns when the controller's last status (idle or
/// faulted) arrives or it goes quiet.
fn host(rig: SocketAddr, until_s: f64, then: Then, arm_file: &Path) -> HostSide {
    host_with(rig, until_s, then, arm_file, pose_motion)
}

/// [`host`] streaming `motion` instead of `host_pose`.
fn host_with(
    rig: SocketAddr,
    until_s: f64,
    then: Then,
    arm_file: &Path,
    motion: Motion,
) -> HostSide {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut side = HostSide::default();
    let (id, t0_us) = start_session(&sock, rig);
    let mut seq = 0u32;
    let mut last_host_us = 0u64;
    let mut send = |command: HostCommand, host_us: u64, side: &mut HostSide, t_s: f64| {
        let host_us = host_us.max(last_host_us + 1);
        last_host_us = host_us;
        let (mode, values) = motion(host_us as f64 * 1e-6);
        let sp = Setpoint {
            session_id: id,
            sequence: seq,
            host_time_us: host_us,
            mode,
            command,
            values,
        };
        seq += 1;
        let mut bytes = [0u8; codec::SETPOINT_LEN];
        codec::encode_setpoint(&sp, &key(), &mut bytes);
        sock.send_to(&bytes, rig).unwrap();
        side.last_setpoint_at_s = t_s;
    };
    // The first setpoint (the controller answers only a host it accepted).
    send(HostCommand::Engage, t0_us, &mut side, 0.0);
    let mut buf = [0u8; 512];
    let mut quiet = Instant::now();
    loop {
        let n = match sock.recv(&mut buf) {
            Ok(n) => n,
            Err(_) if quiet.elapsed() > Duration::from_secs(20) => return side,
            Err(_) => {
                if side.statuses.is_empty() {
                    send(HostCommand::Engage, t0_us, &mut side, 0.0);
                }
                continue;
            }
        };
        quiet = Instant::now();
        let Ok(FromController::Status(st)) = codec::decode_from_controller(&buf[..n], &key())
        else {
            continue;
        };
        side.statuses.push(st);
        // The last status of a run: faulted, or idle again after the park.
        if st.phase == Phase::Faulted || (st.phase == Phase::Idle && past(&st, until_s)) {
            return side;
        }
        let t = st.controller_time_us as f64 * 1e-6;
        let next_us = st.controller_time_us + (1e6 / HOST_RATE_HZ) as u64;
        match (t < until_s, then) {
            (true, _) => send(HostCommand::Engage, next_us, &mut side, t),
            (false, Then::Park) => send(HostCommand::Park, next_us, &mut side, t),
            (false, Then::FallSilent) => {}
            (false, Then::Disarm) => {
                if side.disarmed_at_s.is_none() {
                    write_arm(arm_file, false);
                    side.disarmed_at_s = Some(t);
                }
                send(HostCommand::Engage, next_us, &mut side, t);
            }
        }
    }
}

/// The session start: a fresh nonce until the rig's ack (it listens only
/// after settling). The host's clock is the controller's (it paces itself
/// on the status), which it learns from the first ack: a second start dated
/// by it begins the session. The session id to seal setpoints with, and the
/// controller's time of that ack, us (the host's clock for its first
/// setpoint).
fn start_session(sock: &UdpSocket, rig: SocketAddr) -> (u64, u64) {
    let mut rx = [0u8; 512];
    let mut host_time_us = None;
    for nonce in 1..=600u64 {
        let mut b = [0u8; codec::START_LEN];
        let st = Start {
            host_nonce: nonce,
            host_time_us: host_time_us.unwrap_or(0),
        };
        codec::encode_start(&st, &key(), &mut b);
        sock.send_to(&b, rig).unwrap();
        if let Ok(n) = sock.recv(&mut rx)
            && let Ok(FromController::Ack(a)) = codec::decode_from_controller(&rx[..n], &key())
            && a.host_nonce == nonce
        {
            match host_time_us {
                None => host_time_us = Some(a.controller_time_us),
                Some(_) => return (a.session_id, a.controller_time_us),
            }
        }
    }
    panic!("no session ack from the rig");
}

fn past(st: &Status, until_s: f64) -> bool {
    st.controller_time_us as f64 * 1e-6 >= until_s
}

/// One host session through the binary: its output, its log, the host's side.
struct Session {
    out: Output,
    stderr: String,
    log: Log,
    log_text: String,
    host: HostSide,
    /// The test's `host.toml` (watchdog and hold as shipped).
    config: host_link::HostConfig,
    wall_s: f64,
}

/// A session armed by `arm`, the host's side played by `drive` (given the
/// rig's address, the tree's arm file and the rig's process id).
fn session(arm: Arm, drive: impl FnOnce(SocketAddr, &Path, u32) -> HostSide) -> Session {
    session_edited(arm, false, &[], |_| {}, drive).0
}

/// [`session`] with `edit` applied to the work directory after the tree is
/// served (the tree keeps the true wiring and law; the loop reads the
/// edited `tree/rig.toml` and `calibration.toml`); also the served truth.
/// `at_scenario`: the plant rests at paper-sine's first pose (legs near
/// mid-stroke, where a sign-flipped LVDT law still reads about right)
/// instead of the host's.
fn session_edited(
    arm: Arm,
    at_scenario: bool,
    inject: &[&str],
    edit: impl FnOnce(&Path),
    drive: impl FnOnce(SocketAddr, &Path, u32) -> HostSide,
) -> (Session, common::Truth) {
    let start = Instant::now();
    let dir = workdir();
    let cfg = host_configs(dir.path());
    if arm == Arm::Flag {
        let path = dir.path().join("rig.toml");
        let mut rig: toml::Table =
            toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let gpio = rig["gpio"].as_table_mut().unwrap();
        gpio.remove("arm");
        gpio.remove("arm_debounce_periods");
        std::fs::write(&path, toml::to_string(&rig).unwrap()).unwrap();
    }
    let server = if at_scenario {
        common::serve_at_scenario(dir.path(), inject)
    } else {
        common::serve_injecting(dir.path(), &cfg, inject)
    };
    let arm_file = dir.path().join("tree/sys/gpio/arm");
    if arm == (Arm::Input { closed: true }) {
        write_arm(&arm_file, true);
    }
    edit(dir.path());
    let mut rig = Command::new(BIN)
        .arg("run")
        .args(["--host", "127.0.0.1:0"])
        .args(if arm == Arm::Flag {
            &["--arm"][..]
        } else {
            &[]
        })
        .arg("--log")
        .arg(dir.path().join("run.csv"))
        .args(["--model-error", "0.2", "--settle-s", "0.2"])
        .arg("--configs")
        .arg(&cfg)
        .arg("--rig")
        .arg(dir.path().join("tree/rig.toml"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The address the rig listens on, from its first lines.
    let (tx, rx) = mpsc::channel();
    let stderr = rig.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(a) = line.split("listening on ").nth(1) {
                let _ = tx.send(a.trim().parse::<SocketAddr>().unwrap());
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let addr = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the rig did not say where it listens");
    let host_side = drive(addr, &arm_file, rig.id());
    let out = rig.wait_with_output().unwrap();
    let stderr = reader.join().unwrap();
    // The loop gone, the server ends by itself and its truth is complete.
    common::finish(server);
    let truth = common::Truth::read(dir.path());
    let session = Session {
        log: Log::read(&dir.path().join("run.csv")),
        log_text: std::fs::read_to_string(dir.path().join("run.csv")).unwrap(),
        out,
        stderr,
        host: host_side,
        config: host_link::HostConfig::load(cfg.join("host.toml")).unwrap(),
        wall_s: start.elapsed().as_secs_f64(),
    };
    (session, truth)
}

/// RMS over `rows` of measured minus reference leg length, mm.
fn leg_rms_mm(log: &Log, rows: &[&Vec<f64>]) -> f64 {
    let legs: Vec<(usize, usize)> = (1..=6)
        .map(|i| {
            (
                log.col(&format!("leg_ref_m_{i}")),
                log.col(&format!("leg_meas_m_{i}")),
            )
        })
        .collect();
    let (mut sq, mut n) = (0.0, 0.0);
    for f in rows {
        for &(r, m) in &legs {
            sq += ((f[m] - f[r]) * 1e3).powi(2);
            n += 1.0;
        }
    }
    (sq / f64::max(n, 1.0)).sqrt()
}

/// The polarity test ran at the first engage, then the join onto the
/// host's motion (logged as the approach), far inside the following-error
/// limit.
fn assert_tested_then_joined(s: &Session) {
    assert!(s.stderr.contains("polarity test passed"), "{}", s.stderr);
    assert!(
        s.stderr.contains("joining the host's motion"),
        "{}",
        s.stderr
    );
    let (join_s, join_max_mm) = join_error_mm(&s.log);
    eprintln!(
        "afc-rig run --host: approach and join {join_s:.2} s, largest leg error {join_max_mm:.2} mm (limit 10 mm)"
    );
    assert!(join_s > 0.0 && join_max_mm < 5.0, "{join_max_mm} mm");
}

/// The approach and the join onto the host's motion (the log's phase 1):
/// their length, s (1 ms periods), and the largest leg error in them, mm.
fn join_error_mm(log: &Log) -> (f64, f64) {
    let phase = log.col("phase");
    let joining: Vec<&Vec<f64>> = log.rows.iter().filter(|r| r[phase] == 1.0).collect();
    let max_mm = (1..=6)
        .flat_map(|i| {
            let (r, m) = (
                log.col(&format!("leg_ref_m_{i}")),
                log.col(&format!("leg_meas_m_{i}")),
            );
            joining.iter().map(move |f| ((f[m] - f[r]) * 1e3).abs())
        })
        .fold(0.0, f64::max);
    (joining.len() as f64 * 1e-3, max_mm)
}

#[test]
fn a_host_engages_streams_a_sine_and_parks_through_the_binary() {
    let s = session(Arm::Input { closed: true }, |a, arm, _| {
        host(a, 16.0, Then::Park, arm)
    });
    let stdout = String::from_utf8_lossy(&s.out.stdout);
    assert_eq!(s.out.status.code(), Some(0), "{stdout}\n{}", s.stderr);
    assert!(stdout.contains("completed"), "{stdout}");
    let log = &s.log;
    let (t, phase) = (log.col("t_loop_s"), log.col("phase"));
    let (z, roll, est_z) = (
        log.col("ref_z_m"),
        log.col("ref_roll_rad"),
        log.col("est_z_m"),
    );
    let track: Vec<&Vec<f64>> = log.rows.iter().filter(|r| r[phase] == 2.0).collect();
    let t0 = track.first().expect("no tracking rows")[t];
    let t1 = track.last().unwrap()[t];
    // From 1 s into tracking: the shaper has brought the platform from
    // park onto the host's motion.
    let settled: Vec<&Vec<f64>> = track.iter().copied().filter(|r| r[t] > t0 + 1.0).collect();
    let rms = leg_rms_mm(log, &settled);
    let (zmin, zmax) = settled
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(r[z]), b.max(r[z])));
    let rmax = settled.iter().fold(0.0_f64, |a, r| a.max(r[roll].abs()));
    // The platform against the host's own motion (shaping lag, the 10 ms
    // stamp lead and the controller's error together).
    let host_err = (settled
        .iter()
        .map(|r| (r[est_z] - host_pose(r[t] + 0.01)[2]).powi(2))
        .sum::<f64>()
        / settled.len().max(1) as f64)
        .sqrt()
        * 1e3;
    eprintln!(
        "afc-rig run --host: tracked {:.2} s ({t0:.2}..{t1:.2} s); leg error RMS {rms:.3} mm; heave against the host's motion RMS {host_err:.3} mm; reference z {zmin:.4}..{zmax:.4} m, |roll| <= {rmax:.4} rad; {} statuses; wall {:.1} s",
        t1 - t0,
        s.host.statuses.len(),
        s.wall_s
    );
    assert!(t1 - t0 > 4.0, "tracked only {:.2} s", t1 - t0);
    assert_tested_then_joined(&s);
    assert!(zmax > 1.195 && zmin < 1.145, "{zmin} {zmax}");
    assert!(rmax > 0.02 && rmax < 0.03, "{rmax}");
    assert!(rms < 3.0, "leg error RMS {rms} mm");
    assert!(host_err < 5.0, "heave against the host RMS {host_err} mm");
    // The host's park: parking rows after the tracking, then the end.
    let parking: Vec<&Vec<f64>> = log
        .rows
        .iter()
        .filter(|r| r[phase] == 3.0 && r[t] > t1)
        .collect();
    assert!(!parking.is_empty(), "no parking after the host's park");
    let park_s = parking.last().unwrap()[t] - parking[0][t];
    let end_z = log.rows.last().unwrap()[z];
    eprintln!(
        "afc-rig run --host: parked through the shaper in {park_s:.2} s, leg error RMS {:.3} mm while parking, reference at the end z {end_z:.4} m",
        leg_rms_mm(log, &parking)
    );
    assert!(
        (end_z - park_z_m()).abs() < 1e-3,
        "the park ended at z {end_z}"
    );
    // The host saw the phases the rig went through, and a clean end.
    let phases: Vec<Phase> = s.host.statuses.iter().map(|st| st.phase).collect();
    assert!(phases.contains(&Phase::Engaged) && phases.contains(&Phase::Parking));
    let last = s.host.statuses.last().unwrap();
    assert_eq!((last.phase, last.fault), (Phase::Idle, None));
    // Every setpoint accepted, but for engages in the arm input's first
    // debounce periods (the rig starts disarmed until the closed input has
    // agreed for gpio.arm_debounce_periods, 20 ms: two of the host's 100 Hz
    // datagrams on an idle machine; a loaded one delays the rig's first
    // periods, so up to 100 ms of the stream are allowed here, never more).
    assert_eq!(
        last.counters.accepted + last.counters.not_armed,
        last.last_accepted.unwrap() + 1
    );
    assert!(last.counters.not_armed <= 10, "{:?}", last.counters);
    assert_eq!(
        last.counters.malformed + last.counters.too_fast + last.counters.out_of_order,
        0
    );
}

#[test]
fn a_surge_cue_stream_pitches_the_rig_to_the_washouts_steady_tilt() {
    let s = session(Arm::Input { closed: true }, |a, arm, _| {
        host_with(a, 14.0, Then::Park, arm, surge_cue)
    });
    let stdout = String::from_utf8_lossy(&s.out.stdout);
    assert_eq!(s.out.status.code(), Some(0), "{stdout}\n{}", s.stderr);
    let last = s.host.statuses.last().unwrap();
    assert_eq!((last.phase, last.fault), (Phase::Idle, None));
    assert_eq!(
        last.counters.malformed + last.counters.out_of_workspace,
        0,
        "{:?}",
        last.counters
    );
    let washout = washout::WashoutParams::load(configs().join("washout.toml")).unwrap();
    let want = -(washout.translational[0].scale * SURGE_MPS2 / 9.80665).asin();
    let log = &s.log;
    let (phase, pitch, est) = (
        log.col("phase"),
        log.col("ref_pitch_rad"),
        log.col("est_pitch_rad"),
    );
    let track: Vec<&Vec<f64>> = log.rows.iter().filter(|r| r[phase] == 2.0).collect();
    let deepest = |c: usize| track.iter().fold(0.0_f64, |a, r| a.min(r[c]));
    let (reference, measured) = (deepest(pitch), deepest(est));
    // Back at rest before the park: level again.
    let end = track.last().unwrap();
    assert!(end[pitch].abs() < 2e-3, "pitch {} at the park", end[pitch]);
    eprintln!(
        "afc-rig run --host, cueing: surge {SURGE_MPS2} m/s^2; reference pitch {:.2} mrad, measured {:.2} mrad, the washout's steady tilt {:.2} mrad",
        reference * 1e3,
        measured * 1e3,
        want * 1e3
    );
    assert!((reference - want).abs() < 1e-3, "{reference} vs {want}");
    // The measured pitch: the controller's tracking plus the LVDTs' error on
    // the nominal calibration (up to 3 mm per leg: a few mrad of attitude).
    assert!((measured - want).abs() < 6e-3, "{measured} vs {want}");
}

#[test]
fn a_silent_host_is_lost_the_platform_stops_and_the_exit_code_is_a_faults() {
    let s = session(Arm::Flag, |a, arm, _| host(a, 9.0, Then::FallSilent, arm));
    let stdout = String::from_utf8_lossy(&s.out.stdout);
    assert_eq!(s.out.status.code(), Some(2), "{stdout}\n{}", s.stderr);
    assert!(stdout.contains("host lost"), "{stdout}");
    assert!(
        stdout.contains("ramp to park") && stdout.contains("park reached"),
        "{stdout}"
    );
    let log = &s.log;
    let (t, z) = (log.col("t_loop_s"), log.col("ref_z_m"));
    // The trip row's text says why.
    assert!(
        s.log_text.contains("host lost"),
        "the log does not say host lost"
    );
    let (watchdog_s, hold_s) = (s.config.session.watchdog_s, s.config.session.hold_s);
    // The hold: the reference stands still for session.hold_s, then ramps.
    let stop = ControlledStop::of(log, hold_s);
    let (first_stop, t_trip, held, spread) = (stop.first, stop.t_trip, &stop.held, stop.spread);
    let reaction = t_trip - s.host.last_setpoint_at_s;
    let end_z = log.rows.last().unwrap()[z];
    let ramped = log.rows[first_stop..]
        .iter()
        .find(|r| r[t] >= t_trip + hold_s + 1.0)
        .map_or(0.0, |r| (r[z] - held[0]).abs());
    eprintln!(
        "afc-rig run --host, silent host: last setpoint answered the status at {:.3} s, trip at {t_trip:.3} s: watchdog reaction {:.0} ms (watchdog {:.0} ms); hold spread {:.3} mm; reference at the end z {end_z:.4} m; wall {:.1} s",
        s.host.last_setpoint_at_s,
        reaction * 1e3,
        watchdog_s * 1e3,
        spread * 1e3,
        s.wall_s
    );
    assert!(
        (watchdog_s..watchdog_s + 0.1).contains(&reaction),
        "watchdog reaction {reaction} s"
    );
    stop.assert_held_still(hold_s);
    assert!(
        ramped > 5e-3,
        "1 s after the hold the ramp moved {ramped} m"
    );
    assert!(
        (end_z - park_z_m()).abs() < 1e-3,
        "the stop ended at z {end_z}"
    );
    let last = s.host.statuses.last().unwrap();
    assert_eq!(
        (last.phase, last.fault),
        (Phase::Faulted, Some(Fault::HostLost))
    );
    assert_held_then_parked(&s.host.statuses);
}

/// The host of a session on an open arm: engages once per status until the
/// controller's clock passes `until_s` (and sends one datagram from
/// 127.0.0.2, a stranger), then stops the rig as systemd does (`SIGTERM`)
/// and listens until its last status.
fn refused_host(rig: SocketAddr, until_s: f64, pid: u32) -> HostSide {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let stranger = UdpSocket::bind("127.0.0.2:0").expect("a second loopback address");
    let (id, t0_us) = start_session(&sock, rig);
    let mut side = HostSide::default();
    let (mut seq, mut stopped) = (0u32, false);
    let mut send = |host_us: u64| {
        let sp = Setpoint {
            session_id: id,
            sequence: seq,
            host_time_us: host_us,
            mode: Mode::Pose,
            command: HostCommand::Engage,
            values: host_pose(0.0),
        };
        seq += 1;
        let mut bytes = [0u8; codec::SETPOINT_LEN];
        codec::encode_setpoint(&sp, &key(), &mut bytes);
        sock.send_to(&bytes, rig).unwrap();
        if seq == 5 {
            stranger.send_to(&bytes, rig).unwrap();
        }
    };
    let mut retry_us = t0_us;
    send(retry_us);
    let mut buf = [0u8; 512];
    let quiet = Instant::now();
    while quiet.elapsed() < Duration::from_secs(30) {
        let Ok(n) = sock.recv(&mut buf) else {
            if side.statuses.is_empty() {
                retry_us += 1;
                send(retry_us);
            }
            continue;
        };
        let Ok(FromController::Status(st)) = codec::decode_from_controller(&buf[..n], &key())
        else {
            continue;
        };
        side.statuses.push(st);
        if st.phase == Phase::Faulted {
            break;
        }
        if past(&st, until_s) {
            if !stopped {
                nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(pid as i32),
                    nix::sys::signal::Signal::SIGTERM,
                )
                .unwrap();
                stopped = true;
            }
        } else {
            send(st.controller_time_us + (1e6 / HOST_RATE_HZ) as u64);
        }
    }
    side
}

#[test]
fn an_engage_without_the_arm_input_closed_is_refused_reported_and_nothing_moves() {
    let s = session(Arm::Input { closed: false }, |a, _, pid| {
        refused_host(a, 1.5, pid)
    });
    let stdout = String::from_utf8_lossy(&s.out.stdout);
    // The SIGTERM while waiting: an operator stop, before anything moved.
    assert_eq!(s.out.status.code(), Some(2), "{stdout}\n{}", s.stderr);
    assert!(
        stdout.contains("OPERATOR STOP") && stdout.contains("stop requested by the operator"),
        "{stdout}"
    );
    assert!(s.stderr.contains("rig.toml gpio.arm"), "{}", s.stderr);
    // Reported to the host: every status idle, not armed, the refusals counted.
    let st = &s.host.statuses;
    assert!(st.len() > 20, "{} statuses", st.len());
    assert!(st.iter().all(|x| !x.armed), "a status said armed");
    let before_stop: Vec<&Status> = st.iter().filter(|x| x.phase != Phase::Faulted).collect();
    assert!(before_stop.iter().all(|x| x.phase == Phase::Idle));
    let last = st.last().unwrap();
    assert_eq!(last.counters.accepted, 0, "{:?}", last.counters);
    // The host sent one engage at the start and one per status before
    // 1.5 s, then the SIGTERM: each counted by the last status, but for the
    // last one sent, which may still be in the socket when the loop polls
    // for the last time. (A loaded machine may send more idle statuses
    // between the SIGTERM and the stop, answered by no engage: counting
    // those, 148 engages against 149 statuses failed once.)
    let answered = st.iter().filter(|x| !past(x, 1.5)).count();
    assert!(
        last.counters.not_armed as usize >= answered,
        "{:?} after {} statuses answered ({} before the stop)",
        last.counters,
        answered,
        before_stop.len()
    );
    // The rig logged the stranger once, off the control step.
    assert!(
        s.stderr.contains("not a configured host") && s.stderr.contains("127.0.0.2"),
        "{}",
        s.stderr
    );
    assert_eq!(
        s.stderr.matches("not a configured host").count(),
        1,
        "{}",
        s.stderr
    );
    // Nothing moved: settling rows only, the reference never left the
    // measured pose's neighbourhood.
    let log = &s.log;
    let phase = log.col("phase");
    assert!(log.rows.iter().all(|r| r[phase] == 0.0 || r[phase] == 5.0));
    let z = log.col("est_z_m");
    let (lo, hi) = log
        .rows
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(r[z]), b.max(r[z])));
    eprintln!(
        "afc-rig run --host, arm open: {} statuses, {} engages refused (not armed), estimated heave {lo:.5}..{hi:.5} m; wall {:.1} s",
        st.len(),
        last.counters.not_armed,
        s.wall_s
    );
    assert!(hi - lo < 1e-3, "the platform moved {} m", hi - lo);
}

#[test]
fn opening_the_arm_input_while_tracking_is_an_operator_stop_hold_then_park() {
    let s = session(Arm::Input { closed: true }, |a, arm, _| {
        // (the approach from the plant's start to the park pose takes the
        // first 6 s)
        host(a, 7.5, Then::Disarm, arm)
    });
    let stdout = String::from_utf8_lossy(&s.out.stdout);
    assert_eq!(s.out.status.code(), Some(2), "{stdout}\n{}", s.stderr);
    assert!(
        stdout.contains("OPERATOR STOP")
            && stdout.contains("operator stop (local disarm)")
            && stdout.contains("park reached"),
        "{stdout}"
    );
    assert!(!stdout.contains("FAULT"), "{stdout}");
    assert!(s.log_text.contains("local disarm"), "the log's trip row");
    assert!(
        !s.stderr.contains("could not be read"),
        "the arm input failed a read: {}",
        s.stderr
    );
    let log = &s.log;
    let (phase, z) = (log.col("phase"), log.col("ref_z_m"));
    let tracked = log.rows.iter().filter(|r| r[phase] == 2.0).count();
    assert!(
        tracked > 1000,
        "tracked {tracked} periods before the disarm"
    );
    let hold_s = s.config.session.hold_s;
    let stop = ControlledStop::of(log, hold_s);
    let (t_trip, held, spread) = (stop.t_trip, &stop.held, stop.spread);
    let opened = s.host.disarmed_at_s.expect("the host never opened the arm");
    let reaction = t_trip - opened;
    let end_z = log.rows.last().unwrap()[z];
    eprintln!(
        "afc-rig run --host, arm opened after the status at {opened:.3} s: operator stop at {t_trip:.3} s ({:.0} ms, debounce rig.toml gpio.arm_debounce_periods); hold spread {:.3} mm over {} periods; reference at the end z {end_z:.4} m; wall {:.1} s",
        reaction * 1e3,
        spread * 1e3,
        held.len(),
        s.wall_s
    );
    // Not before the debounce (20 periods of 1 ms), and soon after.
    assert!(
        (0.02..0.5).contains(&reaction),
        "the stop came {reaction} s after the arm opened"
    );
    stop.assert_held_still(hold_s);
    assert!(
        (end_z - park_z_m()).abs() < 1e-3,
        "the stop ended at z {end_z}"
    );
    let last = s.host.statuses.last().unwrap();
    assert_eq!(
        (last.phase, last.fault, last.armed),
        (Phase::Faulted, Some(Fault::Disarmed), false)
    );
    assert_held_then_parked(&s.host.statuses);
}

/// A rig.toml with an arm input and `--arm`: refused before anything is
/// touched (exit 1), saying the input alone arms.
#[test]
fn arm_on_the_command_line_is_refused_when_rig_toml_wires_an_arm_input() {
    let dir = workdir();
    let cfg = host_configs(dir.path());
    let out = Command::new(BIN)
        .arg("run")
        .args(["--host", "127.0.0.1:0", "--arm"])
        .arg("--configs")
        .arg(&cfg)
        .arg("--rig")
        .arg(dir.path().join("rig.toml"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("--arm") && stderr.contains("gpio.arm") && !stderr.contains("listening"),
        "{stderr}"
    );
}

/// A host that starts a session and parks at once, never engaging: the
/// statuses it saw until the controller's last (idle) or 20 s of quiet.
fn parking_host(rig: SocketAddr) -> HostSide {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let (id, t0_us) = start_session(&sock, rig);
    let mut side = HostSide::default();
    let mut buf = [0u8; 512];
    let quiet = Instant::now();
    for seq in 0u32.. {
        let sp = Setpoint {
            session_id: id,
            sequence: seq,
            host_time_us: t0_us + u64::from(seq),
            mode: Mode::Pose,
            command: HostCommand::Park,
            values: host_pose(0.0),
        };
        let mut bytes = [0u8; codec::SETPOINT_LEN];
        codec::encode_setpoint(&sp, &key(), &mut bytes);
        // The rig ends at the park: a later send may be refused.
        let _ = sock.send_to(&bytes, rig);
        if let Ok(n) = sock.recv(&mut buf)
            && let Ok(FromController::Status(st)) = codec::decode_from_controller(&buf[..n], &key())
        {
            side.statuses.push(st);
            if st.phase == Phase::Idle || st.phase == Phase::Faulted {
                break;
            }
        }
        if quiet.elapsed() > Duration::from_secs(20) {
            break;
        }
    }
    side
}

#[test]
fn a_park_before_any_engage_ends_the_run_with_exit_0_and_its_counters() {
    let s = session(Arm::Flag, |a, _, _| parking_host(a));
    let stdout = String::from_utf8_lossy(&s.out.stdout);
    assert_eq!(s.out.status.code(), Some(0), "{stdout}\n{}", s.stderr);
    assert!(
        stdout.contains("completed") && stdout.contains("missed"),
        "{stdout}"
    );
    let last = s.host.statuses.last().expect("a status");
    assert_eq!((last.phase, last.fault), (Phase::Idle, None));
    assert!(last.counters.accepted >= 1, "{:?}", last.counters);
    // The link's counters, each by its name, at the end of the run.
    let line = stdout
        .lines()
        .find(|l| l.contains("host-link: datagrams accepted"))
        .unwrap_or_else(|| panic!("no counters line: {stdout}"));
    assert!(
        line.contains("bad_mac 0") && line.contains("stranger 0"),
        "{line}"
    );
    // Nothing moved: the valves never came on (settling rows only).
    let phase = s.log.col("phase");
    assert!(
        s.log
            .rows
            .iter()
            .all(|r| r[phase] == 0.0 || r[phase] == 5.0)
    );
    eprintln!(
        "afc-rig run --host, a park before any engage: {line}; wall {:.1} s",
        s.wall_s
    );
}

/// Flip the sign of leg `leg`'s LVDT gain in `dir`'s calibration (what the
/// loop believes; the tree's law is the plant's).
fn flip_lvdt_gain(dir: &Path, leg: usize) {
    let p = dir.join("calibration.toml");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let gain = t["lvdt"]["gain_m_per_v"].as_array_mut().unwrap();
    let g = gain[leg].as_float().unwrap();
    gain[leg] = toml::Value::Float(-g);
    std::fs::write(&p, toml::to_string(&t).unwrap()).unwrap();
}

/// Swap the `key` channels (`lvdt`, `valve`) of legs `a` and `b` in the
/// rig.toml the loop runs with (`dir/tree/rig.toml`; the served tree keeps
/// its wiring).
fn swap_channels(dir: &Path, key: &str, a: usize, b: usize) {
    let p = dir.join("tree/rig.toml");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let legs = t["legs"].as_array_mut().unwrap();
    let (x, y) = (legs[a][key].clone(), legs[b][key].clone());
    legs[a].as_table_mut().unwrap().insert(key.into(), y);
    legs[b].as_table_mut().unwrap().insert(key.into(), x);
    std::fs::write(&p, toml::to_string(&t).unwrap()).unwrap();
}

/// A host run on a wrong assumption, the plant at rest where the rest and
/// stroke checks let it through (`session_edited`'s `at_scenario`; a flipped
/// law elsewhere is refused before the enable): the host engages, and the
/// polarity test at that first engage (before any host motion) stops the run saying
/// `expect`, with under 2 mm of true motion in the served trace, the enable
/// off at the end, exit 2, and the host told (last status faulted).
fn assert_host_run_stopped_by_the_polarity_test(edit: impl FnOnce(&Path), expect: &str) {
    let (s, truth) = session_edited(Arm::Flag, true, &[], edit, |a, arm, _| {
        host(a, 6.0, Then::Park, arm)
    });
    let stdout = String::from_utf8_lossy(&s.out.stdout);
    assert_eq!(s.out.status.code(), Some(2), "{stdout}\n{}", s.stderr);
    assert!(stdout.contains("polarity test"), "{stdout}");
    assert!(stdout.contains(expect), "{stdout}");
    assert!(truth.ever_live(), "the valves were never enabled");
    let moved = truth.max_travel_m();
    eprintln!(
        "afc-rig run --host, {expect}: stopped by the polarity test, true motion {:.2} mm",
        moved * 1e3
    );
    assert!(moved < 2e-3, "true motion {moved} m");
    let last_row = truth.rows.last().unwrap();
    assert_eq!(truth.get(last_row, "enabled"), 0.0, "enable on at the end");
    // Nothing was tracked: the log has no scenario row.
    let phase = s.log.col("phase");
    assert!(!s.log.rows.iter().any(|r| r[phase] == 2.0));
    let last = s.host.statuses.last().unwrap();
    assert_eq!(last.phase, Phase::Faulted, "{last:?}");
}

#[test]
fn a_sign_flipped_lvdt_gain_stops_a_host_run_at_its_first_engage() {
    assert_host_run_stopped_by_the_polarity_test(|d| flip_lvdt_gain(d, 1), "leg 2 moved -");
}

#[test]
fn swapped_lvdt_channels_stop_a_host_run_at_its_first_engage() {
    assert_host_run_stopped_by_the_polarity_test(
        |d| swap_channels(d, "lvdt", 0, 1),
        "legs 1 and 2 swapped",
    );
}

#[test]
fn swapped_valve_channels_stop_a_host_run_at_its_first_engage() {
    assert_host_run_stopped_by_the_polarity_test(
        |d| swap_channels(d, "valve", 0, 1),
        "legs 1 and 2 swapped",
    );
}

/// A run's controlled stop in its log: its first row, the time of the trip,
/// and the reference's z over the hold that begins it (and how far it
/// strayed from its first value), m.
struct ControlledStop {
    first: usize,
    t_trip: f64,
    held: Vec<f64>,
    spread: f64,
}

impl ControlledStop {
    /// The first controlled stop in `log`, its hold `hold_s` long.
    fn of(log: &Log, hold_s: f64) -> ControlledStop {
        let (t, phase, z) = (log.col("t_loop_s"), log.col("phase"), log.col("ref_z_m"));
        let first = log
            .rows
            .iter()
            .position(|r| r[phase] == 4.0)
            .expect("no controlled stop in the log");
        let t_trip = log.rows[first][t];
        let held: Vec<f64> = log.rows[first..]
            .iter()
            .take_while(|r| r[t] < t_trip + hold_s - 0.05)
            .map(|r| r[z])
            .collect();
        let spread = held.iter().fold(0.0_f64, |a, v| a.max((v - held[0]).abs()));
        ControlledStop {
            first,
            t_trip,
            held,
            spread,
        }
    }

    /// The reference stood still for the hold, `hold_s` of the rig's 1 ms
    /// periods.
    fn assert_held_still(&self, hold_s: f64) {
        assert!(
            self.held.len() as f64 > (hold_s - 0.1) * 1e3 && self.spread < 1e-9,
            "{} {}",
            self.held.len(),
            self.spread
        );
    }
}

/// An LVDT channel that answers garbage while a host tracks (served as
/// `nan`; the backend's read fails there, so the later channels of the
/// period are not read): the loop holds at once, the plant's outputs are
/// safe, and the host is told. Its last status decodes (a non-finite leg
/// length would not): faulted, with the estimate's pose and legs, those of
/// the last good reading.
#[test]
fn a_failed_lvdt_read_while_a_host_tracks_stops_the_rig_and_the_host_is_told() {
    const AT_S: f64 = 6.0;
    let inject = format!("lvdt-nan:3@{AT_S}");
    let (s, truth) = session_edited(
        Arm::Flag,
        false,
        &[inject.as_str()],
        |_| {},
        |a, arm, _| host(a, 12.0, Then::Park, arm),
    );
    let stdout = String::from_utf8_lossy(&s.out.stdout);
    assert_eq!(s.out.status.code(), Some(2), "{stdout}\n{}", s.stderr);
    assert!(stdout.contains("LVDT channel of leg 3"), "{stdout}");
    assert!(stdout.contains("valves nulled at once"), "{stdout}");
    let engaged = s
        .host
        .statuses
        .iter()
        .filter(|st| st.phase == Phase::Engaged);
    assert!(engaged.count() > 10, "the host never tracked");
    let last = s.host.statuses.last().unwrap();
    assert_eq!(
        (last.phase, last.fault),
        (Phase::Faulted, Some(Fault::Controller))
    );
    assert!(
        past(last, AT_S - 1.0),
        "the last status came before the fault: {last:?}"
    );
    // The estimate's: near the platform's true legs at the end, finite.
    let true_legs = truth.legs(truth.rows.last().unwrap());
    for (leg, (got, at)) in last.legs_m.iter().zip(true_legs).enumerate() {
        assert!(
            (got - at).abs() < 5e-3,
            "leg {}: status {got} m, truth {at} m",
            leg + 1
        );
    }
    truth.assert_disabled_at_end();
}
