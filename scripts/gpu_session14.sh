#!/usr/bin/env bash
# One device call (~5 minutes) at this version's kernels: packed positions in the neighbour loops
# (the default) against the component arrays (-DPOS_PACKED=0, the previous kernels' loads); the
# 3D single-phase box body capped at 64 registers (default) against unbounded (=255); a
# 56-register cap on the 2D body; threads per particle in the developing cavity flow; and the
# GPU tests of what changed. Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
# The packed positions (POS_PACKED) were removed after this run (slower), so the -DPOS_PACKED=0
# lines now measure the same kernels as the default; the 3D lines failed (1048576 is not a cube;
# gpu_session15.sh reran them); the log docs/results/gpu-run-h100-session14.log is the record.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|box" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
for t in grid analytic three_d cavity3d droplet; do
  timeout 70 .gpu/$t --test-threads 2 2>&1 | grep -E "test result|panicked|FAILED" | sed "s/^/$t /" | tee -a "$L"
done
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
say "== paper case, 20000 steps: packed (default), component arrays, packed + 2D cap 56; each IEEE and --fast-math"
for o in "" "-DPOS_PACKED=0" "-DFORCES_PLAIN_BOX_2D_MAXNREG=56"; do
  for f in "" "--fast-math"; do
    SPHGPU_NVRTC_OPTS="$o" $S run $BASE $f -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p && summ /tmp/p "paper [$o] [$f]" | tee -a "$L"
  done
done
SPHGPU_TPP=2 $S run $BASE --fast-math -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p && summ /tmp/p "paper [tpp 2] [--fast-math]" | tee -a "$L"
$S run $BASE -v --t-end 0.05 --set output.interval=0.05 --out /tmp/prof 2>&1 | tail -9 | tee -a "$L"
say "== 2D sweep: packed, component arrays"
for o in "" "-DPOS_PACKED=0"; do
  SPHGPU_NVRTC_OPTS="$o" timeout 60 $S bench --backends cuda --sizes 4096,262144,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --out "$OUT/v/bench2d$o" 2>&1 | grep -E "^size" | sed "s/^/[$o] /" | tee -a "$L"
done
B3="--dim 3 --backends cuda --sizes 1048576,16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768"
say "== 3D: default (packed, cap 64) twice, component arrays, unbounded, --fast-math"
for r in a b; do
  timeout 90 $S bench $B3 --out "$OUT/v/bench3d-default-$r" 2>&1 | grep -E "^size|rror" | sed "s/^/default-$r /" | tee -a "$L"
done
SPHGPU_NVRTC_OPTS=-DPOS_PACKED=0 timeout 90 $S bench $B3 --out "$OUT/v/bench3d-soa" 2>&1 | grep -E "^size|rror" | sed "s/^/soa /" | tee -a "$L"
SPHGPU_NVRTC_OPTS=-DFORCES_PLAIN_BOX_3D_MAXNREG=255 timeout 90 $S bench $B3 --out "$OUT/v/bench3d-unbounded" 2>&1 | grep -E "^size|rror" | sed "s/^/unbounded /" | tee -a "$L"
timeout 90 $S bench $B3 --fast-math --out "$OUT/v/bench3d-fast" 2>&1 | grep -E "^size|rror" | sed "s/^/fast /" | tee -a "$L"
say "== threads per particle in the developing cavity flow (Re 100 case file, dt 2.5e-5): 256^2 and 1024^2"
for t in 1 2 4; do
  SPHGPU_TPP=$t $S run cases/cavity_re100.toml --backend cuda --set particles.resolution=256 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5 --out /tmp/q && summ /tmp/q "256^2 tpp$t" | tee -a "$L"
done
for t in 1 2; do
  SPHGPU_TPP=$t $S run cases/cavity_re100.toml --backend cuda --set particles.resolution=1024 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.125 --set output.interval=0.125 --out /tmp/q && summ /tmp/q "1024^2 tpp$t" | tee -a "$L"
done
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
