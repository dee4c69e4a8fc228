#!/usr/bin/env python3
"""Derives the vehicle-class washout sets of configs/washout/ from the shipped
generic set (configs/washout.toml, Reid & Nahon's structure and starting
values) by a grid search over the translational channels on a vehicle's
recording, through the whole simulated chain (`cargo xtask sim --cueing`,
the AFC on the simulated platform):

- the surge/sway scale factor and high-pass break frequency (one pair for x
  and y), and the tilt coordination's rate limit;
- kept: every pose axis within MAX_USE_PCT of its single-axis reach (the
  workspace use `sim --cueing` prints) and a run that completes;
- chosen: the least cost, the perceived-band difference of each cue channel
  from the vehicle's own (unscaled) cue in units of its perception
  threshold, summed (specific force over
  0.15 m/s^2, rates over 3 deg/s: crates/sim-accept/src/cue_score.rs), plus each
  channel's wrong-sign and spurious-cue percentages over 10.

    python3 configs/washout/derive.py car        # writes configs/washout/car.toml
    python3 configs/washout/derive.py aircraft   # ... transport-aircraft.toml

Standard library only; it runs `cargo xtask` (or the binary $XTASK names).
The printed table is the derivation's record (docs/washout.md quotes it).
"""
import json
import os
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BASE = os.path.join(ROOT, "configs", "washout.toml")
MAX_USE_PCT = 80.0
F_THRESHOLD = 0.15
W_THRESHOLD = 3.0

VEHICLES = {
    "car": ("configs/cueing/car-braking-lane-change.csv", "car.toml",
            "a passenger car: braking at 6 m/s^2, a lane change, road texture"),
    "aircraft": ("configs/cueing/aircraft-takeoff.csv", "transport-aircraft.toml",
                 "a transport aircraft: take-off roll, rotation at 3 deg/s, lift-off"),
}
SCALES = [0.3, 0.4, 0.5, 0.6, 0.7]
OMEGAS = [1.5, 2.0, 2.5, 3.0, 4.0]
TILT_RATES = [2.0, 3.0]


def set_key(text, section, key, value):
    """`key = value` inside `[section]` of a TOML text (the key must exist)."""
    pattern = re.compile(r"(\[%s\][^\[]*?\n%s = )[^\n]*" % (re.escape(section), key), re.S)
    text, n = pattern.subn(lambda m: m.group(1) + repr(value), text)
    if n != 1:
        raise SystemExit(f"{BASE}: no `{key}` in [{section}]")
    return text


def variant(base, scale, omega, tilt_rate):
    text = base
    for axis in ("x", "y"):
        text = set_key(text, f"translational.{axis}", "scale", scale)
        text = set_key(text, f"translational.{axis}", "omega_rad_s", omega)
    return set_key(text, "tilt", "rate_limit_deg_s", tilt_rate)


def run(cues, washout):
    with tempfile.TemporaryDirectory() as out:
        cmd = os.environ.get("XTASK", "cargo xtask").split() + [
               "sim", "--cueing", cues, "--controller", "afc",
               "--washout", washout, "--no-plots", "--out", out]
        r = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            # The workspace check stopping the run refuses the variant;
            # anything else is a failure of the derivation itself.
            if "margin of its stroke end" in r.stderr or "out of the workspace" in r.stderr:
                return None
            raise SystemExit(f"{' '.join(cmd)}:\n{r.stderr}")
        with open(os.path.join(out, "cueing", "summary.json")) as f:
            return json.load(f)[0]


def cost(fig):
    c = 0.0
    for ch in fig["channels"]:
        thr = F_THRESHOLD if ch["unit"] == "m/s^2" else W_THRESHOLD
        c += ch["vehicle_error_rms"] / thr
        c += (ch["wrong_sign_pct"] + ch["spurious_pct"]) / 10.0
    return c


def use_pct(fig):
    return max(max(a["positive_pct"], a["negative_pct"]) for a in fig["workspace"])


def main():
    if len(sys.argv) != 2 or sys.argv[1] not in VEHICLES:
        raise SystemExit(f"usage: {sys.argv[0]} {'|'.join(VEHICLES)}")
    cues, name, what = VEHICLES[sys.argv[1]]
    base = open(BASE).read()
    best = None
    print(f"{'scale':>5} {'omega':>5} {'tilt':>4} | {'cost':>7} {'use%':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "washout.toml")
        for scale in SCALES:
            for omega in OMEGAS:
                for tilt in TILT_RATES:
                    with open(path, "w") as f:
                        f.write(variant(base, scale, omega, tilt))
                    fig = run(cues, path)
                    if fig is None:
                        print(f"{scale:>5} {omega:>5} {tilt:>4} | the run stopped (refused)")
                        continue
                    use, c = use_pct(fig), cost(fig)
                    ok = use <= MAX_USE_PCT
                    mark = "" if ok else "  (refused)"
                    print(f"{scale:>5} {omega:>5} {tilt:>4} | {c:>7.2f} {use:>6.1f}{mark}")
                    if ok and (best is None or c < best[0]):
                        best = (c, scale, omega, tilt)
    if best is None:
        raise SystemExit("no variant keeps the workspace limit")
    c, scale, omega, tilt = best
    head = (f"# Washout for {what}.\n"
            f"# Derived from configs/washout.toml by\n"
            f"# `python3 configs/washout/derive.py {sys.argv[1]}` on\n# {cues}\n"
            f"# (surge/sway scale {scale}, break {omega} rad/s, tilt rate limit {tilt} deg/s;\n"
            f"# cost {c:.2f}; docs/washout.md, \"Vehicle classes\"). The rest as there.\n\n")
    with open(os.path.join(ROOT, "configs", "washout", name), "w") as f:
        f.write(head + variant(base, scale, omega, tilt))
    print(f"chosen: scale {scale}, omega {omega} rad/s, tilt rate {tilt} deg/s (cost {c:.2f})")


if __name__ == "__main__":
    main()
