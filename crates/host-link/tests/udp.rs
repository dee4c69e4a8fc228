//! The UDP transport on loopback: the session start and its ack, datagrams
//! reach the session only from a configured host (127.0.0.2 is refused even
//! with the right key), forged, damaged, replayed and stale datagrams are
//! dropped and counted while the genuine stream keeps tracking, status goes
//! back to the authenticated host only and carries the tag, a non-loopback
//! address is refused unless allowed (always in the unauthenticated mode),
//! a burst of 4,000 strangers and bad tags ahead of a genuine setpoint does
//! not crowd it out (the receive thread drains them), nor does a replay
//! flood of recorded authentic setpoints and starts (the thread admits by
//! session id and sequence, and keeps starts apart), and nothing is
//! allocated per datagram (counted by a global allocator wrapper).
#![allow(unsafe_code)] // the counting allocator

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};

use common::{
    SESSION_ID, datagram, datagram_with, home, key, new_session, park, session, start_datagram,
};
use host_link::codec::{self, Command, FromController, Key};
use host_link::{LinkError, Phase, Session, Status, UdpLink};

struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);
/// Allocations counted while the controller side (poll, status, send) ran.
static CONTROLLER_ALLOCS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// The allocation count is process-wide, so the tests of this file run one
/// at a time: another test's allocations must not land in the count of the
/// controller side's window.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn loopback() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

/// The hosts of these tests: any port of 127.0.0.1.
fn hosts() -> [SocketAddr; 1] {
    [loopback()]
}

fn link() -> UdpLink {
    UdpLink::bind(loopback(), &[], &hosts(), &key()).unwrap()
}

/// The controller's link and a host's socket, on loopback.
fn link_and_host() -> (UdpLink, UdpSocket) {
    (link(), UdpSocket::bind(loopback()).unwrap())
}

fn status_of(bytes: &[u8], key: &Key) -> Option<Status> {
    match codec::decode_from_controller(bytes, key) {
        Ok(FromController::Status(s)) => Some(s),
        _ => None,
    }
}

/// Poll until the receive thread has read `n` datagrams (at most 2 s); the
/// setpoints accepted.
fn drain(link: &mut UdpLink, s: &mut Session, n: usize, t: f64) -> usize {
    let (mut read, mut accepted) = (0, 0);
    let until = std::time::Instant::now() + std::time::Duration::from_secs(2);
    while std::time::Instant::now() < until {
        let p = link.poll(s, t).unwrap();
        read += p.received;
        accepted += p.accepted;
        if read >= n {
            break;
        }
        std::thread::yield_now();
    }
    assert_eq!(read, n, "datagrams read");
    accepted
}

#[test]
fn a_non_loopback_address_is_refused_unless_allowed_and_never_unauthenticated() {
    let _serial = one_at_a_time();
    let addr: SocketAddr = "0.0.0.0:0".parse().unwrap();
    assert!(matches!(
        UdpLink::bind(addr, &[], &hosts(), &key()),
        Err(LinkError::NotAllowed { .. })
    ));
    assert!(UdpLink::bind(addr, &[addr.ip()], &hosts(), &key()).is_ok());
    let dev = Key::unauthenticated();
    assert!(matches!(
        UdpLink::bind(addr, &[addr.ip()], &hosts(), &dev),
        Err(LinkError::Unauthenticated { .. })
    ));
    let far: SocketAddr = "192.0.2.7:0".parse().unwrap();
    assert!(matches!(
        UdpLink::bind(loopback(), &[], &[far], &dev),
        Err(LinkError::Unauthenticated { addr }) if addr == far
    ));
    assert!(UdpLink::bind(loopback(), &[], &hosts(), &dev).is_ok());
    assert!(matches!(
        UdpLink::bind(loopback(), &[], &[], &key()),
        Err(LinkError::NoHosts)
    ));
}

