"""fuzzylite's example collection through `cargo xtask fuzzy eval`.

Usage (from the repository root; not part of CI: needs a local copy of
fuzzylite's `examples/` directory, which is GPL and not in this repository,
a release build of xtask and `pip install pyfuzzylite`):

    cargo build --release -p xtask
    python3 crates/fuzzy-interchange/scripts/fuzzylite_examples.py EXAMPLES_DIR

(`XTASK=target/debug/xtask` uses another xtask binary.)

For every `.fld` reference file of the Takagi-Sugeno and Mamdani examples it
evaluates, at the `.fld`'s input points, (a) the `.fll` and `.fis` files as
fuzzylite re-exported them and (b) the files as MATLAB / Octave / fuzzylite
originally wrote them (`original/`, where present), compares each with the
`.fld` data and with pyfuzzylite evaluating the same `.fll`, and prints one
line per file and the table of docs/fuzzy.md. Mamdani `.fis` files carry no
resolution: they are evaluated exactly and at the `.fll`'s resolution
(`--resolution`), the second being what the table counts.
Agreement: |a - b| / max(1, |b|) <= 1e-6, NaN for NaN. Exits non-zero if no
example was found.
"""
import glob
import math
import os
import re
import subprocess
import sys
import warnings

warnings.filterwarnings("ignore")
import fuzzylite as fl  # noqa: E402

TOL = 1e-6
XTASK = os.environ.get("XTASK", os.path.join("target", "release", "xtask"))


def run(system, rows, n_in, extra=()):
    text = "\n".join(",".join(r[:n_in]) for r in rows) + "\n"
    p = subprocess.run(
        [XTASK, "fuzzy", "eval", "--system", system, *extra],
        input=text, capture_output=True, text=True,
        env={**os.environ, "RUST_BACKTRACE": "0"},
    )
    if p.returncode != 0:
        return None, p.stderr.strip().split("\n")[-1]
    return [[float(v) for v in l.split(",")] for l in p.stdout.strip().split("\n")], None


def worst(got, want):
    if got is None or want is None:
        return math.inf
    w = 0.0
    for g, e in zip(got, want):
        for a, b in zip(g, e):
            if math.isnan(a) and math.isnan(b):
                continue
            if math.isnan(a) or math.isnan(b):
                return math.inf
            w = max(w, abs(a - b) / max(1.0, abs(b)))
    return w


def pyfuzzylite(fll, rows, n_in):
    try:
        eng = fl.FllImporter().from_string(open(fll).read())
        out = []
        for r in rows:
            for v, x in zip(eng.input_variables, r[:n_in]):
                v.value = float(x)
            eng.process()
            out.append([float(o.value) for o in eng.output_variables])
        return out
    except Exception:  # pyfuzzylite refuses the file
        return None


def evaluate(system, rows, n_in, ref, py, resolution):
    got, err = run(system, rows, n_in)
    if got is None:
        return None, err
    if system.endswith(".fis") and resolution:
        got2, _ = run(system, rows, n_in, ("--resolution", resolution))
        exact = (worst(got, ref), worst(got, py))
        got = got2 if got2 is not None else got
        return (worst(got, ref), worst(got, py), exact), None
    return (worst(got, ref), worst(got, py), None), None


def main(root):
    table = {}
    lines = []
    for fld in sorted(glob.glob(os.path.join(root, "**", "*.fld"), recursive=True)):
        rel = os.path.relpath(fld, root)
        kind = rel.split(os.sep)[0]
        if kind not in ("takagi-sugeno", "mamdani"):
            continue
        rows = [l.split() for l in open(fld).read().split("\n")[1:] if l.strip()]
        fll = fld[:-4] + ".fll"
        n_in = open(fll).read().count("InputVariable:")
        ref = [[float(v) for v in r[n_in:]] for r in rows]
        py = pyfuzzylite(fll, rows, n_in)
        res = set(re.findall(r"defuzzifier: \w+ (\d+)", open(fll).read()))
        resolution = res.pop() if len(res) == 1 else None
        original = os.path.join(root, "original", os.path.relpath(fld, root))[:-4]
        for label, base in (("re-export", fld[:-4]), ("original", original)):
            for ext in (".fll", ".fis"):
                system = base + ext
                if not os.path.exists(system):
                    continue
                r, err = evaluate(system, rows, n_in, ref, py, resolution)
                key = (kind, label, ext)
                t = table.setdefault(key, [0, 0, 0, 0])
                t[0] += 1
                name = os.path.relpath(system, root)
                if r is None:
                    lines.append(f"{name}: REFUSED {err[:160]}")
                    continue
                t[1] += 1
                t[2] += r[0] <= TOL
                t[3] += r[1] <= TOL
                extra = f" (exact: fld {r[2][0]:.2g}, pyfuzzylite {r[2][1]:.2g})" if r[2] else ""
                lines.append(f"{name}: fld {r[0]:.2g}, pyfuzzylite {r[1]:.2g}{extra}")
    for l in lines:
        print(l)
    print("\n| examples | files | open | match the .fld data | match pyfuzzylite |")
    print("|---|---|---|---|---|")
    for (kind, label, ext), (n, o, f, p) in sorted(table.items()):
        print(f"| {kind} | {label} {ext}: {n} | {o} | {f} | {p} |")
    return 0 if table else 1


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1]))
