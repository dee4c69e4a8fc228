//! The session: the receiver's filters count what they drop and let through
//! only what the controller may follow; the host's commands are the phase
//! machine's transitions; the watchdog latches "host lost" and makes the
//! controlled stop (hold, then park), which only `Reset` clears once parked.

mod common;

use common::{SESSION_ID, at_rest, datagram, home, key, park, session};
use host_link::codec::{self, Command, Mode, Setpoint};
use host_link::{Dropped, Fault, Phase};
use motion::{AxisLimits, MotionSource, Shaper};
use stewart_kin::Vector6;

fn up(dz: f64) -> Vector6 {
    let mut p = home();
    p[2] += dz;
    p
}

#[test]
fn duplicates_reordering_and_sequence_wrap_are_told_apart() {
    let mut s = session();
    let t0 = 1.0;
    let seq0 = u32::MAX - 1; // wraps after the next one
    assert!(
        s.receive(&datagram(seq0, t0, Command::Engage, &up(0.0)), 1.0)
            .is_ok()
    );
    assert!(
        s.receive(
            &datagram(seq0.wrapping_add(2), t0 + 0.02, Command::Engage, &up(0.002)),
            1.02
        )
        .is_ok()
    );
    assert_eq!(s.last_accepted(), Some(0));
    assert_eq!(
        s.receive(&datagram(0, t0 + 0.02, Command::Engage, &up(0.002)), 1.021),
        Err(Dropped::Duplicate(0))
    );
    assert!(matches!(
        s.receive(
            &datagram(seq0.wrapping_add(1), t0 + 0.01, Command::Engage, &up(0.001)),
            1.022
        ),
        Err(Dropped::OutOfOrder {
            sequence: u32::MAX,
            last: 0
        })
    ));
    // A newer sequence with an older host time is malformed.
    assert!(matches!(
        s.receive(&datagram(1, t0 + 0.015, Command::Engage, &up(0.001)), 1.023),
        Err(Dropped::TimeNotIncreasing(_))
    ));
    let c = s.counters();
    assert_eq!(
        (c.accepted, c.duplicate, c.out_of_order, c.malformed),
        (2, 1, 1, 1)
    );
    assert_eq!(s.target(), up(0.002));
}

#[test]
fn out_of_workspace_and_too_fast_setpoints_never_become_the_target() {
    let mut s = session();
    assert!(
        s.receive(&datagram(1, 0.0, Command::Engage, &up(0.0)), 0.0)
            .is_ok()
    );
    // 0.4 m up: beyond the stroke.
    assert!(matches!(
        s.receive(&datagram(2, 1.0, Command::Engage, &up(0.4)), 1.0),
        Err(Dropped::Workspace(_))
    ));
    assert!(
        s.receive(&datagram(3, 1.0, Command::Engage, &up(0.0)), 1.001)
            .is_ok()
    );
    // 20 mm in 10 ms = 2 m/s: above 0.75 m/s x 1.5.
    assert!(matches!(
        s.receive(&datagram(4, 1.01, Command::Engage, &up(0.02)), 1.01),
        Err(Dropped::TooFast { axis: 2, .. })
    ));
    // 9.9 mm over the 20 ms since the last accepted one: 0.5 m/s.
    assert!(
        s.receive(&datagram(5, 1.02, Command::Engage, &up(0.0099)), 1.02)
            .is_ok()
    );
    // 10 mm in 10 ms = 1.0 m/s: within the 50 % tolerance.
    assert!(
        s.receive(&datagram(6, 1.03, Command::Engage, &up(0.0199)), 1.03)
            .is_ok()
    );
    let c = s.counters();
    assert_eq!((c.accepted, c.out_of_workspace, c.too_fast), (4, 1, 1));
    assert_eq!(s.target(), up(0.0199));
}

#[test]
fn leg_mode_setpoints_become_poses_by_forward_kinematics() {
    let mut s = session();
    let g = common::geometry();
    let target = up(0.05);
    let legs = g
        .inverse_kinematics(&stewart_kin::Pose::from_vector(&target))
        .unwrap()
        .lengths_m;
    let mut b = [0u8; codec::SETPOINT_LEN];
    codec::encode_setpoint(
        &Setpoint {
            session_id: SESSION_ID,
            sequence: 1,
            host_time_us: 0,
            mode: Mode::Legs,
            command: Command::Engage,
            values: core::array::from_fn(|k| legs[k]),
        },
        &key(),
        &mut b,
    );
    assert!(s.receive(&b, 0.0).is_ok());
    assert!((s.target() - target).norm() < 1e-9, "{}", s.target());
    // Legs that fit no pose (one leg 0.4 m longer than its neighbours).
    let mut bad = legs;
    bad[0] += 0.4;
    codec::encode_setpoint(
        &Setpoint {
            session_id: SESSION_ID,
            sequence: 2,
            host_time_us: 1_000_000,
            mode: Mode::Legs,
            command: Command::Engage,
            values: core::array::from_fn(|k| bad[k]),
        },
        &key(),
        &mut b,
    );
    assert!(matches!(s.receive(&b, 1.0), Err(Dropped::Workspace(_))));
}

