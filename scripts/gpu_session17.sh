#!/usr/bin/env bash
# One device call (~5 minutes): the GPU tests of this binary (the last session's host changes,
# never run on a GPU, and the new x split of the neighbour grid), then the x split
# (particles.x_split = s: grid cells along x s times narrower than the transverse ones) on the
# paper case, the 2D sweep and the 3D sweep, s = 1 (the previous grid), 2 and 4, and m = 3 with
# s = 2 in 2D. IEEE kernels unless marked, 128 threads per block.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|plain_box|block size" | tee -a "$L"
say "== GPU tests"
.gpu/params_layout 2>&1 | grep "test result" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
.gpu/grid --nocapture --test-threads 1 2>&1 | grep -E "s = |test result|panicked" | tee -a "$L"
for t in checkpoint analytic watchdog three_d cavity3d dambreak cavity; do
  timeout 90 .gpu/$t --test-threads 2 2>&1 | grep -E "test result|panicked|FAILED" | sed "s/^/$t /" | tee -a "$L"
done
SPHGPU_EXE=.gpu/sphgpu-mpi SPHGPU_MPI_TEST_BACKEND=cuda \
  timeout 120 .gpu/mpi --test-threads 1 2>&1 | grep -E "test result|panicked|FAILED" | sed "s/^/mpi-cuda /" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
say "== paper case, 20000 of 400000 steps: m = 2 with s = 1, 2, 4; m = 3 with s = 2; --fast-math s = 1, 2, 4"
for g in "2 1" "2 2" "2 4" "3 2" "3 4"; do
  set -- $g
  $S run $BASE -q --t-end 0.5 --set output.interval=0.5 --set particles.cells_per_support=$1 --set particles.x_split=$2 --out /tmp/p \
    && summ /tmp/p "paper m=$1 s=$2" | tee -a "$L"
done
for s in 1 2 4; do
  $S run $BASE -q --fast-math --t-end 0.5 --set output.interval=0.5 --set particles.x_split=$s --out /tmp/p \
    && summ /tmp/p "paper fast-math s=$s" | tee -a "$L"
done
$S run $BASE -v --t-end 0.05 --set output.interval=0.05 --set particles.x_split=4 --out /tmp/prof 2>&1 | tail -9 | sed "s/^/s=4 /" | tee -a "$L"
B2="--backends cuda --sizes 65536,262144,1048576,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096"
say "== 2D sweep, s = 1, 2, 4 (m automatic), m = 3 s = 2"
for s in 1 2 4; do
  timeout 90 $S bench $B2 --x-split $s --out "$OUT/v/bench2d-s$s" 2>&1 | grep -E "^size|rror" | sed "s/^/s=$s /" | tee -a "$L"
done
timeout 90 $S bench $B2 --cells-per-support 3 --x-split 2 --out "$OUT/v/bench2d-m3-s2" 2>&1 | grep -E "^size|rror" | sed "s/^/m=3 s=2 /" | tee -a "$L"
B3="--dim 3 --backends cuda --sizes 1030301,16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768"
say "== 3D sweep, s = 1, 2, 4"
for s in 1 2 4; do
  timeout 90 $S bench $B3 --x-split $s --out "$OUT/v/bench3d-s$s" 2>&1 | grep -E "^size|rror" | sed "s/^/s=$s /" | tee -a "$L"
done
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
