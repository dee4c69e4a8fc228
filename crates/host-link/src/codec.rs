//! The datagrams of the host protocol, version 2: fixed little-endian
//! layouts, each ending in an HMAC-SHA-256 tag (32 bytes) over every byte
//! before it with the pre-shared [`Key`]. The byte tables and the session
//! start exchange are in `docs/host-protocol.md`; the constants here are the
//! single source of the offsets.
//!
//! Every datagram opens with the same 8 bytes: magic `SPHL`, the protocol
//! version (u16), the kind (u8), flags (u8, 0). The header is read first
//! (another version may have another layout: refused as such; the kind gives
//! the length), then the tag is verified, and only an authentic datagram's
//! fields are read. Version 1's CRC-32 is gone: the tag detects every
//! accidental error a CRC would (with a failure probability of 2^-256 instead
//! of 2^-32), and the unauthenticated development mode is the same layout
//! with the published all-zero key ([`Key::unauthenticated`]), so there is
//! one parser and one code path to test. Nothing here allocates; the decoders
//! never panic on any input.

use hmac::{KeyInit, Mac};
use stewart_kin::Vector6;

/// HMAC-SHA-256 (RustCrypto `hmac` + `sha2`).
type HmacSha256 = hmac::Hmac<sha2::Sha256>;

/// The first four bytes of every datagram.
pub const MAGIC: [u8; 4] = *b"SPHL";
/// The protocol version this crate speaks.
pub const VERSION: u16 = 2;
/// Length of the pre-shared key, bytes.
pub const KEY_LEN: usize = 32;
/// Length of the authentication tag that ends every datagram, bytes.
pub const TAG_LEN: usize = 32;
/// Length of a session-start datagram (host to controller), bytes.
pub const START_LEN: usize = 56;
/// Length of a session-acknowledge datagram (controller to host), bytes.
pub const ACK_LEN: usize = 64;
/// Length of a setpoint datagram, bytes.
pub const SETPOINT_LEN: usize = 112;
/// Length of a status datagram, bytes.
pub const STATUS_LEN: usize = 212;
/// Largest datagram of this version (a receive buffer of this size is
/// enough; anything longer is malformed).
pub const MAX_LEN: usize = STATUS_LEN;

const KIND_SETPOINT: u8 = 1;
const KIND_STATUS: u8 = 2;
const KIND_START: u8 = 3;
const KIND_ACK: u8 = 4;
const HEADER_LEN: usize = 8;
/// Status byte 34: bit 0, a setpoint was accepted; bit 1, armed locally.
const STATUS_HAS_LAST: u8 = 1;
const STATUS_ARMED: u8 = 2;

/// The pre-shared key, prepared for HMAC-SHA-256 (the key's inner and outer
/// pads already hashed: a datagram costs its own blocks only). Its `Debug`
/// never shows the key.
#[derive(Clone)]
pub struct Key {
    mac: HmacSha256,
    authenticates: bool,
}

impl Key {
    /// The key of `bytes` (a key file's content, [`KEY_LEN`] bytes).
    pub fn new(bytes: &[u8; KEY_LEN]) -> Self {
        // RFC 2104 pads a key shorter than the block with zeros: this is the
        // HMAC of the 32-byte key, through the infallible constructor.
        let mut block = [0u8; 64];
        block[..KEY_LEN].copy_from_slice(bytes);
        Self {
            mac: HmacSha256::new(&block.into()),
            authenticates: true,
        }
    }

    /// The published all-zero key of the unauthenticated development mode:
    /// integrity against accidental corruption, no authenticity at all
    /// (anyone can compute it). Loopback only (`UdpLink::bind` refuses
    /// another address with it).
    pub fn unauthenticated() -> Self {
        Self {
            authenticates: false,
            ..Self::new(&[0; KEY_LEN])
        }
    }

    /// False for [`Key::unauthenticated`].
    pub fn authenticates(&self) -> bool {
        self.authenticates
    }

    fn tag(&self, data: &[u8]) -> [u8; TAG_LEN] {
        let mut m = self.mac.clone();
        m.update(data);
        m.finalize().into_bytes().into()
    }

    /// Constant-time comparison of `tag` with the tag of `data`.
    fn verify(&self, data: &[u8], tag: &[u8]) -> bool {
        let mut m = self.mac.clone();
        m.update(data);
        m.verify_slice(tag).is_ok()
    }
}

impl core::fmt::Debug for Key {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Key")
            .field("authenticates", &self.authenticates)
            .finish_non_exhaustive()
    }
}