#[test]
fn a_session_start_is_acknowledged_to_its_host_with_the_tag() {
    let _serial = one_at_a_time();
    let (mut link, host) = link_and_host();
    host.set_read_timeout(Some(std::time::Duration::from_secs(2)))
        .unwrap();
    let mut s = new_session();
    host.send_to(&start_datagram(0xabc, 0.0, &key()), link.local_addr())
        .unwrap();
    drain(&mut link, &mut s, 1, 0.0);
    let mut rx = [0u8; codec::MAX_LEN + 1];
    let n = host.recv(&mut rx).unwrap();
    let Ok(FromController::Ack(ack)) = codec::decode_from_controller(&rx[..n], &key()) else {
        panic!("not an ack")
    };
    assert_eq!((ack.host_nonce, ack.session_id), (0xabc, SESSION_ID));
    // Sealed with the key: another key refuses it.
    let other = Key::new(&[1; codec::KEY_LEN]);
    assert!(codec::decode_from_controller(&rx[..n], &other).is_err());
    // The status goes to the host once its session began: at its first setpoint.
    assert_eq!(link.peer(), None);
    s.set_armed(true, 0.0);
    let d = datagram(0, 0.001, Command::Park, &home());
    host.send_to(&d, link.local_addr()).unwrap();
    assert_eq!(drain(&mut link, &mut s, 1, 0.001), 1);
    assert_eq!(s.session_id(), SESSION_ID);
    assert_eq!(link.peer(), Some(host.local_addr().unwrap()));
}

#[test]
fn strangers_forgeries_and_replays_are_dropped_while_the_host_keeps_tracking() {
    let _serial = one_at_a_time();
    let (mut link, host) = link_and_host();
    let to = link.local_addr();
    host.set_nonblocking(true).unwrap();
    // A second loopback address: the right key, the right session, not a host.
    let stranger = UdpSocket::bind("127.0.0.2:0").unwrap();
    stranger.set_nonblocking(true).unwrap();
    let mut s = session();
    let pose = |k: u32| {
        let mut p = home();
        p[2] += 0.0005 * f64::from(k);
        p
    };
    let t = |k: u32| f64::from(k) * 0.01;
    let genuine = |k: u32| datagram(k, t(k), Command::Engage, &pose(k));
    let other_key = Key::new(&[7; codec::KEY_LEN]);
    host.send_to(&genuine(0), to).unwrap();
    assert_eq!(drain(&mut link, &mut s, 1, 0.0), 1);
    let mut previous = genuine(0);
    for k in 1..=20u32 {
        let now = t(k);
        let g = genuine(k);
        let mut flipped = g;
        flipped[60] ^= 0x20;
        let forged = datagram_with(SESSION_ID, &other_key, k, now, Command::Engage, &pose(k));
        // A wrong key, a flipped bit, a truncated tag, a replay of the last
        // accepted one; and the genuine one from a stranger.
        let bad: [&[u8]; 4] = [&forged, &flipped, &g[..codec::SETPOINT_LEN - 1], &previous];
        stranger.send_to(&g, to).unwrap();
        for b in bad {
            host.send_to(b, to).unwrap();
        }
        host.send_to(&g, to).unwrap();
        let accepted = drain(&mut link, &mut s, 6, now);
        assert_eq!(accepted, 1, "slot {k}");
        assert_eq!(s.target(), pose(k), "slot {k}: the genuine setpoint");
        assert!(
            link.send_status(&s.status(k, now, &home(), &home()), s.key())
                .unwrap()
        );
        previous = g;
    }
    // The stream pauses; a datagram held back 250 ms arrives, then the
    // genuine stream resumes.
    let held = datagram(21, t(20) + 0.005, Command::Engage, &pose(21));
    host.send_to(&held, to).unwrap();
    assert_eq!(drain(&mut link, &mut s, 1, t(20) + 0.255), 0);
    let resumed = datagram(22, t(20) + 0.26, Command::Engage, &pose(22));
    host.send_to(&resumed, to).unwrap();
    assert_eq!(drain(&mut link, &mut s, 1, t(20) + 0.261), 1);
    assert_eq!(s.target(), pose(22));
    assert!(
        link.send_status(&s.status(21, t(20) + 0.261, &home(), &home()), s.key())
            .unwrap()
    );
    let c = *s.counters();
    assert_eq!(
        (
            c.stranger,
            c.bad_mac,
            c.malformed,
            c.duplicate,
            c.stale,
            c.accepted
        ),
        (20, 40, 20, 20, 1, 22),
        "{c:?}"
    );
    assert_eq!(c.dropped(), 101);
    // Status went to the host only, sealed; the stranger heard nothing.
    let mut rx = [0u8; codec::MAX_LEN + 1];
    let mut last = None;
    while let Ok(n) = host.recv(&mut rx) {
        last = status_of(&rx[..n], &key()).or(last);
    }
    let last = last.expect("no status at the host");
    assert_eq!((last.phase, last.counters.stranger), (Phase::Engaged, 20));
    assert!(
        stranger.recv(&mut rx).is_err(),
        "status reached the stranger"
    );
    // The stranger is reported once for the log, then not again.
    let r = link.take_stranger_report(100.0).unwrap();
    assert_eq!(
        (r.source, r.count),
        (Some(stranger.local_addr().unwrap()), 20)
    );
    assert_eq!(link.take_stranger_report(200.0), None);
}

