#!/usr/bin/env bash
# Stage the release binary and the GPU-relevant test executables into .gpu/ (git-ignored) for the
# device machine: cargo build --release --all-targets first.
set -eu
rm -rf .gpu && mkdir -p .gpu
cp target/release/sphgpu .gpu/
for t in cavity parity params_layout droplet analytic checkpoint watchdog three_d cavity3d dambreak grid; do
  f=$(cargo test --release --no-run --message-format=json 2>/dev/null | python3 -c "
import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get('reason')=='compiler-artifact' and m['target']['name']=='$t' and m.get('executable'):
        print(m['executable'])")
  cp "$f" ".gpu/$t"
done
strip .gpu/*
du -sh .gpu
