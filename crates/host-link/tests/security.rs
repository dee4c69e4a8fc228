//! Who may move the platform, at the session (no sockets): the session start
//! and its fresh ids, replays (sequence numbers, timestamps, earlier
//! sessions, replayed starts), and the local arm (engage refused without it
//! and reported in the status; disarm while active is the controlled stop).

mod common;

use common::{
    SESSION_ID, at_rest, datagram, datagram_with, home, key, new_session, park, session,
    start_datagram,
};
use host_link::codec::{self, Command};
use host_link::{Dropped, Fault, Phase, Received, StartRefusal};
use stewart_kin::Vector6;

fn up(dz: f64) -> Vector6 {
    let mut p = home();
    p[2] += dz;
    p
}

#[test]
fn nothing_is_accepted_before_a_session_start() {
    let mut s = new_session();
    s.set_armed(true, 0.0);
    assert_eq!(
        s.receive(&datagram(1, 0.0, Command::Engage, &up(0.0)), 0.0),
        Err(Dropped::Session { got: SESSION_ID })
    );
    assert_eq!((s.counters().bad_session, s.counters().accepted), (1, 0));
    assert_eq!(s.phase(), Phase::Idle);
}

#[test]
fn engage_without_the_local_arm_is_refused_and_reported() {
    let mut s = new_session();
    s.receive(&start_datagram(9, 0.0, &key()), 0.0).unwrap();
    let d = datagram(1, 0.01, Command::Engage, &up(0.05));
    assert_eq!(s.receive(&d, 0.01), Err(Dropped::NotArmed));
    assert_eq!((s.phase(), s.target()), (Phase::Idle, home()));
    let st = s.status(0, 0.01, &home(), &home());
    assert!(!st.armed);
    assert_eq!((st.counters.not_armed, st.counters.accepted), (1, 0));
    // The refused datagram was authentic: replaying it is a duplicate.
    assert_eq!(s.receive(&d, 0.012), Err(Dropped::Duplicate(1)));
    // Armed locally, the next engage is followed.
    s.set_armed(true, 0.02);
    s.receive(&datagram(2, 0.02, Command::Engage, &up(0.05)), 0.02)
        .unwrap();
    assert_eq!((s.phase(), s.target()), (Phase::Engaged, up(0.05)));
    assert!(s.status(1, 0.02, &home(), &home()).armed);
}

#[test]
fn disarming_while_engaged_is_the_controlled_stop() {
    let mut s = session();
    s.receive(&datagram(1, 0.0, Command::Engage, &up(0.1)), 0.0)
        .unwrap();
    let here = at_rest(&up(0.1));
    s.tick(0.01, &here);
    s.set_armed(false, 0.01);
    assert_eq!(
        (s.phase(), s.fault()),
        (Phase::FaultHolding, Some(Fault::Disarmed))
    );
    s.tick(0.011, &here);
    assert_eq!(s.target(), up(0.1), "holds where it was");
    // The host's engage commands nothing now.
    s.receive(&datagram(2, 0.02, Command::Engage, &up(0.12)), 0.02)
        .unwrap();
    assert_eq!(s.phase(), Phase::FaultHolding);
    s.tick(0.52, &here);
    assert_eq!((s.phase(), s.target()), (Phase::FaultParking, park()));
    s.tick(2.0, &at_rest(&park()));
    assert_eq!(
        (s.phase(), s.fault()),
        (Phase::Faulted, Some(Fault::Disarmed))
    );
    assert!(s.stopped());
    // Reset needs no arm (no motion); engaging again does.
    s.receive(&datagram(3, 2.0, Command::Reset, &Vector6::zeros()), 2.0)
        .unwrap();
    assert_eq!((s.phase(), s.fault()), (Phase::Idle, None));
    assert_eq!(
        s.receive(&datagram(4, 2.01, Command::Engage, &park()), 2.01),
        Err(Dropped::NotArmed)
    );
}