#[test]
fn setpoints_in_status_out_and_no_allocation_per_datagram() {
    let _serial = one_at_a_time();
    let (mut link, host) = link_and_host();
    host.set_read_timeout(Some(std::time::Duration::from_secs(2)))
        .unwrap();
    let mut s = session();
    let mut status = [0u8; codec::STATUS_LEN + 1];
    let mut round = |seq: u32, s: &mut host_link::Session, link: &mut UdpLink| {
        let t = f64::from(seq) * 0.01;
        let mut p = home();
        p[2] += 0.001 * (t * 3.0).sin();
        host.send_to(&datagram(seq, t, Command::Engage, &p), link.local_addr())
            .unwrap();
        // Loopback delivers within microseconds; poll until it is there.
        let mut got = 0;
        let mut sent = false;
        let a0 = ALLOCS.load(Ordering::Relaxed);
        let until = std::time::Instant::now() + std::time::Duration::from_secs(2);
        while std::time::Instant::now() < until {
            got += link.poll(s, t).unwrap().accepted;
            if got > 0 {
                break;
            }
            std::thread::yield_now();
        }
        if got == 1 {
            let st = s.status(seq, t, &p, &p);
            sent = link.send_status(&st, s.key()).unwrap();
        }
        CONTROLLER_ALLOCS.fetch_add(ALLOCS.load(Ordering::Relaxed) - a0, Ordering::Relaxed);
        assert_eq!(got, 1, "datagram {seq} not received");
        assert!(sent);
        let n = host.recv(&mut status).unwrap();
        let back = status_of(&status[..n], &key()).unwrap();
        assert_eq!(back.last_accepted, Some(seq));
        assert_eq!(back.phase, Phase::Engaged);
    };
    for seq in 1..=10 {
        round(seq, &mut s, &mut link);
    }
    let before = CONTROLLER_ALLOCS.load(Ordering::Relaxed);
    for seq in 11..=1010 {
        round(seq, &mut s, &mut link);
    }
    let allocs = CONTROLLER_ALLOCS.load(Ordering::Relaxed) - before;
    assert_eq!(
        allocs, 0,
        "{allocs} allocations over 1000 datagrams and statuses"
    );
    // Garbage from another port of the host is counted, and status still
    // goes to the host.
    let other = UdpSocket::bind(loopback()).unwrap();
    other.send_to(b"hello", link.local_addr()).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let p = link.poll(&mut s, 11.0).unwrap();
    assert_eq!((p.received, p.accepted), (1, 0));
    assert_eq!(s.counters().malformed, 1);
    assert_eq!(link.peer(), Some(host.local_addr().unwrap()));
}

#[test]
fn a_burst_of_strangers_and_bad_tags_never_crowds_out_the_genuine_setpoint() {
    let _serial = one_at_a_time();
    let (mut link, host) = link_and_host();
    let to = link.local_addr();
    let stranger = UdpSocket::bind("127.0.0.2:0").unwrap();
    let mut s = session();
    let mut forged = datagram(1, 0.01, Command::Engage, &home());
    forged[40] ^= 1;
    // 2,000 of each, then the genuine setpoint behind them, all before the
    // first poll: the receive thread drains them as they come (a read of 64
    // per period would leave them all in the kernel's queue, where the
    // genuine one is dropped once the queue is full).
    for _ in 0..2000 {
        stranger.send_to(&forged, to).unwrap();
        host.send_to(&forged, to).unwrap();
    }
    host.send_to(&datagram(1, 0.01, Command::Engage, &home()), to)
        .unwrap();
    let mut got = host_link::Polled::default();
    for _ in 0..2000 {
        std::thread::sleep(std::time::Duration::from_millis(1));
        let p = link.poll(&mut s, 0.01).unwrap();
        got.received += p.received;
        got.accepted += p.accepted;
        if got.accepted == 1 {
            break;
        }
    }
    assert_eq!(got.accepted, 1, "the genuine setpoint: {:?}", s.counters());
    let c = s.counters();
    assert_eq!(s.target(), home());
    assert_eq!(
        (c.accepted, c.stranger + c.bad_mac),
        (1, got.received as u32 - 1)
    );
    eprintln!(
        "{} of 4,000 flood datagrams read before the genuine one",
        got.received - 1
    );
    assert_eq!(link.overwritten(), 0);
    assert!(link.receive_buffer_bytes() > 0);
}

