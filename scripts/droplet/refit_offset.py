"""Refit droplet deformation histories with three models of what rides on the damped mode.

`sphgpu validate droplet` fits D(t) ~ e^(-g t) (a cos wt + b sin wt) + c from 0.25 T_Lamb on
(`droplet::fit_damped`, model "const" here). Two more models add a slow part to the offset:
"lin" c + d t, and "relax" c + d e^(-beta t), a relaxing non-oscillatory part (the lattice
start's shape settling; the viscous initial-value problem also has an aperiodic part beside
the normal mode, Prosperetti 1980). Each model is fitted by least squares from many starting
(w, g) points; the period is reported against the viscous mode's T_visc from the fit starts
0.25 / 0.5 / 0.75 / 1.0 T_Lamb, with the spread over the first three (the validation's
window_spread) and the residual RMS.

python3 refit_offset.py T_LAMB T_VISC OUT.csv LABEL=HISTORY.csv [LABEL=HISTORY.csv ...]
(HISTORY.csv: droplet_history_sigma*.csv of `sphgpu validate droplet`, columns t, t_over_T_lamb,
deformation). Writes one row per history and model to OUT.csv.
"""
import csv
import sys

import numpy as np
from scipy.optimize import least_squares

STARTS = [0.25, 0.5, 0.75, 1.0]


def fit(t, d, t0, w0, model):
    m = t >= t0
    tt, dd = t[m], d[m]
    best = None
    for w in np.linspace(0.6 * w0, 1.6 * w0, 21):
        for g in [0.5, 2.0, 5.0, 10.0]:
            p0 = [0.01, 0.01, g, w, 0.0] + {"const": [], "lin": [0.0], "relax": [0.0, 3.0]}[model]

            def f(p):
                a, b, gg, ww, c = p[:5]
                y = np.exp(-gg * (tt - tt[0])) * (a * np.cos(ww * tt) + b * np.sin(ww * tt)) + c
                if model == "lin":
                    y = y + p[5] * (tt - tt[0])
                if model == "relax":
                    y = y + p[5] * np.exp(-p[6] * (tt - tt[0]))
                return y - dd

            s = least_squares(f, p0)
            if best is None or s.cost < best.cost:
                best = s
    rms = np.sqrt(2.0 * best.cost / len(tt))
    return 2.0 * np.pi / best.x[3], best.x[2], rms


def main():
    t_lamb, t_visc, out = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    rows = []
    for arg in sys.argv[4:]:
        label, path = arg.split("=", 1)
        r = list(csv.DictReader(open(path)))
        t = np.array([float(x["t"]) for x in r])
        d = np.array([float(x["deformation"]) for x in r])
        for model in ["const", "lin", "relax"]:
            fits = [fit(t, d, s * t_lamb, 2.0 * np.pi / t_lamb, model) for s in STARTS]
            err = [p / t_visc - 1.0 for p, _, _ in fits]
            spread = max(err[:3]) - min(err[:3])
            rows.append([label, model] + err + [spread, fits[0][1], fits[0][2]])
            print(
                f"{label:>12} {model:>5}: "
                + " / ".join(f"{100 * e:+.1f}%" for e in err)
                + f"  spread {100 * spread:.1f}%  decay {fits[0][1]:.2f} 1/s  rms {fits[0][2]:.1e}"
            )
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["run", "model", "err_025", "err_05", "err_075", "err_1", "spread", "decay_rate", "rms"])
        for row in rows:
            w.writerow(row[:2] + [f"{x:.6e}" for x in row[2:]])


if __name__ == "__main__":
    main()
