//! The UDP transport (feature `std`): a socket, bound to loopback unless the
//! config allows an interface, drained by a receive thread of its own, and
//! the control step's [`UdpLink::poll`] that hands the authentic datagrams
//! to a [`Session`], answers a session start with its ack, and sends status
//! to the host of the last authentic, fresh datagram only.
//!
//! Why a thread: a flood (from any source, or with bad tags from a host's
//! own address) must never push the genuine setpoints out of the kernel's
//! receive queue. The thread reads every datagram as it arrives (blocking
//! reads, at normal priority, never the control loop's real-time one): a
//! datagram from an address that is not a configured host is dropped
//! unread, counted and noted in [`Strangers`]; one that fails the tag or
//! the layout is counted; only an authentic one is put in a fixed mailbox
//! ([`MAILBOX`] datagrams; when full, the oldest goes). A recorded
//! authentic datagram replayed at any rate must not take a genuine
//! setpoint's place either: the thread lets in only setpoints of the
//! session ids the last poll named, each newer by sequence than the last of
//! its id let in, and keeps session starts apart from the setpoints, each
//! nonce once and none the session already took ([`Admission`]). So the
//! queue's
//! length is set by the thread's speed (about a microsecond per datagram),
//! not by the control period, and a period's work is the mailbox: at most
//! [`MAILBOX`] authentic datagrams, whatever the flood. A socket connected
//! to one host would let the kernel drop strangers, but `udp.hosts` may name
//! several hosts, or any port of one, and a forged source or a bad-tag flood
//! from a host's own address passes any address filter. The receive buffer
//! is asked for [`RECEIVE_BUFFER_BYTES`] (the kernel caps it at
//! `net.core.rmem_max`): it covers the thread's scheduling gaps. Fixed
//! buffers: nothing is allocated per datagram.

use std::io::ErrorKind;
use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::codec::{
    ACK_LEN, Counters, FromHost, Key, MAX_LEN, STATUS_LEN, Setpoint, Status, decode_from_host,
    encode_ack, encode_status,
};
use crate::session::{Dropped, NONCES, Received, Session};
use crate::sys;

/// At most this many authentic datagrams wait between two
/// [`UdpLink::poll`]s (when full, the oldest is overwritten and counted in
/// [`Polled::overwritten`]): a host at 6.4 kHz on a 10 ms period fits.
pub const MAILBOX: usize = 64;

/// The socket's receive buffer asked of the kernel, bytes (`SO_RCVBUF`; the
/// kernel caps it at `net.core.rmem_max`, [`UdpLink::receive_buffer_bytes`]
/// says what it granted).
pub const RECEIVE_BUFFER_BYTES: usize = 4 << 20;

/// How often the receive thread looks whether its link was dropped.
const STOP_CHECK: Duration = Duration::from_millis(20);

/// Why the link failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The address is not loopback and not among the allowed interfaces.
    #[error(
        "{addr}: not a loopback address; add its IP to `udp.allowed_interfaces` in the host config to listen on it"
    )]
    NotAllowed {
        /// The address refused.
        addr: SocketAddr,
    },
    /// The unauthenticated development mode on a non-loopback address.
    #[error(
        "{addr}: the unauthenticated mode (auth.mode = \"none\") is for loopback only; give the host link a key file (auth.mode = \"hmac-sha256\", auth.key_file)"
    )]
    Unauthenticated {
        /// The address refused (the bind address or a host's).
        addr: SocketAddr,
    },
    /// No host address configured.
    #[error("no host address: `udp.hosts` must name at least one")]
    NoHosts,
    /// The socket failed.
    #[error("UDP socket {addr}: {source}")]
    Io {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
}

/// What one [`UdpLink::poll`] took: the datagrams the receive thread read
/// since the last poll.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Polled {
    /// Datagrams read.
    pub received: usize,
    /// Of those, setpoints accepted by the session.
    pub accepted: usize,
    /// Of those, session starts accepted (and acknowledged).
    pub started: usize,
    /// Of those, from addresses that are not configured hosts (unread).
    pub strangers: usize,
    /// Of those, authentic datagrams overwritten in the full mailbox (or
    /// start slots) before the poll (never a stranger's or a bad tag's:
    /// only authentic datagrams enter them).
    pub overwritten: usize,
}

/// How many stranger sources are remembered for the log.
const STRANGER_SLOTS: usize = 16;
/// At most one stranger report per this many seconds.
pub const STRANGER_REPORT_INTERVAL_S: f64 = 1.0;