/// Poll until the thread has read `n` datagrams or 2 s passed: what was
/// polled, summed.
fn poll_until(link: &mut UdpLink, s: &mut Session, n: usize, t: f64) -> host_link::Polled {
    let mut got = host_link::Polled::default();
    let until = std::time::Instant::now() + std::time::Duration::from_secs(2);
    while got.received < n && std::time::Instant::now() < until {
        let p = link.poll(s, t).unwrap();
        got.received += p.received;
        got.accepted += p.accepted;
        got.started += p.started;
        got.overwritten += p.overwritten;
        std::thread::yield_now();
    }
    got
}

#[test]
fn a_replay_flood_of_recorded_authentic_datagrams_never_crowds_out_the_host() {
    let _serial = one_at_a_time();
    let (mut link, host) = link_and_host();
    let to = link.local_addr();
    host.set_read_timeout(Some(std::time::Duration::from_secs(2)))
        .unwrap();
    let attacker = UdpSocket::bind(loopback()).unwrap();
    let mut s = session();
    let t = |k: u32| f64::from(k) * 0.01;
    // Parks at rest: the session stays idle, so a new start is taken.
    let genuine = |id: u64, k: u32| datagram_with(id, &key(), k, t(k), Command::Park, &park());
    // What the attacker recorded: the session's start and setpoints 0-4,
    // and a start of the host's earlier run, dated by that run's clock far
    // ahead of this run's (a host's clock may start anywhere).
    let old_start = start_datagram(1, 0.0, &key());
    let earlier_run = start_datagram(7, 50.0, &key());
    let mut recorded = Vec::new();
    for k in 0..5 {
        host.send_to(&genuine(SESSION_ID, k), to).unwrap();
        assert_eq!(poll_until(&mut link, &mut s, 1, t(k)).accepted, 1);
        recorded.push(genuine(SESSION_ID, k));
    }
    // 150 replays before each genuine setpoint and 150 after it, read
    // before the poll: more than the mailbox holds after it.
    let flood = |n: usize| {
        for j in 0..n {
            attacker.send_to(&recorded[j % recorded.len()], to).unwrap();
            if j % 10 == 0 {
                attacker.send_to(&old_start, to).unwrap();
                attacker.send_to(&earlier_run, to).unwrap();
            }
        }
    };
    for k in 5..15 {
        flood(150);
        host.send_to(&genuine(SESSION_ID, k), to).unwrap();
        flood(150);
        let p = poll_until(&mut link, &mut s, 361, t(k));
        assert_eq!((p.accepted, p.overwritten), (1, 0), "period {k}: {p:?}");
        assert_eq!(s.last_accepted(), Some(k), "period {k}");
    }
    let c = *s.counters();
    assert_eq!(c.duplicate + c.out_of_order, 10 * 300, "{c:?}");
    assert_eq!(c.accepted, 15);
    // A new session's start, dated before the recorded ones, amid replayed
    // starts and setpoints: acked, and its first setpoint begins it.
    flood(150);
    host.send_to(&start_datagram(2, t(15), &key()), to).unwrap();
    flood(150);
    assert!(poll_until(&mut link, &mut s, 361, t(15)).started >= 1);
    let mut rx = [0u8; codec::MAX_LEN + 1];
    let ack = loop {
        let n = host.recv(&mut rx).unwrap();
        if let Ok(FromController::Ack(a)) = codec::decode_from_controller(&rx[..n], &key()) {
            break a;
        }
    };
    assert_eq!(ack.host_nonce, 2);
    flood(150);
    host.send_to(&genuine(ack.session_id, 16), to).unwrap();
    flood(150);
    assert_eq!(poll_until(&mut link, &mut s, 361, t(16)).accepted, 1);
    assert_eq!(
        (s.session_id(), s.last_accepted()),
        (ack.session_id, Some(16))
    );
}
