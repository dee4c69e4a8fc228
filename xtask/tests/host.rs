//! Loopback tests of `cargo xtask sim --host` (the controller's side of
//! docs/host-protocol.md on the simulated platform, through the rig's
//! supervised runner: settling, the polarity test at the first engage, the
//! join onto the host's motion, `configs/rig.toml` `[supervisor]`) with a host thread
//! starting a session and streaming real-time authenticated setpoints over
//! UDP, as a user's host would:
//!
//! - a 100 Hz heave sine tracks as well as the same sine as a built-in
//!   scenario shaped the same way (`--shape`); both figures printed;
//! - with every 10th datagram lost, reordered pairs, duplicates, corrupted
//!   bytes, datagrams sealed with another key, replays of old ones, and the
//!   genuine stream copied from a second loopback address (127.0.0.2), the
//!   platform still tracks, the status counters say exactly what was
//!   dropped, and the stranger is logged once;
//! - without `--arm` the host's engage is refused and the status says so;
//! - a gap longer than the watchdog ends in the latched "host lost" fault, a
//!   controlled stop at the park pose, and exit code 2;
//! - a supervisor limit lowered in a copied rig.toml (the legs' lower end
//!   stop) trips the streamed sine with the rig's fault text: exit 2, the
//!   plant's valve enable off and its valve commands null;
//! - the Python example host (standard library only) drives a session to its
//!   park, when python3 is installed;
//! - in the cueing mode (setpoint mode 2), a held surge specific force
//!   becomes the washout's steady pitch tilt `-asin(scale f_x / g)` on the
//!   simulated platform's truth (then a resting cue, then the park).
//!
//! - a flood at line rate (30,000 datagrams/s from 127.0.0.2 and 30,000/s
//!   with bad tags from the host's own address and port) during a 100 Hz
//!   sine, at the 10 ms and the 1 ms period: no host lost, at least 95 % of
//!   the genuine setpoints accepted, the simulation's periods kept;
//! - a park before any engage ends the session: exit 0;
//! - a start replayed after twenty newer starts (idle) and again mid-motion,
//!   a start dated 10 s back and one authentic setpoint dated 5 s ahead
//!   mid-motion: none replaces the session or stops the platform.
//!
//! Each session runs in real time (about 5 s of wall time, sleeping).

mod common;

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use host_link::codec::{self, Command as HostCommand, FromController, Key, Mode, Start};
use host_link::{Fault, Phase, Status};

#[path = "../../crates/host-link/tests/common/seal.rs"]
mod seal;
use seal::seal;

const XTASK: &str = env!("CARGO_BIN_EXE_xtask");
const PARK_Z: f64 = 0.95; // configs/rig.toml [supervisor] park_position_m
const RATE_HZ: f64 = 100.0;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

const KEY: [u8; codec::KEY_LEN] = [0x3c; codec::KEY_LEN];

fn key() -> Key {
    Key::new(&KEY)
}

/// The key file in `dir` (mode 600, as the loader demands).
fn key_file(dir: &Path) -> PathBuf {
    let p = dir.join("host.key");
    std::fs::write(&p, KEY).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
    p
}

/// A running sim: the child, its address, its stderr lines.
struct Sim {
    child: Child,
    addr: SocketAddr,
    log: Arc<Mutex<Vec<String>>>,
}

/// The sim listening on an ephemeral loopback port with the tests' key,
/// armed unless `arm` is false, writing to `out`.
fn spawn_sim(out: &Path, arm: bool) -> Sim {
    spawn_sim_with(out, arm, &[])
}

/// [`spawn_sim`] with more arguments (`--period`).
fn spawn_sim_with(out: &Path, arm: bool, extra: &[&str]) -> Sim {
    spawn_sim_on(&configs(), out, arm, extra)
}

