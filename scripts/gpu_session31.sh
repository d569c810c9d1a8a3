#!/usr/bin/env bash
# Session 22's plan for the next device calls (BUDGET s from the start, default 585): the Re 10000
# cavity with the transport-velocity pressure run past 170 L/U, with a validation record at each
# stop. At 512^2 and 100 Pa it measured 0.0434 / 0.0430 at 170 L/U (H100, session 22), still
# spinning up (kinetic energy +1.3% over the last 10 L/U, tau_E = 113 L/U); the 2-point estimate of
# scripts/re10000_projection.py puts RMS u under the 0.04 bound from about 188 L/U. This tests it.
#   RES   particles across (default 512; 256 is a quarter of the cost, 0.68 s per L/U on an H100)
#   PT    transport pressure in Pa (default 100)
#   BACKEND cuda (default) or cpu, for a dry run off the GPU machine
#   EXTRA more --set flags for a fresh run (a resumed one keeps its checkpoint's), e.g.
#         EXTRA="--set time.steady_tol=1e-2" to try the steady-state branch on a coarse CPU run
#   STOPS the times (L/U) at which the run stops, writes its full record (profiles, field) and
#         resumes (default "170 250"; multiples of 5, the checkpoint interval). Between them
#         --error-every 5 writes the error against Ghia every 5 L/U (error_history.csv, .png),
#         the curve that scripts/re10000_projection.py could only guess from two records.
# The run folder, with its checkpoint, comes back as $OUT/re10k-long-RES-ptPT.tgz; unpack it into
# .gpu/ (tar xzf ... -C .gpu) and the next call resumes where this one stopped, skipping the stops
# already recorded. 512^2: about 2.9 s per L/U on an H100, so 0 to 170 L/U fits one call and the
# rest a second one. Each stop's record comes back as $OUT/re10k-long-RES-ptPT-tT.json (at most 8
# files come back from $OUT; the error history is in the tgz). Binaries from scripts/gpu_stage.sh
# in .gpu/.
# Session 23 (H200) ran it: 512^2 under the bound from 190 L/U, 0.0291 / 0.0260 at 250 and
# 0.0164 / 0.0153 at 400 (docs/validation.md); its third call stopped at 420 L/U, with the
# checkpoint in .gpu/re10k-long-512-pt100 (git-ignored). The steady-state test (1e-5 per s) is
# estimated to fire near 880-950 L/U: STOPS="500 600 700 800 900" BUDGET=585, twice or more,
# continues it.
# Session 24 (H200) ran that: 500 L/U recorded, then the steady-state test as it was (secants over
# the last 10 outputs, 1 L/U) stopped the run at 563.1 L/U during a pause in the spin-up, with
# the energy still rising 1.2e-4 per s over the last 56 L/U. The test is mended (a least-squares
# slope over the last tenth of the run); that call's records/steady.json was moved aside in
# .gpu/re10k-long-512-pt100 so the script does not skip the run. Next: STOPS="600 700 800 900
# 1000" BUDGET=585, resumed from the 560 L/U checkpoint with a binary that has the mended test;
# the energy fit (an estimate) puts the mended test's stop near 890-925 L/U.
# Session 25: sixteen device calls, none ran (every start failed or was refused), so the next
# call is still that one. A call that finds a later checkpoint left in /tmp by an earlier call on
# the same warm machine resumes from it.
# Session 26: the 560 L/U checkpoint did not survive into this session's checkout (device files
# do not outlast a session), so the 512^2 run would start from rest again: about 1000 L/U, more
# than one session's device time. This session runs RES=256 from rest to its steady state
# instead (STOPS="300 500 700 900 1100 1300 1500"); a call on a warm machine with nothing carried
# resumes from the checkpoint the last call left in /tmp.
set -u -o pipefail
LOG=log-31.txt . "$(dirname "$0")/gpu_env.sh"
BUDGET=${BUDGET:-585}
RES=${RES:-512}
PT=${PT:-100}
STOPS=${STOPS:-170 250}
# INIT_FROM=DIR: a fresh run starts from DIR's checkpoint (a run of the same scene at another
# resolution; `validate --init-from`, grid sequencing) instead of from rest; TAG names the run
# folder (default long; e.g. TAG=seq for such a run)
N=re10k-${TAG:-long}-$RES-pt$PT
D=/tmp/$N
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
# the later of two checkpoints: the carried one (.gpu/$N) or one a previous call left in $D on a
# machine still warm (its last diagnostics row has the greater simulated time)
last_t() { python3 -c "import csv,sys; r=list(csv.DictReader(open(sys.argv[1]))); print(r[-1]['t'] if r else -1)" "$1/diagnostics.csv" 2>/dev/null || echo -1; }
if [ -f "$D/checkpoint.bin" ] && { [ ! -f ".gpu/$N/checkpoint.bin" ] || python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) > float(sys.argv[2]) else 1)" "$(last_t "$D")" "$(last_t ".gpu/$N")"; }; then
  say "resuming $N from the later checkpoint left on this machine (t = $(last_t "$D") against the carried $(last_t ".gpu/$N"))"
