#!/usr/bin/env bash
# One device call (~7 minutes): the pipelined neighbour loop of scenes without periodic axes
# (NB_PIPELINE 0 / 1 / 2, bit-identical by construction: parity checks it), threads per particle
# at 16k-1M, relaxed float options (flush-to-zero, approximate sqrt and division) with their
# parity and Re = 100 accuracy, on the paper case and the 2D and 3D sweeps.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
# NB_PIPELINE was removed after this run (no gain), so its -DNB_PIPELINE=1/2 lines now measure
# the plain loop; the log docs/results/gpu-run-h100-session12.log is the record.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
$S info 2>&1 | grep -E "^kernels|box|block size" | tee -a "$L"
say "== GPU tests (NB_PIPELINE=1, the default)"
.gpu/parity --nocapture --test-threads 1 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
for t in checkpoint grid analytic three_d; do
  timeout 60 .gpu/$t --test-threads 2 2>&1 | grep -E "test result|panicked|FAILED" | sed "s/^/$t /" | tee -a "$L"
done
for o in "-DNB_PIPELINE=0" "-DNB_PIPELINE=2" "-ftz=true" "-prec-sqrt=false" "-ftz=true -prec-sqrt=false -prec-div=false"; do
  SPHGPU_NVRTC_OPTS="$o" .gpu/parity --nocapture --test-threads 1 cpu_and_cuda_agree_after_1 2>&1 | grep -E "parity|test result" | sed "s/^/[$o] /" | tee -a "$L"
done
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --set particles.cells_per_support=2 --block-size 128"
say "== paper case, 10000 steps each"
pv() { env "$@" $S run $BASE -q --t-end 0.25 --set output.interval=0.25 --out /tmp/pv && summ /tmp/pv "paper [$*]" | tee -a "$L"; }
pv SPHGPU_NVRTC_OPTS=-DNB_PIPELINE=0
pv SPHGPU_NVRTC_OPTS=-DNB_PIPELINE=1
pv SPHGPU_NVRTC_OPTS=-DNB_PIPELINE=2
pv SPHGPU_NVRTC_OPTS=-DNB_PIPELINE=0 SPHGPU_TPP=2
pv SPHGPU_NVRTC_OPTS=-DNB_PIPELINE=1 SPHGPU_TPP=2
pv SPHGPU_NVRTC_OPTS=-DNB_PIPELINE=2 SPHGPU_TPP=2
pv SPHGPU_NVRTC_OPTS="-DNB_PIPELINE=1 -DFORCES_PLAIN_2D_MAXNREG=56"
pv SPHGPU_NVRTC_OPTS="-DNB_PIPELINE=2 -DFORCES_PLAIN_2D_MAXNREG=56"
pv SPHGPU_NVRTC_OPTS="-ftz=true"
pv SPHGPU_NVRTC_OPTS="-prec-sqrt=false"
pv SPHGPU_NVRTC_OPTS="-ftz=true -prec-sqrt=false -prec-div=false"
pv SPHGPU_NVRTC_OPTS="--use_fast_math"
pv SPHGPU_NVRTC_OPTS="-ftz=true -prec-sqrt=false -prec-div=false" SPHGPU_TPP=2
say "== stage split (default)"
$S run $BASE -v --t-end 0.05 --set output.interval=0.05 --out /tmp/prof 2>&1 | tail -9 | tee -a "$L"
say "== Re100 64^2 accuracy: default, relaxed floats"
for o in "" "-ftz=true -prec-sqrt=false -prec-div=false"; do
  SPHGPU_NVRTC_OPTS="$o" timeout 40 $S validate cavity-re100 --backend cuda -q --out "$OUT/v/re100" 2>&1 | grep -iE "rms|pass|fail" | head -3 | sed "s/^/[$o] /" | tee -a "$L"
done
say "== threads per particle, h/dr 2: auto, 1, 2, 4"
for t in auto 1 2 4; do
  [ $t = auto ] && unset SPHGPU_TPP || export SPHGPU_TPP=$t
  timeout 60 $S bench --backends cuda --sizes 16384,65536,262144,1048576 --h-over-dr 2 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --out "$OUT/v/tpp$t" 2>&1 | grep -E "^size" | sed "s/^/tpp$t /" | tee -a "$L"
done
unset SPHGPU_TPP
say "== 2D sweep, h/dr 2 and 1.3, NB_PIPELINE 0 1 2"
for nb in 0 1 2; do
  SPHGPU_NVRTC_OPTS="-DNB_PIPELINE=$nb" timeout 60 $S bench --backends cuda --sizes 4096,262144,4194304 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 4096 --out "$OUT/v/bench2d-nb$nb" 2>&1 | grep -E "^size" | sed "s/^/nb$nb /" | tee -a "$L"
done
say "== 3D sweep, 16.8M, h/dr 2 and 1.3, NB_PIPELINE 0 1 2"
for nb in 0 1 2; do
  SPHGPU_NVRTC_OPTS="-DNB_PIPELINE=$nb" timeout 75 $S bench --dim 3 --backends cuda --sizes 16777216 --h-over-dr 2,1.3 --block-size 128 --block-sizes 128 --block-sweep-n 32768 --out "$OUT/v/bench3d-nb$nb" 2>&1 | grep -E "^size|rror" | sed "s/^/nb$nb /" | tee -a "$L"
done
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
