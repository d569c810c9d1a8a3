#!/usr/bin/env bash
# Session 29, one device call (~450 s): the issue's own droplet case (Ca 0.065, Oh 0.235) with the
# curvature carried to the interface, 3 Lamb periods, sigma = 1, at 480 / 320 / 240 / 160 across
# (480 first: the rung not run before; each skipped when the BUDGET s left cannot hold it). The
# histories are refitted afterwards against the linearised initial-value solution
# (`sphgpu validate droplet --refit`, docs/validation.md). Binaries from scripts/gpu_stage.sh in
# .gpu/; output: $OUT/log-39.txt and $OUT/r39.tgz holding o39/ with the CSVs.
set -u -o pipefail
LOG=log-39.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o39; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r39.tgz" -C /tmp o39; }
D="droplet --backend cuda --block-size 128 -q --periods ${PERIODS:-3}"
IF=(--set 'surface_tension.curvature="interface"')
# one droplet run: TAG NEED RESOLUTION SIGMA EXTRA... -> o39/droplet-TAG-cuda.csv and its history
drop() {
  local tag=$1 need=$2 n=$3 sg=$4; shift 4
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== droplet $tag: $n across, sigma $sg $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D --resolution "$n" --sigma "$sg" "$@" --out /tmp/d 2>&1 | tail -4 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  cp /tmp/d/droplet_history_sigma*.csv "$R/droplet-history-$tag-cuda.csv" 2>/dev/null; pack
}
for n in ${RUNGS:-480 320 240 160}; do
  case $n in 480) need=320 ;; 320) need=100 ;; 240) need=55 ;; *) need=25 ;; esac
  drop "interface-$n-p3" $need "$n" 1 "${IF[@]}"
done
for sg in ${SIGMAS:-}; do
  drop "interface-${SWEEP_N:-240}-p3-sigma$sg" 55 "${SWEEP_N:-240}" "$sg" "${IF[@]}"
done
say "done"
