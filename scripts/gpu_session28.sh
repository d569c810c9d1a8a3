#!/usr/bin/env bash
# Session 11, one device call (~300 s on an H200), each part skipped when the time left (BUDGET s
# from the start, default 560) cannot hold it: the droplet's better-conditioned case (u0 x 3, both
# viscosities / 4: Oh 0.059) with the curvature carried to the interface, on the
# GPU, where the CPU stopped (40 / 60 / 80 / 120 across: +7.1 / +2.1 / +0.7 / -5.1%,
# docs/validation.md):
#  1. resolution ladder 80 (the CPU's cross-check) / 120 / 160 / 200 / 240 across (320 last),
#     2.5 periods, sigma = 1;
#  2. the five-sigma sweep (0.25 ... 4 N/m) at 160 across, u0 and both viscosities scaled with
#     sqrt(sigma) as the case file scales them (so Ca and Oh stay those of sigma = 1);
#  3. the issue's own case with the curvature at the interface at 160 and 240 across;
#  4. the Re 100 cavity ladder 64 / 128 / 256 with the continuity density and shifting A = 6 (the
#     shift's change as an increment; the CPU's 256^2 rung stopped at 5.5 L/U for session time).
# ONLY_320=1 runs the 320-across rung alone (the one session 22 did not reach; about 100 s, an estimate
# scaled from 240 across, 35.7 s on an H100). Binaries from scripts/gpu_stage.sh in .gpu/; output: $OUT/log-28.txt and, re-packed after each
# run (at most 8 files come back from $OUT), $OUT/r28.tgz holding o28/ with the CSVs.
set -u -o pipefail
LOG=log-28.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
R=/tmp/o28; rm -rf "$R"; mkdir -p "$R"
pack() { tar czf "$OUT/r28.tgz" -C /tmp o28; }
D="droplet --backend cuda --block-size 128 -q --periods 2.5"
# conditioned SIGMA: the --set overrides of the better-conditioned case at that sigma
conditioned() {
  python3 -c "
import math,sys
s=math.sqrt(float(sys.argv[1]))
print('--set initial_velocity.amplitude=%.9g --set phase.1.viscosity=%.9g --set phase.0.viscosity=%.9g' % (1.92022737*s, 0.02538762*s, 0.0002538762*s))" "$1"
}
IF=(--set 'surface_tension.curvature="interface"')
# one droplet run: TAG NEED RESOLUTION SIGMA EXTRA... -> o28/droplet-TAG-cuda.csv and its history
drop() {
  local tag=$1 need=$2 n=$3 sg=$4; shift 4
  if [ "$(left)" -lt "$need" ]; then say "skip $tag: $(left) s left"; return; fi
  say "== droplet $tag: $n across, sigma $sg $*"
  rm -rf /tmp/d
  timeout -s INT "$(( $(left) - 5 ))" $S validate $D --resolution "$n" --sigma "$sg" "$@" --out /tmp/d 2>&1 | tail -4 | tee -a "$L"
  cp /tmp/d/droplet_sweep.csv "$R/droplet-$tag-cuda.csv" 2>/dev/null
  cp /tmp/d/droplet_history_sigma*.csv "$R/droplet-history-$tag-cuda.csv" 2>/dev/null; pack
  python3 -c "
import csv,sys
for r in csv.DictReader(open(sys.argv[1])):
    print(sys.argv[2],'sigma',r['sigma'],'T_sph %.4f'%float(r['period_sph']),'vs visc %+.2f%%'%(100*float(r['rel_error_viscous'])),'spread %.2f%%'%(100*float(r.get('window_spread','nan'))),'relaxing %+.2f%%'%(100*float(r.get('rel_error_viscous_relaxing','nan'))),'spread %.2f%%'%(100*float(r.get('window_spread_relaxing','nan'))),'decay/visc %.2f'%(float(r['decay_rate'])/float(r['decay_rate_viscous'])),'gas in',r['gas_inside'],'out',r['drop_outside'],'wall %.1f s'%float(r['wall_s']))" /tmp/d/droplet_sweep.csv "$tag" 2>/dev/null | tee -a "$L"
}
[ -n "${ONLY_320:-}" ] && { RUNGS=""; SIGMAS=""; OWN=""; } || { RUNGS="80 120 160 200 240"; SIGMAS="0.25 0.5 2 4"; OWN="160 240"; }
for n in $RUNGS; do
  case $n in 80|120|160) need=30 ;; *) need=70 ;; esac
  # shellcheck disable=SC2046
  drop "conditioning-interface-$n" $need $n 1 $(conditioned 1) "${IF[@]}"
done
for sg in $SIGMAS; do
  # shellcheck disable=SC2046
  drop "conditioning-interface-160-sigma$sg" 40 160 $sg $(conditioned $sg) "${IF[@]}"
done
for n in $OWN; do
  drop "interface-$n" 70 $n 1 "${IF[@]}"
done
if [ -z "${ONLY_320:-}" ] && [ "$(left)" -ge 60 ]; then
  say "== Re 100 ladder, continuity density + shifting A = 6"
  timeout -s INT "$(( $(left) - 5 ))" $S validate cavity-re100 --backend cuda --block-size 128 -q --ladder 64,128,256 --set 'density="continuity"' --set particles.shifting=6 --out /tmp/l2 2>&1 | tail -8 | tee -a "$L"
  cp /tmp/l2/ladder.csv "$R/cavity-re100-continuity-shifting-increment-cuda.csv" 2>/dev/null; pack
else
  say "skip Re 100 ladder (ONLY_320, or $(left) s left)"
fi
# shellcheck disable=SC2046
drop "conditioning-interface-320" 150 320 1 $(conditioned 1) "${IF[@]}"
say "done"
