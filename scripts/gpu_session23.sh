#!/usr/bin/env bash
# One device call (written in session 7, ~570 s; not run there: no device time was left): the Re 10000 cavity at 512^2 to T = 225 L/U (session 19
# reached 170 L/U in 418 s, the error still falling). With --checkpoint-every and SIGINT at the
# call's limit a checkpoint comes back if it does not finish; when .gpu/re10k holds one (the
# unpacked re10k.tgz of an earlier call), this call resumes it instead.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT (at most 8 files come back).
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
V="cavity-re10000 --backend cuda --block-size 128 -q --checkpoint-every 10 --out /tmp/re10k"
rm -rf /tmp/re10k
if [ -f .gpu/re10k/checkpoint.bin ]; then
  cp -r .gpu/re10k /tmp/re10k
  say "== cavity Re 10000, 512^2, resumed"
  R="--resume"
else
  say "== cavity Re 10000, 512^2, to T = 225 L/U"
  R="--set time.t_end=225 --set output.vtk=false"
fi
left=$(( ${BUDGET:-585} - ($(date +%s) - T0) ))
timeout -s INT "$left" $S validate $V $R 2>&1 | tail -8 | tee -a "$L"
ls -la /tmp/re10k | tee -a "$L"
rm -f /tmp/re10k/*.vtu
[ -f /tmp/re10k/validation.json ] && rm -f /tmp/re10k/checkpoint.bin
tar czf "$OUT/re10k.tgz" -C /tmp re10k
say "done"
