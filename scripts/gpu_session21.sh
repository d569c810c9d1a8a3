#!/usr/bin/env bash
# One device call (~2 minutes): Nsight Compute on the first force and density launches of the
# 3D benchmark cube at 1,030,301 and 16,777,216 particles, h/dr 1.3 (1.6 ns a particle-step at 1M
# against 1.15 at 16.8M: where does the difference sit?); then the register cap of the
# spanwise-periodic cube's force kernel (forces_plain_3d: 84 registers, 31% occupancy in session 18).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
NCU=$(command -v ncu || ls /usr/local/cuda*/bin/ncu 2>/dev/null | head -1)
for n in 1030301 16777216; do
  say "== ncu, 3D bench cube, N = $n, h/dr 1.3"
  timeout 150 $NCU --section SpeedOfLight --section Occupancy --section LaunchStats --section WarpStateStats \
    --section MemoryWorkloadAnalysis -k regex:"density|forces" -c 2 \
    $S bench --dim 3 --backends cuda --sizes $n --h-over-dr 1.3 --block-size 128 --block-sizes 128 \
    --block-sweep-n 32768 --steps 3 --out /tmp/b > "$OUT/ncu-3d-$n.txt" 2>&1
  grep -E "^  [a-z_0-9]+\(|Duration|Compute \(SM\) Throughput|Memory Throughput|Achieved Occupancy|Registers Per|Theoretical Occupancy|L1/TEX Hit|L2 Hit|Grid Size|Warp Cycles Per Issued|Issue Slot|Stall" \
    "$OUT/ncu-3d-$n.txt" | head -60 | tee -a "$L"
done
say "== the spanwise-periodic 3D cavity at 1,030,301 particles, h/dr 1.3: forces_plain_3d (84 registers) capped at 64?"
P3="cases/cavity3d_re100.toml --backend cuda --block-size 128 -q --set particles.resolution=101 --set particles.h_over_dr=1.3 --dt 2.5e-5 --t-end 0.01 --set output.interval=0.01 --set output.vtk=false --set time.steady_tol=0"
for r in 0 64 72 0; do
  if [ "$r" = 0 ]; then unset SPHGPU_NVRTC_OPTS; else export SPHGPU_NVRTC_OPTS="--maxrregcount=$r"; fi
  $S run $P3 --out /tmp/p3 && summ /tmp/p3 "periodic-3d maxreg=$r" | tee -a "$L"
done
say "done"
