#!/usr/bin/env bash
# One short device call (~3 minutes; written in session 6 and not run there: too little device
# time was left):
# - the register cap of the spanwise-periodic cube's force kernel (forces_plain_3d: 84
#   registers, 31% occupancy in session 18) at 1,030,301 particles, h/dr 1.3, through NVRTC's
#   --maxrregcount (SPHGPU_NVRTC_OPTS; the capped kernels keep their own);
# - `validate --resume` on the CUDA backend: a 32^2 Re 100 cavity to 3 L/U in one go, and to
#   1 L/U with a checkpoint then resumed to 3 (the two records' errors should agree);
# - the parity test of surface_tension.curvature = "interface", and that option's droplet at 120
#   across (one sigma).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
say "== the spanwise-periodic 3D cavity at 1,030,301 particles, h/dr 1.3, 400 steps: register caps"
P3="cases/cavity3d_re100.toml --backend cuda --block-size 128 -q --set particles.resolution=101 --set particles.h_over_dr=1.3 --dt 2.5e-5 --t-end 0.01 --set output.interval=0.01 --set output.vtk=false --set time.steady_tol=0"
for r in 0 64 72 0 64; do
  if [ "$r" = 0 ]; then unset SPHGPU_NVRTC_OPTS; else export SPHGPU_NVRTC_OPTS="--maxrregcount=$r"; fi
  $S run $P3 --out /tmp/p3 && summ /tmp/p3 "periodic-3d maxreg=$r" | tee -a "$L"
done
unset SPHGPU_NVRTC_OPTS
say "== validate --resume on CUDA"
V="cavity-re100 --backend cuda -q --set particles.resolution=32 --set time.steady_tol=0"
$S validate $V --set time.t_end=3 --out /tmp/va > /dev/null 2>&1
$S validate $V --set time.t_end=1 --checkpoint-every 1 --out /tmp/vb > /dev/null 2>&1
$S validate cavity-re100 --backend cuda -q --resume --set time.t_end=3 --out /tmp/vb 2>&1 | tail -2 | tee -a "$L"
python3 -c "
import json
a=json.load(open('/tmp/va/validation.json'));b=json.load(open('/tmp/vb/validation.json'))
print('uninterrupted', a['errors']['rms_u'], a['errors']['rms_v'], a['averaged_samples'], a['steps'])
print('resumed      ', b['errors']['rms_u'], b['errors']['rms_v'], b['averaged_samples'], b['steps'], 'at', b['resumed_at'])" | tee -a "$L"
cmp /tmp/va/diagnostics.csv /tmp/vb/diagnostics.csv && say "diagnostics.csv identical" || say "diagnostics.csv differ"
say "== surface_tension.curvature = \"interface\" on CUDA"
.gpu/parity --nocapture --test-threads 1 interface 2>&1 | grep -E "parity|test result|panicked" | tee -a "$L"
timeout 200 $S validate droplet --backend cuda --block-size 128 -q --resolution 120 --periods 2.5 --sigma 1 \
  --set 'surface_tension.curvature="interface"' --out "$OUT/droplet-interface-120" 2>&1 | tail -3 | tee -a "$L"
say "done"
