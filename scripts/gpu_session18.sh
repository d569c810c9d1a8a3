#!/usr/bin/env bash
# One device call (~5.5 minutes; written in session 5, first run in session 6), this version's final
# binary:
# - all GPU tests (the automatic x split is new since they last ran), with the slab exchange's
#   (the device path against the CPU backend) and tests/mpi.rs with CUDA ranks;
# - the paper case with the automatic x split, with each of --fast-math's NVRTC options alone,
#   and with other threads per particle in the density pass (SPHGPU_TPP_DENSITY: slower, and removed
#   after this run; its rows need a binary of commit de65f27);
# - MPI on one GPU at 262,144 particles: single process against 1, 2 and 4 CUDA ranks, the
#   particles now kept on the device;
# - the 3D cavity at 1M particles: stage split, threads per particle, Nsight Compute on the
#   neighbour loops.
# The sweeps ran in gpu_session17.sh. Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|slab|own_maxima|block size" | tee -a "$L"
say "== GPU tests"
.gpu/params_layout 2>&1 | grep "test result" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
for t in grid checkpoint analytic watchdog three_d cavity3d dambreak cavity droplet; do
  timeout 90 .gpu/$t --test-threads 2 2>&1 | grep -E "test result|panicked|FAILED" | sed "s/^/$t /" | tee -a "$L"
done
SPHGPU_EXE=.gpu/sphgpu-mpi SPHGPU_MPI_TEST_BACKEND=cuda timeout 150 .gpu/mpi --nocapture --test-threads 1 2>&1 \
  | grep -E "mpirun -n|test result|panicked|failed|error" | head -20 | sed "s/^/mpi-cuda /" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
say "== paper case, 20000 of 400000 steps, defaults"
$S run $BASE -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p && summ /tmp/p "paper" | tee -a "$L"
say "== paper case, where --fast-math's gain comes from: each of its three NVRTC options alone"
for o in -prec-sqrt=false -prec-div=false -ftz=true; do
  SPHGPU_NVRTC_OPTS=$o $S run $BASE -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p && summ /tmp/p "paper $o" | tee -a "$L"
done
say "== paper case, threads per particle of the density pass alone (forces keep 2): 1, 4, 8"
for t in 1 4 8; do
  SPHGPU_TPP_DENSITY=$t $S run $BASE -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p && summ /tmp/p "paper density-tpp=$t" | tee -a "$L"
done
MB="cases/cavity_re100.toml --set particles.resolution=512 --dt 2.5e-5 --t-end 0.005 --set output.interval=0.005 --set output.vtk=false --set time.steady_tol=0"
MPIRUN="mpirun --allow-run-as-root --oversubscribe --bind-to none"
say "== MPI on one GPU: 262,144 particles, 200 steps, single process against 1, 2 and 4 CUDA ranks"
$S run $MB --backend cuda --block-size 128 -q --out /tmp/m0 && msumm /tmp/m0 gpu-single | tee -a "$L"
for n in 1 2 4; do
  timeout 60 $MPIRUN -n $n .gpu/sphgpu-mpi mpi-run $MB --backend cuda --block-size 128 -q --balance-every 50 --out /tmp/mg$n > /tmp/mg$n.log 2>&1 \
    && msumm /tmp/mg$n gpu-ranks | tee -a "$L" || tail -3 /tmp/mg$n.log | tee -a "$L"
done
say "== 3D stage split at 1,030,301 particles (101^3), h/dr 2 and 1.3, automatic x split"
for hr in 2 1.3; do
  $S run cases/cavity3d_re100.toml --backend cuda --block-size 128 -v --set particles.resolution=101 \
    --set particles.h_over_dr=$hr --t-end 0.1 --set output.interval=0.1 --set output.vtk=false \
    --set time.steady_tol=0 --out /tmp/p3 2>&1 | tail -9 | sed "s/^/3d h\/dr=$hr /" | tee -a "$L"
done
say "== 3D at 1,030,301 particles, h/dr 1.3: threads per particle 1 (automatic), 2, 4"
for t in 1 2 4; do
  SPHGPU_TPP=$t timeout 60 $S bench --dim 3 --backends cuda --sizes 1030301 --h-over-dr 1.3 --block-size 128 \
    --block-sizes 128 --block-sweep-n 32768 --out "$OUT/v/bench3d-1m-tpp$t" 2>&1 | grep -E "^size|rror" | sed "s/^/tpp=$t /" | tee -a "$L"
done
NCU=$(command -v ncu || ls /usr/local/cuda*/bin/ncu 2>/dev/null | head -1)
if [ -n "$NCU" ]; then
  say "== Nsight Compute, 3D 1M h/dr 1.3: the density and force kernels of one step"
  SPHGPU_REQUIRE_GPU=1 timeout 120 $NCU --section SpeedOfLight --section Occupancy --section LaunchStats \
    -k regex:"density|forces" -c 2 $S run cases/cavity3d_re100.toml --backend cuda --block-size 128 -q \
    --set particles.resolution=101 --set particles.h_over_dr=1.3 --t-end 0.001 --set output.interval=0.001 \
    --set output.vtk=false --set time.steady_tol=0 --out /tmp/p4 > "$OUT/ncu-3d-1m.txt" 2>&1
  grep -E "^  [a-z_0-9]+\(|Duration|Compute \(SM\) Throughput|Memory Throughput|Achieved Occupancy|Registers Per|Theoretical Occupancy" \
    "$OUT/ncu-3d-1m.txt" | tee -a "$L"
else
  say "no ncu on this machine"
fi
cp /tmp/mg2/summary.json "$OUT/v/mpi-gpu-2ranks-summary.json" 2>/dev/null
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
