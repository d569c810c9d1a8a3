#!/usr/bin/env bash
# One device call (~8 minutes): the checks of the changes made since the last GPU run (kernel
# loading with forces_2d's register cap, parity, the out-of-memory test, the droplet test; parity
# under fast math), the neighbour grid of m = 1 (the paper's 2h cells) against m = 2 and 3 cells
# per support (2D and 3D sweeps, the paper case, the stage split), the 2D force kernel's register
# cap, an Nsight Compute look at the neighbour loops where ncu is present, and the droplet sweep
# at the paper's resolution. Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|forces_2d|density_2d|forces_3d|block size" | tee -a "$L"
say "== GPU tests"
.gpu/params_layout 2>&1 | grep "test result" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
.gpu/checkpoint --nocapture 2>&1 | grep -E "test result|panicked|GPU out of memory" | tee -a "$L"
timeout 60 .gpu/droplet --nocapture --test-threads 1 2>&1 | grep -E "period|test result|panicked" | tee -a "$L"
timeout 60 .gpu/watchdog --test-threads 2 2>&1 | grep -E "test result|panicked" | tee -a "$L"
say "== parity: fast math; cells per support 2"
SPHGPU_NVRTC_OPTS=--use_fast_math .gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | sed 's/^/fast-math /' | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
for m in 1 2 3; do
  say "== paper case, 20000 of 400000 steps, m = $m"
  $S run $BASE -q --t-end 0.5 --set output.interval=0.5 --set particles.cells_per_support=$m --out /tmp/paper$m && summ /tmp/paper$m paper-b128-m$m | tee -a "$L"
done
for r in 72 80 255; do
  SPHGPU_NVRTC_OPTS="-DFORCES_2D_MAXNREG=$r" $S run $BASE -q --t-end 0.25 --set output.interval=0.25 --set particles.cells_per_support=2 --out /tmp/pr$r && summ /tmp/pr$r paper-b128-m2-maxnreg$r | tee -a "$L"
done
say "== stage split, paper case, 2000 steps, m = 1 and 2"
for m in 1 2; do
  $S run $BASE -v --t-end 0.05 --set output.interval=0.05 --set particles.cells_per_support=$m --out /tmp/prof 2>&1 | tail -9 | sed "s/^/m$m /" | tee -a "$L"
done
say "== 2D sweep, h/dr 2 and 1.3, m = 1, 2"
for m in 1 2; do
  timeout 60 $S bench --backends cuda --sizes 4096,262144,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --cells-per-support $m --out "$OUT/v/bench2d-m$m" 2>&1 | grep -E "^size" | sed "s/^/m$m /" | tee -a "$L"
done
say "== 3D sweep, h/dr 2 and 1.3, m = 1, 2"
for m in 1 2; do
  timeout 90 $S bench --dim 3 --backends cuda --sizes 1048576,16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768 --cells-per-support $m --out "$OUT/v/bench3d-m$m" 2>&1 | grep -E "^size" | sed "s/^/m$m /" | tee -a "$L"
done
say "== Re100 64^2 accuracy, m = 1, 2"
for m in 1 2; do
  timeout 40 $S validate cavity-re100 --backend cuda -q --set particles.cells_per_support=$m --out "$OUT/v/re100-m$m" 2>&1 | grep -iE "rms|pass|fail" | head -3 | sed "s/^/m$m /" | tee -a "$L"
done
NCU=$(command -v ncu || ls /usr/local/cuda/bin/ncu 2>/dev/null | head -1)
if [ -n "$NCU" ]; then
  say "== ncu: density_2d and forces_2d at 262,144, m = 2"
  timeout 100 "$NCU" --section SpeedOfLight --section Occupancy -k regex:"density_2d|forces_2d" --launch-skip 40 --launch-count 2 \
    $S run $BASE -q --t-end 2.5e-3 --set output.interval=2.5e-3 --set particles.cells_per_support=2 --out /tmp/ncu > "$OUT/ncu.txt" 2>&1
  grep -E "density_2d|forces_2d|Throughput|Duration|Achieved Occupancy|Registers Per|ERR|==PROF==" "$OUT/ncu.txt" | head -40 | tee -a "$L"
else
  say "no ncu on this machine"
fi
say "== droplet 120x120, the sigma sweep"
timeout 170 $S validate droplet --backend cuda -q --out "$OUT/v/droplet" 2>&1 | tail -12 | tee -a "$L"
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
