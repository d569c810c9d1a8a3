#!/usr/bin/env bash
# One device call (~8 minutes): the Re = 10000 cavity at the paper's 512^2 (the case file, with
# its background pressure of 1 Pa) run to T = 140 L/U instead of 60, to see whether the core's
# spin-up closes the gap to Ghia (the 60 L/U run: RMS u 0.0827, kinetic energy still +6% over the
# last 10 L/U). This version's kernels, IEEE, 128 threads per block.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== cavity Re 10000, 512^2, T = 140 L/U"
timeout 500 $S validate cavity-re10000 --backend cuda --block-size 128 -q --set time.t_end=140 --out "$OUT/v/re10000-t140" 2>&1 | tail -8 | tee -a "$L"
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
