#!/usr/bin/env python3
"""Refresh the committed records of the long Re 10000 run (512^2, transport pressure 100 Pa) from
its run folder (the unpacked re10k-long-512-pt100.tgz that scripts/gpu_session31.sh returns):

- docs/results/cavity-re10000-512-pt100-long-cuda-energy.csv: t, kinetic energy, max density
  deviation and fewest neighbours every 1 L/U from rest, plus the run's last row;
- docs/results/cavity-re10000-pt100-error-history-cuda.csv: its 512 rows replaced by the run's
  error_history.csv (every 5 L/U), the 128 and 256 rows kept.

Usage: python3 scripts/re10000_long_records.py RUN_FOLDER
"""
import csv
import sys
from pathlib import Path

from energy_history import write_every_second

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"


def main(run: Path) -> None:
    energy = RESULTS / "cavity-re10000-512-pt100-long-cuda-energy.csv"
    n, t_last = write_every_second(run / "diagnostics.csv", energy, keep_last=True)
    print(f"{energy.relative_to(ROOT)}: {n} rows, t = 0 .. {t_last:.1f}")

    hist_file = RESULTS / "cavity-re10000-pt100-error-history-cuda.csv"
    old = list(csv.reader(open(hist_file)))
    header, body = old[0], old[1:]
    kept = [r for r in body if r[0] != "512"]
    run_hist = list(csv.reader(open(run / "error_history.csv")))
    if run_hist[0] != header[1:]:
        sys.exit(f"{run}/error_history.csv header {run_hist[0]} is not {header[1:]}")
    new512 = [["512"] + r for r in run_hist[1:]]
    with open(hist_file, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        w.writerows(kept + new512)
    print(f"{hist_file.relative_to(ROOT)}: {len(new512)} rows at 512^2, t = {new512[0][1]} .. {new512[-1][1]}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]))
