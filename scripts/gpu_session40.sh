#!/usr/bin/env bash
# Session 29, second device call (~420 s): what drives the issue's droplet case (Oh 0.235, curvature
# at the interface) away from linear theory at 320 across, where session 29's first call measured
# a clock +19.8% and a second swing twice linear theory's. Variants at 320 across, sigma 1, 2.5
# periods, each a `--set` on the first call's run: the same run again (is the history
# reproducible?), half the time step (cfl 0.125), a background pressure of 10 Pa, and the
# curvature at the particles. Histories are refitted here with `sphgpu validate droplet --refit`.
# Output: $OUT/log-40.txt and $OUT/r40.tgz holding o40/.
set -u -o pipefail
LOG=log-40.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o40; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r40.tgz" -C /tmp o40; }
N=${N:-320}
D="droplet --backend cuda --block-size 128 -q --periods ${PERIODS:-2.5} --resolution $N --sigma 1"
run_variant() { # TAG NEED SETS...
  local tag=$1 need=$2; shift 2
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== $tag: $N across $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D "$@" --out /tmp/d 2>&1 | tail -3 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  cp /tmp/d/droplet_history_sigma1.csv "$R/droplet-history-$tag-cuda.csv" 2>/dev/null; pack
}
IF="surface_tension.curvature=\"interface\""
run_variant "interface-$N-rerun" 75 --set "$IF"
run_variant "interface-$N-pb10" 75 --set "$IF" --set eos.background_pressure=10
run_variant "particle-$N" 75
run_variant "interface-$N-cfl0.125" 140 --set "$IF" --set time.cfl=0.125
say "done"
