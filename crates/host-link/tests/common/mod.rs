//! Shared by the tests: the reference platform, docs/motion.md's limits, a
//! key, a session (armed, started), datagrams of that session.
#![allow(dead_code)]

mod seal;
pub use seal::seal;

use host_link::codec::{self, Command, Key, Mode, Start};
use host_link::{Auth, LinkSettings, Received, Session};
use motion::{AxisLimits, WorkspaceCheck};
use stewart_kin::{Geometry, Vector6};

pub fn geometry() -> Geometry {
    Geometry::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/geometry.toml"
    ))
    .unwrap()
}

pub fn limits() -> [AxisLimits; 6] {
    let t = AxisLimits::new(0.75, 10.0, 200.0).unwrap();
    let r = AxisLimits::new(0.8, 12.0, 250.0).unwrap();
    [t, t, t, r, r, r]
}

pub fn settings() -> LinkSettings {
    LinkSettings {
        watchdog_s: 0.2,
        hold_s: 0.5,
        speed_tolerance: 0.5,
        park_tolerance: 1e-4,
        max_age_s: 0.1,
    }
}

/// The tests' pre-shared key.
pub fn key() -> Key {
    Key::new(&[0x42; codec::KEY_LEN])
}

/// The session seed of [`session`]: its first session id is one more.
pub const SEED: u64 = 0x5eed_0000;
/// The id of the session [`session`] starts.
pub const SESSION_ID: u64 = SEED + 1;

pub fn start_datagram(nonce: u64, t_s: f64, key: &Key) -> [u8; codec::START_LEN] {
    let mut b = [0u8; codec::START_LEN];
    codec::encode_start(
        &Start {
            host_nonce: nonce,
            host_time_us: (t_s * 1e6).round() as u64,
        },
        key,
        &mut b,
    );
    b
}

/// A session as the controller makes it (disarmed, no session started).
pub fn new_session() -> Session {
    Session::new(
        settings(),
        limits(),
        WorkspaceCheck::new(geometry(), 0.01),
        home(),
        park(),
        Auth {
            key: key(),
            session_seed: SEED,
        },
    )
}

pub fn home() -> Vector6 {
    geometry().home().to_vector()
}

pub fn park() -> Vector6 {
    let mut p = home();
    p[2] = 0.95;
    p
}

/// A session armed, with session [`SESSION_ID`] started at host time 0 and
/// controller time 0.
pub fn session() -> Session {
    let mut s = new_session();
    s.set_armed(true, 0.0);
    let r = s.receive(&start_datagram(1, 0.0, &key()), 0.0).unwrap();
    assert!(matches!(r, Received::Started(a) if a.session_id == SESSION_ID));
    s
}

/// A setpoint of session [`SESSION_ID`] sealed with [`key`].
pub fn datagram(
    sequence: u32,
    t_s: f64,
    command: Command,
    pose: &Vector6,
) -> [u8; codec::SETPOINT_LEN] {
    datagram_with(SESSION_ID, &key(), sequence, t_s, command, pose)
}

pub fn datagram_with(
    session_id: u64,
    key: &Key,
    sequence: u32,
    t_s: f64,
    command: Command,
    pose: &Vector6,
) -> [u8; codec::SETPOINT_LEN] {
    let values = core::array::from_fn(|k| pose[k]);
    seal(session_id, key, sequence, t_s, command, Mode::Pose, values)
}

/// The shaper's state resting at `p` (for [`Session::tick`]).
pub fn at_rest(p: &Vector6) -> [motion::AxisState; 6] {
    core::array::from_fn(|k| motion::AxisState {
        position: p[k],
        ..motion::AxisState::default()
    })
}