/// One line for the log: datagrams dropped from a source that is not a
/// configured host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StrangerReport {
    /// The source; `None`: sources beyond the table (not listed one by one).
    pub source: Option<SocketAddr>,
    /// Datagrams dropped from it so far.
    pub count: u32,
}

/// The sources of refused datagrams, each to be logged once (a fixed table:
/// no allocation; sources beyond it are counted together).
#[derive(Debug, Clone, Default)]
pub struct Strangers {
    seen: [Option<(SocketAddr, u32, bool)>; STRANGER_SLOTS],
    overflow: (u32, bool),
    last_report_s: Option<f64>,
}

impl Strangers {
    fn note(&mut self, from: SocketAddr) {
        for slot in &mut self.seen {
            match slot {
                Some((a, n, _)) if *a == from => {
                    *n = n.saturating_add(1);
                    return;
                }
                None => {
                    *slot = Some((from, 1, false));
                    return;
                }
                _ => {}
            }
        }
        self.overflow.0 = self.overflow.0.saturating_add(1);
    }

    /// The next source not yet reported, at most one per
    /// [`STRANGER_REPORT_INTERVAL_S`] of `now_s`: for the owner to log,
    /// off the control step. Each source is reported once.
    pub fn take_report(&mut self, now_s: f64) -> Option<StrangerReport> {
        if self
            .last_report_s
            .is_some_and(|t| now_s - t < STRANGER_REPORT_INTERVAL_S)
        {
            return None;
        }
        let report = if let Some((a, n, done)) = self.seen.iter_mut().flatten().find(|s| !s.2) {
            *done = true;
            StrangerReport {
                source: Some(*a),
                count: *n,
            }
        } else if self.overflow.0 > 0 && !self.overflow.1 {
            self.overflow.1 = true;
            StrangerReport {
                source: None,
                count: self.overflow.0,
            }
        } else {
            return None;
        };
        self.last_report_s = Some(now_s);
        Some(report)
    }
}

/// One authentic datagram in the mailbox.
#[derive(Debug, Clone, Copy)]
struct Slot {
    bytes: [u8; MAX_LEN],
    len: usize,
    from: SocketAddr,
}

const EMPTY: Slot = Slot {
    bytes: [0; MAX_LEN],
    len: 0,
    from: SocketAddr::new(IpAddr::V4(std::net::Ipv4Addr::UNSPECIFIED), 0),
};

/// Which authentic datagrams the receive thread lets in: setpoints of the
/// session ids the last poll named (the live session's and a pending
/// start's), each only when newer by sequence than the last of its id let
/// in; session starts whose nonce is not among those the session took.
/// The session would drop every one kept out (as of no session, duplicate
/// or out of order, a replayed start) and the thread counts it the same;
/// so a replay flood of recorded datagrams never crowds out a genuine
/// setpoint or start.
#[derive(Debug, Clone, Copy, Default)]
struct Admission {
    /// The ids (0: none); `None` before the first poll: all are let in.
    ids: Option<[u64; 2]>,
    /// The newest sequence let in, per id.
    newest: [Option<u32>; 2],
    /// The session's start nonces, as the last poll saw them.
    nonces: [Option<u64>; NONCES],
}

impl Admission {
    /// The ids to let in from now on (the newest sequence kept per id),
    /// and the start nonces `session` took.
    fn name(&mut self, live: u64, pending: Option<u64>, nonces: &[Option<u64>; NONCES]) {
        self.nonces = *nonces;
        let ids = [live, pending.unwrap_or(0)];
        let old = *self;
        for (k, &id) in ids.iter().enumerate() {
            let before = old
                .ids
                .and_then(|o| o.iter().position(|&i| i != 0 && i == id));
            self.newest[k] = before.and_then(|j| old.newest[j]);
        }
        self.ids = Some(ids);
    }

    /// Whether `s` enters the mailbox; if not, counted in `c`.
    fn admit(&mut self, s: &Setpoint, c: &mut Counters) -> bool {
        let Some(ids) = self.ids else {
            return true;
        };
        let Some(k) = ids.iter().position(|&i| i != 0 && i == s.session_id) else {
            c.bad_session = c.bad_session.wrapping_add(1);
            return false;
        };
        if let Some(last) = self.newest[k] {
            let n = match s.sequence.wrapping_sub(last) as i32 {
                0 => &mut c.duplicate,
                d if d < 0 => &mut c.out_of_order,
                _ => {
                    self.newest[k] = Some(s.sequence);
                    return true;
                }
            };
            *n = n.wrapping_add(1);
            return false;
        }
        self.newest[k] = Some(s.sequence);
        true
    }
}

