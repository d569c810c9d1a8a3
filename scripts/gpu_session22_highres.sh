#!/usr/bin/env bash
# The two inline device calls of session 7 after scripts/gpu_session22b.sh (H100; run as
# commands, gathered here so they can be rerun): the Re 100 ladder on CUDA with both density
# forms (it stopped at the first rung that wrote no record), the paper's timing case run as a
# validation with both forms, the 512^2 adaptive case with the continuity density, and the timing
# case again with a background pressure of 1 Pa. Log: docs/results/gpu-run-h100-session22-highres.log.
set -u -o pipefail
. "$(dirname "$0")/gpu_env.sh"
say "== ladder 64,128,256"
$S validate cavity-re100 --backend cuda --block-size 128 --ladder 64,128,256 --densities summation,continuity --out /tmp/lad 2>&1 | tail -9 | tee -a "$L"
V="cavity-re100 --backend cuda --block-size 128 -q --set particles.resolution=512 --set time.dt=2.5e-5 --set time.steady_tol=0 --set output.vtk=false"
for pb in 0 1; do
  for d in continuity summation; do
    say "== paper timing case as a validation: 512^2, dt 2.5e-5, 400000 steps, $d, background pressure $pb Pa"
    $S validate $V --set eos.background_pressure=$pb --set "density=\"$d\"" --out /tmp/pc-$d 2>&1 | tail -2 | tee -a "$L"
    cp /tmp/pc-$d/diagnostics.csv "$OUT/paper-case-pb$pb-$d-diagnostics.csv" 2>/dev/null
  done
  if [ "$pb" = 0 ]; then
    say "== 512 adaptive, continuity"
    $S validate cavity-re100 --backend cuda --block-size 128 -q --set particles.resolution=512 --set 'density="continuity"' --out /tmp/pa 2>&1 | tail -2 | tee -a "$L"
  fi
done
say done
