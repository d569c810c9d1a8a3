#!/usr/bin/env bash
# Session 33 device script (BUDGET s). The curvature's kernel mean
# (`surface_tension.curvature = "interface_mean"`, steps mean-*) and with the tangential
# normalisation (`"tangent_mean"`, steps tm-*; `"tangent"` alone, steps t-*) on the issue's droplet, 3 periods, sigma 1,
# Laplace start, compensated drift:
#  1. the parity tests (tests/parity.rs: the new option against "interface", one step);
#  2. the ladder 120 / 160 / 240 / 320 / 100 across (session 32's "interface" ladder on an H200
#     is the baseline: +3.1 / -1.8 / -4.0 / -3.6 / +4.6%);
#  3. the paper's 120 across at five sigmas;  4. 200 across;
#  5. the droplet tests (the CI band at 40 across, "interface") if 70 s are left.
# STEPS (a list of the step names below) picks and orders the steps.
# Output: $OUT/log-49.txt and $OUT/r49.tgz holding o49/.
set -u -o pipefail
LOG=log-49.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o49; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r49.tgz" -C /tmp o49; }
D="droplet --backend cuda --block-size 128 -q --periods 3"
drop() { # TAG NEED CURVATURE RESOLUTION ARGS...
  local tag=$1 need=$2 c=$3 n=$4; shift 4
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== droplet $tag: $n across, curvature $c $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D --resolution "$n" --set "surface_tension.curvature=\"$c\"" "$@" --out /tmp/d 2>&1 | grep -v "^sphgpu: t =" | tail -9 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  mkdir -p "$R/h-$tag"; cp /tmp/d/droplet_history_sigma*.csv "$R/h-$tag/" 2>/dev/null
  pack
}
# the curvature form of a step's prefix, and the seconds a rung needs (its H200 wall time and a margin)
curv() { case $1 in mean) echo interface_mean ;; tm) echo tangent_mean ;; t) echo tangent ;; if) echo interface ;; esac; }
need() { case $1 in 100) echo 12 ;; 120) echo 15 ;; 160) echo 25 ;; 200) echo 35 ;; 240) echo 50 ;; *) echo 90 ;; esac; }
for st in ${STEPS:-parity mean-120 mean-160 mean-240 mean-320 mean-100 mean-120-sweep mean-200 tests}; do
  case $st in
    parity)
      timeout 120 .gpu/parity --test-threads 1 --nocapture droplet > /tmp/test-parity.txt 2>&1
      say "parity (droplet) rc $?: $(grep -E '^test result' /tmp/test-parity.txt | tail -1)"
      grep -E "parity after|FAILED|panicked" /tmp/test-parity.txt | cut -c1-400 | head -12 | tee -a "$L"
      cp /tmp/test-parity.txt "$R/"; pack ;;
    # FORM-N (one rung, sigma 1) and FORM-120-sweep (the five sigmas), FORM one of mean, tm, t, if
    mean-*|tm-*|t-*|if-*)
      form=$(curv "${st%%-*}"); rest=${st#*-}
      if [ "$rest" = 120-sweep ]; then drop "$st" 50 "$form" 120
      else drop "$st" "$(need "$rest")" "$form" "$rest" --sigma 1; fi ;;
    tests)
      if [ "$(left)" -ge 70 ]; then
        timeout $(( $(left) - 5 )) .gpu/droplet --test-threads 2 --nocapture > /tmp/test-droplet.txt 2>&1
        say "droplet tests rc $?: $(grep -E '^test result' /tmp/test-droplet.txt | tail -1)"
        grep -E -A3 "FAILED|panicked" /tmp/test-droplet.txt | cut -c1-600 | head -24 | tee -a "$L"
        grep -E "droplet 40|linear drop|relaxing offset" /tmp/test-droplet.txt | head -12 | tee -a "$L"
        cp /tmp/test-droplet.txt "$R/"; pack
      else say "skip tests: $(left) s left"; fi ;;
    *) say "unknown step $st" ;;
  esac
done
say "done"