/// At most this many session starts of distinct nonces wait between two
/// polls (a host retries a start every 200 ms; more in one period is a
/// flood: the oldest goes).
const START_SLOTS: usize = 4;

/// What the receive thread hands over (under the mutex): the mailbox ring,
/// the session starts, the counts since the last poll, the stranger table,
/// a socket failure.
#[derive(Debug)]
struct Inbox {
    ring: [Slot; MAILBOX],
    head: usize,
    len: usize,
    /// The session starts since the last poll, apart from the setpoints,
    /// each nonce once, none the session took before (those are replays,
    /// counted as refused), in arrival order (`starts` of them).
    start: [(u64, Slot); START_SLOTS],
    starts: usize,
    admission: Admission,
    received: usize,
    strangers_read: usize,
    overwritten: usize,
    refused: Counters,
    strangers: Strangers,
    failed: Option<std::io::Error>,
}

impl Inbox {
    /// Nothing received yet, nobody admitted.
    fn empty() -> Self {
        Self {
            ring: [EMPTY; MAILBOX],
            head: 0,
            len: 0,
            start: [(0, EMPTY); START_SLOTS],
            starts: 0,
            admission: Admission::default(),
            received: 0,
            strangers_read: 0,
            overwritten: 0,
            refused: Counters::default(),
            strangers: Strangers::default(),
            failed: None,
        }
    }

    /// Take an authentic datagram, `msg` decoded from `bytes`.
    fn take(&mut self, msg: &FromHost, bytes: &[u8], from: SocketAddr) {
        match msg {
            FromHost::Setpoint(s) => {
                if self.admission.admit(s, &mut self.refused) {
                    self.push(bytes, from);
                }
            }
            FromHost::Start(st) => {
                let held = &self.start[..self.starts];
                let n = st.host_nonce;
                if self.admission.nonces.contains(&Some(n)) || held.iter().any(|s| s.0 == n) {
                    self.refused.bad_session = self.refused.bad_session.wrapping_add(1);
                    return;
                }
                if self.starts == START_SLOTS {
                    self.start.rotate_left(1);
                    self.starts -= 1;
                    self.overwritten += 1;
                }
                self.start[self.starts] = (n, slot(bytes, from));
                self.starts += 1;
            }
        }
    }

    fn push(&mut self, bytes: &[u8], from: SocketAddr) {
        if self.len == MAILBOX {
            self.head = (self.head + 1) % MAILBOX;
            self.len -= 1;
            self.overwritten += 1;
        }
        self.ring[(self.head + self.len) % MAILBOX] = slot(bytes, from);
        self.len += 1;
    }
}

fn slot(bytes: &[u8], from: SocketAddr) -> Slot {
    let mut s = EMPTY;
    s.bytes[..bytes.len()].copy_from_slice(bytes);
    s.len = bytes.len();
    s.from = from;
    s
}

#[derive(Debug)]
struct Shared {
    inbox: Mutex<Inbox>,
    stop: AtomicBool,
}

impl Shared {
    /// The inbox (a panic elsewhere never poisons the link: its data stays
    /// consistent, every update is a few assignments).
    fn inbox(&self) -> MutexGuard<'_, Inbox> {
        self.inbox.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The controller's UDP endpoint.
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    addr: SocketAddr,
    receive_buffer_bytes: usize,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    peer: Option<SocketAddr>,
    overwritten: u64,
    batch: Box<[Slot; MAILBOX + START_SLOTS]>,
    tx: [u8; STATUS_LEN],
    ack: [u8; ACK_LEN],
}

