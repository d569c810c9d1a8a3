"""The CSF force's mode-2 stiffness on a strained lattice drop (the drop's first swing).

The oscillating drop's particles move far less than a spacing (D ~ 0.016: 0.1 dr at 80 across,
0.45 dr at 320), so during a swing the lattice is strained rather than re-sampled. This script
strains the whole lattice start by x' = c + (x - c) diag(1 + e, 1 / (1 + e)), which turns the
drop into an ellipse r ~ R (1 + e cos 2 theta) whose particles keep their lattice neighbours,
and prints, per curvature form, the cos 2 theta moment of the radial CSF force antisymmetrised
in e over its analytic 4 e sigma (1 = right) and the mean force per unit angle over sigma
("stiffness/mean"), with the CPU backend's operators in float64 (as csf_ellipse.py, which
re-samples the ellipse on the lattice instead). "exact" uses kappa = (1 + 3 e cos 2 theta) / R.
Usage: PYTHONPATH=/tmp/pylib python3 csf_strain.py E RES ...
"""
import sys
import numpy as np
from csf_decompose import operators


def moments(res, e, R0=0.1875, rhog=0.001):
    dr = 1 / res
    h = 2 * dr
    g = (np.arange(res) + 0.5) * dr
    X, Y = np.meshgrid(g, g, indexing="ij")
    x0 = np.c_[X.ravel(), Y.ravel()]
    ph = (np.hypot(x0[:, 0] - 0.5, x0[:, 1] - 0.5) < R0).astype(int)
    x = 0.5 + (x0 - 0.5) * np.array([1 + e, 1 / (1 + e)])
    th = np.arctan2(x[:, 1] - 0.5, x[:, 0] - 0.5)
    o = operators(x, ph, h, rhog=rhog)
    V, gc, kap, kap_t, kap_i, mean = o["V"], o["gc"], o["kap"], o["kap_t"], o["kap_i"], o["mean"]
    ks = {"particle": kap, "interface": kap_i, "interface_mean": mean(kap_i), "tangent": kap_t, "tangent_mean": mean(kap_t)}
    drop = ph == 1
    gr = (V[:, None] * gc * np.c_[np.cos(th), np.sin(th)]).sum(1)
    c2 = np.cos(2 * th)
    ks["exact"] = np.where(kap != 0, (1 + 3 * e * c2) / R0 * np.where(ph == 1, 1, -1), 0)
    return {k: ((v * gr)[drop].sum() / (2 * np.pi), ((v * gr) * c2)[drop].sum() / np.pi) for k, v in ks.items()}


if __name__ == '__main__':
    e = float(sys.argv[1])
    print('resolution,strain,variant,stiffness,mean_force')
    for res in [int(a) for a in sys.argv[2:]]:
        p = moments(res, e); m = moments(res, -e)
        for k in p:
            print(f"{res},{e},{k},{(p[k][1]-m[k][1])/2/(4*e):.4f},{(p[k][0]+m[k][0])/2:.4f}", flush=True)