/// [`spawn_sim_with`] on the config directory `configs`.
fn spawn_sim_on(configs: &Path, out: &Path, arm: bool, extra: &[&str]) -> Sim {
    std::fs::create_dir_all(out).unwrap();
    let mut cmd = Command::new(XTASK);
    cmd.args([
        "sim",
        "--host",
        "127.0.0.1:0",
        "--no-plots",
        "--controller",
        "afc",
    ])
    .arg("--configs")
    .arg(configs)
    .arg("--key")
    .arg(key_file(out))
    .arg("--out")
    .arg(out)
    .args(["--duration", "60"])
    .args(extra);
    if arm {
        cmd.arg("--arm");
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let mut lines = BufReader::new(stderr).lines();
    // The start-up lines (the arm, the key) are kept with the rest.
    let mut before = Vec::new();
    let addr = loop {
        let line = lines.next().expect("sim exited before listening").unwrap();
        // `afc-rig: host-link: listening on ADDR` (the rig's runner says it).
        if let Some((_, a)) = line.split_once("host-link: listening on ") {
            break a.trim().parse().unwrap();
        }
        before.push(line);
    };
    // Keep draining stderr so the child never blocks on it.
    let log = Arc::new(Mutex::new(before));
    let keep = log.clone();
    std::thread::spawn(move || {
        for l in lines {
            let l = l.unwrap_or_default();
            eprintln!("sim: {l}");
            keep.lock().unwrap().push(l);
        }
    });
    Sim { child, addr, log }
}

/// Reads every datagram waiting on `sock`; the last status among them, if
/// any, into `last`.
fn drain_statuses(sock: &UdpSocket, last: &mut Option<Status>) {
    let mut rx = [0u8; 512];
    while let Ok(n) = sock.recv(&mut rx) {
        *last = status_of(&rx[..n]).or(*last);
    }
}

/// A non-blocking UDP socket bound to a free port of `ip`.
fn nonblocking_socket(ip: &str) -> UdpSocket {
    let sock = UdpSocket::bind((ip, 0)).unwrap();
    sock.set_nonblocking(true).unwrap();
    sock
}

/// Start a session with the sim (a new nonce per try): its id.
fn start_session(sock: &UdpSocket, to: SocketAddr) -> u64 {
    for nonce in 1..=50u64 {
        sock.send_to(&start_datagram(nonce, 0), to).unwrap();
        if let Some(id) = ack_of(sock, nonce) {
            return id;
        }
    }
    panic!("no session ack");
}

/// A session start with `nonce` dated `host_time_us`, sealed with the key.
fn start_datagram(nonce: u64, host_time_us: u64) -> [u8; codec::START_LEN] {
    let mut b = [0u8; codec::START_LEN];
    let st = Start {
        host_nonce: nonce,
        host_time_us,
    };
    codec::encode_start(&st, &key(), &mut b);
    b
}

/// The session id of the ack of the start with `nonce`, if one reaches
/// `sock` within 100 ms.
fn ack_of(sock: &UdpSocket, nonce: u64) -> Option<u64> {
    let mut rx = [0u8; 512];
    let until = Instant::now() + Duration::from_millis(100);
    while Instant::now() < until {
        if let Ok(n) = sock.recv(&mut rx)
            && let Ok(FromController::Ack(a)) = codec::decode_from_controller(&rx[..n], &key())
            && a.host_nonce == nonce
        {
            return Some(a.session_id);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    None
}

fn status_of(bytes: &[u8]) -> Option<Status> {
    match codec::decode_from_controller(bytes, &key()) {
        Ok(FromController::Status(s)) => Some(s),
        _ => None,
    }
}

fn sine_z(t: f64) -> f64 {
    PARK_Z + 0.05 * (std::f64::consts::TAU * 0.5 * t).sin()
}

fn encode(id: u64, seq: u32, t: f64, command: HostCommand, z: f64) -> [u8; codec::SETPOINT_LEN] {
    encode_with(&key(), id, seq, t, command, z)
}

fn encode_with(
    key: &Key,
    id: u64,
    seq: u32,
    t: f64,
    command: HostCommand,
    z: f64,
) -> [u8; codec::SETPOINT_LEN] {
    let values = [0.0, 0.0, z, 0.0, 0.0, 0.0];
    seal(id, key, seq, t, command, Mode::Pose, values)
}

/// The host: starts a session, then `plan(id, k)` gives the datagrams to
/// send in slot k (0..slots) of the sine (each with the socket to send from:
/// the host's, or 1 for the stranger's on 127.0.0.2); then it parks (unless
/// `park` is false: it falls silent) and listens until the controller
/// reports idle or faulted. The last status.
fn host(
    to: SocketAddr,
    slots: u32,
    park: bool,
    plan: impl Fn(u64, u32) -> Vec<(usize, Vec<u8>)>,
) -> Status {
    let sock = nonblocking_socket("127.0.0.1");
    let stranger = nonblocking_socket("127.0.0.2");
    let id = start_session(&sock, to);
    let start = Instant::now();
    let dt = 1.0 / RATE_HZ;
    let mut last: Option<Status> = None;
    let mut rx = [0u8; 512];
    for k in 0.. {
        let t = f64::from(k) * dt;
        if k < slots {
            for (from, d) in plan(id, k) {
                [&sock, &stranger][from].send_to(&d, to).unwrap();
            }
        } else if park {
            sock.send_to(&encode(id, k, t, HostCommand::Park, PARK_Z), to)
                .unwrap();
        }
        drain_statuses(&sock, &mut last);
        assert!(stranger.recv(&mut rx).is_err(), "status reached 127.0.0.2");
        if let Some(s) = session_end(last, k, slots, start, dt) {
            return s;
        }
    }
    unreachable!()
}

/// The last status once it reports the session's end (idle or faulted after
/// the plan's `slots`); else fails once the end is 20 s late, or sleeps until
/// period `k + 1` of `dt` from `start`.
fn session_end(
    last: Option<Status>,
    k: u32,
    slots: u32,
    start: Instant,
    dt: f64,
) -> Option<Status> {
    if let Some(s) = last.filter(|s| k > slots && matches!(s.phase, Phase::Idle | Phase::Faulted)) {
        return Some(s);
    }
    let t = f64::from(k) * dt;
    assert!(
        t < f64::from(slots) * dt + 20.0,
        "no end of session: {last:?}"
    );
    sleep_until(start, t + dt);
    None
}

/// Sleeps until `t_s` after `start` (at once if that has passed).
fn sleep_until(start: Instant, t_s: f64) {
    let due = start + Duration::from_secs_f64(t_s);
    if let Some(w) = due.checked_duration_since(Instant::now()) {
        std::thread::sleep(w);
    }
}

/// Leg error RMS (true minus desired, mm) over the rows where the reference
/// is off the park pose, from a run's timeseries.csv.
fn moving_leg_rms_mm(csv: &Path) -> f64 {
    let (_, rows) = run_log::read_csv::<run_log::Truth>(csv).unwrap();
    let moving = |r: &run_log::Record<run_log::Truth>| (r.reference[2] - PARK_Z).abs() > 1e-5;
    let first = rows.iter().position(moving).unwrap();
    let last = rows.iter().rposition(moving).unwrap();
    let (mut sq, mut n) = (0.0, 0);
    for r in &rows[first..=last] {
        for (t, d) in r.ext.leg_length_m.iter().zip(&r.leg_ref_m) {
            sq += ((t - d) * 1e3).powi(2);
            n += 1;
        }
    }
    (sq / n as f64).sqrt()
}

fn finish(mut child: Child) -> i32 {
    child.wait().unwrap().code().unwrap_or(-1)
}

fn clean_sine(id: u64, k: u32) -> Vec<(usize, Vec<u8>)> {
    vec![(0, sine(id, k).to_vec())]
}

fn sine(id: u64, k: u32) -> [u8; codec::SETPOINT_LEN] {
    let t = f64::from(k) / RATE_HZ;
    encode(id, k, t, HostCommand::Engage, sine_z(t))
}

/// The same sine as a built-in scenario, shaped (`--shape`): its leg error RMS.
fn builtin_sine_rms_mm(dir: &Path) -> f64 {
    let scenario = dir.join("host-sine.toml");
    std::fs::write(
        &scenario,
        format!(
            "name = \"host-sine\"\nperiod_s = 0.01\nduration_s = 4.0\n[reference]\nkind = \"sines\"\n\
             centre_position_m = [0.0, 0.0, {PARK_Z}]\ncentre_attitude_deg = [0.0, 0.0, 0.0]\n\
             amplitude_position_m = [0.0, 0.0, 0.05]\namplitude_attitude_deg = [0.0, 0.0, 0.0]\n\
             frequency_hz = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]\nphase_deg = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n"
        ),
    )
    .unwrap();
    let out = dir.join("builtin");
    let st = Command::new(XTASK)
        .args([
            "sim",
            "--shape",
            "--no-plots",
            "--controller",
            "afc",
            "--scenario",
        ])
        .arg(&scenario)
        .arg("--configs")
        .arg(configs())
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    moving_leg_rms_mm(&out.join("host-sine/afc/timeseries.csv"))
}

#[test]
fn a_streamed_sine_tracks_like_the_built_in_one_even_through_a_bad_link() {
    let dir = tempfile::tempdir().unwrap();
    let builtin = builtin_sine_rms_mm(dir.path());

    let sim = spawn_sim(&dir.path().join("clean"), true);
    let last = host(sim.addr, 400, true, clean_sine);
    assert_eq!(finish(sim.child), 0);
    assert_eq!((last.phase, last.fault), (Phase::Idle, None));
    assert_eq!(last.counters.dropped(), 0);
    let clean = moving_leg_rms_mm(&dir.path().join("clean/host/afc/timeseries.csv"));

    // Every 10th lost; slot 3 of each ten sent twice; slots 6 and 7 swapped;
    // every 20th (slot 8) with a corrupted byte; slot 4 also sealed with
    // another key (+0.1 m); slot 5 preceded by a replay of slot 1; every
    // slot also from 127.0.0.2 (+0.1 m, the right key).
    let other = Key::new(&[0x3d; codec::KEY_LEN]);
    let bad_link = |id: u64, k: u32| -> Vec<(usize, Vec<u8>)> {
        let d = |k: u32| sine(id, k).to_vec();
        let t = f64::from(k) / RATE_HZ;
        let up = encode(id, k, t, HostCommand::Engage, sine_z(t) + 0.1).to_vec();
        let mut v = vec![(1, up)];
        match k % 10 {
            0 => {}
            3 => v.extend([(0, d(k)), (0, d(k))]),
            4 => {
                let forged = encode_with(&other, id, k, t, HostCommand::Engage, sine_z(t) + 0.1);
                v.extend([(0, forged.to_vec()), (0, d(k))]);
            }
            5 => v.extend([(0, d(k - 4)), (0, d(k))]),
            6 => v.push((0, d(k + 1))),
            7 => v.push((0, d(k - 1))),
            8 if k % 20 == 8 => {
                let mut c = d(k);
                c[40] ^= 0x04;
                v.push((0, c));
            }
            _ => v.push((0, d(k))),
        }
        v
    };
    let sim = spawn_sim(&dir.path().join("bad"), true);
    let last = host(sim.addr, 400, true, bad_link);
    assert_eq!(finish(sim.child), 0);
    let c = last.counters;
    assert_eq!(
        (
            c.duplicate,
            c.out_of_order,
            c.bad_mac,
            c.malformed,
            c.wrong_version,
            c.stranger
        ),
        (40, 80, 60, 0, 0, 400),
        "{c:?}"
    );
    assert_eq!(
        (c.out_of_workspace, c.too_fast, c.stale, c.bad_session),
        (0, 0, 0, 0)
    );
    // 400 slots: 40 lost, 40 late (out of order), 20 corrupted; plus the parks.
    assert!(c.accepted >= 300, "{c:?}");
    let log = sim.log.lock().unwrap();
    let told: Vec<_> = log.iter().filter(|l| l.contains("127.0.0.2")).collect();
    assert_eq!(told.len(), 1, "the stranger logged once: {told:?}");
    let bad = moving_leg_rms_mm(&dir.path().join("bad/host/afc/timeseries.csv"));
    eprintln!(
        "leg error RMS (mm) over the sine: built-in shaped {builtin:.3}, streamed {clean:.3}, streamed through the bad link {bad:.3}"
    );
    assert!(
        clean < 1.5 * builtin + 0.2,
        "streamed {clean} vs built-in {builtin}"
    );
    assert!(
        bad < 1.5 * builtin + 0.2,
        "bad link {bad} vs built-in {builtin}"
    );
}

#[test]
fn a_gap_longer_than_the_watchdog_latches_host_lost_and_parks_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let sim = spawn_sim(dir.path(), true);
    // 3.5 s of sine (ending 5 cm below the park pose; the runner follows
    // from about 2.3 s, after settling and the polarity test), then silence.
    let last = host(sim.addr, 350, false, clean_sine);
    assert_eq!(finish(sim.child), 2, "the exit code of a fault");
    assert_eq!(
        (last.phase, last.fault),
        (Phase::Faulted, Some(Fault::HostLost))
    );
    assert!(
        (last.pose[2] - PARK_Z).abs() < 3e-3,
        "parked at z = {}",
        last.pose[2]
    );
    let summary = std::fs::read_to_string(dir.path().join("host/afc/summary.json")).unwrap();
    assert!(summary.contains("host lost"), "{summary}");
    // The platform truly left the park pose before the stop brought it back
    // (and truly ended there).
    let (_, rows) =
        run_log::read_csv::<run_log::Truth>(&dir.path().join("host/afc/timeseries.csv")).unwrap();
    let lowest = rows
        .iter()
        .map(|r| r.ext.pose[2])
        .fold(f64::INFINITY, f64::min);
    let end = rows.last().unwrap().ext.pose[2];
    eprintln!("host lost: lowest true z {lowest:.4} m, at the end {end:.4} m");
    assert!(lowest < PARK_Z - 0.01, "lowest z {lowest}");
    assert!((end - PARK_Z).abs() < 5e-3, "true z at the end {end}");
}

/// A copy of the shipped config directory in `dir` with `rig.toml`'s
/// `from` replaced by `to`.
fn configs_with_rig(dir: &Path, from: &str, to: &str) -> PathBuf {
    configs_with(dir, "rig.toml", from, to)
}

/// A copy of the shipped config directory in `dir` with `from` replaced by
/// `to` in its file `file`.
fn configs_with(dir: &Path, file: &str, from: &str, to: &str) -> PathBuf {
    let out = dir.join("configs");
    common::copy_dir(&configs(), &out);
    let path = out.join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{file} has no `{from}`");
    std::fs::write(&path, text.replace(from, to)).unwrap();
    out
}

/// The supervisor of `configs/rig.toml` is in the simulated host path: with
/// the legs' lower end stop (`supervisor.leg_length_range_m`) raised to
/// 1.045 m, 2 mm below the shortest leg the host's sine asks for (1.0427 m
/// at z = 0.90 m; 1.0861 m at the park pose), the runner trips with the
/// rig's fault text as the legs enter the soft end-stop zone, and the run
/// ends in the fault: exit 2, the plant's valve enable off and its valve
/// commands null, and no leg truly shorter than the end stop. The same
/// stream with the shipped rig.toml tracks and parks (the first test).
#[test]
fn a_supervisor_limit_lowered_in_rig_toml_trips_the_simulated_host_run() {
    let dir = tempfile::tempdir().unwrap();
    let configs = configs_with_rig(
        dir.path(),
        "leg_length_range_m = [1.00, 1.60]",
        "leg_length_range_m = [1.045, 1.60]",
    );
    let out = dir.path().join("out");
    let sim = spawn_sim_on(&configs, &out, true, &[]);
    let last = host(sim.addr, 400, true, clean_sine);
    assert_eq!(finish(sim.child), 2, "the exit code of a fault");
    assert_eq!(
        (last.phase, last.fault),
        (Phase::Faulted, Some(Fault::Controller))
    );
    let log = sim.log.lock().unwrap();
    let ended = log
        .iter()
        .find(|l| l.starts_with("host session ended in a fault: "))
        .unwrap_or_else(|| panic!("no fault line: {log:?}"));
    assert!(
        ended.contains("FAULT at period") && ended.contains("in the soft end-stop zone"),
        "{ended}"
    );
    let end = log
        .iter()
        .find(|l| l.contains("plant at the end: "))
        .unwrap_or_else(|| panic!("no end-of-session line: {log:?}"));
    assert!(
        end.contains("valve enable off, valve commands at most 0.000 V"),
        "{end}"
    );
    let summary = std::fs::read_to_string(out.join("host/afc/summary.json")).unwrap();
    assert!(summary.contains("soft end-stop zone"), "{summary}");
    // The plant's truth: the legs went down towards the zone, and none
    // reached the raised end stop.
    let (_, rows) =
        run_log::read_csv::<run_log::Truth>(&out.join("host/afc/timeseries.csv")).unwrap();
    let shortest = rows
        .iter()
        .flat_map(|r| r.ext.leg_length_m)
        .fold(f64::INFINITY, f64::min);
    eprintln!("shortest true leg {shortest:.4} m (end stop 1.045 m, soft zone from 1.055 m)");
    assert!(shortest < 1.07 && shortest > 1.045, "{shortest}");
}

/// A cue setpoint (mode 2): the vehicle's surge specific force `fx` at 1 g.
fn surge_cue(id: u64, seq: u32, t: f64, fx: f64) -> [u8; codec::SETPOINT_LEN] {
    let values = [fx, 0.0, 9.80665, 0.0, 0.0, 0.0];
    seal(id, &key(), seq, t, HostCommand::Engage, Mode::Cues, values)
}

#[test]
fn a_streamed_surge_cue_tilts_the_platform_to_the_washouts_steady_pitch() {
    let dir = tempfile::tempdir().unwrap();
    let fx = 2.0;
    // The controller's model as the rig runs it (no deliberate error): with
    // the simulation's 20 % the AFC rings at about 13 Hz during the join
    // (up to 2 mm RMS at the 10 ms period), and two LVDT samples either side
    // of a peak can be equal, which the stuck detector (rig.toml
    // `[supervisor]`) takes for a stuck sensor in some runs.
    // The controller with a gain margin: the paper's AFC has 0.5 dB (`cargo
    // xtask tune margin`: it rings at 1.059 times its gain, 14.5 Hz), and at
    // the shipped plant step its join rings past leg 1's 10 mm following
    // error limit (10.27 mm at 3.9 s); with `K_D / 4` (7 dB,
    // configs/smooth/controller.toml) the run gives the same pitch at 1e-3 s
    // and 2e-4 s (docs/plant.md, "Closed-loop figures and the plant step").
    let smooth = configs().join("smooth/controller.toml");
    let smooth = smooth.to_str().unwrap();
    let sim = spawn_sim_on(
        &configs(),
        dir.path(),
        true,
        &["--model-error", "0", "--controller-config", smooth],
    );
    // 13 s of cue: the runner joins the host's motion from the park pose at
    // `supervisor.park_speed_m_per_s` (about 7.6 s onto this tilt and surge,
    // after 1.6 s of settling and the polarity test). Then 5 s of the resting
    // cue, which levels the platform, and the park (docs/host-protocol.md,
    // "Park from rest, not from a tilt": a park from the tilt trips the
    // following error).
    let last = host(sim.addr, 1800, true, |id, k| {
        let t = f64::from(k) / RATE_HZ;
        let f = if k < 1300 { fx } else { 0.0 };
        vec![(0, surge_cue(id, k, t, f).to_vec())]
    });
    assert_eq!(finish(sim.child), 0);
    assert_eq!((last.phase, last.fault), (Phase::Idle, None));
    assert_eq!(last.counters.dropped(), 0, "{:?}", last.counters);
    let washout = washout::WashoutParams::load(configs().join("washout.toml")).unwrap();
    let tilt = washout.tilt.unwrap();
    let want = -(washout.translational[0].scale * fx / 9.80665).asin();
    let (_, rows) =
        run_log::read_csv::<run_log::Truth>(&dir.path().join("host/afc/timeseries.csv")).unwrap();
    let pitch: Vec<f64> = rows.iter().map(|r| r.ext.pose[4]).collect();
    let deepest = pitch.iter().copied().fold(0.0, f64::min);
    eprintln!(
        "surge cue {fx} m/s^2: platform pitch {:.2} mrad, washout's steady tilt {:.2} mrad",
        deepest * 1e3,
        want * 1e3
    );
    assert!(
        (deepest - want).abs() < 3e-3,
        "pitch {deepest} vs {want} rad"
    );
    // Reached as a tilt, at about the rate limit (the shaped reference's
    // rate, through the controller): the true pitch takes at least the time
    // the rate limit allows.
    let first = pitch.iter().position(|p| p.abs() > 1e-3).unwrap();
    let reached = pitch.iter().position(|p| *p < 0.95 * want).unwrap();
    let took_s = (rows[reached].t_s - rows[first].t_s).max(0.0);
    assert!(
        took_s >= 0.9 * (0.95 * want.abs() - 1e-3) / tilt.rate_limit_rad_s,
        "tilted in {took_s} s"
    );
}

#[test]
fn the_python_example_host_drives_a_session_to_its_park() {
    let Ok(v) = Command::new("python3").arg("--version").output() else {
        eprintln!("python3 not installed: the Python example host is not tested here");
        return;
    };
    assert!(v.status.success());
    let example =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../crates/host-link/examples/host.py");
    // A heave sine in pose mode, then a surge cue in the cueing mode.
    for (name, motion) in [
        ("pose", ["--centre-z", "1.0"]),
        ("cues", ["--cue-surge", "2"]),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let sim = spawn_sim(dir.path(), true);
        let out = Command::new("python3")
            .arg(&example)
            .arg(sim.addr.to_string())
            .arg("--key")
            .arg(dir.path().join("host.key"))
            .args(["--seconds", "2"])
            .args(motion)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{name}: {stdout} {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("parked"), "{name}: {stdout}");
        assert!(
            stdout.contains("'accepted': ") && stdout.contains("'malformed': 0, 'bad_mac': 0"),
            "{name}: {stdout}"
        );
        assert_eq!(finish(sim.child), 0, "{name}");
    }
}

#[test]
fn without_the_local_arm_the_hosts_engage_is_refused_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let mut sim = spawn_sim(dir.path(), false);
    let sock = nonblocking_socket("127.0.0.1");
    let id = start_session(&sock, sim.addr);
    let mut last: Option<Status> = None;
    let start = Instant::now();
    for k in 0..50u32 {
        sock.send_to(&sine(id, k), sim.addr).unwrap();
        drain_statuses(&sock, &mut last);
        sleep_until(start, f64::from(k + 1) / RATE_HZ);
    }
    std::thread::sleep(Duration::from_millis(50));
    drain_statuses(&sock, &mut last);
    // This test's own child: stopped by its handle.
    sim.child.kill().unwrap();
    sim.child.wait().unwrap();
    let last = last.expect("no status");
    assert_eq!(
        (last.phase, last.fault, last.armed),
        (Phase::Idle, None, false)
    );
    assert_eq!(last.session_id, id);
    assert!(last.counters.not_armed >= 40, "{:?}", last.counters);
    assert_eq!((last.counters.accepted, last.counters.stale), (0, 0));
    let log = sim.log.lock().unwrap();
    assert!(log.iter().any(|l| l.contains("NOT armed")), "{log:?}");
}

/// Send `datagram` from `sock` to `to` at `rate_hz` (in bursts each
/// millisecond) until `stop`: the count sent and the seconds it took.
fn flood(
    sock: UdpSocket,
    to: SocketAddr,
    datagram: Vec<u8>,
    rate_hz: f64,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<(u64, f64)> {
    std::thread::spawn(move || {
        let start = Instant::now();
        let mut sent = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let due = (start.elapsed().as_secs_f64() * rate_hz) as u64;
            while sent < due {
                // A full queue (ENOBUFS/EAGAIN) is a datagram not sent.
                if sock.send_to(&datagram, to).is_ok() {
                    sent += 1;
                } else {
                    break;
                }
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        (sent, start.elapsed().as_secs_f64())
    })
}

/// What the end-of-session line on the sim's standard error says: periods
/// missed, and the worst lateness, ms.
fn missed_periods(log: &[String]) -> (u64, f64) {
    let line = log
        .iter()
        .find(|l| l.contains("periods missed"))
        .unwrap_or_else(|| panic!("no end-of-session line: {log:?}"));
    let before = line.split(" periods missed").next().unwrap();
    let missed = before.rsplit(' ').next().unwrap().parse().unwrap();
    let worst = line.split("(worst ").nth(1).unwrap();
    (missed, worst.split(' ').next().unwrap().parse().unwrap())
}

/// A 100 Hz sine of `slots` setpoints with two floods running from slot 50
/// for `flood_s`: strangers from 127.0.0.2 and setpoints of the session
/// sealed with another key from the host's own socket, each at
/// `rate_hz`. The last status, the floods' (sent, seconds), the parks sent.
fn flooded_host(
    to: SocketAddr,
    slots: u32,
    flood_s: f64,
    rate_hz: f64,
) -> (Status, [(u64, f64); 2], u32) {
    let sock = nonblocking_socket("127.0.0.1");
    let id = start_session(&sock, to);
    let other = Key::new(&[0x3d; codec::KEY_LEN]);
    let forged = encode_with(&other, id, 7, 0.07, HostCommand::Engage, PARK_Z + 0.1).to_vec();
    let stranger = UdpSocket::bind("127.0.0.2:0").unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let mut floods = Vec::new();
    let start = Instant::now();
    let dt = 1.0 / RATE_HZ;
    let mut last: Option<Status> = None;
    for k in 0.. {
        let t = f64::from(k) * dt;
        if k == 50 {
            floods.push(flood(
                stranger.try_clone().unwrap(),
                to,
                forged.clone(),
                rate_hz,
                stop.clone(),
            ));
            floods.push(flood(
                sock.try_clone().unwrap(),
                to,
                forged.clone(),
                rate_hz,
                stop.clone(),
            ));
        }
        if k == 50 + (flood_s * RATE_HZ) as u32 {
            stop.store(true, Ordering::Relaxed);
        }
        let d = if k < slots {
            sine(id, k)
        } else {
            encode(id, k, t, HostCommand::Park, PARK_Z)
        };
        // After the park the sim may be gone (a refused port): not an error.
        let _ = sock.send_to(&d, to);
        drain_statuses(&sock, &mut last);
        if let Some(s) = session_end(last, k, slots, start, dt) {
            stop.store(true, Ordering::Relaxed);
            let sent: Vec<(u64, f64)> = floods.into_iter().map(|h| h.join().unwrap()).collect();
            return (s, [sent[0], sent[1]], k - slots);
        }
    }
    unreachable!()
}

#[test]
fn a_flood_at_line_rate_from_anyone_stops_no_session_at_10_and_1_ms() {
    // Each flood's rate: 60,000 datagrams/s together.
    const RATE: f64 = 30_000.0;
    const SLOTS: u32 = 300;
    for period in ["0.01", "0.001"] {
        let dir = tempfile::tempdir().unwrap();
        let sim = spawn_sim_with(dir.path(), true, &["--period", period]);
        let (last, sent, parks) = flooded_host(sim.addr, SLOTS, 2.0, RATE);
        let code = finish(sim.child);
        let log = sim.log.lock().unwrap().clone();
        let c = last.counters;
        let rates: Vec<f64> = sent.iter().map(|(n, s)| *n as f64 / s).collect();
        let (missed, worst_ms) = missed_periods(&log);
        eprintln!(
            "period {period} s: floods {:.0} and {:.0} datagrams/s ({} and {} sent); genuine accepted {} of {SLOTS} (+ {parks} parks sent); counters {c:?}; {missed} periods missed",
            rates[0], rates[1], sent[0].0, sent[1].0, c.accepted
        );
        eprintln!("period {period} s: worst lateness {worst_ms} ms");
        assert_eq!(code, 0, "period {period}: {log:?}");
        assert_eq!(
            (last.phase, last.fault),
            (Phase::Idle, None),
            "period {period}"
        );
        // The floods ran at line rate (one core's worth, together), and
        // reached the link (what the kernel dropped on a loaded machine
        // never reached the counters).
        let total: f64 = rates.iter().sum();
        assert!(
            total >= 50_000.0,
            "period {period}: the floods reached only {rates:?} datagrams/s"
        );
        assert!(
            u64::from(c.stranger) >= sent[0].0 / 2,
            "period {period}: {c:?}"
        );
        assert!(
            u64::from(c.bad_mac) >= sent[1].0 / 2,
            "period {period}: {c:?}"
        );
        // The genuine stream through it: at least 95 % of the sine's setpoints.
        let sine_accepted = c.accepted.saturating_sub(parks);
        assert!(
            f64::from(sine_accepted) >= 0.95 * f64::from(SLOTS),
            "period {period}: {c:?}"
        );
        assert_eq!(
            (c.stale, c.malformed, c.bad_session),
            (0, 0, 0),
            "period {period}: {c:?}"
        );
        // The period kept: never behind its wall clock by a quarter of the
        // watchdog (200 ms); at 10 ms, behind by more than a period in at
        // most 1 % of the periods. (At 1 ms the simulation itself, not the
        // link, misses periods on a loaded two-core machine, flood or not:
        // docs/performance.md, "Host link under flood".)
        assert!(worst_ms < 50.0, "period {period}: {worst_ms} ms late");
        if period == "0.01" {
            let periods = (f64::from(SLOTS) / RATE_HZ / 0.01) as u64;
            assert!(
                missed * 100 <= periods,
                "period {period}: {missed} of {periods} missed"
            );
        }
    }
}

#[test]
fn a_park_before_any_engage_ends_the_session_with_exit_0() {
    let dir = tempfile::tempdir().unwrap();
    let sim = spawn_sim(dir.path(), true);
    let sock = nonblocking_socket("127.0.0.1");
    let id = start_session(&sock, sim.addr);
    let started = Instant::now();
    for k in 0..20u32 {
        let t = f64::from(k) / RATE_HZ;
        // The sim ends at the first park: later sends may be refused.
        let _ = sock.send_to(&encode(id, k, t, HostCommand::Park, PARK_Z), sim.addr);
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(finish(sim.child), 0);
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "it ended at the park, not at --duration"
    );
    let log = sim.log.lock().unwrap();
    let end = log
        .iter()
        .find(|l| l.contains("periods missed"))
        .expect("the end-of-session line");
    assert!(
        end.contains("ended Parked") && end.contains("accepted "),
        "{end}"
    );
}

/// A session start with `nonce` dated `host_time_us`, sent until its ack:
/// the datagram (for a replay) and the session id.
fn start_at(sock: &UdpSocket, to: SocketAddr, nonce: u64, host_time_us: u64) -> (Vec<u8>, u64) {
    let b = start_datagram(nonce, host_time_us);
    for _ in 0..50 {
        sock.send_to(&b, to).unwrap();
        if let Some(id) = ack_of(sock, nonce) {
            return (b.to_vec(), id);
        }
    }
    panic!("no ack of start {nonce}");
}

#[test]
fn replayed_starts_a_start_dated_back_and_a_setpoint_dated_ahead_stop_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let sim = spawn_sim(dir.path(), true);
    let to = sim.addr;
    let sock = nonblocking_socket("127.0.0.1");
    // Another port of the host's address: a configured host, for the replays.
    let replayer = UdpSocket::bind("127.0.0.1:0").unwrap();
    let clock = Instant::now();
    let host_s = || clock.elapsed().as_secs_f64();
    // Twenty-one sessions begun (each by a hold in idle); the first start kept.
    let (mut first, mut id, mut seq) = (Vec::new(), 0, 0u32);
    for n in 1..=21u64 {
        let (d, got) = start_at(&sock, to, n, (host_s() * 1e6) as u64);
        if n == 1 {
            first = d;
        }
        id = got;
        sock.send_to(&encode(id, seq, host_s(), HostCommand::Hold, PARK_Z), to)
            .unwrap();
        seq += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
    // Idle: the first start replayed (acknowledged to the replayer, begins nothing).
    replayer.send_to(&first, to).unwrap();
    std::thread::sleep(Duration::from_millis(30));
    let mut last: Option<Status> = None;
    let start = Instant::now();
    for k in 0..200u32 {
        let t = host_s();
        sock.send_to(&encode(id, seq, t, HostCommand::Engage, sine_z(t)), to)
            .unwrap();
        seq += 1;
        if k == 100 {
            // Mid-motion: one authentic setpoint dated 5 s ahead, a start
            // dated 10 s back, the first start replayed again.
            let ahead = encode(id, seq, t + 5.0, HostCommand::Engage, PARK_Z + 0.04);
            sock.send_to(&ahead, to).unwrap();
            seq += 1;
            let back = ((t - 10.0).max(0.0) * 1e6) as u64;
            sock.send_to(&start_datagram(99, back), to).unwrap();
            replayer.send_to(&first, to).unwrap();
        }
        drain_statuses(&sock, &mut last);
        sleep_until(start, f64::from(k + 1) / RATE_HZ);
    }
    let mid = last.expect("statuses while engaged");
    assert_eq!(
        (mid.phase, mid.fault, mid.session_id),
        (Phase::Engaged, None, id)
    );
    // Park, until the controller says idle.
    for _ in 0..1000 {
        let _ = sock.send_to(&encode(id, seq, host_s(), HostCommand::Park, PARK_Z), to);
        seq += 1;
        drain_statuses(&sock, &mut last);
        if last.is_some_and(|s| s.phase == Phase::Idle) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(finish(sim.child), 0);
    let last = last.unwrap();
    assert_eq!(
        (last.phase, last.fault, last.session_id),
        (Phase::Idle, None, id)
    );
    let c = last.counters;
    eprintln!("replays and clock jumps: {c:?}");
    // The start dated back and the second replay refused (engaged); the
    // setpoint dated ahead dropped as stale; the sine followed.
    assert_eq!((c.bad_session, c.stale, c.malformed), (2, 1, 0), "{c:?}");
    assert!(c.accepted >= 21 + 190, "{c:?}");
}