impl UdpLink {
    /// Bind `addr`, reading datagrams from `hosts` only (port 0: any port of
    /// that IP), and start the receive thread. A non-loopback address is
    /// refused unless its IP is in `allowed` (the config's
    /// `udp.allowed_interfaces`); with [`Key::unauthenticated`], the address
    /// and every host must be loopback. `key` is the session's: the thread
    /// passes on only datagrams that carry its tag.
    pub fn bind(
        addr: SocketAddr,
        allowed: &[IpAddr],
        hosts: &[SocketAddr],
        key: &Key,
    ) -> Result<Self, LinkError> {
        if !addr.ip().is_loopback() && !allowed.contains(&addr.ip()) {
            return Err(LinkError::NotAllowed { addr });
        }
        if hosts.is_empty() {
            return Err(LinkError::NoHosts);
        }
        let far = std::iter::once(&addr)
            .chain(hosts)
            .find(|a| !a.ip().is_loopback());
        if let (false, Some(&a)) = (key.authenticates(), far) {
            return Err(LinkError::Unauthenticated { addr: a });
        }
        let io = |source| LinkError::Io { addr, source };
        let socket = UdpSocket::bind(addr).map_err(io)?;
        let receive_buffer_bytes =
            sys::set_receive_buffer(&socket, RECEIVE_BUFFER_BYTES).map_err(io)?;
        socket.set_read_timeout(Some(STOP_CHECK)).map_err(io)?;
        let addr = socket.local_addr().map_err(io)?;
        let shared = Arc::new(Shared {
            inbox: Mutex::new(Inbox::empty()),
            stop: AtomicBool::new(false),
        });
        let reader = Reader {
            socket: socket.try_clone().map_err(io)?,
            key: key.clone(),
            hosts: hosts.to_vec(),
            shared: shared.clone(),
        };
        let thread = std::thread::Builder::new()
            .name("host-link-rx".into())
            .spawn(move || reader.run())
            .map_err(io)?;
        Ok(Self {
            socket,
            addr,
            receive_buffer_bytes,
            shared,
            thread: Some(thread),
            peer: None,
            overwritten: 0,
            batch: Box::new([EMPTY; MAILBOX + START_SLOTS]),
            tx: [0; STATUS_LEN],
            ack: [0; ACK_LEN],
        })
    }

    /// The next stranger source not yet reported, at most one report per
    /// [`STRANGER_REPORT_INTERVAL_S`] of `now_s` (see
    /// [`Strangers::take_report`]): for the owner to log off the control step.
    pub fn take_stranger_report(&mut self, now_s: f64) -> Option<StrangerReport> {
        self.shared.inbox().strangers.take_report(now_s)
    }

    /// The bound address (the port the OS chose for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The socket's receive buffer the kernel granted, bytes (what
    /// `getsockopt(SO_RCVBUF)` reports: twice the usable size on Linux).
    pub fn receive_buffer_bytes(&self) -> usize {
        self.receive_buffer_bytes
    }

    /// Authentic datagrams overwritten in the full mailbox since the bind.
    pub fn overwritten(&self) -> u64 {
        self.overwritten
    }

    /// The sender of the last authentic, fresh datagram (where status goes).
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Hand the authentic datagrams the receive thread collected since the
    /// last poll (at most [`MAILBOX`]) to `session` at `now_s`, with the
    /// counts of what the thread refused (strangers, malformed, bad tag,
    /// wrong version). Never waits for a datagram; the mutex is held for a
    /// copy of the mailbox only.
    pub fn poll(&mut self, session: &mut Session, now_s: f64) -> Result<Polled, LinkError> {
        let (n, mut p, starts) = self.take_inbox(session)?;
        self.overwritten += p.overwritten as u64;
        // The setpoints, then the starts: a park and a new session's start
        // in one period end the old session before the new one waits.
        for k in 0..n + starts {
            let Slot { bytes, len, from } = self.batch[k];
            match session.receive(&bytes[..len], now_s) {
                Ok(Received::Setpoint(_)) => {
                    p.accepted += 1;
                    self.peer = Some(from);
                }
                // Authentic and fresh: the host hears why.
                Err(Dropped::NotArmed) => self.peer = Some(from),
                // The ack goes to the start's sender; the status follows
                // once the new session's first setpoint came.
                Ok(Received::Started(ack)) => {
                    p.started += 1;
                    // Let the new session's setpoints in before the host
                    // can hear the ack.
                    self.shared.inbox().admission.name(
                        session.session_id(),
                        Some(ack.session_id),
                        session.start_nonces(),
                    );
                    encode_ack(&ack, session.key(), &mut self.ack);
                    self.send(from, true)?;
                }
                Err(_) => {}
            }
        }
        Ok(p)
    }

