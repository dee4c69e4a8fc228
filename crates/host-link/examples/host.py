#!/usr/bin/env python3
"""A minimal host for the platform's host protocol (docs/host-protocol.md),
standard library only: start a session, stream a heave sine at a fixed rate
(or, with --cue-surge, a held surge cue in the cueing mode, which the
controller's washout turns into a tilt), then park, printing the controller's
status. Adapt setpoint_at() to your own motion.

    cargo xtask sim --host 127.0.0.1:7400 --arm &
    python3 crates/host-link/examples/host.py 127.0.0.1:7400 --key configs/host.key --seconds 10

Every datagram ends in the HMAC-SHA-256 tag (32 bytes) of the pre-shared key
over all bytes before it. --unauthenticated uses the published all-zero key of
a controller in the loopback development mode. Exits 0 when the controller
reports idle after the park, 2 on a latched fault, 3 when the controller
refuses to engage because it is not armed locally, 1 on an error.

The host's clock is time.monotonic() (it never jumps), one clock for the start
and every setpoint. A host on a clock that can jump must send a new start after
a jump: the controller drops every datagram dated outside its freshness window
(session.max_age_ms) as stale.
"""
import argparse
import hashlib
import hmac
import math
import os
import socket
import stat
import struct
import sys
import time

MAGIC, VERSION = b"SPHL", 2
SETPOINT_KIND, STATUS_KIND, START_KIND, ACK_KIND = 1, 2, 3, 4
ENGAGE, HOLD, PARK, RESET = 1, 2, 3, 4
POSE, LEGS, CUES = 0, 1, 2
G = 9.80665  # m/s^2: a vehicle at rest feels the specific force (0, 0, G)
PHASES = ["idle", "engaged", "holding", "parking", "fault-holding", "fault-parking", "faulted"]
FAULTS = {0: None, 1: "host lost", 2: "controller", 3: "disarmed"}
COUNTERS = ["accepted", "malformed", "bad_mac", "wrong_version", "bad_session", "duplicate",
            "out_of_order", "stale", "out_of_workspace", "too_fast", "not_armed", "stranger"]
HEADER = struct.Struct("<4sHBB")
START = struct.Struct("<4sHBBQQ")  # 24 bytes, then the tag
ACK = struct.Struct("<4sHBBQQQ")  # 32 bytes, then the tag
SETPOINT = struct.Struct("<4sHBBQIQBBH6d")  # 80 bytes, then the tag
STATUS = struct.Struct("<4sHBBQIIQBBBB12I6d6d")  # 180 bytes, then the tag
TAG_LEN, KEY_LEN = 32, 32


