#!/usr/bin/env bash
# Session 31, one device call (~540 s): the runaway of the 120-across drop with the compensated
# drift (CPU, session 30: D -0.073 at 1.64 T_Lamb), then the GPU ladder with the carry.
#  1. the issue's case (curvature at the interface, sigma 1, 3 periods) at 120 across with the
#     carry, with the plain drift, and with the carry at half the CFL number;
#  2. particle frames of both drifts to 2 T_Lamb (every 0.1 T_Lamb), reduced on the machine by
#     scripts/droplet/frame_modes.py to one CSV row a frame (shape modes, energies, symmetry);
#  3. 100 and 140 across with the carry (where does the runaway start?);
#  4. 160 / 240 / 320 across with the carry (the ladder session 29 ran with the plain drift);
#  5. the GPU tests of the carry (TESTS, default drift droplet checkpoint);
#  6. the paper's 120 across, five sigmas, if 90 s are left.
# Output: $OUT/log-46.txt, $OUT/r46.tgz holding o46/, $OUT/frames46.tgz (four frames).
set -u -o pipefail
LOG=log-46.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o46; rm -rf "$R"; mkdir -p "$R" /tmp/fr46
pack() { tar czf "$OUT/r46.tgz" -C /tmp o46; }
TL=0.20836424
D="droplet --backend cuda --block-size 128 -q --periods 3"
IF=(--set 'surface_tension.curvature="interface"')
OFF=(--set 'particles.position_carry="off"')
drop() { # TAG NEED RESOLUTION ARGS...
  local tag=$1 need=$2 n=$3; shift 3
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== droplet $tag: $n across $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D --resolution "$n" "$@" "${IF[@]}" --out /tmp/d 2>&1 | tail -9 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  mkdir -p "$R/h-$tag"; cp /tmp/d/droplet_history_sigma*.csv /tmp/d/droplet_deformation.png "$R/h-$tag/" 2>/dev/null
  pack
}
frames() { # TAG NEED RESOLUTION ARGS...: frames every 0.1 T_Lamb to 2 T_Lamb
  local tag=$1 need=$2 n=$3; shift 3
  if [ "$(left)" -lt "$need" ]; then say "skip frames $tag: $(left) s left"; return; fi
  say "== frames $tag: sphgpu run cases/droplet.toml, $n across, to 2 T_Lamb $*"
  rm -rf /tmp/f
  timeout -s INT "$(( $(left) - 5 ))" $S run cases/droplet.toml --backend cuda --block-size 128 -q \
    --set particles.resolution=$n "${IF[@]}" "$@" --set time.t_end=$(python3 -c "print(2*$TL)") \
    --set output.interval=$(python3 -c "print($TL/50)") --set output.vtk_interval=$(python3 -c "print($TL/10)") \
    --out /tmp/f 2>&1 | tail -3 | tee -a "$L"
  cp /tmp/f/diagnostics.csv "$R/frames-$tag-diagnostics.csv" 2>/dev/null
  cp /tmp/f/summary.json "$R/frames-$tag-summary.json" 2>/dev/null
  python3 scripts/droplet/frame_modes.py "$R/modes-$tag.csv" $TL /tmp/f/*.vtu 2>&1 | tee -a "$L"
  local k=0; for f in $(ls /tmp/f/*.vtu 2>/dev/null | sort); do
    case $k in 10|16) cp "$f" "/tmp/fr46/$tag-$k.vtu" ;; esac; k=$((k+1)); done
  tar czf "$OUT/frames46.tgz" -C /tmp fr46
  pack
}
drop carry-120 20 120 --sigma 1
frames carry-120 25 120
drop plain-120 20 120 --sigma 1 "${OFF[@]}"
frames plain-120 25 120 "${OFF[@]}"
drop carry-120-cfl0.125 35 120 --sigma 1 --set time.cfl=0.125
drop carry-100 20 100 --sigma 1
drop carry-140 25 140 --sigma 1
drop carry-160 30 160 --sigma 1
drop carry-240 55 240 --sigma 1
drop carry-320 100 320 --sigma 1
for t in ${TESTS:-drift droplet checkpoint}; do
  [ "$(left)" -lt 60 ] && { say "stop before $t: $(left) s left"; break; }
  timeout 100 ".gpu/$t" --test-threads 2 --nocapture > "/tmp/test-$t.txt" 2>&1
  say "$t rc $?: $(grep -E '^test result' "/tmp/test-$t.txt" | tail -1)"
  grep -E -A3 "FAILED|panicked" "/tmp/test-$t.txt" | cut -c1-600 | head -24 | tee -a "$L"
  grep -E "droplet 40|linear drop|relaxing offset|carry" "/tmp/test-$t.txt" | head -12 | tee -a "$L"
  cp "/tmp/test-$t.txt" "$R/"
done
pack
drop carry-120-sweep 90 120
say "done"
