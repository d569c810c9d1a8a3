#!/usr/bin/env bash
# Session 31, third device script (BUDGET s, 190-300). It replaces gpu_session47.sh (removed; in git
# history at 0d3acc6), a background-pressure / Laplace-start matrix whose call (4) lost its machine.
# cases/droplet.toml now starts the drop at its Laplace pressure (phase.1.initial_pressure =
# sigma / R; at 60 across on the CPU that took the issue's case from +8.6% to +1.2%). With the
# compensated drift and the curvature at the interface, 3 periods:
#  1. the drop at rest to 0.5 T_Lamb at 120 across, from rest density and from the Laplace start;
#  2. sigma 1 at 120 / 100 / 160 / 240 across (with rest density these ran away or failed);
#  3. the paper's 120 across, five sigmas;  then 320 across (80 s) and 120 across with a
#     background pressure of 5 Pa where time is left;
#  4. (session 32) 160 / 240 / 320 across with eos.background_pressure = 5 Pa, and 240 across
#     with the plain float32 drift (position_carry off);
#  5. the droplet tests on the GPU (the CI band at 40 across) if 70 s are left.
# STEPS (a list of the step names below) picks and orders the steps.
# Output: $OUT/log-48.txt and $OUT/r48.tgz holding o48/.
set -u -o pipefail
LOG=log-48.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o48; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r48.tgz" -C /tmp o48; }
TL=0.20836424
D="droplet --backend cuda --block-size 128 -q --periods 3"
IF='surface_tension.curvature="interface"'
drop() { # TAG NEED RESOLUTION ARGS...
  local tag=$1 need=$2 n=$3; shift 3
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== droplet $tag: $n across $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D --resolution "$n" --set "$IF" "$@" --out /tmp/d 2>&1 | grep -v "^sphgpu: t =" | tail -9 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  mkdir -p "$R/h-$tag"; cp /tmp/d/droplet_history_sigma*.csv "$R/h-$tag/" 2>/dev/null
  pack
}
rest() { # TAG ARGS...: the drop at rest (u0 = 0) to 0.5 T_Lamb at 120 across, its kinetic energy history
  local tag=$1; shift
  say "== rest $tag: $*"
  rm -rf /tmp/f
  $S run cases/droplet.toml --backend cuda --block-size 128 -q --set particles.resolution=120 --set "$IF" \
    --set initial_velocity.amplitude=0 "$@" --set time.t_end=$(python3 -c "print($TL/2)") \
    --set output.interval=$(python3 -c "print($TL/100)") --set output.vtk=false --out /tmp/f 2>&1 | tail -2 | tee -a "$L"
  cp /tmp/f/diagnostics.csv "$R/rest-$tag-diagnostics.csv" 2>/dev/null
  python3 -c "
import csv;r=list(csv.DictReader(open('/tmp/f/diagnostics.csv')))
print('rest $tag: KE max %.2e at t %.4f s, KE at the end %.2e, max speed %.3f m/s'%max((float(x['kinetic_energy']),float(x['t']),float(r[-1]['kinetic_energy']),max(float(y['max_speed']) for y in r)) for x in r))" 2>&1 | tee -a "$L"
  pack
}
# STEPS picks and orders them (default all, in this order)
for st in ${STEPS:-rest-laplace rest-zero pl-120 pl-160 pl-240 pl-120-sweep pl-320 pl-120-bp5}; do
  case $st in
    rest-laplace) rest laplace ;;
    rest-zero) rest zero --set phase.1.initial_pressure=0 ;;
    pl-120) drop pl-120 15 120 --sigma 1 ;;
    pl-100) drop pl-100 12 100 --sigma 1 ;;
    pl-160) drop pl-160 25 160 --sigma 1 ;;
    pl-240) drop pl-240 45 240 --sigma 1 ;;
    pl-120-sweep) drop pl-120-sweep 45 120 ;;
    pl-320) drop pl-320 80 320 --sigma 1 ;;
    pl-120-bp5) drop pl-120-bp5 15 120 --sigma 1 --set eos.background_pressure=5 ;;
    pl-160-bp5) drop pl-160-bp5 20 160 --sigma 1 --set eos.background_pressure=5 ;;
    pl-240-bp5) drop pl-240-bp5 45 240 --sigma 1 --set eos.background_pressure=5 ;;
    pl-320-bp5) drop pl-320-bp5 80 320 --sigma 1 --set eos.background_pressure=5 ;;
    pl-240-plain) drop pl-240-plain 45 240 --sigma 1 --set particles.position_carry=\"off\" ;;
    *) say "unknown step $st" ;;
  esac
done
if [ "$(left)" -ge 70 ]; then
  timeout $(( $(left) - 5 )) .gpu/droplet --test-threads 2 --nocapture > /tmp/test-droplet.txt 2>&1
  say "droplet tests rc $?: $(grep -E '^test result' /tmp/test-droplet.txt | tail -1)"
  grep -E -A3 "FAILED|panicked" /tmp/test-droplet.txt | cut -c1-600 | head -24 | tee -a "$L"
  grep -E "droplet 40|linear drop|relaxing offset" /tmp/test-droplet.txt | head -12 | tee -a "$L"
  cp /tmp/test-droplet.txt "$R/"; pack
fi
say "done"
