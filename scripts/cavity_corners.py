#!/usr/bin/env python3
"""Pressure at the lid corners of a cavity frame (docs/stability.md, "The lid corners at high
resolution"): the lowest and highest particle pressures with their positions and velocities,
and in rings around the upstream (0, 1) and downstream (1, 1) corners the particle count and the
mean, extremes and standard deviation of the pressure. Usage (numpy):
  sphgpu run cases/cavity_re100.toml --backend cpu --set time.steady_tol=0 --out DIR
  scripts/cavity_corners.py DIR/frame_00100.vtu"""
import base64
import re
import struct
import sys

import numpy as np

TYPES = {"Float32": np.float32, "Float64": np.float64, "Int32": np.int32, "UInt32": np.uint32,
         "Int64": np.int64, "UInt8": np.uint8}


def read_vtu(path):
    """The DataArrays of an sphgpu .vtu (base64 binary, UInt32 byte-count header) by name."""
    text = open(path).read()
    out = {}
    pat = r'<DataArray type="(\w+)" Name="(\w+)"(?: NumberOfComponents="(\d+)")? format="binary">([^<]*)</DataArray>'
    for m in re.finditer(pat, text):
        kind, name, comps, data = m.groups()
        raw = base64.b64decode(data.strip())
        nbytes = struct.unpack("<I", raw[:4])[0]
        a = np.frombuffer(raw[4:4 + nbytes], dtype=TYPES[kind])
        out[name] = a.reshape(-1, int(comps)) if comps and int(comps) > 1 else a
    return out


def main(path):
    d = read_vtu(path)
    x, p, v = d["Points"], d["pressure"], d["velocity"]
    order = np.argsort(p)
    for title, idx in (("lowest", order[:6]), ("highest", order[-6:])):
        print(title + ":")
        for i in idx:
            print("  %.3f Pa at (%.4f, %.4f), v = (%.3f, %.3f)" % (p[i], x[i, 0], x[i, 1], v[i, 0], v[i, 1]))
    for name, c in (("upstream (0, 1)", (0.0, 1.0)), ("downstream (1, 1)", (1.0, 1.0))):
        r = np.hypot(x[:, 0] - c[0], x[:, 1] - c[1])
        for lo, hi in ((0, 0.01), (0.01, 0.02), (0.02, 0.05), (0.05, 0.1), (0.1, 0.2)):
            m = (r >= lo) & (r < hi)
            if m.any():
                print("%s r in [%.2f, %.2f) m: %d particles, p mean %.3f min %.3f max %.3f std %.3f Pa"
                      % (name, lo, hi, m.sum(), p[m].mean(), p[m].min(), p[m].max(), p[m].std()))
            else:
                print("%s r in [%.2f, %.2f) m: no particle" % (name, lo, hi))


if __name__ == "__main__":
    main(sys.argv[1])
