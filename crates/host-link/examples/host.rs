//! A minimal host: start a session (docs/host-protocol.md), stream a heave
//! sine to the controller at a fixed rate (or, with `--cue-surge`, a held
//! surge cue in the cueing mode), then park, printing the controller's
//! status. Adapt `setpoint_at` to your own motion.
//!
//! ```text
//! cargo xtask sim --host 127.0.0.1:7400 --arm &      # the simulated platform, armed
//! cargo run -p host-link --example host -- 127.0.0.1:7400 --key configs/host.key --seconds 10
//! ```
//!
//! Options: `--key FILE` (the pre-shared key; `--unauthenticated` instead
//! for a controller in the loopback development mode), `--rate HZ` (100),
//! `--seconds S` (10), `--amplitude M` (0.05), `--frequency HZ` (0.5),
//! `--centre-z M` (1.17), `--cue-surge MPS2` (cueing mode: the vehicle's
//! surge specific force, held, at 1 g; the controller's washout turns it
//! into a tilt). Exits 0 when the controller reports idle after the
//! park, 2 when it reports a latched fault, 3 when it refuses to engage
//! because it is not armed locally, 1 on an error.
//!
//! The host's clock is `Instant` (monotonic: it never jumps), one clock for
//! the start and every setpoint. A host on a clock that can jump must send
//! a new start after a jump: the controller drops every datagram dated
//! outside its freshness window (`session.max_age_ms`) as stale.

use std::net::{SocketAddr, UdpSocket};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use host_link::codec::{self, Command, FromController, Key, Mode, Setpoint, Start};
use host_link::{Phase, Status};

struct Options {
    controller: SocketAddr,
    key: Key,
    rate_hz: f64,
    seconds: f64,
    amplitude_m: f64,
    frequency_hz: f64,
    centre_z_m: f64,
    cue_surge_mps2: Option<f64>,
}

fn options() -> Result<Options, String> {
    let mut args = std::env::args().skip(1);
    let controller = args
        .next()
        .ok_or("usage: host CONTROLLER_ADDR (--key FILE | --unauthenticated) [--rate HZ] [--seconds S] [--amplitude M] [--frequency HZ] [--centre-z M] [--cue-surge MPS2]")?
        .parse()
        .map_err(|e| format!("controller address: {e}"))?;
    let mut key = None;
    let mut o = Options {
        controller,
        key: Key::unauthenticated(),
        rate_hz: 100.0,
        seconds: 10.0,
        amplitude_m: 0.05,
        frequency_hz: 0.5,
        centre_z_m: 1.17,
        cue_surge_mps2: None,
    };
    while let Some(k) = args.next() {
        if k == "--unauthenticated" {
            key = Some(Key::unauthenticated());
            continue;
        }
        if k == "--key" {
            let path = args.next().ok_or("--key: missing file")?;
            key = Some(host_link::load_key(&path).map_err(|e| e.to_string())?);
            continue;
        }
        let v: f64 = args
            .next()
            .ok_or(format!("{k}: missing value"))?
            .parse()
            .map_err(|e| format!("{k}: {e}"))?;
        match k.as_str() {
            "--rate" => o.rate_hz = v,
            "--seconds" => o.seconds = v,
            "--amplitude" => o.amplitude_m = v,
            "--frequency" => o.frequency_hz = v,
            "--centre-z" => o.centre_z_m = v,
            "--cue-surge" => o.cue_surge_mps2 = Some(v),
            _ => return Err(format!("unknown option {k}")),
        }
    }
    o.key = key.ok_or("--key FILE (or --unauthenticated for a loopback development controller)")?;
    Ok(o)
}

