#!/usr/bin/env python3
"""Records of session 27's Re 10000 runs (transport pressure 100 Pa, H100) from their run folders
(the unpacked re10k-long-256-pt100.tgz and re10k-seq-512-pt100.tgz of scripts/gpu_session36.sh):

- docs/results/cavity-re10000-256-pt100-steady-cuda-energy.csv: the 256^2 run from rest to the
  steady-state stop, every 1 L/U and the stop;
- docs/results/cavity-re10000-512-seq-pt100-cuda-energy.csv: the 512^2 run started from it
  (`validate --init-from`), every 1 L/U from the switch to its last row (its steady-state stop at
  898.5 L/U, session 28);
- docs/results/cavity-re10000-pt100-steady-history-cuda.csv: the error against Ghia and the
  kinetic energy every 5 L/U for three runs (column `run`): those two and the 512^2 run from rest
  (the 512 rows of cavity-re10000-pt100-error-history-cuda.csv, H200, to 560 L/U).

It prints the means of the error over the late windows that docs/validation.md quotes.

Usage: python3 scripts/re10000_steady_records.py RUN_256 RUN_512_SEQ

The 512^2 folder holds the 256^2 run's rows too (--init-from copies them), so RUN_256 can be cut
from it: the diagnostics rows of 65,536 particles and the error rows to 700.9 L/U (session 28 did
that, and the 256^2 files came out byte for byte as committed).
"""
import csv
import statistics as st
import sys
from pathlib import Path

from energy_history import write_every_second

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"
HIST = ["t", "rms_u", "max_u", "rms_v", "max_v", "kinetic_energy"]


def mean_error(rows, lo, hi):
    w = [r for r in rows if lo <= float(r["t"]) <= hi]
    return len(w), st.mean(float(r["rms_u"]) for r in w), st.mean(float(r["rms_v"]) for r in w)


def main(run256: Path, run512: Path) -> None:
    e256 = RESULTS / "cavity-re10000-256-pt100-steady-cuda-energy.csv"
    n, t_stop = write_every_second(run256 / "diagnostics.csv", e256, keep_last=True)
    print(f"{e256.relative_to(ROOT)}: {n} rows, t = 0 .. {t_stop:.1f}")
    e512 = RESULTS / "cavity-re10000-512-seq-pt100-cuda-energy.csv"
    n, _ = write_every_second(run512 / "diagnostics.csv", e512, keep_last=True, after=t_stop, extra=["particles"])
    print(f"{e512.relative_to(ROOT)}: {n} rows after t = {t_stop:.1f}")

    h256 = list(csv.DictReader(open(run256 / "error_history.csv")))
    h512 = [r for r in csv.DictReader(open(run512 / "error_history.csv")) if float(r["t"]) > t_stop]
    rest = [
        r
        for r in csv.DictReader(open(RESULTS / "cavity-re10000-pt100-error-history-cuda.csv"))
        if r["resolution"] == "512"
    ]
    runs = [
        ("256^2 from rest (H100)", h256),
        ("512^2 from rest (H200)", rest),
        (f"512^2 from the 256^2 state at {t_stop:.1f} L/U (H100)", h512),
    ]
    out = RESULTS / "cavity-re10000-pt100-steady-history-cuda.csv"
    with open(out, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["run"] + HIST)
        for name, rows in runs:
            w.writerows([name] + [r[k] for k in HIST] for r in rows)
    print(f"{out.relative_to(ROOT)}: {sum(len(r) for _, r in runs)} rows")

    t_stop512 = float(list(csv.DictReader(open(run512 / "diagnostics.csv")))[-1]["t"])
    for name, rows, lo, hi in [
        ("256^2, the last 100 L/U to the stop", h256, t_stop - 100, t_stop),
        ("512^2 from rest, 480-560 L/U", rest, 480, 560),
        ("512^2 sequenced, 760-845 L/U (session 27's window)", h512, 760, 845),
        (f"512^2 sequenced, the last 100 L/U to its stop at {t_stop512:.1f}", h512, t_stop512 - 100, t_stop512),
    ]:
        k, u, v = mean_error(rows, lo, hi)
        print(f"mean RMS u / v, {name}: {u:.4f} / {v:.4f} ({k} rows)")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(Path(sys.argv[1]), Path(sys.argv[2]))
