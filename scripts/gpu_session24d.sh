#!/usr/bin/env bash
# Session 8, the one-call fallback (~5 minutes) when the device time left allows a single start:
# the parts of 24a and 24b that decide issues 3 and 5, most decisive first, each writing its
# files to $OUT as it ends (what is there comes back if the call runs out of time):
#  1. the paper case's time per step: summation, continuity re-summed every 32 (the default),
#     continuity never re-summed (20,000 steps each);
#  2. the whole paper case (512^2, dt 2.5e-5, 400,000 steps) as a validation, continuity density,
#     p_b 1 Pa;
#  3. the same with the summation and particle shifting A = 6 (the best setting at 64^2 / 128^2
#     on the CPU, docs/stability.md);
#  4. the continuity density with p_b 1 Pa at c 20 m/s.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
LOG=log-d.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5"
say "== paper case, 20000 steps: summation / continuity re-summed every 32 / never re-summed"
for v in 'density="summation"' 'density_resum=32' 'density_resum=0'; do
  $S run $BASE --set 'density="continuity"' --set "$v" --out /tmp/p  # a later --set wins
  summ /tmp/p "paper $v" | tee -a "$L"
done
paper_case_variants 'continuity-pb1:density="continuity" eos.background_pressure=1' \
  'summation-shift6:particles.shifting=6' \
  'continuity-pb1-c20:density="continuity" eos.background_pressure=1 eos.sound_speed=20'
say "done"
