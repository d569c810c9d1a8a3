#!/usr/bin/env python3
# Picture of droplet frames (sphgpu .vtu, 2D, cases/droplet.toml's unit box): for each frame, the
# particles within 0.3 m of the centre coloured by pressure (drop particles ringed), and the top
# of the drop close up with velocity arrows (circles gas, squares drop). numpy + matplotlib.
# Usage: frame_plot.py OUT.png LABEL=FRAME.vtu ...  (session 31: the 120-across frames of
# scripts/gpu_session46.sh at 1.0 and 1.6 T_Lamb, docs/img/droplet_runaway_frames_120.png)
import sys, os
import numpy as np
import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from frame_modes import read

out, items = sys.argv[1], [a.split('=', 1) for a in sys.argv[2:]]
fig, ax = plt.subplots(2, len(items), figsize=(5.5 * len(items), 10), squeeze=False)
for j, (label, f) in enumerate(items):
    d = read(f); p = d['pos']; v = d['velocity']; ph = d['phase']; pr = d['pressure']
    m = (np.abs(p[:, 0] - 0.5) < 0.3) & (np.abs(p[:, 1] - 0.5) < 0.3)
    a = ax[0, j]
    sc = a.scatter(p[m, 0], p[m, 1], c=pr[m], s=2, cmap='coolwarm', vmin=-3, vmax=11)
    a.set_aspect('equal'); a.set_title('%s: pressure (Pa)' % label)
    fig.colorbar(sc, ax=a, shrink=0.8)
    z = (np.abs(p[:, 0] - 0.5) < 0.1) & (p[:, 1] > 0.62) & (p[:, 1] < 0.74)
    a = ax[1, j]
    for phase, mk in ((0, 'o'), (1, 's')):
        k = z & (ph == phase)
        a.scatter(p[k, 0], p[k, 1], c=pr[k], s=16, marker=mk, cmap='coolwarm', vmin=-3, vmax=11,
                  edgecolors='k' if phase else 'none', linewidths=0.3)
    a.quiver(p[z, 0], p[z, 1], v[z, 0], v[z, 1], scale=1, width=0.002)
    a.set_aspect('equal'); a.set_title('%s: top of the drop (o gas, [] drop; arrow 0.01 m = 0.01 m/s)' % label, fontsize=8)
plt.tight_layout(); plt.savefig(out, dpi=48)
