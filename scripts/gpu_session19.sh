#!/usr/bin/env bash
# One device call (~9.5 minutes; not run when this was written, see the closing note): the Re = 10000 cavity at the paper's 512^2 run towards a true
# steady state (T = 240 L/U; the windowed steady-state test may stop it earlier), with the x split
# of the neighbour grid (s = 2, the automatic choice in 2D after this session). IEEE, 128 threads.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== cavity Re 10000, 512^2, T = 240 L/U, x split 2"
timeout 575 $S validate cavity-re10000 --backend cuda --block-size 128 -q --set time.t_end=240 --set particles.x_split=2 \
  --out "$OUT/v/re10000-t240" 2>&1 | tail -8 | tee -a "$L"
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
