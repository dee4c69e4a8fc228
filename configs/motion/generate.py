#!/usr/bin/env python3
"""Writes the example trajectory files of configs/motion/ from documented
synthetic profiles (standard library only, deterministic). Absolute poses around
the home pose of configs/geometry.toml (z = 1.17 m). See docs/motion.md.

    python3 configs/motion/generate.py
"""
import math
import os
import random
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from synthetic import smoothstep, write_csv  # noqa: E402

HOME_Z = 1.17


# A pose file's columns, the attitude in degrees or in radians.
POSE_DEG = ["time_s", "x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "yaw_deg"]
POSE_RAD = ["time_s", "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"]


def write(name, header, rows, comment):
    write_csv(name, header, rows, comment, ", ")


def braking_lane_change():
    # 50 Hz, 10 s. Braking at t = 1..2.5 s: surge cue x -> -0.06 m, pitch nose down
    # 3 deg (tilt coordination), released 5..6 s. Lane change 3..7 s: sway y one
    # full cosine period of 0.08 m amplitude, roll following at 2 deg.
    rows = []
    for k in range(501):
        t = k * 0.02
        brake = smoothstep((t - 1.0) / 1.5) - smoothstep((t - 5.0) / 1.0)
        lane = 0.5 * (1 - math.cos(2 * math.pi * (t - 3.0) / 4.0)) if 3.0 <= t <= 7.0 else 0.0
        side = math.sin(2 * math.pi * (t - 3.0) / 4.0) if 3.0 <= t <= 7.0 else 0.0
        rows.append([t, -0.06 * brake, 0.08 * lane, HOME_Z, 2.0 * side, -3.0 * brake, 0.0])
    write("braking-lane-change.csv", POSE_DEG, rows,
          "Braking then lane change (synthetic, configs/motion/generate.py): 50 Hz, 10 s.\n"
          "Braking 1-2.5 s: x to -0.06 m, pitch -3 deg; released 5-6 s. Lane change 3-7 s:\n"
          "y one cosine period, 0.08 m peak, roll 2 deg. Quintic smoothstep ramps (C2).")


def ship_seaway():
    # 20 Hz nominal with +-20 % timestamp jitter (irregular, seeded), 60 s, faded in
    # and out over 5 s. Heave 0.06 + 0.03 m at 0.11 / 0.17 Hz, roll 4 deg at
    # 0.08 Hz, pitch 1.5 deg at 0.13 Hz, yaw 1 deg at 0.05 Hz (radians in the file).
    rng = random.Random(12)
    rows, t = [], 0.0
    while t <= 60.0:
        fade = smoothstep(t / 5.0) * smoothstep((60.0 - t) / 5.0)
        z = 0.06 * math.sin(2 * math.pi * 0.11 * t) + 0.03 * math.sin(2 * math.pi * 0.17 * t + 1.0)
        roll = math.radians(4.0) * math.sin(2 * math.pi * 0.08 * t)
        pitch = math.radians(1.5) * math.sin(2 * math.pi * 0.13 * t + 0.5)
        yaw = math.radians(1.0) * math.sin(2 * math.pi * 0.05 * t)
        rows.append([t, 0.0, 0.0, HOME_Z + fade * z, fade * roll, fade * pitch, fade * yaw])
        t += 0.05 * (1.0 + 0.4 * (rng.random() - 0.5))
    write("ship-seaway.csv", POSE_RAD, rows,
          "A ship in a seaway (synthetic, configs/motion/generate.py): irregular timestamps\n"
          "(20 Hz +-20 %), 60 s, 5 s fade in/out. Heave 0.06 m @ 0.11 Hz + 0.03 m @ 0.17 Hz,\n"
          "roll 4 deg @ 0.08 Hz, pitch 1.5 deg @ 0.13 Hz, yaw 1 deg @ 0.05 Hz.")


def random_test_signal():
    # 100 Hz, 20 s: per axis a sum of 16 sines of equal amplitude at frequencies
    # uniform in 0.1..2 Hz, random phases (seed 7), scaled to an RMS of 15 mm
    # (translations) and 1 deg (rotations), faded over 2 s at both ends.
    rng = random.Random(7)
    comps = [[(rng.uniform(0.1, 2.0), rng.uniform(0, 2 * math.pi)) for _ in range(16)] for _ in range(6)]
    rms = [0.015, 0.015, 0.015, math.radians(1.0), math.radians(1.0), math.radians(1.0)]
    amp = [r * math.sqrt(2.0 / 16) for r in rms]
    rows = []
    for k in range(2001):
        t = k * 0.01
        fade = smoothstep(t / 2.0) * smoothstep((20.0 - t) / 2.0)
        q = [fade * amp[i] * sum(math.sin(2 * math.pi * f * t + p) for f, p in comps[i]) for i in range(6)]
        rows.append([t, q[0], q[1], HOME_Z + q[2], math.degrees(q[3]), math.degrees(q[4]), math.degrees(q[5])])
    write("random-test-signal.csv", POSE_DEG, rows,
          "Band-limited random test signal (synthetic, configs/motion/generate.py): 100 Hz, 20 s,\n"
          "per axis 16 sines uniform in 0.1-2 Hz, random phases (seed 7), RMS 15 mm / 1 deg,\n"
          "2 s fades.")


def chirp():
    # 100 Hz, 30 s: every axis at once, one logarithmic sweep 0.2 -> 3 Hz
    # (phase 2 pi f0 L (r^(t/L) - 1) / ln r, r = 15), axes a quarter period
    # apart, 10 mm (x, y), 8 mm (z), 0.8 / 0.8 / 0.5 deg, faded over 2 s.
    f0, f1, dur = 0.2, 3.0, 30.0
    lnr = math.log(f1 / f0)
    amp = [0.010, 0.010, 0.008, 0.8, 0.8, 0.5]
    rows = []
    for k in range(3001):
        t = k * 0.01
        fade = smoothstep(t / 2.0) * smoothstep((dur - t) / 2.0)
        ph = 2 * math.pi * f0 * dur * (math.exp(lnr * t / dur) - 1.0) / lnr
        q = [fade * amp[i] * math.sin(ph + i * math.pi / 2) for i in range(6)]
        rows.append([t, q[0], q[1], HOME_Z + q[2], q[3], q[4], q[5]])
    write("chirp.csv", POSE_DEG, rows,
          "Six-axis chirp (synthetic, configs/motion/generate.py): 100 Hz, 30 s, one logarithmic\n"
          "sweep 0.2 -> 3 Hz on every axis (a quarter period apart), 10 / 10 / 8 mm,\n"
          "0.8 / 0.8 / 0.5 deg, 2 s fades.")


if __name__ == "__main__":
    braking_lane_change()
    ship_seaway()
    random_test_signal()
    chirp()
