"""The static CSF force on the upper half of the lattice-start drop, split into its two factors.

F_up / (-2 sigma) = G * K with
  G = sum_up V_i g_y,i / (2 R)            the colour gradient's integral over the upper half
                                          (exactly 2R for any smooth colour field: 1 if right)
  K = R sum_up V_i kappa_i g_y,i / sum_up V_i g_y,i   the g-weighted mean of kappa R (1 if right)
for the curvature at the particles, carried to the interface (the CPU backend's
`surface_tension.curvature = "interface"`, with the depth from the kernel share by interpolation
in beyond_plane) and that curvature's kernel mean ("interface_mean"), with R the radius of the drop as built, dr sqrt(n / pi) (the force itself does not
depend on R). Rebuilds the CPU backend's operators on the lattice start in float64
(static_csf.py). Usage: PYTHONPATH=/tmp/pylib python3 csf_decompose.py [RES ...], or
`csf_decompose.py --bins RES ...` for the curvature by depth (depth -1..0 h: outside the circle).
"""
import sys
import numpy as np
from static_csf import setup, kernels, pairs


def w_unit(q):
    a = 7 / (4 * np.pi)
    return np.where(q < 2, a * (1 - q / 2) ** 4 * (2 * q + 1), 0.0)


def beyond_plane(delta, n=400):
    """Fraction of the 2D Wendland kernel (h = 1) beyond a plane at distance delta."""
    xs = delta + (np.arange(n) + 0.5) * (2 - delta) / n
    out = 0.0
    for x in xs:
        ymax = np.sqrt(max(4 - x * x, 0))
        ys = (np.arange(200) + 0.5) * ymax / 200
        out += 2 * w_unit(np.hypot(x, ys)).sum() * ymax / 200
    return out * (2 - delta) / n


_D = np.linspace(0, 2, 801)
_F = np.array([beyond_plane(d) for d in _D])


def depth_of(f):
    f = np.clip(f, 0, 0.5)
    return np.interp(f, _F[::-1], _D[::-1])


def operators(x, ph, h, eps_fac=0.01, rhog=0.001):
    """The CPU backend's surface-tension operators on particles `x` of phases `ph` (1 = drop):
    pairs, volumes, the density-weighted colour gradient gc (the force's), the curvature at the
    particles (Adami's normalisation, kap; the tangential one, kap_t), carried to the interface
    (kap_i), and `mean(k)`, a curvature's kernel mean (Cpu::curvature_mean), in float64."""
    W, F = kernels(h)
    i, j, r = pairs(x, h)
    d = np.linalg.norm(r, axis=1)
    N = len(x)
    sig = np.bincount(i, W(d), N)
    rho = np.where(ph == 1, 1.0, rhog) / sig.max() * sig
    V = 1 / sig
    f = F(d)
    other = ph[i] != ph[j]
    ct = np.where(other, rho[i] / (rho[i] + rho[j]), 0.0)
    w = (V[i] ** 2 + V[j] ** 2) * ct * f
    gc = np.c_[np.bincount(i, w * r[:, 0], N), np.bincount(i, w * r[:, 1], N)] * sig[:, None]
    wg = (V[i] ** 2 + V[j] ** 2) * np.where(other, 0.5, 0.0) * f
    gn = np.c_[np.bincount(i, wg * r[:, 0], N), np.bincount(i, wg * r[:, 1], N)] * sig[:, None]
    mag = np.linalg.norm(gn, axis=1)
    rel = mag > eps_fac / h
    n = np.zeros_like(gn)
    n[rel] = gn[rel] / mag[rel, None]
    ok = rel[i] & rel[j]
    phi = np.where(other, -1.0, 1.0)
    fv = f * V[j]
    dot = ((n[i] - phi[:, None] * n[j]) * r).sum(1)
    num = np.bincount(i, np.where(ok, dot * fv, 0), N)
    den = np.bincount(i, np.where(ok, d * d * fv, 0), N)
    kap = np.where(rel & (den != 0), 2 * num / np.where(den == 0, 1, den), 0)
    rn = (r * n[i]).sum(1)
    dent = np.bincount(i, np.where(ok, (d * d - rn * rn) * fv, 0), N)
    kap_t = np.where(rel & (dent != 0), num / np.where(dent == 0, 1, dent), 0)
    wv = W(d) * V[j]
    share = np.bincount(i, np.where(other, wv, 0), N) / np.bincount(i, wv, N)
    dep = h * depth_of(share)
    q = 1 + dep * kap
    kap_i = np.where((kap != 0) & (q > 0.25), kap / np.where(q > 0.25, q, 1), kap)

    def mean(k):
        # the kernel mean over the particles with a curvature, the other side's with its sign
        # turned (Cpu::curvature_mean)
        has = k != 0
        wm = wv * has[j] * phi
        return np.where(has, np.bincount(i, wm * k[j], N) / np.maximum(np.bincount(i, wv * has[j], N), 1e-300), 0)

    return dict(V=V, gc=gc, rel=rel, kap=kap, kap_t=kap_t, kap_i=kap_i, share=share, dep=dep, mean=mean)