#[test]
fn disarming_during_the_hosts_park_lets_the_park_finish() {
    let mut s = session();
    s.receive(&datagram(1, 0.0, Command::Engage, &up(0.1)), 0.0)
        .unwrap();
    s.receive(&datagram(2, 0.01, Command::Park, &Vector6::zeros()), 0.01)
        .unwrap();
    s.set_armed(false, 0.02);
    assert_eq!((s.phase(), s.fault()), (Phase::Parking, None));
    s.tick(1.0, &at_rest(&park()));
    assert_eq!((s.phase(), s.fault()), (Phase::Idle, None));
}

#[test]
fn a_host_restart_is_a_new_session_and_nothing_of_the_old_one_comes_back() {
    let mut s = session();
    let old: Vec<_> = (100..103)
        .map(|k| datagram(k, f64::from(k - 100) * 0.01, Command::Engage, &up(0.0)))
        .collect();
    for (k, d) in old.iter().enumerate() {
        s.receive(d, k as f64 * 0.01).unwrap();
    }
    // Engaged: a start (a restarted host, or a replayed start) is refused.
    assert_eq!(
        s.receive(&start_datagram(2, 0.05, &key()), 0.05),
        Err(Dropped::Start(StartRefusal::Active))
    );
    s.receive(&datagram(103, 0.06, Command::Park, &up(0.0)), 0.06)
        .unwrap();
    // Parking: the restarted host's start, its clock and sequence back at 0.
    let Ok(Received::Started(ack)) = s.receive(&start_datagram(3, 0.0, &key()), 0.07) else {
        panic!("start refused")
    };
    assert_eq!((ack.host_nonce, ack.session_id), (3, SESSION_ID + 1));
    // The new session begins with its first setpoint.
    assert_eq!((s.session_id(), s.last_accepted()), (SESSION_ID, Some(103)));
    let new = |k: u32, t: f64| datagram_with(ack.session_id, &key(), k, t, Command::Park, &up(0.0));
    s.receive(&new(0, 0.001), 0.071).unwrap();
    assert_eq!(
        (s.session_id(), s.last_accepted()),
        (SESSION_ID + 1, Some(0))
    );
    // The old session's datagrams, replayed, and a replayed start.
    for d in &old {
        assert!(matches!(s.receive(d, 0.08), Err(Dropped::Session { .. })));
    }
    assert_eq!(
        s.receive(&start_datagram(3, 0.0, &key()), 0.08),
        Err(Dropped::Start(StartRefusal::Replayed))
    );
    assert_eq!(
        s.receive(&start_datagram(1, 0.0, &key()), 0.08),
        Err(Dropped::Start(StartRefusal::Replayed))
    );
    assert_eq!(s.session_id(), SESSION_ID + 1);
    s.receive(&new(1, 0.002), 0.081).unwrap();
    let c = s.counters();
    assert_eq!((c.bad_session, c.accepted), (1 + 3 + 2, 6));
}

#[test]
fn a_stale_setpoint_is_dropped_and_the_stream_goes_on() {
    let mut s = session();
    s.receive(&datagram(1, 1.0, Command::Engage, &up(0.0)), 1.0)
        .unwrap();
    // Held back 150 ms (the window is 100 ms), then delivered first.
    assert!(matches!(
        s.receive(&datagram(2, 1.01, Command::Engage, &up(0.001)), 1.16),
        Err(Dropped::Stale { age_us }) if (149_000..=151_000).contains(&age_us)
    ));
    s.receive(&datagram(3, 1.17, Command::Engage, &up(0.002)), 1.171)
        .unwrap();
    let c = s.counters();
    assert_eq!((c.stale, c.accepted), (1, 2));
    assert_eq!(s.target(), up(0.002));
}

