#!/usr/bin/env bash
# Session 29, third device call (~300 s): the issue's droplet case (Oh 0.235, curvature at the
# interface) at 320 across stalls from ~0.6 T_Lamb on (D frozen near -0.003, then sudden jumps),
# reproducibly and also with half the time step, a background pressure or the particle curvature
# (call 2). Here: particle frames of the stall (`sphgpu run cases/droplet.toml`, VTK at 0.6, 0.8
# and 1.0 T_Lamb, with diagnostics.csv), then variants at 2 periods: the Laplacian viscous term,
# half the sound speed, and h/dr = 2.5 (off the issue's spec: a diagnosis, not a candidate).
# Output: $OUT/log-41.txt, $OUT/r41.tgz (o41/: histories, sweep rows, diagnostics) and the frames
# $OUT/stall_t06.vtu, stall_t08.vtu, stall_t10.vtu.
set -u -o pipefail
LOG=log-41.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o41; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r41.tgz" -C /tmp o41; }
N=320
IF="surface_tension.curvature=\"interface\""
TL=0.20836424
say "== frames: sphgpu run cases/droplet.toml, $N across, to 1.0 T_Lamb"
rm -rf /tmp/f
$S run cases/droplet.toml --backend cuda --block-size 128 -q --set particles.resolution=$N --set "$IF" \
  --set time.t_end=$TL --set output.interval=$(python3 -c "print($TL/50)") --set output.vtk_interval=$(python3 -c "print($TL/5)") \
  --out /tmp/f 2>&1 | tail -3 | tee -a "$L"
ls /tmp/f | head -20 | tee -a "$L"
cp /tmp/f/diagnostics.csv "$R/stall-diagnostics.csv" 2>/dev/null
cp /tmp/f/summary.json "$R/stall-summary.json" 2>/dev/null
k=0; for f in $(ls /tmp/f/*.vtu 2>/dev/null | sort); do
  case $k in 3) cp "$f" "$OUT/stall_t06.vtu" ;; 4) cp "$f" "$OUT/stall_t08.vtu" ;; 5) cp "$f" "$OUT/stall_t10.vtu" ;; esac
  k=$((k+1)); done
pack
D="droplet --backend cuda --block-size 128 -q --periods 2 --resolution $N --sigma 1"
run_variant() { # TAG NEED SETS...
  local tag=$1 need=$2; shift 2
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== $tag: $N across $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D "$@" --out /tmp/d 2>&1 | tail -3 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  cp /tmp/d/droplet_history_sigma1.csv "$R/droplet-history-$tag-cuda.csv" 2>/dev/null; pack
}
run_variant "interface-$N-laplacian" 65 --set "$IF" --set 'viscous_term="laplacian"'
run_variant "interface-$N-c0.5" 65 --set "$IF" --set eos.sound_speed=11.547
run_variant "interface-$N-h2.5" 90 --set "$IF" --set particles.h_over_dr=2.5
say "done"
