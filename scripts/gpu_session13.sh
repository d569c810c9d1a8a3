#!/usr/bin/env bash
# One device call (~8 minutes), at this version's final state: every GPU test (parity with the
# reload and --fast-math checks), the paper case and the 2D / 3D sweeps with IEEE kernels and
# with --fast-math, the 3D register cap, the Re = 100 and Re = 1000 cavities with and without
# --fast-math (accuracy against speed), and the CUDA / CPU speed-up at 262,144 particles.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|forces|density|block size" | tee -a "$L"
say "== GPU tests"
.gpu/params_layout 2>&1 | grep "test result" | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
for t in checkpoint grid analytic watchdog three_d cavity3d dambreak cavity; do
  timeout 90 .gpu/$t --test-threads 2 2>&1 | grep -E "test result|panicked|FAILED" | sed "s/^/$t /" | tee -a "$L"
done
timeout 70 .gpu/droplet --nocapture --test-threads 1 2>&1 | grep -E "period|test result|panicked" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128"
say "== paper case, 20000 of 400000 steps: IEEE, --fast-math, each also with two threads per particle"
$S run $BASE -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p1 && summ /tmp/p1 paper-ieee | tee -a "$L"
$S run $BASE -q --fast-math --t-end 0.5 --set output.interval=0.5 --out /tmp/p2 && summ /tmp/p2 paper-fast-math | tee -a "$L"
SPHGPU_TPP=2 $S run $BASE -q --t-end 0.5 --set output.interval=0.5 --out /tmp/p3 && summ /tmp/p3 paper-ieee-tpp2 | tee -a "$L"
SPHGPU_TPP=2 $S run $BASE -q --fast-math --t-end 0.5 --set output.interval=0.5 --out /tmp/p4 && summ /tmp/p4 paper-fast-math-tpp2 | tee -a "$L"
$S run $BASE -v --fast-math --t-end 0.05 --set output.interval=0.05 --out /tmp/prof 2>&1 | tail -9 | sed "s/^/fast /" | tee -a "$L"
say "== 2D sweep, h/dr 2 and 1.3: IEEE, --fast-math"
timeout 60 $S bench --backends cuda --sizes 4096,262144,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --out "$OUT/v/bench2d-ieee" 2>&1 | grep -E "^size" | sed "s/^/ieee /" | tee -a "$L"
timeout 60 $S bench --backends cuda --sizes 4096,262144,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --fast-math --out "$OUT/v/bench2d-fast" 2>&1 | grep -E "^size" | sed "s/^/fast /" | tee -a "$L"
say "== CUDA against the CPU backend (16 cores) at 262,144, h/dr 2"
timeout 90 $S bench --backends cuda,cpu --sizes 262144 --cpu-max 262144 --h-over-dr 2 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --out "$OUT/v/speedup" 2>&1 | grep -E "^size|speed" | tee -a "$L"
say "== cavity Re 100 (64^2) and Re 1000 (256^2): IEEE, --fast-math"
for f in "" "--fast-math"; do
  timeout 40 $S validate cavity-re100 --backend cuda -q $f --out "$OUT/v/re100$f" 2>&1 | grep -iE "cavity-re100 " | sed "s/^/[$f] /" | tee -a "$L"
  timeout 70 $S validate cavity-re1000 --backend cuda -q $f --out "$OUT/v/re1000$f" 2>&1 | grep -iE "cavity-re1000 " | sed "s/^/[$f] /" | tee -a "$L"
done
say "== 3D sweep, 16.8M, h/dr 2 and 1.3: IEEE, --fast-math, IEEE capped at 64 registers"
timeout 75 $S bench --dim 3 --backends cuda --sizes 16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768 --out "$OUT/v/bench3d-ieee" 2>&1 | grep -E "^size|rror" | sed "s/^/ieee /" | tee -a "$L"
timeout 75 $S bench --dim 3 --backends cuda --sizes 16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768 --fast-math --out "$OUT/v/bench3d-fast" 2>&1 | grep -E "^size|rror" | sed "s/^/fast /" | tee -a "$L"
SPHGPU_NVRTC_OPTS=-DFORCES_PLAIN_3D_MAXNREG=64 timeout 75 $S bench --dim 3 --backends cuda --sizes 16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768 --out "$OUT/v/bench3d-cap64" 2>&1 | grep -E "^size|rror" | sed "s/^/cap64 /" | tee -a "$L"
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
