#!/usr/bin/env bash
# Session 31, second device call (~400 s): what stops the runaway of the issue's droplet case with
# the compensated drift? Call 1 (gpu_session46.sh) showed it on the GPU at 100-160 across (pure
# mode 2, the time step does not matter), and at 240 / 320 across the runs fail on a rarefaction
# of the gas next to the drop. The frames show the gas next to the drop in clumps and stripes
# (tensile instability) and drop particles at the interface at twice the drop's pressure.
# Variants (curvature at the interface, sigma 1, 3 periods, carry on):
#   bpP:  eos.background_pressure = P Pa (the Laplace pressure is sigma / R = 5.33 Pa);
#   pl:   the drop starts at its Laplace pressure (phase.1.initial_pressure = sigma / R: the drop's
#         particle mass raised so that the lattice's summation density gives p = sigma / R);
#   part: curvature at the particles;  lap: the Laplacian viscous term.
# Output: $OUT/log-47.txt and $OUT/r47.tgz holding o47/.
set -u -o pipefail
LOG=log-47.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o47; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r47.tgz" -C /tmp o47; }
TL=0.20836424
PL=5.333333333
D="droplet --backend cuda --block-size 128 -q --periods 3 --sigma 1"
IF='surface_tension.curvature="interface"'
drop() { # TAG NEED RESOLUTION ARGS... (an argument pl=1 sets the Laplace start)
  local tag=$1 need=$2 n=$3; shift 3
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  local env=() a args=()
  for a in "$@"; do case $a in pl=1) args+=(--set phase.1.initial_pressure=$PL) ;; *) args+=("$a") ;; esac; done
  say "== droplet $tag: $n across ${env[*]} ${args[*]}"
  rm -rf /tmp/d
  env "${env[@]}" timeout -s INT "$(( $(left) - 5 ))" $S validate $D --resolution "$n" "${args[@]}" --out /tmp/d 2>&1 | grep -v "^sphgpu: t =" | tail -6 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  mkdir -p "$R/h-$tag"; cp /tmp/d/droplet_history_sigma*.csv "$R/h-$tag/" 2>/dev/null
  pack
}
BP5=(--set eos.background_pressure=5)
rest() { # TAG ARGS...: the drop at rest (u0 = 0) to 0.5 T_Lamb at 120 across, its kinetic energy history
  local tag=$1; shift
  local env=() a args=()
  for a in "$@"; do case $a in pl=1) args+=(--set phase.1.initial_pressure=$PL) ;; *) args+=("$a") ;; esac; done
  say "== rest $tag: ${env[*]} ${args[*]}"
  rm -rf /tmp/f
  env "${env[@]}" $S run cases/droplet.toml --backend cuda --block-size 128 -q --set particles.resolution=120 --set "$IF" \
    --set initial_velocity.amplitude=0 "${args[@]}" --set time.t_end=$(python3 -c "print($TL/2)") \
    --set output.interval=$(python3 -c "print($TL/100)") --set output.vtk=false --out /tmp/f 2>&1 | tail -2 | tee -a "$L"
  cp /tmp/f/diagnostics.csv "$R/rest-$tag-diagnostics.csv" 2>/dev/null
  python3 -c "
import csv;r=list(csv.DictReader(open('/tmp/f/diagnostics.csv')))
print('rest $tag: KE max %.2e at t %.4f s, KE at the end %.2e, max speed %.3f m/s'%max((float(x['kinetic_energy']),float(x['t']),float(r[-1]['kinetic_energy']),max(float(y['max_speed']) for y in r)) for x in r))" 2>&1 | tee -a "$L"
}
rest zero
rest pl pl=1
drop 120-bp5 15 120 --set "$IF" "${BP5[@]}"
drop 120-bp20 15 120 --set "$IF" --set eos.background_pressure=20
drop 120-pl 15 120 --set "$IF" pl=1
drop 120-pl-bp5 15 120 --set "$IF" "${BP5[@]}" pl=1
drop 120-bp1 15 120 --set "$IF" --set eos.background_pressure=1
drop 120-part-bp5 15 120 "${BP5[@]}"
drop 120-lap-bp5 15 120 --set "$IF" "${BP5[@]}" --set 'viscous_term="laplacian"'
drop 160-bp5 25 160 --set "$IF" "${BP5[@]}"
drop 160-pl-bp5 25 160 --set "$IF" "${BP5[@]}" pl=1
drop 160-bp20 25 160 --set "$IF" --set eos.background_pressure=20
drop 240-bp5 45 240 --set "$IF" "${BP5[@]}"
drop 240-pl-bp5 45 240 --set "$IF" "${BP5[@]}" pl=1
drop 240-bp20 45 240 --set "$IF" --set eos.background_pressure=20
drop 320-pl-bp5 80 320 --set "$IF" "${BP5[@]}" pl=1
drop 320-bp20 80 320 --set "$IF" --set eos.background_pressure=20
say "done"