/// Declares a field of the wire format as an enum: its variants with their
/// byte values, and `from_wire`, the variant a byte stands for (`None` for any
/// other byte).
macro_rules! wire_enum {
    ($(#[$doc:meta])* pub enum $name:ident { $($(#[$vdoc:meta])* $variant:ident = $byte:literal,)+ }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum $name {
            $($(#[$vdoc])* $variant = $byte,)+
        }

        impl $name {
            /// The variant whose byte on the wire is `byte`, if any.
            fn from_wire(byte: u8) -> Option<Self> {
                match byte {
                    $($byte => Some(Self::$variant),)+
                    _ => None,
                }
            }
        }
    };
}

wire_enum! {
    /// What the six values of a setpoint are.
    pub enum Mode {
        /// Pose `x, y, z` (m), `roll, pitch, yaw` (rad), absolute, in the base frame.
        Pose = 0,
        /// Six leg lengths, m (turned into a pose by forward kinematics).
        Legs = 1,
        /// The vehicle's cue at the motion reference point, in the vehicle frame
        /// (x forward, y left, z up): specific force `f_x, f_y, f_z` (m/s^2,
        /// gravity included: `0, 0, 9.81` at rest) and angular velocity `p, q,
        /// r` (rad/s). The controller turns it into a pose with its classical
        /// washout (`configs/washout.toml`); a controller without one
        /// (`configs/host.toml` `[cueing]` absent) drops a cue engage as
        /// malformed (a cue hold, park or reset uses no values and is taken).
        Cues = 2,
    }
}

wire_enum! {
    /// The state the host asks for; sent with every setpoint (level, not edge:
    /// a lost datagram loses nothing but one setpoint).
    pub enum Command {
        /// Follow the setpoints (from idle: engage, only when armed locally;
        /// from hold: resume).
        Engage = 1,
        /// Stop where the shaped reference is and stay there.
        Hold = 2,
        /// Ramp to the park pose, then idle.
        Park = 3,
        /// Clear a latched fault (only once the controlled stop has ended).
        Reset = 4,
    }
}

/// A session start (host to controller): the host begins a session (at its
/// start, or after a restart) and the controller answers with an [`Ack`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Start {
    /// A random number of the host's, new for every start; the ack echoes it.
    pub host_nonce: u64,
    /// The host's clock when it sent the start, us.
    pub host_time_us: u64,
}

/// The controller's acknowledgement of a [`Start`]: the session id every
/// setpoint of the session carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ack {
    /// The start's nonce, echoed (the host matches the ack to its start).
    pub host_nonce: u64,
    /// The session's id (never 0; never the same twice for one key, in
    /// practice: random at the controller's start, then counted).
    pub session_id: u64,
    /// The controller's clock, us since its start.
    pub controller_time_us: u64,
}

/// A setpoint datagram (host to controller).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// The session's id, from the controller's [`Ack`].
    pub session_id: u64,
    /// The host's counter, one more per datagram (wraps); starts anywhere
    /// with a new session (0 is usual).
    pub sequence: u32,
    /// The host's clock when it sent the datagram, us (must increase).
    pub host_time_us: u64,
    /// Pose, legs or cues.
    pub mode: Mode,
    /// The requested state.
    pub command: Command,
    /// Pose (m, rad), leg lengths (m), or the cue (m/s^2, rad/s).
    pub values: [f64; 6],
}

/// A datagram a controller receives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FromHost {
    /// A session start.
    Start(Start),
    /// A setpoint.
    Setpoint(Setpoint),
}

/// A datagram a host receives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FromController {
    /// The acknowledgement of a session start.
    Ack(Ack),
    /// A status.
    Status(Status),
}

wire_enum! {
    /// The controller's phase, as the status reports it.
    pub enum Phase {
        /// At the park pose, waiting for `Engage`.
        Idle = 0,
        /// Following the host's setpoints.
        Engaged = 1,
        /// Holding still on the host's `Hold`.
        Holding = 2,
        /// Ramping to the park pose on the host's `Park`.
        Parking = 3,
        /// A fault is latched: holding still (first half of the controlled stop).
        FaultHolding = 4,
        /// A fault is latched: ramping to the park pose.
        FaultParking = 5,
        /// A fault is latched and the platform is parked: `Reset` returns to idle.
        Faulted = 6,
    }
}

wire_enum! {
    /// A latched fault.
    pub enum Fault {
        /// No valid setpoint for the watchdog's time while engaged or holding.
        HostLost = 1,
        /// The controller side stopped for a reason of its own (a sensor, the
        /// supervisor, the reference).
        Controller = 2,
        /// Disarmed locally while engaged or holding: the operator's stop.
        Disarmed = 3,
    }
}

