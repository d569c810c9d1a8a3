#!/usr/bin/env bash
# Session 30, one device call (~540 s) in place of gpu_session43.sh + gpu_session44.sh when only
# one call may start (three starts had failed): with the compensated drift,
#  1. the issue's case, curvature at the interface, 3 periods, sigma 1, at 320 / 240 / 160 across;
#  2. the GPU tests it touches (TESTS, default drift and droplet);
#  3. the paper's 120 across, five sigmas (the issue's sweep);
#  4. 480 across if 260 s are left.
# Output: $OUT/log-45.txt and $OUT/r45.tgz holding o45/.
set -u -o pipefail
LOG=log-45.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o45; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r45.tgz" -C /tmp o45; }
D="droplet --backend cuda --block-size 128 -q --periods 3"
IF=(--set 'surface_tension.curvature="interface"')
drop() { # TAG NEED RESOLUTION SIGMA-ARGS...
  local tag=$1 need=$2 n=$3; shift 3
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== droplet $tag: $n across $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D --resolution "$n" "$@" "${IF[@]}" --out /tmp/d 2>&1 | tail -9 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  mkdir -p "$R/h-$tag"; cp /tmp/d/droplet_history_sigma*.csv /tmp/d/droplet_deformation.png /tmp/d/droplet_period.png "$R/h-$tag/" 2>/dev/null
  pack
}
drop carry-320-p3 100 320 --sigma 1
drop carry-240-p3 55 240 --sigma 1
drop carry-160-p3 25 160 --sigma 1
for t in ${TESTS:-drift droplet}; do
  [ "$(left)" -lt 60 ] && { say "stop before $t: $(left) s left"; break; }
  timeout 100 ".gpu/$t" --test-threads 2 --nocapture > "/tmp/test-$t.txt" 2>&1
  say "$t rc $?: $(grep -E '^test result' "/tmp/test-$t.txt" | tail -1)"
  grep -E -A3 "FAILED|panicked" "/tmp/test-$t.txt" | cut -c1-600 | head -24 | tee -a "$L"
  grep -E "droplet 40|linear drop|relaxing offset" "/tmp/test-$t.txt" | head -12 | tee -a "$L"
  cp "/tmp/test-$t.txt" "$R/"
done
pack
drop carry-120-p3-sweep 60 120
drop carry-480-p3 260 480 --sigma 1
say "done"
