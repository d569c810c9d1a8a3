#!/usr/bin/env bash
# Session 11+, one device call, most decisive first, each part skipped when the time left (BUDGET
# s from the start, default 560) cannot hold it; every part writes to $OUT as it ends. After
# session 10 (H200, scripts/gpu_session26.sh), whose changes have not run on a GPU:
#  - output times land without sliver steps (629cf30); the continuity density's shift change is an
#    increment, not a rate (1348a26); aligned re-summation graphs (74b6652);
#  1. their GPU tests: continuity parity (with the aligned graphs from an odd phase), continuity +
#     shifting parity, the short-step and sliver tests, the gap to the summation, the resumes;
#  2. the paper case's time per step (20,000 steps): summation, continuity (aligned graphs; was
#     0.1512 ms/step with a density launch every step), continuity + p_b 1 Pa, summation again;
#  3. the whole paper case (512^2, dt 2.5e-5, 400,000 steps) as a validation with the continuity
#     density and p_b 1 Pa (the 60 s candidate: it passes at 256^2 on the CPU), then the
#     continuity density with shifting A = 6 (blew up after a sliver step before the fixes);
#     the first one again with --fast-math (session 7, H100, timed the continuity density, never
#     re-summed and without p_b, at 0.1216 ms/step with it, 48.6 s; the re-summation added 4.6%
#     in session 10, H200, so about 51 s: an estimate across two cards).
# Binaries from scripts/gpu_stage.sh in .gpu/; output in $OUT: log-27.txt and paper-cases.tgz
# (each whole run's record and diagnostics, from paper_case_variants in gpu_env.sh).
set -u -o pipefail
LOG=log-27.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
.gpu/parity --nocapture --test-threads 1 continuity 2>&1 | grep -E "parity|moved|test result|panicked|assert" | tee -a "$L"
.gpu/cavity --test-threads 1 --nocapture short_steps::cuda sliver_steps::cuda shifting_stays_the_summation_density::cuda 2>&1 | grep -E "^test |test result|panicked|gap|rel L2|steps to" | tee -a "$L"
.gpu/checkpoint --test-threads 1 gpu 2>&1 | grep -E "^test |test result|panicked" | tee -a "$L"
BASE="cases/cavity_re100.toml --backend cuda --set particles.resolution=512 --dt 2.5e-5 --set output.vtk=false --set time.steady_tol=0 --block-size 128 -q --t-end 0.5 --set output.interval=0.5"
say "== paper case, 20000 steps"
for v in sum cont cont-pb1 sum cont; do
  [ "$(left)" -lt 30 ] && break
  case $v in
    sum) $S run $BASE --out /tmp/p ;;
    cont) $S run $BASE --set 'density="continuity"' --out /tmp/p ;;
    cont-pb1) $S run $BASE --set 'density="continuity"' --set eos.background_pressure=1 --out /tmp/p ;;
  esac
  summ /tmp/p "paper $v" | tee -a "$L"
done
whole 100 'continuity-pb1:density="continuity" eos.background_pressure=1'
whole 100 'continuity-pb1-fm:density="continuity" eos.background_pressure=1 --fast-math'
whole 110 'continuity-shift6:density="continuity" particles.shifting=6'
whole 100 'continuity:density="continuity"'
say "done"