#[test]
fn commands_drive_the_phases_and_park_ends_the_session() {
    let mut s = session();
    assert_eq!(s.phase(), Phase::Idle);
    // Hold and park mean nothing from idle.
    s.receive(&datagram(1, 0.0, Command::Hold, &Vector6::zeros()), 0.0)
        .unwrap();
    assert_eq!(s.phase(), Phase::Idle);
    s.receive(&datagram(2, 0.01, Command::Engage, &up(0.1)), 0.01)
        .unwrap();
    assert_eq!((s.phase(), s.target()), (Phase::Engaged, up(0.1)));
    // Hold while moving up at 0.5 m/s: the hold pose is where braking ends, above.
    let mut moving = at_rest(&up(0.05));
    moving[2].velocity = 0.5;
    s.receive(&datagram(3, 0.02, Command::Hold, &Vector6::zeros()), 0.02)
        .unwrap();
    s.tick(0.02, &moving);
    assert_eq!(s.phase(), Phase::Holding);
    let hold_z = s.target()[2] - home()[2];
    // 0.5 m/s at 10 m/s^2, 200 m/s^3: 0.5 sqrt(0.5 / 200) = 25 mm further.
    assert!((hold_z - 0.075).abs() < 1e-9, "{hold_z}");
    s.receive(&datagram(4, 0.03, Command::Park, &Vector6::zeros()), 0.03)
        .unwrap();
    assert_eq!((s.phase(), s.target()), (Phase::Parking, park()));
    s.tick(0.04, &at_rest(&up(0.0)));
    assert!(!s.stopped());
    s.tick(1.0, &at_rest(&park()));
    assert_eq!(s.phase(), Phase::Idle);
    assert!(s.stopped() && s.fault().is_none());
    assert_eq!(s.sample(1.0).unwrap().pose, park());
}

#[test]
fn the_watchdog_latches_host_lost_and_stops_under_control_until_reset() {
    let mut s = session();
    let here = at_rest(&up(0.1));
    s.receive(&datagram(1, 0.0, Command::Engage, &up(0.1)), 0.0)
        .unwrap();
    s.tick(0.2, &here);
    assert_eq!(
        s.phase(),
        Phase::Engaged,
        "200 ms is not more than the watchdog"
    );
    s.tick(0.201, &here);
    assert_eq!(
        (s.phase(), s.fault()),
        (Phase::FaultHolding, Some(Fault::HostLost))
    );
    assert_eq!(s.target(), up(0.1));
    // Setpoints are still counted but command nothing while the fault is latched.
    s.receive(&datagram(2, 0.3, Command::Engage, &up(0.12)), 0.3)
        .unwrap();
    s.receive(&datagram(3, 0.31, Command::Reset, &up(0.12)), 0.31)
        .unwrap();
    assert_eq!(s.phase(), Phase::FaultHolding);
    s.tick(0.70, &here);
    assert_eq!(s.phase(), Phase::FaultHolding);
    s.tick(0.702, &here);
    assert_eq!((s.phase(), s.target()), (Phase::FaultParking, park()));
    s.tick(2.0, &at_rest(&park()));
    assert_eq!(
        (s.phase(), s.fault()),
        (Phase::Faulted, Some(Fault::HostLost))
    );
    assert!(s.stopped());
    s.receive(&datagram(4, 2.0, Command::Reset, &Vector6::zeros()), 2.0)
        .unwrap();
    assert_eq!((s.phase(), s.fault()), (Phase::Idle, None));
}

/// The session behind a shaper: a step in the host's setpoint becomes a
/// motion within the shaping limits, and the controlled stop ends at the
/// park pose at rest.
#[test]
fn behind_a_shaper_the_session_moves_within_the_limits_and_parks() {
    let dt = 0.001;
    let lim: [AxisLimits; 6] = common::limits();
    let mut s = session();
    let mut sh = Shaper::<6>::new(lim, dt, home().into()).unwrap();
    s.receive(&datagram(1, 0.0, Command::Engage, &up(0.15)), 0.0)
        .unwrap();
    let mut t = 0.0;
    let mut peak = 0.0_f64;
    while !s.stopped() && t < 5.0 {
        s.tick(t, sh.state());
        let target = s.sample(t).unwrap().pose;
        let st = sh.step(&target.into()).unwrap();
        peak = peak.max(st[2].velocity.abs());
        assert!(st[2].acceleration.abs() <= 10.0 + 1e-9);
        t += dt;
    }
    assert_eq!(s.fault(), Some(Fault::HostLost));
    assert!(s.stopped(), "not parked after {t} s");
    assert!((sh.state()[2].position - park()[2]).abs() <= 1e-4);
    assert!(peak > 0.5 && peak <= 0.75 + 1e-9, "{peak}");
}