else
  rm -rf "$D"
  if [ -f ".gpu/$N/checkpoint.bin" ]; then cp -r ".gpu/$N" "$D"; say "resuming $N from its checkpoint (t = $(last_t "$D"))"; fi
fi
mkdir -p "$D/records"
V="cavity-re10000 --backend ${BACKEND:-cuda} --block-size 128 -q --checkpoint-every 5 --error-every 5 --out $D"
P="--set eos.background_pressure=0 --set particles.transport_pressure=$PT --set particles.resolution=$RES --set output.vtk=false ${EXTRA:-}"
for T in $STOPS; do
  [ -f "$D/records/steady.json" ] && { say "the run reached its steady state in an earlier call (records/steady.json)"; break; }
  [ -f "$D/records/t$T.json" ] && { say "t = $T L/U already recorded"; continue; }
  [ "$(left)" -lt 30 ] && { say "stop: $(left) s left"; break; }
  say "== Re 10000, $RES^2, transport pressure $PT Pa, to $T L/U"
  if [ -f "$D/checkpoint.bin" ]; then
    timeout -s INT "$(left)" $S validate $V --resume --set time.t_end="$T" 2>&1 | tail -6 | tee -a "$L"
  elif [ -n "${INIT_FROM:-}" ]; then
    say "starting from $INIT_FROM (t = $(last_t "$INIT_FROM"))"
    timeout -s INT "$(left)" $S validate $V $P --init-from "$INIT_FROM" --set time.t_end="$T" 2>&1 | tail -6 | tee -a "$L"
  else
    timeout -s INT "$(left)" $S validate $V $P --set time.t_end="$T" 2>&1 | tail -6 | tee -a "$L"
  fi
  if [ -f "$D/validation.json" ] && python3 -c "import json,sys; sys.exit(0 if abs(json.load(open('$D/validation.json'))['t_end'] - $T) < 1e-6 else 1)"; then
    cp "$D/validation.json" "$D/records/t$T.json"
    cp "$D/validation.json" "$OUT/$N-t$T.json"
    summ "$D" "$N t=$T" | tee -a "$L"
    tail -3 "$D/error_history.csv" | tee -a "$L"
    wall_split "$D/diagnostics.csv" "$N t=$T" | tee -a "$L"
  elif [ -f "$D/summary.json" ] && python3 -c "import json,sys; sys.exit(0 if json.load(open('$D/summary.json'))['steady_state_reached'] else 1)"; then
    # the scene's steady-state test stopped the run before T: that is the record to keep
    cp "$D/validation.json" "$D/records/steady.json"
    cp "$D/validation.json" "$OUT/$N-steady.json"
    summ "$D" "$N steady" | tee -a "$L"
    say "steady state reached before $T L/U: $(python3 -c "import json; print(json.load(open('$D/summary.json'))['stop_reason'])")"
    break
  else
    say "stopped before $T L/U (time out); the checkpoint is kept for the next call"
    break
  fi
done
rm -f "$D"/*.vtu "$D"/checkpoint.bin.part
ls -la "$D" | tee -a "$L"
tar czf "$OUT/$N.tgz" -C /tmp "$N"
say "done"
