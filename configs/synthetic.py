"""What the generators of the synthetic example files share (configs/motion/
and configs/cueing/generate.py): the C2 ramp and the CSV writer. Standard
library only."""


def smoothstep(u):
    """C2 ramp 0 -> 1 on u in [0, 1] (quintic), 0 below, 1 above."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def write_csv(name, header, rows, comment, sep):
    """Writes `rows` to the file `name`: `comment` as `# ` lines, then the
    header and the rows (six decimals), their fields joined by `sep`."""
    with open(name, "w") as f:
        for line in comment.strip().splitlines():
            f.write("# " + line + "\n")
        f.write(sep.join(header) + "\n")
        for r in rows:
            f.write(sep.join(f"{v:.6f}" for v in r) + "\n")