/// Datagrams dropped, by reason, and accepted (each a wrapping u32).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Accepted setpoints.
    pub accepted: u32,
    /// Wrong length, magic, kind, flags, mode, command, reserved bytes,
    /// non-finite values, a host time not after the last accepted one, or
    /// a cue engage to a controller without a washout.
    pub malformed: u32,
    /// A wrong or missing authentication tag (a wrong key, a changed byte).
    pub bad_mac: u32,
    /// Another protocol version.
    pub wrong_version: u32,
    /// A setpoint of no current session (none started, or an earlier one),
    /// or a session start refused (its nonce seen before, or the platform
    /// engaged or holding).
    pub bad_session: u32,
    /// The sequence number of the last accepted setpoint again.
    pub duplicate: u32,
    /// A sequence number older than the last accepted one.
    pub out_of_order: u32,
    /// Older by the controller's clock than the replay window allows.
    pub stale: u32,
    /// The pose (or the legs' pose) outside the workspace or its margin.
    pub out_of_workspace: u32,
    /// Faster than the shaping limits allow, by more than the tolerance.
    pub too_fast: u32,
    /// An engage refused because the platform is not armed locally.
    pub not_armed: u32,
    /// From an address that is not a configured host (never parsed).
    pub stranger: u32,
}

impl Counters {
    const N: usize = 12;

    fn to_array(self) -> [u32; Self::N] {
        [
            self.accepted,
            self.malformed,
            self.bad_mac,
            self.wrong_version,
            self.bad_session,
            self.duplicate,
            self.out_of_order,
            self.stale,
            self.out_of_workspace,
            self.too_fast,
            self.not_armed,
            self.stranger,
        ]
    }

    fn from_array(a: [u32; Self::N]) -> Self {
        let [
            accepted,
            malformed,
            bad_mac,
            wrong_version,
            bad_session,
            duplicate,
            out_of_order,
            stale,
            out_of_workspace,
            too_fast,
            not_armed,
            stranger,
        ] = a;
        Self {
            accepted,
            malformed,
            bad_mac,
            wrong_version,
            bad_session,
            duplicate,
            out_of_order,
            stale,
            out_of_workspace,
            too_fast,
            not_armed,
            stranger,
        }
    }

    /// All drops and refusals (everything but `accepted`).
    pub fn dropped(&self) -> u64 {
        self.to_array()[1..].iter().map(|&c| u64::from(c)).sum()
    }

    /// The counters' names, in the status's order (the field names, the
    /// names `docs/host-protocol.md` and the example hosts use).
    pub const NAMES: [&'static str; Self::N] = [
        "accepted",
        "malformed",
        "bad_mac",
        "wrong_version",
        "bad_session",
        "duplicate",
        "out_of_order",
        "stale",
        "out_of_workspace",
        "too_fast",
        "not_armed",
        "stranger",
    ];
}

impl core::fmt::Display for Counters {
    /// `accepted N, dropped M (malformed a, bad_mac b, ...)`: every counter
    /// by its name.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let a = self.to_array();
        write!(f, "accepted {}, dropped {} (", a[0], self.dropped())?;
        for (k, (name, n)) in Self::NAMES.iter().zip(a).enumerate().skip(1) {
            let sep = if k == 1 { "" } else { ", " };
            write!(f, "{sep}{name} {n}")?;
        }
        write!(f, ")")
    }
}

/// A status datagram (controller to host).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    /// The current session's id (0 before the first session start).
    pub session_id: u64,
    /// The controller's counter, one more per status (wraps).
    pub sequence: u32,
    /// Sequence number of the last accepted setpoint of the session (`None`
    /// before the first).
    pub last_accepted: Option<u32>,
    /// The controller's clock, us since its start.
    pub controller_time_us: u64,
    /// Phase.
    pub phase: Phase,
    /// The latched fault, if any.
    pub fault: Option<Fault>,
    /// Whether the platform is armed locally (without it, engage is refused
    /// and counted in `counters.not_armed`).
    pub armed: bool,
    /// The receiver's counters.
    pub counters: Counters,
    /// Measured pose `q_hat`, m and rad.
    pub pose: [f64; 6],
    /// Measured leg lengths, m.
    pub legs_m: [f64; 6],
}