/// Start a session: a start with a new nonce every 200 ms until the
/// controller's ack of that nonce arrives (at most 5 s). The session id.
fn start_session(o: &Options, socket: &UdpSocket, clock: Instant) -> Result<u64, String> {
    let mut tx = [0u8; codec::START_LEN];
    let mut rx = [0u8; codec::MAX_LEN + 1];
    for _ in 0..25 {
        let nonce = getrandom::u64().map_err(|e| format!("random nonce: {e}"))?;
        let start = Start {
            host_nonce: nonce,
            host_time_us: clock.elapsed().as_micros() as u64,
        };
        codec::encode_start(&start, &o.key, &mut tx);
        socket
            .send_to(&tx, o.controller)
            .map_err(|e| e.to_string())?;
        let until = Instant::now() + Duration::from_millis(200);
        while Instant::now() < until {
            if let Ok(n) = socket.recv(&mut rx)
                && let Ok(FromController::Ack(a)) = codec::decode_from_controller(&rx[..n], &o.key)
                && a.host_nonce == nonce
            {
                return Ok(a.session_id);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    Err(format!(
        "no session ack from {} within 5 s (is it running, with the same key, and is this host in its udp.hosts?)",
        o.controller
    ))
}

/// Standard gravity, m/s^2: the specific force of a vehicle at rest is
/// `(0, 0, G)`.
const G: f64 = 9.80665;

/// The setpoint to send at `t` s: your motion goes here. A pose (mode 0), or
/// in the cueing mode (mode 2) the vehicle's specific force and angular rate.
fn setpoint_at(o: &Options, t: f64) -> (Mode, [f64; 6]) {
    if let Some(fx) = o.cue_surge_mps2 {
        return (Mode::Cues, [fx, 0.0, G, 0.0, 0.0, 0.0]);
    }
    let z = o.centre_z_m + o.amplitude_m * (std::f64::consts::TAU * o.frequency_hz * t).sin();
    (Mode::Pose, [0.0, 0.0, z, 0.0, 0.0, 0.0])
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("host: {e}");
            ExitCode::from(1)
        }
    }
}

fn run() -> Result<ExitCode, String> {
    let o = options()?;
    let any = if o.controller.ip().is_loopback() {
        "127.0.0.1:0"
    } else {
        "0.0.0.0:0"
    };
    let socket = UdpSocket::bind(any).map_err(|e| e.to_string())?;
    socket.set_nonblocking(true).map_err(|e| e.to_string())?;
    let clock = Instant::now();
    let session_id = start_session(&o, &socket, clock)?;
    println!("session {session_id:#x} started");
    let start = Instant::now();
    let t0_us = clock.elapsed().as_micros() as u64;
    let dt = 1.0 / o.rate_hz;
    let mut buf = [0u8; codec::SETPOINT_LEN];
    let mut rx = [0u8; codec::MAX_LEN + 1];
    let mut last: Option<Status> = None;
    for k in 0u32.. {
        let t = f64::from(k) * dt;
        let park = t > o.seconds;
        let (mode, values) = setpoint_at(&o, t.min(o.seconds));
        let sp = Setpoint {
            session_id,
            sequence: k,
            host_time_us: t0_us + (t * 1e6) as u64,
            mode,
            command: if park { Command::Park } else { Command::Engage },
            values,
        };
        codec::encode_setpoint(&sp, &o.key, &mut buf);
        socket
            .send_to(&buf, o.controller)
            .map_err(|e| e.to_string())?;
        while let Ok(n) = socket.recv(&mut rx) {
            if let Ok(FromController::Status(s)) = codec::decode_from_controller(&rx[..n], &o.key)
                && s.session_id == session_id
            {
                last = Some(s);
            }
        }
        if let Some(s) = &last {
            if !s.armed && s.counters.not_armed > 0 && s.phase == Phase::Idle {
                println!(
                    "engage refused: the platform is not armed locally (the rig's arm input; `cargo xtask sim --host --arm`)"
                );
                return Ok(ExitCode::from(3));
            }
            if park && s.phase == Phase::Idle {
                println!("parked; dropped by the controller: {:?}", s.counters);
                return Ok(ExitCode::SUCCESS);
            }
            if let Some(f) = s.fault {
                println!("controller fault: {f:?} (phase {:?})", s.phase);
                return Ok(ExitCode::from(2));
            }
        }
        if t > o.seconds + 60.0 {
            return Err("the controller did not park within 60 s".into());
        }
        let due = start + Duration::from_secs_f64(t + dt);
        if let Some(w) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
    }
    Err("sequence exhausted".into())
}
