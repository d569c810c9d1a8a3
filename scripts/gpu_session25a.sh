#!/usr/bin/env bash
# Session 9, device call (~3 minutes): the single-phase force body with shifting (forces_shift_*,
# commit 7861c6e): its CPU/GPU parity test, then the paper case's time per step with shifting
# A = 6 on the new body and on the general one (SPHGPU_BODY=full, the previous choice), and the
# plain body without shifting as the baseline, 20,000 steps each, alternated; then the 3D cube at
# 1M particles (h/dr 1.3) with shifting on both bodies.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
LOG=log-25a.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 shifting 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5"
say "== paper case, 20000 steps: shifting 6 on the single-phase body / the general body; no shifting"
for v in shift full none shift full; do
  case $v in
    shift) SPHGPU_BODY= $S run $BASE --set particles.shifting=6 --out /tmp/p ;;
    full) SPHGPU_BODY=full $S run $BASE --set particles.shifting=6 --out /tmp/p ;;
    none) $S run $BASE --out /tmp/p ;;
  esac
  summ /tmp/p "paper $v" | tee -a "$L"
done
say "== 3D cube, 1,030,301 particles, h/dr 1.3, 400 steps, shifting 6: single-phase body / general"
P3="cases/cavity3d_re1000.toml --backend cuda --block-size 128 -q --set particles.resolution=101 --set particles.h_over_dr=1.3 --dt 2.5e-5 --t-end 0.01 --set output.interval=0.01 --set output.vtk=false --set time.steady_tol=0 --set particles.shifting=6"
for v in shift full shift full; do
  if [ $v = full ]; then export SPHGPU_BODY=full; else unset SPHGPU_BODY; fi
  $S run $P3 --out /tmp/p3 && summ /tmp/p3 "3d $v" | tee -a "$L"
done
unset SPHGPU_BODY
say "done"
