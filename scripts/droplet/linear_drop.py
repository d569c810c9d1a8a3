#!/usr/bin/env python3
"""Independent numpy/scipy version of src/validate/linear_drop.rs (session 29): the linearised
initial-value problem of a viscous 2D drop (no outer fluid) started by eq. 18, the same finite
differences, solved here with scipy's dense LU, plus what the Rust module does not give: the
generalised eigenvalues of the discrete system (its oscillating pair is the viscous normal mode)
and the drop's kinetic energy (rho/2) pi int ((2 f / r)^2 + f'^2) r dr at chosen times.

Usage: linear_drop.py [issue|conditioned] [REFERENCE.csv]
  issue: the paper's Ca 0.065, Ca^2/We 0.055; conditioned: Ca 0.04875, Ca^2/We 0.0034375.
  REFERENCE.csv: a droplet_reference_sigma1.csv of `sphgpu validate droplet` (sigma = 1) to
  compare with (largest difference over the reference's peak, up to 2.5 T_Lamb).
"""
import csv
import sys

import numpy as np
import scipy.linalg as sl

case = sys.argv[1] if len(sys.argv) > 1 else "issue"
R, rho, sig = 0.1875, 1.0, 1.0
ca, oh2 = (0.065, 0.055) if case == "issue" else (0.04875, 0.0034375)
mu = np.sqrt(oh2 * R * sig * rho)
u0 = ca * sig / mu
a0 = 0.25 * R
nu = mu / rho
TL = 2 * np.pi * np.sqrt(R**3 * rho / (6 * sig))  # the drop's density alone
N, per_lamb = 200, 800
h = R / N
r = np.arange(N + 1) * h
nf = N + 1
n = 2 * nf + 1
F = lambda i: i
G = lambda i: nf + i
E = 2 * nf
M = np.zeros((n, n))
K = np.zeros((n, n))


def lap(i):
    ri = r[i]
    return {i + 1: 1 / h**2 + 1 / (2 * h * ri), i: -2 / h**2 - 4 / ri**2, i - 1: 1 / h**2 - 1 / (2 * h * ri)}


d1 = {N: 1.5 / h, N - 1: -2 / h, N - 2: 0.5 / h}
row = 0
K[row, F(0)] = 1; row += 1
K[row, G(0)] = 1; row += 1
for i in range(1, N):
    K[row, G(i)] = 1
    for c, w in lap(i).items():
        K[row, F(c)] -= w
    row += 1
    M[row, G(i)] = 1
    for c, w in lap(i).items():
        K[row, G(c)] += nu * w
    row += 1
K[row, G(N)] = 1  # no tangential stress
for c, w in d1.items():
    K[row, F(c)] -= 2 * w / R
K[row, F(N)] += 8 / R**2
row += 1
for c, w in d1.items():  # normal stress
    M[row, F(c)] += rho * R / 2 * w
    K[row, G(c)] += R / 2 * mu * w
    K[row, F(c)] -= 4 * mu * w / R
K[row, F(N)] += 4 * mu / R**2
K[row, E] -= 3 * sig / R**2
row += 1
M[row, E] = 1; K[row, F(N)] = 2 / R; row += 1  # kinematic
w = sl.eig(K, M, right=False)
w = w[np.isfinite(w)]
s = w[np.argmax(w.imag)]
print(f"{case}: mu {mu:.8f} Pa s, u0 {u0:.8f} m/s; oscillating eigenvalue {s.real:.5f} + {s.imag:.5f} i /s: "
      f"period {2 * np.pi / s.imag / TL:.6f} T_Lamb(drop only), decay {-s.real:.4f} /s")
f0 = u0 / (2 * a0) * r**2 * np.exp(-r / a0)
g0 = u0 / (2 * a0) * np.exp(-r / a0) * r * (r / a0**2 - 5 / a0)
x = np.concatenate([f0, g0, [0.0]])
dt = TL / per_lamb
steps = int(np.ceil(3.0 * TL / dt))
sub = 20
lu = sl.lu_factor(M - dt / sub * K)
xs = [x]
y = x.copy()
for _ in range(sub):
    y = sl.lu_solve(lu, M @ y)
xs.append(y)
lu2 = sl.lu_factor(1.5 * M - dt * K)
for _ in range(1, steps):
    xs.append(sl.lu_solve(lu2, M @ (2 * xs[-1] - 0.5 * xs[-2])))
t = np.arange(len(xs)) * dt
D = np.array([2 * v[E] / R for v in xs])
rr = r.copy(); rr[0] = 1.0
for tt in (0.0, 0.6, 0.8, 1.0):
    k = int(round(tt * per_lamb))
    f = xs[k][:nf]
    ke = 0.5 * rho * np.pi * np.trapezoid(((2 * f / rr) ** 2 + np.gradient(f, h) ** 2) * r, r)
    print(f"t = {tt:.1f} T_Lamb: D {D[k]:+.5f}, drop kinetic energy {ke:.3e} J/m, surface u_r {2 * f[-1] / R:+.4f} m/s")
if len(sys.argv) > 2:
    rows = list(csv.DictReader(open(sys.argv[2])))
    tr = np.array([float(q["t"]) for q in rows])
    dr_ = np.array([float(q["deformation"]) for q in rows])
    m = tr <= 2.5 * TL
    diff = np.abs(dr_[m] - np.interp(tr[m], t, D)).max() / np.abs(D).max()
    print(f"largest |Rust - numpy| over the peak, to 2.5 T_Lamb: {diff:.2e}")
