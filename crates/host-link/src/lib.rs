//! # host-link: a host computer drives the platform over UDP
//!
//! A motion simulator's host (a flight or driving simulator) streams
//! setpoints at 50-500 Hz; the controller answers with its status. This crate
//! is both ends' shared part (the layout is in
//! `docs/host-protocol.md`):
//!
//! - [`codec`] (`no_std`, no allocation): the session start and its ack, the
//!   setpoint datagram (session id, sequence number, host timestamp, mode
//!   pose, legs or cues, six values, command engage / hold / park / reset) and the
//!   status datagram (phase, latched fault, local arm, last accepted
//!   sequence, counters, measured pose and legs), fixed little-endian
//!   layouts, each sealed with an HMAC-SHA-256 tag of the pre-shared [`Key`];
//! - [`Session`] (`no_std`): the receiver's filters (malformed, bad tag,
//!   wrong version, no current session, duplicate, out of order, stale, out
//!   of workspace, too fast: dropped and counted), the session start that
//!   lets a restarted host begin afresh without reopening old sequence
//!   numbers, the local arm without which nothing engages, the phase machine
//!   the host's commands drive, the watchdog that latches "host lost" and
//!   makes the controlled stop (hold, then park); the session is the
//!   [`motion::MotionSource`] whose target a shaper (`afc::ShapedSource`)
//!   turns into the controller's reference; with a washout
//!   ([`Session::with_cueing`]) it takes the cueing mode, the vehicle's cue
//!   stepped through the classical washout each period;
//! - [`UdpLink`] (feature `std`): the socket, bound to loopback unless the
//!   config allows an interface, drained by a receive thread that passes on
//!   only the configured hosts' authentic datagrams (a flood from anyone
//!   never crowds out the genuine stream); [`load_key`] reads the key file
//!   (refused when it is a symbolic link, another user owns it, or others
//!   can read it); [`HostConfig`] loads `configs/host.toml`.
//!
//! Why a crate of its own rather than a module of `motion`: it is a wire
//! format and a transport with its own dependencies (HMAC, sockets, config),
//! used by both ends (the controller and the example hosts), while `motion`
//! is the shaping and the sources that know nothing of networks.
//!
//! ```
//! use host_link::codec::{self, Command, Key, Mode, Setpoint};
//!
//! let key = Key::new(&[7; codec::KEY_LEN]);
//! let sp = Setpoint {
//!     session_id: 0x5eed,
//!     sequence: 7,
//!     host_time_us: 1_000_000,
//!     mode: Mode::Pose,
//!     command: Command::Engage,
//!     values: [0.0, 0.0, 1.17, 0.0, 0.0, 0.0],
//! };
//! let mut bytes = [0u8; codec::SETPOINT_LEN];
//! codec::encode_setpoint(&sp, &key, &mut bytes);
//! assert_eq!(
//!     codec::decode_from_host(&bytes, &key),
//!     Ok(codec::FromHost::Setpoint(sp))
//! );
//! // Another key, or one flipped bit: the tag refuses it.
//! let other = Key::new(&[8; codec::KEY_LEN]);
//! assert_eq!(codec::decode_from_host(&bytes, &other), Err(codec::DecodeError::Mac));
//! bytes[40] ^= 0x10;
//! assert_eq!(codec::decode_from_host(&bytes, &key), Err(codec::DecodeError::Mac));
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod codec;
#[cfg(feature = "std")]
mod config;
#[cfg(feature = "std")]
mod key_file;
mod session;
#[cfg(feature = "std")]
mod sys;
#[cfg(feature = "std")]
mod udp;

pub use codec::{Ack, Command, Counters, Fault, Key, Mode, Phase, Setpoint, Start, Status};
#[cfg(feature = "std")]
pub use config::{AuthMode, HostConfig};
#[cfg(feature = "std")]
pub use key_file::{KeyError, load_key};
pub use session::{Auth, CLOCK_CREEP, Dropped, LinkSettings, Received, Session, StartRefusal};
#[cfg(feature = "std")]
pub use udp::{
    LinkError, MAILBOX, Polled, RECEIVE_BUFFER_BYTES, STRANGER_REPORT_INTERVAL_S, StrangerReport,
    Strangers, UdpLink,
};
