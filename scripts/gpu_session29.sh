#!/usr/bin/env bash
# Session 14, one device call (BUDGET s from the start, default 585): the transport-velocity
# pressure (`particles.transport_pressure`, written in session 14, CPU-measured only) on the GPU.
#  1. its GPU tests: CPU/CUDA parity, and the Re 100 cavity with it against its bounds;
#  2. the Re 10000 cavity at 512^2 with it (p_t = 100 Pa = rho0 c0^2) in place of the scene's
#     eos.background_pressure = 1, to 60 L/U and then resumed to 170 L/U: the records at those
#     times without it are 0.0720 / 0.0701 (p_b 0, with holes) or 0.0827 / 0.0798 (p_b 1) at 60,
#     and 0.0470 / 0.0414 at 170 L/U (H100; bound 0.04). A checkpoint comes back when the call's
#     time runs out first (.gpu/re10k-pt holding it makes the next call resume).
# PT=1000 runs p_t = 1000 Pa instead (the better one at 64^2 on the CPU), under the name re10k-pt1000.
# SKIP_TESTS=1 leaves out step 1 (for a second call after the first ran them).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT (at most 8 files come back).
set -u -o pipefail
LOG=log-29.txt . "$(dirname "$0")/gpu_env.sh"
BUDGET=${BUDGET:-585}
PT=${PT:-100}
N=re10k-pt; [ "$PT" = 100 ] || N=re10k-pt$PT
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
[ "${SKIP_TESTS:-0}" = 1 ] || {
.gpu/parity --nocapture --test-threads 1 transport_pressure 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
.gpu/cavity --test-threads 1 --nocapture transport_pressure 2>&1 | grep -E "^test |Re100|test result|panicked" | tee -a "$L"
}
D=/tmp/$N
V="cavity-re10000 --backend cuda --block-size 128 -q --checkpoint-every 10 --out $D"
P="--set eos.background_pressure=0 --set particles.transport_pressure=$PT --set output.vtk=false"
rm -rf $D
if [ -f .gpu/$N/checkpoint.bin ]; then
  cp -r .gpu/$N $D
  say "== Re 10000, 512^2, transport pressure: resumed to 170 L/U"
  timeout -s INT "$(left)" $S validate $V --resume --set time.t_end=170 2>&1 | tail -8 | tee -a "$L"
else
  say "== Re 10000, 512^2, transport pressure $PT Pa, to 60 L/U"
  timeout -s INT "$(left)" $S validate $V $P --set time.t_end=60 2>&1 | tail -8 | tee -a "$L"
  cp $D/validation.json "$OUT/$N-60.json" 2>/dev/null
  summ $D "$N 60" 2>/dev/null | tee -a "$L"
  if [ -f $D/validation.json ] && [ "$(left)" -gt 60 ]; then
    say "== resumed to 170 L/U"
    timeout -s INT "$(left)" $S validate $V --resume --set time.t_end=170 2>&1 | tail -8 | tee -a "$L"
  fi
fi
cp $D/validation.json "$OUT/$N-last.json" 2>/dev/null
summ $D "$N last" 2>/dev/null | tee -a "$L"
ls -la $D | tee -a "$L"
rm -f $D/*.vtu
[ -f $D/validation.json ] && grep -q '"t_end": 170' $D/validation.json && rm -f $D/checkpoint.bin
tar czf "$OUT/$N.tgz" -C /tmp $N
say "done"
