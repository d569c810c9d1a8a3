#!/usr/bin/env bash
# Session 15, one device call (BUDGET s from the start, default 320): the Re 10000 cavity's
# resolution ladder below the paper's 512^2 (issue #5 asks three rungs per Re; Re 10000 had only
# 512^2), to 170 L/U like the 512^2 records, in two variants: the scene as given (p_b = 1 Pa,
# label pb1) and the transport-velocity pressure in its place (p_t = 100 Pa, label pt100).
# 128^2 first (~480k steps, ~40 s a variant at the Re 1000 ladder's 0.08 ms/step), then 256^2
# (~960k steps, ~100 s a variant); 64^2 ran on the CPU
# (docs/results/cavity-re10000-ladder.csv; scripts/re10000_ladder_records.sh copies the records). Each rung is cut (SIGINT) when the time runs
# out; its ladder.csv and records come back in re10k-ladder.tgz.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT (at most 8 files come back).
set -u -o pipefail
LOG=log-30.txt . "$(dirname "$0")/gpu_env.sh"
BUDGET=${BUDGET:-320}
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
D=/tmp/re10k-ladder; rm -rf $D; mkdir -p $D
for n in 128 256; do
  [ "$(left)" -lt 30 ] && { say "skip $n: $(left) s left"; continue; }
  say "== Re 10000 ladder rung $n, to 170 L/U"
  timeout -s INT "$(( $(left) - 15 ))" $S validate cavity-re10000 --backend cuda --block-size 128 -q \
    --ladder $n --variant "pb1:particles.transport_pressure=0;eos.background_pressure=1" \
    --variant "pt100:eos.background_pressure=0;particles.transport_pressure=100" \
    --set time.t_end=170 --set output.vtk=false --out $D/n$n 2>&1 | tail -6 | tee -a "$L"
  for r in $D/n$n/n${n}_*; do summ "$r" "$(basename "$r")" 2>/dev/null | tee -a "$L"; done
  cat $D/n$n/ladder.csv 2>/dev/null | tee -a "$L"
done
find $D -name '*.vtu' -delete
tar czf "$OUT/re10k-ladder.tgz" -C /tmp re10k-ladder
say "done"
