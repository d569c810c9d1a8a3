#!/usr/bin/env bash
# Session 30, first device call (~450 s): the issue's droplet case (Ca 0.065, Oh 0.235), curvature
# at the interface, 3 Lamb periods, sigma = 1, with the compensated drift (particles.position_carry,
# on by default in multi-phase scenes since this session) at 320 / 240 / 160 / 480 across: the
# rungs whose float32 drift had rounded the slow particles' steps away (320 and 480 stalled after
# the first swing in session 29, binary 4520898, same scene otherwise). Each rung is skipped when
# the BUDGET s left cannot hold it. Output: $OUT/log-43.txt and $OUT/r43.tgz holding o43/.
set -u -o pipefail
LOG=log-43.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o43; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r43.tgz" -C /tmp o43; }
D="droplet --backend cuda --block-size 128 -q --periods ${PERIODS:-3}"
IF=(--set 'surface_tension.curvature="interface"')
# one droplet run: TAG NEED RESOLUTION SIGMA EXTRA... -> o43/droplet-TAG-cuda.csv and its history
drop() {
  local tag=$1 need=$2 n=$3 sg=$4; shift 4
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== droplet $tag: $n across, sigma $sg $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D --resolution "$n" --sigma "$sg" "$@" --out /tmp/d 2>&1 | tail -4 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  cp /tmp/d/droplet_history_sigma*.csv "$R/droplet-history-$tag-cuda.csv" 2>/dev/null
  cp /tmp/d/droplet_deformation.png "$R/droplet-deformation-$tag-cuda.png" 2>/dev/null; pack
}
for n in ${RUNGS:-320 240 160 480}; do
  case $n in 480) need=300 ;; 320) need=100 ;; 240) need=55 ;; *) need=25 ;; esac
  drop "carry-$n-p3" $need "$n" 1 "${IF[@]}"
done
say "done"