/// Why a datagram could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Length not that of its kind's datagram.
    #[error("length {len} bytes, expected {expected}")]
    Length {
        /// Bytes received.
        len: usize,
        /// Bytes expected (0: shorter than the header or an unknown kind).
        expected: usize,
    },
    /// Not this protocol (the first four bytes are not `SPHL`).
    #[error("not a host-protocol datagram (magic)")]
    Magic,
    /// Another protocol version.
    #[error("protocol version {0}, this controller speaks {VERSION}")]
    Version(u16),
    /// The tag is not the key's over the datagram (a wrong key, a changed
    /// byte, a forged datagram).
    #[error("authentication tag mismatch")]
    Mac,
    /// A field holds a value the version does not define.
    #[error("field `{0}` holds an undefined value")]
    Field(&'static str),
    /// A value is NaN or infinite.
    #[error("value {0} is not finite")]
    NonFinite(usize),
}

impl DecodeError {
    /// Count this refusal in `c`.
    pub fn count(&self, c: &mut Counters) {
        let n = match self {
            DecodeError::Version(_) => &mut c.wrong_version,
            DecodeError::Mac => &mut c.bad_mac,
            _ => &mut c.malformed,
        };
        *n = n.wrapping_add(1);
    }
}

fn header(out: &mut [u8], kind: u8) {
    out[0..4].copy_from_slice(&MAGIC);
    out[4..6].copy_from_slice(&VERSION.to_le_bytes());
    out[6] = kind;
    out[7] = 0;
}

fn put_f64s(out: &mut [u8], at: usize, v: &[f64; 6]) {
    for (k, x) in v.iter().enumerate() {
        out[at + 8 * k..at + 8 * k + 8].copy_from_slice(&x.to_le_bytes());
    }
}

fn seal(out: &mut [u8], key: &Key) {
    let n = out.len() - TAG_LEN;
    let tag = key.tag(&out[..n]);
    out[n..].copy_from_slice(&tag);
}

/// Writes `s` as a session-start datagram.
pub fn encode_start(s: &Start, key: &Key, out: &mut [u8; START_LEN]) {
    header(out, KIND_START);
    out[8..16].copy_from_slice(&s.host_nonce.to_le_bytes());
    out[16..24].copy_from_slice(&s.host_time_us.to_le_bytes());
    seal(out, key);
}

/// Writes `a` as a session-acknowledge datagram.
pub fn encode_ack(a: &Ack, key: &Key, out: &mut [u8; ACK_LEN]) {
    header(out, KIND_ACK);
    out[8..16].copy_from_slice(&a.host_nonce.to_le_bytes());
    out[16..24].copy_from_slice(&a.session_id.to_le_bytes());
    out[24..32].copy_from_slice(&a.controller_time_us.to_le_bytes());
    seal(out, key);
}

/// Writes `s` as a setpoint datagram.
pub fn encode_setpoint(s: &Setpoint, key: &Key, out: &mut [u8; SETPOINT_LEN]) {
    header(out, KIND_SETPOINT);
    out[8..16].copy_from_slice(&s.session_id.to_le_bytes());
    out[16..20].copy_from_slice(&s.sequence.to_le_bytes());
    out[20..28].copy_from_slice(&s.host_time_us.to_le_bytes());
    out[28] = s.mode as u8;
    out[29] = s.command as u8;
    out[30..32].fill(0);
    put_f64s(out, 32, &s.values);
    seal(out, key);
}

/// Writes `s` as a status datagram.
pub fn encode_status(s: &Status, key: &Key, out: &mut [u8; STATUS_LEN]) {
    header(out, KIND_STATUS);
    out[8..16].copy_from_slice(&s.session_id.to_le_bytes());
    out[16..20].copy_from_slice(&s.sequence.to_le_bytes());
    out[20..24].copy_from_slice(&s.last_accepted.unwrap_or(0).to_le_bytes());
    out[24..32].copy_from_slice(&s.controller_time_us.to_le_bytes());
    out[32] = s.phase as u8;
    out[33] = s.fault.map_or(0, |f| f as u8);
    out[34] = if s.last_accepted.is_some() {
        STATUS_HAS_LAST
    } else {
        0
    } | if s.armed { STATUS_ARMED } else { 0 };
    out[35] = 0;
    for (k, v) in s.counters.to_array().iter().enumerate() {
        out[36 + 4 * k..40 + 4 * k].copy_from_slice(&v.to_le_bytes());
    }
    put_f64s(out, 84, &s.pose);
    put_f64s(out, 132, &s.legs_m);
    seal(out, key);
}