def load_key(path):
    """The key file's 32 bytes; refused when it is a symbolic link, another
    user owns it, or its group or others can access it."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError as e:
        if os.path.islink(path):
            sys.exit(f"host key {path}: a symbolic link; name the key file itself")
        sys.exit(f"host key {path}: {e.strerror}")
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            sys.exit(f"host key {path}: not a regular file")
        if st.st_uid != os.geteuid():
            sys.exit(f"host key {path}: owned by uid {st.st_uid}, not by this user (uid {os.geteuid()})")
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o077:
            sys.exit(f"host key {path}: mode {mode:03o} gives its group or others access; chmod 600 {path}")
        key = f.read(KEY_LEN + 1)
    if len(key) != KEY_LEN:
        sys.exit(f"host key {path}: {len(key)} bytes, expected exactly {KEY_LEN} raw bytes")
    return key


def seal(key, body):
    return body + hmac.new(key, body, hashlib.sha256).digest()


def opened(key, data, layout, kind):
    """The fields of an authentic datagram of `kind`, or None."""
    if len(data) != layout.size + TAG_LEN:
        return None
    body, tag = data[:-TAG_LEN], data[-TAG_LEN:]
    if not hmac.compare_digest(hmac.new(key, body, hashlib.sha256).digest(), tag):
        return None
    f = layout.unpack(body)
    if f[0] != MAGIC or f[1] != VERSION or f[2] != kind or f[3] != 0:
        return None
    return f


def status(key, data):
    """The status datagram as a dict, or None if it is not an authentic one."""
    f = opened(key, data, STATUS, STATUS_KIND)
    if f is None:
        return None
    return {
        "session_id": f[4],
        "sequence": f[5],
        "last_accepted": f[6] if f[10] & 1 else None,
        "time_s": f[7] * 1e-6,
        "phase": PHASES[f[8]] if f[8] < len(PHASES) else f[8],
        "fault": FAULTS.get(f[9], f[9]),
        "armed": bool(f[10] & 2),
        "counters": dict(zip(COUNTERS, f[12:24])),
        "pose": f[24:30],
        "legs_m": f[30:36],
    }


def start_session(sock, dest, key, clock_us):
    """Session start (a new nonce every 200 ms, at most 5 s): the session id."""
    for _ in range(25):
        nonce = struct.unpack("<Q", os.urandom(8))[0]
        sock.sendto(seal(key, START.pack(MAGIC, VERSION, START_KIND, 0, nonce, clock_us())), dest)
        until = time.monotonic() + 0.2
        while time.monotonic() < until:
            try:
                f = opened(key, sock.recv(512), ACK, ACK_KIND)
            except BlockingIOError:
                time.sleep(0.001)
                continue
            if f is not None and f[4] == nonce:
                return f[5]
    sys.exit(f"no session ack from {dest[0]}:{dest[1]} within 5 s "
             "(is it running, with the same key, and is this host in its udp.hosts?)")


def setpoint(key, session_id, seq, t_us, command, values, mode=POSE):
    body = SETPOINT.pack(MAGIC, VERSION, SETPOINT_KIND, 0, session_id, seq & 0xFFFFFFFF, t_us,
                         mode, command, 0, *values)
    return seal(key, body)


def setpoint_at(args, t):
    """The mode and values to send at t seconds: your motion goes here. A pose
    (POSE), or the vehicle's specific force (m/s^2) and angular rate (rad/s)
    in the vehicle frame (CUES)."""
    if args.cue_surge is not None:
        return CUES, (args.cue_surge, 0.0, G, 0.0, 0.0, 0.0)
    z = args.centre_z + args.amplitude * math.sin(2 * math.pi * args.frequency * t)
    return POSE, (0.0, 0.0, z, 0.0, 0.0, 0.0)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("controller", help="IP:PORT of the controller")
    auth = p.add_mutually_exclusive_group(required=True)
    auth.add_argument("--key", help="the pre-shared key file (32 raw bytes, mode 600)")
    auth.add_argument("--unauthenticated", action="store_true",
                      help="the all-zero key of a loopback development controller")
    p.add_argument("--rate", type=float, default=100.0, help="setpoints per second")
    p.add_argument("--seconds", type=float, default=10.0, help="sine duration before the park")
    p.add_argument("--amplitude", type=float, default=0.05, help="heave amplitude, m")
    p.add_argument("--frequency", type=float, default=0.5, help="Hz")
    p.add_argument("--centre-z", type=float, default=1.17, help="heave centre, m")
    p.add_argument("--cue-surge", type=float, default=None,
                   help="cueing mode: the vehicle's surge specific force, m/s^2, held at 1 g")
    args = p.parse_args()
    key = bytes(KEY_LEN) if args.unauthenticated else load_key(args.key)
    host, port = args.controller.rsplit(":", 1)
    dest = (host, int(port))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    t0 = time.monotonic()
    clock_us = lambda: int((time.monotonic() - t0) * 1e6)
    session_id = start_session(sock, dest, key, clock_us)
    print(f"session {session_id:#x} started")
    dt, start, last, seq = 1.0 / args.rate, time.monotonic(), None, 0
    t_us0 = clock_us()
    while True:
        t = seq * dt
        park = t > args.seconds
        mode, values = setpoint_at(args, min(t, args.seconds))
        sock.sendto(setpoint(key, session_id, seq, t_us0 + int(t * 1e6), PARK if park else ENGAGE,
                             values, mode), dest)
        seq += 1
        while True:
            try:
                s = status(key, sock.recv(512))
            except BlockingIOError:
                break
            if s is not None and s["session_id"] == session_id:
                last = s
        if last is not None:
            if not last["armed"] and last["counters"]["not_armed"] > 0 and last["phase"] == "idle":
                print("engage refused: the platform is not armed locally "
                      "(the rig's arm input; `cargo xtask sim --host --arm`)")
                return 3
            if park and last["phase"] == "idle":
                print("parked; dropped by the controller:", last["counters"])
                return 0
            if last["fault"] is not None:
                print("controller fault:", last["fault"], "phase", last["phase"])
                return 2
        if t > args.seconds + 60:
            print("the controller did not park within 60 s", file=sys.stderr)
            return 1
        time.sleep(max(0.0, start + t + dt - time.monotonic()))


if __name__ == "__main__":
    sys.exit(main())
