#!/usr/bin/env bash
# Session 10, one device call, most decisive first, each part writing to $OUT as it ends and
# skipped when the time left (BUDGET s from the start, default 560) cannot hold it, so a short
# call still brings back the first answers. Folds in the unrun 25a / 24b / 24d:
#  1. the CPU/GPU parity of the single-phase shifting body (7861c6e) and of the continuity
#     density with shifting (2fc2024);
#  2. the whole paper case (512^2, dt 2.5e-5, 400,000 steps) as a validation with the continuity
#     density and shifting A = 6 (issue 3's 60 s candidate; on the CPU it runs 256^2 to the end);
#  3. the 3D bench at 1M particles (issue 9's 700 M/s at h/dr 1.3), summation and the re-summed
#     continuity density, and the 2D one at 4M;
#  4. the whole paper case with the summation and shifting A = 6 (issue 5's 512^2);
#  5. the paper case's time per step (20,000 steps each): summation, continuity (re-summed every
#     32 steps), continuity + shifting, summation + shifting (the new body), summation again;
#  6. continuity + shifting + p_b 1 Pa whole; the CUDA resume tests; the gap to the summation.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
LOG=log-26.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 shifting 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
whole 100 'continuity-shift6:density="continuity" particles.shifting=6'
if [ "$(left)" -gt 45 ]; then
  say "== bench: 3D 1,030,301 and 2D 4,194,304 particles, h/dr 2 / 1.3, summation / continuity (re-summed every 32 steps)"
  for d in summation continuity; do
    timeout 40 $S bench --backends cuda --dim 3 --sizes 1030301 --h-over-dr 2,1.3 --block-sizes 128 --density $d -q --out /tmp/b3-$d 2>&1 | tail -3 | sed "s/^/3d $d /" | tee -a "$L"
  done
  for d in summation continuity; do
    [ "$(left)" -gt 60 ] && timeout 40 $S bench --backends cuda --sizes 4194304 --h-over-dr 2,1.3 --block-sizes 128 --density $d -q --out /tmp/b2-$d 2>&1 | tail -3 | sed "s/^/2d $d /" | tee -a "$L"
  done
  for f in /tmp/b[23]-*/*.csv; do cp "$f" "$OUT/v/$(basename "$(dirname "$f")")-$(basename "$f")" 2>/dev/null; done
fi
whole 120 'summation-shift6:particles.shifting=6'
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5"
say "== paper case, 20000 steps"
for v in sum cont cont-shift6 sum-shift6 sum; do
  [ "$(left)" -lt 20 ] && break
  case $v in
    sum) $S run $BASE --out /tmp/p ;;
    cont) $S run $BASE --set 'density="continuity"' --out /tmp/p ;;
    cont-shift6) $S run $BASE --set 'density="continuity"' --set particles.shifting=6 --out /tmp/p ;;
    sum-shift6) $S run $BASE --set particles.shifting=6 --out /tmp/p ;;
  esac
  summ /tmp/p "paper $v" | tee -a "$L"
done
whole 100 'continuity-shift6-pb1:density="continuity" particles.shifting=6 eos.background_pressure=1'
if [ "$(left)" -gt 60 ]; then
  timeout "$(( $(left) - 20 ))" .gpu/checkpoint --test-threads 1 gpu 2>&1 | grep -E "^test |test result|panicked" | tee -a "$L"
fi
if [ "$(left)" -gt 40 ]; then
  timeout "$(( $(left) - 10 ))" .gpu/cavity --test-threads 1 --nocapture shifting_stays_the_summation_density::cuda 2>&1 | grep -E "^test |test result|panicked|gap" | tee -a "$L"
fi
say "done"
