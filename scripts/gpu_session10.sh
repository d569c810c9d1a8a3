#!/usr/bin/env bash
# One device call (~8 minutes): the Re = 10000 cavity at the paper's 512^2 to T = 60 L/U with the
# two remedies the watchdog names for the void it found at t = 23.5 L/U in the plain run
# (scripts/gpu_session9.sh): particle shifting (A = 2) and a background pressure (1 Pa = rho U^2).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== cavity Re 10000, 512^2, T = 60 L/U, particles.shifting = 2"
timeout 240 $S validate cavity-re10000 --backend cuda -q --set particles.shifting=2 --out "$OUT/v/re10000-shift2" 2>&1 | tail -6 | tee -a "$L"
say "== cavity Re 10000, 512^2, T = 60 L/U, eos.background_pressure = 1"
timeout 240 $S validate cavity-re10000 --backend cuda -q --set eos.background_pressure=1 --out "$OUT/v/re10000-pb1" 2>&1 | tail -6 | tee -a "$L"
find "$OUT/v" \( -name '*.vtu' -o -name checkpoint.bin \) -delete
tar czf "$OUT/results.tgz" -C "$OUT" v && rm -rf "$OUT/v"
say "done"
