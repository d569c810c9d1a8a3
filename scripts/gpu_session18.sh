#!/usr/bin/env bash
# One short device call (~1.5 minutes; written in session 5 and not run there: no device machine
# came), this version's final binary: the GPU tests of the slab exchange (on the device against the CPU
# backend; tests/mpi.rs with CUDA ranks), the paper case with the automatic x split, and MPI on
# one GPU at 262,144 particles (single process against 1 and 2 CUDA ranks, the particles now kept
# on the device). The sweeps ran in gpu_session17.sh.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|slab|own_maxima|block size" | tee -a "$L"
say "== GPU tests"
.gpu/params_layout 2>&1 | grep "test result" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
SPHGPU_EXE=.gpu/sphgpu-mpi SPHGPU_MPI_TEST_BACKEND=cuda timeout 150 .gpu/mpi --nocapture --test-threads 1 2>&1 \
  | grep -E "mpirun -n|test result|panicked|failed|error" | head -20 | sed "s/^/mpi-cuda /" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
say "== paper case, 20000 of 400000 steps, defaults"
$S run $BASE -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p && summ /tmp/p "paper" | tee -a "$L"
MB="cases/cavity_re100.toml --set particles.resolution=512 --dt 2.5e-5 --t-end 0.005 --set output.interval=0.005 --set output.vtk=false --set time.steady_tol=0"
MPIRUN="mpirun --allow-run-as-root --oversubscribe --bind-to none"
say "== MPI on one GPU: 262,144 particles, 200 steps, single process against 1 and 2 CUDA ranks"
$S run $MB --backend cuda --block-size 128 -q --out /tmp/m0 && msumm /tmp/m0 gpu-single | tee -a "$L"
for n in 1 2; do
  timeout 60 $MPIRUN -n $n .gpu/sphgpu-mpi mpi-run $MB --backend cuda --block-size 128 -q --balance-every 50 --out /tmp/mg$n > /tmp/mg$n.log 2>&1 \
    && msumm /tmp/mg$n gpu-ranks | tee -a "$L" || tail -3 /tmp/mg$n.log | tee -a "$L"
done
cp /tmp/mg2/summary.json "$OUT/v/mpi-gpu-2ranks-summary.json" 2>/dev/null
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
