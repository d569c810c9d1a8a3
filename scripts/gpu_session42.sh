#!/usr/bin/env bash
# Session 29, fourth device call (~400 s), with the linear-theory clock in the binary:
#  0. the CI-size droplet's history on CUDA (40 x 40), to refit on the CPU;
#  1. the droplet tests (tests/droplet.rs, CPU and CUDA variants: the 40 x 40 run now also holds
#     the period of the fitted linear drop to its measured -6.0% +- 3 points) and the parity tests;
#     not run in session 29: four device starts failed, a fifth was refused (gpu-run-session29.log);
#  2. the spurious currents at 320 across: the drop at rest (initial_velocity.kind = "rest",
#     curvature at the interface) to 1 T_Lamb, its kinetic energy from diagnostics.csv, beside
#     the eq. 18 start's 1.0-1.2e-5 J/m at 0.8-1.0 T_Lamb (call 3), where linear theory has
#     1.2e-7 and 3.5e-6;
#  3. the issue's case, curvature at the interface, five sigmas at SWEEP_N (160) across, 3 periods (the
#     paper's Figure 7 with the new verdict; the five are one flow in other units).
# Output: $OUT/log-42.txt and $OUT/r42.tgz holding o42/.
set -u -o pipefail
LOG=log-42.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o42; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r42.tgz" -C /tmp o42; }
say "== the CI-size droplet on CUDA (40 x 40, 2.5 periods, sigma 1): its history, to refit here"
rm -rf /tmp/d40
$S validate droplet --backend cuda --block-size 128 -q --periods 2.5 --resolution 40 --sigma 1 --out /tmp/d40 2>&1 | tail -3 | tee -a "$L"
cp /tmp/d40/droplet_history_sigma1.csv "$R/droplet-history-40-cuda.csv" 2>/dev/null; pack
TL=0.20836424
IF="surface_tension.curvature=\"interface\""
say "== drop at rest, 320 across, to 1 T_Lamb"
rm -rf /tmp/f
$S run cases/droplet.toml --backend cuda --block-size 128 -q --set particles.resolution=320 --set "$IF" \
  --set 'initial_velocity.kind="rest"' --set time.t_end=$TL --set output.interval=$(python3 -c "print($TL/50)") \
  --set output.vtk=false --out /tmp/f 2>&1 | tail -2 | tee -a "$L"
cp /tmp/f/diagnostics.csv "$R/rest-320-diagnostics.csv" 2>/dev/null; pack
python3 -c "
import csv,sys
r=list(csv.DictReader(open('/tmp/f/diagnostics.csv')))
for x in r[::5]: print('rest 320: t/T %.2f KE %.3e J/m max speed %.3f m/s' % (float(x['t'])/$TL, float(x['kinetic_energy']), float(x['max_speed'])))" | tee -a "$L"
for t in ${TESTS:-droplet parity}; do
  [ -x ".gpu/$t" ] || { say "$t: not staged"; continue; }
  [ "$(left)" -lt 60 ] && { say "stop before $t: $(left) s left"; break; }
  timeout 200 ".gpu/$t" --test-threads 2 --nocapture > "/tmp/test-$t.txt" 2>&1
  say "$t rc $?: $(grep -E '^test result' "/tmp/test-$t.txt" | tail -1)"
  grep -E -A3 "FAILED|panicked" "/tmp/test-$t.txt" | cut -c1-600 | head -24 | tee -a "$L"
  grep -E "^test |droplet 40|linear drop|relaxing offset" "/tmp/test-$t.txt" | head -40 >> "$L"
  cp "/tmp/test-$t.txt" "$R/"
done
pack
if [ "$(left)" -ge 110 ]; then
  say "== the issue's case, curvature at the interface, ${SWEEP_N:-160} across, 3 periods, five sigmas"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate droplet --backend cuda --block-size 128 -q --periods 3 --resolution ${SWEEP_N:-160} \
    --set "$IF" --out /tmp/d 2>&1 | tail -9 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-interface-${SWEEP_N:-160}-p3-sweep-cuda.csv" 2>/dev/null
  cp /tmp/d/droplet_history_sigma*.csv /tmp/d/droplet_reference_sigma1.csv /tmp/d/droplet_period.png "$R/" 2>/dev/null
  pack
else
  say "skip the sweep: $(left) s left"
fi
say "done"