#[test]
fn a_host_clock_slower_or_faster_than_the_controllers_is_not_stale() {
    for rate in [1.0 - 3e-4, 1.0 + 3e-4] {
        let mut s = session();
        // 20 min at 10 Hz: the delay drifts by 0.36 s, over three windows.
        for k in 0..12_000u32 {
            let now = f64::from(k) * 0.1;
            let d = datagram(k + 1, now * rate, Command::Hold, &Vector6::zeros());
            assert!(s.receive(&d, now).is_ok(), "rate {rate}, k {k}");
        }
        // A datagram 150 ms late on top is still stale.
        let late = datagram(20_000, 1200.0 * rate, Command::Hold, &Vector6::zeros());
        assert!(matches!(
            s.receive(&late, 1200.15),
            Err(Dropped::Stale { .. })
        ));
    }
}

#[test]
fn forged_and_damaged_datagrams_never_reach_the_controller() {
    let mut s = session();
    s.receive(&datagram(1, 0.0, Command::Engage, &up(0.0)), 0.0)
        .unwrap();
    let genuine = datagram(2, 0.01, Command::Engage, &up(0.002));
    let forged = datagram_with(
        SESSION_ID,
        &codec::Key::new(&[1; codec::KEY_LEN]),
        2,
        0.01,
        Command::Engage,
        &up(0.003),
    );
    let mut flipped = genuine;
    flipped[40] ^= 0x08;
    let truncated = &genuine[..codec::SETPOINT_LEN - 8];
    let dev = datagram_with(
        SESSION_ID,
        &codec::Key::unauthenticated(),
        2,
        0.01,
        Command::Engage,
        &up(0.003),
    );
    for bad in [&forged[..], &flipped[..], truncated, &dev[..]] {
        assert!(s.receive(bad, 0.01).is_err());
    }
    assert_eq!(s.target(), up(0.0));
    s.receive(&genuine, 0.011).unwrap();
    assert_eq!(s.target(), up(0.002));
    let c = s.counters();
    assert_eq!((c.bad_mac, c.malformed, c.accepted), (3, 1, 2));
}

/// The host's datagrams of a session `id` at host time = controller time `t`.
fn of(id: u64, k: u32, t: f64, c: Command, p: &Vector6) -> [u8; codec::SETPOINT_LEN] {
    datagram_with(id, &key(), k, t, c, p)
}

#[test]
fn a_start_replayed_after_twenty_newer_starts_replaces_nothing() {
    let mut s = new_session();
    s.set_armed(true, 0.0);
    // The host starts 21 sessions (each begun by its first setpoint, a park
    // in idle); the recording of the first start is kept.
    let first = start_datagram(1, 0.0, &key());
    let mut id = 0;
    for n in 1..=21u64 {
        let t = n as f64 * 0.1;
        let start = if n == 1 {
            first
        } else {
            start_datagram(n, t, &key())
        };
        let Ok(Received::Started(ack)) = s.receive(&start, t) else {
            panic!("start {n} refused")
        };
        id = ack.session_id;
        s.receive(&of(id, 0, t + 0.001, Command::Park, &home()), t + 0.001)
            .unwrap();
        assert_eq!(s.session_id(), id);
    }
    // The first start replayed (its nonce long forgotten): acknowledged to
    // its sender under a new id nobody sends to; the session goes on.
    let Ok(Received::Started(replayed)) = s.receive(&first, 2.2) else {
        panic!("the replay is acknowledged")
    };
    assert_ne!(replayed.session_id, id);
    assert_eq!(s.session_id(), id);
    s.receive(&of(id, 1, 2.21, Command::Engage, &up(0.01)), 2.21)
        .unwrap();
    assert_eq!((s.phase(), s.target()), (Phase::Engaged, up(0.01)));
    // Replayed again mid-motion: refused, the motion goes on.
    assert_eq!(
        s.receive(&first, 2.22),
        Err(Dropped::Start(StartRefusal::Active))
    );
    for k in 2..30u32 {
        let t = 2.21 + f64::from(k - 1) * 0.01;
        s.receive(&of(id, k, t, Command::Engage, &up(0.01)), t)
            .unwrap();
        s.tick(t, &at_rest(&up(0.01)));
    }
    assert_eq!(
        (s.phase(), s.fault(), s.session_id()),
        (Phase::Engaged, None, id)
    );
    // Even the replayed start's own id cannot be used by a recording: the
    // first session's setpoints are of another session.
    assert!(matches!(
        s.receive(&of(SESSION_ID, 5, 2.6, Command::Engage, &up(0.0)), 2.6),
        Err(Dropped::Session { .. })
    ));
}

