#!/usr/bin/env bash
# One short device call (~3 minutes) with this version's final binary: the GPU tests of what
# changed, the paper case (IEEE and --fast-math), and the 3D sweep at 1.03M (101^3) and 16.8M
# (256^3) particles with the single-phase box body capped at 64 registers (the default), twice,
# against the unbounded body (-DFORCES_PLAIN_BOX_3D_MAXNREG=255) and with --fast-math.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|box" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
for t in checkpoint grid three_d cavity3d dambreak; do
  timeout 60 .gpu/$t --test-threads 2 2>&1 | grep -E "test result|panicked|FAILED" | sed "s/^/$t /" | tee -a "$L"
done
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
say "== paper case, 20000 of 400000 steps: IEEE, --fast-math"
for f in "" "--fast-math"; do
  $S run $BASE $f -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p && summ /tmp/p "paper [$f]" | tee -a "$L"
done
B3="--dim 3 --backends cuda --sizes 1030301,16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768"
say "== 3D: default (cap 64) twice, unbounded, --fast-math"
for r in a b; do
  timeout 90 $S bench $B3 --out "$OUT/v/bench3d-default-$r" 2>&1 | grep -E "^size|rror" | sed "s/^/default-$r /" | tee -a "$L"
done
SPHGPU_NVRTC_OPTS=-DFORCES_PLAIN_BOX_3D_MAXNREG=255 timeout 90 $S bench $B3 --out "$OUT/v/bench3d-unbounded" 2>&1 | grep -E "^size|rror" | sed "s/^/unbounded /" | tee -a "$L"
timeout 90 $S bench $B3 --fast-math --out "$OUT/v/bench3d-fast" 2>&1 | grep -E "^size|rror" | sed "s/^/fast /" | tee -a "$L"
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
