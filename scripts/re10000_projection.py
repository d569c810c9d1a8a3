#!/usr/bin/env python3
"""Where the Re 10000 cavity's error is heading at 512^2 (docs/validation.md).

Reads the three recorded GPU validations (T = 60 / 118 / 170 L/U, H100; RMS u and v against
Ghia) and the 170 L/U run's kinetic-energy history, and fits each by an exponential approach in
time, e(T) = e_inf + a exp(-T / tau):
  energy: E(T) = E_inf - b exp(-T / tau_E), least squares over T >= 60 L/U of the 170 L/U run;
  3-point: e_inf, a, tau through the three errors (exactly; the 60 L/U run used an older grid);
  2-point: tau = tau_E, through the 118 and 170 L/U errors.
Since session 22 also the two 512^2 runs with the transport-velocity pressure (p_t = 100 and
1000 Pa, H100), recorded at 60 and 170 L/U: the 2-point model only, with their own tau_E.
Prints a table and writes docs/results/cavity-re10000-projection.csv: for each run (pb1, pt100,
pt1000), component and model the limit, the projection at 225 and 300 L/U, and the time at which
it crosses the 0.04 bound (never: its limit is above the bound).
Needs numpy and scipy. Run from the repository root: python3 scripts/re10000_projection.py
"""
import csv
import json
import math

import numpy as np
from scipy.optimize import brentq, curve_fit

R = "docs/results/"
RUNS = ["cavity-re10000-pb1-cuda.json", "cavity-re10000-t140-cuda.json", "cavity-re10000-t170-cuda.json"]
BOUND = 0.04

runs = [json.load(open(R + f)) for f in RUNS]
# each run's end (the 140 L/U request stopped at 118 L/U on the old steady-state test)
T = [float(r["t_end"]) for r in runs]
err = {c: [r["errors"]["rms_" + c] for r in runs] for c in "uv"}



def energy_fit(name, label):
    """E(T) = E_inf - b exp(-T / tau_E) over T >= 60 L/U of a 170 L/U run's energy history."""
    rows = list(csv.DictReader(open(R + name)))
    te = np.array([float(x["t"]) for x in rows])
    ee = np.array([float(x["kinetic_energy"]) for x in rows])
    m = te >= 60
    (e_inf, b, tau_e), _ = curve_fit(lambda t, ei, b, tau: ei - b * np.exp(-t / tau), te[m], ee[m], p0=(0.036, 0.02, 50))
    print(f"kinetic energy, {label} 170 L/U run from 60 L/U: E_inf {e_inf:.4f}, tau_E {tau_e:.1f} L/U, E(170)/E_inf {ee[-1] / e_inf:.3f}")
    return tau_e


tau_e = energy_fit("cavity-re10000-t170-cuda-energy.csv", "pb1")


def crossing(einf, a, tau):
    """The time at which einf + a exp(-T/tau) falls to the bound (inf if it never does)."""
    if einf >= BOUND or a <= 0:
        return math.inf
    return -tau * math.log((BOUND - einf) / a)


out = []


def project(run, c, name, tau, t1, e1, t2, e2):
    """e(T) = e_inf + a exp(-T/tau) through (t1, e1) and (t2, e2) at a given tau: a table row."""
    a = (e1 - e2) / (math.exp(-t1 / tau) - math.exp(-t2 / tau))
    einf = e2 - a * math.exp(-t2 / tau)
    at = lambda t: einf + a * math.exp(-t / tau)
    row = dict(run=run, component=c, model=name, tau=tau, e_inf=einf, e_225=at(225), e_300=at(300), crosses_bound_at=crossing(einf, a, tau))
    out.append(row)
    print(
        f"{run} RMS {c} {name:15s} tau {tau:5.1f} L/U  limit {einf:.4f}  at 225 L/U {at(225):.4f}  at 300 {at(300):.4f}  "
        f"below {BOUND} from {row['crosses_bound_at']:.0f} L/U"
    )


print(f"pb1: runs at T = {', '.join('%g' % t for t in T)} L/U")
for c in "uv":
    e = err[c]
    ratio = (e[0] - e[1]) / (e[1] - e[2])
    f = lambda tau: (math.exp(-T[0] / tau) - math.exp(-T[1] / tau)) / (math.exp(-T[1] / tau) - math.exp(-T[2] / tau)) - ratio
    tau3 = brentq(f, 5.0, 1000.0)
    for name, tau in [("3-point", tau3), ("2-point, tau_E", tau_e)]:
        project("pb1", c, name, tau, T[1], e[1], T[2], e[2])
for label in ("pt100", "pt1000"):
    pair = [json.load(open(R + f"cavity-re10000-512-{label}{t}-cuda.json")) for t in ("-t60", "")]
    T2 = [float(r["t_end"]) for r in pair]
    tau = energy_fit(f"cavity-re10000-512-{label}-cuda-energy.csv", label)
    for c in "uv":
        e = [r["errors"]["rms_" + c] for r in pair]
        project(label, c, "2-point, tau_E", tau, T2[0], e[0], T2[1], e[1])
with open(R + "cavity-re10000-projection.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["run", "component", "model", "tau", "e_inf", "e_225", "e_300", "crosses_bound_at"])
    for r in out:
        w.writerow([r["run"], r["component"], r["model"], "%.1f" % r["tau"], "%.4f" % r["e_inf"], "%.4f" % r["e_225"], "%.4f" % r["e_300"], "%.0f" % r["crosses_bound_at"] if math.isfinite(r["crosses_bound_at"]) else "never"])
