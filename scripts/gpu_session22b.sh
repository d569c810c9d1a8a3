#!/usr/bin/env bash
# The second short device call of session 7 (~3 minutes): the Re 100 ladder on CUDA with both
# density forms (512 across is the paper's N at the adaptive step), the GPU tests of the
# continuity density in the cavity and analytic suites, `validate --resume` on CUDA, and the
# interface curvature's droplet at 120 across (one sigma).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== Re 100 ladder on CUDA, summation and continuity"
$S validate cavity-re100 --backend cuda --block-size 128 --ladder 64,128,256,512 --densities summation,continuity --out /tmp/lad 2>&1 | tail -11 | tee -a "$L"
cp /tmp/lad/ladder.csv "$OUT/cavity-re100-ladder-density-cuda.csv"; cp /tmp/lad/ladder_error_vs_time.png "$OUT/ladder_error_vs_time.png"
say "== GPU tests of the continuity density (cavity, analytic)"
.gpu/cavity --nocapture --test-threads 1 continuity_density_matches_ghia::cuda 2>&1 | grep -E "Re100|continuity vs|test result|panicked" | tee -a "$L"
.gpu/analytic --nocapture --test-threads 1 continuity_density::cuda 2>&1 | grep -E "on cuda|test result|panicked" | tee -a "$L"
say "== validate --resume on CUDA"
V="cavity-re100 --backend cuda -q --set particles.resolution=32 --set time.steady_tol=0"
$S validate $V --set time.t_end=3 --out /tmp/va > /dev/null 2>&1
$S validate $V --set time.t_end=1 --checkpoint-every 1 --out /tmp/vb > /dev/null 2>&1
$S validate cavity-re100 --backend cuda -q --resume --set time.t_end=3 --out /tmp/vb 2>&1 | tail -2 | tee -a "$L"
python3 -c "
import json
a=json.load(open('/tmp/va/validation.json'));b=json.load(open('/tmp/vb/validation.json'))
print('uninterrupted', a['errors']['rms_u'], a['errors']['rms_v'], a['averaged_samples'], a['steps'])
print('resumed      ', b['errors']['rms_u'], b['errors']['rms_v'], b['averaged_samples'], b['steps'], 'at', b['resumed_at'])" 2>&1 | tee -a "$L"
cmp /tmp/va/diagnostics.csv /tmp/vb/diagnostics.csv && say "diagnostics.csv identical" || say "diagnostics.csv differ"
say "== surface_tension.curvature = \"interface\": droplet at 120 across, one sigma"
timeout 150 $S validate droplet --backend cuda --block-size 128 -q --resolution 120 --periods 2.5 --sigma 1 \
  --set 'surface_tension.curvature="interface"' --out /tmp/di 2>&1 | tail -4 | tee -a "$L"
cp /tmp/di/validation.json "$OUT/droplet-interface-120.json" 2>/dev/null
say "done"
