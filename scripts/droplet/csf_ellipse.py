"""The CSF force's mode-2 stiffness on a slightly elliptical drop at rest (lattice start).

The drop phase fills the lattice points inside r < R (1 + eps cos 2(theta - rot)); to first order
in eps the capillary force per unit angle on the drop, sigma kappa ds / d theta, has the mode-2
part 4 eps sigma cos 2(theta - rot) (3 eps from the curvature, eps from the arc). The script
takes the cos 2(theta - rot) moment of the radial CSF force of the CPU backend's operators
(float64 re-implementation, static_csf.py / csf_decompose.py), antisymmetrised in eps, over
`rot` (the staircase differs with the ellipse's angle to the lattice), and prints its ratio to
4 eps sigma (1 = right), with the curvature exact (the colour gradient alone), carried to the
interface ("interface"), with the tangential normalisation ("tangent") and their kernel means
("interface_mean", "tangent_mean"), and the mean force's ratio to sigma per unit angle (the
Laplace pressure's). CSV on stdout.
Usage: PYTHONPATH=/tmp/pylib python3 csf_ellipse.py [EPS [NROT [RES ...]]]
"""
import sys
import numpy as np
from csf_decompose import operators


def moments(res, eps, rot, R0=0.1875, hdr=2.0, rhog=0.001, eps_fac=0.01):
    dr = 1.0 / res
    h = hdr * dr
    g = (np.arange(res) + 0.5) * dr
    X, Y = np.meshgrid(g, g, indexing="ij")
    x = np.c_[X.ravel(), Y.ravel()]
    th = np.arctan2(x[:, 1] - 0.5, x[:, 0] - 0.5)
    rr = np.hypot(x[:, 0] - 0.5, x[:, 1] - 0.5)
    ph = (rr < R0 * (1 + eps * np.cos(2 * (th - rot)))).astype(int)
    o = operators(x, ph, h, eps_fac, rhog)
    V, gc, kap_i, kap_t = o["V"], o["gc"], o["kap_i"], o["kap_t"]
    has = kap_i != 0
    kap_m, kap_tm = o["mean"](kap_i), o["mean"](kap_t)
    kap_x = np.where(has, (1 + 3 * eps * np.cos(2 * (th - rot))) / R0, 0)
    drop = ph == 1
    gr = (V[:, None] * gc * np.c_[np.cos(th), np.sin(th)]).sum(1)
    c2 = np.cos(2 * (th - rot))
    out = {}
    for name, k in [("exact", kap_x), ("interface", kap_i), ("interface_mean", kap_m), ("tangent", kap_t), ("tangent_mean", kap_tm)]:
        fr = (k * gr)[drop]
        out[name] = (fr.sum() / (2 * np.pi), (fr * c2[drop]).sum() / np.pi)
    return out


if __name__ == "__main__":
    eps = float(sys.argv[1]) if len(sys.argv) > 1 else 0.05
    nrot = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    ress = [int(a) for a in sys.argv[3:]] or [60, 120, 240, 320]
    print("resolution,eps,rotations,variant,stiffness_mean,stiffness_std,mean_force")
    for res in ress:
        rows = {}
        for rot in (np.arange(nrot) + 0.5) * (np.pi / 4) / nrot:
            p, m = moments(res, eps, rot), moments(res, -eps, rot)
            for name in p:
                rows.setdefault(name, []).append(((p[name][1] - m[name][1]) / 2 / (4 * eps), (p[name][0] + m[name][0]) / 2))
        for name, v in rows.items():
            v = np.array(v)
            print(f"{res},{eps},{nrot},{name},{v[:, 0].mean():.4f},{v[:, 0].std():.4f},{v[:, 1].mean():.4f}", flush=True)
