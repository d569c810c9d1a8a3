#!/usr/bin/env bash
# Session 26's plan for its device calls (BUDGET s from the start, default 585): the Re 10000
# cavity (transport pressure 100 Pa) from rest to its steady state at 256^2, then grid
# sequencing: 512^2 started from the 256^2 steady state (`validate --init-from`), on towards its
# own. Each part is scripts/gpu_session31.sh: records at its stops, the run folders back as
# $OUT/re10k-long-256-pt100.tgz and $OUT/re10k-seq-512-pt100.tgz. A second call on the same warm
# machine carries on where the first stopped (from the folders it left in /tmp); on a fresh
# machine carry the unpacked folders in .gpu/. Binaries from scripts/gpu_stage.sh in .gpu/.
# R1 / R2 (default 256 / 512): the two resolutions, e.g. R1=16 R2=24 BACKEND=cpu EXTRA="--set
# time.steady_tol=2e-2" for a dry run off the GPU machine.
# Session 27 (H100) ran it: 256^2 steady at 700.9 L/U (call 1, BUDGET=585), then 512^2 from it to
# 844.0 L/U (call 2 on the warm machine, BUDGET=465); the 512^2 run goes on from its committed
# restart point with scripts/gpu_session37.sh.
set -u -o pipefail
T0=$(date +%s)
BUDGET=${BUDGET:-585}
here=$(dirname "$0")
left() { echo $(( BUDGET - ($(date +%s) - T0) )); }
R1=${R1:-256}; R2=${R2:-512}
RES=$R1 STOPS="400 800 1200 1600" BUDGET=$(( $(left) - 5 )) bash "$here/gpu_session31.sh" 2>&1 | grep -v "^-\|^d\|^total"
SRC=/tmp/re10k-long-$R1-pt100
[ -f "$SRC/records/steady.json" ] || [ -f ".gpu/re10k-long-$R1-pt100/records/steady.json" ] || { echo "$R1^2 not steady yet: the $R2^2 part waits"; exit 0; }
[ -f "$SRC/checkpoint.bin" ] || SRC=.gpu/re10k-long-$R1-pt100
[ "$(left)" -gt 60 ] || { echo "$(left) s left: the $R2^2 part waits"; exit 0; }
# stops every 100 L/U from the 256^2 steady state on (multiples of 5, past the 1 L/U window)
STOPS=$(python3 -c "import csv,math,sys; r=list(csv.DictReader(open(sys.argv[1]))); t=float(r[-1]['t']); print(' '.join(str(int(5*math.ceil((t+d)/5))) for d in range(100,1100,100)))" "$SRC/diagnostics.csv")
RES=$R2 TAG=seq INIT_FROM=$SRC STOPS="$STOPS" BUDGET=$(( $(left) - 5 )) bash "$here/gpu_session31.sh" 2>&1 | grep -v "^-\|^d\|^total"
