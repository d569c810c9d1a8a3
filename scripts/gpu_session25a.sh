#!/usr/bin/env bash
# Session 9, device call (~5 minutes): the continuity density with particle shifting (commit
# 2fc2024: the rate carries the density change of each applied shift) and the single-phase force
# body with shifting (forces_shift_*, commit 7861c6e):
#  1. their CPU/GPU parity tests and the CUDA resume with both;
#  2. the paper case's time per step (20,000 steps each): summation, continuity, continuity +
#     shifting A = 6, summation + shifting on the new body and on the general one
#     (SPHGPU_BODY=full, the previous choice);
#  3. the whole paper case (512^2, dt 2.5e-5, 400,000 steps) as a validation with the continuity
#     density and shifting A = 6 (on the CPU at 64^2: RMS 0.0029 / 0.0020), then with p_b 1 Pa too.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
LOG=log-25a.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 shifting 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
.gpu/checkpoint --test-threads 1 gpu 2>&1 | grep -E "^test |test result|panicked" | tee -a "$L"
.gpu/cavity --test-threads 1 --nocapture shifting_stays_the_summation_density::cuda 2>&1 | grep -E "^test |test result|panicked|gap" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5"
say "== paper case, 20000 steps"
for v in sum cont cont-shift6 sum-shift6 sum-shift6-full sum cont-shift6; do
  case $v in
    sum) $S run $BASE --out /tmp/p ;;
    cont) $S run $BASE --set 'density="continuity"' --out /tmp/p ;;
    cont-shift6) $S run $BASE --set 'density="continuity"' --set particles.shifting=6 --out /tmp/p ;;
    sum-shift6) $S run $BASE --set particles.shifting=6 --out /tmp/p ;;
    sum-shift6-full) SPHGPU_BODY=full $S run $BASE --set particles.shifting=6 --out /tmp/p ;;
  esac
  summ /tmp/p "paper $v" | tee -a "$L"
done
paper_case_variants 'continuity-shift6:density="continuity" particles.shifting=6' \
  'continuity-shift6-pb1:density="continuity" particles.shifting=6 eos.background_pressure=1'
say "done"
