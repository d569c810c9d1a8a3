#!/usr/bin/env bash
# Session 23's plan for a short device call (BUDGET s from the start, default 240): two more
# candidates for the 60 s paper case (#3), the continuity density (0.1476 ms/step on an H200,
# 59.0 s timed) with a larger background pressure than the 1 Pa that stopped at 2.5 L/U (a void
# in tension under the upstream lid corner), with --fast-math (0.1322 ms/step with 1 Pa, so about
# 53 s if it finished: an estimate). On the CPU at 64^2 (adaptive dt) the continuity density with
# p_b = 2 / 4 Pa passes Ghia, 0.0060 / 0.0049 and 0.0084 / 0.0069 (bound 0.01; docs/performance.md).
# Each whole run is cut off 10 s before the budget; a failing one ends at its failure.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT: log-33.txt and paper-cases.tgz.
set -u -o pipefail
LOG=log-33.txt . "$(dirname "$0")/gpu_env.sh"
BUDGET=${BUDGET:-240}
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
whole 70 'continuity-pb4-fast:density="continuity" eos.background_pressure=4 --fast-math'
whole 70 'continuity-pb2-fast:density="continuity" eos.background_pressure=2 --fast-math'
grep -o "worst particle id [0-9]* at \[[^]]*\]\|rho/rho0 = [0-9.]*, [a-z]*" "$L" | tee -a "$L"
say "done"
