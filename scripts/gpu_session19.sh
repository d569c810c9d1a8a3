#!/usr/bin/env bash
# One device call (~7.5 minutes; written in session 5, run in session 6):
# the Re = 10000 cavity
# at the paper's 512^2 run to T = 170 L/U (the last version's run stopped at 118 L/U), with this
# version's kernels and automatic grid (x split 2). IEEE, 128 threads per block.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== cavity Re 10000, 512^2, T = 170 L/U"
timeout 570 $S validate cavity-re10000 --backend cuda --block-size 128 -q --set time.t_end=170 \
  --out "$OUT/v/re10000-t170" 2>&1 | tail -8 | tee -a "$L"
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
