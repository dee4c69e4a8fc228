#!/usr/bin/env python3
"""Writes the vehicle cue recordings of configs/cueing/ from documented
synthetic profiles (standard library only, deterministic): what a vehicle's
occupant feels at the head, the specific force f = R^T (a + g z) and the body
rates, in the vehicle frame (x forward, y left, z up; at rest fz = +1 g). The
washout (crates/washout, docs/washout.md) turns them into platform motion.

    python3 configs/cueing/generate.py
"""
import math
import os
import random
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from synthetic import smoothstep, write_csv  # noqa: E402

G = 9.80665
RATE_HZ = 100.0


def pulse(t, t0, rise, t1, fall):
    """0 -> 1 over [t0, t0 + rise], back to 0 over [t1, t1 + fall] (C2)."""
    return smoothstep((t - t0) / rise) - smoothstep((t - t1) / fall)


def specific_force(a, roll, pitch):
    """f = R^T (a + g z) for R = Ry(pitch) Rx(roll) (yaw does not enter)."""
    ax, ay, az = a[0], a[1], a[2] + G
    cp, sp, cr, sr = math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    # Ry^T then Rx^T.
    x1, z1 = cp * ax - sp * az, sp * ax + cp * az
    y1 = ay
    return [x1, cr * y1 + sr * z1, -sr * y1 + cr * z1]


def write(name, rows, comment):
    header = ["time_s", "fx_mps2", "fy_mps2", "fz_mps2", "wx_deg_s", "wy_deg_s", "wz_deg_s"]
    write_csv(name, header, rows, comment, ",")


def car_braking_lane_change():
    # 100 Hz, 16 s, a car at 20 m/s. Braking 2-5 s at 6 m/s^2 (0.4 s C2 ramps),
    # the body pitching nose down 0.3 deg per m/s^2 (positive pitch is nose down
    # with y left); lane change 8-11 s: lateral acceleration one sine period of
    # 2.5 m/s^2 (3.6 m of lateral travel), body roll 0.5 deg per m/s^2 outwards,
    # yaw rate a_y / v. Road texture: fz +-0.15 m/s^2 at 11 Hz and 17 Hz.
    rows, v = [], 20.0
    n = int(16.0 * RATE_HZ)
    prev_pitch = prev_roll = 0.0
    for k in range(n + 1):
        t = k / RATE_HZ
        ax = -6.0 * pulse(t, 2.0, 0.4, 4.6, 0.4)
        ay = 2.5 * math.sin(2 * math.pi * (t - 8.0) / 3.0) if 8.0 <= t <= 11.0 else 0.0
        az = 0.1 * math.sin(2 * math.pi * 11.0 * t) + 0.05 * math.sin(2 * math.pi * 17.0 * t)
        pitch = math.radians(-0.3 * ax)
        roll = math.radians(-0.5 * ay)
        f = specific_force([ax, ay, az], roll, pitch)
        wx = (roll - prev_roll) * RATE_HZ if k else 0.0
        wy = (pitch - prev_pitch) * RATE_HZ if k else 0.0
        prev_roll, prev_pitch = roll, pitch
        wz = ay / v
        rows.append([t] + f + [math.degrees(wx), math.degrees(wy), math.degrees(wz)])
    write("car-braking-lane-change.csv", rows,
          "Car braking then changing lanes (synthetic, configs/cueing/generate.py), 100 Hz, 16 s,\n"
          "20 m/s. Braking 2-5 s at 6 m/s^2 (C2 ramps of 0.4 s), body pitch 0.3 deg per m/s^2 nose down.\n"
          "Lane change 8-11 s: a_y one sine period of 2.5 m/s^2, body roll 0.5 deg per m/s^2, yaw rate a_y/v.\n"
          "Road texture on fz: 0.10 m/s^2 at 11 Hz + 0.05 m/s^2 at 17 Hz. f = R^T (a + g z), x fwd y left z up.")


def aircraft_takeoff():
    # 100 Hz, 32 s. Brakes held 0-2 s; thrust 2-3 s to 2.8 m/s^2, falling to 2.2
    # m/s^2 by rotation (drag); runway rumble on fz growing with speed (seeded
    # noise through a 2nd-order filter near 8 Hz, up to 0.3 m/s^2 rms); rotation
    # at 24-27 s: pitch rate -3 deg/s (nose up with y left), 9 deg; lift-off at
    # 27 s: +1.2 m/s^2 normal load for 2 s, rumble stops.
    rng = random.Random(7)
    rows, n = [], int(32.0 * RATE_HZ)
    pitch = 0.0
    y1 = y2 = 0.0
    w0, zeta, dt = 2 * math.pi * 8.0, 0.3, 1.0 / RATE_HZ
    for k in range(n + 1):
        t = k / RATE_HZ
        thrust = smoothstep((t - 2.0) / 1.0)
        ax = thrust * (2.8 - 0.6 * smoothstep((t - 3.0) / 21.0))
        q = -math.radians(3.0) if 24.0 <= t < 27.0 else 0.0
        pitch += q * dt
        on_ground = t < 27.0
        e = rng.gauss(0.0, 1.0)
        y2 += dt * (w0 * w0 * (e * 0.05 - y1) - 2 * zeta * w0 * y2)
        y1 += dt * y2
        speed = min(max((t - 2.0) / 22.0, 0.0), 1.0)
        az = (y1 * 6.0 * speed if on_ground else 0.0) + 1.2 * pulse(t, 27.0, 0.5, 28.5, 0.5)
        # Body-axis acceleration: along the (pitched) body x and the flight path.
        a_world = [ax * math.cos(pitch), 0.0, -ax * math.sin(pitch) + az]
        f = specific_force(a_world, 0.0, pitch)
        rows.append([t] + f + [0.0, math.degrees(q), 0.0])
    write("aircraft-takeoff.csv", rows,
          "Aircraft take-off roll and rotation (synthetic, configs/cueing/generate.py), 100 Hz, 32 s.\n"
          "Brakes 0-2 s; thrust onset 2-3 s to 2.8 m/s^2, 2.2 m/s^2 by rotation; runway rumble on fz\n"
          "(seeded noise through an 8 Hz resonance, growing with speed); rotation 24-27 s at 3 deg/s\n"
          "nose up (wy = -3 deg/s, y left); lift-off 27 s: +1.2 m/s^2 normal load for ~2 s.")


if __name__ == "__main__":
    car_braking_lane_change()
    aircraft_takeoff()
