#!/usr/bin/env bash
# One device call (~8 minutes): checks of this version's kernels on the GPU (the single-phase
# and no-periodic force and density bodies: tests, parity, reload), the paper case and the 2D/3D
# sweeps against the full bodies (SPHGPU_BODY=full) in the same call, register-cap and
# thread-group variants, then MPI on the GPU machine: the MPI tests with CUDA ranks, CUDA ranks
# sharing the one GPU against a single process (the halo and staging overhead), and CPU ranks on
# its 16 cores. Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
nproc | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|forces|density|block size" | tee -a "$L"
say "== GPU tests"
.gpu/params_layout 2>&1 | grep "test result" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
.gpu/grid --nocapture 2>&1 | grep -E "test result|panicked" | tee -a "$L"
for t in analytic checkpoint watchdog three_d cavity3d dambreak; do
  timeout 90 .gpu/$t --test-threads 2 2>&1 | grep -E "test result|panicked|FAILED" | sed "s/^/$t /" | tee -a "$L"
done
timeout 70 .gpu/droplet --nocapture --test-threads 1 2>&1 | grep -E "period|test result|panicked" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --set particles.cells_per_support=2"
say "== paper case, 20000 of 400000 steps: new bodies, full bodies (previous kernels)"
$S run $BASE --block-size 128 -q --t-end 0.5 --set output.interval=0.5 --out /tmp/pa && summ /tmp/pa paper-b128 | tee -a "$L"
SPHGPU_BODY=full $S run $BASE --block-size 128 -q --t-end 0.5 --set output.interval=0.5 --out /tmp/pb && summ /tmp/pb paper-b128-full | tee -a "$L"
say "== paper case variants, 10000 steps"
for v in "b128" "b64" "b256" "b128 SPHGPU_TPP=2" "b128 SPHGPU_NVRTC_OPTS=-DFORCES_PLAIN_2D_MAXNREG=56" "b128 SPHGPU_NVRTC_OPTS=-DFORCES_PLAIN_2D_MAXNREG=48" "b256 SPHGPU_NVRTC_OPTS=-DFORCES_PLAIN_2D_MAXNREG=48"; do
  b=${v%% *}; b=${b#b}; e=""; [ "$v" != "b$b" ] && e=${v#* }
  env $e $S run $BASE --block-size $b -q --t-end 0.25 --set output.interval=0.25 --out /tmp/pv && summ /tmp/pv "paper-$(echo $v | tr ' =' '_:')" | tee -a "$L"
done
say "== stage split, 2000 steps: new, full"
$S run $BASE --block-size 128 -v --t-end 0.05 --set output.interval=0.05 --out /tmp/prof 2>&1 | tail -9 | sed "s/^/new /" | tee -a "$L"
SPHGPU_BODY=full $S run $BASE --block-size 128 -v --t-end 0.05 --set output.interval=0.05 --out /tmp/prof 2>&1 | tail -9 | sed "s/^/full /" | tee -a "$L"
say "== 2D sweep, h/dr 2 and 1.3: new, full"
for body in new full; do
  [ $body = full ] && export SPHGPU_BODY=full
  timeout 60 $S bench --backends cuda --sizes 4096,262144,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --out "$OUT/v/bench2d-$body" 2>&1 | grep -E "^size" | sed "s/^/$body /" | tee -a "$L"
  unset SPHGPU_BODY
done
say "== MPI: versions, the MPI tests with CUDA ranks"
(mpirun --version 2>&1 | head -1; ompi_info --parsable --all 2>/dev/null | grep -E "mpi_built_with_cuda_support:value|ompi:version:full") | tee -a "$L"
ldd .gpu/sphgpu-mpi | grep -E "mpi|not found" | tee -a "$L"
SPHGPU_EXE=.gpu/sphgpu-mpi SPHGPU_MPI_TEST_BACKEND=cuda timeout 150 .gpu/mpi --nocapture --test-threads 1 2>&1 | grep -E "mpirun -n|rank:|test result|panicked|failed|error" | head -20 | tee -a "$L"
MB="cases/cavity_re100.toml --set particles.resolution=512 --dt 2.5e-5 --t-end 0.005 --set output.interval=0.005 --set output.vtk=false --set time.steady_tol=0"
MPIRUN="mpirun --allow-run-as-root --oversubscribe --bind-to none"
say "== MPI on one GPU: 262,144 particles, 200 steps, single process against 1, 2, 4 CUDA ranks"
$S run $MB --backend cuda --block-size 128 -q --out /tmp/m0 && msumm /tmp/m0 gpu-single | tee -a "$L"
for n in 1 2 4; do
  timeout 90 $MPIRUN -n $n .gpu/sphgpu-mpi mpi-run $MB --backend cuda --block-size 128 -q --balance-every 50 --out /tmp/mg$n > /tmp/mg$n.log 2>&1 && msumm /tmp/mg$n gpu-ranks | tee -a "$L" || tail -3 /tmp/mg$n.log | tee -a "$L"
done
say "== MPI, CPU ranks on 16 cores, 262,144 particles, 100 steps: strong scaling"
MC="cases/cavity_re100.toml --set particles.resolution=512 --dt 2.5e-5 --t-end 0.0025 --set output.interval=0.0025 --set output.vtk=false --set time.steady_tol=0 --backend cpu -q"
$S run $MC --out /tmp/c0 && msumm /tmp/c0 cpu-single-16threads | tee -a "$L"
for n in 1 2 4 8 16; do
  t=$((16 / n))
  RAYON_NUM_THREADS=$t timeout 90 $MPIRUN -x RAYON_NUM_THREADS -n $n .gpu/sphgpu-mpi mpi-run $MC --balance-every 25 --out /tmp/mc$n > /tmp/mc$n.log 2>&1 && msumm /tmp/mc$n "cpu-ranks-threads$t" | tee -a "$L" || tail -3 /tmp/mc$n.log | tee -a "$L"
done
say "== 3D sweep, 16.8M, h/dr 2 and 1.3: new, full"
for body in new full; do
  [ $body = full ] && export SPHGPU_BODY=full
  timeout 75 $S bench --dim 3 --backends cuda --sizes 16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768 --out "$OUT/v/bench3d-$body" 2>&1 | grep -E "^size|rror" | sed "s/^/$body /" | tee -a "$L"
  unset SPHGPU_BODY
done
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
