//! The controller's per-datagram cost of the host link: authenticate
//! (HMAC-SHA-256) + decode + filter one setpoint (the session's whole
//! `receive`), the tag alone, a forged datagram's refusal, and one host round
//! on loopback (a setpoint sent, received, authenticated, decoded and
//! filtered into the session, a sealed status sent back and received). Under
//! flood: a burst of strangers and bad tags through the receive thread (per
//! datagram, sender and thread running in parallel), and the control step's
//! `poll` while a flood of 100,000 datagrams/s runs (the per-period cost).

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use host_link::codec::{self, Command, Key, Mode, Setpoint, Start};
use host_link::{Auth, LinkSettings, Received, Session, UdpLink};
use motion::{AxisLimits, WorkspaceCheck};
use stewart_kin::Geometry;

fn key() -> Key {
    Key::new(&[0x42; codec::KEY_LEN])
}

/// An armed session with a session started: its id, the home pose.
fn session() -> (Session, u64, stewart_kin::Vector6) {
    let g = Geometry::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/geometry.toml"
    ))
    .expect("geometry");
    let t = AxisLimits::new(0.75, 10.0, 200.0).expect("limits");
    let r = AxisLimits::new(0.8, 12.0, 250.0).expect("limits");
    let home = g.home().to_vector();
    let settings = LinkSettings {
        watchdog_s: 1e9,
        hold_s: 0.5,
        speed_tolerance: 0.5,
        park_tolerance: 1e-4,
        // Host and controller clocks are the same counter here.
        max_age_s: 1e9,
    };
    let auth = Auth {
        key: key(),
        session_seed: 1,
    };
    let mut s = Session::new(
        settings,
        [t, t, t, r, r, r],
        WorkspaceCheck::new(g, 0.01),
        home,
        home,
        auth,
    );
    s.set_armed(true, 0.0);
    let mut b = [0u8; codec::START_LEN];
    let st = Start {
        host_nonce: 1,
        host_time_us: 0,
    };
    codec::encode_start(&st, &key(), &mut b);
    let Ok(Received::Started(ack)) = s.receive(&b, 0.0) else {
        panic!("start refused")
    };
    (s, ack.session_id, home)
}

fn datagram(id: u64, seq: u32, pose: &stewart_kin::Vector6) -> [u8; codec::SETPOINT_LEN] {
    let mut b = [0u8; codec::SETPOINT_LEN];
    codec::encode_setpoint(
        &Setpoint {
            session_id: id,
            sequence: seq,
            host_time_us: u64::from(seq) * 10_000,
            mode: Mode::Pose,
            command: Command::Engage,
            values: core::array::from_fn(|k| pose[k]),
        },
        &key(),
        &mut b,
    );
    b
}

fn bench(c: &mut Criterion) {
    let (mut s, id, home) = session();
    let mut seq = 0u32;
    c.bench_function(
        "authenticate + decode + filter one setpoint (pose, in workspace)",
        |b| {
            // A new sequence number each time (encoded outside the timing):
            // every datagram is accepted, through the workspace and speed checks.
            b.iter_batched(
                || {
                    seq += 1;
                    (datagram(id, seq, &home), f64::from(seq) * 0.01)
                },
                |(d, now)| s.receive(std::hint::black_box(&d), now),
                BatchSize::SmallInput,
            )
        },
    );
    assert_eq!(s.counters().dropped(), 0, "{:?}", s.counters());
    let (mut s, id, home) = session();
    let mut forged = datagram(id, 1, &home);
    forged[40] ^= 1;
    c.bench_function("refuse a forged setpoint (tag mismatch)", |b| {
        b.iter(|| s.receive(std::hint::black_box(&forged), 0.0))
    });
    let (mut s, id, home) = session();
    let mut link = UdpLink::bind(
        "127.0.0.1:0".parse().expect("addr"),
        &[],
        &["127.0.0.1:0".parse().expect("addr")],
        &key(),
    )
    .expect("bind");
    let any: SocketAddr = "127.0.0.1:0".parse().expect("addr");
    let host = UdpSocket::bind(any).expect("bind");
    let to = link.local_addr();
    let mut buf = [0u8; 256];
    let mut seq = 0u32;
    c.bench_function(
        "udp round: send, poll into session, sealed status back, recv",
        |b| {
            b.iter(|| {
                seq += 1;
                host.send_to(&datagram(id, seq, &home), to).expect("send");
                while link
                    .poll(&mut s, f64::from(seq) * 0.01)
                    .expect("poll")
                    .accepted
                    == 0
                {}
                let st = s.status(seq, 0.0, &home, &home);
                link.send_status(&st, s.key()).expect("status");
                host.recv(&mut buf).expect("recv")
            })
        },
    );
}

/// A datagram of session `id` with a wrong tag.
fn forged(id: u64, home: &stewart_kin::Vector6) -> [u8; codec::SETPOINT_LEN] {
    let mut d = datagram(id, 1, home);
    d[40] ^= 1;
    d
}

fn bench_flood(c: &mut Criterion) {
    let (mut s, id, home) = session();
    let link_at = |s: &str| -> SocketAddr { s.parse().expect("addr") };
    let mut link = UdpLink::bind(
        link_at("127.0.0.1:0"),
        &[],
        &[link_at("127.0.0.1:0")],
        &key(),
    )
    .expect("bind");
    let to = link.local_addr();
    let host = UdpSocket::bind(link_at("127.0.0.1:0")).expect("bind");
    let stranger = UdpSocket::bind(link_at("127.0.0.2:0")).expect("127.0.0.2");
    let bad = forged(id, &home);
    const BURST: u64 = 256;
    let mut g = c.benchmark_group("flood");
    g.throughput(Throughput::Elements(BURST));
    g.bench_function(
        "receive thread: a burst of strangers and bad tags, per datagram",
        |b| {
            b.iter_custom(|iters| {
                let start = Instant::now();
                for _ in 0..iters {
                    for k in 0..BURST {
                        let from = if k.is_multiple_of(2) {
                            &stranger
                        } else {
                            &host
                        };
                        from.send_to(&bad, to).expect("send");
                    }
                    // Polled every 100 us, as a 10 kHz loop would (a tight
                    // loop of polls would contend for the mailbox's mutex).
                    let mut read = 0;
                    while read < BURST as usize {
                        std::thread::sleep(Duration::from_micros(100));
                        read += link.poll(&mut s, 0.0).expect("poll").received;
                    }
                }
                start.elapsed()
            })
        },
    );
    g.finish();
    // A flood of 100,000 datagrams/s (strangers and bad tags, half each)
    // from a thread, while the control step polls.
    let stop = Arc::new(AtomicBool::new(false));
    let flood = {
        let (stop, host, stranger) = (stop.clone(), host.try_clone().expect("clone"), stranger);
        std::thread::spawn(move || {
            let start = Instant::now();
            let mut sent = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let due = (start.elapsed().as_secs_f64() * 100_000.0) as u64;
                while sent < due {
                    let from = if sent.is_multiple_of(2) {
                        &stranger
                    } else {
                        &host
                    };
                    let _ = from.send_to(&bad, to);
                    sent += 1;
                }
                std::thread::sleep(Duration::from_micros(200));
            }
        })
    };
    c.bench_function(
        "poll under a flood of 100,000 datagrams/s (one period's work)",
        |b| b.iter(|| link.poll(&mut s, 0.0).expect("poll")),
    );
    stop.store(true, Ordering::Relaxed);
    let _ = flood.join();
}

criterion_group!(benches, bench, bench_flood);
criterion_main!(benches);
