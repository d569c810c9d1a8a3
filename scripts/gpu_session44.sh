#!/usr/bin/env bash
# Session 30, second device call (~500 s), binary with the compensated drift:
#  1. the GPU tests touched by it (TESTS, default: drift checkpoint droplet parity);
#  2. the issue's sweep, five sigmas, curvature at the interface, 3 periods, at the paper's
#     120 across and at SWEEP_N (240) across (the paper's Figure 7 with the linear-drop verdict);
#  3. the drop at rest at 320 across to 1 T_Lamb: the spurious currents' kinetic energy.
# Output: $OUT/log-44.txt and $OUT/r44.tgz holding o44/.
set -u -o pipefail
LOG=log-44.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o44; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r44.tgz" -C /tmp o44; }
for t in ${TESTS:-drift checkpoint droplet parity}; do
  [ -x ".gpu/$t" ] || { say "$t: not staged"; continue; }
  [ "$(left)" -lt 60 ] && { say "stop before $t: $(left) s left"; break; }
  timeout 200 ".gpu/$t" --test-threads 2 --nocapture > "/tmp/test-$t.txt" 2>&1
  say "$t rc $?: $(grep -E '^test result' "/tmp/test-$t.txt" | tail -1)"
  grep -E -A3 "FAILED|panicked" "/tmp/test-$t.txt" | cut -c1-600 | head -24 | tee -a "$L"
  grep -E "droplet 40|linear drop|relaxing offset" "/tmp/test-$t.txt" | head -12 | tee -a "$L"
  cp "/tmp/test-$t.txt" "$R/"
done
pack
IF="surface_tension.curvature=\"interface\""
sweep() { # RESOLUTION NEED
  if [ "$(left)" -lt "$2" ]; then say "skip the $1 sweep: $(left) s left"; return; fi
  say "== the issue's case, curvature at the interface, $1 across, 3 periods, five sigmas"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate droplet --backend cuda --block-size 128 -q --periods 3 --resolution "$1" \
    --set "$IF" --out /tmp/d 2>&1 | tail -9 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-carry-$1-p3-sweep-cuda.csv" 2>/dev/null
  mkdir -p "$R/h$1"; cp /tmp/d/droplet_history_sigma*.csv /tmp/d/droplet_period.png "$R/h$1/" 2>/dev/null
  pack
}
sweep 120 60
sweep "${SWEEP_N:-240}" 250
TL=0.20836424
if [ "$(left)" -ge 45 ]; then
  say "== drop at rest, 320 across, to 1 T_Lamb"
  rm -rf /tmp/f
  timeout -s INT "$(( $(left) - 5 ))" $S run cases/droplet.toml --backend cuda --block-size 128 -q --set particles.resolution=320 --set "$IF" \
    --set 'initial_velocity.kind="rest"' --set time.t_end=$TL --set output.interval=$(python3 -c "print($TL/50)") \
    --set output.vtk=false --out /tmp/f 2>&1 | tail -2 | tee -a "$L"
  cp /tmp/f/diagnostics.csv "$R/rest-320-diagnostics.csv" 2>/dev/null; pack
  python3 -c "
import csv
r=list(csv.DictReader(open('/tmp/f/diagnostics.csv')))
for x in r[::10]: print('rest 320: t/T %.2f KE %.3e J/m max speed %.4f m/s' % (float(x['t'])/$TL, float(x['kinetic_energy']), float(x['max_speed'])))" | tee -a "$L"
fi
say "done"
