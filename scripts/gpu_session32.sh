#!/usr/bin/env bash
# Session 22's plan for a short device call (BUDGET s from the start, default 240): where the
# continuity-density candidates of the 60 s case (#3) really fail. Until session 22 the watchdog
# named the densest particle for a density failure, not the most deviating one (mended in
# 7529871), so the session-21 location of continuity + shifting A = 6 ("20% off at the
# downstream corner", 9.04 L/U, H200) is not known. This reruns it with the mended binary, whose
# message now gives the failing particle and rho/rho0 (compression or rarefaction).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT: log-32.txt and paper-cases.tgz.
set -u -o pipefail
LOG=log-32.txt . "$(dirname "$0")/gpu_env.sh"
BUDGET=${BUDGET:-240}
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
whole 110 'continuity-shift6:density="continuity" particles.shifting=6'
grep -o "worst particle id [0-9]* at \[[^]]*\]\|rho/rho0 = [0-9.]*, [a-z]*" "$L" | tail -2 | tee -a "$L"
say "done"
