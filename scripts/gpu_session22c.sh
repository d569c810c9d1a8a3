#!/usr/bin/env bash
# A third short device call of session 7 (~4 minutes; not run: too little device time was left): the continuity density re-summed every
# `density_resum` steps (default 32), after calls 22a/22b showed its corner density drifting to
# +20% at 512^2: the paper case's time per step with 0 / 32 and the summation, then the paper's
# timing case run as a validation (512^2, dt 2.5e-5, 400,000 steps, background pressure 1 Pa),
# and the periodic 3D force kernel's register caps (the one check of session 6's unrun script not covered by 22a/22b).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 continuity 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5"
say "== paper case, 20000 steps: summation / continuity re-summed every 32 / continuity never re-summed"
for v in 'density="summation"' 'density_resum=32' 'density_resum=0' 'density="summation"' 'density_resum=32'; do
  $S run $BASE --set 'density="continuity"' --set "$v" --out /tmp/p  # a later --set wins
  summ /tmp/p "paper $v" | tee -a "$L"
done
say "== the paper's timing case as a validation, background pressure 1 Pa, continuity re-summed every 32"
V="cavity-re100 --backend cuda --block-size 128 -q --set particles.resolution=512 --set time.dt=2.5e-5 --set time.steady_tol=0 --set output.vtk=false --set eos.background_pressure=1"
$S validate $V --set 'density="continuity"' --out /tmp/pc 2>&1 | tail -2 | tee -a "$L"
cp /tmp/pc/validation.json "$OUT/paper-case-pb1-continuity-resum32.json" 2>/dev/null
cp /tmp/pc/diagnostics.csv "$OUT/paper-case-pb1-continuity-resum32-diagnostics.csv"
say "== the spanwise-periodic 3D cavity at 1,030,301 particles, h/dr 1.3, 400 steps: register caps"
# (written in session 6 and not run; its other checks ran in 22a/22b)
P3="cases/cavity3d_re100.toml --backend cuda --block-size 128 -q --set particles.resolution=101 --set particles.h_over_dr=1.3 --dt 2.5e-5 --t-end 0.01 --set output.interval=0.01 --set output.vtk=false --set time.steady_tol=0"
for r in 0 64 72 0 64; do
  if [ "$r" = 0 ]; then unset SPHGPU_NVRTC_OPTS; else export SPHGPU_NVRTC_OPTS="--maxrregcount=$r"; fi
  $S run $P3 --out /tmp/p3 && summ /tmp/p3 "periodic-3d maxreg=$r" | tee -a "$L"
done
unset SPHGPU_NVRTC_OPTS
say "done"
