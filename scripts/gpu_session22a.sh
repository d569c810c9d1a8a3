#!/usr/bin/env bash
# One short device call (session 7, ~2.5 minutes; machines were taken back mid-call, so the
# checks come in two calls, this one first): density = "continuity" on CUDA against the CPU
# (parity, checkpoint), the paper case with both density forms, and the 2D and 3D sizes of the
# targets (bench), both forms; the interface curvature's parity.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== parity: continuity density, interface curvature; checkpoints"
.gpu/parity --nocapture --test-threads 1 continuity 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 interface 2>&1 | grep -E "parity|test result|panicked|assert" | tee -a "$L"
.gpu/checkpoint --test-threads 1 gpu 2>&1 | grep -E "^test |test result|panicked" | tee -a "$L"
say "== paper case (262,144 particles, dt 2.5e-5), 20000 steps: summation / continuity, alternating"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5"
for d in summation continuity summation continuity; do
  $S run $BASE --set "density=\"$d\"" --out /tmp/p && summ /tmp/p "paper $d" | tee -a "$L"
done
$S run $BASE --set 'density="continuity"' --fast-math --out /tmp/p && summ /tmp/p "paper continuity fast-math" | tee -a "$L"
say "== bench 2D (262,144 and 4M) and 3D (1M), h/dr 2 and 1.3, summation and continuity"
for d in summation continuity; do
  $S bench --backends cuda --sizes 262144,4194304 --h-over-dr 2,1.3 --block-sizes 128 --density $d -q --out /tmp/b2-$d 2>&1 | tail -6 | tee -a "$L"
  $S bench --backends cuda --dim 3 --sizes 1030301 --h-over-dr 2,1.3 --block-sizes 128 --density $d -q --out /tmp/b3-$d 2>&1 | tail -3 | tee -a "$L"
done
tar czf "$OUT/bench-continuity.tgz" -C /tmp b2-summation b2-continuity b3-summation b3-continuity
say "done"