def run(res, eps_fac=0.01, rhog=0.001):
    x, ph, h, dr = setup(res)
    o = operators(x, ph, h, eps_fac, rhog)
    V, gc, rel, kap, kap_i = o["V"], o["gc"], o["rel"], o["kap"], o["kap_i"]
    kap_m = o["mean"](kap_i)
    R = dr * np.sqrt((ph == 1).sum() / np.pi)
    up = (x[:, 1] > 0.5) & (ph == 1)
    gy = (V * gc[:, 1])[up]
    G = gy.sum() / (2 * R)
    Kp = R * (kap[up] * gy).sum() / gy.sum()
    Ki = R * (kap_i[up] * gy).sum() / gy.sum()
    Km = R * (kap_m[up] * gy).sum() / gy.sum()
    # "tangent" and "tangent_mean": the normalisation's own excess is K_particle - K_tangent
    Kt = R * (o["kap_t"][up] * gy).sum() / gy.sum()
    Ktm = R * (o["mean"](o["kap_t"])[up] * gy).sum() / gy.sum()
    # the same weights over the whole drop band (all directions), |g|-weighted
    band = (ph == 1) & rel
    gm = V[band] * np.linalg.norm(gc[band], axis=1)
    Kp_all = R * (kap[band] * gm).sum() / gm.sum()
    Ki_all = R * (kap_i[band] * gm).sum() / gm.sum()
    perim = gm.sum() / (2 * np.pi * R)
    print(f"{res},{R/0.1875:.5f},{G:.4f},{Kp:.4f},{Ki:.4f},{Km:.4f},{G*Kp:.4f},{G*Ki:.4f},{G*Km:.4f},{perim:.4f},{Kp_all:.4f},{Ki_all:.4f},{Kt:.4f},{Ktm:.4f}")
    return dict(x=x, ph=ph, kap=kap, kap_i=kap_i, kap_m=kap_m, gc=gc, rel=rel, V=V, R=R, share=o["share"], dep=o["dep"])


def bins(res):
    """The drop band's kappa R ("interface" and at the particles) by depth below the built drop's circle (d / h bins of
    0.25, force weights |V gc|), and the share of the weight and the kappa R of the drop particles
    outside that circle (the lattice staircase's tips)."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        o = run(res)
    x, ph, kap, kap_i, gc, rel, V, R = o["x"], o["ph"], o["kap"], o["kap_i"], o["gc"], o["rel"], o["V"], o["R"]
    h = 2.0 / res
    depth = (R - np.hypot(x[:, 0] - 0.5, x[:, 1] - 0.5)) / h
    band = (ph == 1) & rel
    g = V * np.linalg.norm(gc, axis=1)
    print("resolution,depth_lo_over_h,depth_hi_over_h,particles,weight_share,kappa_R_interface,kappa_R_particle")
    edges = [-1.0] + [0.25 * k for k in range(9)]
    for lo, hi in zip(edges[:-1], edges[1:]):
        s = band & (depth >= lo) & (depth < hi)
        if s.sum():
            print(f"{res},{lo},{hi},{s.sum()},{g[s].sum() / g[band].sum():.3f},{np.average(kap_i[s] * R, weights=g[s]):.3f},{np.average(kap[s] * R, weights=g[s]):.3f}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--bins"]:
        for res in [int(a) for a in sys.argv[2:]]:
            bins(res)
        sys.exit()
    print("resolution,R_eff_over_R,G,K_particle,K_interface,K_interface_mean,force_particle,force_interface,force_interface_mean,perimeter,K_particle_band,K_interface_band,K_tangent,K_tangent_mean")
    for res in [int(a) for a in sys.argv[1:]] or [40, 60, 80, 120, 160, 240, 320]:
        run(res)