/// The header's kind after the magic and version checks (nothing else read).
fn kind(bytes: &[u8]) -> Result<u8, DecodeError> {
    if bytes.len() < HEADER_LEN {
        return Err(DecodeError::Length {
            len: bytes.len(),
            expected: 0,
        });
    }
    if bytes[0..4] != MAGIC {
        return Err(DecodeError::Magic);
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != VERSION {
        return Err(DecodeError::Version(version));
    }
    Ok(bytes[6])
}

/// Checks the length, the tag and the flags; the datagram as a fixed-size
/// array.
fn open<'a, const N: usize>(bytes: &'a [u8], key: &Key) -> Result<&'a [u8; N], DecodeError> {
    let b: &[u8; N] = bytes.try_into().map_err(|_| DecodeError::Length {
        len: bytes.len(),
        expected: N,
    })?;
    if !key.verify(&b[..N - TAG_LEN], &b[N - TAG_LEN..]) {
        return Err(DecodeError::Mac);
    }
    if b[7] != 0 {
        return Err(DecodeError::Field("flags"));
    }
    Ok(b)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut x = [0u8; 8];
    x.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(x)
}

fn f64s_at(b: &[u8], at: usize) -> Result<[f64; 6], DecodeError> {
    let mut v = [0.0; 6];
    for (k, x) in v.iter_mut().enumerate() {
        *x = f64::from_bits(u64_at(b, at + 8 * k));
        if !x.is_finite() {
            return Err(DecodeError::NonFinite(k));
        }
    }
    Ok(v)
}

/// Decodes a datagram a controller receives (a session start or a
/// setpoint), authenticated with `key`; never panics on any input.
pub fn decode_from_host(bytes: &[u8], key: &Key) -> Result<FromHost, DecodeError> {
    match kind(bytes)? {
        KIND_START => {
            let b = open::<START_LEN>(bytes, key)?;
            Ok(FromHost::Start(Start {
                host_nonce: u64_at(b, 8),
                host_time_us: u64_at(b, 16),
            }))
        }
        KIND_SETPOINT => decode_setpoint(open::<SETPOINT_LEN>(bytes, key)?).map(FromHost::Setpoint),
        _ => Err(DecodeError::Field("kind")),
    }
}

fn decode_setpoint(b: &[u8; SETPOINT_LEN]) -> Result<Setpoint, DecodeError> {
    let mode = Mode::from_wire(b[28]).ok_or(DecodeError::Field("mode"))?;
    let command = Command::from_wire(b[29]).ok_or(DecodeError::Field("command"))?;
    if b[30] != 0 || b[31] != 0 {
        return Err(DecodeError::Field("reserved"));
    }
    Ok(Setpoint {
        session_id: u64_at(b, 8),
        sequence: u32_at(b, 16),
        host_time_us: u64_at(b, 20),
        mode,
        command,
        values: f64s_at(b, 32)?,
    })
}

/// Decodes a datagram a host receives (an ack or a status), authenticated
/// with `key`; never panics.
pub fn decode_from_controller(bytes: &[u8], key: &Key) -> Result<FromController, DecodeError> {
    match kind(bytes)? {
        KIND_ACK => {
            let b = open::<ACK_LEN>(bytes, key)?;
            Ok(FromController::Ack(Ack {
                host_nonce: u64_at(b, 8),
                session_id: u64_at(b, 16),
                controller_time_us: u64_at(b, 24),
            }))
        }
        KIND_STATUS => decode_status(open::<STATUS_LEN>(bytes, key)?).map(FromController::Status),
        _ => Err(DecodeError::Field("kind")),
    }
}

fn decode_status(b: &[u8; STATUS_LEN]) -> Result<Status, DecodeError> {
    let phase = Phase::from_wire(b[32]).ok_or(DecodeError::Field("phase"))?;
    let fault = match b[33] {
        0 => None,
        f => Some(Fault::from_wire(f).ok_or(DecodeError::Field("fault"))?),
    };
    if b[34] & !(STATUS_HAS_LAST | STATUS_ARMED) != 0 || b[35] != 0 {
        return Err(DecodeError::Field("status flags"));
    }
    Ok(Status {
        session_id: u64_at(b, 8),
        sequence: u32_at(b, 16),
        last_accepted: (b[34] & STATUS_HAS_LAST != 0).then(|| u32_at(b, 20)),
        controller_time_us: u64_at(b, 24),
        phase,
        fault,
        armed: b[34] & STATUS_ARMED != 0,
        counters: Counters::from_array(core::array::from_fn(|k| u32_at(b, 36 + 4 * k))),
        pose: f64s_at(b, 84)?,
        legs_m: f64s_at(b, 132)?,
    })
}

/// Six values as a [`Vector6`].
pub fn vector(v: &[f64; 6]) -> Vector6 {
    Vector6::from_column_slice(v)
}
