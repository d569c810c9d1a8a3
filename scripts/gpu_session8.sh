#!/usr/bin/env bash
# One device call (~7 minutes): the neighbour grid's crossover between m = 1 and m = 2 cells per
# support in 2D (N = 4096 ... 262,144) and its effect in 3D (2M and 16.8M), the 2D force kernel's
# register cap (64 against 72), the watchdog tests after the clipping fix, the paper case with the
# automatic grid, and the droplet period against resolution on the GPU (80, 100, 120, 160 across).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== watchdog and parity tests"
timeout 60 .gpu/watchdog --test-threads 2 2>&1 | grep -E "test result|panicked" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
say "== 2D crossover, h/dr 2, register cap 64 and 72"
for r in 64 72; do for m in 1 2; do
  SPHGPU_NVRTC_OPTS="-DFORCES_2D_MAXNREG=$r" timeout 60 $S bench --backends cuda --sizes 4096,16384,65536,262144 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --cells-per-support $m --out "$OUT/v/b2d-r$r-m$m" 2>&1 | grep -E "^size" | sed "s/^/cap$r m$m /" | tee -a "$L"
done; done
say "== 3D, h/dr 2 and 1.3, m = 1, 2"
for m in 1 2; do
  timeout 150 $S bench --dim 3 --backends cuda --sizes 32768,2097152,16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768 --cells-per-support $m --out "$OUT/v/b3d-m$m" 2>&1 | grep -E "^size|rror" | sed "s/^/m$m /" | tee -a "$L"
done
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
say "== paper case, 20000 of 400000 steps, automatic grid"
$S run $BASE -q --t-end 0.5 --set output.interval=0.5 --out /tmp/paper && summ /tmp/paper paper-b128-auto | tee -a "$L"
say "== droplet period against resolution, sigma = 1, 2.5 periods"
for n in 80 100 120 160; do
  timeout 60 $S validate droplet --backend cuda -q --resolution $n --periods 2.5 --sigma 1 --out "$OUT/v/drop$n" 2>&1 | grep -E "^1 " | sed "s/^/N$n /" | tee -a "$L"
done
say "== droplet 120, 3.5 periods, laplacian viscous term"
timeout 60 $S validate droplet --backend cuda -q --resolution 120 --sigma 1 --set 'viscous_term="laplacian"' --out "$OUT/v/drop120lap" 2>&1 | grep -E "^1 " | tee -a "$L"
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
