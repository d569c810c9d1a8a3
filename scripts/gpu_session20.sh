#!/usr/bin/env bash
# One device call (~3 minutes): the register cap of the 3D kernels. Nsight Compute (session 18)
# put forces_plain_3d (the spanwise-periodic cube of the 3D benchmark) at 84 registers, 31%
# theoretical occupancy, against 64 for the capped plain box body. NVRTC's --maxrregcount caps
# every kernel without its own __maxnreg__ (SPHGPU_NVRTC_OPTS).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
B3="--dim 3 --backends cuda --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768"
say "== 3D at 1,030,301 particles: no cap, then --maxrregcount 80, 72, 64, 56, 48"
for r in 0 80 72 64 56 48; do
  if [ "$r" = 0 ]; then unset SPHGPU_NVRTC_OPTS; else export SPHGPU_NVRTC_OPTS="--maxrregcount=$r"; fi
  timeout 60 $S bench $B3 --sizes 1030301 --out "$OUT/v/b3-1m-r$r" 2>&1 | grep -E "^size|rror" | sed "s/^/maxreg=$r /" | tee -a "$L"
done
say "== 3D at 16,777,216 particles: no cap and --maxrregcount 64"
for r in 0 64; do
  if [ "$r" = 0 ]; then unset SPHGPU_NVRTC_OPTS; else export SPHGPU_NVRTC_OPTS="--maxrregcount=$r"; fi
  timeout 100 $S bench $B3 --sizes 16777216 --out "$OUT/v/b3-16m-r$r" 2>&1 | grep -E "^size|rror" | sed "s/^/maxreg=$r /" | tee -a "$L"
done
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
