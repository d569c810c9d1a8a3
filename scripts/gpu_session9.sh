#!/usr/bin/env bash
# One device call (~3 minutes on an H100, where it ran): the grid test on the GPU, the
# experimental neighbour list of the 2D force kernel (parity at 128 threads per block, the paper
# case, 4M particles; slower, removed after this run, so FORCES_NEIGHBOUR_LIST no longer exists),
# the 3D grid with m = 3 against m = 2 at 16.8M particles, and the Re = 10000 cavity at the
# paper's 512^2 to T = 90 L/U (stopped by the void check at 23.5 L/U).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
command -v mpirun ompi_info 2>&1 | tee -a "$L"; ls /opt 2>&1 | head -5 | tee -a "$L"
say "== grid test"
.gpu/grid --nocapture 2>&1 | grep -E "against|test result|panicked" | tee -a "$L"
say "== parity with the force neighbour list (128 threads per block)"
SPHGPU_BLOCK_SIZE=128 SPHGPU_NVRTC_OPTS=-DFORCES_NEIGHBOUR_LIST=1 .gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | sed 's/^/list /' | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
say "== paper case, 10000 steps: default, neighbour list, list + 80 registers"
$S run $BASE -q --t-end 0.25 --set output.interval=0.25 --out /tmp/p0 && summ /tmp/p0 paper-default | tee -a "$L"
SPHGPU_NVRTC_OPTS=-DFORCES_NEIGHBOUR_LIST=1 $S run $BASE -q --t-end 0.25 --set output.interval=0.25 --out /tmp/p1 && summ /tmp/p1 paper-list | tee -a "$L"
SPHGPU_NVRTC_OPTS="-DFORCES_NEIGHBOUR_LIST=1 -DFORCES_2D_MAXNREG=80" $S run $BASE -q --t-end 0.25 --set output.interval=0.25 --out /tmp/p2 && summ /tmp/p2 paper-list-r80 | tee -a "$L"
SPHGPU_NVRTC_OPTS=-DFORCES_NEIGHBOUR_LIST=1 $S run $BASE -v --t-end 0.05 --set output.interval=0.05 --out /tmp/p3 2>&1 | tail -9 | sed 's/^/list /' | tee -a "$L"
say "== 2D 4M, h/dr 2 and 1.3: default and neighbour list"
timeout 40 $S bench --backends cuda --sizes 262144,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --out "$OUT/v/b2d-default" 2>&1 | grep -E "^size" | sed "s/^/default /" | tee -a "$L"
SPHGPU_NVRTC_OPTS=-DFORCES_NEIGHBOUR_LIST=1 timeout 40 $S bench --backends cuda --sizes 262144,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --out "$OUT/v/b2d-list" 2>&1 | grep -E "^size" | sed "s/^/list /" | tee -a "$L"
say "== 3D, 16.8M, h/dr 2 and 1.3, m = 2, 3"
for m in 2 3; do
  timeout 60 $S bench --dim 3 --backends cuda --sizes 16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768 --cells-per-support $m --out "$OUT/v/b3d-m$m" 2>&1 | grep -E "^size|rror" | sed "s/^/m$m /" | tee -a "$L"
done
say "== cavity Re 10000, 512^2, T = 90 L/U"
timeout 330 $S validate cavity-re10000 --backend cuda -q --set time.t_end=90 --out "$OUT/v/re10000" 2>&1 | tail -6 | tee -a "$L"
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