#[test]
fn a_start_dated_ten_seconds_back_begins_no_session_and_stops_nothing() {
    let mut s = session();
    let mut t = 20.0;
    s.receive(&datagram(0, t, Command::Engage, &up(0.01)), t)
        .unwrap();
    // Engaged: refused outright.
    assert_eq!(
        s.receive(&start_datagram(50, t - 10.0, &key()), t + 0.005),
        Err(Dropped::Start(StartRefusal::Active))
    );
    // Parked and idle: acknowledged, but a setpoint of its session on the
    // host's true clock is 10 s ahead of the start's: dropped (counted
    // stale), the session is not replaced.
    s.receive(&datagram(1, t + 0.01, Command::Park, &up(0.0)), t + 0.01)
        .unwrap();
    s.tick(t + 0.02, &at_rest(&park()));
    assert_eq!(s.phase(), Phase::Idle);
    t += 0.03;
    let Ok(Received::Started(ack)) = s.receive(&start_datagram(51, t - 10.0, &key()), t) else {
        panic!("acknowledged")
    };
    assert!(matches!(
        s.receive(&of(ack.session_id, 0, t + 0.01, Command::Engage, &up(0.02)), t + 0.01),
        Err(Dropped::Ahead { lead_us }) if (9_990_000..=10_000_100).contains(&lead_us)
    ));
    assert_eq!(s.counters().stale, 1);
    assert_eq!((s.session_id(), s.phase()), (SESSION_ID, Phase::Idle));
    // The current session's host engages again as before.
    s.receive(&datagram(2, t + 0.02, Command::Engage, &up(0.02)), t + 0.02)
        .unwrap();
    assert_eq!((s.phase(), s.target()), (Phase::Engaged, up(0.02)));
}

#[test]
fn a_setpoint_dated_five_seconds_ahead_mid_motion_is_dropped_and_poisons_nothing() {
    let mut s = session();
    let mut last = 0.0;
    for k in 0..300u32 {
        let t = 1.0 + f64::from(k) * 0.01;
        let z = 0.02 * (f64::from(k) * 0.05).sin();
        s.receive(&datagram(2 * k, t, Command::Engage, &up(z)), t)
            .unwrap();
        if k == 100 {
            // One authentic setpoint from a host clock 5 s ahead, newer in
            // sequence: dropped, counted stale, nothing else moves.
            assert!(matches!(
                s.receive(&datagram(2 * k + 1, t + 5.0, Command::Engage, &up(0.0)), t + 0.001),
                Err(Dropped::Ahead { lead_us }) if (4_990_000..=5_000_100).contains(&lead_us)
            ));
            assert_eq!(s.target(), up(z));
        }
        s.tick(t + 0.005, &at_rest(&up(z)));
        last = t;
    }
    let c = s.counters();
    assert_eq!((c.accepted, c.stale, c.malformed), (300, 1, 0));
    assert_eq!((s.phase(), s.fault()), (Phase::Engaged, None));
    assert_eq!(s.last_host_time_us(), (last * 1e6).round() as u64);
}

#[test]
fn a_park_before_any_engage_ends_the_session() {
    let mut s = session();
    assert!(!s.stopped());
    s.receive(&datagram(0, 0.01, Command::Park, &home()), 0.01)
        .unwrap();
    assert_eq!(s.phase(), Phase::Idle);
    assert!(s.stopped());
}
