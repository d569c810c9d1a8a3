#!/usr/bin/env bash
# Session 8, device call B (~6.5 minutes): the paper's timing case (512^2, dt 2.5e-5, 400,000 steps)
# as a validation with the summation density, looking for a setting that runs it to the end
# (session 7: a void under the lid's upstream corner at 2.7 L/U, 7.7 L/U with p_b = 1 Pa).
# On the CPU at 64^2 (docs/stability.md) a background pressure above 1-2 Pa costs accuracy
# (RMS 0.0083 / 0.0064 at 4 Pa, 0.0149 / 0.0139 at 8 Pa) while particle shifting improves it
# (0.0042 / 0.0032 at A = 2, 0.0032 / 0.0022 at A = 6), so: shifting A = 6 and A = 2, p_b 1 Pa
# with c 20 m/s (dt 2.5e-5 is half the CFL limit even at 20 m/s), and p_b 4 Pa.
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
LOG=log-b.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
# the single-phase body with shifting (session 9) against the CPU before it carries the runs below
.gpu/parity --nocapture --test-threads 1 shifting 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
paper_case_variants 'summation-shift6:particles.shifting=6' 'summation-shift2:particles.shifting=2' \
  'summation-pb1-c20:eos.background_pressure=1 eos.sound_speed=20' 'summation-pb4:eos.background_pressure=4'
say "done"
