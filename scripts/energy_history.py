#!/usr/bin/env python3
"""A run's kinetic-energy history every 1 L/U, as docs/results keeps it: the rows of its
diagnostics.csv at whole seconds (1 L/U in the cavities), columns t, kinetic_energy,
max_density_dev, min_neighbours. With --keep-last the run's last row is added when it does not
fall on a whole second (a run the steady-state test stopped).

Usage: python3 scripts/energy_history.py [--keep-last] DIAGNOSTICS.csv OUT.csv
(also imported by scripts/re10000_long_records.py)
"""
import csv
import sys

COLUMNS = ["t", "kinetic_energy", "max_density_dev", "min_neighbours"]


def write_every_second(diagnostics, out, keep_last=False, after=None, extra=()):
    """Write the history; return (rows written, the run's last t). `after`: only the rows
    after that time (s); `extra`: more diagnostics columns after COLUMNS."""
    diag = list(csv.DictReader(open(diagnostics)))
    if after is not None:
        diag = [r for r in diag if float(r["t"]) > after + 1e-9]
    if not diag:
        sys.exit(f"{diagnostics} has no rows" + (f" after t = {after}" if after is not None else ""))
    rows = [r for r in diag if abs(float(r["t"]) - round(float(r["t"]))) < 1e-6]
    if keep_last and (not rows or rows[-1] is not diag[-1]):
        rows.append(diag[-1])
    columns = COLUMNS + list(extra)
    with open(out, "w") as f:
        f.write(",".join(columns) + "\n")
        for r in rows:
            f.write(",".join(r[c] for c in columns) + "\n")
    return len(rows), float(diag[-1]["t"])


if __name__ == "__main__":
    args = sys.argv[1:]
    keep = "--keep-last" in args
    args = [a for a in args if a != "--keep-last"]
    if len(args) != 2:
        sys.exit(__doc__)
    write_every_second(args[0], args[1], keep)
