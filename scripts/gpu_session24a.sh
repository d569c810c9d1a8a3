#!/usr/bin/env bash
# Session 8, device call A (~4 minutes): the continuity density re-summed every `density_resum`
# steps (default 32) on a GPU, which session 7 wrote (as gpu_session22c.sh, never run; replaced by
# this script and the register caps in gpu_session24c.sh):
# its parity, the paper case's time per step with the summation / re-summed every 32 / never
# re-summed (20,000 steps each, the summation timed twice as the same call's baseline), then the
# paper's timing case (512^2, dt 2.5e-5, 400,000 steps) run as a validation with the continuity
# density, background pressure 1 Pa, at the scene's sound speed 10 m/s and at 20 m/s (dt 2.5e-5 is
# half the CFL limit 0.25 h / c even at 20 m/s, so the faster sound costs no steps there).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
LOG=log-a.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 continuity 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5"
say "== paper case, 20000 steps: summation / continuity re-summed every 32 / never re-summed"
for v in 'density="summation"' 'density_resum=32' 'density_resum=0' 'density="summation"' 'density_resum=32'; do
  $S run $BASE --set 'density="continuity"' --set "$v" --out /tmp/p  # a later --set wins
  summ /tmp/p "paper $v" | tee -a "$L"
done
paper_case_variants 'continuity-pb1-c10:density="continuity" eos.background_pressure=1 eos.sound_speed=10' \
  'continuity-pb1-c20:density="continuity" eos.background_pressure=1 eos.sound_speed=20'
say "done"
