#!/usr/bin/env bash
# Session 24's third device call (BUDGET s from the start, default 300), run then as the same
# lines inline: the paper's timing case as a whole validation with the continuity density and
# a background pressure of 2 and 4 Pa with IEEE kernels, and the 2 Pa --fast-math run again
# (scripts/gpu_session33.sh runs the --fast-math pair). H200: 2 Pa IEEE passes in 63.7 s, 4 Pa
# IEEE stops at 6.39 L/U, 2 Pa --fast-math repeats 53.9 s as 53.7 s (docs/performance.md).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT: log-34.txt and paper-cases.tgz.
set -u -o pipefail
LOG=log-34.txt . "$(dirname "$0")/gpu_env.sh"
BUDGET=${BUDGET:-300}
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
whole 80 'continuity-pb2:density="continuity" eos.background_pressure=2'
whole 80 'continuity-pb4:density="continuity" eos.background_pressure=4'
whole 80 'continuity-pb2-fast-rep:density="continuity" eos.background_pressure=2 --fast-math'
say "done"