    /// Copy the mailbox (`n` setpoints, then `starts` starts) into the
    /// batch under the mutex, naming `session`'s ids to the admission, and
    /// take the counts since the last poll; a socket failure of the thread
    /// is the error.
    fn take_inbox(&mut self, session: &mut Session) -> Result<(usize, Polled, usize), LinkError> {
        let mut inbox = self.shared.inbox();
        if let Some(source) = inbox.failed.take() {
            return Err(LinkError::Io {
                addr: self.addr,
                source,
            });
        }
        inbox.admission.name(
            session.session_id(),
            session.pending_session_id(),
            session.start_nonces(),
        );
        let n = inbox.len;
        for k in 0..n {
            self.batch[k] = inbox.ring[(inbox.head + k) % MAILBOX];
        }
        let starts = inbox.starts;
        for k in 0..starts {
            self.batch[n + k] = inbox.start[k].1;
        }
        inbox.starts = 0;
        let p = Polled {
            received: inbox.received,
            strangers: inbox.strangers_read,
            overwritten: inbox.overwritten,
            ..Polled::default()
        };
        session.count_refused(&inbox.refused);
        inbox.refused = Counters::default();
        inbox.head = 0;
        inbox.len = 0;
        inbox.received = 0;
        inbox.strangers_read = 0;
        inbox.overwritten = 0;
        Ok((n, p, starts))
    }

    /// Send the ack (`ack`) or the status buffer to `to`; `Ok(false)` when
    /// the send would block or the host's port is closed.
    fn send(&mut self, to: SocketAddr, ack: bool) -> Result<bool, LinkError> {
        let bytes: &[u8] = if ack { &self.ack } else { &self.tx };
        match self.socket.send_to(bytes, to) {
            Ok(_) => Ok(true),
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::ConnectionRefused
                ) =>
            {
                Ok(false)
            }
            Err(source) => Err(LinkError::Io {
                addr: self.addr,
                source,
            }),
        }
    }

    /// Send `status`, sealed with `key` (the session's), to the peer;
    /// `Ok(false)` when there is none yet or the send would block (the next
    /// status follows at the configured rate).
    pub fn send_status(&mut self, status: &Status, key: &Key) -> Result<bool, LinkError> {
        let Some(peer) = self.peer else {
            return Ok(false);
        };
        encode_status(status, key, &mut self.tx);
        self.send(peer, false)
    }
}

impl Drop for UdpLink {
    /// Stop the receive thread (it sees the flag within [`STOP_CHECK`]).
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The receive thread's part: its handle on the socket, the key and hosts
/// it filters by, the inbox it fills.
struct Reader {
    socket: UdpSocket,
    key: Key,
    hosts: Vec<SocketAddr>,
    shared: Arc<Shared>,
}

impl Reader {
    fn is_host(&self, from: SocketAddr) -> bool {
        self.hosts
            .iter()
            .any(|h| h.ip() == from.ip() && (h.port() == 0 || h.port() == from.port()))
    }

    /// Read until the link is dropped or the socket fails: each datagram
    /// filtered (address, then layout and tag), the authentic ones to the
    /// mailbox. A datagram longer than any of the protocol's is read
    /// truncated and refused as malformed by its length.
    fn run(self) {
        // Never the control loop's real-time priority (a thread inherits
        // its creator's): a flood must not take the loop's CPU.
        let _ = sys::normal_priority();
        let mut rx = [0u8; MAX_LEN + 1];
        while !self.shared.stop.load(Ordering::Relaxed) {
            let (n, from) = match self.socket.recv_from(&mut rx) {
                Ok(got) => got,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    continue;
                }
                // A previous status to a closed port (ICMP) surfaces here on
                // some systems: not this datagram's fault, keep reading.
                Err(e) if e.kind() == ErrorKind::ConnectionReset => continue,
                Err(e) => {
                    self.shared.inbox().failed = Some(e);
                    return;
                }
            };
            let bytes = &rx[..n.min(rx.len())];
            let verdict = if !self.is_host(from) {
                None
            } else {
                Some(decode_from_host(bytes, &self.key))
            };
            let mut inbox = self.shared.inbox();
            inbox.received += 1;
            match verdict {
                None => {
                    inbox.strangers_read += 1;
                    inbox.refused.stranger = inbox.refused.stranger.wrapping_add(1);
                    inbox.strangers.note(from);
                }
                Some(Ok(msg)) => inbox.take(&msg, bytes, from),
                Some(Err(e)) => e.count(&mut inbox.refused),
            }
        }
    }
}
