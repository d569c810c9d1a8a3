#!/usr/bin/env bash
# The CPU validation records behind the generated 3D tables of docs/validation.md (2-core
# development machine; ~8 minutes): the dam break at a/dr = 8, 10, 14 (and 10 without the
# tension clamp, which the watchdog stops) and the spanwise-periodic cube at 12 and 16 across with the 2D cavity beside it.
# Writes docs/results/*-cpu-N.json; then run `sphgpu docs`.
set -eu
S=${S:-target/release/sphgpu}
T=$(mktemp -d)
for n in 48 60 84; do
  $S validate dambreak3d --backend cpu -q --set particles.resolution=$n --out "$T/db$n" >/dev/null || true
  cp "$T/db$n/validation.json" "docs/results/dambreak3d-cpu-$n.json"
done
# without the tension clamp the watchdog stops the run (compression above 20% within ~35 steps)
$S validate dambreak3d --backend cpu -q --set particles.resolution=60 --set eos.clamp_negative=false --out "$T/db60nc" 2>&1 | tail -1 || true
for n in 12 16; do
  $S validate cavity3d-re100 --backend cpu -q --set particles.resolution=$n --out "$T/c3$n" >/dev/null || true
  cp "$T/c3$n/validation.json" "docs/results/cavity3d-re100-cpu-$n.json"
  $S validate cavity-re100 --backend cpu -q --set particles.resolution=$n --out "$T/c2$n" >/dev/null || true
  cp "$T/c2$n/validation.json" "docs/results/cavity-re100-cpu-$n.json"
done
rm -rf "$T"
