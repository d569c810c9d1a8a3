#!/usr/bin/env bash
# Session 24's plan for a short device call on an H100 (BUDGET s from the start, default 240):
# the 60 s paper case that passed on an H200 (the continuity density with 2 Pa background
# pressure: 53.9 s with --fast-math, 63.7 s IEEE), timed on the card the target names, with
# the H100 baseline of session 22a first (20,000 steps of the summation and of the continuity
# density, 0.1973 and 0.1445 ms/step then), so the cards are compared in one call.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT: log-35.txt and paper-cases.tgz.
set -u -o pipefail
LOG=log-35.txt . "$(dirname "$0")/gpu_env.sh"
BUDGET=${BUDGET:-240}
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
for d in summation continuity; do
  say "== 20,000 steps of the paper case, density $d"
  rm -rf /tmp/p20k
  $S run cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --block-size 128 \
    --t-end 0.5 --set "density=\"$d\"" --set output.vtk=false -q --out /tmp/p20k 2>&1 | tail -2 | tee -a "$L"
  summ /tmp/p20k "20k $d" | tee -a "$L"
done
whole 75 'continuity-pb2-fast-h100:density="continuity" eos.background_pressure=2 --fast-math'
whole 85 'continuity-pb2-h100:density="continuity" eos.background_pressure=2'
whole 75 'continuity-pb2-fast-h100-rep:density="continuity" eos.background_pressure=2 --fast-math'
say "done"
