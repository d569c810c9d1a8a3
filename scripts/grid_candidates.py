#!/usr/bin/env python3
"""Candidates per particle of the neighbour search (the rows of kernels/common.cuh, clipped along
x at whole cells) against neighbours within the support, on a lattice of spacing dr at a random
offset, averaged over random particle positions. Usage: scripts/grid_candidates.py (numpy)."""
import math
import numpy as np

rng = np.random.default_rng(0)


def candidates(dim, h_over_dr, m, sx, samples):
    h = 1.0
    dr = h / h_over_dr
    S = 2 * h  # support
    cy = S / m  # transverse cell
    cs = np.array([cy / sx] + [cy] * (dim - 1))  # x cells sx times narrower
    tot = acc = 0
    for _ in range(samples):
        xi = rng.random(dim) * 10
        off = rng.random(dim) * dr
        g = [np.arange(math.floor((xi[k] - S - cy) / dr), math.ceil((xi[k] + S + cy) / dr) + 1) * dr + off[k]
             for k in range(dim)]
        P = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, dim)
        cell = np.floor(P / cs).astype(int)
        ci = np.floor(xi / cs).astype(int)
        ok = np.ones(len(P), bool)
        gap2 = np.zeros(len(P))
        for k in range(1, dim):  # rows c - m ..= c + m, skipped beyond the support
            ok &= np.abs(cell[:, k] - ci[k]) <= m
            lo = cell[:, k] * cy
            gap2 += np.maximum(np.maximum(lo - xi[k], 0), np.maximum(xi[k] - (lo + cy), 0)) ** 2
        ok &= gap2 < S * S
        hw = np.sqrt(np.maximum(S * S - gap2, 0))  # the row's x clipping, at whole cells
        ok &= (cell[:, 0] >= np.floor((xi[0] - hw) / cs[0])) & (cell[:, 0] <= np.floor((xi[0] + hw) / cs[0]))
        r2 = ((P - xi) ** 2).sum(1)
        tot += ok.sum()
        acc += (ok & (r2 < S * S)).sum()
    return tot / samples, acc / samples


for dim, hr, m, sx in [(2, 2, 1, 1), (2, 2, 2, 1), (2, 2, 2, 2), (2, 2, 2, 4), (2, 1.3, 2, 1), (2, 1.3, 2, 2),
                       (3, 2, 2, 1), (3, 2, 2, 2), (3, 2, 2, 4), (3, 1.3, 2, 1), (3, 1.3, 2, 4)]:
    t, a = candidates(dim, hr, m, sx, 1000 if dim == 3 else 3000)
    print(f"{dim}D h/dr {hr}: m {m} s {sx}: {t:6.1f} candidates, {a:6.1f} neighbours ({a / t:.0%})")
