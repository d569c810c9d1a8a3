#!/usr/bin/env python3
# Shape and energy of droplet frames (sphgpu .vtu, 2D, cases/droplet.toml's unit box), one CSV row
# per frame (times from the run's particles.pvd): the deformation D = (Sxx - Syy)/(Sxx + Syy) about the drop's centroid, the centroid,
# the interface's Fourier amplitudes eps_n (n = 2..8) from the complex moments
# M_n = sum z^n dA over the drop (z = x + iy about the centroid; for r = R(1 + eps cos n theta)
# M_n = pi R^(n+2) eps to first order), the phase of the mode-2 moment (0: the x axis), the kinetic
# energy of the drop and of the gas, the rms and largest gas speed within 3 dr outside the drop,
# and the gas particles inside it (r < R - 2 dr from the centroid).
# Odd n and a mode-2 phase off 0 / 90 degrees break the start's symmetry, which the case keeps.
# Usage: frame_modes.py OUT.csv T_LAMB FRAME.vtu ... numpy only.
import numpy as np, re, base64, sys, os

def read(f):
    s = open(f).read()
    out = {}
    for m in re.finditer(r'<DataArray type="(\w+)" Name="(\w+)" NumberOfComponents="(\d+)" format="binary">([^<]*)</DataArray>', s):
        ty, name, nc, b = m.groups()
        raw = base64.b64decode(b)[4:]
        dt = {'Float32': np.float32, 'Float64': np.float64, 'UInt32': np.uint32, 'Int32': np.int32,
              'UInt8': np.uint8, 'Int64': np.int64, 'UInt64': np.uint64}[ty]
        a = np.frombuffer(raw, dtype=dt)
        out[name] = a.reshape(-1, int(nc)) if int(nc) > 1 else a
    m = re.search(r'<Points>\s*<DataArray type="(\w+)"[^>]*NumberOfComponents="3" format="binary">([^<]*)</DataArray>', s)
    raw = base64.b64decode(m.group(2))[4:]
    out['pos'] = np.frombuffer(raw, dtype=np.float32 if m.group(1) == 'Float32' else np.float64).reshape(-1, 3)
    out['time'] = float('nan')
    pvd = os.path.join(os.path.dirname(f), 'particles.pvd')
    if os.path.exists(pvd):
        for t, name in re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', open(pvd).read()):
            if name == os.path.basename(f):
                out['time'] = float(t)
    return out

def row(f, t_lamb):
    d = read(f)
    p = d['pos'].astype(np.float64); v = d['velocity'].astype(np.float64); ph = d['phase']
    N = int(round(np.sqrt(len(ph)))); dr = 1.0 / N
    drop = ph == 1; gas = ~drop
    c = p[drop, :2].mean(axis=0)
    z = (p[:, 0] - c[0]) + 1j * (p[:, 1] - c[1])
    zd = z[drop]
    sxx = np.sum(zd.real ** 2); syy = np.sum(zd.imag ** 2)
    D = (sxx - syy) / (sxx + syy)
    area = drop.sum() * dr * dr
    R = np.sqrt(area / np.pi)
    eps = {n: np.sum(zd ** n) * dr * dr / (np.pi * R ** (n + 2)) for n in range(2, 9)}
    sp2 = v[:, 0] ** 2 + v[:, 1] ** 2
    ke_d = 0.5 * 1.0 * dr * dr * sp2[drop].sum(); ke_g = 0.5 * 0.001 * dr * dr * sp2[gas].sum()
    r = np.abs(z)
    band = gas & (r > R) & (r < R + 3 * dr)
    inside = int((gas & (r < R - 2 * dr)).sum())
    out = dict(frame=os.path.basename(f), t=d['time'], t_over_T=d['time'] / t_lamb, D=D, cx=c[0], cy=c[1],
               phase2_deg=np.degrees(np.angle(eps[2])) / 2.0, ke_drop=ke_d, ke_gas=ke_g,
               gas_band_rms=np.sqrt(sp2[band].mean()) if band.any() else 0.0,
               gas_band_max=np.sqrt(sp2[band].max()) if band.any() else 0.0, gas_inside=inside)
    for n in range(2, 9):
        out['eps%d' % n] = abs(eps[n])
    return out

if __name__ == '__main__':
    out, t_lamb, frames = sys.argv[1], float(sys.argv[2]), sorted(sys.argv[3:])
    rows = [row(f, t_lamb) for f in frames]
    keys = list(rows[0].keys())
    with open(out, 'w') as fh:
        fh.write(','.join(keys) + '\n')
        for r in rows:
            fh.write(','.join(r[k] if isinstance(r[k], str) else ('%d' % r[k] if isinstance(r[k], int) else '%.6e' % r[k]) for k in keys) + '\n')
    for r in rows:
        print('%-14s t/T %.2f D %+.4f c (%.5f %.5f) ph2 %+6.1f eps3 %.1e eps4 %.1e eps5 %.1e eps6 %.1e KE d %.2e g %.2e gas band rms %.4f max %.4f in %d' % (
            r['frame'], r['t_over_T'], r['D'], r['cx'], r['cy'], r['phase2_deg'], r['eps3'], r['eps4'], r['eps5'], r['eps6'],
            r['ke_drop'], r['ke_gas'], r['gas_band_rms'], r['gas_band_max'], r['gas_inside']))
