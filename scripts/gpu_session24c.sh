#!/usr/bin/env bash
# Session 8, device call C (~5 minutes): the re-summed continuity density in validation on a GPU:
# the 2D Re 100 ladder 64 / 128 / 256 with both forms, the 3D Re 100 cube (spanwise-periodic)
# at 32 / 48 across with both forms, and the 3D Re 1000 cube at 64^3 with the continuity density
# (its summation record: docs/results/cavity3d-re1000-cuda.json, H200); then the spanwise-periodic
# 3D force kernel's register caps (session 6's last unrun check).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
LOG=log-c.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== 2D Re 100 ladder, both density forms"
$S validate cavity-re100 --backend cuda --block-size 128 -q --ladder 64,128,256 --densities summation,continuity --out /tmp/l2 2>&1 | tail -24 | tee -a "$L"
cp /tmp/l2/ladder.csv "$OUT/cavity-re100-ladder-density-cuda.csv" 2>/dev/null
say "== 3D Re 100 ladder, both density forms"
$S validate cavity3d-re100 --backend cuda --block-size 128 -q --ladder 32,48 --densities summation,continuity --out /tmp/l3 2>&1 | tail -16 | tee -a "$L"
cp /tmp/l3/ladder.csv "$OUT/cavity3d-re100-ladder-density-cuda.csv" 2>/dev/null
say "== 3D Re 1000 cube, 64^3, continuity density"
$S validate cavity3d-re1000 --backend cuda --block-size 128 -q --set 'density="continuity"' --out /tmp/r3 2>&1 | tail -3 | tee -a "$L"
cp /tmp/r3/validation.json "$OUT/cavity3d-re1000-continuity-cuda.json" 2>/dev/null
say "== the spanwise-periodic 3D cavity at 1,030,301 particles, h/dr 1.3, 400 steps: register caps"
P3="cases/cavity3d_re100.toml --backend cuda --block-size 128 -q --set particles.resolution=101 --set particles.h_over_dr=1.3 --dt 2.5e-5 --t-end 0.01 --set output.interval=0.01 --set output.vtk=false --set time.steady_tol=0"
for r in 0 64 72 0 64; do
  if [ "$r" = 0 ]; then unset SPHGPU_NVRTC_OPTS; else export SPHGPU_NVRTC_OPTS="--maxrregcount=$r"; fi
  $S run $P3 --out /tmp/p3 && summ /tmp/p3 "periodic-3d maxreg=$r" | tee -a "$L"
done
unset SPHGPU_NVRTC_OPTS
say "done"
